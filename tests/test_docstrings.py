"""Every public callable has a numpydoc docstring that documents its arguments and its result.

In the manner of python-control's ``control/tests/docstrings_test.py``: for each public function,
class and method of the packages in :data:`PACKAGES` (public modules only, their ``__all__``, or
their public names when they have none; objects defined in the package), the docstring must exist
and

* name every argument of the signature in a ``Parameters`` (or ``Other Parameters``) section
  (``self``/``cls`` excepted; ``*args``/``**kwargs`` documented as ``*args``/``**kwargs``); the
  arguments of a class's own ``__init__`` are looked for in the class docstring, the fields of a
  dataclass in its ``Attributes`` or ``Parameters`` section;
* have a ``Returns`` (or ``Yields``) section when the function returns something (a ``return``
  with a value in its own body; properties only need a docstring).

A method without a docstring of its own inherits its base class's (``inspect.getdoc``), which must
then name the override's arguments. The section parser is a small one (numpydoc is not a
dependency); :func:`test_checker_finds_an_undocumented_parameter` tests it.
"""
from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import pkgutil
import re
import textwrap

import pytest

#: packages whose public API is checked
PACKAGES = ["synthesis", "vegasim"]

_SECTION = re.compile(r"^(?P<title>[A-Z][A-Za-z ]+)\n-{3,}\s*$", re.M)


def sections(doc: str) -> dict[str, str]:
    """The numpydoc sections of a (dedented) docstring: ``{title: body}``."""
    doc = inspect.cleandoc(doc or "")
    heads = list(_SECTION.finditer(doc))
    out = {}
    for k, m in enumerate(heads):
        end = heads[k + 1].start() if k + 1 < len(heads) else len(doc)
        out[m.group("title").strip()] = doc[m.end():end]
    return out


def documented_names(body: str) -> set[str]:
    """Names declared in a Parameters-like section: the entries at the section's base indentation,
    ``name : type``, ``name1, name2 : type`` or a bare ``name`` (numpydoc allows the type to be
    omitted), ``*args`` and ``**kwargs`` included."""
    lines = [ln for ln in textwrap.dedent(body).splitlines() if ln.strip()]
    names: set[str] = set()
    for ln in lines:
        if ln[0].isspace():
            continue  # a description line
        head = ln.split(" : ", 1)[0].rstrip(":").strip()
        for part in head.split(","):
            part = part.strip()
            if re.fullmatch(r"\*{0,2}[A-Za-z_][A-Za-z0-9_]*", part):
                names.add(part)
    return names


def returns_value(fun) -> bool:
    """Whether ``fun``'s own body (nested functions and classes excluded) has a ``return`` with a
    value other than ``None``, or a ``yield``."""
    try:
        src = textwrap.dedent(inspect.getsource(fun))
    except (OSError, TypeError):
        return False
    tree = ast.parse(src)
    node = tree.body[0]

    def walk(n, top=True):
        if not top and isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            return False
        if isinstance(n, (ast.Yield, ast.YieldFrom)):
            return True
        if isinstance(n, ast.Return) and n.value is not None and not (
                isinstance(n.value, ast.Constant) and n.value.value is None):
            return True
        return any(walk(c, False) for c in ast.iter_child_nodes(n))

    return walk(node)


def check_function(fun, name: str, skip_first: bool = False) -> list[str]:
    """Problems of one function's docstring (empty: none)."""
    doc = inspect.getdoc(fun)
    if not doc:
        return [f"{name}: no docstring"]
    sec = sections(doc)
    params = documented_names(sec.get("Parameters", "")) | documented_names(sec.get("Other Parameters", ""))
    problems = []
    sig = inspect.signature(fun)
    args = list(sig.parameters.values())
    if skip_first and args:
        args = args[1:]
    for p in args:
        if p.name in ("self", "cls"):
            continue
        want = {inspect.Parameter.VAR_POSITIONAL: "*", inspect.Parameter.VAR_KEYWORD: "**"}.get(p.kind, "") + p.name
        if want not in params:
            problems.append(f"{name}: argument {want!r} not in a Parameters section")
    if returns_value(fun) and not ("Returns" in sec or "Yields" in sec):
        problems.append(f"{name}: returns a value but has no Returns section")
    return problems


def check_class(cls, name: str) -> list[str]:
    """Problems of a class's docstring and of its public methods (defined in the class)."""
    doc = inspect.getdoc(cls)
    if not doc or doc == inspect.getdoc(cls.__mro__[1]) and cls.__doc__ is None:
        return [f"{name}: no docstring"]
    problems = []
    sec = sections(cls.__doc__ or "")
    declared = (documented_names(sec.get("Parameters", "")) | documented_names(sec.get("Attributes", ""))
                | documented_names(sec.get("Other Parameters", "")))
    if dataclasses.is_dataclass(cls):
        for f in dataclasses.fields(cls):
            if not f.name.startswith("_") and f.name not in declared:
                problems.append(f"{name}: field {f.name!r} not in an Attributes or Parameters section")
    elif "__init__" in cls.__dict__ and not issubclass(cls, BaseException):
        init = cls.__dict__["__init__"]
        own = init.__doc__ and "Parameters" in sections(init.__doc__)
        target = init if own else None
        for p in list(inspect.signature(init).parameters.values())[1:]:
            want = {inspect.Parameter.VAR_POSITIONAL: "*", inspect.Parameter.VAR_KEYWORD: "**"}.get(p.kind, "") + p.name
            if target is None and want not in declared:
                problems.append(f"{name}: constructor argument {want!r} not in the class's Parameters section")
        if target is not None:
            problems += check_function(init, f"{name}.__init__")
    for attr, value in cls.__dict__.items():
        if attr.startswith("_"):
            continue
        if isinstance(value, property):
            if not inspect.getdoc(value):
                problems.append(f"{name}.{attr}: property without a docstring")
        elif isinstance(value, (staticmethod, classmethod)):
            problems += check_function(getattr(cls, attr), f"{name}.{attr}")
        elif inspect.isfunction(value):
            problems += check_function(getattr(cls, attr), f"{name}.{attr}")
    return problems


