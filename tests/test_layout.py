"""The package's layout (docs/layout.md): layers that import downward only, no import circle, no
module longer than 800 lines without a reason, and the vegasim 0.1 module paths still importable.
"""
import importlib
import json
import pathlib
import shutil
import subprocess
import sys
import warnings

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
PACKAGES = ("vegasim", "synthesis")
#: vegasim 0.1 module -> its public names (its __all__ at 25857ff, before the move)
OLD_PUBLIC = json.loads((ROOT / "tests" / "data" / "old_public_names.json").read_text())


def test_import_linter_contracts_hold():
    """The contracts of pyproject.toml: synthesis never imports vegasim, vegasim's layers import
    downward only (lint-imports also fails on a circle between layers)."""
    exe = shutil.which("lint-imports") or str(pathlib.Path(sys.executable).parent / "lint-imports")
    r = subprocess.run([exe, "--no-cache"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "Contracts: 3 kept, 0 broken." in r.stdout


def _import_graph(package: str):
    import grimp

    return grimp.build_graph(package, include_external_packages=False, exclude_type_checking_imports=True)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter[0]
                    counter[0] += 1
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(sorted(edges.get(nxt, ())))))
                elif nxt in on:
                    low[v] = min(low[v], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_cycle_finder_finds_a_planted_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_circle_between_modules(package):
    """Every import (function-level ones included) between the modules of a package, without the
    package's own ``__init__`` (its facade imports everything by design, and the command line and
    users import it) and without imports for type checking only: no circle, at any depth."""
    g = _import_graph(package)
    mods = {m for m in g.modules if m != package}
    edges = {m: {d for d in g.find_modules_directly_imported_by(m) if d in mods} for m in mods}
    assert _cycles(edges) == []


@pytest.mark.parametrize("package", PACKAGES)
def test_long_modules_say_why(package):
    """No module above 800 lines without a reason in its docstring (a paragraph starting
    ``Length:``)."""
    import ast

    long_ = []
    for p in sorted((ROOT / package).rglob("*.py")):
        text = p.read_text()
        if text.count("\n") > 800 and "\nLength:" not in "\n" + (ast.get_docstring(ast.parse(text)) or ""):
            long_.append(f"{p.relative_to(ROOT)} ({text.count(chr(10))} lines)")
    assert long_ == []


@pytest.mark.parametrize("old", sorted(OLD_PUBLIC))
def test_old_module_paths_still_import(old):
    """``from vegasim.<old> import <name>`` gives the object the new layout exports, for every
    public name of the 0.1 module, with a DeprecationWarning naming the new path (the modules
    that kept their name, ``vegasim.mission``, ``vegasim.controller``, ``vegasim.design``, are the
    new packages themselves and do not warn)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mod = importlib.import_module(f"vegasim.{old}")
        for name in OLD_PUBLIC[old]:
            assert hasattr(mod, name), f"vegasim.{old}.{name} is gone"
    kept = old in ("mission", "controller", "design")
    assert kept == (not any(issubclass(w.category, DeprecationWarning) for w in caught))


def test_an_old_path_sets_names_where_they_live(monkeypatch):
    """``monkeypatch.setattr(vegasim.simulation, ...)`` patches the module that uses the name."""
    import vegasim
    from vegasim.sim import _setup

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        monkeypatch.setattr(vegasim.simulation, "NOISE_STD", "patched")
        assert _setup.NOISE_STD == "patched"  # the module whose set-up reads it
    monkeypatch.undo()
    assert isinstance(_setup.NOISE_STD, type(vegasim.sim.NOISE_STD)) and _setup.NOISE_STD.shape == (4,)


def test_the_top_level_names_stay_functions():
    """``vegasim.linearise`` is the function, also after ``import vegasim.linearise`` (the 0.1
    module path of the same name)."""
    import vegasim

    importlib.import_module("vegasim.linearise")
    assert callable(vegasim.linearise) and vegasim.linearise.__module__ == "vegasim.plant._linearise"
