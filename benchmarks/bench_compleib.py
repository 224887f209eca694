"""Benchmark: :func:`synthesis.hinfstruct` on the COMPleib library against a HIFOO-style peer.

COMPleib (F. Leibfritz 2004; the problems transcribed to ``benchmarks/compleib/data`` by
``benchmarks/compleib/extract.py``, see the README there) poses the static-output-feedback
H-infinity problem ``min_K ||Fl(P, K)||_inf`` on plants from aircraft, helicopters, reactors,
structures... This script runs every problem of at most ``--max-states`` states with 5 random
starts, seed 0, and, from the *same* random starts, the Python peer
:func:`benchmarks.compleib.peer.hifoo_bfgs` (HIFOO's nonsmooth BFGS on the exact norm, its
defaults). Per problem: ``gamma`` (exact), the best known value (the lowest of the published
ones in ``compleib/published.json``, this run's, and the stored references: by default the
issue's values ``compleib/issue10_values.json``, the certified values that hinfstruct found
below all others, ``compleib/verified.json``, the strong reference ``compleib/reference.json``
(the peer from 100 starts, ``compleib/reference.py``) and the second reference
``compleib/multiseed.json`` (hinfstruct from seeds 1-8, ``compleib/multiseed.py``)), the
ratio, the time, ``success``, and the same for the peer. Summary: problems within 1 % of the
best known, failures by class, median time per problem by size, time and gamma ratios against
the peer.

Each problem runs in a worker process pinned to one BLAS thread (``--jobs`` problems at a time;
the timings are per problem on one core, in the same process for both methods, hinfstruct
first). Run as::

    python benchmarks/bench_compleib.py [--jobs 2] [--max-states 60] [--problems AC1 HE1 ...] \\
        | tee results/benchmarks/bench_compleib.log

``--boundary-margin 0`` runs hinfstruct without its boundary re-run (the behaviour before it), to
compare the two on the same machine.

A reference run of the peer with more starts (the "independent multi-start nonsmooth BFGS" of
the best known values) is written by ``--write-reference FILE --reference-starts 20`` and read
back by ``--reference FILE``.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "compleib"))


def _pin_one_thread() -> None:
    """One BLAS thread in this process (the environment variables come too late once numpy is
    loaded; threadpoolctl sets the running library)."""
    for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[v] = "1"
    import threadpoolctl

    threadpoolctl.threadpool_limits(1)


def run_problem(name: str, starts: int, seed: int, peer: bool, peer_starts: int | None = None,
                peer_cpumax: float = 60.0, boundary_margin: float | None = None) -> dict:
    """hinfstruct and (optionally) the peer on one problem; a dict of the results
    (``boundary_margin``: that argument of :func:`synthesis.hinfstruct`, ``None`` its default)."""
    _pin_one_thread()
    import numpy as np
    import peer as peer_mod
    import problems

    from synthesis import hinfstruct
    from synthesis.hinfstruct import auto_gain_scale

    from synthesis.hinfstruct import plant_scale

    pr = problems.load(name)
    row = {"problem": name, "nx": pr.nx, "nmeas": pr.nmeas, "ncon": pr.ncon,
           "plant_scale": plant_scale([pr.P], pr.nmeas, pr.ncon)}
    try:
        t0 = time.perf_counter()
        r = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=starts, seed=seed, boundary_margin=boundary_margin)
        row.update(time=time.perf_counter() - t0, gamma=float(r.gamma), gamma_grid=float(r.gamma_grid),
                   success=bool(r.success), norm_certified=bool(r.norm_certified), error="",
                   iterations=int(sum(s.iterations for s in r.starts)),
                   boundary_reruns=int(sum("re-run with SQP margin" in s.status for s in r.starts)),
                   stab_fail=int(sum(s.status == "stabilisation failed" for s in r.starts)),
                   status=min((s for s in r.starts if np.isfinite(s.gamma)), key=lambda s: s.gamma).status
                   if np.isfinite(r.gamma) else "no stabilising gain")
        K0s = [s.K0 for s in r.starts]
    except Exception as exc:  # a raise is a failure class of its own
        row.update(time=np.nan, gamma=np.inf, gamma_grid=np.inf, success=False, norm_certified=False,
                   error=f"{type(exc).__name__}: {exc}"[:160], iterations=0, stab_fail=0, status="raised")
        rng = np.random.default_rng(seed)
        sc = auto_gain_scale(pr.P, pr.nmeas, pr.ncon)
        K0s = [sc * rng.standard_normal(sc.shape) for _ in range(starts)]
        traceback.print_exc()
    if peer:
        sc = auto_gain_scale(pr.P, pr.nmeas, pr.ncon)
        if peer_starts and peer_starts > len(K0s):
            rng = np.random.default_rng(seed + 1)
            K0s = K0s + [sc * rng.standard_normal(sc.shape) for _ in range(peer_starts - len(K0s))]
        t0 = time.perf_counter()
        out = [peer_mod.hifoo_bfgs(pr.P, pr.nmeas, pr.ncon, K0, sc, cpumax=peer_cpumax) for K0 in K0s]
        peer_time = time.perf_counter() - t0
        # the peer's own value is AB13DD's at tolerance 1e-7, which can miss a peak (COMPleib TMD:
        # 1.0 reported, 2.77 exact): its gains are re-checked by synthesis.norms.hinf_norm (three
        # methods, untimed) and the larger value kept, so that no best-known value rests on a
        # missed peak
        verified = [_verified_norm(pr, o.K, o.gamma) for o in out]
        row.update(peer_time=peer_time, peer_gamma=float(min(verified)),
                   peer_gamma_ab13dd=float(min(o.gamma for o in out)),
                   peer_iterations=int(sum(o.iterations for o in out)),
                   peer_stab_fail=int(sum(o.status == "stabilisation failed" for o in out)),
                   peer_time_limited=int(sum(o.status == "time limit" for o in out)))
    return row


def _verified_norm(pr, K, gamma: float) -> float:
    """The larger of ``gamma`` and :func:`synthesis.norms.hinf_norm` of ``Fl(P, K)`` (``inf`` for
    an unstable loop)."""
    import numpy as np

    from synthesis import lft_lower
    from synthesis.norms import hinf_norm

    if not np.isfinite(gamma):
        return float(gamma)
    try:
        return float(max(gamma, hinf_norm(lft_lower(pr.P, K, pr.nmeas, pr.ncon)).gamma))
    except ValueError:  # unstable or ill-posed
        return float("inf")


def _fmt(x, w=11):
    import math

    if isinstance(x, float) and math.isinf(x):
        return f"{'inf':>{w}s}"
    return f"{x:{w}.6g}"


def add_run_args(ap: argparse.ArgumentParser) -> None:
    """The problem selection and run options shared with ``compleib/cost_model.py``."""
    ap.add_argument("--max-states", type=int, default=60)
    ap.add_argument("--problems", nargs="*", default=None)
    ap.add_argument("--starts", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="problems run at a time (one core each)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_args(ap)
    ap.add_argument("--no-peer", action="store_true")
    ap.add_argument("--reference", type=pathlib.Path, nargs="*",
                    default=[p for p in (HERE / "compleib" / "issue10_values.json", HERE / "compleib" / "verified.json",
                                         HERE / "compleib" / "reference.json", HERE / "compleib" / "multiseed.json")
                             if p.is_file()],
                    help="stored best values (JSON with a 'values' mapping), e.g. a --write-reference run")
    ap.add_argument("--write-reference", type=pathlib.Path, default=None)
    ap.add_argument("--reference-starts", type=int, default=20)
    ap.add_argument("--csv", type=pathlib.Path, default=None, help="per-problem table (CSV)")
    ap.add_argument("--rows", type=pathlib.Path, default=None,
                    help="JSON lines file: each finished problem appended at once; a re-run resumes from it")
    ap.add_argument("--from-csv", type=pathlib.Path, default=None,
                    help="re-summarise a table written by --csv (best known values recomputed)")
    ap.add_argument("--peer-cpumax", type=float, default=60.0,
                    help="peer time limit per start [s] (HIFOO's options.cpumax; its best point is kept)")
    ap.add_argument("--boundary-margin", type=float, default=None,
                    help="hinfstruct's boundary_margin [rad/s] (default: its own; 0: no boundary re-run, "
                         "the behaviour before it)")
    a = ap.parse_args(argv)

    import numpy as np
    import pandas as pd
    import problems

    names = a.problems or problems.names(a.max_states)
    published = {k: v["value"] for k, v in json.loads((HERE / "compleib" / "published.json").read_text()).items()
                 if not k.startswith("_")}
    reference: dict = {}
    basins: dict = {}  # per problem, the final value of each of the strong reference's random starts
    for f in a.reference or []:
        store = json.loads(f.read_text())
        for k, v in store["values"].items():
            reference[k] = min(v, reference.get(k, np.inf))
        basins.update(store.get("start_values", {}))
    if a.from_csv:
        df = pd.read_csv(a.from_csv, keep_default_na=False, na_values=[""])
        df["error"] = ["" if not isinstance(e, str) else e for e in df["error"]]
        df["best_known"] = [min([v for v in (g, pg, published.get(p, np.inf), reference.get(p, np.inf))
                                 if np.isfinite(v)], default=np.inf)
                            for p, g, pg in zip(df["problem"], df["gamma"], df["peer_gamma"])]
        summary(df, "peer_gamma" not in df, basins, a.starts)
        return
    if a.write_reference:
        print(f"reference run: the peer from {a.reference_starts} starts on {len(names)} problems")
        with ProcessPoolExecutor(max_workers=a.jobs) as ex:
            rows = list(ex.map(_ref_job, [(n, a.reference_starts, a.seed, a.peer_cpumax) for n in names]))
        a.write_reference.write_text(json.dumps({
            "what": f"HIFOO-style BFGS peer (benchmarks/compleib/peer.py), best of {a.reference_starts} starts",
            "values": {r["problem"]: r["peer_gamma"] for r in rows}}, indent=1) + "\n")
        print(f"written {a.write_reference}")
        return

    print(f"COMPleib: {len(names)} problems of at most {a.max_states} states, {a.starts} starts, seed {a.seed}, "
          f"{a.jobs} problem(s) at a time, one BLAS thread each"
          + ("" if a.boundary_margin is None else f", hinfstruct boundary_margin={a.boundary_margin:g}"))
    t_all = time.perf_counter()
    rows = []
    if a.rows and a.rows.is_file():  # resume: the problems already in the file are not run again
        rows = [json.loads(x) for x in a.rows.read_text().splitlines() if x.strip()]
        rows = [r for r in rows if r["problem"] in names]
        print(f"resumed: {len(rows)} problem(s) from {a.rows}")
    done = {r["problem"] for r in rows}
    jobs = [(n, a.starts, a.seed, not a.no_peer, None, a.peer_cpumax, a.boundary_margin) for n in names
            if n not in done]
    hdr = (f"{'problem':10s} {'nx':>3s} {'gamma':>11s} {'best known':>11s} {'ratio':>7s} {'time s':>7s} "
           f"{'success':>7s} | {'peer gamma':>11s} {'peer s':>7s} {'g/peer':>7s} {'t_peer/t':>8s}  status")
    print(hdr)
    with ProcessPoolExecutor(max_workers=a.jobs) as ex:
        # each problem as it finishes (recorded and printed at once, not behind a slower one); the
        # table below is put back in the library's order
        for fut in as_completed([ex.submit(_job, j) for j in jobs]):
            row = fut.result()
            cands = [v for v in (row["gamma"], row.get("peer_gamma", np.inf), published.get(row["problem"], np.inf),
                                 reference.get(row["problem"], np.inf)) if np.isfinite(v)]
            row["best_known"] = min(cands) if cands else np.inf
            rows.append(row)
            if a.rows:  # each finished problem at once (a crash loses nothing)
                with a.rows.open("a") as f:
                    f.write(json.dumps(row) + "\n")
            ratio = row["gamma"] / row["best_known"] if np.isfinite(row["best_known"]) and row["best_known"] > 0 else np.nan
            pg = row.get("peer_gamma", np.nan)
            print(f"{row['problem']:10s} {row['nx']:3d} {_fmt(row['gamma'])} {_fmt(row['best_known'])} "
                  f"{ratio:7.4f} {row['time']:7.2f} {str(row['success']):>7s} | {_fmt(pg)} "
                  f"{row.get('peer_time', np.nan):7.2f} {row['gamma'] / pg if pg else np.nan:7.4f} "
                  f"{row.get('peer_time', np.nan) / row['time']:8.2f}  {row['status'][:60]}{' ' + row['error'] if row['error'] else ''}",
                  flush=True)
    df = pd.DataFrame(rows)
    # the best known again over every row (resumed rows were judged by the references of their run)
    df["best_known"] = [min([v for v in (g, pg, published.get(p, np.inf), reference.get(p, np.inf)) if np.isfinite(v)],
                            default=np.inf)
                        for p, g, pg in zip(df["problem"], df["gamma"], df.get("peer_gamma", df["gamma"]))]
    df = df.set_index("problem").loc[[n for n in names if n in set(df["problem"])]].reset_index()
    if a.csv:
        df.to_csv(a.csv, index=False, float_format="%.10g")
    summary(df, a.no_peer, basins, a.starts)
    print(f"\nwall time {time.perf_counter() - t_all:.0f} s")


def _job(args):
    return run_problem(*args)


def _ref_job(args):
    name, n, seed, cpumax = args
    return run_problem(name, 1, seed, True, peer_starts=n, peer_cpumax=cpumax)


def basin_model(df, within, nz, basins: dict, starts: int) -> str:
    """What the strong reference's basin statistics predict for ``starts`` random starts: on each
    problem with a nonzero optimum and stored start values, the share ``p`` of the reference's
    starts that ended within 1 % of the best known, and ``1 - (1 - p)**starts`` the chance that at
    least one of ``starts`` such starts does; their sum is the expected count within 1 %, the
    Poisson-binomial tail the chance of reaching 95 %. A yardstick of how rare the best basins
    are, beside hinfstruct's count on the same problems."""
    import numpy as np

    sel = [i for i in df.index if nz[i] and df.at[i, "problem"] in basins]
    if not sel:
        return ""
    probs = []
    for i in sel:
        v = np.asarray(basins[df.at[i, "problem"]], float)
        probs.append(float(np.mean(v <= 1.01 * df.at[i, "best_known"])) if v.size else 0.0)
    hit = 1.0 - (1.0 - np.asarray(probs)) ** starts
    dist = np.array([1.0])
    for q in hit:
        dist = np.convolve(dist, [1.0 - q, q])
    need = int(np.ceil(0.95 * len(sel)))
    rare = sum(p <= 0.03 for p in probs)
    return (f"basin model: with the strong reference's basin shares, {starts} random starts of its method would "
            f"come within 1 % on {hit.sum():.1f} of these {len(sel)} problems on average (P(>= {need}) = "
            f"{dist[need:].sum():.2g}; the best basin from <= 3 of 100 of its starts on {rare}); hinfstruct: "
            f"{int(sum(bool(within[i]) for i in sel))}")


