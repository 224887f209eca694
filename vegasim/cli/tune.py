"""``vega tune``: structured H-infinity designs at the design points (paper Sec. 3-4.1).

Parses the options and calls :func:`vegasim.design.design_inputs` (every input checked before
anything is computed or written), :func:`vegasim.design.tune_design`, then writes the design
(:meth:`vegasim.design.DesignResult.write`) and its figures (:func:`vegasim.plots.design_figures`).
With ``--save-weights`` a legacy design's calibrated weights also go into the mission folder
(:func:`vegasim.design.save_legacy_weights`), where the wind designs read them.
"""
from __future__ import annotations

from ..design import DESIGN_FILES, DESIGNS, LEGACY_WEIGHTS_FILE, ROBUST_FILES
from ._common import add_keep_stale, load_mission, nonnegative_float, nonnegative_int, positive_int

__all__ = ["register", "cmd_tune", "CALIBRATION_CHECKPOINT"]

#: the saved calibrated points of a legacy design in its output folder (what a re-run resumes from)
CALIBRATION_CHECKPOINT = "calibration.jsonl"


def cmd_tune(args) -> int:
    """Design the gains at the design points and write the design and its figures.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega tune`` (docs/cli.md), ``out`` set (the registered command
        fills in its default first).

    Returns
    -------
    int
        The exit status: 0.

    Raises
    ------
    ValueError
        A bad input (mission, option, file), another process writing the output folder, which
        :func:`vegasim.cli.main` prints in one line with exit status 2.
    vegasim._io.Interrupted
        On Ctrl-C: how many calibrated points are saved (the same command resumes).
    """
    from .._io import check_out_dir, folder_lock
    from ..design import design_inputs

    m = load_mission(args)
    if args.save_weights and args.design != "legacy":
        raise ValueError(f"--save-weights: only the legacy design's calibrated weights are stored, not {args.design}'s")
    inputs = design_inputs(m, args.design, weights=args.weights, points=args.points, anchor=args.anchor,
                           bending_filters=not args.no_bending_filters)
    from .. import plots

    robust = args.design == "robust"
    figs = (["fig9_bode.png"] if inputs.wind is None else ["fig12_gains.png"] if robust else
            ["fig12_gains.png", "fig13_kzd.png", "fig13_margins.csv"])
    if robust and not args.no_check:
        figs += list(plots.ROBUST_FIGURES)
    out = check_out_dir(args.out, files=[*DESIGN_FILES, *(ROBUST_FILES if robust else ()), *figs,
                                         CALIBRATION_CHECKPOINT])
    with folder_lock(out, "tune output folder"):  # one writer: its saved calibration and its results
        return _tune(m, args, inputs, out)


