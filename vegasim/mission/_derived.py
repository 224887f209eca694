"""Derived mission tables that know their inputs (and refuse to go stale).

A table derived from other mission data (the bending modes, the mass properties, the thrust
table, the Qalpha envelope, the baseline rule) is registered in the mission folder's
``derived.json`` when it is written: what wrote it (``by``: the command or script that
regenerates it), the values of every ``mission.toml`` field it was derived from (as written in the
file, in its units; sources are not inputs), a digest of every input table's data and a digest of
the table itself. :func:`check_derived` recomputes them and raises :class:`StaleError`, one line
naming the table, the changed field (with its old and new values) or the changed file, and the
command that regenerates it. A derived table edited by hand is reported the same way.

Input specifications (``inputs`` of :func:`record`): ``"mission.toml"`` (every section but
``[mission]``), ``"mission.toml[geometry,mass]"`` (those sections), ``"mission.toml[ins.x_ins]"``
(one field; sections and fields mix), a table file name such as ``"thrust.csv"`` (its data
lines: comment lines, which hold units and sources, are not inputs) or ``"stack.csv[x_fwd,E]"``
(those columns of a CSV table only, e.g. to leave out a text column of notes).
"""
from __future__ import annotations

import hashlib
import json
import os
import pathlib
import re
import tempfile
from typing import Iterable, Mapping, Sequence

import pandas as pd

from ._load import MissionError

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

__all__ = ["RECORD", "StaleError", "fingerprint", "record", "check_derived", "derived_tables",
           "write_derived_csv", "read_derived_csv", "data_digest", "columns_digest"]

#: the derivation record in a mission folder
RECORD = "derived.json"
_TOML = re.compile(r"^mission\.toml(?:\[([^\]]*)\])?$")
_COLUMNS = re.compile(r"^(?P<file>[^\[\]]+)\[(?P<cols>[^\]]*)\]$")


class StaleError(MissionError):
    """A derived table whose inputs changed since it was derived (or that was edited)."""


def data_digest(path: pathlib.Path) -> str:
    """SHA-256 (16 hex digits) of a CSV file's data lines (comment and blank lines skipped).

    Parameters
    ----------
    path : pathlib.Path
        The CSV file.

    Returns
    -------
    str
        The first 16 hex digits of the SHA-256 of the stripped data lines, each ended by a
        newline; comment lines (units, sources) do not enter it.

    Raises
    ------
    OSError
        If the file cannot be read.
    """
    h = hashlib.sha256()
    for line in pathlib.Path(path).read_text().splitlines():
        s = line.strip()
        if s and not s.startswith("#"):
            h.update(s.encode() + b"\n")
    return h.hexdigest()[:16]


