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

Length: one workflow, ``vega tune``, from its checked inputs to its written files, with the
robust design's record beside the others; its parts share the ``DesignInputs`` and
``DesignResult`` records, and splitting them would scatter one command's contract over modules.
"""
from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import time
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from ..analysis import EVERY
from ..controller import GainSchedule, baseline_gains, baseline_schedule
from ..mission import Mission, load_mission
from ..plant import operating_point
from ._calibrate import LEGACY_WEIGHTS_INPUTS, calibrate_point, calibrate_schedule
from ._plant import baseline_filters, baseline_h1
from ._tune import margin_goals, tune_point
from ._weights import GAINS, DesignWeights, load_weights, save_weights

__all__ = ["DESIGNS", "ROBUST_WIND", "ROBUST_FILES", "LEGACY_WEIGHTS_FILE", "DESIGN_FILES", "legacy_weights_path", "save_legacy_weights",
           "weights_bending_filters", "check_weights_design_plant", "design_filters_record", "tune_schedule",
           "DesignInputs", "design_inputs", "DesignResult", "tune_design"]

#: the designs of ``vega tune --design``
DESIGNS = ("legacy", "wind-moderate", "wind-severe", "robust")
#: the Dryden level of the robust design's plant (paper Sec. 4.2.2: the strong wind levels)
ROBUST_WIND = "severe"
#: the mission's calibrated legacy weights (mission folder, registered in ``derived.json``)
LEGACY_WEIGHTS_FILE = "legacy_weights.json"
#: the command that regenerates them
LEGACY_WEIGHTS_BY = "vega tune --design legacy --save-weights"
#: the tables :meth:`DesignResult.write` writes
DESIGN_FILES = ("gains.csv", "weights.json", "comparison.csv", "margins.csv", "margins_every.csv")
#: what the robust design writes besides :data:`DESIGN_FILES`
ROBUST_FILES = ("robust.json", "worst_cases.csv", "requirements.csv", "dispersed.csv", "mu_points.csv",
                "mu_worst_cases.json")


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
        from synthesis._parallel import process_pool

        with process_pool(workers, initializer=_init_worker, initargs=(mission_name,)) as ex:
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
    wind = None if design == "legacy" else ROBUST_WIND if design == "robust" else design.split("-", 1)[1]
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
    every : pandas.DataFrame
        Nominal margins of the scheduled law at the points and every 2.5 s between them
        (:func:`vegasim.analysis.scheduled_margins`); ``failures`` includes its failing times.
    robust : vegasim.design.RobustSchedule or None
        The robust design's record (points, iterations, worst cases, joint pass).
    check : vegasim.design.RequirementsCheck or None
        The robust requirements read by the analysis tools (dispersed LFT samples, mu).
    """

    inputs: DesignInputs
    table: pd.DataFrame
    schedule: GainSchedule
    weights: dict
    comparison: pd.DataFrame
    margins: pd.DataFrame
    failures: list
    meta: dict
    every: pd.DataFrame = dataclasses.field(default_factory=pd.DataFrame)
    robust: object = None
    check: object = None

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
        with atomic_path(out / "margins_every.csv") as tmp:
            self.every.to_csv(tmp, index=False, float_format="%.6g")
        files = list(DESIGN_FILES)
        if self.robust is not None:
            files += self._write_robust(out)
        return [out / f for f in files]

    def _write_robust(self, out: pathlib.Path) -> list[str]:
        from .._io import atomic_path, write_json

        rs = self.robust
        rec = {"seconds": rs.seconds,
               "load_goal": None if rs.load is None else {**dataclasses.asdict(rs.load), "window_s": list(rs.load_window)},
               "joint_pass": rs.joint, "points": {}}
        wc = []
        for t, r in sorted(rs.points.items()):
            rec["points"][f"{t:g}"] = {
                "status": r.status, "note": r.note, "K": [float(k) for k in r.K], "gamma": _finite(r.gamma),
                "models": len(r.models), "seconds": r.seconds,
                "iterations": [{"K": [float(k) for k in it.K], "gamma": _finite(it.gamma), "models": it.models,
                                "tune_seconds": it.seconds, "search": it.search,
                                "nominal_failures": it.nominal_failures, "added": len(it.added)}
                               for it in r.iterations]}
            wc.append(r.worst_cases())
        write_json(out / "robust.json", rec)
        wcs = pd.concat([w for w in wc if len(w)], ignore_index=True) if any(len(w) for w in wc) else \
            pd.DataFrame(columns=["t", "iteration", "violation", "source"])
        with atomic_path(out / "worst_cases.csv") as tmp:
            wcs.to_csv(tmp, index=False, float_format="%.6g")
        files = ["robust.json", "worst_cases.csv"]
        if self.check is not None:
            c = self.check
            with atomic_path(out / "requirements.csv") as tmp:
                c.table().to_csv(tmp, index=False, float_format="%.6g")
            with atomic_path(out / "dispersed.csv") as tmp:
                c.dispersed.summary().to_csv(tmp, index=False, float_format="%.6g")
            label = {self.schedule.name: self.inputs.design}  # "robust", "baseline": the labels of vega validate
            mu = pd.concat([r.to_pandas().assign(controller=label.get(name, name), t=r.t) for name, res in c.mu.items()
                            for r in res])
            with atomic_path(out / "mu_points.csv") as tmp:
                mu[["controller", "t", "omega", "upper", "lower"]].to_csv(tmp, index=False, float_format="%.6g")
            # the worst case behind each point's peak lower bound, for the nonlinear flights of Sec. 4.2.3
            write_json(out / "mu_worst_cases.json",
                       {label.get(name, name): {f"{r.t:g}": r.case() for r in res if "delta" in r.worst_case}
                        for name, res in c.mu.items()})
            files += ["requirements.csv", "dispersed.csv", "mu_points.csv", "mu_worst_cases.json"]
        return files


