"""``vega linearise``: the linear model (eq. 16-18) at one time, with labels and poles.
"""
from __future__ import annotations

import math

import numpy as np

from ._common import nonnegative_int, parse_delta

__all__ = ['register', 'cmd_linearise']


def cmd_linearise(args) -> int:
    """Print the linear model (eq. 16-18) at one time, its labels and poles (``--out``: an .npz).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega linearise`` (docs/cli.md).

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

    from .._io import atomic_path, check_out_dir

    m = vegasim.load_mission(args.mission)
    delta = parse_delta(args.delta, actuation=False, command="vega linearise")
    out = check_out_dir(args.out, files=(f"linear_t{args.t:g}.npz",)) if args.out else None
    G = vegasim.linearise(m, args.t, delta=delta, modes=args.modes)
    op = vegasim.operating_point(m, args.t, delta=delta, modes=args.modes)
    # the operating point's Mach is the nominal one; with dispersions, the simulator's dispersed Mach
    from ..plant import dispersed_mach

    mach = float(dispersed_mach(op.mach, op.V, vegasim.operating_point(m, args.t, modes=args.modes).V))
    np.set_printoptions(precision=5, linewidth=160, suppress=False)
    print(f"linear yaw-plane model of {m.name} at t = {args.t:g} s (Mach {mach:.3f}"
          + (f", nominal {op.mach:.3f}" if delta else "") + f", Q {op.Q / 1e3:.2f} kPa)"
          + (f", delta {delta}" if delta else ""))
    print(f"  a6 = {op.a6:.4f} 1/s^2, k1 = {op.k1:.4f} 1/s^2, sqrt(a6) = {math.sqrt(max(op.a6, 0)):.4f} rad/s")
    for name, M, rows, cols in (("A", G.A, G.state_labels, G.state_labels), ("B", G.B, G.state_labels, G.input_labels),
                                ("C", G.C, G.output_labels, G.state_labels), ("D", G.D, G.output_labels, G.input_labels)):
        print(f"{name}  (rows: {', '.join(rows)}; columns: {', '.join(cols)})")
        print(np.asarray(M))
    poles = np.linalg.eigvals(G.A)
    print("poles:", ", ".join(f"{p.real:.4f}{p.imag:+.4f}j" for p in sorted(poles, key=lambda p: (p.real, p.imag))))
    if out is not None:
        path = out / f"linear_t{args.t:g}.npz"
        with atomic_path(path) as tmp:
            np.savez(tmp, A=G.A, B=G.B, C=G.C, D=G.D, states=G.state_labels, inputs=G.input_labels,
                     outputs=G.output_labels, t=args.t, delta=str(delta))
        print(f"wrote {path}")
    return 0


def register(sub, common) -> None:
    """Add the ``linearise`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("linearise", help="linear model (eq. 16-18) at one time"))
    sp.add_argument("--t", type=float, required=True, help="time from liftoff [s], from 1 s (the model is "
                    "undefined at V = 0) to burnout")
    sp.add_argument("--modes", type=nonnegative_int, default=2, help="number of bending modes (default 2)")
    sp.add_argument("--delta", nargs="*", metavar="FLAG=VALUE", help="uncertainty flags of Table 1 in [-1, 1] "
                    "(not tau/TVC: no actuator in this model)")
    sp.add_argument("--out", default=None, help="folder for an .npz of the matrices")
    sp.set_defaults(func=cmd_linearise)

