"""Campaign records: the append-only JSONL file of a batch, read without ever being changed,
and its table ``runs.parquet``.

A record is one JSON line per finished run: index, case key, status, t_end, metrics, inputs,
provenance, error (written by :func:`vegasim.sim.run_batch`). :func:`records_frame` turns
records into one row per run; :func:`write_parquet` writes them as a table; :func:`load_runs`
reads a campaign folder.

Damaged files. :func:`read_records` never modifies the file. A last line cut by an
interrupted write (no final newline, not valid JSON) is ignored and its run is redone; the
resumed batch then appends a newline and a marker ``{"torn": <line>, ...}`` so that the cut
line stays recognised as such. Any other line that is not a valid record (not JSON, not an
object, a missing or ill-typed field) is reported with its line number
(:class:`RecordsError`); the user decides what to do with it.
"""
from __future__ import annotations

import json
import math
import pathlib
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import pandas as pd

from ..mission import FLAGS
from ..plant import ACTUATION_FLAGS

__all__ = ["load_runs", "CaseRecord", "read_records", "scan_records", "records_frame", "write_parquet",
           "RecordsError", "RecordScan", "DONE_STATUSES", "STATUSES", "METRIC_COLUMNS"]

#: statuses of a record; the first three are final (a resume does not re-run them)
STATUSES = ("ok", "diverged", "numerical", "error")
DONE_STATUSES = ("ok", "diverged", "numerical")
#: metric columns of :func:`records_frame` (the metrics of :func:`~vegasim.sim.simulate`)
METRIC_COLUMNS = tuple(f"{s}_{n}" for s in ("Qalpha", "beta", "psi_e", "z", "z_dot") for n in ("inf", "rms")) + (
    "qalpha_margin", "z_ok", "z_dot_ok", "beta_ok", "qalpha_ok")
_CHECKS = ("z_ok", "z_dot_ok", "beta_ok", "qalpha_ok")
#: at most this many bad lines are listed in a :class:`RecordsError` message
_MAX_LISTED = 5


class RecordsError(ValueError):
    """A campaign JSONL file holds lines that are not records.

    The message lists them by line number; the file is never modified.
    """


@dataclass(frozen=True)
class CaseRecord:
    """A case that was not (re)run here: resumed from the JSONL file, or failed.

    Parameters
    ----------
    index : int
        The case's index in the batch.
    status : str
        ``"ok"``/``"diverged"``/``"numerical"`` (resumed) or ``"error"``.
    t_end : float
        Last simulated time [s] (NaN for an error).
    metrics : dict
        The run's metrics (:class:`FlightResult`; empty for an error).
    inputs : dict
        The run's inputs as recorded.
    error : str or None
        The exception's one-line message (``"error"`` only).
    history : None
        Always None (no history is recorded).
    """

    index: int
    status: str
    t_end: float
    metrics: dict
    inputs: dict
    error: str | None = None
    history: None = field(default=None, repr=False)


@dataclass(frozen=True)
class RecordScan:
    """What :func:`scan_records` found in a JSONL file.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    records : list of dict
        The valid records, in file order.
    lines : list of int
        Line number (1-based) of each record.
    problems : list of tuple
        ``(line, reason)`` of every line that is not a record.
    torn : int or None
        Line number of a last line cut by an interrupted write (ignored, to be re-run), or None.
    ends_open : bool
        The file does not end with a newline (a resume closes the line first).
    """

    path: pathlib.Path
    records: list
    lines: list
    problems: list
    torn: int | None
    ends_open: bool

    def message(self) -> str:
        """One line listing the problems.

        Returns
        -------
        str
            The file, the number of bad lines, the first :data:`_MAX_LISTED` by line number and
            reason, and what to do.
        """
        shown = "; ".join(f"line {ln}: {why}" for ln, why in self.problems[:_MAX_LISTED])
        more = len(self.problems) - _MAX_LISTED
        return (f"{self.path}: {len(self.problems)} line(s) are not campaign records: {shown}"
                + (f"; and {more} more" if more > 0 else "")
                + " (the file was left unchanged: fix or delete those lines, or use another folder)")


def _json_default(o):
    """numpy scalars/arrays and other objects in records: numbers and lists where possible."""
    if hasattr(o, "tolist"):
        return o.tolist()
    return repr(o)


