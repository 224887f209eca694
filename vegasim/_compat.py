"""The module paths of vegasim 0.1 (one flat folder), kept for one release.

vegasim 0.2 moved its 38 flat modules into layered subpackages (``docs/layout.md``). The old
paths still import: ``from vegasim.loops import margins_table`` gives
:func:`vegasim.analysis.margins_table`, ``vegasim.wind.make_wind`` is
:func:`vegasim.environment.make_wind`, and so on. Each old module is an :class:`AliasModule`
registered in ``sys.modules`` when :mod:`vegasim` is imported (no module is imported for it until a
name is looked up); a name is looked up in the new modules that took the old module's contents, in
order, and setting a name (``monkeypatch.setattr``) sets it where it lives. The first lookup of an
old path warns with a :class:`DeprecationWarning` that names the new one.
"""
from __future__ import annotations

import importlib
import sys
import types
import warnings

__all__ = ["OLD_MODULES", "AliasModule", "install"]

_S = "vegasim."
#: old module name -> the new modules holding its contents (looked up in this order)
OLD_MODULES: dict[str, tuple[str, ...]] = {
    "derived": ("mission._derived",),
    "thrust": ("mission._thrust",),
    "atmosphere": ("environment._atmosphere",),
    "design_wind": ("environment.wind._design",),
    "wind": ("environment.wind._spec", "environment.wind._profile", "environment.wind._turbulence",
             "environment.wind._design", "plots._wind"),
    "model": ("plant._model",),
    "operating_point": ("plant._operating_point",),
    "trajectory": ("plant._trajectory",),
    "uncertainty": ("plant._uncertainty",),
    "linearise": ("plant._linearise",),
    "actuation": ("plant._actuation",),
    "lft": ("plant._lft", "analysis._uncertain_loop"),
    "stack": ("structure._stack",),
    "bending": ("structure._bending",),
    "loads": ("structure._loads",),
    "baseline": ("controller._baseline", "design._baseline_search"),
    "loops": ("analysis._loops",),
    "dispersed": ("analysis._dispersed",),
    "robust": ("analysis._robust",),
    "simulation": ("sim._flight", "sim._setup", "sim._kernel", "controller._resolve", "plant._trajectory", "plots._flight"),
    "batch": ("sim._batch",),
    "campaign": ("sim._campaign",),
    "flights": ("sim._flights",),
    "provenance": ("sim._provenance",),
    "figures": ("plots._figures",),
    "tune_plots": ("plots._tune",),
    "lft_plots": ("plots._lft",),
    "margins_cli": ("cli.margins", "cli.baseline", "cli._common"),
    "simulate_cli": ("cli.simulate", "cli.flights", "cli._common"),
    "campaign_cli": ("cli.campaign",),
    "tune_cli": ("cli.tune", "design._schedule"),
    "lft_cli": ("cli.lft",),
    "mu_cli": ("cli.mu",),
}


_MISSING = object()


class AliasModule(types.ModuleType):
    """An old module path: names are looked up, and set, in the new modules ``sources``.

    Setting a name sets it in the module that holds it; deleting it afterwards restores the value
    it had there (what ``monkeypatch.undo`` expects of a module).

    Parameters
    ----------
    name : str
        The old module's full name (``vegasim.loops``).
    sources : tuple of str
        The full names of the new modules holding its contents, in lookup order (imported on
        the first lookup, not before).
    """

    def __init__(self, name: str, sources: tuple[str, ...]):
        super().__init__(name, f"vegasim 0.1 path of {', '.join(sources)} (kept for one release)")
        object.__setattr__(self, "_sources", sources)
        object.__setattr__(self, "_warned", False)
        object.__setattr__(self, "_saved", {})

    def _modules(self):
        return [importlib.import_module(s) for s in self._sources]

    def _owner(self, attr: str):
        for mod in self._modules():
            if attr in vars(mod):
                return mod
        return None

    def __getattr__(self, attr: str):
        if attr.startswith("__"):
            raise AttributeError(attr)
        owner = self._owner(attr)
        if owner is None:
            raise AttributeError(f"module {self.__name__!r} (now {', '.join(self._sources)}) has no attribute "
                                 f"{attr!r}")
        if not self._warned:
            object.__setattr__(self, "_warned", True)
            warnings.warn(f"{self.__name__} is the vegasim 0.1 path of {owner.__name__}; import "
                          f"{attr} from {_public(owner.__name__)}", DeprecationWarning, stacklevel=2)
        return getattr(owner, attr)

    def __setattr__(self, attr: str, value) -> None:
        owner = self._owner(attr) or importlib.import_module(self._sources[0])
        if attr not in self._saved:  # the value to restore on delattr (monkeypatch's undo)
            self._saved[attr] = (owner, vars(owner).get(attr, _MISSING))
        setattr(owner, attr, value)
        # a copy in the alias's own namespace: pytest's monkeypatch reads a module's __dict__
        object.__setattr__(self, attr, value)

    def __delattr__(self, attr: str) -> None:
        """Undo a :meth:`__setattr__` (restore the name where it lives), or delete it there."""
        if attr in self._saved:
            owner, orig = self._saved.pop(attr)
            if orig is _MISSING:
                delattr(owner, attr)
            else:
                setattr(owner, attr, orig)
            object.__delattr__(self, attr)
            return
        owner = self._owner(attr)
        if owner is None:
            raise AttributeError(attr)
        delattr(owner, attr)

    def __dir__(self):
        return sorted({n for mod in self._modules() for n in vars(mod) if not n.startswith("__")})


def _public(module: str) -> str:
    """``vegasim.plant._model`` -> ``vegasim.plant`` (the facade that re-exports it)."""
    parts = module.split(".")
    return ".".join(parts[:-1]) if parts[-1].startswith("_") else module


def install() -> None:
    """Register every :data:`OLD_MODULES` path in ``sys.modules`` (nothing is imported)."""
    for old, sources in OLD_MODULES.items():
        sys.modules.setdefault(_S + old, AliasModule(_S + old, tuple(_S + s for s in sources)))
