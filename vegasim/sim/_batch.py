"""Campaigns of closed-loop flights on several cores, append-only and resumable.

:func:`run_batch` runs :func:`vegasim.sim.simulate` for a list of cases on a
process pool (or a ``dask.distributed.Client``), in chunks, with a tqdm progress bar.
Every case is checked before anything runs or is written (keys, flags, wind). With ``out``
every finished run is appended at once to a JSONL file (one line: index, case key, status,
t_end, metrics, inputs, provenance, error), so a crash loses nothing, and at the end the
records are also written as a table, ``runs.parquet`` (one row per run, see
:func:`records_frame`).

Resume. A restart with the same ``out`` skips the cases already recorded (``ok``,
``diverged``, ``numerical``; failed cases are retried). The case key is a digest of the
*content* of every input of the run: the case (flags, seed, options), the wind it resolves
to (a CSV by its numbers), the controller's numbers, the mission's files and values, and the
flight code (:func:`vegasim.sim.mission_digest` and the other digests). A record whose key
differs from the case at its index was made from other inputs: the batch refuses to resume
onto it (one-line ``ValueError``), so results of two inputs never mix.

Damaged files. :func:`read_records` never modifies the file. A last line cut by an
interrupted write (no final newline, not valid JSON) is ignored and its run is redone; the
resumed batch then appends a newline and a marker ``{"torn": <line>, ...}`` so that the cut
line stays recognised as such. Any other line that is not a valid record (not JSON, not an
object, a missing or ill-typed field) is reported with its line number
(:class:`RecordsError`); the user decides what to do with it.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import pathlib
import sys
from concurrent.futures import as_completed
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from ..controller import resolve_controller
from ..mission import FLAGS, Mission, load_mission
from ..plant import ACTUATION_FLAGS, check_delta
from ._flight import FlightResult, portable_wind, simulate
from ._kernel import N_SUB, flight_kernel
from ._provenance import SHORT, code_digest, mission_digest, portable_path, schedule_digest, wind_digest

__all__ = ["load_runs", "run_batch", "CaseRecord", "read_records", "scan_records", "records_frame", "RecordsError",
           "RecordScan", "CASE_KEYS", "DONE_STATUSES", "STATUSES", "METRIC_COLUMNS"]

#: keys a case dict may hold (passed to :func:`~vegasim.sim.simulate`)
CASE_KEYS = ("delta", "wind", "seed", "modes", "dt", "t_end", "t0", "noise", "freeze_t", "x0", "backend")
#: statuses of a record; the first three are final (a resume does not re-run them)
STATUSES = ("ok", "diverged", "numerical", "error")
DONE_STATUSES = ("ok", "diverged", "numerical")
#: metric columns of :func:`records_frame` (the metrics of :func:`~vegasim.sim.simulate`)
METRIC_COLUMNS = tuple(f"{s}_{n}" for s in ("Qalpha", "beta", "psi_e", "z", "z_dot") for n in ("inf", "rms")) + (
    "qalpha_margin", "z_ok", "z_dot_ok", "beta_ok", "qalpha_ok")
_CHECKS = ("z_ok", "z_dot_ok", "beta_ok", "qalpha_ok")
#: at most this many bad lines are listed in a :class:`RecordsError` message
_MAX_LISTED = 5

_WORKER_CACHE: dict = {}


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


def write_parquet(path, records: Sequence[Mapping]) -> pathlib.Path:
    """Write :func:`records_frame` of ``records`` as a parquet table (pyarrow), atomically.

    Parameters
    ----------
    path : path-like
        The ``.parquet`` file.
    records : sequence of mapping
        Records as :func:`read_records` gives them (object columns are written as JSON text).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    from .._io import atomic_path

    df = records_frame(records)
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


def _check_case(i: int, case) -> dict:
    if not isinstance(case, Mapping):
        raise TypeError(f"case {i}: must be a dict, got {type(case).__name__}")
    bad = set(case) - set(CASE_KEYS)
    if bad:
        raise ValueError(f"case {i}: unknown key(s) {sorted(bad)}; valid: {', '.join(CASE_KEYS)}")
    c = dict(case)
    c.setdefault("seed", i)  # reproducible by default: seed = case index
    try:
        c["delta"] = check_delta(c.get("delta"))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"case {i}: {exc}") from None
    return c


