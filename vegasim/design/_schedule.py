"""Structured H-infinity designs of the whole schedule (paper Sec. 3-4.1): what ``vega tune`` runs.

``design="legacy"`` recovers the baseline: weights from the Table 3 guidelines, calibrated per
point (:func:`vegasim.design.calibrate_schedule`) unless stored calibrated weights are given.
``design="wind-moderate" | "wind-severe"`` uses the legacy weights with the Dryden filter at the
wind input and ``W_w = 3``; by default they are the mission's calibrated legacy weights,
``legacy_weights.json`` in the mission folder (:func:`legacy_weights_path`), registered in its
``derived.json`` like the other derived tables (:func:`save_legacy_weights` writes them).

Every design's rigid design plant carries the baseline's fixed filters of the point, the law the
gains are flown with: H1 on the attitude measurement and the bending filters H3 H4 at the TVC
command (:func:`vegasim.design.design_plant`; ``bending_filters=False`` leaves H3 H4 out, the
paper's rigid design model). ``weights.json`` records which (``meta.bending_filters``), and
stored weights made with another design plant are refused (a file without the record predates
the filters: made without them).

:func:`design_inputs` checks every input (points, anchor, weights file) before anything is
computed; :func:`tune_design` computes; :meth:`DesignResult.write` writes ``gains.csv`` (``t,
v_ng, Kp, Kd, Kz, Kzd``, baseline filters, ``gamma`` (gridded lower bound), ``gamma_exact``),
``weights.json``, ``comparison.csv`` (against the baseline) and ``margins.csv`` (exact nominal
margins, checked against Table 2).
"""
from __future__ import annotations

import dataclasses
import json
import pathlib
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from ..controller import GainSchedule, baseline_gains, baseline_schedule
from ..mission import Mission, load_mission
from ..plant import operating_point
from ._calibrate import calibrate_point, calibrate_schedule
from ._plant import baseline_filters, baseline_h1
from ._tune import margin_goals, tune_point
from ._weights import GAINS, DesignWeights, load_weights, save_weights

__all__ = ["DESIGNS", "LEGACY_WEIGHTS_FILE", "DESIGN_FILES", "legacy_weights_path", "save_legacy_weights",
           "weights_bending_filters", "check_weights_design_plant", "design_filters_record", "tune_schedule",
           "DesignInputs", "design_inputs", "DesignResult", "tune_design"]

#: the designs of ``vega tune --design``
DESIGNS = ("legacy", "wind-moderate", "wind-severe")
#: the mission's calibrated legacy weights (mission folder, registered in ``derived.json``)
LEGACY_WEIGHTS_FILE = "legacy_weights.json"
#: what the calibrated legacy weights are derived from: everything the design plant and the
#: calibration targets (the baseline gains and filters) depend on
LEGACY_WEIGHTS_INPUTS = ("mission.toml", "thrust.csv", "mass_properties.csv", "aero.csv", "bending.csv",
                         "qalpha_envelope.csv", "baseline_rule.csv")
#: the command that regenerates them
LEGACY_WEIGHTS_BY = "vega tune --design legacy --save-weights"
#: the tables :meth:`DesignResult.write` writes
DESIGN_FILES = ("gains.csv", "weights.json", "comparison.csv", "margins.csv")


def legacy_weights_path(mission: Mission) -> pathlib.Path:
    """The mission's calibrated legacy weights, checked against their inputs.

    Parameters
    ----------
    mission : Mission
        The mission (its folder holds :data:`LEGACY_WEIGHTS_FILE`).

    Returns
    -------
    pathlib.Path
        The weights file, up to date with its inputs (``derived.json``).

    Raises
    ------
    ValueError
        One line naming the file: missing (with the command that writes it) or stale (an input
        changed since the calibration, :func:`vegasim.mission.check_derived`).
    """
    from ..mission import StaleError, check_derived

    p = mission.path / LEGACY_WEIGHTS_FILE
    if not p.is_file():
        raise ValueError(f"{p}: no calibrated legacy weights for mission {mission.name}: run "
                         f"'{LEGACY_WEIGHTS_BY} --mission {mission.path}' first, or give --weights FILE")
    try:
        check_derived(mission.path, LEGACY_WEIGHTS_FILE)
    except StaleError as exc:
        raise ValueError(str(exc)) from None
    return p


