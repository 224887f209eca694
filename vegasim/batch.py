"""Campaigns of closed-loop flights on several cores, append-only and resumable.

:func:`run_batch` runs :func:`vegasim.simulation.simulate` for a list of cases on a
process pool (or a ``dask.distributed.Client``), in chunks, with a tqdm progress bar.
With ``out`` every finished run is appended at once to a JSONL file (one line: index,
case key, status, t_end, metrics, inputs, error), so a crash loses nothing; a restart
with the same ``out`` skips the cases already recorded (``ok``/``diverged``; failed
cases are retried). A failing case is recorded with its error and never stops the batch.
"""
from __future__ import annotations

import hashlib
import json
import math
import multiprocessing as mp
import os
import pathlib
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from .mission import Mission, load_mission
from .simulation import N_SUB, FlightResult, flight_kernel, resolve_controller, simulate

__all__ = ["run_batch", "CaseRecord", "read_records", "CASE_KEYS"]

#: keys a case dict may hold (passed to :func:`~vegasim.simulation.simulate`)
CASE_KEYS = ("delta", "wind", "seed", "modes", "dt", "t_end", "t0", "noise", "freeze_t", "x0", "backend")

_WORKER_CACHE: dict = {}


@dataclass(frozen=True)
class CaseRecord:
    """A case that was not (re)run here: resumed from the JSONL file, or failed.

    ``status`` is ``"ok"``/``"diverged"`` (resumed) or ``"error"`` (with ``error``, the
    exception's one-line message); ``history`` is None.
    """

    index: int
    status: str
    t_end: float
    metrics: dict
    inputs: dict
    error: str | None = None
    history: None = field(default=None, repr=False)


def _json_default(o):
    """numpy scalars/arrays and other objects in records: numbers and lists where possible."""
    if hasattr(o, "tolist"):
        return o.tolist()
    return repr(o)


def _case_key(case: Mapping, controller_name: str) -> str:
    blob = json.dumps({"case": case, "controller": controller_name}, sort_keys=True, default=_json_default)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _jsonl_path(out) -> pathlib.Path:
    p = pathlib.Path(out)
    if p.suffix == ".jsonl":
        p.parent.mkdir(parents=True, exist_ok=True)
        return p
    p.mkdir(parents=True, exist_ok=True)
    return p / "runs.jsonl"


def read_records(path) -> list[dict]:
    """Records of a campaign JSONL file (a truncated last line, e.g. after a crash, is ignored)."""
    p = _jsonl_path(path) if not str(path).endswith(".jsonl") else pathlib.Path(path)
    if not p.is_file():
        return []
    recs = []
    with open(p) as fh:
        for line in fh:
            try:
                recs.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return recs


def _check_case(i: int, case) -> dict:
    if not isinstance(case, Mapping):
        raise TypeError(f"case {i}: must be a dict, got {type(case).__name__}")
    bad = set(case) - set(CASE_KEYS)
    if bad:
        raise ValueError(f"case {i}: unknown key(s) {sorted(bad)}; valid: {', '.join(CASE_KEYS)}")
    c = dict(case)
    c.setdefault("seed", i)  # reproducible by default: seed = case index
    return c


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


def _record(i: int, key: str, r: FlightResult | None, err: str | None, case: dict, cname: str) -> dict:
    if r is not None:
        return {"index": i, "key": key, "status": r.status, "t_end": r.t_end, "metrics": r.metrics,
                "inputs": r.inputs(), "error": None}
    return {"index": i, "key": key, "status": "error", "t_end": math.nan, "metrics": {},
            "inputs": {"case": json.loads(json.dumps(case, default=_json_default)), "controller": cname}, "error": err}


def run_batch(mission: Mission | str, cases: Sequence[Mapping[str, Any]], controller="baseline", workers: int = 2,
              progress: bool = True, out=None, client=None, keep_history: bool = False,
              chunk: int | None = None) -> list:
    """Run one flight per case, in parallel; results in the order of ``cases``.

    Parameters
    ----------
    mission : Mission or mission name/path (the workers load it by path).
    cases : dicts with keys among :data:`CASE_KEYS` (``delta``, ``wind``, ``seed``, ...);
        a case without ``seed`` gets its index as seed.
    controller : as in :func:`~vegasim.simulation.simulate` (same for all cases).
    workers : processes (``1`` runs in this process).
    progress : show a tqdm progress bar.
    out : directory (writes ``runs.jsonl`` in it) or ``.jsonl`` path; records are appended
        as runs finish and cases already recorded (same index and case key) are skipped.
    client : optional ``dask.distributed.Client``; chunks are submitted to it instead.
    keep_history : keep each run's history DataFrame (memory: about 0.7 MB per flight).
    chunk : cases per task (default: about 8 tasks per worker).

    Returns
    -------
    list
        One item per case: a :class:`~vegasim.simulation.FlightResult` (run now; its
        ``history`` is None unless ``keep_history``) or a :class:`CaseRecord` (resumed
        from ``out``, or ``status == "error"`` with the error message).
    """
    m = load_mission(mission) if isinstance(mission, (str, os.PathLike)) else mission
    mpath = str(m.path)
    # forked workers inherit this (with its trajectory/schedule caches): no per-worker re-computation
    _WORKER_CACHE[("m", mpath)] = m
    # resolve once here (baseline design, CSV read): a bad controller fails the call, not each case
    controller, cname = resolve_controller(m, controller)
    cases = [_check_case(i, c) for i, c in enumerate(cases)]
    keys = [_case_key(c, cname) for c in cases]
    results: list = [None] * len(cases)
    jpath = _jsonl_path(out) if out is not None else None
    if jpath is not None:
        for rec in read_records(jpath):
            i = rec.get("index")
            if (isinstance(i, int) and 0 <= i < len(cases) and rec.get("key") == keys[i]
                    and rec.get("status") in ("ok", "diverged")):
                results[i] = CaseRecord(i, rec["status"], rec["t_end"], rec["metrics"], rec["inputs"])
    todo = [i for i in range(len(cases)) if results[i] is None]
    nworkers = max(1, int(workers))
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
    fh = open(jpath, "a") if jpath is not None else None
    if fh is not None and jpath.stat().st_size > 0:
        with open(jpath, "rb") as chk:
            chk.seek(-1, 2)
            if chk.read(1) != b"\n":  # a line cut by a crash: close it, so the next record is whole
                fh.write("\n")

    def collect(items):
        for i, r, err in items:
            results[i] = r if r is not None else CaseRecord(i, "error", math.nan, {}, {"case": cases[i]}, err)
            if fh is not None:
                fh.write(json.dumps(_record(i, keys[i], r, err, cases[i], cname), default=_json_default) + "\n")
                fh.flush()
            if bar is not None:
                bar.update(1)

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
            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
            with ProcessPoolExecutor(max_workers=nworkers, mp_context=ctx) as ex:
                futs = {ex.submit(_worker_run, mpath, controller, c, keep_history): c for c in chunks}
                for f in as_completed(futs):
                    try:
                        collect(f.result())
                    except Exception as exc:  # a crashed worker: record its cases as errors
                        msg = f"worker failed: {type(exc).__name__}: {exc}".splitlines()[0]
                        collect([(i, None, msg) for i, _ in futs[f]])
    finally:
        if fh is not None:
            fh.close()
        if bar is not None:
            bar.close()
    return results