def _case_key(case: Mapping, wind: str, controller: str, mission: str, code: str) -> str:
    """Digest of one run's inputs by content (the wind, controller and mission as digests)."""
    c = {k: v for k, v in case.items() if k != "wind"}
    blob = json.dumps({"case": c, "wind": wind, "controller": controller, "mission": mission, "code": code},
                      sort_keys=True, default=_json_default)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _worker_run(mission_path: str, controller, cases: list[tuple[int, dict]], keep_history: bool):
    """Run a chunk of cases in a worker; never raises."""
    m = _WORKER_CACHE.get(("m", mission_path))
    if m is None:
        m = _WORKER_CACHE[("m", mission_path)] = load_mission(mission_path)
    out = []
    for i, case in cases:
        try:
            r = simulate(m, controller, _history=keep_history, **case)
            out.append((i, r, None))
        except Exception as exc:  # recorded, never stops the batch
            msg = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
            out.append((i, None, msg))
    return out


def _portable_case(case: Mapping) -> dict:
    c = json.loads(json.dumps(dict(case), default=_json_default))
    if "wind" in case:
        c["wind"] = portable_wind(case["wind"])
    return c


def _record(i: int, key: str, r: FlightResult | None, err: str | None, case: dict, cname: str,
            prov: dict) -> dict:
    if r is not None:
        return {"index": i, "key": key, "status": r.status, "t_end": r.t_end, "metrics": r.metrics,
                "inputs": r.inputs(), "provenance": prov, "error": None, "note": r.note or None}
    return {"index": i, "key": key, "status": "error", "t_end": math.nan, "metrics": {},
            "inputs": {"case": _portable_case(case), "controller": cname}, "provenance": prov, "error": err}


