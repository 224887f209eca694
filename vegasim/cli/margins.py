"""``vega margins``: the Table 2 loop margins of a gain schedule, nominal and dispersed, and the Nichols charts.

Registered by :func:`vegasim.cli.build_parser` through :func:`register`. Units at this edge: the
printed table gives gains in dB, delay margins in ms and frequencies in rad/s; the CSV files keep
SI units (dB, s, rad/s) and say so in their header line.
"""
from __future__ import annotations

import math

from .._io import RESULTS
from ..analysis import EVERY
from ._common import add_keep_stale, float_at_least, load_mission, load_schedule, nonnegative_int, positive_int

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
    """Print a margins table at the user's edge: dB, ms, rad/s; ``*`` marks a failed requirement;
    with a ``design_point`` column (:func:`vegasim.analysis.scheduled_margins`) the design points
    are marked ``<``.

    Parameters
    ----------
    df : pandas.DataFrame
        :func:`vegasim.analysis.margins_table` or :func:`vegasim.analysis.scheduled_margins` (SI
        units).
    req : dict
        The bounds it was checked against (dB, s).
    """
    head = (f"{'t [s]':>7} {'LF-GM[dB]':>10} {'DM[ms]':>8} {'wc[r/s]':>8} {'HF-GM[dB]':>10} "
            f"{'GMf[dB]':>8} {'DMf[ms]':>8} {'mode1':>6} {'mode2':>6} {'stable':>6}  verdict")
    print(head)
    print(f"{'req.':>7} {'>= %g' % req['lf_gm_db_min']:>10} {'>= %g' % (1e3 * req['dm_s_min']):>8} {'':>8} "
          f"{'<= %g' % req['hf_gm_db_max']:>10} {'<= %g' % req['gmf_db_max']:>8} "
          f"{'>= %g' % (1e3 * req['dmf_s_min']):>8}")
    unstable = False
    for _, r in df.iterrows():
        if not bool(r["stable"]):  # the margins of an unstable loop are numbers, not margins
            unstable = True
            pt = "<" if r.get("design_point", False) else " "
            print(f"{r['t']:6.4g}{pt} {'--':>10} {'--':>8} {'--':>8} {'--':>10} {'--':>8} {'--':>8} "
                  f"{r.get('mode1_stab', ''):>6} {r.get('mode2_stab', ''):>6} {'False':>6}  FAIL (unstable)")
            continue

        def mark(key):
            return " " if r[f"pass_{key}"] else "*"
        pt = "<" if r.get("design_point", False) else " "
        print(f"{r['t']:6.4g}{pt} {_fmt(r['lf_gm_db'], width=9)}{mark('lf_gm_db_min')} "
              f"{_fmt(r['dm_s'], 1e3, 7, 0)}{mark('dm_s_min')} {_fmt(r['wc'], width=8, prec=2)} "
              f"{_fmt(r['hf_gm_db'], width=9)}{mark('hf_gm_db_max')} {_fmt(r['gmf_db'], width=7)}"
              f"{mark('gmf_db_max')} {_fmt(r['dmf_s'], 1e3, 7, 0)}{mark('dmf_s_min')} "
              f"{r.get('mode1_stab', ''):>6} {r.get('mode2_stab', ''):>6} {str(bool(r['stable'])):>6}  "
              f"{'PASS' if r['pass_all'] else 'FAIL'}")
    print("(* = requirement not met; GMf over gain-stabilised modes, DMf over phase-stabilised modes; "
          "+-inf = no such mode" + ("; -- = the closed loop is unstable: no margins" if unstable else "")
          + ("; < = a design point)" if "design_point" in df else ")"))

def _spans(times, every: float) -> str:
    """``7.5-15, 82.5-85`` from sorted times [s] (runs of consecutive grid times joined)."""
    out, run = [], []
    for t in times:
        if run and t - run[-1] > every * 1.01:
            out.append(run)
            run = []
        run.append(t)
    if run:
        out.append(run)
    return ", ".join(f"{r[0]:g}" if len(r) == 1 else f"{r[0]:g}-{r[-1]:g}" for r in out)


def print_every(df, req, every: float) -> bool:
    """The scheduled law between the design points (``vega margins --every``): the table, then one
    line saying where it misses a nominal bound. Returns True when it meets every bound."""
    from ..analysis import failing_times

    print(f"\nthe scheduled law every {every:g} s over {df['t'].min():g}-{df['t'].max():g} s (gains and filters "
          "interpolated in v_ng, as flown; frozen-time loops, exact delay, 2 bending modes):")
    print_table(df, req)
    fails = failing_times(df)
    between = [t for t, _ in fails if not bool(df.loc[df["t"] == t, "design_point"].iloc[0])]
    if not fails:
        print(f"scheduled law: every nominal Table 2 margin met at every {every:g} s")
    else:
        checks = sorted({c for _, cs in fails for c in cs})
        print(f"scheduled law: NOT MET at t = {_spans([t for t, _ in fails], every)} s ({', '.join(checks)}); "
              f"{len(between)} of the {len(fails)} failing times lie between the design points")
    return not fails


def nichols_figure(mission, schedule, path, req, delta=None):
    """Write the paper's Fig. 16a (:func:`vegasim.plots.fig16a_nichols`) to ``path``.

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
    from .._io import save_figure
    from ..plots import fig16a_nichols

    save_figure(fig16a_nichols(mission, schedule, req, delta), path, dpi=130)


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
    from .._io import check_out_dir, write_csv
    from ..analysis import margins_table, nominal_requirements
    from ._common import results_dir

    m = load_mission(args)
    sched = load_schedule(m, args.controller)
    out = check_out_dir(args.out or results_dir(m, "margins"), files=("margins.csv", "nichols.png")
                        + (("margins_every.csv",) if args.every else ())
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
    if args.every:
        from ..analysis import scheduled_margins

        de = scheduled_margins(m, sched, every=args.every, delay="exact", requirements=req)
        ok = print_every(de, req, args.every) and ok
        path = out / "margins_every.csv"
        write_csv(path, de, f"margins of the scheduled law '{sched.name}' on {m.name} every {args.every:g} s "
                  "(design_point: a time of the schedule's points), nominal, Table 2 nominal bounds; gains [dB], "
                  "delay margins [s], frequencies [rad/s], t [s]")
        print(f"wrote {path}")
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
    sp.add_argument("--strict", action="store_true", help="exit with status 1 if a requirement fails (at the "
                    "design points or, with --every, between them)")
    sp.add_argument("--every", type=float_at_least(0.0, "seconds"), default=EVERY, metavar="DT",
                    help=f"also check the scheduled law every DT seconds between the design points "
                         f"(margins_every.csv; default {EVERY:g}, 0: off)")
    sp.add_argument("--dispersed", type=nonnegative_int, default=0, metavar="N",
                    help="also N dispersed samples per design point (all flags uniform, seeded): "
                         "dispersed.csv and dispersed_samples.csv against the Table 2 dispersed bounds")
    sp.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the dispersed samples (default 0)")
    sp.add_argument("--workers", type=positive_int, default=2, help="processes for --dispersed (default 2)")
    sp.add_argument("--via", choices=("linearise", "lft"), default="linearise",
                    help="--dispersed loops: 'linearise' each sample (default) or evaluate them through the "
                         "exact LFT and read them all at once ('lft': same margins, ~8x faster, docs/benchmarks.md)")
    add_keep_stale(sp)
    sp.set_defaults(func=cmd_margins)
