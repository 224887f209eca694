"""Issue 22 (Hardening II): the probes of the issue, repeated, each asserting the fixed behaviour.

Two writers on one campaign folder, ``kill -9`` of a campaign (no process left), Ctrl-C (one line,
exit 130, a resume that gives the clean run's records), a full disk (a small tmpfs, or a stub of
the write when mounting is not allowed), ``--runs 10**7`` (flat memory), a damaged kernel cache,
and a mission edit that leaves the baseline rule valid.

The faults are real where they can be: ``vega`` runs in a subprocess and gets the signal. The
waits poll with generous timeouts (the machine is shared): no assertion depends on how fast a
flight runs, only on what the files and the processes show once a state is reached.
"""
import contextlib
import dataclasses
import json
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import vegasim
from vegasim.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LINUX = sys.platform.startswith("linux")
#: generous bound of every wait [s]: a loaded 2-core machine starts a campaign in 5-20 s
WAIT = 180.0


def vega(*args, env=None) -> subprocess.Popen:
    """``vega ARGS`` in a subprocess (this worktree's code), stdout/stderr captured."""
    e = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""), MPLBACKEND="Agg")
    e.update(env or {})
    # SIGINT as a terminal gives it, even when this suite runs in the background of a shell (which
    # starts it with SIGINT ignored, and an ignored signal stays ignored across exec)
    return subprocess.Popen([sys.executable, "-m", "vegasim.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=e, cwd=ROOT,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def records(folder) -> list[dict]:
    p = folder / "runs.jsonl"
    if not p.is_file():
        return []
    out = []
    for ln in p.read_text().splitlines():
        with contextlib.suppress(json.JSONDecodeError):
            out.append(json.loads(ln))
    return [r for r in out if "index" in r]


def wait_for(cond, proc=None, timeout=WAIT, what="state"):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return
        if proc is not None and proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the command ended (status {proc.returncode}) before {what}: {err[-2000:]}")
        time.sleep(0.2)
    if proc is not None:
        proc.kill()
    pytest.fail(f"no {what} within {timeout:g} s")


def children(pid: int) -> list[int]:
    """Child pids of ``pid`` (every thread's), from /proc."""
    kids = []
    for task in os.listdir(f"/proc/{pid}/task"):
        with contextlib.suppress(OSError):
            kids += [int(x) for x in pathlib.Path(f"/proc/{pid}/task/{task}/children").read_text().split()]
    return kids


def alive(pid: int) -> bool:
    try:
        state = pathlib.Path(f"/proc/{pid}/status").read_text().split("State:")[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")  # a zombie has ended; only its exit status is left to reap


def last_line(err: str) -> str:
    return err.replace("\r", "\n").rstrip("\n").splitlines()[-1]


def no_traceback(err: str) -> None:
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]


CAMPAIGN = ("campaign", "--wind", "moderate", "--workers", "2")


# ---------------------------------------------------------------- item 1: one writer per folder

@pytest.mark.skipif(not LINUX, reason="reads /proc")
def test_two_writers_second_is_refused_in_one_line(tmp_path):
    out = tmp_path / "C"
    # a campaign far longer than the test (it is interrupted at the end): the lane kernel flies
    # 3000 runs in about 10 s, less than a second writer's start under load
    first = vega(*CAMPAIGN, "--runs", "100000", "--seed", "0", "--out", str(out))
    try:
        wait_for(lambda: len(records(out)) >= 1, first, what="a first record")
        meta = (out / "campaign.json").read_text()
        # another seed, and the same seed: both refused while the first writes, nothing touched
        for seed in ("1", "0"):
            second = vega(*CAMPAIGN, "--runs", "100000", "--seed", seed, "--out", str(out))
            _, err = second.communicate(timeout=WAIT)
            assert second.returncode == 2, err
            assert err.count("\n") == 1 and "Traceback" not in err, err
            assert re.search(rf"{re.escape(str(out))}: another process is writing this campaign folder "
                             rf"\(pid {first.pid}: vega campaign .*\); wait for it to end", err), err
        assert (out / "campaign.json").read_text() == meta
        assert first.poll() is None  # the first writer goes on
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=WAIT)
    recs = records(out)
    assert len({r["index"] for r in recs}) == len(recs)  # every run recorded once: nothing computed twice
    assert json.loads((out / "campaign.json").read_text())["seed"] == 0


def test_the_lock_is_per_process_and_reentrant(tmp_path):
    from vegasim._io import LOCK_FILE, FolderBusy, folder_lock

    with folder_lock(tmp_path, "campaign folder"):
        with folder_lock(tmp_path, "campaign folder"):  # a campaign's batch inside the campaign
            pass
        code = ("import sys; from vegasim._io import folder_lock, FolderBusy\n"
                "try:\n    folder_lock(sys.argv[1]).__enter__()\nexcept FolderBusy as e:\n"
                "    print(e); sys.exit(3)\n")
        r = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True,
                           env=dict(os.environ, PYTHONPATH=ROOT), timeout=WAIT)
        assert r.returncode == 3 and f"pid {os.getpid()}" in r.stdout, r.stdout + r.stderr
    # released: another process takes it
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=ROOT), timeout=WAIT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / LOCK_FILE).is_file() and FolderBusy.__mro__[1] is ValueError  # exit status 2