def _jsonl_path(out, create: bool = False) -> pathlib.Path:
    p = pathlib.Path(out)
    if p.suffix != ".jsonl":
        p = p / "runs.jsonl"
    if create:
        p.parent.mkdir(parents=True, exist_ok=True)
    return p


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _record_problem(rec) -> str | None:
    """Why ``rec`` (a decoded JSON value) is not a record, or None."""
    if not isinstance(rec, dict):
        kind = {list: "an array", str: "a string", bool: "a boolean", type(None): "null"}.get(type(rec), "a number")
        return f"not a record (JSON {kind})"
    i = rec.get("index")
    if not (isinstance(i, int) and not isinstance(i, bool) and i >= 0):
        return f"field 'index' must be a non-negative integer, got {str(json.dumps(i))[:40]}"
    if not isinstance(rec.get("key"), str):
        return "field 'key' missing or not a string"
    st = rec.get("status")
    if st not in STATUSES:
        return f"field 'status' must be one of {', '.join(STATUSES)}, got {str(json.dumps(st))[:40]}"
    if "t_end" not in rec or not (rec["t_end"] is None or _number(rec["t_end"])):
        return "field 't_end' missing or not a number"
    met = rec.get("metrics")
    if not isinstance(met, dict):
        return "field 'metrics' missing or not an object"
    bad = [k for k, v in met.items() if not (v is None or isinstance(v, (bool, int, float)))]
    if bad:
        return f"metric '{str(bad[0])[:40]}' is not a number"
    if st in DONE_STATUSES and not met:
        return f"a '{st}' record without metrics"
    if not isinstance(rec.get("inputs"), dict):
        return "field 'inputs' missing or not an object"
    if not (rec.get("error") is None or isinstance(rec.get("error"), str)):
        return "field 'error' must be a string or null"
    return None


def _is_marker(obj) -> bool:
    return isinstance(obj, dict) and set(obj) == {"torn", "note"} and isinstance(obj["torn"], int) \
        and not isinstance(obj["torn"], bool)


def scan_records(path) -> RecordScan:
    """Read a campaign JSONL file (or the ``runs.jsonl`` of a folder) without judging it.

    Parameters
    ----------
    path : path-like
        A ``.jsonl`` file, or a folder holding ``runs.jsonl``.

    Returns
    -------
    RecordScan
        The records and the problems; a missing file is an empty scan. Never writes.

    Raises
    ------
    RecordsError
        The file exists but cannot be read.
    """
    p = _jsonl_path(path)
    if not p.is_file():
        return RecordScan(p, [], [], [], None, False)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise RecordsError(f"{p}: cannot read ({exc.strerror or type(exc).__name__})") from None
    ends_open = bool(data) and not data.endswith(b"\n")
    raw = data.split(b"\n")
    if not ends_open:
        raw = raw[:-1]  # the empty piece after the final newline
    parsed: list[tuple[int, Any, str | None]] = []  # (line, value, decode problem)
    for ln, b in enumerate(raw, start=1):
        if not b.strip():
            continue
        try:
            parsed.append((ln, json.loads(b.decode("utf-8")), None))
        except UnicodeDecodeError:
            parsed.append((ln, None, "not UTF-8 text"))
        except (json.JSONDecodeError, RecursionError):
            parsed.append((ln, None, "not valid JSON"))
    markers = {obj["torn"] for _, obj, err in parsed if err is None and _is_marker(obj)}
    recs, lines, problems, torn = [], [], [], None
    for k, (ln, obj, err) in enumerate(parsed):
        if err is not None:
            if ln in markers:
                continue  # a line cut by an interrupted write, already marked by a resume
            if ends_open and ln == len(raw):
                torn = ln  # the last line, cut by an interrupted write
                continue
            problems.append((ln, err))
            continue
        if _is_marker(obj):
            continue
        why = _record_problem(obj)
        if why is not None:
            problems.append((ln, why))
            continue
        recs.append(obj)
        lines.append(ln)
    return RecordScan(p, recs, lines, problems, torn, ends_open)


def read_records(path, errors: str = "raise") -> list[dict]:
    """Records of a campaign JSONL file (or of the ``runs.jsonl`` in a folder), in file order.

    A last line cut by an interrupted write is ignored. The file is never modified.

    Parameters
    ----------
    path : path-like
        A ``.jsonl`` file, or a folder holding ``runs.jsonl``.
    errors : {"raise", "skip"}
        A line that is not a record raises (naming its line number) or is skipped.

    Returns
    -------
    list of dict
        The records (``[]`` for a missing file).

    Raises
    ------
    RecordsError
        ``errors="raise"`` and a line is not a record.
    ValueError
        ``errors`` is neither ``"raise"`` nor ``"skip"``.
    """
    if errors not in ("raise", "skip"):
        raise ValueError(f"errors must be 'raise' or 'skip', got {errors!r}")
    scan = scan_records(path)
    if scan.problems and errors == "raise":
        raise RecordsError(scan.message())
    return scan.records


