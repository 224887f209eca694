"""The load front of the robust design: the mean Qalpha peak of a dispersed campaign against the
nominal low-frequency gain margin and against the drift, as the load goal's weight grows.

Issue 25 asks the robust design to cut the campaign's mean Qalpha peak by 10 % where the peak falls
in the load-relief window (40-60 s; ``kourou-strong-10.5km``), every margin held, and, if the
structure and the margins forbid it, to show the front instead. This script draws that front: the
robust design (:func:`vegasim.design.robust_schedule`: multi-model over the nominal and dispersed
design plants, the Table 2 margins as hard goals, the joint pass between the points) at the points
of the load window only (the others kept at the baseline), with the load goal's ``gain``
(:class:`vegasim.design.LoadGoal`: the wind-to-Qalpha channel, ``Qalpha_max / gain`` allowed per
``amplitude`` m/s of wind below ``w_c``) swept from none to strong. For each design it reads the
scheduled law's nominal margins every 2.5 s (:func:`vegasim.analysis.scheduled_margins`) and flies
the same dispersed campaign as the baseline (:func:`vegasim.sim.dispersed_cases`, same seed). The
robust design's worst-case loop is cut short here (``--samples``, ``--iterations``): the front is
the trade of the load channel against the margins, not a validated design.

Each finished level is appended to ``front.csv`` at once (with its settings); a re-run with the
same settings skips the levels already there, so Ctrl-C loses at most the level in progress.
Run::

    python scripts/load_front.py [--gains 0 2 8 32 128] [--flights 100] [--out vega-results/load_front]

Writes ``front.csv`` (one row per level: the load gain, the campaign means of the indicators and
their change against the baseline, the smallest nominal LF-GM, DM and largest HF-GM of the
scheduled law over 5-90 s, whether it meets every nominal Table 2 bound there and the times it
misses, the design's seconds), ``gains_<gain>.csv`` per level and ``front.png`` (a level that
misses a nominal margin is drawn hollow: not an admissible design).
"""
from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
import time

import numpy as np
import pandas as pd

INDICATORS = ("Qalpha_inf", "z_inf", "z_dot_inf", "psi_e_rms", "beta_inf")


def settings_key(a) -> str:
    """The settings a level's row depends on (a re-run with other settings starts a new file)."""
    return json.dumps({"mission": a.mission, "flights": a.flights, "wind": a.wind, "seed": a.seed,
                       "samples": a.samples, "iterations": a.iterations, "points": list(a.points),
                       "amplitude": a.amplitude, "w_c": a.w_c}, sort_keys=True)


def campaign_means(mission, controller, cases, workers: int) -> dict:
    """The means of :data:`INDICATORS` over the runs that ended ok, and the count of those runs."""
    from vegasim.sim import run_batch

    res = run_batch(mission, cases, controller=controller, workers=workers, progress=False)
    ok = [r for r in res if getattr(r, "status", None) == "ok"]
    out = {k: float(np.mean([r.metrics[k] for r in ok])) for k in INDICATORS}
    out["runs_ok"] = len(ok)
    return out


def margin_extremes(mission, schedule) -> dict:
    """The scheduled law's nominal margins every 2.5 s: smallest LF-GM [dB] and DM [s], largest HF-GM
    [dB], and the times that miss a nominal Table 2 bound (``"t: checks; ..."``, empty when none)."""
    from vegasim.analysis import failing_times, scheduled_margins

    mt = scheduled_margins(mission, schedule, every=2.5)
    fails = failing_times(mt)
    return {"lf_gm_db_min": float(mt["lf_gm_db"].min()), "dm_s_min": float(mt["dm_s"].min()),
            "hf_gm_db_max": float(mt["hf_gm_db"].max()), "nominal_ok": not fails,
            "nominal_failures": "; ".join(f"{t:g} s: {', '.join(c)}" for t, c in fails)}


