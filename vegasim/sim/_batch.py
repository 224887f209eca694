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

Records (reading, damaged files, the table) are :mod:`vegasim.sim._records`.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import pathlib
import sys
from typing import Mapping

import numpy as np

from ..controller import resolve_controller
from ..mission import Mission, load_mission
from ..plant import check_delta
from ._flight import FlightResult, portable_wind, simulate, simulate_many
from ._cache import KernelCacheError
from ._kernel import N_SUB, flight_kernel
from ._lanes import lane_kernel
from ._provenance import SHORT, code_digest, mission_digest, portable_path, schedule_digest, wind_digest
from ._records import (DONE_STATUSES, METRIC_COLUMNS, STATUSES, CaseRecord, RecordScan, RecordsError,  # noqa: F401
                       _json_default, _jsonl_path, load_runs, read_records, records_frame, scan_records, write_parquet)

__all__ = ["run_batch", "CaseStream", "CASE_KEYS"]

#: keys a case dict may hold (passed to :func:`~vegasim.sim.simulate`)
CASE_KEYS = ("delta", "wind", "seed", "modes", "dt", "t_end", "t0", "noise", "freeze_t", "x0", "backend")
_WORKER_CACHE: dict = {}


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


class CaseStream:
    """Cases made on demand: ``n`` cases, ``make()`` yields them in order (a generator function).

    What :func:`run_batch` accepts besides a sequence of dicts when the cases of a long campaign
    must not all sit in memory (:func:`vegasim.sim.run_campaign` passes one): each case is checked
    as it is made, and only the chunks in flight are held. ``make`` must yield the same cases each
    time it is called (a seeded generator), since a resume walks the cases again to check the
    records' keys.

    Parameters
    ----------
    n : int
        The number of cases.
    make : callable
        ``make()`` returns an iterator of ``n`` case dicts.
    """

    def __init__(self, n: int, make):
        self.n = int(n)
        self.make = make

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        k = -1
        for k, c in enumerate(self.make()):
            if k >= self.n:
                break
            yield _check_case(k, c)
        if k + 1 < self.n:
            raise ValueError(f"the case generator stopped after {k + 1} of {self.n} cases")


def _case_key(case: Mapping, wind: str, controller: str, mission: str, code: str) -> str:
    """Digest of one run's inputs by content (the wind, controller and mission as digests)."""
    c = {k: v for k, v in case.items() if k != "wind"}
    blob = json.dumps({"case": c, "wind": wind, "controller": controller, "mission": mission, "code": code},
                      sort_keys=True, default=_json_default)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _keep_freed_memory() -> None:
    """Ask glibc's malloc to keep freed memory in the process (once per process).

    A flight allocates and frees a few MB of arrays (its inputs, states and outputs). Above
    glibc's mmap threshold each one is a fresh mapping whose pages fault in on first touch, and the
    VMs the campaigns run on make page faults dear: measured on the 2-core machine, the lane
    group's input arrays took 1.3-1.6 ms per flight before this and 0.25 ms after
    (docs/benchmarks.md). Raising ``M_MMAP_THRESHOLD`` (to its 32 MB maximum) and
    ``M_TRIM_THRESHOLD`` keeps them in the heap for the next flight; the cost is that the process
    keeps its peak heap (tens of MB). No-op off glibc.
    """
    if _WORKER_CACHE.get("malloc") is not None:
        return
    _WORKER_CACHE["malloc"] = False
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's malloc.h
        _WORKER_CACHE["malloc"] = bool(libc.mallopt(m_mmap_threshold, 32 * 1024 * 1024)
                                       and libc.mallopt(m_trim_threshold, 256 * 1024 * 1024))
    except (OSError, AttributeError):  # not glibc
        pass


def _worker_run(mission_path: str, controller, cases: list[tuple[int, dict]], keep_history: bool):
    """Run a chunk of cases in a worker; never raises."""
    _keep_freed_memory()
    m = _WORKER_CACHE.get(("m", mission_path))
    if m is None:
        m = _WORKER_CACHE[("m", mission_path)] = load_mission(mission_path)
    out = []
    # the chunk's flights in lockstep on the lane kernel where there is one (the same bits as one by one)
    for (i, _case), r in zip(cases, simulate_many(m, controller, [c for _, c in cases], _history=keep_history)):
        if isinstance(r, BaseException):  # recorded, never stops the batch
            msg = f"{type(r).__name__}: {r}".splitlines()[0] if str(r) else type(r).__name__
            out.append((i, None, msg))
        else:
            out.append((i, r, None))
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


