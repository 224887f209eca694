"""``vega tune``: structured H-infinity designs at the 9 design points (paper Sec. 3-4.1).

``--design legacy`` recovers the baseline: weights from the Table 3 guidelines, calibrated
automatically per point (:func:`vegasim.design.calibrate_point`) unless ``--weights FILE`` gives
stored calibrated weights. ``--design wind-moderate|wind-severe`` uses the legacy weights with
the Dryden filter at the wind input and ``W_w = 3``. Every design's rigid design plant carries
the baseline's fixed filters of the point, the law the gains are flown with: H1 on the attitude
measurement and the bending filters H3 H4 at the TVC command (:func:`vegasim.design.design_plant`;
``--no-bending-filters`` leaves H3 H4 out, the paper's rigid design model). ``weights.json``
records which (``meta.bending_filters``), and stored weights made with the other design plant are
refused (a file without the record predates the filters: made without them). Writes ``gains.csv`` (``t, v_ng, Kp, Kd, Kz,
Kzd``, baseline filters, ``gamma`` (gridded lower bound), ``gamma_exact``), ``weights.json`` and
the figures (Fig. 9 for legacy, Fig. 12-13 for the wind designs).
"""
from __future__ import annotations

import pathlib
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pandas as pd

__all__ = ["register", "cmd_tune", "tune_schedule"]

#: the legacy design's weights, relative to a project folder (what ``vega tune --design legacy`` writes)
DEFAULT_LEGACY_WEIGHTS = pathlib.Path("results/tune/legacy/weights.json")


def legacy_weights_candidates(mission=None) -> list[pathlib.Path]:
    """Where ``--design wind-*`` looks for the legacy weights without ``--weights``, in order:
    ``results/tune/legacy/weights.json`` under the current folder (a legacy design run here),
    then the same file in the vegasim repository (the stored, calibrated weights next to the
    bundled missions), so the command also works when run outside the repository. For a mission
    other than ``vv05-like`` the file is ``results/<mission>/tune/legacy/weights.json``
    (:func:`vegasim._io.results_dir`): another launcher never takes the bundled mission's weights."""
    from ._io import results_dir
    from .mission import MISSIONS_DIR

    rel = DEFAULT_LEGACY_WEIGHTS if mission is None else results_dir(mission, "tune", "legacy", "weights.json")
    here = pathlib.Path.cwd() / rel
    repo = MISSIONS_DIR.parent / rel
    return [here] if here.resolve() == repo.resolve() else [here, repo]


def find_legacy_weights(mission=None) -> pathlib.Path:
    """The first of :func:`legacy_weights_candidates` that exists; a one-line ValueError if none."""
    cands = legacy_weights_candidates(mission)
    for c in cands:
        if c.is_file():
            return c
    raise ValueError("no legacy weights for the wind design: looked for " + " and ".join(map(str, cands))
                     + "; run 'vega tune --design legacy' first or give --weights FILE")


def _weights_meta(path) -> dict:
    """``meta`` of a weights JSON (:func:`vegasim.design.save_weights`; ``{}`` without one). A
    one-line ValueError naming the file if it cannot be read."""
    import json

    p = pathlib.Path(path)
    try:
        doc = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{p}: cannot read weights JSON: {exc}") from None
    meta = doc.get("meta", {}) if isinstance(doc, dict) else {}
    return meta if isinstance(meta, dict) else {}


def weights_bending_filters(path) -> bool:
    """``meta.bending_filters`` of a weights JSON (:func:`vegasim.design.save_weights`): whether its
    design plant had the bending filters H3 H4; a file without the record predates the option and
    was made without them (``False``). A one-line ValueError naming the file if it cannot be read."""
    v = _weights_meta(path).get("bending_filters", False)
    if not isinstance(v, bool):
        raise ValueError(f"{path}: meta.bending_filters must be true or false, got {v!r}")
    return v


