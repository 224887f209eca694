"""``vega tune``: structured H-infinity designs at the design points (paper Sec. 3-4.1).

Parses the options and calls :func:`vegasim.design.design_inputs` (every input checked before
anything is computed or written), :func:`vegasim.design.tune_design`, then writes the design
(:meth:`vegasim.design.DesignResult.write`) and its figures (:func:`vegasim.plots.design_figures`).
With ``--save-weights`` a legacy design's calibrated weights also go into the mission folder
(:func:`vegasim.design.save_legacy_weights`), where the wind designs read them.
"""
from __future__ import annotations

from ..design import DESIGN_FILES, DESIGNS, LEGACY_WEIGHTS_FILE
from ._common import nonnegative_int, positive_int

__all__ = ["register", "cmd_tune"]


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
        A bad input (mission, option, file), which :func:`vegasim.cli.main` prints in one line
        with exit status 2.
    """
    import vegasim

    from .. import plots
    from .._io import check_out_dir
    from ..design import design_inputs, save_legacy_weights, tune_design

    m = vegasim.load_mission(args.mission)
    if args.save_weights and args.design != "legacy":
        raise ValueError(f"--save-weights: only the legacy design's calibrated weights are stored, not {args.design}'s")
    inputs = design_inputs(m, args.design, weights=args.weights, points=args.points, anchor=args.anchor,
                           bending_filters=not args.no_bending_filters)
    figs = ["fig9_bode.png"] if inputs.wind is None else ["fig12_gains.png", "fig13_kzd.png", "fig13_margins.csv"]
    out = check_out_dir(args.out, files=[*DESIGN_FILES, *figs])
    res = tune_design(inputs, starts=args.starts, seed=args.seed, workers=args.workers,
                      hard_goals=not args.no_hard_goals, log=print)
    # the computed gains on screen first: a later write failure cannot lose them
    import pandas as pd

    cmp = res.comparison
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(cmp[["t", "Kp", "Kd", "Kz", "Kzd", "gamma_exact"] + [c for c in cmp if c.startswith("err_")]]
              .to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    mdf = res.margins
    cols = [c for c in ("t", "lf_gm_db", "dm_s", "hf_gm_db", "gmf_db", "dmf_s", "wc") if c in mdf]
    print("nominal margins of the design (exact delay):")
    print(mdf[cols].to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    print("Table 2 nominal: " + ("every margin met at every point" if not res.failures
                                  else "NOT MET: " + ", ".join(res.failures)))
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
    sp.add_argument("--out", default=None, help="output folder (default results/tune/<design>; "
                    "results/<mission>/tune/<design> for a mission other than vv05-like)")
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
    sp.add_argument("--no-bending-filters", action="store_true",
                    help="leave the baseline's bending filters H3 H4 out of the rigid design plant (the paper's "
                         "design model; default: in it, at the TVC command, the law the gains are flown with)")

    def run(args):
        if args.out is None:
            from ._common import results_dir

            args.out = str(results_dir(args.mission, "tune", args.design))
        return cmd_tune(args)

    sp.set_defaults(func=run)