def save_legacy_weights(mission: Mission, weights_json) -> pathlib.Path:
    """Store a legacy design's calibrated weights in the mission folder, registered as derived data.

    Copies ``weights_json`` to :data:`LEGACY_WEIGHTS_FILE` and records it in ``derived.json``
    with its inputs (:data:`LEGACY_WEIGHTS_INPUTS`) and the command that makes it.

    Parameters
    ----------
    mission : Mission
        The mission.
    weights_json : path-like
        A ``weights.json`` written by a legacy design (:meth:`DesignResult.write`).

    Returns
    -------
    pathlib.Path
        The stored file.

    Raises
    ------
    ValueError
        The file cannot be read or is not a legacy design's (``meta.design``).
    """
    from .._io import write_text
    from ..mission import record

    src = pathlib.Path(weights_json)
    meta = _weights_meta(src)
    if meta.get("design") != "legacy":
        raise ValueError(f"{src}: not the weights of a legacy design (meta.design = {meta.get('design')!r})")
    dst = mission.path / LEGACY_WEIGHTS_FILE
    write_text(dst, src.read_text())
    record(mission.path, LEGACY_WEIGHTS_FILE, LEGACY_WEIGHTS_INPUTS, by=LEGACY_WEIGHTS_BY)
    return dst


def _weights_meta(path) -> dict:
    """``meta`` of a weights JSON (:func:`vegasim.design.save_weights`; ``{}`` without one). A
    one-line ValueError naming the file if it cannot be read."""
    p = pathlib.Path(path)
    try:
        doc = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{p}: cannot read weights JSON: {exc}") from None
    meta = doc.get("meta", {}) if isinstance(doc, dict) else {}
    return meta if isinstance(meta, dict) else {}


def weights_bending_filters(path) -> bool:
    """Whether a weights file's design plant had the bending filters H3 H4 (``meta.bending_filters``).

    Parameters
    ----------
    path : path-like
        A weights JSON (:func:`vegasim.design.save_weights`).

    Returns
    -------
    bool
        The record; a file without it predates the option and was made without them (False).

    Raises
    ------
    ValueError
        The file cannot be read, or the record is not a boolean (one line naming the file).
    """
    v = _weights_meta(path).get("bending_filters", False)
    if not isinstance(v, bool):
        raise ValueError(f"{path}: meta.bending_filters must be true or false, got {v!r}")
    return v


def check_weights_design_plant(path, bending: bool, mission=None, times=()) -> None:
    """Refuse stored weights calibrated on another design plant than this run's.

    The weights are calibrated *for* a plant, and tuning another with them gives neither
    design's gains.

    Parameters
    ----------
    path : path-like
        A weights JSON (:func:`vegasim.design.save_weights`).
    bending : bool
        Whether this run's design plant has the bending filters H3 H4.
    mission : Mission, optional
        With it, the fixed filters recorded per point (``meta.design_filters``) are compared with
        the mission's baseline today (e.g. after a re-searched baseline rule), to 1e-6 relative
        (the rule file's 10 digits).
    times : sequence of float
        Design times [s] compared (with ``mission``).

    Raises
    ------
    ValueError
        With or without H3 H4 unlike this run, or other fixed filters at one of the ``times``
        (one line naming the file, the point and the remedy).
    """
    stored = weights_bending_filters(path)
    if stored != bending:
        have = "with" if stored else "without"
        want = "with" if bending else "without"
        fix = ("omit --no-bending-filters" if stored else "pass --no-bending-filters")
        raise ValueError(f"{path}: weights calibrated {have} the bending filters H3 H4 in the design plant, "
                         f"this run tunes {want} them: recalibrate with 'vega tune --design legacy' "
                         f"(same filter option) or {fix}")
    rec = _weights_meta(path).get("design_filters")
    if mission is None or not isinstance(rec, dict):
        return
    now = design_filters_record(mission, times, bending)
    for key, cur in now.items():
        if key in rec and not _same_filters(rec[key], cur):
            raise ValueError(f"{path}: weights calibrated at t = {key} s with other fixed filters than the "
                             f"baseline's today (meta.design_filters {rec[key]} against {cur}): recalibrate "
                             "with 'vega tune --design legacy'")


def _same_filters(a, b, rtol: float = 1e-6) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_filters(a[k], b[k], rtol) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same_filters(x, y, rtol) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return abs(a - b) <= rtol * max(abs(a), abs(b))
    return a == b