def _prebuild(m: Mission, combo) -> None:
    """Build (or load) the flight kernels of ``(modes, dt)`` here, so that forked workers inherit them."""
    try:
        T = 1.0 / m.value("controller", "rate")
        n_sub = N_SUB if combo[1] is None else max(1, int(math.ceil(T / combo[1] - 1e-9)))
        if lane_kernel(int(combo[0]), T, n_sub) is None:  # the scalar kernel only where no lane kernel
            flight_kernel(int(combo[0]), T, n_sub, "auto")
    except (KernelCacheError, KeyboardInterrupt):  # a bad cache folder is the user's to fix: say it once
        raise
    except Exception:  # reported per case by the workers
        pass


def run_batch(mission: Mission | str, cases, controller="baseline", workers: int = 2,
              progress: bool = True, out=None, client=None, keep_history: bool = False,
              chunk: int | None = None, _check_only: bool = False, _collect: bool = True,
              _table: list | None = None) -> list | None:
    """Run one flight per case, in parallel; results in the order of ``cases``.

    Parameters
    ----------
    mission : Mission or str
        The mission, or a mission name or folder (the workers load it by path).
    cases : sequence of mapping or CaseStream
        Dicts with keys among :data:`CASE_KEYS` (``delta``, ``wind``, ``seed``, ...), or a
        :class:`CaseStream` that makes them on demand (a long campaign: memory does not grow
        with the number of cases); a case without ``seed`` gets its index as seed. A sequence
        is checked whole (keys, flag names and values, wind) before anything runs or is
        written; a stream's cases are checked as they are made.
    controller : str or GainSchedule
        As in :func:`~vegasim.sim.simulate` (the same for all cases).
    workers : int
        Processes (``1`` runs in this process); at least 1.
    progress : bool
        Show a tqdm progress bar.
    out : path-like, optional
        Directory (writes ``runs.jsonl`` and ``runs.parquet`` in it) or ``.jsonl`` path (the
        table goes next to it, ``.parquet`` suffix); records are appended as runs finish and
        cases already recorded with the same content key are skipped. The folder is locked for
        the batch (:func:`vegasim._io.folder_lock`): a second writer is refused.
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
    _collect : bool
        Internal: keep and return one item per case (False: return None, hold only the runs
        in flight, what a long campaign needs).
    _table : list, optional
        Internal (:func:`vegasim.sim.run_campaign`): receives the :func:`records_frame` of the
        records written to ``runs.parquet`` at the end (read once, not again by the caller).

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
        folder or is locked by another writer (:class:`vegasim._io.FolderBusy`), records in
        ``out`` made from other inputs, lines of ``out`` that are not records
        (:class:`RecordsError`), or a record that cannot be written (a full disk, a
        :class:`vegasim._io.WriteFailed`: the message says how many runs are recorded;
        re-running resumes).
    TypeError
        A case that is not a mapping.
    vegasim._io.Interrupted
        On Ctrl-C (a ``KeyboardInterrupt``) with ``out``: the message says how many runs are
        recorded and that re-running resumes.
    vegasim._io.WorkStopped
        A worker process died: its runs are recorded as errors (retried by a resume).

    Notes
    -----
    Runs are independent and seeded: the results do not depend on ``workers``, ``chunk`` or
    ``client``. At most two chunks per worker are in flight at a time.
    """
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1):
        raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
    if out is None:
        return _run_batch(mission, cases, controller, workers, progress, None, client, keep_history, chunk,
                          _check_only, _collect, _table)
    from .._io import folder_lock

    jpath = _jsonl_path(out)
    with folder_lock(jpath.parent, "campaign folder", flag="out"):
        return _run_batch(mission, cases, controller, workers, progress, jpath, client, keep_history, chunk,
                          _check_only, _collect, _table)


