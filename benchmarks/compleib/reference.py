"""The strong reference of ``bench_compleib.py``: the HIFOO-style peer from many starts, per problem,
with its best gain and an independent certificate.

For every COMPleib problem (at most ``--max-states`` states) the peer
(:func:`peer.hifoo_bfgs`, HIFOO's nonsmooth BFGS on the exact norm) runs from ``--starts``
starting gains (default 100), independent of :func:`synthesis.hinfstruct`'s starts:

* start 0 is the zero gain (the open loop, stabilised by the peer's own phase if need be);
* the others are ``S * N(0, 1) * 10**u`` entrywise, ``S`` the gain scales of
  :func:`synthesis.hinfstruct.auto_gain_scale` and ``u ~ U(-2, 0.5)`` per start (gains from a
  hundredth of the plant's own scale to three times it: the basins of small and large gains),
  from the problem's own seed ``SeedSequence([--seed, crc32(name)])``;

then the best ``--polish`` results go on with a tighter stop (``normtol = evaldist = 1e-6``,
``maxit = 5000``: HIFOO's BFGS to a sharper local minimum). The best gain is kept with its
value and a certificate that uses neither hinfstruct nor the peer's evaluation:

* ``abscissa``: the closed loop ``Fl(P, K)`` built from the raw COMPleib matrices
  (``verify.closed_loop``) has a negative spectral abscissa;
* three exact norms: SLICOT AB13DD (the peer's own, tolerance 1e-10), ``synthesis.norms.hinf_norm``
  (three methods) and a dense sweep over ``1e-8..1e8`` (40001 points, a lower bound); the stored
  value is the *largest* of the first two (a reference is never below the true norm);
* the norm is reached: ``sigma_max`` of the response at AB13DD's peak frequency, by a direct
  solve on the raw matrices, is at least ``(1 - 1e-3) gamma`` (or the bounded-real Hamiltonian of
  ``verify.py`` has an imaginary-axis eigenvalue there; both are stored);
* the norm is not exceeded: the Hamiltonian has no imaginary-axis eigenvalue at
  ``(1 + 1e-3) gamma`` (and ``sigma_max(D)`` is below it).

One job per problem (``--jobs`` at a time, one BLAS thread each); each problem's result is
written to ``--out DIR/<NAME>.json`` as soon as it finishes, and a problem whose file exists is
skipped, so a crashed or stopped run resumes where it was. ``--combine FILE`` gathers the
per-problem files into one JSON (``values``, ``gains``, ``certificates``, per-start values), the
form ``bench_compleib.py --reference`` reads. Run (once; about 1.5 h of one core)::

    nice -n 19 python benchmarks/compleib/reference.py --jobs 1 \\
        --out results/_scratch/compleib_reference | tee -a results/benchmarks/compleib_reference.log
    python benchmarks/compleib/reference.py --out results/_scratch/compleib_reference \\
        --combine benchmarks/compleib/reference.json
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time
import zlib

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parents[1]))

#: the scale exponent range of the random starts (``10**u`` times the plant's gain scale)
SCALE_EXP = (-2.0, 0.5)


def _pin_one_thread() -> None:
    for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[v] = "1"
    import threadpoolctl

    threadpoolctl.threadpool_limits(1)


def starting_gains(name: str, shape, scale, n: int, seed: int):
    """The ``n`` starting gains of problem ``name`` (see the module docstring)."""
    import numpy as np

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]))
    out = [np.zeros(shape)]
    for _ in range(n - 1):
        u = rng.uniform(*SCALE_EXP)
        out.append(scale * rng.standard_normal(shape) * 10.0**u)
    return out


def certificate(name: str, P, nmeas: int, ncon: int, K, bracket: float = 1e-3) -> dict:
    """Independent checks of the gain ``K`` (see the module docstring); ``value`` is the larger of
    AB13DD's and ``hinf_norm``'s norm."""
    import numpy as np
    from slycot import ab13dd

    import verify
    from synthesis import lft_lower
    from synthesis.norms import hinf_norm

    A, B, C, D = verify.closed_loop(name, K)
    n = A.shape[0]
    alpha = float(np.max(np.linalg.eigvals(A).real))
    if not alpha < 0:
        return {"abscissa": alpha, "value": float("inf"), "certified": False}
    g_ab, fpk = ab13dd("C", "I", "S", "D", n, B.shape[1], C.shape[0], A, np.eye(n), B, C, D, 1e-10)
    g_hn = hinf_norm(lft_lower(P, K, nmeas, ncon)).gamma
    g = float(max(g_ab, g_hn))
    w = np.logspace(-8, 8, 40001)
    I = np.eye(n)
    sweep = max(float(np.linalg.svd(C @ np.linalg.solve(1j * wi * I - A, B) + D, compute_uv=False)[0]) for wi in w)
    sd = float(np.linalg.svd(D, compute_uv=False)[0]) if D.size else 0.0
    lo, hi = (1 - bracket) * g, (1 + bracket) * g
    # reached: the response at AB13DD's peak frequency, from the raw matrices (a direct lower
    # bound), or the Hamiltonian's imaginary-axis eigenvalue (whose real part is round-off next to
    # a large |H|: the direct value decides where the two differ)
    w_pk = float(np.real(fpk))
    at_peak = sd if not (np.isfinite(w_pk) and w_pk >= 0) else float(
        np.linalg.svd(C @ np.linalg.solve(1j * w_pk * I - A, B) + D, compute_uv=False)[0])
    if g == 0.0:
        ham_reached, reached, clear = True, True, True  # the zero transfer matrix: every test holds
    else:
        ham_reached = sd >= lo or verify.imaginary_axis_eigenvalue(A, B, C, D, lo)
        reached = ham_reached or at_peak >= lo
        clear = sd < hi and not verify.imaginary_axis_eigenvalue(A, B, C, D, hi)
    return {"abscissa": alpha, "ab13dd": float(g_ab), "ab13dd_omega": float(np.real(fpk)), "hinf_norm": float(g_hn),
            "sweep_peak_1e-8_1e8_40001": sweep, "sigma_max_D": sd, "value": g,
            "sigma_at_ab13dd_omega": at_peak,
            f"hamiltonian_reached_at_(1-{bracket:g})gamma": bool(ham_reached), "reached": bool(reached),
            f"hamiltonian_clear_at_(1+{bracket:g})gamma": bool(clear),
            "certified": bool(alpha < 0 and reached and clear and sweep <= g * (1 + 1e-6))}


def run_problem(name: str, starts: int, seed: int, polish: int, cpumax: float) -> dict:
    """The reference of one problem (a JSON-ready dict)."""
    _pin_one_thread()
    import numpy as np

    import peer as peer_mod
    import problems
    from synthesis.hinfstruct import auto_gain_scale

    t0 = time.perf_counter()
    pr = problems.load(name)
    sc = auto_gain_scale(pr.P, pr.nmeas, pr.ncon)
    K0s = starting_gains(name, sc.shape, sc, starts, seed)
    def run(K0, **kw):
        # a start on which the peer raises is a failed start with its error, not a failed problem
        try:
            return peer_mod.hifoo_bfgs(pr.P, pr.nmeas, pr.ncon, K0, sc, cpumax=cpumax, **kw)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            return peer_mod.PeerResult(np.asarray(K0, float), np.inf, 0, 0, 0.0,
                                       f"raised {type(exc).__name__}: {exc}"[:120])

    runs = [run(K0) for K0 in K0s]
    gam = np.array([r.gamma for r in runs])
    order = [int(i) for i in np.argsort(gam) if np.isfinite(gam[i])][:polish]
    polished = {}
    for i in order:
        r = runs[i]
        p = run(r.K, maxit=5000, normtol=1e-6, evaldist=1e-6)
        polished[i] = p if np.isfinite(p.gamma) and p.gamma <= r.gamma else r
    row = {"problem": name, "nx": pr.nx, "starts": starts, "seed": seed, "polish": polish,
           "scale_exp": list(SCALE_EXP), "cpumax_per_start": cpumax,
           "gammas": [float(g) for g in gam], "status": [r.status for r in runs],
           "time_limited": int(sum(r.status == "time limit" for r in runs))}
    if polished:
        best_i = min(polished, key=lambda i: polished[i].gamma)
        K = np.asarray(polished[best_i].K, float)
        try:
            cert = certificate(name, pr.P, pr.nmeas, pr.ncon, K)
        except (ValueError, np.linalg.LinAlgError, ArithmeticError) as exc:
            # a check that cannot be computed (e.g. a Hamiltonian with non-finite entries): the
            # value is kept, uncertified, with the reason
            cert = {"value": float(polished[best_i].gamma), "certified": False,
                    "error": f"{type(exc).__name__}: {exc}"[:200]}
        # the basin statistics: how many starts ended within 1 % of the best (before polishing)
        g_best = cert["value"]
        row.update(best_start=best_i, gain=K.tolist(), value=g_best, certificate=cert,
                   polished={str(i): float(p.gamma) for i, p in polished.items()},
                   within_1pct=int(np.sum(gam <= 1.01 * g_best + 1e-12)))
    else:
        row.update(best_start=None, gain=None, value=float("inf"), certificate=None, polished={}, within_1pct=0)
    row["time"] = time.perf_counter() - t0
    return row


def write_row(out, row: dict) -> None:
    """``out/<problem>.json``, atomically: a file that exists is a finished problem."""
    path = pathlib.Path(out) / f"{row['problem']}.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(row, indent=1) + "\n")
    tmp.replace(path)


def add_common_args(ap: argparse.ArgumentParser) -> None:
    """The options of a resumable per-problem run (this script, ``multiseed.py``)."""
    ap.add_argument("--max-states", type=int, default=60)
    ap.add_argument("--problems", nargs="*", default=None)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", type=pathlib.Path, required=True, help="folder of the per-problem results")
    ap.add_argument("--combine", type=pathlib.Path, default=None, help="gather --out into this JSON and stop")


def pending(a, what: str, settings: str) -> list:
    """The problems of ``a`` (``--problems`` or every one of ``--max-states``) without a file in
    ``--out``, with the run's first line printed."""
    import problems

    names = a.problems or problems.names(a.max_states)
    todo = [n for n in names if not (a.out / f"{n}.json").is_file()]
    print(f"{what}: {len(todo)} of {len(names)} problems to run ({len(names) - len(todo)} done in {a.out}), "
          f"{settings}, {a.jobs} job(s), one BLAS thread each; "
          f"started {time.strftime('%Y-%m-%d %H:%M:%S %Z')}, load average {os.getloadavg()[0]:.2f}", flush=True)
    return todo