def run_batch(mission: Mission | str, cases: Sequence[Mapping[str, Any]], controller="baseline", workers: int = 2,
              progress: bool = True, out=None, client=None, keep_history: bool = False,
              chunk: int | None = None, _check_only: bool = False) -> list:
    """Run one flight per case, in parallel; results in the order of ``cases``.

    Parameters
    ----------
    mission : Mission or str
        The mission, or a mission name or folder (the workers load it by path).
    cases : sequence of mapping
        Dicts with keys among :data:`CASE_KEYS` (``delta``, ``wind``, ``seed``, ...); a case
        without ``seed`` gets its index as seed. Every case is checked (keys, flag names and
        values, wind) before anything runs or is written.
    controller : str or GainSchedule
        As in :func:`~vegasim.sim.simulate` (the same for all cases).
    workers : int
        Processes (``1`` runs in this process); at least 1.
    progress : bool
        Show a tqdm progress bar.
    out : path-like, optional
        Directory (writes ``runs.jsonl`` and ``runs.parquet`` in it) or ``.jsonl`` path (the
        table goes next to it, ``.parquet`` suffix); records are appended as runs finish and
        cases already recorded with the same content key are skipped.
    client : dask.distributed.Client, optional
        Chunks are submitted to it instead of a local process pool.
    keep_history : bool
        Keep each run's history DataFrame (memory grows with the run count: for a flight's
        size see docs/benchmarks.md).
    chunk : int, optional
        Cases per task (default: about 8 tasks per worker, at most 16 cases).
    _check_only : bool
        Internal (:func:`vegasim.sim.run_campaign`): check the inputs and the records of
        ``out``, run and write nothing, and return the resumed records (None elsewhere).

    Returns
    -------
    list
        One item per case: a :class:`~vegasim.sim.FlightResult` (run now; its
        ``history`` is None unless ``keep_history``) or a :class:`CaseRecord` (resumed
        from ``out``, or ``status == "error"`` with the error message).

    Raises
    ------
    ValueError
        A bad case (naming its index), ``workers < 1``, an ``out`` that is not a writable
        folder, records in ``out`` made from other inputs, or lines of ``out`` that are not
        records (:class:`RecordsError`).
    TypeError
        A case that is not a mapping.

    Notes
    -----
    Runs are independent and seeded: the results do not depend on ``workers``, ``chunk`` or
    ``client``.
    """
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1):
        raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
    m = load_mission(mission) if isinstance(mission, (str, os.PathLike)) else mission
    mpath = str(m.path)
    # forked workers inherit this (with its trajectory/schedule caches): no per-worker re-computation
    _WORKER_CACHE[("m", mpath)] = m
    # resolve once here (baseline design, CSV read): a bad controller fails the call, not each case
    controller, cname = resolve_controller(m, controller)
    cases = [_check_case(i, c) for i, c in enumerate(cases)]
    winds: dict[str, str] = {}
    wkeys = []
    for i, c in enumerate(cases):
        spec = json.dumps(c.get("wind"), sort_keys=True, default=_json_default)
        if spec not in winds:
            try:
                winds[spec] = wind_digest(c.get("wind"))
            except ValueError as exc:
                raise ValueError(f"case {i}: {exc}") from None
        wkeys.append(winds[spec])
    mdig, cdig, code = mission_digest(m), schedule_digest(controller), code_digest()
    keys = [_case_key(c, w, cdig, mdig, code) for c, w in zip(cases, wkeys)]
    results: list = [None] * len(cases)
    jpath = _jsonl_path(out) if out is not None else None
    scan = None
    if jpath is not None:
        from .._io import check_out_dir

        check_out_dir(jpath.parent, flag="out", files=(jpath.name, jpath.with_suffix(".parquet").name))
        scan = scan_records(jpath)
        if scan.problems:
            raise RecordsError(scan.message())
        for rec, ln in zip(scan.records, scan.lines):
            i = rec["index"]
            if i >= len(cases):
                raise ValueError(f"{jpath}: line {ln}: record of case {i}, but this batch has {len(cases)} cases: "
                                 "these records belong to another batch; use another out folder "
                                 "(the file was left unchanged)")
            if rec["key"] != keys[i]:
                raise ValueError(f"{jpath}: line {ln}: case {i} was recorded from other inputs (mission, "
                                 "controller, wind, case options or flight code differ); resuming would mix "
                                 "results: use another out folder (the file was left unchanged)")
            if rec["status"] in DONE_STATUSES:
                results[i] = CaseRecord(i, rec["status"], rec["t_end"], rec["metrics"], rec["inputs"])
    if _check_only:  # run_campaign: inputs and records checked, nothing run or written
        return results
    prov = {"mission": m.name, "mission_path": portable_path(m.path), "controller": cname,
            "mission_digest": mdig[:SHORT * 2], "controller_digest": cdig[:SHORT * 2], "code_digest": code[:SHORT * 2]}
    todo = [i for i in range(len(cases)) if results[i] is None]
    nworkers = int(workers)
    size = chunk or max(1, min(16, math.ceil(len(todo) / (8 * nworkers)))) if todo else 1
    chunks = [[(i, cases[i]) for i in todo[j:j + size]] for j in range(0, len(todo), size)]

    if todo and client is None:  # build/load the kernels once here; forked workers inherit them
        for kk in {(cases[i].get("modes", 2), cases[i].get("dt")) for i in todo}:
            try:
                T = 1.0 / m.value("controller", "rate")
                n_sub = N_SUB if kk[1] is None else max(1, int(math.ceil(T / kk[1] - 1e-9)))
                flight_kernel(int(kk[0]), T, n_sub, "auto")
            except Exception:  # reported per case by the workers
                pass
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(cases), initial=len(cases) - len(todo), desc="flights", unit="run", file=sys.stderr)
    fh = None

    def collect(items):
        nonlocal fh
        for i, r, err in items:
            results[i] = r if r is not None else CaseRecord(i, "error", math.nan, {}, {"case": cases[i]}, err)
            if jpath is not None:
                if fh is None:
                    fh = open(jpath, "a")
                    if scan.ends_open:  # close the cut line; mark it so that it stays recognised
                        note = {"torn": scan.torn, "note": f"line {scan.torn} was cut by an interrupted write "
                                "(left as is); its run was redone"} if scan.torn else None
                        fh.write("\n" + (json.dumps(note) + "\n" if note else ""))
                p = dict(prov, wind_digest=wkeys[i][:SHORT * 2])
                fh.write(json.dumps(_record(i, keys[i], r, err, cases[i], cname, p), default=_json_default) + "\n")
                fh.flush()
            if bar is not None:
                bar.update(1)

    finished = False
    try:
        if client is not None:
            from dask.distributed import as_completed as dask_completed

            futs = [client.submit(_worker_run, mpath, controller, c, keep_history, pure=False) for c in chunks]
            for f in dask_completed(futs):
                collect(f.result())
        elif nworkers == 1 or len(chunks) <= 1:
            for c in chunks:
                collect(_worker_run(mpath, controller, c, keep_history))
        else:
            from synthesis._parallel import process_pool

            with process_pool(nworkers) as ex:
                futs = {ex.submit(_worker_run, mpath, controller, c, keep_history): c for c in chunks}
                for f in as_completed(futs):
                    try:
                        collect(f.result())
                    except Exception as exc:  # a crashed worker: record its cases as errors
                        msg = f"worker failed: {type(exc).__name__}: {exc}".splitlines()[0]
                        collect([(i, None, msg) for i, _ in futs[f]])
        finished = True
    finally:
        if fh is not None:
            fh.close()
        if bar is not None:
            bar.close()
        if jpath is not None and not finished:  # interrupted: still leave the table of what is recorded
            try:
                write_parquet(jpath.with_suffix(".parquet"), read_records(jpath, errors="skip"))
            except Exception:  # best effort only: the JSONL records are the reference
                pass
    if jpath is not None:
        write_parquet(jpath.with_suffix(".parquet"), read_records(jpath))
    return results
