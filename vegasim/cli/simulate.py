"""``vega simulate``: one closed-loop nonlinear flight, its metrics, history CSV and Fig. 10.

Registered by :func:`vegasim.cli.build_parser` through :func:`register`. Units at this edge:
the printed metrics are in kPa deg, deg, m and m/s; the history CSV keeps SI units (rad, Pa rad)
and says so in its header line.

Every argument (mission, controller, wind, flags, output folder) is checked before the flight
runs. Without ``--out`` the files go to ``results/simulate/<controller>_<wind>_seed<seed>``
(plus the flags and the final time when given), so flights with other inputs never overwrite
each other's files.
"""
from __future__ import annotations

import hashlib
import json
import math
import pathlib

from .._io import RESULTS
from ._common import nonnegative_int, spec_name

__all__ = ["register", "cmd_simulate", "default_out"]


def default_out(controller: str, wind, seed: int, delta: dict, t_end, mission=None) -> pathlib.Path:
    """The default output folder of ``vega simulate``, named by the inputs.

    ``results/simulate/<controller>_<wind>_seed<seed>[_delta-<digest>][_t<t_end>]`` (under
    ``results/<mission>/`` for a mission other than the bundled ``vv05-like``,
    :func:`vegasim.cli._common.results_dir`). A CSV (controller or wind profile) is named by its
    file stem; the flags by a short digest of their values (they are in the history CSV's header
    line).

    Parameters
    ----------
    controller : str
        ``"baseline"`` or a gain-schedule CSV path.
    wind : object
        The wind spec (None: ``no-wind``).
    seed : int
        The seed.
    delta : dict
        The flags (empty: no flag part).
    t_end : float or None
        The final time [s] (None: no time part).
    mission : Mission, str or path-like, optional
        The mission; None: directly under ``results/``.

    Returns
    -------
    pathlib.Path
    """
    from ._common import results_dir

    parts = [spec_name(controller), spec_name(wind), f"seed{seed}"]
    if delta:
        parts.append("delta-" + hashlib.sha256(json.dumps(delta, sort_keys=True).encode()).hexdigest()[:8])
    if t_end is not None:
        parts.append(f"t{t_end:g}")
    return (RESULTS if mission is None else results_dir(mission)) / "simulate" / "_".join(parts)


def cmd_simulate(args) -> int:
    """Fly one closed-loop flight; print its metrics, write its history and Fig. 10.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega simulate`` (docs/cli.md).

    Returns
    -------
    int
        The exit status: 0 when the flight ends ``ok``, 1 when it diverged or blew up numerically.

    Raises
    ------
    ValueError
        A bad input (mission, option, file), which :func:`vegasim.cli.main` prints in one line
        with exit status 2.
    """
    import vegasim

    from .._io import check_out_dir, save_figure, write_csv
    from ..environment.wind import make_wind
    from ..plant import T_START
    from ..plots import plot_flight
    from ..sim import simulate
    from ._common import load_schedule, parse_delta

    m = vegasim.load_mission(args.mission)
    delta = parse_delta(args.delta)
    make_wind(args.wind)  # a bad spec or wind CSV fails here, in one line, before anything runs
    sched = load_schedule(m, args.controller)
    if args.t_end is not None and not (math.isfinite(args.t_end) and T_START < args.t_end <= m.burn_time):
        raise ValueError(f"--t-end {args.t_end:g}: must be in ({T_START:g}, {m.burn_time:g}] s (the flight starts "
                         "at 1 s and ends at burnout)")
    out = args.out if args.out is not None else default_out(args.controller, args.wind, args.seed, delta, args.t_end, m)
    out = check_out_dir(out, files=("history.csv", "qalpha_mach.png", "beta_t.png"))
    r = simulate(m, controller=sched, wind=args.wind, delta=delta, seed=args.seed, modes=args.modes,
                 t_end=args.t_end)
    mt = r.metrics
    k = 180.0 / math.pi
    cname = args.controller if args.controller == "baseline" else r.controller
    print(f"flight {r.status} to t = {r.t_end:.2f} s (controller {cname}, wind {r.wind}, seed {r.seed}, "
          f"backend {r.options['backend']}, dt {r.options['dt'] * 1e3:.0f} ms)")
    if r.note:
        print(f"  {r.note}")
    rows = [("Qalpha", "kPa deg", k / 1e3), ("beta", "deg", k), ("psi_e", "deg", k), ("z", "m", 1.0),
            ("z_dot", "m/s", 1.0)]
    print(f"  {'signal':8} {'max |.|':>10} {'RMS':>10}  unit")
    for name, unit, s in rows:
        print(f"  {name:8} {mt[name + '_inf'] * s:10.4g} {mt[name + '_rms'] * s:10.4g}  {unit}")
    print(f"  Qalpha margin to the envelope {100 * mt['qalpha_margin']:.1f} %")
    print("  Table 2: " + ", ".join(f"{c} {'PASS' if mt[c + '_ok'] else 'FAIL'}"
                                    for c in ("z", "z_dot", "beta", "qalpha")))
    path = out / "history.csv"
    inputs = dict(r.inputs(), controller=cname)
    write_csv(path, r.history, f"closed-loop flight ({r.status}), mission {m.name}, inputs {inputs}; SI units (m, "
              "m/s, rad, rad/s, Pa, Pa rad); one row per control instant")
    print(f"wrote {path}")
    f1, f2 = plot_flight(r, m)
    for fig, name in ((f1, "qalpha_mach.png"), (f2, "beta_t.png")):
        save_figure(fig, out / name, dpi=120)
        print(f"wrote {out / name}")
    return 0 if r.status == "ok" else 1


def register(sub, common) -> None:
    """Add the ``simulate`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("simulate", help="one closed-loop nonlinear flight (metrics, history, Fig. 10)"))
    sp.add_argument("--controller", default="baseline", help="'baseline' or a gain-schedule CSV")
    sp.add_argument("--wind", default=None, help="wind spec, e.g. 'kourou-strong-10.5km+moderate', 'severe', "
                    "a profile CSV (default: no wind)")
    sp.add_argument("--seed", type=nonnegative_int, default=0, help="seed of turbulence and sensor noise (default 0)")
    sp.add_argument("--delta", nargs="*", metavar="FLAG=VALUE", help="uncertainty flags in [-1, 1] (incl. tau, "
                    "TVC), or a case file CASE.json ({\"delta\": {flag: value}}, e.g. vega mu's worst_case.json)")
    sp.add_argument("--modes", type=nonnegative_int, default=2, help="bending modes (default 2)")
    sp.add_argument("--t-end", type=float, default=None, help="final time [s] (default burnout)")
    sp.add_argument("--out", default=None, help="output folder (default results/simulate/<controller>_<wind>_"
                    "seed<seed>[_delta-..][_t..], named by the inputs so other flights never overwrite it; under "
                    "results/<mission>/ for a mission other than vv05-like)")
    sp.set_defaults(func=cmd_simulate)
