"""``vega mission``: validate a mission (fields, ranges, cross-checks, derived tables up to date)
and print its summary; ``--derive`` regenerates the tables derived from the stack description.
"""
from __future__ import annotations

__all__ = ['register', 'cmd_mission']


def cmd_mission(args) -> int:
    """Validate the mission and print its summary (``--derive``: regenerate its derived tables first).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega mission`` (docs/cli.md).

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

    from ..mission import check_derived, derived_tables, mission_folder

    if getattr(args, "derive", False):
        _derive(mission_folder(args.mission))
    m = vegasim.load_mission(args.mission)
    check_derived(m.path)  # every derived table (baseline rule included) still matches its inputs
    print(m.summary())
    n_src = len(m.sources) + sum(len(t.sources) for t in m.tables.values())
    n_est = sum("estimate" in s for s in m.sources.values()) + sum(
        "estimate" in s for t in m.tables.values() for s in t.sources.values())
    print(f"  sources         {n_src} fields documented, {n_est} marked as estimates")
    print(f"  derived tables  {', '.join(derived_tables(m.path)) or 'none'} (up to date with their inputs)")
    print("mission valid.")
    return 0


DERIVE_BY = "vega mission --derive"


def _derive(folder) -> None:
    """Regenerate the tables the library derives from a mission's stack description: mass
    properties, bending modes, then the Qalpha envelope (which needs the other two), by
    :func:`vegasim.structure.derive_structural_tables`."""
    from ..structure import derive_structural_tables

    if not (folder / "stack.csv").is_file():
        raise ValueError(f"{folder / 'stack.csv'}: no stack description: --derive needs stack.csv, "
                         "stack_items.csv and mission.toml [structure] (see missions/vv05-like)")
    derive_structural_tables(folder, by=DERIVE_BY)
    print("the thrust table and the aero deck are derived elsewhere: the mission's derive_tables.py "
          "(vegasim.mission.derive_thrust_table, derive_aero_tables: the deck needs its axial force); the "
          "baseline rule by `vega baseline --search`")


def register(sub, common) -> None:
    """Add the ``mission`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("mission", help="validate a mission and print its summary"))
    sp.add_argument("--derive", action="store_true",
                    help="first regenerate the tables derived from the stack description (mass properties, "
                         "bending modes, Qalpha envelope) and record their inputs")
    sp.set_defaults(func=cmd_mission)

