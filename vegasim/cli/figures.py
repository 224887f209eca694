"""``vega figures``: the paper's Fig. 2 and Fig. 3 for the mission.
"""
from __future__ import annotations

from .._io import RESULTS

__all__ = ['register', 'cmd_figures']


def cmd_figures(args) -> int:
    """Write the paper's Fig. 2 and Fig. 3 for the mission.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega figures`` (docs/cli.md).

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
    from ._common import results_dir

    m = vegasim.load_mission(args.mission)
    out = check_out_dir(args.out or results_dir(m, "figures"), files=("fig2_mission.png", "fig3_launcher.png"))
    for path in plots.write_all(m, out):
        print(f"wrote {path}")
    return 0


def register(sub, common) -> None:
    """Add the ``figures`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("figures", help="the paper's Fig. 2 and Fig. 3 for the mission"))
    sp.add_argument("--out", default=None, help=f"output folder (default {RESULTS / 'figures'}; "
                    f"{RESULTS / '<mission>' / 'figures'} for a mission other than vv05-like)")
    sp.set_defaults(func=cmd_figures)