def design_filters_record(m, times, bending: bool) -> dict:
    """The fixed filters of each point's design plant, as ``weights.json`` records them.

    Parameters
    ----------
    m : Mission
        The mission (its baseline).
    times : sequence of float
        Design times [s].
    bending : bool
        Whether the design plant has the bending filters H3 H4.

    Returns
    -------
    dict
        ``{"<t>": {"h1": [w_z, w_p] or None, "bending": {...} or None}}``: the baseline's H1
        [rad/s] and, with ``bending``, its H3 H4 parameters (rad/s, dampings).
    """
    out = {}
    for t in times:
        h1 = baseline_h1(m, t)
        rec = {"h1": None if h1 is None else [float(x) for x in h1]}
        rec["bending"] = baseline_filters(m, t) if bending else None
        out[f"{t:g}"] = rec
    return out


def _baseline(m):
    """Baseline gains DataFrame and schedule (:mod:`vegasim.controller`)."""
    return baseline_gains(m), baseline_schedule(m)


#: the mission of a worker process, loaded once by :func:`_init_worker`: a new Mission object
#: rebuilds its symbolic model and trajectory (a second or so: docs/benchmarks.md), which per
#: job made the 2-worker schedule slower than one process
_WORKER_MISSION = None


def _init_worker(mission_name: str) -> None:
    global _WORKER_MISSION
    _WORKER_MISSION = load_mission(mission_name)


def _job(args, mission=None):
    t, wdict, wind, starts, seed, Kb, calibrate, hard, bending = args
    m = mission if mission is not None else _WORKER_MISSION
    w = DesignWeights.from_dict(wdict) if wdict is not None else None
    filters = "baseline" if bending else None
    if calibrate:
        c = calibrate_point(m, t, Kb, weights0=w, starts=starts, seed=seed, filters=filters)
        return t, c.weights.to_dict(), c.K.tolist(), float("nan"), float(c.gamma)
    kw = {}
    if hard:  # the nominal Table 2 margins of the flexible loop with the baseline's filters
        pt = [p for p in baseline_schedule(m).points if abs(p.t - t) < 1e-9][0]
        kw["constraints"] = margin_goals(m, t, pt)
    tp = tune_point(m, t, w, wind=wind, starts=starts, seed=seed, filters=filters, **kw)
    return t, tp.weights.to_dict(), tp.K.tolist(), tp.gamma_grid, tp.gamma


def tune_schedule(mission_name: str, times, weights: dict, wind=None, starts=5, seed=0, workers=1,
                  K_baseline: dict | None = None, calibrate=False, progress=True, hard_goals=False,
                  bending_filters: bool = True) -> pd.DataFrame:
    """Tune (or calibrate and tune) every design time, on ``workers`` processes.

    Parameters
    ----------
    mission_name : str or path-like
        Bundled mission name or folder (loaded and checked here, then by each worker).
    times : sequence of float
        Design times [s].
    weights : dict
        ``{t [s]: DesignWeights or None}`` (None: default weights, or the calibration's start).
    wind : {None, "moderate", "severe"}
        Dryden filter at the wind input of the design plant.
    starts : int
        Random starts per point.
    seed : int
        Seed of the starts.
    workers : int
        Processes over the points (the results do not depend on it).
    K_baseline : dict, optional
        ``{t [s]: (Kp, Kd, Kz, Kzd)}``, the calibration's targets (needed with ``calibrate``).
    calibrate : bool
        Calibrate the weights at each point first (:func:`vegasim.design.calibrate_point`).
    progress : bool
        A tqdm bar over the points.
    hard_goals : bool
        The nominal Table 2 margins of the flexible loop with the baseline's filters as hard
        goals (:func:`vegasim.design.margin_goals`).
    bending_filters : bool
        The baseline's H3 H4 at the TVC command of the design plant
        (:func:`vegasim.design.design_plant` ``filters``; False: the paper's rigid model).

    Returns
    -------
    pandas.DataFrame
        Sorted by ``t``: ``t`` [s], ``Kp, Kd, Kz, Kzd``, ``gamma`` (the gridded norm, a lower
        bound on the exact one; NaN after a calibration), ``gamma_exact`` (the exact norm of a
        local optimum) and a ``weights`` column of dicts.
    """
    from tqdm import tqdm

    # load (and validate) the mission here, so that a bad name or file fails with its own
    # one-line error rather than as a broken worker pool
    m = load_mission(mission_name)
    jobs = [(float(t), weights[float(t)].to_dict() if weights.get(float(t)) is not None else None,
             wind, starts, seed, None if K_baseline is None else K_baseline[float(t)], calibrate, hard_goals,
             bool(bending_filters))
            for t in times]
    rows = []
    bar = tqdm(total=len(jobs), desc="design points", disable=not progress)
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                                 initargs=(mission_name,)) as ex:
            for r in ex.map(_job, jobs):
                rows.append(r)
                bar.update()
    else:
        for j in jobs:
            rows.append(_job(j, m))
            bar.update()
    bar.close()
    df = pd.DataFrame([{"t": t, **dict(zip(GAINS, K)), "gamma": g, "gamma_exact": ge,
                        "weights": w} for t, w, K, g, ge in rows])
    return df.sort_values("t").reset_index(drop=True)


