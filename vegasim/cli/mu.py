"""``vega mu``: robust stability of the TVC loop by mu (paper Sec. 4.2.3, Fig. 18) and the worst case.

Registered by :func:`vegasim.cli.build_parser` through :func:`register`. Files keep SI units.
"""
from __future__ import annotations

import json
import pathlib

from ._common import int_at_least, positive_int

__all__ = ["register", "cmd_mu"]



def _label(name: str) -> str:
    """A short controller label: ``baseline``, a CSV's stem, or its folder for ``.../NAME/gains.csv``."""
    p = pathlib.Path(name)
    if name == "baseline" or p.suffix.lower() != ".csv":
        return name
    return p.parent.name if p.stem == "gains" and p.parent.name else p.stem


def _analyse(m, sched, label, t, args):
    from ..analysis import robust_stability
    from ..plant import operating_point

    pt = sched.at(operating_point(m, t).v_ng)
    return robust_stability(m, t, pt, omega=args.n_omega, regularisation=args.regularisation, controller=label,
                            workers=args.workers)


def _report(r) -> None:
    import numpy as np

    above = r.upper >= 1.0
    fb = np.asarray(r.certificate, dtype=object) != "DG" if len(r.certificate) == len(r.upper) else np.zeros_like(above)
    verdict = ("robustly stable on the grid (every certified upper bound < 1)" if r.robustly_stable else
               "NOT shown robustly stable" + (" (nominally unstable)" if not r.nominally_stable else
                                              f" (upper bound >= 1 at {int(above.sum())} frequencies, "
                                              f"{int((above & fb).sum())} of them fallback bounds where the "
                                              "D-G check failed)"))
    print(f"  {r.controller:>12}: peak upper {r.upper.max():.4f} at {r.omega[r.upper.argmax()]:.3g} rad/s, "
          f"peak lower {r.peak_lower:.4f} at {r.peak_omega:.3g} rad/s: {verdict}")
    wc = r.worst_case
    if "delta" in wc:
        where = "inside the unit box" if wc["inside_box"] else f"at {wc['boundary_scale']:.3g} x the unit box"
        print(f"  {'':>12}  worst case (peak lower bound, scaled to the stability boundary {where}): "
              + ", ".join(f"{f}={v:+.3f}" for f, v in wc["delta"].items() if abs(v) > 5e-4))
    elif "error" in wc:
        print(f"  {'':>12}  no worst case: {wc['error']}")


def cmd_mu(args) -> int:
    """Print and write the mu bounds and the worst case at one point (``--all-points``: at every one).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega mu`` (docs/cli.md).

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

    from .._io import write_csv
    from ..plots import fig18a_mu_bounds, fig18b_mu_upper
    from ._common import load_schedule

    m = vegasim.load_mission(args.mission)
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    names = [args.controller] + list(args.compare or [])
    scheds = [(load_schedule(m, c), _label(c)) for c in names]
    if len({lab for _, lab in scheds}) != len(scheds):
        raise ValueError(f"--controller/--compare: two controllers with the same label ({', '.join(names)})")
    from ._common import results_dir

    out = pathlib.Path(args.out) if args.out is not None else results_dir(m, "mu")
    out.mkdir(parents=True, exist_ok=True)
    print(f"mu analysis of mission {m.name} at t = {args.t:g} s: closed loop with the uncertain launcher (Table 1 "
          f"flags), Pade delay (tau) and actuator (TVC), {100 * args.regularisation:g} % complex regularisation on "
          f"TVC; {args.n_omega} frequencies")
    results = []
    for sched, label in scheds:
        r = _analyse(m, sched, label, args.t, args)
        results.append(r)
        _report(r)
    main = results[0]
    tag = f"t{args.t:g}".replace(".", "_")
    path = out / "mu.csv"
    write_csv(path, main.to_pandas(), f"mu bounds of '{main.controller}' on {m.name} at t = {args.t:g} s; omega "
              "[rad/s]; upper certified by its D-G scalings, lower with a destabilising perturbation")
    print(f"wrote {path}")
    for r in results[1:]:
        path = out / f"mu_{r.controller}.csv"
        write_csv(path, r.to_pandas(), f"mu bounds of '{r.controller}' on {m.name} at t = {args.t:g} s; omega [rad/s]")
        print(f"wrote {path}")
    if "delta" in main.worst_case:
        path = out / "worst_case.json"
        path.write_text(json.dumps(main.case(), indent=2) + "\n")
        print(f"wrote {path}  (fly it: vega simulate --controller {args.controller} --delta {path})")
    path = out / f"fig18a_mu_{tag}.png"
    fig18a_mu_bounds(results).savefig(path, dpi=130)
    print(f"wrote {path}")
    if args.all_points:
        pts = []
        for t in m.design_points:
            r = main if float(t) == float(args.t) else _analyse(m, *scheds[0], float(t), args)
            pts.append(r)
            print(f"  t = {float(t):5.1f} s:", end="")
            _report(r)
        df = pd.concat([r.to_pandas().assign(t=r.t) for r in pts])[["t", "omega", "upper", "lower"]]
        path = out / "mu_points.csv"
        write_csv(path, df, f"mu bounds of '{main.controller}' on {m.name} at the design points; t [s], omega [rad/s]")
        print(f"wrote {path}")
        path = out / "fig18b_mu_upper.png"
        fig18b_mu_upper(pts).savefig(path, dpi=130)
        print(f"wrote {path}")
    return 0


def register(sub, common) -> None:
    """Add the ``mu`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("mu", help="robust stability by mu (Fig. 18): bounds over frequency and the "
                                          "worst-case flags (worst_case.json, for vega simulate --delta)"))
    sp.add_argument("--controller", default="baseline", help="'baseline' or a gain-schedule CSV")
    sp.add_argument("--compare", nargs="*", metavar="CONTROLLER", help="more controllers on Fig. 18a")
    sp.add_argument("--t", type=float, default=60.0, help="design point [s] (default 60)")
    sp.add_argument("--all-points", action="store_true", help="also the upper bounds at every design point (Fig. 18b)")
    sp.add_argument("--n-omega", type=int_at_least(3), default=100, help="log-spaced frequencies, 0.1-300 rad/s (default 100)")
    sp.add_argument("--regularisation", type=float, default=0.01,
                    help="complex part added to the TVC flag (default 0.01, the paper's 1 %%)")
    sp.add_argument("--out", default=None, help="output folder (default results/mu; "
                    "results/<mission>/mu for a mission other than vv05-like)")
    sp.add_argument("--workers", type=positive_int, default=2,
                    help="processes for each frequency sweep, >= 1 (default 2; the bounds do not depend on it)")
    sp.set_defaults(func=cmd_mu)
