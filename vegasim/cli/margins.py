"""``vega margins``: the Table 2 loop margins of a gain schedule, nominal and dispersed, and the Nichols charts.

Registered by :func:`vegasim.cli.build_parser` through :func:`register`. Units at this edge: the
printed table gives gains in dB, delay margins in ms and frequencies in rad/s; the CSV files keep
SI units (dB, s, rad/s) and say so in their header line.
"""
from __future__ import annotations

import math

import numpy as np

from .._io import RESULTS
from ._common import load_schedule, nonnegative_int, positive_int

__all__ = ["register", "cmd_margins"]


def _fmt(x: float, scale: float = 1.0, width: int = 8, prec: int = 1) -> str:
    if isinstance(x, str):
        return f"{x:>{width}}"
    if math.isnan(x):
        return f"{'n/a':>{width}}"
    if math.isinf(x):
        return f"{('+' if x > 0 else '-') + 'inf':>{width}}"
    return f"{x * scale:{width}.{prec}f}"


def print_table(df, req) -> None:
    """Print a margins table at the user's edge: dB, ms, rad/s; ``*`` marks a failed requirement.

    Parameters
    ----------
    df : pandas.DataFrame
        :func:`vegasim.analysis.margins_table` (SI units).
    req : dict
        The bounds it was checked against (dB, s).
    """
    head = (f"{'t [s]':>6} {'LF-GM[dB]':>10} {'DM[ms]':>8} {'wc[r/s]':>8} {'HF-GM[dB]':>10} "
            f"{'GMf[dB]':>8} {'DMf[ms]':>8} {'mode1':>6} {'mode2':>6} {'stable':>6}  verdict")
    print(head)
    print(f"{'req.':>6} {'>= %g' % req['lf_gm_db_min']:>10} {'>= %g' % (1e3 * req['dm_s_min']):>8} {'':>8} "
          f"{'<= %g' % req['hf_gm_db_max']:>10} {'<= %g' % req['gmf_db_max']:>8} "
          f"{'>= %g' % (1e3 * req['dmf_s_min']):>8}")
    for _, r in df.iterrows():
        def mark(key):
            return " " if r[f"pass_{key}"] else "*"
        print(f"{r['t']:6.0f} {_fmt(r['lf_gm_db'], width=9)}{mark('lf_gm_db_min')} "
              f"{_fmt(r['dm_s'], 1e3, 7, 0)}{mark('dm_s_min')} {_fmt(r['wc'], width=8, prec=2)} "
              f"{_fmt(r['hf_gm_db'], width=9)}{mark('hf_gm_db_max')} {_fmt(r['gmf_db'], width=7)}"
              f"{mark('gmf_db_max')} {_fmt(r['dmf_s'], 1e3, 7, 0)}{mark('dmf_s_min')} "
              f"{r.get('mode1_stab', ''):>6} {r.get('mode2_stab', ''):>6} {str(bool(r['stable'])):>6}  "
              f"{'PASS' if r['pass_all'] else 'FAIL'}")
    print("(* = requirement not met; GMf over gain-stabilised modes, DMf over phase-stabilised modes; "
          "+-inf = no such mode)")