def _finite(x: float):
    """``x``, or None (JSON null) when it is not finite (a kept point has no tuned gamma)."""
    return float(x) if math.isfinite(x) else None


def tune_design(inputs: DesignInputs, starts: int = 5, seed: int = 0, workers: int = 2, hard_goals: bool = True,
                progress: bool = True, log: Callable[[str], None] | None = None, checkpoint=None, robust=None,
                every: float = EVERY, check: bool = True, check_samples: int = 1000,
                refine: tuple | None = None, load="default") -> DesignResult:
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
    checkpoint : path-like, optional
        Legacy calibration: a JSONL file where each calibrated point is saved at once
        (:func:`vegasim.design.calibrate_schedule`); the same call after a Ctrl-C or a crash
        resumes from the saved points.
    robust : vegasim.design.RobustSettings, optional
        The robust design's method (default ``RobustSettings(seed=seed)``); other designs ignore it.
    every : float
        The scheduled law is read every ``every`` seconds between the points (0: only at the
        points); the designs with hard goals (wind, robust) get the joint pass between the points
        (:func:`vegasim.design.joint_pass`).
    check : bool
        Robust design: read its requirements with the analysis tools afterwards
        (:func:`vegasim.design.check_requirements`: LFT samples per point, mu of the design and
        of the baseline at every point).
    check_samples : int
        LFT samples per point of that check.
    refine : (callable, RefineSettings), optional
        Robust design: refine the gains of some points on nonlinear flights afterwards
        (:func:`vegasim.design.refine_load_robust`: the objective callable, e.g.
        :func:`vegasim.sim.flight_set_objective`, and its settings), the robust design's models and
        its searches' tightest cases as dispersed constraint cases; before the check.
    load : vegasim.design.LoadGoal or None
        Robust design: the load channel at the points of the load window (30-60 s, ``LOAD_WINDOW``); ``None``: none;
        default ``LoadGoal()``. Recorded in ``robust.json``.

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
    from ..analysis import margins_table, scheduled_margins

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
                                 workers=workers, starts=starts, seed=seed, progress=progress,
                                 filters="baseline" if d.bending_filters else None, checkpoint=checkpoint)
        weights = {t: c.weights for t, c in cal.items()}
        cal_params = {f"{t:g}": list(c.params) for t, c in cal.items()}
        say(f"calibration: {time.perf_counter() - t0:.0f} s, "
            + ", ".join(f"t={t:g}: {c.n_tunings} tunings" for t, c in cal.items()))
    hard = d.wind is not None and (hard_goals or d.design == "robust")
    rsched = None
    refined = None
    if d.design == "robust":
        from ._robust import RobustSettings
        from ._robust_schedule import robust_schedule

        settings = robust if robust is not None else RobustSettings(seed=seed)
        say(f"robust design: {settings.samples} dispersed models + the nominal, worst-case loop of at most "
            f"{settings.max_iter} iterations per point (corners, mu, {settings.n_mc} LFT samples), t = 5 s kept at "
            f"the baseline; hard goals: nominal margins on the nominal plant, dispersed ones on the others")
        from ._robust import LOAD_WINDOW, LoadGoal

        lg = LoadGoal() if isinstance(load, str) and load == "default" else load
        say("load goal: " + ("none" if lg is None else
                             f"gain {lg.gain:g} (Qalpha_max / {lg.gain:g} per {lg.amplitude:g} m/s of wind below "
                             f"{lg.w_c:g} rad/s) at {LOAD_WINDOW[0]:g}-{LOAD_WINDOW[1]:g} s"))
        rsched = robust_schedule(m, weights, wind=d.wind, settings=settings, times=times, every=every,
                                 workers=workers, progress=progress, log=say, load=lg)
        if refine is not None:
            from ._refine import refine_load_robust

            objective, rset = refine
            pts_r = tuple(t for t in rset.points if t in rsched.points)
            rset = dataclasses.replace(rset, points=pts_r)
            refined = refine_load_robust(m, rsched.schedule, objective,
                                         cases={t: rsched.points[t].models for t in pts_r},
                                         searches={t: rsched.points[t].search for t in pts_r}, settings=rset,
                                         n_mc=settings.n_mc, seed=settings.seed, every=every or 2.5, log=say)
            rsched = dataclasses.replace(rsched, schedule=refined.schedule)
        df = _robust_table(rsched, weights, times)
    else:
        if hard:
            say("hard goals at every point: the nominal Table 2 LF/HF gain margins and delay margin of the "
                "flexible loop with the baseline's filters (vegasim.design.margin_goals)")
        # final tuning: the calibrated (or stored) weights, random starts, seed
        df = tune_schedule(m.path if m.path is not None else m.name, times, weights, wind=d.wind, starts=starts,
                           seed=seed, workers=workers, K_baseline=d.K_baseline, calibrate=False, hard_goals=hard,
                           bending_filters=d.bending_filters, progress=progress)
    Kb = d.K_baseline
    used = {float(r.t): DesignWeights.from_dict(r.weights) for r in df.itertuples()}
    pts = []
    for r in df.itertuples():
        v_ng = float(operating_point(m, r.t).v_ng)
        base = d.baseline_schedule.at(v_ng)
        pts.append(dataclasses.replace(base, t=float(r.t), Kp=r.Kp, Kd=r.Kd, Kz=r.Kz, Kzd=r.Kzd, v_ng=v_ng))
    sched = GainSchedule(name=f"hinfstruct-{d.design}", points=tuple(pts))
    joint = rsched.joint if rsched is not None else []
    if hard and every and d.design != "robust":  # the robust design ran its own joint pass
        sched, joint = _joint_pass_tuned(m, sched, used, d.wind, d.bending_filters, every, say)
        df = _with_gains(df, sched)
    pts = list(sched.points)
    cmp = _comparison(df, Kb)
    rel = {f"{r.t:g}": float(np.max(np.abs((np.array([r.Kp, r.Kd, r.Kz, r.Kzd]) - Kb[r.t]) / np.abs(Kb[r.t]))))
           for r in df.itertuples()}
    # the exact nominal margins of the design (exact delay, both modes), checked against Table 2
    mdf = margins_table(m, sched, delay="exact", times=[p.t for p in pts])
    checks = [c for c in mdf.columns if c.startswith("pass_") and c != "pass_all"] + ["stable"]
    fails = [f"t={r['t']:g} s {c[len('pass_'):] if c.startswith('pass_') else 'unstable'}"
             for _, r in mdf.iterrows() for c in checks if not r[c]]
    ev = scheduled_margins(m, sched, every=every) if every else mdf.assign(design_point=True)
    from ..analysis import failing_times

    between = [f"t={t:g} s {c}" for t, cs in failing_times(ev)
               if not any(abs(t - p.t) < 1e-9 for p in pts) for c in cs]
    fails = fails + between
    meta = {"design": d.design, "mission": m.name, "seed": seed, "starts": starts,
            "hard_goals": bool(hard), "bending_filters": d.bending_filters,
            "design_filters": design_filters_record(m, times, d.bending_filters),
            "table2_nominal_met": not fails, "table2_nominal_failures": fails,
            "source": portable_path(d.weights_file) if d.weights_file else
            "calibrated (vegasim.design.calibrate_schedule)",
            "baseline_source": getattr(d.baseline, "attrs", {}).get("source", "vegasim.baseline"),
            "K_baseline": {f"{t:g}": [float(k) for k in Kb[t]] for t in times},
            "max_rel_error": rel, "every": every, "table2_nominal_between_failures": between}
    if joint:
        meta["joint_pass"] = joint
    if cal:
        meta["calibration_tunings"] = {f"{t:g}": c.n_tunings for t, c in cal.items()}
        meta["calibrated_weights"] = cal_params
    chk = None
    if rsched is not None:
        if refined is not None:
            meta["load_refinement"] = {"settings": dataclasses.asdict(rset), "seconds": refined.seconds,
                                       "flight_set_start": refined.start, "flight_set_final": refined.final,
                                       "changes": refined.changes(), "penalty": refined.penalty,
                                       "history": refined.history,
                                       "constraint_cases": {f"{t:g}": len(v) for t, v in refined.cases.items()}}
        meta["robust"] = {"settings": dataclasses.asdict(rsched_settings(rsched, robust, seed)),
                          "kept": [t for t in times if t not in rsched.points], "wind": d.wind,
                          "seconds": rsched.seconds,
                          "status": {f"{t:g}": r.status for t, r in sorted(rsched.points.items())}}
        if check:
            from ._robust_schedule import check_requirements

            t0 = time.perf_counter()
            say(f"checking the requirements with the analysis tools: the scheduled law every {every:g} s, "
                f"{check_samples} LFT samples per point, mu at every point (the design and the baseline)")
            chk = check_requirements(m, sched, d.baseline_schedule, n=check_samples, seed=seed, every=every or 2.5,
                                     workers=workers, progress=progress)
            meta["requirements_failures"] = chk.failures()
            meta["check_seconds"] = time.perf_counter() - t0
            say(f"requirements check: {time.perf_counter() - t0:.0f} s")
    return DesignResult(d, df, sched, used, cmp, mdf, fails, meta, ev, rsched, chk)


