"""A second reference for ``bench_compleib.py``: :func:`synthesis.hinfstruct` itself from many seeds.

The peer's 100 starts (``reference.py``) miss basins that hinfstruct's SQP finds (COMPleib ROC3:
the peer's best 52039, hinfstruct from another seed 2056). For every problem this script runs
``hinfstruct(P, nmeas, ncon, starts=5, seed=s)`` for each seed of ``--seeds`` (default 1-8: 40
starts, none of them the benchmark's own seed 0), keeps the lowest *certified* result
(``success``) and checks it as ``verify.py`` does, on the raw COMPleib matrices and without
hinfstruct's evaluator or ``synthesis.norms``: the closed loop's abscissa is negative, the
bounded-real Hamiltonian has no imaginary-axis eigenvalue at ``(1 + 1e-3) gamma``, and the norm is
reached at ``(1 - 1e-3) gamma`` (an imaginary-axis eigenvalue there, or the dense sweep's peak, a
lower bound, at or above it: ``verify.certified(c, gamma)``). Only certified values enter ``values``.

One job per problem (``--jobs`` at a time, one BLAS thread each), each written to
``--out DIR/<NAME>.json`` when it finishes and skipped on a re-run (resumable); ``--combine FILE``
gathers them (``values``, ``gains``, ``certificates``, per-seed gammas), the form
``bench_compleib.py --reference`` reads::

    python benchmarks/compleib/multiseed.py --jobs 2 --out results/_scratch/compleib_multiseed \\
        | tee results/benchmarks/compleib_multiseed.log
    python benchmarks/compleib/multiseed.py --out results/_scratch/compleib_multiseed \\
        --combine benchmarks/compleib/multiseed.json
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parents[1]))

import reference

#: the default seeds (the benchmark's own run is seed 0)
SEEDS = tuple(range(1, 9))


def run_problem(name: str, seeds) -> dict:
    """The best certified hinfstruct result of ``name`` over ``seeds`` (a JSON-ready dict)."""
    import threadpoolctl

    threadpoolctl.threadpool_limits(1)
    import numpy as np
    import problems
    import verify

    from synthesis import hinfstruct

    t0 = time.perf_counter()
    pr = problems.load(name)
    per_seed = {}
    best = None
    for s in seeds:
        ts = time.perf_counter()
        try:
            r = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=int(s))
        except Exception as exc:  # noqa: BLE001  (a raise is recorded, not fatal to the other seeds)
            per_seed[str(s)] = {"gamma": float("inf"), "success": False, "time": time.perf_counter() - ts,
                                "error": f"{type(exc).__name__}: {exc}"[:160]}
            continue
        per_seed[str(s)] = {"gamma": float(r.gamma), "success": bool(r.success), "time": time.perf_counter() - ts}
        if r.success and np.isfinite(r.gamma) and (best is None or r.gamma < best[1]):
            best = (int(s), float(r.gamma), np.asarray(r.K, float))
    row = {"problem": name, "nx": pr.nx, "seeds": [int(s) for s in seeds], "starts_per_seed": 5, "per_seed": per_seed}
    if best is not None:
        s, g, K = best
        try:
            cert = verify.certificate(name, K, g)
            ok = verify.certified(cert, g)
        except (ValueError, np.linalg.LinAlgError, ArithmeticError) as exc:
            cert, ok = {"error": f"{type(exc).__name__}: {exc}"[:200]}, False
        row.update(best_seed=s, value=g, gain=K.tolist(), certificate=cert, certified=ok)
    else:
        row.update(best_seed=None, value=float("inf"), gain=None, certificate=None, certified=False)
    row["time"] = time.perf_counter() - t0
    return row


def _job(args):
    name, out, seeds = args
    row = run_problem(name, seeds)
    reference.write_row(out, row)
    return row


def _line(row: dict) -> str:
    gs = [v["gamma"] for v in row["per_seed"].values()]
    spread = max(gs) / min(gs) if min(gs) > 0 else float("nan")
    return (f"{row['problem']:10s} {row['nx']:3d}  best {row['value']:12.6g} (seed {row['best_seed']})  "
            f"certified {row['certified']}  seeds' gamma max/min {spread:9.4g}  {row['time']:7.1f} s")


def combine(out: pathlib.Path, dest: pathlib.Path, names) -> None:
    import verify

    rows, missing = reference.read_rows(out, names)
    for r in rows.values():
        # the certificate judged again from its stored checks (the rule of verify.certified today)
        c = r["certificate"]
        r["certified"] = bool(c and "abscissa" in c and verify.certified(c, r["value"]))
    if not rows:
        raise SystemExit(f"combine: no per-problem file in {out}")
    seeds = sorted({tuple(r["seeds"]) for r in rows.values()})
    if len(seeds) > 1:
        raise SystemExit(f"combine: the problems of {out} were run with other seeds ({seeds}); combine apart")
    store = {
        "what": (f"synthesis.hinfstruct, 5 starts from each seed of {list(seeds[0])} (benchmarks/compleib/multiseed.py), "
                 "the lowest certified result (success) per problem, with its gain and an independent certificate "
                 "(benchmarks/compleib/verify.py: abscissa < 0, bounded-real Hamiltonian clear at (1 + 1e-3) gamma, the "
                 "norm reached at (1 - 1e-3) gamma by the Hamiltonian or the dense sweep's peak); only certified values "
                 "in 'values'"),
        "values": {n: r["value"] for n, r in rows.items() if r["certified"]},
        "uncertified": {n: r["value"] for n, r in rows.items() if not r["certified"]},
        **reference.per_problem(rows, {"best_seed": "best_seed", "gains": "gain", "certificates": "certificate",
                                       "per_seed": "per_seed", "time": "time"}),
        "unfinished": missing,
    }
    dest.write_text(json.dumps(store, indent=1, allow_nan=True) + "\n")
    print(f"written {dest}: {len(store['values'])} certified values, {len(store['uncertified'])} without"
          + (f"; {len(missing)} unfinished: {' '.join(missing)}" if missing else ""))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    reference.add_common_args(ap)
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if a.combine:
        import problems

        combine(a.out, a.combine, a.problems or problems.names(a.max_states))
        return
    todo = reference.pending(a, "multiseed", f"seeds {a.seeds}, 5 starts each")
    reference.run_jobs(_job, [(n, str(a.out), a.seeds) for n in todo], a.jobs, _line)


if __name__ == "__main__":
    main()
