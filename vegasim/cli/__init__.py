"""The ``vega`` command line: one module per subcommand, each with ``register(sub, common)`` (its
options) and a ``cmd_<name>(args)`` that calls the library; shared argument helpers in
:mod:`vegasim.cli._common`.

Errors in user input (mission files, wind files, flags) are printed in one line, without a
traceback, with exit status 2. Units at this edge: times in s, angles in degrees where stated in
the output.
"""
from __future__ import annotations

import argparse
import sys

__all__ = ["main", "build_parser", "UsageError", "COMMANDS"]

#: the subcommands in the order ``vega --help`` lists them
COMMANDS = ("mission", "trajectory", "linearise", "figures", "margins", "baseline", "flights", "simulate",
            "campaign", "tune", "lft", "mu")


class UsageError(ValueError):
    """A bad option (argparse's error), reported by :func:`main` in one line like every input error."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse prints the usage and exits; one line instead
        raise UsageError(f"{message.removeprefix('argument ')} (see {self.prog} --help)")


def build_parser() -> argparse.ArgumentParser:
    """The ``vega`` parser with every subcommand of :data:`COMMANDS`.

    Returns
    -------
    argparse.ArgumentParser
        Each subcommand's ``func`` default is the function that runs it; a bad option raises
        :class:`UsageError` instead of exiting.
    """
    import importlib

    from ._common import add_common

    p = _Parser(prog="vega", description="VEGA-like launcher ascent control: model, "
                                "trajectory, linearisation, design and analysis.")
    sub = p.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        importlib.import_module(f".{name}", __name__).register(sub, add_common)
    return p


def main(argv=None) -> int:
    """Run the ``vega`` command line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: the subcommand's (0 on success), 2 for bad input (a bad option, a
        mission, wind or other input error), printed in one line without a traceback.
    """
    from ..mission import MissionError

    try:
        args = build_parser().parse_args(argv)
    except UsageError as exc:  # the message names the subcommand's prog ("vega campaign")
        print(f"{exc.args[0].rsplit(' (see ', 1)[1].removesuffix(' --help)')}: error: {exc}", file=sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except (MissionError, ValueError, FileNotFoundError) as exc:
        msg = " ".join(str(exc).split())
        print(f"vega {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
