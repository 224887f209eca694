"""``vega campaign``: a dispersed Monte Carlo campaign (append-only, resumable) and comparisons.

Registered by :func:`vegasim.cli.build_parser` through :func:`register`. Printed units:
kPa deg, deg, m, m/s; the JSONL records and the parquet table keep SI units. Every argument
(run count, workers, seed, wind, controller, output folder) is checked before anything is
written; ``--compare`` says when the campaigns differ in wind, seed, run count, ....
"""
from __future__ import annotations

import math
import pathlib

from ._common import nonnegative_int, positive_int

__all__ = ["register", "cmd_campaign"]

_UNITS = {"Qalpha": ("kPa deg", 180 / math.pi / 1e3), "beta": ("deg", 180 / math.pi),
          "psi_e": ("deg", 180 / math.pi), "z": ("m", 1.0), "z_dot": ("m/s", 1.0)}


def _print_summary(name: str, summ) -> None:
    a = summ.attrs
    print(f"campaign {name}: {a['runs']} runs, {a['ok']} ok, {a['diverged']} diverged, "
          + (f"{a['numerical']} numerical blow-ups, " if a.get("numerical") else "") + f"{a['errors']} errors")
    if not a["ok"]:
        print("  no run ended ok: no indicators")
        return
    print(f"  {'indicator':12} {'mean':>10} {'std':>10} {'worst':>10}  unit")
    for k, row in summ.iterrows():
        unit, s = _UNITS[k.rsplit("_", 1)[0]]
        print(f"  {k:12} {row['mean'] * s:10.4g} {row['std'] * s:10.4g} {row['max'] * s:10.4g}  {unit}")
    rates = ", ".join(f"{c} {100 * v:.1f} %" for c, v in a["pass_rates"].items())
    print(f"  Table 2 pass rates: {rates}; smallest Qalpha margin to the envelope {100 * a['qalpha_margin_min']:.1f} %")


def _compare(dirs) -> int:
    from ..sim import campaign_differences, compare, load_meta, load_runs

    paths = [pathlib.Path(d) for d in dirs]
    names = [p.name for p in paths]
    if len(set(names)) < len(names):  # e.g. baseline/jet and tuned/jet: keep the parent folder
        names = [f"{p.parent.name}/{p.name}" for p in paths]
    if len(set(names)) < len(names):
        names = [str(p) for p in paths]
    frames, metas = {}, {}
    for name, p in zip(names, paths):
        if not p.is_dir():
            raise ValueError(f"--compare {p}: no such campaign folder")
        frames[name] = load_runs(p)
        if frames[name].empty:
            raise ValueError(f"{p}: no campaign records (runs.jsonl or runs.parquet) found")
        metas[name] = load_meta(p)
    ref = names[0]
    table = compare(frames, reference=ref)
    for note in campaign_differences(metas, frames, ref):
        print(f"note: {note}")
    print(f"indicator means normalised by campaign '{ref}' (below 1: better)")
    print(table.to_string(float_format=lambda x: f"{x:.3f}", na_rep="n/a"))
    return 0


def cmd_campaign(args) -> int:
    """Run (or resume) a dispersed campaign and write its summary, or ``--compare`` campaigns.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``vega campaign`` (docs/cli.md).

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
    from ..environment.wind import make_wind
    from ..sim import run_campaign
    from ._common import load_schedule

    if args.compare:
        return _compare(args.compare)
    # every argument checked before anything is written
    m = vegasim.load_mission(args.mission)
    make_wind(args.wind)  # WindError in one line: unknown spec, bad or unreadable CSV
    load_schedule(m, args.controller)
    if args.out is None:  # named by the inputs: another controller or wind never resumes onto these records
        from ._common import results_dir, spec_name

        args.out = str(results_dir(m, "campaigns") / spec_name(args.controller) / spec_name(args.wind))
    out = check_out_dir(args.out, files=("runs.jsonl", "runs.parquet", "campaign.json", "summary.csv"))
    c = run_campaign(m, out, n=args.runs, controller=args.controller, wind=args.wind, seed=args.seed,
                     distribution=args.distribution, workers=args.workers)
    summ = c.summary()
    _print_summary(out.name, summ)
    path = out / "summary.csv"
    meta = {k: c.meta[k] for k in ("mission", "controller", "wind", "n", "seed", "distribution")}
    write_csv(path, summ, f"campaign {meta}; SI units (Pa rad, rad, m, m/s); runs ending 'ok' only", index=True)
    print(f"wrote {path} (records: {out / 'runs.jsonl'}, table: {out / 'runs.parquet'})")
    return 0


def register(sub, common) -> None:
    """Add the ``campaign`` subcommand to the ``vega`` parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``vega`` parser (:func:`vegasim.cli.build_parser`).
    common : callable
        Adds the options every subcommand takes (``--mission``,
        :func:`vegasim.cli._common.add_common`) to a subparser and returns it.
    """
    sp = common(sub.add_parser("campaign", help="dispersed Monte Carlo campaign of nonlinear flights "
                               "(resumable), or --compare campaigns"))
    sp.add_argument("--runs", type=positive_int, default=500, help="number of flights, >= 1 (default 500, as in the paper)")
    sp.add_argument("--controller", default="baseline", help="'baseline' or a gain-schedule CSV")
    sp.add_argument("--wind", default="kourou-strong-10.5km+moderate",
                    help="wind spec for every run (default kourou-strong-10.5km+moderate)")
    sp.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the dispersions and of each run's seed")
    sp.add_argument("--distribution", default="uniform", choices=("uniform", "normal3"),
                    help="flag distribution: uniform on [-1, 1] or Gaussian with 3 sigma = 1")
    sp.add_argument("--workers", type=positive_int, default=2, help="processes, >= 1 (default 2)")
    sp.add_argument("--out", default=None,
                    help="campaign folder (runs.jsonl, runs.parquet, campaign.json, summary.csv), default "
                    "results/campaigns/<controller>/<wind> (results/<mission>/campaigns/.. for a mission other than "
                    "vv05-like); re-running resumes, and is refused if an input changed")
    sp.add_argument("--compare", nargs="+", metavar="DIR",
                    help="compare finished campaigns instead; the first is the reference")
    sp.set_defaults(func=cmd_campaign)