@dataclasses.dataclass(frozen=True)
class DesignInputs:
    """The checked inputs of one schedule design (:func:`design_inputs`).

    Parameters
    ----------
    mission : Mission
        The mission.
    design : str
        One of :data:`DESIGNS`.
    times : tuple of float
        The design times [s].
    anchor : float
        The calibration's first point and the figures' point [s].
    wind : str or None
        Turbulence level of the wind designs (``"moderate"``, ``"severe"``), None for legacy.
    weights : dict
        ``t -> DesignWeights`` (None per point when the weights are calibrated).
    weights_file : pathlib.Path or None
        Where the stored weights came from (None: calibrated here).
    K_baseline : dict
        ``t -> [Kp, Kd, Kz, Kzd]`` of the baseline (the legacy design's targets).
    baseline : pandas.DataFrame
        The baseline gains per design point (:func:`vegasim.controller.baseline_gains`).
    baseline_schedule : GainSchedule
        The baseline schedule (its filters are kept by the designs).
    bending_filters : bool
        The baseline's H3 H4 in the design plant.
    """

    mission: Mission
    design: str
    times: tuple
    anchor: float
    wind: str | None
    weights: dict
    weights_file: pathlib.Path | None
    K_baseline: dict
    baseline: pd.DataFrame
    baseline_schedule: GainSchedule
    bending_filters: bool

    @property
    def calibrate(self) -> bool:
        """Whether this design calibrates the legacy weights (no stored weights).

        Returns
        -------
        bool
        """
        return self.weights_file is None


