"""Content digests of the inputs of a flight, and machine-independent names for records.

A campaign record must say what produced it by *content*, not by where the inputs happened
to lie on one machine nor by how their files are written: a gains CSV edited in place, or
another mission folder that is also called ``vv05-like``, must not look like the same input,
and a comment, a source note or a docstring edited must not look like another input. These
helpers give

* :func:`mission_digest`: SHA-256 over the parsed content of every data file of the mission
  (``mission.toml`` without its ``source`` texts, each CSV table's data lines without its
  ``#`` comments, JSON files as parsed values: :func:`content_digest`; the other data files
  of its folder, :func:`mission_files`) and over the loaded SI values and tables (so a Mission
  edited in memory differs too);
* :func:`schedule_digest`: SHA-256 over the numbers of a resolved
  :class:`~vegasim.controller.GainSchedule` (design times, ``v_ng``, gains and filter
  parameters as exact binary doubles), whatever file or function they came from;
* :func:`wind_digest`: SHA-256 over the resolved :class:`~vegasim.environment.Wind` (profile
  altitudes and speeds, turbulence level, gain, ...), so a wind CSV is keyed on its numbers;
* :func:`code_digest`: SHA-256 over the code of the modules a flight runs through (model,
  simulator, trajectory, controller, wind, ...), without their docstrings and comments
  (:func:`source_digest`): records made by other flight code are stale, records made before a
  docstring pass are not;
* :func:`portable_path`: a path relative to the current folder when it lies inside it, else
  its last two components (never a machine's absolute path in a record).

Digests are lowercase hex strings; :data:`SHORT` characters are kept for display.
"""
from __future__ import annotations

import dataclasses
import hashlib
import pathlib
from typing import Any, Iterable

import numpy as np

from .._io import content_digest, portable_path, source_digest

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

__all__ = ["mission_digest", "mission_files", "schedule_digest", "wind_digest", "code_digest", "portable_path",
           "file_digest", "content_digest", "source_digest", "SHORT"]

#: characters of a digest shown in messages
SHORT = 12

#: modules whose source decides the numbers of a flight (a change makes old records stale)
_FLIGHT_MODULES = ("mission/_load", "environment/_atmosphere", "environment/wind/_profile",
                   "environment/wind/_turbulence", "environment/wind/_design", "environment/wind/_spec",
                   "plant/_trajectory", "plant/_model", "plant/_operating_point", "plant/_uncertainty",
                   "plant/_actuation", "controller/_law", "controller/_baseline", "controller/_resolve",
                   "sim/_kernel", "sim/_lanes", "sim/_flight")


def file_digest(path) -> str:
    """SHA-256 of a file's bytes.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    str
        Lowercase hex digest (64 characters).
    """
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def _strings(doc: Any) -> Iterable[str]:
    if isinstance(doc, str):
        yield doc
    elif isinstance(doc, dict):
        for v in doc.values():
            yield from _strings(v)
    elif isinstance(doc, list):
        for v in doc:
            yield from _strings(v)


def mission_files(mission) -> list[pathlib.Path]:
    """The files a mission is made of.

    Parameters
    ----------
    mission : Mission
        The mission (its folder and tables).

    Returns
    -------
    list of pathlib.Path
        Sorted, unique: ``mission.toml``, its tables, any other file named by a string value of
        ``mission.toml``, and every other data file of the folder (e.g. ``baseline_rule.csv``,
        ``derived.json``, read by other modules); not the scripts (``*.py``) nor hidden files.
    """
    folder = pathlib.Path(mission.path)
    files = {folder / "mission.toml"} | {pathlib.Path(t.path) for t in mission.tables.values()}
    if folder.is_dir():
        files |= {f for f in folder.iterdir() if f.is_file() and f.suffix != ".py" and not f.name.startswith(".")}
    toml = folder / "mission.toml"
    if toml.is_file():
        try:
            doc = tomllib.loads(toml.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError):  # loaded once, so this is unlikely
            doc = {}
        for s in _strings(doc):
            if 0 < len(s) < 256 and "\n" not in s:
                f = folder / s
                try:
                    if f.is_file():
                        files.add(f)
                except (OSError, ValueError):  # not a usable path (e.g. an embedded NUL)
                    continue
    return sorted(f for f in files if f.is_file())


