"""``vega baseline``: the classical baseline schedule (PD + drift gains + bending filters) from the
mission's rule file, ``gains.csv``; ``--search`` searches the rule first and writes the mission's
``baseline_rule.csv``.
"""
from __future__ import annotations

from .._io import RESULTS
from ._common import positive_int

__all__ = ["register", "cmd_baseline"]


def cmd_baseline(args) -> int:
    """Write the baseline schedule ``gains.csv`` (``--search``: search and store the rule first).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega baseline`` (docs/cli.md).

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

    from .._io import check_out_dir
    from ..controller import architecture, baseline_schedule, save_rules
    from ..design import rule_cost, search_schedule
    from ._common import results_dir

    m = vegasim.load_mission(args.mission)
    out = check_out_dir(args.out or results_dir(m, "baseline"), files=("gains.csv",))
    if getattr(args, "search", False):
        print(f"searching the baseline rule of {m.name} at {len(m.design_points)} design points "
              f"({args.maxfev} cost evaluations per point, {args.workers} workers)")
        a = architecture(m)
        print(f"  filter architecture ([baseline] of mission.toml): H3 notch on mode {a['notch_mode']}, H4 low-pass "
              f"referred to mode {a['lp_mode']}, phase-stabilised modes: "
              f"{', '.join(map(str, a['phase_modes'])) or 'none (all gain-stabilised)'}")
        rules, costs = search_schedule(m, workers=args.workers, maxfev=args.maxfev)
        for t, r in rules.items():
            c, terms = rule_cost(m, t, r, w_target=m.value("baseline", "w_target"), detail=True)
            missed = ", ".join(f"{k} {v:.2f}" for k, v in terms.items() if v > 0 and k != "w_target") or "none"
            print(f"  t = {t:5.1f} s: w {r.w:.3f} rad/s, zeta {r.zeta:.3f}, notch {r.notch_ratio:.3f} x omega_"
                  f"{r.notch_mode} (zn {r.notch_zn:.3g}, zd {r.notch_zd:.3g}), low-pass {r.lp_ratio:.3f} x omega_"
                  f"{r.lp_mode} (zeta {r.lp_zeta:.3g}); cost {c:.3f}, slacked bounds missed: {missed}")
        print(f"wrote {save_rules(m, rules, costs)}")
    sched = baseline_schedule(m)
    print(sched.to_pandas().to_string(index=False, float_format=lambda x: f"{x:.5g}"))
    path = out / "gains.csv"
    sched.to_csv(path)
    print(f"wrote {path}")
    return 0


def register(sub, common) -> None:
    """Add the ``baseline`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("baseline", help="classical PD baseline schedule (writes gains.csv)"))
    sp.add_argument("--out", default=None, help=f"output folder (default {RESULTS / 'baseline'}; "
                    f"{RESULTS / '<mission>' / 'baseline'} for a mission other than vv05-like)")
    sp.add_argument("--search", action="store_true",
                    help="search the rule parameters at the design points first and write the mission's "
                         "baseline_rule.csv (minutes)")
    sp.add_argument("--workers", type=positive_int, default=2, help="processes for --search (default 2)")
    sp.add_argument("--maxfev", type=positive_int, default=400,
                    help="cost evaluations per design point for --search (default 400)")
    sp.set_defaults(func=cmd_baseline)