def nichols_figure(mission, schedule, path, req, delta=None):
    """Write the paper's Fig. 16a: Nichols chart of the design points, exact delay, bending in the loop.

    Parameters
    ----------
    mission : Mission
        The mission.
    schedule : vegasim.controller.GainSchedule
        The schedule.
    path : path-like
        The PNG written.
    req : dict
        The Table 2 bounds of the exclusion zone (dB, s).
    delta : dict, optional
        Uncertainty flags ``{flag: value}`` in [-1, 1]; None: nominal.
    """
    from matplotlib.figure import Figure

    from synthesis.plotting import nichols_chart

    from ..analysis import ExactDelayLoop, loop_grid, open_loop
    from ..plant import operating_point

    loops, labels, grids = [], [], []
    for t in mission.design_points:
        pt = schedule.at(operating_point(mission, float(t), delta).v_ng)
        L = open_loop(mission, float(t), pt, delta, delay="exact")
        loops.append(L)
        labels.append(f"t = {t:g} s")
        grids.append(loop_grid(L.rational if isinstance(L, ExactDelayLoop) else L))
    omega = np.unique(np.concatenate(grids))
    omega = omega[(omega >= 0.01) & (omega <= 200.0)]
    fig = Figure(figsize=(9, 7), constrained_layout=True)
    ax = fig.add_subplot()
    nichols_chart(loops, ax=ax, labels=labels, requirements=req, omega=omega, phase_range=(-720.0, 0.0),
                  zone_label="exclusion zone (Table 2)")
    ax.set_ylim(-40.0, 40.0)
    ax.set_title(f"Open loop broken at the TVC command, schedule '{schedule.name}', mission {mission.name}\n"
                 f"(nominal; exact {mission.value('delay', 'tau') * 1e3:g} ms delay, actuator and 2 bending modes; "
                 "0.01-200 rad/s)", fontsize=10)
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    from .._io import save_figure

    save_figure(fig, path, dpi=130)


def cmd_margins(args) -> int:
    """Print and write the Table 2 margins of a schedule (and, with ``--dispersed``, the dispersed ones).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega margins`` (docs/cli.md).

    Returns
    -------
    int
        The exit status: 0, or 1 with ``--strict`` when a requirement fails.

    Raises
    ------
    ValueError
        A bad input (mission, option, file), which :func:`vegasim.cli.main` prints in one line
        with exit status 2.
    """
    import vegasim

    from .._io import check_out_dir, write_csv
    from ..analysis import margins_table, nominal_requirements
    from ._common import results_dir

    m = vegasim.load_mission(args.mission)
    sched = load_schedule(m, args.controller)
    out = check_out_dir(args.out or results_dir(m, "margins"), files=("margins.csv", "nichols.png")
                        + (("dispersed.csv", "dispersed_samples.csv") if args.dispersed else ()))
    req = nominal_requirements(m)
    df = margins_table(m, sched, delay="exact", requirements=req)
    print(f"loop margins of schedule '{sched.name}' on mission {m.name} (nominal, exact delay, "
          "2 bending modes; loop broken at the controller output)")
    print_table(df, req)
    path = out / "margins.csv"
    write_csv(path, df, f"margins of schedule '{sched.name}' on {m.name}, nominal, Table 2 nominal bounds; "
              "gains [dB], delay margins [s], frequencies [rad/s], t [s]")
    print(f"wrote {path}")
    path = out / "nichols.png"
    nichols_figure(m, sched, path, req)
    print(f"wrote {path}")
    ok = bool(df["pass_all"].all())
    if args.dispersed:
        ok = _dispersed(m, sched, args, out) and ok
    return 0 if ok or not args.strict else 1


def print_dispersed(summary) -> None:
    """Print dispersed margins at the user's edge (dB, ms); ``*`` marks a worst case beyond the bound.

    Parameters
    ----------
    summary : pandas.DataFrame
        :meth:`vegasim.analysis.DispersedMargins.summary` (SI units).
    """
    units = {"lf_gm_db": ("LF-GM", "dB", 1.0), "dm_s": ("DM", "ms", 1e3), "hf_gm_db": ("HF-GM", "dB", 1.0),
             "gmf_db": ("GMf", "dB", 1.0), "dmf_s": ("DMf", "ms", 1e3)}
    print(f"{'t [s]':>6} " + " ".join(f"{units[k][0] + '[' + units[k][1] + ']':>17}" for k in units)
          + f" {'stable':>7}")
    for t, grp in summary.groupby("t", sort=True):
        cells = []
        for k, (_, _, sc) in units.items():
            r = grp[grp["margin"] == k].iloc[0]
            mark = " " if r["pass_rate"] == 1.0 else "*"
            cells.append(f"{_fmt(r['worst'], sc, 7, 1 if sc == 1.0 else 0)}{mark}{100 * r['pass_rate']:6.1f}%  ")
        st = grp[grp["margin"] == "stable"].iloc[0]
        print(f"{t:6.0f} " + " ".join(cells) + f" {100 * st['pass_rate']:6.1f}%")
    print("(worst stable sample, then the pass rate over all samples; * = some sample misses the dispersed "
          "bound; an unstable sample fails every margin)")