def public_modules(package: str):
    """The package and its public submodules (no path component starting with ``_``)."""
    pkg = importlib.import_module(package)
    yield pkg
    for info in pkgutil.walk_packages(pkg.__path__, package + "."):
        if any(part.startswith("_") for part in info.name.split(".")[1:]):
            continue
        yield importlib.import_module(info.name)


def public_objects(package: str):
    """``(qualified name, object)`` of every public function and class of a package, once each."""
    seen: set[int] = set()
    for mod in public_modules(package):
        names = getattr(mod, "__all__", None)
        if names is None:
            names = [n for n in vars(mod) if not n.startswith("_")]
        for n in names:
            obj = getattr(mod, n)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            if not getattr(obj, "__module__", "").startswith(package) or id(obj) in seen:
                continue
            seen.add(id(obj))
            yield f"{mod.__name__}.{n}", obj


def check_package(package: str) -> list[str]:
    """Every problem found in a package's public API."""
    problems = []
    for name, obj in public_objects(package):
        problems += check_class(obj, name) if inspect.isclass(obj) else check_function(obj, name)
    return problems


@pytest.mark.parametrize("package", PACKAGES)
def test_public_api_is_documented(package):
    problems = check_package(package)
    assert not problems, f"{len(problems)} docstring problems:\n" + "\n".join(problems)


# ---------------------------------------------------------------------------------------------
# the checker itself
# ---------------------------------------------------------------------------------------------


def _good(omega, k: int = 1, *args, **kwargs):
    """A documented function.

    Parameters
    ----------
    omega : array_like, shape (n_omega,)
        Frequencies [rad/s].
    k : int
        A count.
    *args, **kwargs
        Passed on.

    Returns
    -------
    float
    """
    return 1.0


def _undocumented_parameter(omega, tol=1e-3):
    """Misses ``tol``.

    Parameters
    ----------
    omega : array_like
        Frequencies [rad/s].

    Returns
    -------
    float
    """
    return float(tol)


def _no_returns(omega):
    """Returns something without saying so.

    Parameters
    ----------
    omega : array_like
        Frequencies [rad/s].
    """
    def inner():
        return 2.0  # a nested function's return does not count

    return inner()


def _returns_nothing(omega):
    """No result.

    Parameters
    ----------
    omega : array_like
        Frequencies [rad/s].
    """
    def inner():
        return 2.0

    inner()


class _Documented:
    """A class.

    Parameters
    ----------
    a : float
        A value [m].
    """

    def __init__(self, a):
        self.a = a

    def scaled(self, c):
        """``c a``.

        Parameters
        ----------
        c : float
            Factor.

        Returns
        -------
        float
        """
        return c * self.a


class _Undocumented(_Documented):
    """A class whose constructor argument ``b`` and method argument ``d`` are not documented.

    Parameters
    ----------
    a : float
        A value [m].
    """

    def __init__(self, a, b):
        super().__init__(a)
        self.b = b

    def scaled(self, c, d=0.0):  # inherits the base docstring, which lacks ``d``
        return c * self.a + d


@dataclasses.dataclass
class _Fields:
    """A result.

    Attributes
    ----------
    x : float
        A value.
    """

    x: float
    y: float = 0.0


def test_checker_finds_an_undocumented_parameter():
    assert check_function(_good, "good") == []
    assert check_function(_returns_nothing, "returns_nothing") == []
    assert check_function(_undocumented_parameter, "f") == ["f: argument 'tol' not in a Parameters section"]
    assert check_function(_no_returns, "g") == ["g: returns a value but has no Returns section"]
    assert check_function(lambda x: x, "h") == ["h: no docstring"]
    assert check_class(_Documented, "C") == []
    assert set(check_class(_Undocumented, "D")) == {
        "D: constructor argument 'b' not in the class's Parameters section",
        "D.scaled: argument 'd' not in a Parameters section"}
    assert check_class(_Fields, "F") == ["F: field 'y' not in an Attributes or Parameters section"]


def test_section_parser_reads_grouped_and_typed_entries():
    body = sections(_good.__doc__)["Parameters"]
    assert documented_names(body) == {"omega", "k", "*args", "**kwargs"}
    assert set(sections(_good.__doc__)) == {"Parameters", "Returns"}