# ---------------------------------------------------------------- item 2: workers die with their parent

@pytest.mark.skipif(not LINUX, reason="reads /proc")
def test_kill_9_leaves_no_process_and_frees_the_folder(tmp_path):
    out = tmp_path / "K"
    p = vega(*CAMPAIGN, "--runs", "100000", "--out", str(out))  # far longer than the test (it is killed)
    wait_for(lambda: len(records(out)) >= 1, p, what="a first record")
    kids = children(p.pid)
    assert len(kids) == 2, kids  # the two forked workers
    p.kill()
    p.communicate(timeout=WAIT)
    t0 = time.monotonic()
    while any(alive(k) for k in kids) and time.monotonic() - t0 < 30.0:  # the watchdog's period is 1 s
        time.sleep(0.2)
    assert not [k for k in kids if alive(k)], "workers outlived their parent"
    from vegasim._io import folder_lock

    with folder_lock(out, "campaign folder"):  # released by the kernel with the dead parent
        pass


def test_pool_workers_ignore_sigint_and_carry_the_death_signal():
    from synthesis._parallel import process_pool

    with process_pool(1) as ex:
        handler, deathsig = ex.submit(_worker_signals).result(timeout=WAIT)
    assert handler == signal.SIG_IGN  # a Ctrl-C is the parent's: no traceback from a worker
    if LINUX:
        assert deathsig == signal.SIGKILL


def _worker_signals():
    import ctypes

    sig = ctypes.c_int(0)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(2, ctypes.byref(sig), 0, 0, 0)  # PR_GET_PDEATHSIG
    return signal.getsignal(signal.SIGINT), sig.value


def test_pool_stops_its_workers_when_the_parent_is_interrupted():
    from synthesis._parallel import process_pool

    with pytest.raises(KeyboardInterrupt):
        with process_pool(2) as ex:
            futs = [ex.submit(time.sleep, 60) for _ in range(2)]
            time.sleep(0.5)
            procs = list(ex._processes.values())
            raise KeyboardInterrupt
    assert all(f.done() for f in futs)
    assert not any(p.is_alive() for p in procs)


# ---------------------------------------------------------------- item 3: Ctrl-C in one line, then resume

@pytest.mark.skipif(not LINUX, reason="reads /proc")
def test_sigint_is_one_line_exit_130_and_the_resume_matches_a_clean_run(tmp_path, mission):
    from vegasim.sim import dispersed_cases, run_batch

    out = tmp_path / "I"
    args = (*CAMPAIGN, "--runs", "4000", "--seed", "3", "--out", str(out))  # longer than the test (interrupted)
    n_done = 0
    for round_ in range(2):  # interrupted, then resumed and interrupted again
        p = vega(*args)
        wait_for(lambda: len(records(out)) >= n_done + 5, p, what="new records")
        kids = children(p.pid)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=WAIT)
        assert p.returncode == 130, err[-2000:]
        no_traceback(err)
        m = re.fullmatch(rf"vega campaign: interrupted: (\d+) of 4000 runs recorded in {re.escape(str(out))}"
                         r"/runs.jsonl; run the same command again to resume", last_line(err))
        assert m, last_line(err)
        recs = records(out)
        assert int(m.group(1)) == len(recs) > n_done  # the message counts what the file holds
        assert not [k for k in kids if alive(k)]
        n_done = len(recs)
    idx = [r["index"] for r in recs]
    assert len(set(idx)) == len(idx)  # the resume re-ran nothing already recorded
    # the records are those of a clean run: the same cases, flown here from scratch
    cases = dispersed_cases(4000, seed=3, wind="moderate")
    some = sorted(idx)[:4] + sorted(idx)[-2:]
    clean = run_batch(mission, [cases[i] for i in some], workers=1, progress=False)
    got = {r["index"]: r for r in recs}
    for i, c in zip(some, clean):
        assert got[i]["status"] == c.status
        assert got[i]["metrics"] == json.loads(json.dumps(c.metrics))  # bitwise: the same flight


