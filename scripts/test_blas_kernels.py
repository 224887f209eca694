#!/usr/bin/env python3
"""Run the fast test suite under several OpenBLAS kernels, each in its own process.

Why: numpy's and scipy's bundled OpenBLAS pick a kernel for the CPU at load time (Haswell,
Sandybridge, Nehalem, Prescott, ...); each kernel sums in its own order, so every matrix product,
eigenvalue and linear solve differs in its last bits from one machine to another. A test that
passes under one kernel only pins rounding (or an optimiser's path that rounding moves), not
what the method guarantees. ``OPENBLAS_CORETYPE`` forces a kernel, so one machine can play
several.

Usage (from the repository root, in the project's environment)::

    python scripts/test_blas_kernels.py                      # the default kernels, fast suite
    python scripts/test_blas_kernels.py --kernels Haswell Prescott -- -k compleib
    python scripts/test_blas_kernels.py --list               # which kernels this CPU runs

Each requested kernel is first probed in a separate process: a kernel this CPU cannot execute
(``SkylakeX`` without AVX-512 dies of an illegal instruction) or one that OpenBLAS maps to a
kernel already in the list (``Zen`` is ``Haswell`` in numpy's build) is reported and skipped;
the suite then runs once per remaining kernel, sequentially (``python -m pytest`` plus any
arguments after ``--``; the project's addopts deselect the slow tests). One line per kernel:
requested and loaded kernel, passed/failed/error counts, wall time. Exit status 1 if any run
failed, 2 if fewer than ``--min-kernels`` distinct kernels could run.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import re
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: the generic x86-64 kernels of OpenBLAS's DYNAMIC_ARCH build, newest first: any x86-64 CPU with
#: AVX2 runs them all (Prescott needs SSE3 only)
DEFAULT_KERNELS = ("Haswell", "Sandybridge", "Nehalem", "Prescott")

_PROBE = r"""
import numpy as np, scipy.linalg, threadpoolctl
a = np.random.default_rng(0).standard_normal((64, 64))
scipy.linalg.solve(a, a @ a)          # exercises the loaded kernel (an illegal instruction dies here)
cores = sorted({i.get("architecture") or "?" for i in threadpoolctl.threadpool_info()
                if i.get("internal_api") == "openblas"})
print(",".join(cores))
"""


def _env(kernel: str | None) -> dict:
    env = dict(os.environ)
    env.pop("OPENBLAS_VERBOSE", None)
    if kernel:
        env["OPENBLAS_CORETYPE"] = kernel
    env.setdefault("MPLBACKEND", "Agg")
    # this checkout's packages first (also in the subprocesses the CLI tests start), whatever is installed
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def probe(kernel: str) -> str | None:
    """The OpenBLAS core(s) loaded with ``OPENBLAS_CORETYPE=kernel`` (None: the CPU cannot run it:
    the probe died of a signal, SIGILL for an instruction set it lacks). Any other failure (no
    numpy in this Python, ...) is an error, not a kernel to skip."""
    p = subprocess.run([sys.executable, "-c", _PROBE], env=_env(kernel), capture_output=True, text=True,
                       timeout=120)
    if p.returncode < 0:
        return None
    if p.returncode != 0:
        last = (p.stderr.strip().splitlines() or ["?"])[-1]
        raise SystemExit(f"{sys.executable}: the kernel probe failed ({last}): run in the project's environment")
    return p.stdout.strip().splitlines()[-1] if p.stdout.strip() else "?"


def _count(text: str, word: str) -> int:
    m = re.findall(rf"(\d+) {word}\b", text)
    return int(m[-1]) if m else 0


def run_suite(kernel: str, pytest_args: list[str], log: pathlib.Path | None) -> dict:
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *pytest_args],
                       cwd=ROOT, env=_env(kernel), capture_output=True, text=True)
    dt = time.monotonic() - t0
    out = p.stdout + p.stderr
    if log is not None:
        log.write_text(out)
    lines = [ln for ln in out.splitlines() if re.search(r"\d+ (passed|failed|error)", ln)]
    summary = lines[-1] if lines else ""
    failed = [ln.split(" ", 1)[1].split(" - ")[0] for ln in out.splitlines() if ln.startswith(("FAILED ", "ERROR "))]
    return {"rc": p.returncode, "passed": _count(summary, "passed"), "failed": _count(summary, "failed"),
            "errors": _count(summary, "errors?"), "time": dt, "failures": failed}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kernels", nargs="+", default=list(DEFAULT_KERNELS),
                    help=f"OPENBLAS_CORETYPE values to try (default: {' '.join(DEFAULT_KERNELS)})")
    ap.add_argument("--min-kernels", type=int, default=3,
                    help="fail (exit 2) if fewer distinct kernels can run (default 3)")
    ap.add_argument("--list", action="store_true", help="probe the kernels and stop")
    ap.add_argument("--logs", type=pathlib.Path, default=None,
                    help="folder for each run's full pytest output (kernel.log)")
    ap.add_argument("pytest_args", nargs="*", help="after --: arguments passed to pytest")
    a = ap.parse_args(argv)

    runnable, seen = [], {}
    for k in a.kernels:
        core = probe(k)
        if core is None:
            print(f"{k:12s} skipped: this CPU cannot run it (the probe process died of a signal)", flush=True)
        elif core in seen:
            print(f"{k:12s} skipped: OpenBLAS loads {core}, as for {seen[core]}", flush=True)
        else:
            seen[core] = k
            runnable.append((k, core))
            if a.list:
                print(f"{k:12s} runs (OpenBLAS core {core})", flush=True)
    if a.list:
        return 0 if len(runnable) >= a.min_kernels else 2
    if a.logs is not None:
        a.logs.mkdir(parents=True, exist_ok=True)
    bad = False
    for k, core in runnable:
        r = run_suite(k, a.pytest_args, a.logs / f"{k}.log" if a.logs else None)
        ok = r["rc"] == 0
        bad |= not ok
        print(f"{k:12s} core {core:12s} {'ok    ' if ok else 'FAILED'} passed {r['passed']:4d}  failed {r['failed']:3d}  "
              f"errors {r['errors']:3d}  {r['time']:7.1f} s" + ("" if ok else f"  (pytest exit {r['rc']})"), flush=True)
        for f in r["failures"]:
            print(f"{'':12s}   {f}", flush=True)
    if len(runnable) < a.min_kernels:
        print(f"only {len(runnable)} distinct kernel(s) ran, fewer than --min-kernels {a.min_kernels}", flush=True)
        return 2
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