def check_weights_design_plant(path, bending: bool, mission=None, times=()) -> None:
    """Refuse stored weights calibrated on another design plant than this run's: with or without
    the bending filters H3 H4, or (with ``mission``) other fixed filters at one of the ``times``
    than the mission's baseline has today (``meta.design_filters``, e.g. after a re-searched
    baseline rule; compared to 1e-6 relative, the rule file's 10 digits). The weights are
    calibrated *for* a plant, and tuning another with them gives neither design's gains.
    One-line ValueError naming the file, the point and the remedy."""
    stored = weights_bending_filters(path)
    if stored != bending:
        have = "with" if stored else "without"
        want = "with" if bending else "without"
        fix = ("omit --no-bending-filters" if stored else "pass --no-bending-filters")
        raise ValueError(f"{path}: weights calibrated {have} the bending filters H3 H4 in the design plant, "
                         f"this run tunes {want} them: recalibrate with 'vega tune --design legacy' "
                         f"(same filter option) or {fix}")
    rec = _weights_meta(path).get("design_filters")
    if mission is None or not isinstance(rec, dict):
        return
    now = design_filters_record(mission, times, bending)
    for key, cur in now.items():
        if key in rec and not _same_filters(rec[key], cur):
            raise ValueError(f"{path}: weights calibrated at t = {key} s with other fixed filters than the "
                             f"baseline's today (meta.design_filters {rec[key]} against {cur}): recalibrate "
                             "with 'vega tune --design legacy'")


def _same_filters(a, b, rtol: float = 1e-6) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_filters(a[k], b[k], rtol) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same_filters(x, y, rtol) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return abs(a - b) <= rtol * max(abs(a), abs(b))
    return a == b


def design_filters_record(m, times, bending: bool) -> dict:
    """The fixed filters of each point's design plant, for ``weights.json``: the baseline's H1
    ``(h1_wz, h1_wp)`` and, with ``bending``, its H3 H4 parameters (rad/s, dampings)."""
    from .design import baseline_filters, baseline_h1

    out = {}
    for t in times:
        h1 = baseline_h1(m, t)
        rec = {"h1": None if h1 is None else [float(x) for x in h1]}
        rec["bending"] = baseline_filters(m, t) if bending else None
        out[f"{t:g}"] = rec
    return out


def _baseline(m):
    """Baseline gains DataFrame and schedule (:mod:`vegasim.baseline`)."""
    from .baseline import baseline_gains, baseline_schedule

    return baseline_gains(m), baseline_schedule(m)


#: the mission of a worker process, loaded once by :func:`_init_worker`: a new Mission object
#: rebuilds its symbolic model and trajectory (about 1.2 s, measured), which per job made the
#: 2-worker schedule slower than one process
_WORKER_MISSION = None


def _init_worker(mission_name: str) -> None:
    global _WORKER_MISSION
    import vegasim

    _WORKER_MISSION = vegasim.load_mission(mission_name)


def _job(args, mission=None):
    t, wdict, wind, starts, seed, Kb, calibrate, hard, bending = args
    from .design import DesignWeights, calibrate_point, margin_goals, tune_point

    m = mission if mission is not None else _WORKER_MISSION
    w = DesignWeights.from_dict(wdict) if wdict is not None else None
    filters = "baseline" if bending else None
    if calibrate:
        c = calibrate_point(m, t, Kb, weights0=w, starts=starts, seed=seed, filters=filters)
        return t, c.weights.to_dict(), c.K.tolist(), float("nan"), float(c.gamma)
    kw = {}
    if hard:  # the nominal Table 2 margins of the flexible loop with the baseline's filters
        from .baseline import baseline_schedule

        pt = [p for p in baseline_schedule(m).points if abs(p.t - t) < 1e-9][0]
        kw["constraints"] = margin_goals(m, t, pt)
    tp = tune_point(m, t, w, wind=wind, starts=starts, seed=seed, filters=filters, **kw)
    return t, tp.weights.to_dict(), tp.K.tolist(), tp.gamma_grid, tp.gamma