def test_ctrl_c_in_process_names_what_is_recorded(mission, tmp_path, monkeypatch, capsys):
    # the same path without a subprocess: an interrupt raised while collecting the 3rd run
    from vegasim.sim import _batch

    real = _batch._worker_run
    calls = []

    def interrupted(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(_batch, "_worker_run", interrupted)
    monkeypatch.chdir(tmp_path)
    # 8 runs on one worker: one run per chunk, so the 3rd chunk is the 3rd run
    rc = main(["campaign", "--runs", "8", "--workers", "1", "--wind", "moderate", "--out", "D"])
    err = capsys.readouterr().err
    assert rc == 130
    no_traceback(err)
    assert last_line(err) == ("vega campaign: interrupted: 2 of 8 runs recorded in D/runs.jsonl; run the same "
                              "command again to resume")


def test_tune_ctrl_c_says_what_is_saved(tmp_path, monkeypatch, capsys):
    import vegasim.design

    def interrupted(*a, checkpoint=None, **k):
        checkpoint.write_text('{"key": "a"}\n{"key": "b"}\n')  # two points calibrated, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(vegasim.design, "tune_design", interrupted)
    rc = main(["tune", "--design", "legacy", "--points", "40", "50", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 130
    no_traceback(err)
    assert last_line(err) == (f"vega tune: interrupted: 2 calibrated points saved in {tmp_path}/calibration.jsonl; "
                              "run the same command again to resume")


class _Stop(KeyboardInterrupt):
    pass


def test_calibration_resumes_from_its_saved_points(mission, tmp_path, monkeypatch):
    """Each calibrated point is saved at once; a re-run after an interruption calibrates only the
    others, from the same warm starts, and returns what an uninterrupted calibration returns."""
    from vegasim.design import _calibrate as cal

    def fake(m, t, Kb, weights0=None, **kw):  # a deterministic stand-in for minutes of tunings
        calls.append(t)
        if len(calls) == stop_at:
            raise _Stop
        w0 = weights0 if weights0 is not None else cal.DesignWeights.from_guidelines(*Kb, **cal.mission_bounds(m))
        w = w0.replace(W_psidc=w0.W_psidc * 1.01 + t * 1e-3)
        return cal.CalibrationResult(float(t), w, np.asarray(Kb) * 1.001, np.asarray(Kb), 1.5,
                                     np.full(4, 1e-3), 7, ("W_psidc",), ({"step": t},))

    monkeypatch.setattr(cal, "calibrate_point", fake)
    times = [30.0, 40.0, 50.0, 60.0, 70.0]
    Kb = {t: np.array([1.0 + t / 100, 0.5, -3e-4, -3e-3]) for t in times}
    kw = {"starts": 1, "seed": 0}
    calls, stop_at = [], 10**9
    ref = cal.calibrate_schedule(mission.path, times, Kb, workers=1, progress=False, **kw)
    ck = tmp_path / "calibration.jsonl"
    calls, stop_at = [], 3  # interrupted at the third point
    with pytest.raises(_Stop):
        cal.calibrate_schedule(mission.path, times, Kb, workers=1, progress=False, checkpoint=ck, **kw)
    assert len(ck.read_text().splitlines()) == 2
    calls, stop_at = [], 10**9
    res = cal.calibrate_schedule(mission.path, times, Kb, workers=1, progress=False, checkpoint=ck, **kw)
    assert len(calls) == 3  # only the points not saved
    assert res.keys() == ref.keys()
    for t in times:
        assert res[t].weights == ref[t].weights and np.array_equal(res[t].K, ref[t].K)
    # saved points of other inputs are not used
    calls = []
    cal.calibrate_schedule(mission.path, times, {t: k * 2 for t, k in Kb.items()}, workers=1, progress=False,
                           checkpoint=ck, **kw)
    assert len(calls) == 5


def test_calibration_repairs_what_a_failed_anchor_carried_outwards(mission, monkeypatch):
    """A stand-in calibration that reaches the baseline only from good weights (a start whose
    W_psidc is marked good, or the guidelines at every point but the anchor): the anchor misses,
    the outward chain carries the miss up, the repair sweeps bring every point within tol from
    the neighbour that met it, and never touch a point that met it (issue 23's vv05-like case:
    the anchor 50 s at 50 %, 60-90 s 2.6-16.5 %)."""
    from vegasim.design import _calibrate as cal

    good = 777.0

    def fake(m, t, Kb, weights0=None, **kw):
        calls.append((t, None if weights0 is None else weights0.W_psidc))
        w0 = weights0 if weights0 is not None else cal.DesignWeights.from_guidelines(*Kb, **cal.mission_bounds(m))
        ok = (weights0 is None and t < 50.0) or (weights0 is not None and weights0.W_psidc == good)
        err = 1e-3 if ok else 0.5
        return cal.CalibrationResult(float(t), w0.replace(W_psidc=good if ok else 1.0), np.asarray(Kb),
                                     np.asarray(Kb), 1.5, np.full(4, err), 7, ("W_psidc",), ())

    monkeypatch.setattr(cal, "calibrate_point", fake)
    times = [30.0, 40.0, 50.0, 60.0, 70.0]
    Kb = {t: np.array([1.0 + t / 100, 0.5, -3e-4, -3e-3]) for t in times}
    calls = []
    res = cal.calibrate_schedule(mission.path, times, Kb, anchor=50.0, workers=1, progress=False,
                                 anchor_fallback=0)
    assert all(res[t].max_rel_error <= cal.CAL_TOL for t in times)
    # the repairs: 50 s from 40 s's weights, then 60 s and 70 s from the repaired neighbours
    first = calls.index((50.0, good))  # the chains ran before it: 30 s once from 40 s's good weights
    assert [t for t, _ in calls[first:]] == [50.0, 60.0, 70.0]
    assert all(w == good for _, w in calls[first:])
    assert res[50.0].n_tunings == 7 + 7  # the anchor's own calibration and its repair

    # with the anchor's fallback (the default) 40 s, the nearest time, met tol from the guidelines and
    # became the anchor: the chains start from it, nothing is left to repair, and 50 s keeps the
    # better of its two calibrations (the chain's) with both counted
    calls = []
    res = cal.calibrate_schedule(mission.path, times, Kb, anchor=50.0, workers=1, progress=False)
    assert all(res[t].max_rel_error <= cal.CAL_TOL for t in times)
    assert calls[:2] == [(50.0, None), (40.0, None)]
    assert res[50.0].n_tunings == 7 + 7 and res[40.0].n_tunings == 7
    assert sum(1 for c in calls if c[0] == 70.0) == 1  # reached from a good neighbour: no restart, no repair

    # a point that misses from its chain predecessor's unchanged weights is not calibrated again from
    # them (the same start gives the same result): 60 s here misses from every start
    calls = []
    good_at = fake

    def fake60(m, t, Kb, weights0=None, **kw):
        r = good_at(m, t, Kb, weights0, **kw)
        return dataclasses.replace(r, rel_error=np.full(4, 0.5)) if t == 60.0 else r

    monkeypatch.setattr(cal, "calibrate_point", fake60)
    res = cal.calibrate_schedule(mission.path, times, Kb, anchor=50.0, workers=1, progress=False)
    ts = [t for t, _ in calls]
    # the chain's warm start from 50 s and its restart, no upward repair from 50 s; then the downward
    # sweep's repair from 70 s (70 s met tol from 60 s's weights: new information for 60 s)
    assert ts.count(60.0) == 3 and ts.index(70.0) < len(ts) - 1 - ts[::-1].index(60.0)
    assert ts[ts.index(70.0) + 1:].count(60.0) == 1
    assert res[60.0].max_rel_error == 0.5

    # a schedule within tol everywhere is returned untouched: no repair runs
    monkeypatch.setattr(cal, "calibrate_point", lambda m, t, Kb, weights0=None, **kw: cal.CalibrationResult(
        float(t), cal.DesignWeights.from_guidelines(*Kb, **cal.mission_bounds(m)), np.asarray(Kb), np.asarray(Kb),
        1.5, np.full(4, 1e-3), 7, ("W_psidc",), ()))
    res = cal.calibrate_schedule(mission.path, times, Kb, anchor=50.0, workers=1, progress=False)
    assert all(c.n_tunings == 7 for c in res.values())


def test_baseline_search_resumes_from_its_saved_points(mission, tmp_path, monkeypatch):
    from vegasim.controller import load_rules
    from vegasim.design import _baseline_search as bs

    rules0 = load_rules(mission)

    def fake(m, t, start=None, maxfev=400, neighbours=None, every=None):
        calls.append(t)
        if len(calls) == stop_at:
            raise _Stop
        bs.tick(maxfev)
        return rules0[t], (0.5 if t == 50.0 else 0.0) + t * 1e-6

    monkeypatch.setattr(bs, "search_rule", fake)
    calls, stop_at = [], 10**9
    ref = bs.search_schedule(mission, workers=1, maxfev=5, progress=False)
    n_all = len(calls)  # 9 points, then 50 s again from its two neighbours
    ck = tmp_path / "rule_search.jsonl"
    calls, stop_at = [], 4
    with pytest.raises(_Stop):
        bs.search_schedule(mission, workers=1, maxfev=5, progress=False, checkpoint=ck)
    calls, stop_at = [], 10**9
    res = bs.search_schedule(mission, workers=1, maxfev=5, progress=False, checkpoint=ck)
    assert len(calls) == n_all - 3 and res == ref


# ---------------------------------------------------------------- item 4: a full disk

@contextlib.contextmanager
def small_disk(tmp_path, size_kb: int):
    """A tmpfs of ``size_kb`` (root and mount allowed), else None."""
    mnt = tmp_path / "tmpfs"
    mnt.mkdir()
    ok = LINUX and os.geteuid() == 0 and subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(mnt)], capture_output=True).returncode == 0
    try:
        yield mnt if ok else None
    finally:
        if ok:
            subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_full_disk_is_one_line_exit_2_and_keeps_the_records(tmp_path, monkeypatch, capsys):
    from vegasim.sim import _batch, read_records

    with small_disk(tmp_path, 48) as mnt:
        if mnt is None:  # no tmpfs here: a file system stub that fills after 6 records
            real, state = os.write, {"n": 0}

            class FullOs:
                def __getattr__(self, name):
                    return getattr(os, name)

                @staticmethod
                def write(fd, data):
                    state["n"] += 1
                    if state["n"] > 6:
                        raise OSError(28, "No space left on device")
                    return real(fd, data)

            monkeypatch.setattr(_batch, "os", FullOs())
            mnt = tmp_path / "stub"
        out = mnt / "C"
        # 64 runs of ~1.6 kB records (8 per chunk) cannot fit in 48 kB
        rc = main(["campaign", "--runs", "64", "--workers", "1", "--wind", "moderate", "--out", str(out)])
        err = capsys.readouterr().err
        assert rc == 2, err[-2000:]
        no_traceback(err)
        m = re.fullmatch(rf"vega campaign: error: {re.escape(str(out))}/runs.jsonl: cannot write a record "
                         r"\((No space left on device|a short write: the disk is full\?)\); (\d+) of 64 runs are "
                         r"recorded there: make room, then run the same command again to resume", last_line(err))
        assert m, last_line(err)
        recs = read_records(out)  # readable: at most a cut last line, which a resume re-runs
        assert len(recs) == int(m.group(2)) > 0


# ---------------------------------------------------------------- item 5: memory flat in --runs

def rss_mb(pid: int) -> float:
    try:
        text = pathlib.Path(f"/proc/{pid}/status").read_text()
    except OSError:  # ended
        return 0.0
    for line in text.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


@pytest.mark.skipif(not LINUX, reason="reads /proc")
def test_ten_million_runs_start_at_once_in_flat_memory(tmp_path):
    # the probe: 6 GB after 62 s and no flight, every case built first. Now the flights start at
    # once; the bound is generous (the process with CasADi and its kernel holds ~250 MB) and the
    # process is stopped as soon as it is crossed, so that a regression cannot exhaust the machine
    limit = 1200.0
    out = tmp_path / "M"
    p = vega("campaign", "--runs", "10000000", "--workers", "1", "--wind", "none", "--out", str(out))
    peak = [0.0]

    def flying():
        peak[0] = max(peak[0], rss_mb(p.pid))
        if peak[0] > limit:
            p.kill()
            pytest.fail(f"RSS {peak[0]:.0f} MB before the first flights: the cases are built in memory")
        return len(records(out)) >= 10

    wait_for(flying, p, what="the first flights")
    first = rss_mb(p.pid)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 4.0:
        peak[0] = max(peak[0], rss_mb(p.pid))
        time.sleep(0.2)
    later = rss_mb(p.pid)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=WAIT)
    assert p.returncode == 130 and "of 10000000 runs recorded" in last_line(err)
    assert peak[0] < limit
    assert later - first < 100.0, (first, later)  # the runs recorded meanwhile are not held