def columns_digest(path: pathlib.Path, columns: Sequence[str]) -> str | None:
    """SHA-256 (16 hex digits) of the named columns of a CSV table's data.

    Parameters
    ----------
    path : pathlib.Path
        The CSV file (``#`` comment lines and blank lines skipped, the first data line the
        header).
    columns : sequence of str
        The column names to digest, in this order.

    Returns
    -------
    str or None
        The first 16 hex digits of the SHA-256 of the column names and their cells, row by row;
        ``None`` if the file, its data or one of the columns is absent.
    """
    import csv
    import io

    path = pathlib.Path(path)
    if not path.is_file():
        return None
    body = "\n".join(ln for ln in path.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#"))
    rows = list(csv.reader(io.StringIO(body), skipinitialspace=True))
    if not rows:
        return None
    header = [c.strip() for c in rows[0]]
    if any(c not in header for c in columns):
        return None
    idx = [header.index(c) for c in columns]
    h = hashlib.sha256()
    for r in [header] + rows[1:]:
        h.update(",".join(r[i].strip() if i < len(r) else "" for i in idx).encode() + b"\n")
    return h.hexdigest()[:16]


def _toml_fields(folder: pathlib.Path, sections: Sequence[str] | None) -> dict[str, object]:
    path = folder / "mission.toml"
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise MissionError(f"{path}: cannot read: {exc}") from None
    out = {}
    for sec in (sections if sections is not None else sorted(k for k in doc if k != "mission")):
        if "." in sec:  # one field
            name, _, key = sec.partition(".")
            body = doc.get(name)
            entry = body.get(key) if isinstance(body, dict) else None
            out[sec] = [entry.get("value"), entry.get("unit")] if isinstance(entry, dict) else entry
            continue
        body = doc.get(sec)
        if not isinstance(body, dict):
            out[f"{sec}"] = None
            continue
        for key, entry in sorted(body.items()):
            if isinstance(entry, dict):
                out[f"{sec}.{key}"] = [entry.get("value"), entry.get("unit")]
            else:
                out[f"{sec}.{key}"] = entry
    return out


def fingerprint(folder, inputs: Iterable[str]) -> dict[str, object]:
    """The current values of a derived table's inputs.

    Parameters
    ----------
    folder : str or pathlib.Path
        The mission folder.
    inputs : iterable of str
        Input specifications (module docstring): ``"mission.toml"``,
        ``"mission.toml[sec,sec.key]"``, ``"file.csv"`` or ``"file.csv[col,col]"``.

    Returns
    -------
    dict
        ``{"mission.toml:sec.key": [value, unit], "file.csv": digest, "file.csv[cols]": digest}``:
        ``mission.toml`` values as written in the file (in its units, not SI), table digests by
        :func:`data_digest` or :func:`columns_digest`; ``None`` for an absent file, section or
        field.

    Raises
    ------
    MissionError
        If ``mission.toml`` cannot be read or parsed (the message names the file).
    """
    folder = pathlib.Path(folder)
    out: dict[str, object] = {}
    for spec in inputs:
        m = _TOML.match(spec)
        if m:
            secs = None if m.group(1) is None else [s.strip() for s in m.group(1).split(",") if s.strip()]
            out.update({f"mission.toml:{k}": v for k, v in _toml_fields(folder, secs).items()})
        elif _COLUMNS.match(spec):
            mc = _COLUMNS.match(spec)
            cols = [c.strip() for c in mc.group("cols").split(",") if c.strip()]
            out[spec] = columns_digest(folder / mc.group("file").strip(), cols)
        else:
            p = folder / spec
            out[spec] = data_digest(p) if p.is_file() else None
    return out


def _load_record(folder: pathlib.Path) -> dict:
    path = folder / RECORD
    if not path.is_file():
        return {}
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise MissionError(f"{path}: cannot read the derivation record: {exc}") from None
    if not isinstance(doc, dict) or not all(isinstance(v, dict) for v in doc.values()):
        raise MissionError(f"{path}: expected an object of table records")
    return doc


def _atomic_write(path: pathlib.Path, text: str) -> None:
    from .._io import file_mode

    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".part")
    try:
        os.fchmod(fd, file_mode())  # the user's umask, not mkstemp's private 0600
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


def record(folder, table: str, inputs: Sequence[str], by: str) -> None:
    """Register a derived table in the mission folder's :data:`RECORD`.

    Parameters
    ----------
    folder : str or pathlib.Path
        The mission folder; ``derived.json`` in it is rewritten atomically.
    table : str
        File name of the table, in ``folder`` and already written.
    inputs : sequence of str
        Input specifications it was derived from (module docstring).
    by : str
        The command that regenerates it (named by :func:`check_derived` when it is stale).

    Raises
    ------
    MissionError
        If the existing ``derived.json`` cannot be read or is not an object of table records.
    OSError
        If the table does not exist or the record cannot be written.
    """
    folder = pathlib.Path(folder)
    doc = _load_record(folder)
    doc[table] = {"by": by, "inputs": list(inputs), "values": fingerprint(folder, inputs),
                  "digest": data_digest(folder / table)}
    _atomic_write(folder / RECORD, json.dumps(doc, indent=1, sort_keys=True) + "\n")


def derived_tables(folder) -> list[str]:
    """Names of the tables registered in the folder's :data:`RECORD`.

    Parameters
    ----------
    folder : str or pathlib.Path
        The mission folder.

    Returns
    -------
    list of str
        The registered file names, sorted; empty without a ``derived.json``.

    Raises
    ------
    MissionError
        If ``derived.json`` cannot be read or is not an object of table records.
    """
    return sorted(_load_record(pathlib.Path(folder)))


def _show(v) -> str:
    if isinstance(v, list) and len(v) == 2:
        return f"{v[0]} {v[1]}".strip()
    return "absent" if v is None else str(v)


def _derivation_order(doc: Mapping[str, dict]) -> list[str]:
    """Registered tables, each after the registered tables it is derived from (so that the first
    stale table reported is the one to regenerate first), otherwise alphabetical."""
    def base(spec: str) -> str:
        return spec.split("[", 1)[0]

    deps = {n: {base(i) for i in rec.get("inputs", [])} & set(doc) - {n} for n, rec in doc.items()}
    out: list[str] = []
    while len(out) < len(doc):
        ready = sorted(n for n in doc if n not in out and deps[n] <= set(out))
        if not ready:  # a cycle (not written by the library): the rest alphabetically
            ready = sorted(n for n in doc if n not in out)
        out.extend(ready[:1])
    return out