def records_frame(records: Sequence[Mapping]) -> pd.DataFrame:
    """Records as a table: one row per run, indexed by the case index (the last record wins).

    Parameters
    ----------
    records : sequence of mapping
        Records as :func:`read_records` gives them.

    Returns
    -------
    pandas.DataFrame
        Empty without records. Columns: ``status, t_end, error, note, seed, wind``, every
        metric (:data:`METRIC_COLUMNS`: indicators, ``qalpha_margin`` and the Table 2 checks,
        NaN/NA for runs without metrics), ``delta_<flag>`` for every flag of Table 1 and the
        actuation flags (0 = nominal), then ``controller, mission, modes, dt`` and the content
        digests when the records carry them. SI units (Pa rad, rad, m, m/s, s).
    """
    rows = []
    for r in records:
        inp = r.get("inputs") or {}
        case = inp.get("case") or {}
        opts = inp.get("options") or {}
        prov = r.get("provenance") or {}
        row = {"index": r.get("index"), "status": r.get("status"), "t_end": r.get("t_end"), "error": r.get("error"),
               "note": r.get("note"), "seed": inp.get("seed", case.get("seed"))}
        wind = inp.get("wind", case.get("wind"))
        row["wind"] = wind if wind is None or isinstance(wind, str) else json.dumps(wind, sort_keys=True)
        met = r.get("metrics") or {}
        row.update({k: met.get(k) for k in METRIC_COLUMNS})
        row.update({k: v for k, v in met.items() if k not in row})
        delta = inp.get("delta") or case.get("delta") or {}
        row.update({f"delta_{f}": float(delta.get(f, 0.0)) for f in FLAGS + ACTUATION_FLAGS})
        row["controller"] = inp.get("controller", prov.get("controller"))
        row["mission"] = prov.get("mission", opts.get("mission"))
        for k in ("modes", "dt"):
            row[k] = opts.get(k, case.get(k))
        for k in ("mission_digest", "controller_digest", "wind_digest", "code_digest"):
            if k in prov:
                row[k] = prov[k]
        rows.append(row)
    df = pd.DataFrame(rows)
    if df.empty:
        return df
    df = df.sort_values("index", kind="stable").drop_duplicates("index", keep="last").set_index("index")
    for k in METRIC_COLUMNS[:-4] + ("t_end",):
        df[k] = pd.to_numeric(df[k], errors="coerce").astype(float)
    for k in _CHECKS:
        df[k] = df[k].astype("boolean")
    return df


def write_parquet(path, records: Sequence[Mapping] | None = None, *, frame: pd.DataFrame | None = None) -> pathlib.Path:
    """Write :func:`records_frame` of ``records`` as a parquet table (pyarrow), atomically.

    Parameters
    ----------
    path : path-like
        The ``.parquet`` file.
    records : sequence of mapping, optional
        Records as :func:`read_records` gives them (object columns are written as JSON text).
    frame : pandas.DataFrame, optional
        Their :func:`records_frame` when the caller has it already (instead of ``records``; not
        modified).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    from .._io import atomic_path

    if (records is None) == (frame is None):
        raise TypeError("write_parquet: give records or frame (one of them)")
    df = records_frame(records) if frame is None else frame
    if not df.empty:
        df = df.reset_index()
        for c in df.columns:  # mixed or object columns as text, so pyarrow gets one type each
            if df[c].dtype == object:
                df[c] = df[c].map(lambda v: None if v is None or (isinstance(v, float) and math.isnan(v))
                                  else (v if isinstance(v, str) else json.dumps(v)))
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, engine="pyarrow", index=False)
    return pathlib.Path(path)


def load_runs(folder) -> pd.DataFrame:
    """The runs of a campaign folder as :func:`records_frame` gives them, indexed by case index.

    From ``runs.jsonl`` (the resumable record) when the folder has one, else from the table
    ``runs.parquet`` (a bundled campaign keeps only the table: the record file is not versioned).
    Read from the table, columns that held objects come back as their JSON text.

    Parameters
    ----------
    folder : path-like
        A campaign folder.

    Returns
    -------
    pandas.DataFrame
        One row per run (empty if the folder holds neither file).

    Raises
    ------
    RecordsError
        A damaged ``runs.jsonl`` (:func:`read_records`).
    """
    folder = pathlib.Path(folder)
    if (folder / "runs.jsonl").is_file():
        return records_frame(read_records(folder))
    if (folder / "runs.parquet").is_file():
        df = pd.read_parquet(folder / "runs.parquet", engine="pyarrow")
        return df.set_index("index") if "index" in df.columns else df
    return records_frame([])