def _tune(m, args, inputs, out) -> int:
    from .. import plots
    from ..design import save_legacy_weights, tune_design

    robust = args.design == "robust"
    settings = None
    if robust:
        from ..design import RobustSettings

        settings = RobustSettings(samples=args.samples, max_iter=args.iterations, n_mc=args.mc, seed=args.seed,
                                  time_budget=args.time_budget, starts=min(args.starts, 2),
                                  keep_met_start=not args.redesign_met)
    load = "default"
    if robust and args.load_gain is not None:
        from ..design import LoadGoal

        load = LoadGoal(gain=args.load_gain) if args.load_gain > 0 else None
    refine = None
    if robust and args.refine_load:
        from ..design import RefineSettings
        from ..environment.wind import make_wind
        from ..sim import flight_set_objective

        winds = [w if "+" in w else f"{w}+moderate" for w in args.refine_winds]
        for w in winds:
            make_wind(w)  # a bad spec fails here, before the design
        rset = RefineSettings(points=tuple(args.refine_points), maxfev=args.refine_maxfev)
        refine = (flight_set_objective(m, winds, n=args.refine_flights, seed=args.seed + 1000), rset)
    ck = out / CALIBRATION_CHECKPOINT if inputs.calibrate else None
    if ck is not None and ck.is_file():
        print(f"resuming the calibration from the points saved in {ck} (those made from other inputs are not used)")
    try:
        res = tune_design(inputs, starts=args.starts, seed=args.seed, workers=args.workers,
                          hard_goals=not args.no_hard_goals, log=print, checkpoint=ck, robust=settings,
                          every=args.every, check=not args.no_check, check_samples=args.mc, refine=refine,
                          load=load)
    except KeyboardInterrupt:
        from .._io import Interrupted

        if ck is None:
            raise Interrupted("no design written (a design takes minutes; nothing of it is saved before it ends)") \
                from None
        n = sum(1 for ln in ck.read_text().splitlines() if ln.strip()) if ck.is_file() else 0
        raise Interrupted(f"{n} calibrated points saved in {ck}; run the same command again to resume") from None
    # the computed gains on screen first: a later write failure cannot lose them
    import pandas as pd

    cmp = res.comparison
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(cmp[["t", "Kp", "Kd", "Kz", "Kzd", "gamma_exact"] + [c for c in cmp if c.startswith("err_")]]
              .to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    mdf = res.margins
    cols = [c for c in ("t", "lf_gm_db", "dm_s", "hf_gm_db", "gmf_db", "dmf_s", "wc") if c in mdf]
    print("nominal margins of the design (exact delay):")
    show = mdf[cols].map(lambda x: f"{x:.4g}" if isinstance(x, float) else x)
    if "stable" in mdf:  # the margins of an unstable loop are numbers, not margins
        show.loc[~mdf["stable"].astype(bool).to_numpy(), [c for c in cols if c != "t"]] = "unstable"
    print(show.to_string(index=False))
    print("Table 2 nominal: " + ("every margin met at every point" + (f" and every {args.every:g} s between them"
                                                                     if args.every else "")
                                  if not res.failures else "NOT MET: " + ", ".join(res.failures)))
    if res.check is not None:
        print("robust requirements (read by the analysis tools: vegasim.design.check_requirements):")
        print(res.check.table().to_string(index=False, float_format=lambda x: f"{x:.4g}"))
        fl = res.check.failures()
        print("robust requirements: " + ("all met" if not fl else "NOT MET: " + "; ".join(fl)))
    res.write(out)
    print(f"wrote {out / 'gains.csv'}, {out / 'weights.json'}, {out / 'comparison.csv'}")
    if args.save_weights:
        print(f"wrote {save_legacy_weights(m, out / 'weights.json')} (registered in {m.path / 'derived.json'})")
    paths, tab = plots.design_figures(res, out)
    if tab is not None:
        print(tab.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    for p in paths:
        print(f"wrote {p}")
    return 0


def register(sub, common) -> None:
    """Add the ``tune`` subcommand (called by :func:`vegasim.cli.build_parser`).

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("tune", help="structured H-infinity designs at the design points (Sec. 3-4.1)"))
    sp.add_argument("--design", choices=DESIGNS, default="legacy")
    sp.add_argument("--out", default=None, help="output folder (default vega-results/tune/<design>; "
                    "vega-results/<mission>/tune/<design> for a mission other than vv05-like)")
    sp.add_argument("--weights", default=None,
                    help="JSON of calibrated weights per point (skips the calibration); wind designs default to "
                         f"the mission's calibrated legacy weights ({LEGACY_WEIGHTS_FILE} in its folder)")
    sp.add_argument("--starts", type=positive_int, default=5, help="random starts per point (default 5)")
    sp.add_argument("--seed", type=nonnegative_int, default=0)
    sp.add_argument("--workers", type=positive_int, default=2, help="parallel processes over the points (default 2)")
    sp.add_argument("--points", type=float, nargs="*", default=None, help="subset of design times [s]")
    sp.add_argument("--anchor", type=float, default=None,
                    help="legacy calibration: the design time calibrated first, the others by continuation "
                         "outwards from it (default the middle design time); also the figures' point")
    sp.add_argument("--no-hard-goals", action="store_true",
                    help="wind designs: tune without the Table 2 margin hard goals (the objective alone)")
    sp.add_argument("--save-weights", action="store_true",
                    help=f"legacy design: also store the calibrated weights in the mission folder ({LEGACY_WEIGHTS_FILE}, "
                         "registered in derived.json), where the wind designs read them")
    sp.add_argument("--every", type=float, default=2.5, metavar="DT",
                    help="read the scheduled law every DT s between the points (margins_every.csv); the designs with "
                         "hard goals (wind, robust) get a joint pass that makes it meet the nominal margins there "
                         "(default 2.5; 0: only at the points)")
    sp.add_argument("--samples", type=nonnegative_int, default=6,
                    help="robust: seeded dispersed models of the first design besides the nominal (default 6)")
    sp.add_argument("--iterations", type=nonnegative_int, default=3,
                    help="robust: worst-case iterations per point after the first design (default 3)")
    sp.add_argument("--mc", type=positive_int, default=1000,
                    help="robust: LFT Monte Carlo samples per point of the worst-case search and of the check "
                         "(default 1000)")
    sp.add_argument("--time-budget", type=float, default=float("inf"), metavar="S",
                    help="robust: seconds per point after which no new worst-case iteration starts (default none: "
                         "a budget makes the design depend on the machine's speed)")
    sp.add_argument("--redesign-met", action="store_true",
                    help="robust: design every point, also one without a load goal whose baseline gains already meet "
                         "every requirement (default: such a point keeps the baseline; RobustSettings.keep_met_start)")
    sp.add_argument("--load-gain", type=nonnegative_float, default=None, metavar="G",
                    help="robust: weight of the load channel at 30-60 s, Qalpha_max / G allowed per 10 m/s of wind "
                         "below 1 rad/s (default 64, from the load front in results/load_front; 0: no load channel)")
    sp.add_argument("--refine-load", action="store_true",
                    help="robust: then tune the gains of --refine-points on nonlinear flights for the Qalpha peak, the "
                         "linear requirements as hard constraints (vegasim.design.refine_load_robust)")
    sp.add_argument("--refine-points", type=float, nargs="+", default=[40.0, 50.0], metavar="T",
                    help="robust --refine-load: the design times tuned [s] (default 40 50)")
    sp.add_argument("--refine-winds", nargs="+", default=["kourou-strong-10.5km"], metavar="WIND",
                    help="robust --refine-load: the wind profiles of the flight set (moderate turbulence added; default "
                         "kourou-strong-10.5km)")
    sp.add_argument("--refine-flights", type=positive_int, default=6,
                    help="robust --refine-load: dispersed flights per wind (seed + 1000; default 6)")
    sp.add_argument("--refine-maxfev", type=positive_int, default=400,
                    help="robust --refine-load: flight-set evaluations per refinement (default 400)")
    sp.add_argument("--no-check", action="store_true",
                    help="robust: skip the requirements check by the analysis tools (dispersed LFT samples, mu at "
                         "every point for the design and the baseline) and Fig. 16-18")
    sp.add_argument("--no-bending-filters", action="store_true",
                    help="leave the baseline's bending filters H3 H4 out of the rigid design plant (the paper's "
                         "design model; default: in it, at the TVC command, the law the gains are flown with)")

    def run(args):
        if args.out is None:
            from ._common import results_dir

            args.out = str(results_dir(args.mission, "tune", args.design))
        return cmd_tune(args)

    add_keep_stale(sp)
    sp.set_defaults(func=run)