def tune_schedule(mission_name: str, times, weights: dict, wind=None, starts=5, seed=0, workers=1,
                  K_baseline: dict | None = None, calibrate=False, progress=True, hard_goals=False,
                  bending_filters: bool = True) -> pd.DataFrame:
    """Tune (or calibrate and tune) every design time; returns ``t, Kp, Kd, Kz, Kzd, gamma,
    gamma_exact`` and a ``weights`` column of dicts. ``gamma`` is the gridded bound (NaN after a
    calibration), ``gamma_exact`` the exact norm. ``hard_goals``: the nominal Table 2 margins of
    the flexible loop with the baseline's filters as hard goals (:func:`vegasim.design.margin_goals`).
    ``bending_filters``: the baseline's H3 H4 at the TVC command of the design plant
    (:func:`vegasim.design.design_plant` ``filters``; ``False``: the paper's rigid model without them)."""
    from tqdm import tqdm

    import vegasim

    # load (and validate) the mission here, so that a bad name or file fails with its own
    # one-line error rather than as a broken worker pool
    m = vegasim.load_mission(mission_name)
    jobs = [(float(t), weights[float(t)].to_dict() if weights.get(float(t)) is not None else None,
             wind, starts, seed, None if K_baseline is None else K_baseline[float(t)], calibrate, hard_goals,
             bool(bending_filters))
            for t in times]
    rows = []
    bar = tqdm(total=len(jobs), desc="design points", disable=not progress)
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                                 initargs=(mission_name,)) as ex:
            for r in ex.map(_job, jobs):
                rows.append(r)
                bar.update()
    else:
        for j in jobs:
            rows.append(_job(j, m))
            bar.update()
    bar.close()
    df = pd.DataFrame([{"t": t, **dict(zip(("Kp", "Kd", "Kz", "Kzd"), K)), "gamma": g, "gamma_exact": ge,
                        "weights": w} for t, w, K, g, ge in rows])
    return df.sort_values("t").reset_index(drop=True)


