"""``vega flights``: nominal nonlinear flights of each controller under the design wind profiles
(paper Fig. 10, 11, 14), ``flights.csv`` with the peaks and the margin to the envelope.
"""
from __future__ import annotations

import math
import pathlib

from ._common import load_schedule, nonnegative_int

__all__ = ["register", "cmd_flights"]


def cmd_flights(args) -> int:
    """Fly the controllers through the design profiles; write ``flights.csv`` and Fig. 10, 11, 14.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega flights`` (docs/cli.md).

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

    from .._io import check_out_dir, save_figure, write_csv
    from ..environment.wind import DESIGN_PROFILES
    from ..sim import nominal_flights

    m = vegasim.load_mission(args.mission)
    ctrls = {}
    for spec in args.controller:
        label, _, path = spec.rpartition("=")
        label = label or (path if path == "baseline" else pathlib.Path(path).parent.name or pathlib.Path(path).stem)
        if label in ctrls:
            raise ValueError(f"--controller: label '{label}' given twice (use LABEL=PATH)")
        ctrls[label] = load_schedule(m, path)
    profiles = args.profiles or list(DESIGN_PROFILES)
    from ..environment.wind import make_wind

    for prof in profiles:  # a bad profile fails here, before the output folder is made
        make_wind(prof if args.turbulence is None else f"{prof}+{args.turbulence}")
    from ._common import results_dir

    out = check_out_dir(args.out if args.out is not None else results_dir(m, "flights"),
                        files=("flights.csv", "fig10_qalpha_mach.png", "fig11_beta.png", "fig14_drift.png"))
    fs = nominal_flights(m, ctrls, profiles, turbulence=args.turbulence, seed=args.seed)
    df = fs.to_pandas()
    k = 180.0 / math.pi
    print(f"nominal flights of {', '.join(fs.controllers)} under {len(profiles)} profiles "
          f"({args.turbulence or 'no'} turbulence, noise seed {args.seed})")
    print(f"  {'controller':16} {'profile':24} {'status':8} {'Qa peak':>9} {'vs 1st':>7} {'at Mach':>7} "
          f"{'beta max':>8} {'z max':>7} {'zdot max':>8} {'Qa margin':>9}")
    for _, r in df.iterrows():
        print(f"  {r['controller']:16} {r['profile']:24} {r['status']:8} {r['Qalpha_inf'] * k / 1e3:9.1f} "
              f"{100 * r['Qalpha_peak_change']:+6.1f}% {r['mach_at_Qalpha_peak']:7.2f} {r['beta_inf'] * k:8.2f} "
              f"{r['z_inf']:7.1f} {r['z_dot_inf']:8.2f} {100 * r['qalpha_margin']:8.1f}%")
    print("  (Qalpha peak [kPa deg] and its change against the first controller, beta [deg], z [m], z_dot [m/s], "
          "margin to the envelope)")
    write_csv(out / "flights.csv", df, f"nominal flights on {m.name} (flags nominal, {args.turbulence or 'no'} "
              f"turbulence, noise seed {args.seed}); SI units (Pa rad, rad, m, m/s)")
    for fig, name in ((fs.plot_qalpha(), "fig10_qalpha_mach.png"), (fs.plot_beta(), "fig11_beta.png"),
                      (fs.plot_drift(), "fig14_drift.png")):
        save_figure(fig, out / name, dpi=120)
    print(f"wrote {out}/flights.csv, fig10_qalpha_mach.png, fig11_beta.png, fig14_drift.png")
    return 0


def register(sub, common) -> None:
    """Add the ``flights`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("flights", help="nominal flights of several controllers under the design wind "
                                               "profiles (Fig. 10, 11, 14)"))
    sp.add_argument("--controller", nargs="+", default=["baseline"], metavar="[LABEL=]CTRL",
                    help="controllers: 'baseline' or gain-schedule CSVs, optionally labelled (default baseline)")
    sp.add_argument("--profiles", nargs="*", default=None, help="wind profiles (default the four design profiles)")
    sp.add_argument("--turbulence", default=None, choices=("light", "moderate", "severe"),
                    help="Dryden turbulence added to each profile (default none)")
    sp.add_argument("--seed", type=nonnegative_int, default=0, help="sensor-noise seed (default 0)")
    sp.add_argument("--out", default=None, help="output folder (default results/flights; "
                    "results/<mission>/flights for a mission other than vv05-like)")
    sp.set_defaults(func=cmd_flights)