def run_jobs(job, tasks: list, jobs: int, line) -> None:
    """``job(task)`` for each task on ``jobs`` processes, each row's ``line(row)`` printed as it
    finishes (not behind a slower one)."""
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=jobs) as ex:
        for fut in as_completed([ex.submit(job, t) for t in tasks]):
            print(line(fut.result()), flush=True)
    print(f"finished {time.strftime('%Y-%m-%d %H:%M:%S %Z')}", flush=True)


def _job(args):
    name, out, starts, seed, polish, cpumax = args
    row = run_problem(name, starts, seed, polish, cpumax)
    write_row(out, row)
    return row


def _line(row: dict) -> str:
    import numpy as np

    c = row["certificate"] or {}
    return (f"{row['problem']:10s} {row['nx']:3d}  best {row['value']:12.6g}  certified {c.get('certified')}  "
            f"starts within 1 %: {row['within_1pct']:3d}/{row['starts']}  finite "
            f"{int(np.isfinite(row['gammas']).sum()):3d}  time-limited {row['time_limited']:2d}  {row['time']:7.1f} s")


#: the per-problem fields of the combined file (``--combine``), and the row field each comes from
_STORED = {"gains": "gain", "certificates": "certificate", "starts_within_1pct": "within_1pct",
           "start_values": "gammas", "time": "time"}