def _update(h, obj: Any) -> None:
    """Feed a canonical, type-tagged encoding of ``obj`` (numbers as exact doubles)."""
    if obj is None or isinstance(obj, (bool, np.bool_)):
        h.update(f"<{obj!r}>".encode())
    elif isinstance(obj, (int, np.integer)):
        h.update(f"i{int(obj)};".encode())
    elif isinstance(obj, (float, np.floating)):
        h.update(f"f{float(obj).hex()};".encode())
    elif isinstance(obj, str):
        h.update(f"s{len(obj)}:".encode() + obj.encode())
    elif isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj, dtype=float)
        h.update(f"a{a.shape}:".encode() + a.tobytes())
    elif isinstance(obj, dict) or hasattr(obj, "items"):
        h.update(b"{")
        for k in sorted(obj, key=str):
            _update(h, str(k))
            _update(h, obj[k])
        h.update(b"}")
    elif isinstance(obj, (list, tuple)):
        h.update(b"[")
        for v in obj:
            _update(h, v)
        h.update(b"]")
    elif dataclasses.is_dataclass(obj):
        h.update(f"D{type(obj).__name__}(".encode())
        for f in dataclasses.fields(obj):
            # labels and free text (a profile's name, a CSV's path in its source) are not content
            if f.name in ("name", "source", "path", "_cache", "sources", "description", "units", "meta"):
                continue
            _update(h, f.name)
            _update(h, getattr(obj, f.name))
        h.update(b")")
    else:
        h.update(f"r{obj!r};".encode())


def _digest(*objs) -> str:
    h = hashlib.sha256()
    for o in objs:
        _update(h, o)
    return h.hexdigest()


#: files of a mission folder that are bookkeeping, not data a flight reads: the derivation record
#: (which inputs each derived table came from; the tables themselves are digested)
_NOT_CONTENT = ("derived.json",)


def mission_digest(mission) -> str:
    """Digest of a mission by content.

    Parameters
    ----------
    mission : Mission
        The mission.

    Returns
    -------
    str
        Lowercase hex SHA-256 over every data file of its folder by what it says
        (:func:`vegasim._io.content_digest`: a comment or a source note edited keeps it; by file
        name within the folder; not the derivation record ``derived.json``) and its loaded
        values and tables. Cached on the Mission.
    """
    cache = getattr(mission, "_cache", None)
    if cache is not None and ("provenance", "digest") in cache:
        return cache[("provenance", "digest")]
    files = {f.name: content_digest(f) for f in mission_files(mission) if f.name not in _NOT_CONTENT}
    tables = {k: dict(t.columns) for k, t in mission.tables.items()}
    d = _digest(files, dict(mission.values), tables, int(mission.n_modes))
    if cache is not None:
        cache[("provenance", "digest")] = d
    return d


def schedule_digest(schedule) -> str:
    """Digest of a gain schedule's numbers.

    Parameters
    ----------
    schedule : GainSchedule
        A resolved schedule.

    Returns
    -------
    str
        Lowercase hex SHA-256 over ``t``, ``v_ng``, the gains and the filter parameters (exact
        binary doubles), whatever file or function they came from.
    """
    return _digest(np.asarray(schedule.t, float), np.asarray(schedule.v_ng, float),
                   np.asarray(schedule.table(), float))


def wind_digest(spec) -> str:
    """Digest of the wind a spec resolves to (:func:`vegasim.environment.make_wind`).

    Parameters
    ----------
    spec : object
        A wind spec (None, a name, a CSV path, ``"<profile>+<level>"``, ...).

    Returns
    -------
    str
        Lowercase hex SHA-256 over the profile numbers, the turbulence level and the other
        settings; a CSV file is keyed on its numbers, not its path.

    Raises
    ------
    vegasim.environment.WindError
        A bad spec (it resolves the spec).
    """
    from ..environment.wind import make_wind

    return _digest(make_wind(spec))


def code_digest() -> str:
    """Digest of the code of the modules a flight runs through.

    Returns
    -------
    str
        Lowercase hex SHA-256 over the code of the model, trajectory, controller, wind and
        simulator modules without their docstrings and comments
        (:func:`vegasim._io.source_digest`; cached per process): records made by other flight
        code are stale, records made before a docstring pass are not.
    """
    global _CODE
    if _CODE is None:
        root = pathlib.Path(__file__).resolve().parent.parent  # the vegasim package
        _CODE = _digest({m: source_digest(root / f"{m}.py") for m in _FLIGHT_MODULES})
    return _CODE


_CODE: str | None = None