# ---------------------------------------------------------------- item 6: a damaged kernel cache

def test_damaged_cached_kernel_is_rebuilt_not_loaded(tmp_path, monkeypatch, mission):
    from vegasim.sim import _cache, _kernel

    T = 1.0 / mission.value("controller", "rate")
    _kernel.flight_kernel(2, T)  # built (or loaded) in the default cache
    name = f"flight_{_kernel._kernel_key(2, T, _kernel.N_SUB)}"
    good = _cache.cached_library(name)
    if good is None:
        pytest.skip("no compiled kernel (no C compiler): nothing cached to damage")
    cache = tmp_path / "cache"
    cache.mkdir()
    for f in (good, good.with_name(good.name + ".sha256")):
        shutil.copy(f, cache / f.name)
    monkeypatch.setenv("VEGASIM_CACHE", str(cache))
    assert _cache.cached_library(name) == cache / good.name  # intact: used
    so = cache / good.name
    so.write_bytes(so.read_bytes()[: so.stat().st_size // 2])  # cut by a full disk or a kill
    assert _cache.cached_library(name) is None  # never handed to the loader
    assert not so.exists()  # removed, so that it is rebuilt
    # end to end in a fresh process: no bus error; without a compiler (CC unset) the rebuild is the
    # CasADi VM, which keeps this fast
    so.write_bytes(good.read_bytes()[:4096])
    shutil.copy(good.with_name(good.name + ".sha256"), cache / (good.name + ".sha256"))
    p = vega("simulate", "--t-end", "2", "--out", str(tmp_path / "sim"),
             env={"VEGASIM_CACHE": str(cache), "CC": "/nonexistent-cc"})
    _, err = p.communicate(timeout=WAIT)
    assert p.returncode == 0, err[-2000:]
    assert not so.exists()


def test_vegasim_cache_that_is_a_file_is_one_line(tmp_path):
    f = tmp_path / "cache-file"
    f.write_text("not a folder\n")
    p = vega("simulate", "--t-end", "2", "--out", str(tmp_path / "sim"), env={"VEGASIM_CACHE": str(f)})
    _, err = p.communicate(timeout=WAIT)
    assert p.returncode == 2, err[-2000:]
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"VEGASIM_CACHE={f}: is a file, not a folder" in err


# ---------------------------------------------------------------- item 8: a mission edit keeps the rule

def test_a_flight_bound_edit_keeps_the_rule_valid(mission_copy, edit, tmp_path, capsys):
    from vegasim.controller import load_rules
    from vegasim.mission import StaleError, check_derived

    edit(mission_copy / "mission.toml", "z_max = { value = 500.0", "z_max = { value = 400.0")
    check_derived(mission_copy, "baseline_rule.csv")  # the rule never read z_max
    m = vegasim.load_mission(mission_copy)
    assert set(load_rules(m)) == set(float(t) for t in m.design_points)
    assert main(["baseline", "--mission", str(mission_copy), "--out", str(tmp_path / "b")]) == 0
    capsys.readouterr()
    # the calibrated legacy weights did read it (W_z = 1/z_max): they, and only they, are stale
    with pytest.raises(StaleError, match=r"legacy_weights.json: derived table is stale: field 'requirements.z_max' "
                                         r"of mission.toml changed \(500.0 m -> 400.0 m\)"):
        check_derived(mission_copy)


def test_a_loop_field_edit_makes_the_rule_stale_and_it_can_be_kept(mission_copy, edit, tmp_path, capsys):
    edit(mission_copy / "mission.toml", "omega_n = { value = 67.8", "omega_n = { value = 60.0")
    out = tmp_path / "b"
    assert main(["baseline", "--mission", str(mission_copy), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "field 'tvc.omega_n' of mission.toml changed (67.8 rad/s -> 60.0 rad/s)" in err
    assert "--keep-stale-baseline" in err and err.count("\n") == 1
    assert main(["baseline", "--keep-stale-baseline", "--mission", str(mission_copy), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.startswith("note: stale baseline rule kept (--keep-stale-baseline):") and "tvc.omega_n" in err
    head = (out / "gains.csv").read_text().splitlines()[0]
    assert "NOTE: stale baseline rule kept (--keep-stale-baseline)" in head and "tvc.omega_n" in head
    # a campaign with the kept rule records it in its definition and in every record
    c = tmp_path / "c"
    assert main(["campaign", "--keep-stale-baseline", "--mission", str(mission_copy), "--runs", "2", "--workers",
                 "1", "--wind", "moderate", "--out", str(c)]) == 0
    capsys.readouterr()
    assert any("stale baseline rule kept" in n for n in json.loads((c / "campaign.json").read_text())["notes"])
    assert all("tvc.omega_n" in r["provenance"]["stale_baseline_rule"] for r in records(c))


def test_a_unit_of_the_wrong_dimension_is_its_own_error(mission_copy, edit, capsys):
    edit(mission_copy / "mission.toml", 'tau = { value = 0.039, unit = "s"', 'tau = { value = 0.039, unit = "kg"')
    assert main(["margins", "--mission", str(mission_copy), "--out", str(mission_copy / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "stale" not in err
    assert "field 'delay.tau': unit 'kg' is of dimension mass, the field's is time" in err


def test_narrowed_inputs_leave_out_what_the_tables_never_read():
    from vegasim.controller import RULE_INPUTS
    from vegasim.design import LEGACY_WEIGHTS_INPUTS
    from vegasim.mission import MISSIONS_DIR, fingerprint

    rule = fingerprint(MISSIONS_DIR / "vv05-like", RULE_INPUTS)
    weights = fingerprint(MISSIONS_DIR / "vv05-like", LEGACY_WEIGHTS_INPUTS)
    for key in ("requirements.z_max", "requirements.beta_max", "structure.grain_density", "controller.rate",
                "geometry.length", "design.points", "uncertainty.rho"):
        assert f"mission.toml:{key}" not in rule
    assert "mission.toml:requirements.z_max" in weights and "mission.toml:requirements.lf_gm_nominal" not in weights
    for key in ("tvc.omega_n", "delay.tau", "requirements.gmf_dispersed", "uncertainty.omega_q",
                "baseline.w_target", "trajectory.pitchover_angle"):
        assert f"mission.toml:{key}" in rule
    # the bundled missions' tables are registered with these inputs and up to date
    from vegasim.mission import check_derived

    for name in ("vv05-like", "vega-c-like"):
        doc = json.loads((MISSIONS_DIR / name / "derived.json").read_text())
        assert doc["baseline_rule.csv"]["inputs"] == list(RULE_INPUTS)
        assert doc["legacy_weights.json"]["inputs"] == list(LEGACY_WEIGHTS_INPUTS)
        check_derived(MISSIONS_DIR / name)


# ---------------------------------------------------------------- item 8: digests of what a file says

def test_code_digest_ignores_docstrings_and_comments_not_code(tmp_path):
    from vegasim._io import source_digest

    f = tmp_path / "m.py"
    f.write_text('"""A module."""\n\n\ndef g(x):\n    """Twice x."""\n    return 2 * x  # doubled\n')
    d0 = source_digest(f)
    f.write_text('"""A module, its docstring reflowed\nby a docstring pass."""\n\n\ndef g(x):\n    """Twice x\n'
                 '    (no units)."""\n    # a comment of its own\n    return 2 * x\n')
    assert source_digest(f) == d0
    f.write_text('"""A module."""\n\n\ndef g(x):\n    """Twice x."""\n    return 3 * x  # doubled\n')
    assert source_digest(f) != d0


def test_flight_code_digest_is_the_code_of_the_flight_modules(monkeypatch, tmp_path):
    from vegasim.sim import _provenance as pv

    root = tmp_path / "vegasim"
    for m in pv._FLIGHT_MODULES:
        src = pathlib.Path(pv.__file__).resolve().parent.parent / f"{m}.py"
        (root / m).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(src, root / f"{m}.py")
    monkeypatch.setattr(pv, "__file__", str(root / "sim" / "_provenance.py"))
    monkeypatch.setattr(pv, "_CODE", None)
    d0 = pv.code_digest()
    assert d0 == (monkeypatch.setattr(pv, "_CODE", None) or pv.code_digest())
    law = root / "controller" / "_law.py"
    law.write_text(law.read_text().replace('"""', '"""Edited by a docstring pass. ', 1))
    monkeypatch.setattr(pv, "_CODE", None)
    assert pv.code_digest() == d0  # a docstring pass: the records of a campaign still resume
    law.write_text(law.read_text() + "\nEXTRA = 1\n")
    monkeypatch.setattr(pv, "_CODE", None)
    assert pv.code_digest() != d0


def test_comment_and_source_edits_of_the_inputs_resume(mission_copy, edit, tmp_path):
    """A comment of a gains CSV or of a mission table, or a field's source note, is not an input:
    the campaign resumes (the mission digest hashed the files' bytes, so these edits refused it);
    a number edited is, and refuses it."""
    from vegasim.sim import run_campaign

    m = vegasim.load_mission(mission_copy)
    g = tmp_path / "g.csv"
    vegasim.baseline_schedule(m).to_csv(g)
    out = tmp_path / "S"
    run_campaign(m, out, n=2, controller=str(g), wind="moderate", workers=1, progress=False)
    before = (out / "runs.jsonl").read_text()
    g.write_text("# a note of my own on these gains\n" + g.read_text())
    aero = mission_copy / "aero.csv"
    aero.write_text("# checked against the wind-tunnel report on 2026-12-01\n" + aero.read_text())
    edit(mission_copy / "mission.toml", 'source = "paper Table 2" }', 'source = "paper Table 2 (checked)" }')
    m2 = vegasim.load_mission(mission_copy)
    run_campaign(m2, out, n=2, controller=str(g), wind="moderate", workers=1, progress=False)
    assert (out / "runs.jsonl").read_text() == before  # resumed: nothing re-run
    edit(mission_copy / "mission.toml", "z_max = { value = 500.0", "z_max = { value = 400.0")  # a number
    with pytest.raises(ValueError, match=r"field 'mission_digest'"):
        run_campaign(vegasim.load_mission(mission_copy), out, n=2, controller=str(g), wind="moderate", workers=1,
                     progress=False)


# ---------------------------------------------------------------- item 9: the smaller defects

def test_written_files_follow_the_umask(tmp_path):
    import pandas as pd

    from vegasim._io import write_csv

    old = os.umask(0o002)
    try:
        write_csv(tmp_path / "a.csv", pd.DataFrame({"x": [1.0]}), "x")
        assert (tmp_path / "a.csv").stat().st_mode & 0o777 == 0o664  # group-writable, world-readable
    finally:
        os.umask(old)
    write_csv(tmp_path / "b.csv", pd.DataFrame({"x": [1.0]}), "x")
    assert (tmp_path / "b.csv").stat().st_mode & 0o777 == 0o666 & ~old


def test_unstable_loop_prints_no_margins(capsys):
    import pandas as pd

    from vegasim.cli.margins import print_table

    req = {"lf_gm_db_min": 6.0, "dm_s_min": 0.1, "hf_gm_db_max": -6.0, "gmf_db_max": -3.0, "dmf_s_min": 0.05}
    row = {"t": 50.0, "lf_gm_db": float("inf"), "dm_s": 1.263, "wc": 2.0, "hf_gm_db": -7.0, "gmf_db": -9.0,
           "dmf_s": float("inf"), "mode1_stab": "gain", "mode2_stab": "gain", "stable": False, "pass_all": False}
    row.update({f"pass_{k}": True for k in req})
    print_table(pd.DataFrame([row, {**row, "t": 60.0, "stable": True, "pass_all": True}]), req)
    out = capsys.readouterr().out.splitlines()
    bad = next(ln for ln in out if ln.strip().startswith("50"))
    assert "inf" not in bad and "1263" not in bad and "FAIL (unstable)" in bad
    good = next(ln for ln in out if ln.strip().startswith("60"))
    assert "1263" in good and "PASS" in good
    assert "-- = the closed loop is unstable" in out[-1]


def test_mu_compare_names_its_own_option(tmp_path, capsys):
    assert main(["mu", "--compare", "nonsense", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--compare: 'nonsense' is neither 'baseline' nor an existing CSV file" in err and "--controller" not in err


def test_dispersed_zero_is_the_default_and_accepted():
    from vegasim.cli import build_parser

    args = build_parser().parse_args(["margins", "--dispersed", "0"])
    assert args.dispersed == 0 == build_parser().parse_args(["margins"]).dispersed


def test_gains_csv_with_t_shifted_from_v_ng_is_refused(mission, tmp_path):
    import pandas as pd

    from vegasim.controller import resolve_controller

    g0 = tmp_path / "g0.csv"
    vegasim.baseline_schedule(mission).to_csv(g0)
    head = g0.read_text().splitlines()[0]
    df = pd.read_csv(g0, comment="#")
    g = tmp_path / "g.csv"
    shifted = df.assign(t=df["t"] + 5.0)  # every row labelled 5 s late
    g.write_text(head + "\n" + shifted.to_csv(index=False))
    with pytest.raises(ValueError, match=r"g.csv: row \d: t = \d+ s but v_ng = .* is the nominal ascent's at "
                                         r"t = \d+ s: t and v_ng disagree by 5 s"):
        resolve_controller(mission, str(g))
    assert resolve_controller(mission, str(g0))[0].meta.get("notes") is None  # the whole schedule: silent
    one = tmp_path / "one.csv"
    one.write_text(head + "\n" + df.iloc[[4]].to_csv(index=False))
    sched, _ = resolve_controller(mission, str(one))
    assert sched.meta["notes"] == ("one point (t = 50 s): its gains are flown over the whole flight",)


def test_wind_csv_ending_below_burnout_says_so(mission, tmp_path, capsys):
    from vegasim.cli._common import check_wind

    w = tmp_path / "w.csv"
    w.write_text("altitude_m,speed_mps\n0,0\n10000,20\n")
    check_wind(mission, str(w))
    err = capsys.readouterr().err
    assert err.startswith(f"note: --wind {w}: the profile ends at 10 km, below the burnout altitude") and \
        "its last speed, 20 m/s, is held" in err
    check_wind(mission, "kourou-strong-10.5km+moderate")  # the bundled profiles: documented, not noted
    assert capsys.readouterr().err == ""


def test_fig17_bounds_and_an_empty_dmf_panel():
    import pandas as pd

    from vegasim.plots import fig17_margins_vs_time

    rows = []
    for t in (20.0, 50.0):
        for m, nom, req in (("lf_gm_db", 7.0, 0.5), ("dm_s", 0.1, 0.04), ("hf_gm_db", -7.0, -3.0),
                            ("gmf_db", -8.0, -3.0), ("dmf_s", float("inf"), 0.02)):
            rows.append({"t": t, "margin": m, "nominal": nom, "worst": nom, "requirement": req, "pass_rate": 1.0})
    fig = fig17_margins_vs_time(pd.DataFrame(rows))
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["LF-GM [dB], bound >= 0.5", "DM [ms], bound >= 40", "HF-GM [dB], bound <= -3",
                      "GMf [dB], bound <= -3", "DMf [ms], bound >= 20"]
    dmf = fig.axes[-1]
    assert not dmf.get_lines() and "no phase-stabilised mode" in dmf.texts[0].get_text()
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert not any(">=" in s or "<=" in s for s in labels)  # the sense is in each panel's title


def test_nichols_markers_sit_on_the_curve_at_their_frequency():
    import control
    from matplotlib.figure import Figure

    from synthesis.plotting import nichols_chart
    from vegasim.plots import mark_nichols_frequencies

    L = control.tf([2.0], [1.0, 1.0, 0.0])  # 2/(s(s+1)): at 1 rad/s, 20 log10(2/sqrt 2) dB, -135 deg
    omega = np.logspace(-2, 2, 801)
    ax = Figure().add_subplot()
    nichols_chart([L], ax=ax, omega=omega, phase_range=None)
    n = len(ax.get_lines())
    mark_nichols_frequencies(ax, ax.get_lines()[:1], omega, marks=((1.0, "s"),))
    x, y = ax.get_lines()[n].get_xdata()[0], ax.get_lines()[n].get_ydata()[0]
    # on the 200-points-per-decade grid the interpolation error is below 0.01 deg and 0.01 dB
    assert abs(x - (-135.0)) < 1e-2 and abs(y - 20 * np.log10(2 / np.sqrt(2))) < 1e-2
    assert "1 rad/s" in [ln.get_label() for ln in ax.get_lines()]