def cmd_tune(args) -> int:
    import vegasim
    from .controller import GainSchedule
    from .design import DesignWeights, load_weights, save_weights
    from .operating_point import operating_point
    from . import tune_plots

    from ._io import atomic_path, check_out_dir
    from .cli import _check_positive_int
    from .provenance import portable_path

    m = vegasim.load_mission(args.mission)
    _check_positive_int(args.workers, "--workers")
    _check_positive_int(args.starts, "--starts")
    times = [float(t) for t in (args.points or m.design_points)]
    if len(set(times)) < len(times):
        raise ValueError(f"--points: a design time is given twice ({', '.join(f'{t:g}' for t in times)})")
    bad = [t for t in times if not 1.0 <= t <= m.burn_time]
    if bad:
        raise ValueError(f"--points {bad[0]:g}: design times must lie in [1, {m.burn_time:g}] s "
                         "(the linear model starts at 1 s)")
    wind = None if args.design == "legacy" else args.design.split("-", 1)[1]
    wfile = args.weights
    if wfile is None and wind is not None:
        wfile = str(find_legacy_weights(m))
    files = ["gains.csv", "weights.json", "comparison.csv", "margins.csv"] + (
        ["fig9_bode.png"] if wind is None else ["fig12_gains.png", "fig13_kzd.png", "fig13_margins.csv"])
    out = check_out_dir(args.out, files=files)
    base_df, base_sched = _baseline(m)
    Kb = {float(r.t): np.array([r.Kp, r.Kd, r.Kz, r.Kzd]) for r in base_df.itertuples()}
    missing_b = [t for t in times if t not in Kb]
    if missing_b:
        raise ValueError(f"--points {missing_b[0]:g}: not a design point of the baseline "
                         f"({', '.join(f'{t:g}' for t in Kb)} s)")
    bending = not args.no_bending_filters
    if wfile is not None:
        weights = load_weights(wfile)
        check_weights_design_plant(wfile, bending, m, times)
        missing = [t for t in times if t not in weights]
        if missing:
            raise ValueError(f"{wfile}: no weights for t = {missing}")
        calibrate = False
    else:
        weights = {t: None for t in times}
        calibrate = True
    if wind is not None:
        weights = {t: w.replace(W_w=3.0) for t, w in weights.items()}
    # the calibration's first point and the figures' point: the middle design time (50 s of the
    # bundled mission's 5-90 s)
    anchor = sorted(times)[len(times) // 2] if args.anchor is None else float(args.anchor)
    if anchor not in times:
        raise ValueError(f"--anchor {anchor:g}: not one of the design times ({', '.join(f'{t:g}' for t in times)} s)")
    print(f"vega tune --design {args.design}: {len(times)} points, {args.starts} random starts, "
          + (f"calibrating the weights (continuation from t = {anchor:g} s outwards)" if calibrate
             else f"weights from {wfile}"))
    cal = None
    if calibrate:
        import time

        from .design import calibrate_schedule

        t0 = time.perf_counter()
        cal = calibrate_schedule(args.mission, times, Kb, anchor=anchor, workers=args.workers,
                                 starts=args.starts, seed=args.seed, filters="baseline" if bending else None)
        weights = {t: c.weights for t, c in cal.items()}
        cal_params = {f"{t:g}": list(c.params) for t, c in cal.items()}
        print(f"calibration: {time.perf_counter() - t0:.0f} s, "
              + ", ".join(f"t={t:g}: {c.n_tunings} tunings" for t, c in cal.items()))
        calibrate = False  # final tuning below: the calibrated weights, random starts, seed
    hard = wind is not None and not args.no_hard_goals
    if hard:
        print("hard goals at every point: the nominal Table 2 LF/HF gain margins and delay margin of the "
              "flexible loop with the baseline's filters (vegasim.design.margin_goals)")
    df = tune_schedule(args.mission, times, weights, wind=wind,
                       starts=args.starts, seed=args.seed, workers=args.workers, K_baseline=Kb,
                       calibrate=calibrate, hard_goals=hard, bending_filters=bending)
    used = {float(r.t): DesignWeights.from_dict(r.weights) for r in df.itertuples()}
    rel = {f"{r.t:g}": float(np.max(np.abs((np.array([r.Kp, r.Kd, r.Kz, r.Kzd]) - Kb[r.t]) / np.abs(Kb[r.t]))))
           for r in df.itertuples()}
    cmp = df[["t", "Kp", "Kd", "Kz", "Kzd", "gamma_exact"]].copy()
    for g in ("Kp", "Kd", "Kz", "Kzd"):
        cmp[f"{g}_base"] = [Kb[t][("Kp", "Kd", "Kz", "Kzd").index(g)] for t in cmp["t"]]
        cmp[f"err_{g}_%"] = 100 * (cmp[g] - cmp[f"{g}_base"]) / cmp[f"{g}_base"].abs()
    # the computed gains on screen first: a later write failure cannot lose them
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(cmp[["t", "Kp", "Kd", "Kz", "Kzd", "gamma_exact"] + [c for c in cmp if c.startswith("err_")]]
              .to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    pts = []
    for r in df.itertuples():
        base = base_sched.at(operating_point(m, r.t).v_ng)
        from dataclasses import replace

        pts.append(replace(base, t=float(r.t), Kp=r.Kp, Kd=r.Kd, Kz=r.Kz, Kzd=r.Kzd,
                           v_ng=float(operating_point(m, r.t).v_ng)))
    sched = GainSchedule(name=f"hinfstruct-{args.design}", points=tuple(pts))
    sched.to_csv(out / "gains.csv", extra=df[["gamma", "gamma_exact"]])
    # the exact nominal margins of the design (exact delay, both modes), checked against Table 2
    from .loops import margins_table

    mdf = margins_table(m, sched, delay="exact", times=[p.t for p in pts])
    checks = [c for c in mdf.columns if c.startswith("pass_") and c != "pass_all"] + ["stable"]
    fails = [f"t={r['t']:g} s {c[len('pass_'):] if c.startswith('pass_') else 'unstable'}"
             for _, r in mdf.iterrows() for c in checks if not r[c]]
    with atomic_path(out / "margins.csv") as tmp:
        mdf.to_csv(tmp, index=False, float_format="%.6g")
    cols = [c for c in ("t", "lf_gm_db", "dm_s", "hf_gm_db", "gmf_db", "dmf_s", "wc") if c in mdf]
    print("nominal margins of the design (exact delay):")
    print(mdf[cols].to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    print("Table 2 nominal: " + ("every margin met at every point" if not fails
                                  else "NOT MET: " + ", ".join(fails)))
    meta = {"design": args.design, "mission": m.name, "seed": args.seed, "starts": args.starts,
            "hard_goals": bool(hard), "bending_filters": bending,
            "design_filters": design_filters_record(m, times, bending), "table2_nominal_met": not fails, "table2_nominal_failures": fails,
            "source": portable_path(wfile) if wfile else "calibrated (vegasim.design.calibrate_schedule)",
            "baseline_source": getattr(base_df, "attrs", {}).get("source", "vegasim.baseline"),
            "K_baseline": {f"{t:g}": [float(k) for k in Kb[t]] for t in times},
            "max_rel_error": rel}
    if cal:
        meta["calibration_tunings"] = {f"{t:g}": c.n_tunings for t, c in cal.items()}
        meta["calibrated_weights"] = cal_params
    with atomic_path(out / "weights.json") as tmp:
        save_weights(tmp, used, meta=meta)
    with atomic_path(out / "comparison.csv") as tmp:
        cmp.to_csv(tmp, index=False, float_format="%.6g")
    print(f"wrote {out / 'gains.csv'}, {out / 'weights.json'}, {out / 'comparison.csv'}")
    tf = anchor
    Kt = df.loc[df["t"] == tf, ["Kp", "Kd", "Kz", "Kzd"]].to_numpy().ravel()
    if wind is None:
        p = tune_plots.fig9_bode(m, tf, used[tf], Kb[tf], Kt, out / "fig9_bode.png", bending_filters=bending)
        print(f"wrote {p}")
    else:
        scheds = {"baseline": base_df}
        leg = pathlib.Path(args.out).parent / "legacy" / "gains.csv"
        if leg.is_file():
            scheds["legacy H-inf"] = pd.read_csv(leg, comment="#")
        for other in ("wind-moderate", "wind-severe"):
            f = pathlib.Path(args.out).parent / other / "gains.csv"
            if other != args.design and f.is_file():
                scheds[other] = pd.read_csv(f, comment="#")
        scheds[args.design] = df
        p = tune_plots.fig12_gains(scheds, out / "fig12_gains.png")
        print(f"wrote {p}")
        tab = tune_plots.fig13_kzd(m, tf, [p for p in pts if p.t == tf][0], out / "fig13_kzd.png",
                                   label=args.design)
        with atomic_path(out / "fig13_margins.csv") as tmp:
            tab.to_csv(tmp, index=False, float_format="%.6g")
        print(tab.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
        print(f"wrote {out / 'fig13_kzd.png'}")
    return 0


def register(sub, common) -> None:
    """Add the ``tune`` subcommand (called by :func:`vegasim.cli.build_parser`)."""
    sp = common(sub.add_parser("tune", help="structured H-infinity designs at the design points (Sec. 3-4.1)"))
    sp.add_argument("--design", choices=("legacy", "wind-moderate", "wind-severe"), default="legacy")
    sp.add_argument("--out", default=None, help="output folder (default results/tune/<design>; "
                    "results/<mission>/tune/<design> for a mission other than vv05-like)")
    sp.add_argument("--weights", default=None,
                    help="JSON of calibrated weights per point (skips the calibration); wind designs default to "
                         f"{DEFAULT_LEGACY_WEIGHTS} under the current folder, else the one stored in the repository")
    sp.add_argument("--starts", type=int, default=5, help="random starts per point (default 5)")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--workers", type=int, default=2, help="parallel processes over the points (default 2)")
    sp.add_argument("--points", type=float, nargs="*", default=None, help="subset of design times [s]")
    sp.add_argument("--anchor", type=float, default=None,
                    help="legacy calibration: the design time calibrated first, the others by continuation "
                         "outwards from it (default the middle design time); also the figures' point")
    sp.add_argument("--no-hard-goals", action="store_true",
                    help="wind designs: tune without the Table 2 margin hard goals (the objective alone)")
    sp.add_argument("--no-bending-filters", action="store_true",
                    help="leave the baseline's bending filters H3 H4 out of the rigid design plant (the paper's "
                         "design model; default: in it, at the TVC command, the law the gains are flown with)")

    def run(args):
        if args.out is None:
            from ._io import results_dir

            args.out = str(results_dir(args.mission, "tune", args.design))
        return cmd_tune(args)

    sp.set_defaults(func=run)
