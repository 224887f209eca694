"""``vega reproduce``: the paper's whole workflow for a mission in one resumable command, ending with
``REPORT.md`` and ``report.html`` (:func:`vegasim.reproduce.reproduce`).

Registered by :func:`vegasim.cli.build_parser` through :func:`register`. Exit status: 0 when every
stage finished (or does not apply to the mission), 1 when a stage failed (the others ran and the
report says which), 2 for bad input (nothing computed), 130 after Ctrl-C (the same command
resumes).
"""
from __future__ import annotations

import shlex
import sys

from ._common import nonnegative_int, positive_int

__all__ = ["register", "cmd_reproduce"]


def _controllers(items) -> dict[str, str]:
    out: dict[str, str] = {}
    for it in items or []:
        label, eq, path = it.partition("=")
        if not eq or not label or not path:
            raise ValueError(f"--controller {it}: expected LABEL=GAINS.csv")
        if label in out:
            raise ValueError(f"--controller {label}: given twice")
        out[label] = path
    return out


def _client(address):
    if address is None:
        return None
    try:
        from dask.distributed import Client
    except ImportError:
        raise ValueError("--scheduler: needs dask.distributed (pip install 'vegasim[cluster]')") from None
    try:
        return Client(address, timeout="5s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ValueError(f"--scheduler {address}: cannot connect ({type(exc).__name__}: {exc})") from None


def cmd_reproduce(args) -> int:
    """Run (or resume) the reproduction and write its report; ``--plan``: say what would run.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega reproduce`` (docs/cli.md).

    Returns
    -------
    int
        0 when every stage finished or does not apply, 1 when a stage failed, 130 after Ctrl-C.

    Raises
    ------
    ValueError
        A bad input (mission, option, gains file, output folder, scheduler), which
        :func:`vegasim.cli.main` prints in one line with exit status 2.
    """
    from ..reproduce import plan, reproduce

    ctrls = _controllers(args.controller)
    if args.plan:
        rows = plan(args.mission, out=args.out, quick=args.quick, controllers=ctrls, seed=args.seed,
                    calibrate=args.calibrate)
        w = max(len(r[0]) for r in rows)
        for name, paper, state, why in rows:
            print(f"{name:<{w}}  {state:<14} {why}" + (f"  [{paper}]" if paper else ""))
        return 0
    client = _client(args.scheduler)
    command = "vega reproduce " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["reproduce"] \
        else "vega reproduce"
    try:
        res = reproduce(args.mission, out=args.out, quick=args.quick, workers=args.workers, client=client,
                        controllers=ctrls, redo=args.redo or (), only=args.only, seed=args.seed, command=command,
                        calibrate=args.calibrate)
    finally:
        if client is not None:
            client.close()
    s = res.summary
    failed = [n for n, st in s.status.items() if st == "failed"]
    print(f"wrote {res.report[0]} and {res.report[1]}")
    if s.interrupted:
        print(f"vega reproduce: interrupted in stage {s.interrupted}; the same command resumes there", file=sys.stderr)
        return 130
    if failed:
        print(f"vega reproduce: {len(failed)} stage(s) failed: {', '.join(failed)} (the report says why; fix and run "
              "the same command: the finished stages are kept)", file=sys.stderr)
        return 1
    return 0


def register(sub, common) -> None:
    """Add the ``reproduce`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("reproduce", help="the paper's whole workflow in one resumable command, with "
                                                 "REPORT.md and report.html"))
    sp.add_argument("--quick", action="store_true",
                    help="the same stages with fewer samples, runs and frequencies (minutes, not an hour)")
    sp.add_argument("--out", default=None, help="output folder (default vega-results/reproduce, or reproduce-quick; "
                    "vega-results/<mission>/reproduce[-quick] for a mission other than vv05-like); the bundled results/ "
                    "only when named here")
    sp.add_argument("--workers", type=positive_int, default=2, help="processes (default 2; the numbers do not depend on it)")
    sp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="a Dask scheduler (tcp://host:port) for the campaigns' flights")
    sp.add_argument("--controller", nargs="+", metavar="LABEL=CSV",
                    help="extra gain schedules analysed like the paper's designs (margins, mu, flights, campaigns)")
    sp.add_argument("--calibrate", action="store_true",
                    help="calibrate the legacy weights again (minutes per point) instead of tuning with the mission's "
                         "stored calibration, legacy_weights.json (full runs only)")
    sp.add_argument("--seed", type=nonnegative_int, default=0, help="the seed of every random draw (default 0)")
    sp.add_argument("--redo", nargs="+", metavar="STAGE", help="run these stages again whatever their inputs ('all': every one)")
    sp.add_argument("--only", nargs="+", metavar="STAGE", help="run only these stages and what they need")
    sp.add_argument("--plan", action="store_true", help="print what would run and why, then exit (nothing written)")
    sp.set_defaults(func=cmd_reproduce)