def rsched_settings(rsched, robust, seed):
    """The robust settings a :class:`RobustSchedule` was made with (for the record)."""
    from ._robust import RobustSettings

    return robust if robust is not None else RobustSettings(seed=seed)


def _robust_table(rsched, weights: dict, times) -> pd.DataFrame:
    """:func:`tune_schedule`'s table for a :class:`vegasim.design.RobustSchedule` (kept points with
    their baseline gains and NaN norms)."""
    rows = []
    for p in rsched.schedule.points:
        r = rsched.points.get(float(p.t))
        rows.append({"t": float(p.t), **dict(zip(GAINS, map(float, p.gains))), "gamma": math.nan,
                     "gamma_exact": r.gamma if r is not None else math.nan,
                     "weights": weights[float(p.t)].replace(W_w=3.0).to_dict()})
    return pd.DataFrame(rows)


def _with_gains(df: pd.DataFrame, sched: GainSchedule) -> pd.DataFrame:
    out = df.copy()
    for p in sched.points:
        out.loc[np.isclose(out["t"], p.t), list(GAINS)] = list(map(float, p.gains))
    return out


def _comparison(df: pd.DataFrame, Kb: dict) -> pd.DataFrame:
    cmp = df[["t", *GAINS, "gamma_exact"]].copy()
    for g in GAINS:
        cmp[f"{g}_base"] = [Kb[t][GAINS.index(g)] for t in cmp["t"]]
        cmp[f"err_{g}_%"] = 100 * (cmp[g] - cmp[f"{g}_base"]) / cmp[f"{g}_base"].abs()
    return cmp


def _joint_pass_tuned(m, sched: GainSchedule, weights: dict, wind, bending: bool, every: float, say):
    """The joint pass of a design with hard goals (:func:`vegasim.design.joint_pass`): each end of a
    failing interval re-tuned from its gains (one start) with its own margin goals and the
    scheduled law's at the check times of its two intervals."""
    from ._robust import between_constraints
    from ._robust_schedule import joint_pass

    def retune(todo, now):
        out = {}
        for i, btw in todo:
            pt = now.points[i]
            cons = {**margin_goals(m, pt.t, pt), **between_constraints(m, btw)}
            tp = tune_point(m, pt.t, weights[float(pt.t)], wind=wind, starts=1, K0=pt.gains,
                            filters="baseline" if bending else None, constraints=cons)
            say(f"  t = {pt.t:g} s re-tuned with the scheduled law's goals at {len(btw)} times between the points: "
                f"{'goals met' if all(g.satisfied for g in tp.result.goals) else 'goals NOT met'}")
            out[float(pt.t)] = tp.K
        return out

    return joint_pass(m, sched, retune, every=every, log=say)
