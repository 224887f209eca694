"""``vega lft``: the exact LFT of the launcher and of the actuation chain at one time, its repetition
counts, an exactness check against :func:`vegasim.linearise`, and the paper's Fig. 5 (coverage).

Registered by :func:`vegasim.cli.build_parser` through :func:`register`. SI units in the files.
"""
from __future__ import annotations

import pathlib

import numpy as np

from ._common import nonnegative_int, positive_int

__all__ = ["register", "cmd_lft"]



def cmd_lft(args) -> int:
    """Print and write the LFT's repetitions, check its exactness and write Fig. 5.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega lft`` (docs/cli.md).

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
    import pandas as pd

    import vegasim
    from synthesis.lft import relative_response_error

    from .._io import write_csv
    from ..mission import FLAGS
    from ..plant import actuator_lft, delay_lft, jacobian_entry_lft, uncertain_plant
    from ..plots import fig5_lft_coverage

    m = vegasim.load_mission(args.mission)
    if args.samples < 1:
        raise ValueError(f"--samples must be a positive integer, got {args.samples}")
    P = uncertain_plant(m, args.t, args.modes)
    F, entry_walked = jacobian_entry_lft(m, args.t, args.modes)
    hist = dict(P.history)
    entry = F.repetitions()
    rows = [{"block": f, "repetitions": dict(P.blocks).get(f, 0), "walked": hist["walked"].get(f, 0),
             "jacobian_entries_walked": entry_walked.get(f, 0), "jacobian_entries_reduced": entry.get(f, 0),
             "paper_eq20": _PAPER.get(f, "")} for f in FLAGS]
    for sys in (delay_lft(m), actuator_lft(m)):
        (name, r), = sys.blocks
        h = dict(sys.history)
        rows.append({"block": name, "repetitions": r, "walked": h["walked"][name], "jacobian_entries_walked": "",
                     "jacobian_entries_reduced": "", "paper_eq20": _PAPER.get(name, "")})
    df = pd.DataFrame(rows)
    print(f"LFT of the launcher of {m.name} at t = {args.t:g} s ({args.modes} bending modes), Delta = "
          "diag(delta_i I_ri); repetitions per flag:")
    print(df.to_string(index=False))
    lv = df.iloc[:len(FLAGS)]
    print(f"launcher total: {int(lv['repetitions'].sum())} (walked {int(lv['walked'].sum())}; walking the "
          f"Jacobian's entries one by one: {int(lv['jacobian_entries_walked'].sum())} -> "
          f"{int(lv['jacobian_entries_reduced'].sum())}; paper: 95 -> 41)")
    rng = np.random.default_rng(args.seed)
    w = np.logspace(-2, 3, 400)
    err = max(relative_response_error(P.evaluate(dict(zip(P.params, d))),
                                      vegasim.linearise(m, args.t, dict(zip(P.params, d)), args.modes), w)
              for d in P.sample(5, rng))
    print(f"exactness: Fu(M, Delta) vs linearise at 5 random samples, max relative frequency-response error "
          f"{err:.1e} (0.01-1000 rad/s)")
    from ._common import results_dir

    out = pathlib.Path(args.out) if args.out is not None else results_dir(m, "lft")
    out.mkdir(parents=True, exist_ok=True)
    tag = f"t{args.t:g}".replace(".", "_")
    path = out / f"lft_blocks_{tag}.csv"
    write_csv(path, df, f"repetitions of the LFT of {m.name} at t = {args.t:g} s, {args.modes} modes: reduced "
              "(structured Kalman), as walked (the model's graph linearised in LFT arithmetic), the Jacobian "
              "entries walked one by one and reduced, the paper's eq. 20")
    print(f"wrote {path}")
    path = out / f"lft_M_{tag}.npz"
    M = P.M
    np.savez(path, A=M.A, B=M.B, C=M.C, D=M.D, blocks=np.array([b for b, _ in P.blocks]),
             repetitions=np.array([r for _, r in P.blocks]), inputs=M.input_labels, outputs=M.output_labels,
             states=M.state_labels, t=args.t)
    print(f"wrote {path} (M of Fu(M, Delta): the first {P.nw} inputs and outputs are the Delta channels)")
    path = out / f"fig5_lft_coverage_{tag}.png"
    fig5_lft_coverage(m, args.t, n=args.samples, seed=args.seed).savefig(path, dpi=120)
    print(f"wrote {path}")
    return 0


#: repetitions of eq. 20 of the paper
_PAPER = {"dTc": 14, "rho": 3, "disp_CN": 2, "unc_CN": 2, "disp_xcp": 3, "unc_xcp": 3, "omega_q": 4,
          "psi_pvp": 3, "dpsi_pvp": 3, "psi_ins": 2, "dpsi_ins": 2, "tau": 2}


def register(sub, common) -> None:
    """Add the ``lft`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("lft", help="exact LFT of the launcher and the actuation chain at one time: "
                                           "repetitions, exactness check, Fig. 5 coverage plots"))
    sp.add_argument("--t", type=float, default=50.0, help="time from liftoff [s] (default 50)")
    sp.add_argument("--modes", type=nonnegative_int, default=2, help="number of bending modes (default 2)")
    sp.add_argument("--samples", type=positive_int, default=1000, help="samples in the coverage plots (default 1000)")
    sp.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the samples (default 0)")
    sp.add_argument("--out", default=None, help="output folder (default results/lft; "
                    "results/<mission>/lft for a mission other than vv05-like)")
    sp.set_defaults(func=cmd_lft)