def _run_batch(mission, cases, controller, workers, progress, jpath, client, keep_history, chunk, check_only,
               collect, table=None):
    """:func:`run_batch` once its arguments are checked (and its folder locked)."""
    m = load_mission(mission) if isinstance(mission, (str, os.PathLike)) else mission
    mpath = str(m.path)
    # forked workers inherit this (with its trajectory/schedule caches): no per-worker re-computation
    _WORKER_CACHE[("m", mpath)] = m
    # resolve once here (baseline design, CSV read): a bad controller fails the call, not each case
    controller, cname = resolve_controller(m, controller)
    stream = isinstance(cases, CaseStream)
    if not stream:  # a sequence: every case checked before anything runs or is written
        cases = [_check_case(i, c) for i, c in enumerate(cases)]
    n = len(cases)
    winds: dict[str, str] = {}

    def wind_key(i: int, c: Mapping) -> str:
        spec = json.dumps(c.get("wind"), sort_keys=True, default=_json_default)
        if spec not in winds:
            try:
                winds[spec] = wind_digest(c.get("wind"))
            except ValueError as exc:
                raise ValueError(f"case {i}: {exc}") from None
        return winds[spec]

    if not stream:
        for i, c in enumerate(cases):
            wind_key(i, c)
    mdig, cdig, code = mission_digest(m), schedule_digest(controller), code_digest()

    def key_of(i: int, c: Mapping) -> str:
        return _case_key(c, wind_key(i, c), cdig, mdig, code)

    results: list | None = [None] * n if collect else None
    done: set[int] = set()
    scan = None
    if jpath is not None:
        from .._io import check_out_dir

        check_out_dir(jpath.parent, flag="out", files=(jpath.name, jpath.with_suffix(".parquet").name))
        scan = scan_records(jpath)
        if scan.problems:
            raise RecordsError(scan.message())
        recorded: dict[int, list] = {}
        for rec, ln in zip(scan.records, scan.lines):
            i = rec["index"]
            if i >= n:
                raise ValueError(f"{jpath}: line {ln}: record of case {i}, but this batch has {n} cases: "
                                 "these records belong to another batch; use another out folder "
                                 "(the file was left unchanged)")
            recorded.setdefault(i, []).append((rec, ln))
        # every record's key checked against its case before anything runs
        last = max(recorded, default=-1)
        for i, c in enumerate(cases):
            if i > last:
                break
            if i not in recorded:
                continue
            k = key_of(i, c)
            for rec, ln in recorded[i]:
                if rec["key"] != k:
                    raise ValueError(f"{jpath}: line {ln}: case {i} was recorded from other inputs (mission, "
                                     "controller, wind, case options or flight code differ); resuming would mix "
                                     "results: use another out folder (the file was left unchanged)")
                if rec["status"] in DONE_STATUSES:
                    done.add(i)
                    if results is not None:
                        results[i] = CaseRecord(i, rec["status"], rec["t_end"], rec["metrics"], rec["inputs"])
        del recorded
    if check_only:  # run_campaign: inputs and records checked, nothing run or written
        return results
    prov = {"mission": m.name, "mission_path": portable_path(m.path), "controller": cname,
            "mission_digest": mdig[:SHORT * 2], "controller_digest": cdig[:SHORT * 2], "code_digest": code[:SHORT * 2]}
    if controller.meta.get("stale_rule"):  # a baseline kept with a stale rule (--keep-stale-baseline)
        prov["stale_baseline_rule"] = controller.meta["stale_rule"]
    n_todo = n - len(done)
    nworkers = int(workers)
    size = chunk or max(1, min(16, math.ceil(n_todo / (8 * nworkers)))) if n_todo else 1
    built: set = set()
    keys: dict[int, str] = {}

    def chunks():
        """The cases still to run, in chunks of ``size`` (made as the pool asks for them)."""
        buf = []
        for i, c in enumerate(cases):
            if i in done:
                continue
            combo = (c.get("modes", 2), c.get("dt"))
            if client is None and combo not in built:
                built.add(combo)
                _prebuild(m, combo)  # before the workers that need it are forked
            keys[i] = key_of(i, c)
            buf.append((i, c))
            if len(buf) == size:
                yield buf
                buf = []
        if buf:
            yield buf

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n, initial=len(done), desc="flights", unit="run", file=sys.stderr)
    fd = None
    recorded = [len(done)]  # runs recorded with a final status (what a resume skips)
    flying: dict[int, dict] = {}  # the cases in flight, for their error records

    def track(ch):
        flying.update(ch)
        return ch

    def collect(items):
        nonlocal fd
        for i, r, err in items:
            c = flying.pop(i)
            if results is not None:
                results[i] = r if r is not None else CaseRecord(i, "error", math.nan, {}, {"case": c}, err)
            k = keys.pop(i)
            if jpath is not None:
                text = ""
                if fd is None:
                    fd = _open_records(jpath)
                    if scan.ends_open:  # close the cut line; mark it so that it stays recognised
                        note = {"torn": scan.torn, "note": f"line {scan.torn} was cut by an interrupted write "
                                "(left as is); its run was redone"} if scan.torn else None
                        text = "\n" + (json.dumps(note) + "\n" if note else "")
                p = dict(prov, wind_digest=wind_key(i, c)[:SHORT * 2])
                text += json.dumps(_record(i, k, r, err, c, cname, p), default=_json_default) + "\n"
                _append(fd, jpath, text, recorded[0], n)
            if r is not None and r.status in DONE_STATUSES:
                recorded[0] += 1
            if bar is not None:
                bar.update(1)

    finished = False
    try:
        source = (track(ch) for ch in chunks())
        if client is not None:
            _drive_dask(client, source, mpath, controller, keep_history, collect, 2 * max(1, nworkers))
        elif nworkers == 1 or n_todo <= size:
            for ch in source:
                collect(_worker_run(mpath, controller, ch, keep_history))
        else:
            from synthesis._parallel import process_pool

            with process_pool(nworkers) as ex:
                _drive_pool(ex, source, mpath, controller, keep_history, collect, 2 * nworkers)
        finished = True
    except KeyboardInterrupt:
        if jpath is None:
            raise
        from .._io import Interrupted

        raise Interrupted(f"{recorded[0]} of {n} runs recorded in {jpath}; run the same command again "
                          "to resume") from None
    finally:
        if fd is not None:
            with contextlib.suppress(OSError):
                os.close(fd)
        if bar is not None:
            bar.close()
        if jpath is not None and not finished:  # interrupted: still leave the table of what is recorded
            try:
                write_parquet(jpath.with_suffix(".parquet"), read_records(jpath, errors="skip"))
            except Exception:  # best effort only (a full disk): the JSONL records are the reference
                pass
    if jpath is not None:
        frame = records_frame(read_records(jpath))
        write_parquet(jpath.with_suffix(".parquet"), frame=frame)
        if table is not None:
            table.append(frame)
    return results