def _rows_of_store(store: dict) -> dict:
    """The per-problem rows kept in a combined file (what :func:`combine` needs of each), so that
    a later ``--combine`` into the same file keeps the problems whose per-problem files are gone
    (a scratch folder of another machine)."""
    rows = {}
    for n in store.get("gains", {}):
        row = {field: store[key][n] for key, field in _STORED.items() if n in store.get(key, {})}
        row["value"] = store["values"].get(n, store.get("uncertified", {}).get(n, float("inf")))
        rows[n] = row
    return rows


def _what(row: dict) -> str:
    """The settings line of the combined file, from one problem's row."""
    return (f"HIFOO-style BFGS peer (benchmarks/compleib/peer.py) from {row['starts']} starts per problem "
            f"(the zero gain and auto_gain_scale * N(0,1) * 10**U{tuple(row['scale_exp'])}, seed "
            f"{row['seed']} and the problem name), the best {row['polish']} polished (normtol = evaldist = "
            "1e-6); value = the larger of AB13DD (tol 1e-10) and synthesis.norms.hinf_norm at the best gain; "
            "certificate: abscissa < 0, bounded-real Hamiltonian bracket (1 -+ 1e-3) gamma, dense sweep "
            "(benchmarks/compleib/reference.py)")


def read_rows(out: pathlib.Path, names, kept: dict | None = None) -> tuple[dict, list]:
    """The per-problem rows of ``names`` in ``out`` (a problem without a file takes its row from
    ``kept`` if there), and the names found in neither."""
    rows, missing = {}, []
    for n in names:
        f = out / f"{n}.json"
        if f.is_file():
            rows[n] = json.loads(f.read_text())
        elif kept and n in kept:
            rows[n] = kept[n]
        else:
            missing.append(n)
    return rows, missing