def summary(df, no_peer: bool, basins: dict | None = None, starts: int = 5) -> None:
    import numpy as np

    scale = df["plant_scale"].fillna(0.0) if "plant_scale" in df else 0.0 * df["gamma"]
    fin = np.isfinite(df["best_known"])
    # an optimum at 0 (AC1, UWV, NN10: the norm can be driven towards 0): the best known below 1e-6
    # of the plant's scale (synthesis.hinfstruct.plant_scale), reached when gamma is too
    zero = fin & (df["best_known"] <= 1e-6 * scale)
    # 1 % relative, with an absolute 1e-6 of the plant's scale (an optimum at 0)
    within = fin & (df["gamma"] <= 1.01 * df["best_known"] + 1e-6 * scale)
    raised = df["error"] != ""
    nostab = ~raised & ~np.isfinite(df["gamma"])
    nz = fin & ~zero
    print("\n== summary ==")
    print(f"problems: {len(df)}; with a known finite optimum: {int(fin.sum())}; "
          f"hinfstruct within 1 % of the best known: {int(within.sum())} of {int(fin.sum())} "
          f"({100 * within.sum() / max(fin.sum(), 1):.1f} %); on those with a nonzero optimum "
          f"{int((within & nz).sum())} of {int(nz.sum())} ({100 * (within & nz).sum() / max(nz.sum(), 1):.1f} %, "
          f"goal >= 95 %)")
    line = basin_model(df, within, nz, basins or {}, starts)
    if line:
        print(line)
    reached = zero & (df["gamma"] <= 1e-6 * scale)
    print(f"optimum at 0 (best known <= 1e-6 plant_scale): {int(zero.sum())} problems"
          + (f" ({', '.join(df.loc[zero, 'problem'])})" if zero.any() else "")
          + f", gamma below 1e-6 plant_scale on {int(reached.sum())}"
          + (f"; not on {', '.join(df.loc[zero & ~reached, 'problem'])}" if (zero & ~reached).any() else ""))
    print(f"failure classes: raised {int(raised.sum())}"
          + (f" ({', '.join(df.loc[raised, 'problem'])})" if raised.any() else "")
          + f"; no stabilising gain {int(nostab.sum())}"
          + (f" ({', '.join(df.loc[nostab, 'problem'])})" if nostab.any() else "")
          + f"; finite but > 1 % above the best known {int((fin & ~within & np.isfinite(df['gamma'])).sum())}"
          + (f" ({', '.join(df.loc[fin & ~within & np.isfinite(df['gamma']), 'problem'])})"
             if (fin & ~within & np.isfinite(df['gamma'])).any() else "")
          + f"; success False with a finite gamma {int((~df['success'] & np.isfinite(df['gamma'])).sum())}"
          + (f" ({', '.join(df.loc[~df['success'] & np.isfinite(df['gamma']), 'problem'])})"
             if (~df['success'] & np.isfinite(df['gamma'])).any() else ""))
    t = df["time"]
    print(f"median time per problem: {np.nanmedian(t):.2f} s (all), "
          + ", ".join(f"{np.nanmedian(t[(df.nx > lo) & (df.nx <= hi)]):.2f} s ({lo + 1}-{hi} states, "
                      f"{int(((df.nx > lo) & (df.nx <= hi)).sum())})"
                      for lo, hi in ((0, 5), (5, 10), (10, 20), (20, 60)) if ((df.nx > lo) & (df.nx <= hi)).any()))
    if no_peer:
        return
    both = np.isfinite(df["gamma"]) & np.isfinite(df["peer_gamma"])
    g_ok = df["gamma"] <= 1.001 * df["peer_gamma"] + 1e-6 * scale
    faster = df["time"] < df["peer_time"]
    print(f"peer: median time {np.nanmedian(df['peer_time']):.2f} s; faster than the peer on "
          f"{int(faster.sum())} of {len(df)} problems, faster with a gamma no worse than 0.1 % above it on "
          f"{int((faster & g_ok).sum())} ({100 * (faster & g_ok).mean():.1f} %, goal >= 90 %)")
    r = (df["peer_time"] / df["time"])[both]
    gr = (df["gamma"] / df["peer_gamma"])[both]
    print(f"time ratio peer/hinfstruct: median {np.median(r):.2f}, min {np.min(r):.2f}, max {np.max(r):.2f}; "
          f"gamma ratio hinfstruct/peer: median {np.median(gr):.4f}, better (< 0.999) on {int((gr < 0.999).sum())}, "
          f"worse (> 1.001) on {int((gr > 1.001).sum())}"
          + (f" ({', '.join(df.loc[both & (df['gamma'] > 1.001 * df['peer_gamma']), 'problem'])})"
             if (gr > 1.001).any() else ""))
    print(f"peer: no stabilising gain on {int((~np.isfinite(df['peer_gamma'])).sum())}, hinfstruct finite there on "
          f"{int((~np.isfinite(df['peer_gamma']) & np.isfinite(df['gamma'])).sum())}; stopped by its time limit on "
          f"{int((df['peer_time_limited'] > 0).sum())} problems")


if __name__ == "__main__":
    main()