def design_inputs(mission: Mission, design: str = "legacy", weights=None, points: Sequence[float] | None = None,
                  anchor: float | None = None, bending_filters: bool = True) -> DesignInputs:
    """Check and resolve the inputs of :func:`tune_design` before anything is computed.

    Parameters
    ----------
    mission : Mission
        The mission.
    design : str
        ``"legacy"``, ``"wind-moderate"`` or ``"wind-severe"``.
    weights : path-like, optional
        A ``weights.json`` of calibrated weights per point (skips the calibration). The wind
        designs default to the mission's :data:`LEGACY_WEIGHTS_FILE`.
    points : sequence of float, optional
        Design times [s] (default the mission's design points).
    anchor : float, optional
        Legacy calibration: the design time calibrated first, the others by continuation outwards
        (default the middle design time); also the figures' point.
    bending_filters : bool
        The baseline's H3 H4 at the TVC command of the design plant.

    Returns
    -------
    DesignInputs
        The resolved inputs (wind designs: the stored weights with ``W_w = 3``).

    Raises
    ------
    ValueError
        One line naming the option or file: a repeated or out-of-range design time, an anchor
        that is not a design time, a missing, stale or mismatched weights file.
    """
    if design not in DESIGNS:
        raise ValueError(f"--design {design!r}: one of {', '.join(DESIGNS)}")
    m = mission
    times = [float(t) for t in (points or m.design_points)]
    if len(set(times)) < len(times):
        raise ValueError(f"--points: a design time is given twice ({', '.join(f'{t:g}' for t in times)})")
    bad = [t for t in times if not 1.0 <= t <= m.burn_time]
    if bad:
        raise ValueError(f"--points {bad[0]:g}: design times must lie in [1, {m.burn_time:g}] s "
                         "(the linear model starts at 1 s)")
    wind = None if design == "legacy" else design.split("-", 1)[1]
    wfile = None if weights is None else pathlib.Path(weights)
    if wfile is None and wind is not None:
        wfile = legacy_weights_path(m)
    base_df, base_sched = _baseline(m)
    Kb = {float(r.t): np.array([r.Kp, r.Kd, r.Kz, r.Kzd]) for r in base_df.itertuples()}
    missing_b = [t for t in times if t not in Kb]
    if missing_b:
        raise ValueError(f"--points {missing_b[0]:g}: not a design point of the baseline "
                         f"({', '.join(f'{t:g}' for t in Kb)} s)")
    if wfile is not None:
        ws = load_weights(wfile)
        check_weights_design_plant(wfile, bending_filters, m, times)
        missing = [t for t in times if t not in ws]
        if missing:
            raise ValueError(f"{wfile}: no weights for t = {missing}")
    else:
        ws = {t: None for t in times}
    if wind is not None:
        ws = {t: w.replace(W_w=3.0) for t, w in ws.items()}
    # the calibration's first point and the figures' point: the middle design time (50 s of the
    # bundled mission's 5-90 s)
    anchor = sorted(times)[len(times) // 2] if anchor is None else float(anchor)
    if anchor not in times:
        raise ValueError(f"--anchor {anchor:g}: not one of the design times ({', '.join(f'{t:g}' for t in times)} s)")
    return DesignInputs(m, design, tuple(times), anchor, wind, ws, wfile, Kb, base_df, base_sched,
                        bool(bending_filters))


@dataclasses.dataclass(frozen=True)
class DesignResult:
    """One schedule design (:func:`tune_design`).

    Parameters
    ----------
    inputs : DesignInputs
        What was designed.
    table : pandas.DataFrame
        ``t, Kp, Kd, Kz, Kzd, gamma, gamma_exact, weights`` per point (``gamma`` the gridded
        bound, NaN after a calibration; ``gamma_exact`` the exact norm).
    schedule : GainSchedule
        The tuned gains with the baseline's filters of each point.
    weights : dict
        ``t -> DesignWeights`` used for the final tuning.
    comparison : pandas.DataFrame
        Gains against the baseline's, with relative errors [%].
    margins : pandas.DataFrame
        Exact nominal margins (exact delay, both modes) with the Table 2 checks
        (:func:`vegasim.analysis.margins_table`).
    failures : list of str
        The Table 2 nominal checks that fail, ``"t=50 s dm_s"``; empty when every margin is met.
    meta : dict
        What ``weights.json`` records (inputs, seed, filters, calibration counts, ...).
    """

    inputs: DesignInputs
    table: pd.DataFrame
    schedule: GainSchedule
    weights: dict
    comparison: pd.DataFrame
    margins: pd.DataFrame
    failures: list
    meta: dict

    def write(self, out) -> list[pathlib.Path]:
        """Write :data:`DESIGN_FILES` into a folder, each file atomically.

        Parameters
        ----------
        out : path-like
            The output folder (exists).

        Returns
        -------
        list of pathlib.Path
            ``gains.csv``, ``weights.json``, ``comparison.csv``, ``margins.csv``.
        """
        from .._io import atomic_path

        out = pathlib.Path(out)
        self.schedule.to_csv(out / "gains.csv", extra=self.table[["gamma", "gamma_exact"]])
        with atomic_path(out / "margins.csv") as tmp:
            self.margins.to_csv(tmp, index=False, float_format="%.6g")
        with atomic_path(out / "weights.json") as tmp:
            save_weights(tmp, self.weights, meta=self.meta)
        with atomic_path(out / "comparison.csv") as tmp:
            self.comparison.to_csv(tmp, index=False, float_format="%.6g")
        return [out / f for f in DESIGN_FILES]


def tune_design(inputs: DesignInputs, starts: int = 5, seed: int = 0, workers: int = 2, hard_goals: bool = True,
                progress: bool = True, log: Callable[[str], None] | None = None) -> DesignResult:
    """Design the gains at every point of ``inputs`` (:func:`design_inputs`).

    Parameters
    ----------
    inputs : DesignInputs
        The checked inputs.
    starts : int
        Random starts per point (and per calibration tuning).
    seed : int
        Seed of the starts.
    workers : int
        Processes over the points (the results do not depend on it).
    hard_goals : bool
        Wind designs: the nominal Table 2 LF/HF gain margins and delay margin of the flexible loop
        with the baseline's filters as hard goals (:func:`vegasim.design.margin_goals`); ignored
        by the legacy design.
    progress : bool
        Progress bars.
    log : callable, optional
        Called with each progress line (e.g. ``print``).

    Returns
    -------
    DesignResult
        Gains, weights, the comparison with the baseline and the exact nominal margins.

    Notes
    -----
    Each point's gains are a local optimum of the weighted norm (random starts); the margins
    reported are read exactly afterwards on the flexible loop, and ``failures`` lists the Table 2
    checks they miss.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 3-4.1 (legacy recovery, wind-augmented designs), Table 2.
    """
    from .._io import portable_path
    from ..analysis import margins_table

    say = log or (lambda _s: None)
    d = inputs
    m = d.mission
    times = list(d.times)
    weights = dict(d.weights)
    say(f"vega tune --design {d.design}: {len(times)} points, {starts} random starts, "
        + (f"calibrating the weights (continuation from t = {d.anchor:g} s outwards)" if d.calibrate
           else f"weights from {d.weights_file}"))
    cal = None
    cal_params = None
    if d.calibrate:
        t0 = time.perf_counter()
        cal = calibrate_schedule(m.path if m.path is not None else m.name, times, d.K_baseline, anchor=d.anchor,
                                 workers=workers, starts=starts, seed=seed,
                                 filters="baseline" if d.bending_filters else None)
        weights = {t: c.weights for t, c in cal.items()}
        cal_params = {f"{t:g}": list(c.params) for t, c in cal.items()}
        say(f"calibration: {time.perf_counter() - t0:.0f} s, "
            + ", ".join(f"t={t:g}: {c.n_tunings} tunings" for t, c in cal.items()))
    hard = d.wind is not None and hard_goals
    if hard:
        say("hard goals at every point: the nominal Table 2 LF/HF gain margins and delay margin of the "
            "flexible loop with the baseline's filters (vegasim.design.margin_goals)")
    # final tuning: the calibrated (or stored) weights, random starts, seed
    df = tune_schedule(m.path if m.path is not None else m.name, times, weights, wind=d.wind, starts=starts,
                       seed=seed, workers=workers, K_baseline=d.K_baseline, calibrate=False, hard_goals=hard,
                       bending_filters=d.bending_filters, progress=progress)
    Kb = d.K_baseline
    used = {float(r.t): DesignWeights.from_dict(r.weights) for r in df.itertuples()}
    rel = {f"{r.t:g}": float(np.max(np.abs((np.array([r.Kp, r.Kd, r.Kz, r.Kzd]) - Kb[r.t]) / np.abs(Kb[r.t]))))
           for r in df.itertuples()}
    cmp = df[["t", *GAINS, "gamma_exact"]].copy()
    for g in GAINS:
        cmp[f"{g}_base"] = [Kb[t][GAINS.index(g)] for t in cmp["t"]]
        cmp[f"err_{g}_%"] = 100 * (cmp[g] - cmp[f"{g}_base"]) / cmp[f"{g}_base"].abs()
    pts = []
    for r in df.itertuples():
        v_ng = float(operating_point(m, r.t).v_ng)
        base = d.baseline_schedule.at(v_ng)
        pts.append(dataclasses.replace(base, t=float(r.t), Kp=r.Kp, Kd=r.Kd, Kz=r.Kz, Kzd=r.Kzd, v_ng=v_ng))
    sched = GainSchedule(name=f"hinfstruct-{d.design}", points=tuple(pts))
    # the exact nominal margins of the design (exact delay, both modes), checked against Table 2
    mdf = margins_table(m, sched, delay="exact", times=[p.t for p in pts])
    checks = [c for c in mdf.columns if c.startswith("pass_") and c != "pass_all"] + ["stable"]
    fails = [f"t={r['t']:g} s {c[len('pass_'):] if c.startswith('pass_') else 'unstable'}"
             for _, r in mdf.iterrows() for c in checks if not r[c]]
    meta = {"design": d.design, "mission": m.name, "seed": seed, "starts": starts,
            "hard_goals": bool(hard), "bending_filters": d.bending_filters,
            "design_filters": design_filters_record(m, times, d.bending_filters),
            "table2_nominal_met": not fails, "table2_nominal_failures": fails,
            "source": portable_path(d.weights_file) if d.weights_file else
            "calibrated (vegasim.design.calibrate_schedule)",
            "baseline_source": getattr(d.baseline, "attrs", {}).get("source", "vegasim.baseline"),
            "K_baseline": {f"{t:g}": [float(k) for k in Kb[t]] for t in times},
            "max_rel_error": rel}
    if cal:
        meta["calibration_tunings"] = {f"{t:g}": c.n_tunings for t, c in cal.items()}
        meta["calibrated_weights"] = cal_params
    return DesignResult(d, df, sched, used, cmp, mdf, fails, meta)