def per_problem(rows: dict, fields: dict) -> dict:
    """``{key: {problem: row[field]}}`` for each ``key: field`` of ``fields``: the per-problem
    mappings of a combined file."""
    return {key: {n: r[field] for n, r in rows.items()} for key, field in fields.items()}


def combine(out: pathlib.Path, dest: pathlib.Path, names) -> None:
    """Gather the per-problem files of ``out`` into ``dest``. A problem without a file in ``out``
    keeps its entry of an existing ``dest`` (the same settings: checked on the ``what`` line)."""
    kept = _rows_of_store(json.loads(dest.read_text())) if dest.is_file() else {}
    old_what = json.loads(dest.read_text())["what"] if dest.is_file() else None
    rows, missing = read_rows(out, names, kept)
    if missing:
        print(f"combine: {len(missing)} problem(s) not finished: {' '.join(missing)}")
    fresh = [r for r in rows.values() if "starts" in r]
    if not fresh:
        print(f"combine: no per-problem file in {out}: {dest} left as it is")
        return
    whats = {_what(r) for r in fresh} | ({old_what} if old_what is not None else set())
    if len(whats) > 1:
        raise SystemExit(f"combine: the problems of {out}{' and ' + str(dest) if old_what else ''} were made "
                         f"with other settings ({' | '.join(sorted(whats))}); combine into a new file")
    store = {
        "what": _what(fresh[0]),
        "values": {n: r["value"] for n, r in rows.items() if r["certificate"] and r["certificate"]["certified"]},
        "uncertified": {n: r["value"] for n, r in rows.items() if not (r["certificate"] and r["certificate"]["certified"])},
        **per_problem(rows, _STORED),  # the fields _rows_of_store reads back
        "unfinished": missing,
    }
    dest.write_text(json.dumps(store, indent=1, allow_nan=True) + "\n")
    print(f"written {dest}: {len(store['values'])} certified values, {len(store['uncertified'])} without")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common_args(ap)
    ap.add_argument("--starts", type=int, default=100)
    ap.add_argument("--seed", type=int, default=2027)
    ap.add_argument("--polish", type=int, default=5, help="best results polished with the tight stop")
    ap.add_argument("--cpumax", type=float, default=60.0, help="peer time limit per start [s]")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if a.combine:
        import problems

        combine(a.out, a.combine, a.problems or problems.names(a.max_states))
        return
    todo = pending(a, "reference", f"{a.starts} starts, seed {a.seed}, polish {a.polish}")
    run_jobs(_job, [(n, str(a.out), a.starts, a.seed, a.polish, a.cpumax) for n in todo], a.jobs, _line)


if __name__ == "__main__":
    main()