def _dispersed(m, sched, args, out) -> bool:
    from .._io import write_csv
    from ..analysis import dispersed_margins

    res = dispersed_margins(m, sched, n=args.dispersed, seed=args.seed, workers=args.workers, via=args.via)
    summ = res.summary()
    req = res.requirements
    print(f"\ndispersed margins: {res.n} samples per point (all {len(res.flags)} flags uniform on [-1, 1], "
          f"seed {res.seed}; loops via {res.meta['via']}); bounds LF-GM >= {req['lf_gm_db_min']:g} dB, DM >= {1e3 * req['dm_s_min']:g} ms, "
          f"HF-GM <= {req['hf_gm_db_max']:g} dB, GMf <= {req['gmf_db_max']:g} dB, DMf >= {1e3 * req['dmf_s_min']:g} ms")
    print_dispersed(summ)
    path = out / "dispersed.csv"
    write_csv(path, summ, f"dispersed margins of schedule '{sched.name}' on {m.name}: {res.n} samples per point, "
              f"flags {' '.join(res.flags)} uniform on [-1, 1], seed {res.seed}; Table 2 dispersed bounds; "
              "nominal/worst/requirement in the margin's SI unit (dB or s); flag columns: the worst sample")
    print(f"wrote {path}")
    path = out / "dispersed_samples.csv"
    write_csv(path, res.samples, f"every dispersed sample of schedule '{sched.name}' on {m.name} (seed {res.seed}): "
              "flags, margins [dB, s, rad/s], stable (Pade delay)")
    print(f"wrote {path}")
    from ..plots import dispersed_nichols_figure, fig17_margins_vs_time

    path = out / "dispersed_margins.png"
    fig17_margins_vs_time(summ, f"Schedule '{sched.name}' on {m.name}: margins versus time, nominal and MC-based "
                          f"worst case of {res.n} samples per point (Fig. 17)").savefig(path, dpi=130)
    print(f"wrote {path}")
    path = out / "nichols_dispersed.png"
    dispersed_nichols_figure(m, sched, res, 60.0).savefig(path, dpi=130)
    print(f"wrote {path}")
    return bool((summ["pass_rate"] == 1.0).all())


def register(sub, common) -> None:
    """Add the ``margins`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("margins", help="Table 2 loop margins of a gain schedule at the design "
                                                "points, with a Nichols chart"))
    sp.add_argument("--controller", default="baseline",
                    help="'baseline' or a gain-schedule CSV (t, Kp, Kd, Kz, Kzd[, v_ng, filters])")
    sp.add_argument("--out", default=None, help=f"output folder of margins.csv, nichols.png (default "
                    f"{RESULTS / 'margins'}; {RESULTS / '<mission>' / 'margins'} for a mission other than vv05-like)")
    sp.add_argument("--strict", action="store_true", help="exit with status 1 if a requirement fails")
    sp.add_argument("--dispersed", type=nonnegative_int, default=0, metavar="N",
                    help="also N dispersed samples per design point (all flags uniform, seeded): "
                         "dispersed.csv and dispersed_samples.csv against the Table 2 dispersed bounds")
    sp.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the dispersed samples (default 0)")
    sp.add_argument("--workers", type=positive_int, default=2, help="processes for --dispersed (default 2)")
    sp.add_argument("--via", choices=("linearise", "lft"), default="linearise",
                    help="--dispersed loops: 'linearise' each sample (default) or evaluate them through the "
                         "exact LFT and read them all at once ('lft': same margins, ~8x faster, docs/benchmarks.md)")
    sp.set_defaults(func=cmd_margins)
