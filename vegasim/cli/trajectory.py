"""``vega trajectory``: the nominal ascent (Mach 1, max Q, burnout), ``trajectory.csv`` and the
Table 1 sigma levels of the rigid flags. SI units in the files.
"""
from __future__ import annotations

from .._io import RESULTS

__all__ = ['register', 'cmd_trajectory']


def cmd_trajectory(args) -> int:
    """Print the nominal ascent's key events and write ``trajectory.csv`` and the rigid sigma levels.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega trajectory`` (docs/cli.md).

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

    from .._io import check_out_dir, write_csv
    from ._common import results_dir

    m = vegasim.load_mission(args.mission)
    out = check_out_dir(args.out or results_dir(m, "trajectory"), files=("trajectory.csv", "rigid_sigma_levels.csv"))
    tr = vegasim.nominal_trajectory(m)
    ev = vegasim.ascent_events(tr)
    print(f"nominal ascent of {m.name}")
    print(f"  liftoff mass   {ev['liftoff_mass'] / 1e3:8.1f} t")
    print(f"  Mach 1         {ev['t_mach1']:8.1f} s")
    print(f"  max Q          {ev['max_q'] / 1e3:8.1f} kPa at {ev['t_maxq']:.1f} s, Mach {ev['mach_maxq']:.2f}, "
          f"{ev['h_maxq'] / 1e3:.1f} km")
    print(f"  burnout        {ev['t_burnout']:8.1f} s, Mach {ev['mach_burnout']:.2f}, {ev['h_burnout'] / 1e3:.1f} km, "
          f"V {ev['v_burnout']:.0f} m/s, v_ng {ev['v_ng_burnout']:.0f} m/s")
    path = out / "trajectory.csv"
    write_csv(path, tr, f"nominal ascent of mission {m.name}; SI units (m, m/s, rad, Pa, kg, N); index t [s]",
              index=True)
    print(f"wrote {path}")
    sig = vegasim.rigid_sigma_levels(m)
    path = out / "rigid_sigma_levels.csv"
    write_csv(path, sig.iloc[::10], "Table 1 levels of the rigid flags read off the +-1 ascent runs: column "
              "'<param>:<flag>' = (x(+1) - x(-1))/2, SI units of the parameter; index t [s]", index=True)
    print(f"wrote {path}")
    return 0


def register(sub, common) -> None:
    """Add the ``trajectory`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("trajectory", help="nominal ascent: key events and the trajectory table"))
    sp.add_argument("--out", default=None, help=f"output folder (default {RESULTS / 'trajectory'}; "
                    f"{RESULTS / '<mission>' / 'trajectory'} for a mission other than vv05-like)")
    sp.set_defaults(func=cmd_trajectory)