def _drive_pool(ex, source, mpath, controller, keep_history, collect, window: int) -> None:
    """Submit chunks from ``source`` to the pool ``ex``, at most ``window`` in flight, and collect
    each as it finishes. A task that raises (a worker that died) has its cases recorded as errors
    (re-run by a resume); the batch then stops, since the pool is broken."""
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    pending: dict = {}
    broken = None

    def fill():
        for ch in source:
            pending[ex.submit(_worker_run, mpath, controller, ch, keep_history)] = ch
            if len(pending) >= window:
                return

    fill()
    while pending:
        finished, _ = wait(pending, return_when=FIRST_COMPLETED)
        for f in finished:
            ch = pending.pop(f)
            try:
                items = f.result()
            except BrokenProcessPool as exc:
                broken = broken or exc
                items = [(i, None, f"worker failed: {type(exc).__name__}: {exc}".splitlines()[0]) for i, _ in ch]
            except Exception as exc:  # a task that raised in its worker: its cases are errors
                items = [(i, None, f"worker failed: {type(exc).__name__}: {exc}".splitlines()[0]) for i, _ in ch]
            collect(items)  # a write error here is the parent's own: it stops the batch as itself
        if broken is None:
            fill()
    if broken is not None:
        from .._io import WorkStopped

        raise WorkStopped(f"a worker process died ({type(broken).__name__}); the runs it held are recorded as "
                          "errors and are retried when the same command runs again")


def _drive_dask(client, source, mpath, controller, keep_history, collect, window: int) -> None:
    """As :func:`_drive_pool` on a ``dask.distributed.Client`` (``window`` chunks in flight)."""
    from dask.distributed import as_completed as dask_completed

    def submit(ch):
        return client.submit(_worker_run, mpath, controller, ch, keep_history, pure=False)

    first = []
    for ch in source:
        first.append(submit(ch))
        if len(first) >= window:
            break
    ac = dask_completed(first)
    for f in ac:
        collect(f.result())
        nxt = next(source, None)
        if nxt is not None:
            ac.add(submit(nxt))


def _open_records(path: pathlib.Path) -> int:
    """The record file opened for appending (one ``os.write`` per record: a failed write never
    leaves buffered bytes behind to be flushed later)."""
    try:
        return os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    except OSError as exc:
        raise ValueError(f"{path}: cannot write the records ({exc.strerror or type(exc).__name__})") from None


def _append(fd: int, path: pathlib.Path, text: str, recorded: int, n: int) -> None:
    """Append ``text`` to the record file, or stop with one line: what is recorded, how to resume."""
    data = text.encode()
    try:
        k = os.write(fd, data)
        err = None if k == len(data) else "a short write: the disk is full?"
    except OSError as exc:
        err = exc.strerror or type(exc).__name__
    if err is not None:
        from .._io import WriteFailed

        raise WriteFailed(f"{path}: cannot write a record ({err}); {recorded} of {n} runs are recorded there: "
                          "make room, then run the same command again to resume")
