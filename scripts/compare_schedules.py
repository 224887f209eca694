"""Fly gain schedules on the same dispersed flights and compare their campaign means.

The evidence behind a design choice of the robust design (which points it keeps at the baseline,
where its load window starts, docs/results.md) is a comparison of schedules on the same flights:
each schedule flies the same dispersed cases (:func:`vegasim.sim.dispersed_cases`: all 13 flags
uniform, the same seed) under each design profile with moderate turbulence, and this script prints
the change of every indicator mean against the first schedule, per profile and over all runs (the
means of Fig. 20), and whether each scheduled law meets every nominal Table 2 margin every 2.5 s
over 5-90 s (:func:`vegasim.analysis.scheduled_margins`).

``--reset T ...`` adds, for each schedule after the first, a variant with the points at times T
taken from the first schedule (e.g. the robust design with 30 and 90 s at the baseline), so that
what one point's design does to the campaigns is measured, not guessed. Run::

    python scripts/compare_schedules.py baseline results/tune/robust/gains.csv [--reset 30 90]
        [--flights 500] [--seed 1] [--out vega-results/compare.csv]

A schedule is ``baseline`` or a ``gains.csv`` (``vega tune``'s). Writes one CSV row per schedule
and profile (``all`` for every run): the indicator means and their change against the first
schedule, the runs that ended ok, the nominal failures between the points. Seeds: the bundled
campaigns use seed 0; a choice checked on another seed is not fitted to them.
"""
from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time

import numpy as np
import pandas as pd

PROFILES = ("kourou-strong-10.5km", "kourou-moderate-14km", "kourou-strong-18.5km", "kourou-moderate-22km")
INDICATORS = ("Qalpha_inf", "Qalpha_rms", "beta_inf", "beta_rms", "psi_e_inf", "psi_e_rms", "z_inf", "z_rms",
              "z_dot_inf", "z_dot_rms")

ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
ap.add_argument("schedules", nargs="+", help="'baseline' or gains.csv files; the first is the reference")
ap.add_argument("--reset", type=float, nargs="*", default=[], metavar="T",
                help="also fly each later schedule with the points at these times [s] from the first")
ap.add_argument("--mission", default="vv05-like")
ap.add_argument("--winds", nargs="+", default=list(PROFILES), help="design profiles (moderate turbulence added)")
ap.add_argument("--flights", type=int, default=500, help="dispersed flights per profile (default 500)")
ap.add_argument("--seed", type=int, default=1, help="seed of the flags (default 1; the bundled campaigns: 0)")
ap.add_argument("--workers", type=int, default=2)
ap.add_argument("--out", default=None, help="CSV of the means (default: print only)")


def load_schedule(m, spec: str):
    """``baseline`` or a gains.csv, with a one-line error naming the file."""
    from vegasim.controller import resolve_controller

    sched, _label = resolve_controller(m, spec)
    return sched


def with_points_from(sched, ref, times):
    """``sched`` with its points at ``times`` [s] replaced by ``ref``'s (same design times)."""
    from vegasim.controller import GainSchedule

    pts = []
    for p in sched.points:
        q = [r for r in ref.points if abs(r.t - p.t) < 1e-9]
        pts.append(q[0] if q and any(abs(p.t - t) < 1e-9 for t in times) else p)
    missing = [t for t in times if not any(abs(p.t - t) < 1e-9 for p in sched.points)]
    if missing:
        raise ValueError(f"--reset {missing}: not design times of '{sched.name}' ({', '.join(f'{t:g}' for t in sched.t)})")
    return GainSchedule(f"{sched.name} ({', '.join(f'{t:g}' for t in times)} s from the reference)", tuple(pts),
                        meta=dict(sched.meta))


def profile_means(m, sched, winds, flights: int, seed: int, workers: int) -> dict:
    """``{profile: {indicator: mean, "runs_ok": n}}`` and ``"all"`` over every run."""
    from vegasim.sim import dispersed_cases, run_batch

    out, every = {}, []
    for w in winds:
        res = run_batch(m, dispersed_cases(flights, seed=seed, wind=f"{w}+moderate"), controller=sched,
                        workers=workers, progress=False)
        ok = [r.metrics for r in res if getattr(r, "status", None) == "ok"]
        every += ok
        out[w] = {**{k: float(np.mean([r[k] for r in ok])) for k in INDICATORS}, "runs_ok": len(ok)}
    out["all"] = {**{k: float(np.mean([r[k] for r in every])) for k in INDICATORS}, "runs_ok": len(every)}
    return out


def main(argv=None) -> int:
    a = ap.parse_args(argv)
    if a.flights < 1:
        ap.error("--flights must be >= 1")
    import vegasim
    from vegasim.analysis import failing_times, scheduled_margins

    m = vegasim.load_mission(a.mission)
    try:
        scheds = [(s, load_schedule(m, s)) for s in a.schedules]
        if a.reset:
            scheds += [(f"{s} --reset {' '.join(f'{t:g}' for t in a.reset)}", with_points_from(sc, scheds[0][1], a.reset))
                       for s, sc in scheds[1:]]
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{a.mission}: {a.flights} dispersed flights per profile (seed {a.seed}, moderate turbulence) under "
          f"{', '.join(a.winds)}; changes against {a.schedules[0]}")
    rows, ref = [], None
    for label, sc in scheds:
        t0 = time.monotonic()
        fails = failing_times(scheduled_margins(m, sc, every=2.5))
        mean = profile_means(m, sc, a.winds, a.flights, a.seed, a.workers)
        ref = ref or mean
        for prof, v in mean.items():
            rows.append({"schedule": label, "profile": prof, **v,
                         **{f"{k}_change": v[k] / ref[prof][k] - 1.0 for k in INDICATORS},
                         "nominal_failures": "; ".join(f"{t:g} s: {', '.join(c)}" for t, c in fails)})
        print(f"\n{label} ({time.monotonic() - t0:.0f} s): "
              + ("every nominal margin met every 2.5 s" if not fails else f"misses {rows[-1]['nominal_failures']}"))
        for prof, v in mean.items():
            print(f"  {prof:22s} " + ", ".join(f"{k} {100 * (v[k] / ref[prof][k] - 1):+.1f} %" for k in INDICATORS))
    if a.out:
        out = pathlib.Path(a.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        pd.DataFrame(rows).to_csv(out, index=False, float_format="%.6g")
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