def front_figure(df: pd.DataFrame, path: pathlib.Path, req_lf_gm: float) -> None:
    """Two panels: the Qalpha change against the smallest LF-GM and against the drift change."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
    q = 100 * df["Qalpha_inf_change"]
    for a, x, lab in ((ax[0], df["lf_gm_db_min"], "smallest nominal LF-GM of the scheduled law, 5-90 s [dB]"),
                      (ax[1], 100 * df["z_inf_change"], "mean drift peak against the baseline [%]")):
        a.plot(x, q, "-", color="C0", lw=1)
        ok = df["nominal_ok"].astype(bool).to_numpy()
        a.plot(x[ok], q[ok], "o", color="C0", label="every nominal Table 2 margin met, 5-90 s")
        a.plot(x[~ok], q[~ok], "o", mfc="none", color="C3", label="misses a nominal margin (not admissible)")
        labels: dict = {}  # levels that give the same design share one label ("0, 2, 8")
        for xi, qi, g in zip(x, q, df["load_gain"]):
            labels.setdefault((round(float(xi), 2), round(float(qi), 2)), []).append(f"{g:g}")  # to the plotted 0.01
        for (xi, qi), gs in labels.items():
            a.annotate(", ".join(gs), (xi, qi), textcoords="offset points", xytext=(4, 4), fontsize=8)
        a.axhline(-10, color="C3", ls="--", lw=1, label="issue 25's goal: -10 %")
        a.axhline(0, color="0.5", lw=0.8)
        a.set_xlabel(lab)
        a.set_ylabel("mean Qalpha peak against the baseline [%]")
        a.grid(alpha=0.3)
    ax[0].axvline(req_lf_gm, color="C1", ls=":", lw=1.2, label=f"Table 2 nominal LF-GM {req_lf_gm:g} dB")
    ax[0].legend(fontsize=8, loc="best")
    ax[1].legend(fontsize=8, loc="best")
    fig.suptitle("Load front of the robust design (labels: the load goal's gain; 0 = no load goal)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", default="vv05-like")
    ap.add_argument("--gains", type=float, nargs="+", default=[0.0, 2.0, 8.0, 32.0, 128.0],
                    help="load goal gains, Qalpha_max over the allowed load (0: no load goal; default 0 2 8 32 128; "
                         "the robust design's default is 2)")
    ap.add_argument("--points", type=float, nargs="+", default=[40.0, 50.0, 60.0],
                    help="design times tuned with the load goal [s] (the others kept at the baseline)")
    ap.add_argument("--amplitude", type=float, default=10.0, help="load goal: wind amplitude [m/s]")
    ap.add_argument("--w-c", dest="w_c", type=float, default=1.0, help="load goal: corner of its low-pass [rad/s]")
    ap.add_argument("--flights", type=int, default=100, help="dispersed flights per campaign (default 100)")
    ap.add_argument("--wind", default="kourou-strong-10.5km+moderate")
    ap.add_argument("--samples", type=int, default=2, help="dispersed design models per point (default 2)")
    ap.add_argument("--iterations", type=int, default=1, help="worst-case iterations per point (default 1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="vega-results/load_front")
    a = ap.parse_args(argv)
    if a.flights < 1 or any(g < 0 or not math.isfinite(g) for g in a.gains):
        ap.error("--flights must be >= 1 and every --gains value finite and >= 0")

    import vegasim
    from vegasim.controller import baseline_schedule
    from vegasim.design import LoadGoal, RobustSettings, design_inputs, robust_schedule
    from vegasim.analysis import nominal_requirements
    from vegasim.sim import dispersed_cases

    m = vegasim.load_mission(a.mission)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    csv = out / "front.csv"
    key = settings_key(a)
    done = pd.read_csv(csv) if csv.is_file() else pd.DataFrame()
    if len(done) and (done["settings"] != key).any():
        print(f"error: {csv} holds levels made with other settings; choose another --out", file=sys.stderr)
        return 2
    cases = dispersed_cases(a.flights, seed=a.seed, wind=a.wind)
    keep = tuple(float(t) for t in m.design_points if not any(abs(t - p) < 1e-9 for p in a.points))
    weights = design_inputs(m, "robust").weights
    settings = RobustSettings(samples=a.samples, max_iter=a.iterations, seed=a.seed, starts=2)
    print(f"{a.mission}: {a.flights} dispersed flights under {a.wind} (seed {a.seed}) per design; the robust design at "
          f"{', '.join(f'{t:g}' for t in a.points)} s ({a.samples} dispersed models, {a.iterations} worst-case "
          f"iteration(s)), the other points at the baseline")
    t0 = time.monotonic()
    base = campaign_means(m, baseline_schedule(m), cases, a.workers)
    base_m = margin_extremes(m, baseline_schedule(m))
    print(f"baseline: mean Qalpha peak {base['Qalpha_inf'] / 1e3 * 180 / math.pi:.1f} kPa deg, smallest LF-GM "
          f"{base_m['lf_gm_db_min']:.2f} dB ({time.monotonic() - t0:.0f} s)", flush=True)
    rows = [dict(r) for r in done.to_dict("records")]
    try:
        for g in a.gains:
            if any(abs(r["load_gain"] - g) < 1e-12 for r in rows):
                print(f"gain {g:g}: in {csv} already")
                continue
            t1 = time.monotonic()
            rs = robust_schedule(m, weights, settings=settings, keep=keep,
                                 load=LoadGoal(amplitude=a.amplitude, w_c=a.w_c, gain=g) if g > 0 else None,
                                 load_window=(min(a.points), max(a.points)), workers=a.workers, progress=False)
            secs = time.monotonic() - t1
            q = campaign_means(m, rs.schedule, cases, a.workers)
            row = {"load_gain": g, **{k: q[k] for k in INDICATORS},
                   **{f"{k}_change": q[k] / base[k] - 1.0 for k in INDICATORS}, "runs_ok": q["runs_ok"],
                   **margin_extremes(m, rs.schedule), "design_s": secs, "settings": key}
            rs.schedule.to_csv(out / f"gains_{g:g}.csv")  # the level's law, for vega margins / vega campaign
            rows.append(row)
            pd.DataFrame(rows).to_csv(csv, index=False)  # each finished level at once
            print(f"gain {g:g}: Qalpha {100 * row['Qalpha_inf_change']:+.1f} %, drift {100 * row['z_inf_change']:+.1f} %, "
                  f"drift rate {100 * row['z_dot_inf_change']:+.1f} %, smallest LF-GM {row['lf_gm_db_min']:.2f} dB, "
                  f"DM {1e3 * row['dm_s_min']:.0f} ms, largest HF-GM {row['hf_gm_db_max']:.2f} dB, "
                  f"{'every nominal margin met' if row['nominal_ok'] else 'misses ' + row['nominal_failures']} "
                  f"({secs:.0f} s design)", flush=True)
    except KeyboardInterrupt:
        print(f"interrupted: {len(rows)} levels saved in {csv}; the same command resumes", file=sys.stderr)
        return 130
    df = pd.DataFrame(rows).sort_values("load_gain")
    req = nominal_requirements(m, "nominal")["lf_gm_db_min"]
    front_figure(df, out / "front.png", req)
    (out / "baseline.json").write_text(json.dumps({"campaign_means": base, "margins": base_m, "settings": json.loads(key)},
                                                  indent=1))
    print(f"wrote {csv}, {out / 'front.png'}, {out / 'baseline.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