def check_derived(folder, tables: str | Sequence[str] | None = None) -> None:
    """Check that registered derived tables still match their inputs and their own content.

    Parameters
    ----------
    folder : str or pathlib.Path
        The mission folder.
    tables : str or sequence of str, optional
        The tables to check (file names); default every registered table, each after the tables
        it is derived from. A name that is not registered is skipped.

    Raises
    ------
    StaleError
        One line naming the table, the changed ``mission.toml`` field (old and new values) or the
        changed input table, or saying that the table is missing or was edited after it was
        derived, and the command that regenerates it.
    MissionError
        If ``derived.json`` or ``mission.toml`` cannot be read.
    """
    folder = pathlib.Path(folder)
    doc = _load_record(folder)
    names = _derivation_order(doc) if tables is None else ([tables] if isinstance(tables, str) else list(tables))
    for name in names:
        rec = doc.get(name)
        if rec is None:
            continue
        path = folder / name
        fix = f"regenerate it with `{_regenerate_with(folder, rec.get('by'))}`"
        if not path.is_file():
            raise StaleError(f"{path}: derived table is missing; {fix}")
        now = fingerprint(folder, rec.get("inputs", []))
        old = rec.get("values", {})
        for key in sorted(set(now) | set(old)):
            if now.get(key) != old.get(key):
                where = key.split(":", 1)[1] if key.startswith("mission.toml:") else None
                what = (f"field '{where}' of mission.toml changed ({_show(old.get(key))} -> {_show(now.get(key))})"
                        if where else f"input table {key} changed")
                raise StaleError(f"{path}: derived table is stale: {what}; {fix}")
        if data_digest(path) != rec.get("digest"):
            raise StaleError(f"{path}: derived table was edited after it was derived; {fix}")


def _regenerate_with(folder: pathlib.Path, by) -> str:
    """The command recorded for a table, for this folder: a mission copied from another keeps the
    other's records, whose ``python <its folder>/derive_tables.py`` would regenerate the original's
    tables, so it names this folder's own script (when it has one)."""
    if not isinstance(by, str) or not by.strip():
        return "its derivation script"
    words = by.split()
    script = folder / "derive_tables.py"
    if len(words) == 2 and words[0] in ("python", "python3") and words[1].endswith("derive_tables.py") \
            and script.is_file():
        return f"{words[0]} {script}"
    return by


def write_derived_csv(path, df: pd.DataFrame, title: str | Sequence[str], docs: Mapping[str, tuple[str, str]],
                      folder, inputs: Sequence[str], by: str, float_format: str = "%.10g") -> pathlib.Path:
    """Write a derived table with its header lines atomically and :func:`record` it.

    The file holds ``# title`` (one line per string if a sequence), one
    ``# columns [unit]: source`` line per ``docs`` entry, ``# derived by ...`` and the CSV.

    Parameters
    ----------
    path : str or pathlib.Path
        The table file to write (in ``folder``).
    df : pandas.DataFrame
        The table, in the units its ``docs`` lines state (SI for the library's tables).
    title : str or sequence of str
        The title line(s).
    docs : mapping of str to (str, str)
        ``{columns: (unit, source)}``: ``columns`` a column name or a pattern such as
        ``"omega_*"``.
    folder : str or pathlib.Path
        The mission folder holding ``derived.json``.
    inputs : sequence of str
        Input specifications (module docstring).
    by : str
        The command that regenerates the table.
    float_format : str, optional
        ``printf`` format of the numbers (default ``"%.10g"``).

    Returns
    -------
    pathlib.Path
        The written file.

    Raises
    ------
    MissionError
        If the existing ``derived.json`` cannot be read.
    """
    path = pathlib.Path(path)
    titles = [title] if isinstance(title, str) else list(title)
    lines = [f"# {t}" for t in titles] + [f"# {cols} [{unit}]: {src}" for cols, (unit, src) in docs.items()]
    lines.append(f"# derived by `{by}` from {', '.join(inputs)} (record: {RECORD})")
    text = "\n".join(lines) + "\n" + df.to_csv(index=False, float_format=float_format)
    _atomic_write(path, text)
    record(folder, path.name, inputs, by)
    return path


def read_derived_csv(path) -> pd.DataFrame:
    """Read a derived table (``#`` comment lines skipped).

    Parameters
    ----------
    path : str or pathlib.Path
        The CSV file.

    Returns
    -------
    pandas.DataFrame
        Its columns as floats, in the units of the file (SI for the library's tables).

    Raises
    ------
    MissionError
        If the file cannot be read as CSV or holds a non-numeric value (the message names the
        file).
    """
    path = pathlib.Path(path)
    try:
        df = pd.read_csv(path, comment="#")
    except Exception as exc:  # pandas raises several types
        raise MissionError(f"{path}: cannot read CSV: {exc}") from None
    try:
        return df.astype(float)
    except ValueError:
        raise MissionError(f"{path}: non-numeric value in the table") from None
