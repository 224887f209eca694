"""The robust design of the schedule (paper Sec. 4.2.2): every point's worst-case loop, the
joint pass between the points, and the requirements read by the analysis tools.

:func:`robust_schedule` runs :func:`vegasim.design.robust_point` at the points in parallel (each
from its own seed, so the result does not depend on the worker count; the points of ``keep``,
t = 5 s, held at the baseline), then :func:`joint_pass`: the scheduled law is checked every 2.5 s
between the points (:func:`vegasim.analysis.scheduled_margins`); the ends of a failing interval
get the margins of the interpolated law at the check times as hard goals (the neighbour's gains
fixed: the law there is ``w K + (1 - w) K_neighbour``, affine in the gains tuned,
:func:`vegasim.design.fold_gain`) and their loop is run again, red-black over the points.
:func:`check_requirements` then reads the requirements with the analysis tools, not the tuner's
numbers: the nominal margins every 2.5 s, the dispersed margins of 1000 LFT samples per point, mu
at every point (:class:`RequirementsCheck`).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from ..controller import GainSchedule
from ..mission import Mission
from ..plant import operating_point
from ._robust import LOAD_WINDOW, BetweenGoal, LoadGoal, RobustProblem, RobustSettings
from ._robust_loop import robust_point
from ._weights import GAINS, DesignWeights

__all__ = ["between_goals", "joint_pass", "RobustSchedule", "robust_schedule", "RequirementsCheck",
           "check_requirements"]


def between_goals(mission: Mission, schedule: GainSchedule, i: int, times) -> list[BetweenGoal]:
    """The between-point goals of one point of a schedule.

    Parameters
    ----------
    mission : Mission
        The mission.
    schedule : vegasim.controller.GainSchedule
        The schedule.
    i : int
        Index of the point in ``schedule.points``.
    times : sequence of float
        Check times [s]; those strictly between the point and a neighbour are kept.

    Returns
    -------
    list of BetweenGoal
        The neighbour's gains fixed, the law interpolated in ``v_ng``.
    """
    pts = schedule.points
    me = pts[i]
    out = []
    for j in (i - 1, i + 1):
        if not 0 <= j < len(pts):
            continue
        nb = pts[j]
        pair = GainSchedule("pair", tuple(sorted((me, nb), key=lambda p: p.v_ng)))
        for tm in times:
            if min(me.t, nb.t) + 1e-9 < tm < max(me.t, nb.t) - 1e-9:
                vm = float(operating_point(mission, float(tm)).v_ng)
                w = (vm - nb.v_ng) / (me.v_ng - nb.v_ng)
                out.append(BetweenGoal(float(tm), float(w), tuple(map(float, nb.gains)), pair.at(vm)))
    return out


def joint_pass(mission: Mission, schedule: GainSchedule, retune: Callable, keep: Sequence[float] = (),
               every: float = 2.5, sweeps: int = 2, log: Callable[[str], None] | None = None
               ) -> tuple[GainSchedule, list]:
    """Make the scheduled law meet the nominal Table 2 margins between the design points.

    Each sweep reads the law every ``every`` seconds (:func:`vegasim.analysis.scheduled_margins`);
    the ends of every failing interval (not those in ``keep``) are tuned again by
    ``retune([(i, [BetweenGoal, ...]), ...], schedule) -> {t: K}`` with the goals of the law at every check
    time of both their intervals (:func:`between_goals`, neighbours fixed), first the points of even
    index, then those of odd index (red-black: the points of one colour are independent). Returns
    the schedule and a record.

    Parameters
    ----------
    mission : Mission
        The mission.
    schedule : vegasim.controller.GainSchedule
        The schedule.
    retune : callable
        See above.
    keep : sequence of float
        Design times never re-tuned [s].
    every : float
        Spacing of the checks [s].
    sweeps : int
        Largest number of sweeps.
    log : callable, optional
        Called with one line per sweep.

    Returns
    -------
    schedule : vegasim.controller.GainSchedule
        The schedule after the pass.
    record : list of dict
        ``{"sweep", "t", "failing"}`` per re-tuned point.
    """
    from ..analysis import failing_times, schedule_times, scheduled_margins

    say = log or (lambda _s: None)
    times = [float(p.t) for p in schedule.points]
    grid = schedule_times(mission, every, points=times)
    record = []
    for sweep in range(int(sweeps)):
        df = scheduled_margins(mission, schedule, every=every)
        fails = [t for t, _ in failing_times(df) if not any(abs(t - p) < 1e-9 for p in times)]
        if not fails:
            break
        say(f"joint pass {sweep + 1}: the scheduled law misses a nominal bound at t = "
            f"{', '.join(f'{t:g}' for t in fails)} s")
        bad = {k for tf in fails for k in range(len(times) - 1) if times[k] < tf < times[k + 1]}
        ends = sorted({k for b in bad for k in (b, b + 1) if not any(abs(times[k] - q) < 1e-9 for q in keep)})
        for colour in (0, 1):
            idx = [i for i in ends if i % 2 == colour]
            if not idx:
                continue
            new = retune([(i, between_goals(mission, schedule, i, grid)) for i in idx], schedule)
            pts = list(schedule.points)
            for i in idx:
                if times[i] in new:
                    pts[i] = dataclasses.replace(pts[i], **dict(zip(GAINS, map(float, np.ravel(new[times[i]])))))
            schedule = GainSchedule(schedule.name, tuple(pts), schedule.meta)
            record += [{"sweep": sweep + 1, "t": times[i], "failing": [f for f in fails if abs(f - times[i]) < 15]}
                       for i in idx]
    return schedule, record


@dataclass(frozen=True)
class RobustSchedule:
    """The robust design of the schedule (:func:`robust_schedule`).

    Attributes
    ----------
    points : dict
        ``t -> RobustPoint`` of the tuned points (kept points absent); ``search`` holds the last
        search's cases table.
    schedule : vegasim.controller.GainSchedule
        The baseline's filters with the robust gains.
    every : pandas.DataFrame
        Nominal margins of the scheduled law (:func:`vegasim.analysis.scheduled_margins`).
    joint : list of dict
        The joint pass's record (:func:`joint_pass`).
    seconds : float
        Wall clock.
    load : LoadGoal or None
        The load channel of the points inside ``load_window``.
    load_window : (float, float)
        Design times with the load channel [s].
    """

    points: dict
    schedule: GainSchedule
    every: pd.DataFrame
    joint: list
    seconds: float
    load: LoadGoal | None = None
    load_window: tuple = LOAD_WINDOW


def _point_job(args):
    mission_path, t, wdict, wind, point, load, between, settings, K0, models = args
    from ..mission import load_mission

    m = load_mission(mission_path)
    prob = RobustProblem(m, t, DesignWeights.from_dict(wdict), wind, point, load=load, between=between)
    r = robust_point(prob, settings, K0=K0, models=models)
    # the search holds the mission's LFT closures: return its table, not the object
    return dataclasses.replace(r, search=None), (r.search.cases if r.search is not None else None), \
        (r.search.summary() if r.search is not None else {})


def robust_schedule(mission: Mission, weights: dict, wind: str = "severe", settings: RobustSettings = RobustSettings(),
                    times=None, keep: Sequence[float] = (5.0,), load: LoadGoal | None = LoadGoal(),
                    load_window=LOAD_WINDOW, every: float = 2.5, joint_sweeps: int = 2, workers: int = 2,
                    progress: bool = True, log: Callable[[str], None] | None = None) -> RobustSchedule:
    """The robust design at every design point, then the joint pass between them (module docstring).

    Parameters
    ----------
    mission : Mission
        The mission.
    weights : dict
        ``t -> DesignWeights`` (the legacy weights; ``W_w`` is set to 3, ``sigma_w``).
    keep : sequence of float
        Points held at the baseline (paper: t = 5 s, the vertical flight and the start of the pitch
        over have other requirements).
    load : LoadGoal or None
        The load channel at the points inside ``load_window`` (s).
    every : float
        Spacing of the checks of the scheduled law [s] (0: no joint pass).
    joint_sweeps : int
        Largest number of sweeps of the joint pass.
    workers : int
        Processes over the points (the result does not depend on it).
    progress : bool
        tqdm bars.
    log : callable, optional
        Called with one line per point.
    wind : str
        Dryden level of the design plants.
    settings : RobustSettings
        The method.
    times : sequence of float, optional
        Design times (default the mission's).
    load_window : (float, float)
        The design times with the load goal [s].

    Returns
    -------
    RobustSchedule
    """
    from concurrent.futures import ProcessPoolExecutor

    from tqdm.auto import tqdm

    from ..analysis import scheduled_margins
    from ..controller import baseline_schedule

    t0 = time.monotonic()
    say = log or (lambda _s: None)
    base = baseline_schedule(mission)
    times = [float(t) for t in (mission.design_points if times is None else times)]
    bpts = {float(p.t): p for p in base.points}
    kept = [t for t in times if any(abs(t - k) < 1e-9 for k in keep)]

    def job(t, between=(), K0=None, models=None):
        w = weights[t].replace(W_w=3.0)
        ld = load if (load is not None and load_window[0] - 1e-9 <= t <= load_window[1] + 1e-9) else None
        return (str(mission.path), t, w.to_dict(), wind, bpts[t], ld, tuple(between), settings, K0, models)

    def run(jobs, desc):
        out = []
        bar = tqdm(total=len(jobs), desc=desc, unit="point", disable=not progress)
        if workers > 1 and len(jobs) > 1:
            with ProcessPoolExecutor(max_workers=min(int(workers), len(jobs))) as ex:
                for r in ex.map(_point_job, jobs):
                    out.append(r)
                    bar.update()
        else:
            for j in jobs:
                out.append(_point_job(j))
                bar.update()
        bar.close()
        return out

    results: dict = {}
    cases: dict = {}
    for r, c, summ in run([job(t) for t in times if t not in kept], "robust design"):
        results[r.t] = r
        cases[r.t] = c
        say(f"t = {r.t:g} s: kept at the start gains, {r.seconds:.0f} s; search {summ}" if r.status == "kept" else
            f"t = {r.t:g} s: {r.status} after {len(r.iterations)} design(s), {len(r.models)} models, "
            f"{r.seconds:.0f} s; gains {np.array2string(r.K, precision=4)}; search {summ}"
            + (f" ({r.note})" if r.note else ""))

    def schedule_now():
        pts = []
        for t in times:
            p = bpts[t]
            if t in results:
                p = dataclasses.replace(p, **dict(zip(GAINS, map(float, results[t].K))))
            pts.append(p)
        return GainSchedule("hinfstruct-robust", tuple(pts))

    def retune(todo, _schedule):
        out = {}
        now = schedule_now()
        for r, c, summ in run([job(times[i], btw, K0=now.points[i].gains, models=results[times[i]].models)
                               for i, btw in todo], "joint pass"):
            results[r.t] = r
            cases[r.t] = c
            out[r.t] = r.K
            say(f"  t = {r.t:g} s re-tuned with the scheduled law's goals between the points: {r.status}; gains "
                f"{np.array2string(r.K, precision=4)}")
        return out

    sched, joint = joint_pass(mission, schedule_now(), retune, keep=kept, every=every, sweeps=joint_sweeps,
                              log=say) if every else (schedule_now(), [])
    every_df = scheduled_margins(mission, sched, every=every) if every else pd.DataFrame()
    # the searches' tables (the point objects do not carry the mission's LFT closures)
    results = {t: dataclasses.replace(r, search=cases.get(t)) for t, r in results.items()}
    return RobustSchedule(results, sched, every_df, joint, time.monotonic() - t0, load, tuple(load_window))


@dataclass(frozen=True)
class RequirementsCheck:
    """The robust requirements read by the analysis tools on a schedule (:func:`check_requirements`),
    not by the tuner's own numbers.

    Attributes
    ----------
    every : pandas.DataFrame
        Nominal margins of the scheduled law at the points and every ``every`` seconds
        (:func:`vegasim.analysis.scheduled_margins`).
    dispersed : vegasim.analysis.DispersedMargins
        ``n`` LFT samples per point (:func:`vegasim.analysis.dispersed_margins`, ``via="lft"``: what
        ``vega margins --dispersed N --via lft`` reads).
    mu : dict
        ``controller name -> [RobustStabilityResult per point]`` (:func:`vegasim.analysis.robust_stability`:
        what ``vega mu --all-points`` reads), the schedule's and the reference's.
    """

    every: pd.DataFrame
    dispersed: object
    mu: dict

    def table(self) -> pd.DataFrame:
        """The requirements per design point.

        Returns
        -------
        pandas.DataFrame
            ``t, nominal_pass, dispersed_samples, dispersed_pass_rate, dispersed_worst_violation``
            (:func:`vegasim.analysis.violation`) and ``mu_upper_<controller>`` (peak upper bound).
        """
        from ..analysis import violation

        pts = self.every[self.every["design_point"]]
        rows = []
        samp = self.dispersed.samples
        for _, r in pts.iterrows():
            t = float(r["t"])
            ds = samp[samp["t"] == t]
            v = violation(ds, self.dispersed.requirements)
            row = {"t": t, "nominal_pass": bool(r["pass_all"]), "dispersed_samples": int(len(ds)),
                   "dispersed_pass_rate": float(np.mean(v <= 0)), "dispersed_worst_violation": float(np.max(v))}
            for name, res in self.mu.items():
                rr = [x for x in res if abs(x.t - t) < 1e-9]
                row[f"mu_upper_{name}"] = float(np.max(rr[0].upper)) if rr else math.nan
            rows.append(row)
        return pd.DataFrame(rows)

    def failures(self) -> list[str]:
        """Each requirement missed.

        Returns
        -------
        list of str
            One line each: nominal failures at and between the points, dispersed samples beyond a
            bound, a mu upper bound >= 1 of the first controller; empty when all are met.
        """
        from ..analysis import failing_times

        out = [f"t={t:g} s nominal {','.join(c)}" for t, c in failing_times(self.every)]
        tab = self.table()
        for _, r in tab.iterrows():
            if r["dispersed_pass_rate"] < 1.0:
                out.append(f"t={r['t']:g} s dispersed: {100 * (1 - r['dispersed_pass_rate']):.1f} % of "
                           f"{int(r['dispersed_samples'])} LFT samples miss a bound")
        first = next(iter(self.mu), None)
        if first is not None:
            for _, r in tab.iterrows():
                if not r[f"mu_upper_{first}"] < 1.0:
                    out.append(f"t={r['t']:g} s mu upper bound {r[f'mu_upper_{first}']:.3f} >= 1")
        return out


def check_requirements(mission: Mission, schedule: GainSchedule, reference: GainSchedule | None = None,
                       n: int = 1000, seed: int = 0, every: float = 2.5, mu_omega: int = 100, workers: int = 2,
                       progress: bool = True) -> RequirementsCheck:
    """Read the requirements of a robust design with the analysis tools.

    Parameters
    ----------
    mission : Mission
        The mission.
    schedule : vegasim.controller.GainSchedule
        The design.
    reference : vegasim.controller.GainSchedule, optional
        A second schedule for mu (the baseline, for Fig. 18).
    n : int
        LFT samples per point (:func:`vegasim.analysis.dispersed_margins`, ``via="lft"``).
    seed : int
        Their seed.
    every : float
        Spacing of the nominal checks between the points [s].
    mu_omega : int
        Frequencies of :func:`vegasim.analysis.mu_grid`.
    workers : int
        Processes (dispersed margins, mu sweeps).
    progress : bool
        tqdm bars.

    Returns
    -------
    RequirementsCheck
    """
    from tqdm.auto import tqdm

    from ..analysis import dispersed_margins, robust_stability, scheduled_margins

    ev = scheduled_margins(mission, schedule, every=every)
    disp = dispersed_margins(mission, schedule, n=n, seed=seed, workers=workers, progress=progress, via="lft")
    mu = {}
    scheds = [schedule] + ([reference] if reference is not None else [])
    bar = tqdm(total=len(scheds) * len(schedule.points), desc="mu at the design points", unit="point",
               disable=not progress)
    for sc in scheds:
        res = []
        for p in schedule.points:
            pt = sc.at(operating_point(mission, float(p.t)).v_ng)
            res.append(robust_stability(mission, float(p.t), pt, omega=mu_omega, controller=sc.name, workers=workers))
            bar.update()
        mu[sc.name] = res
    bar.close()
    return RequirementsCheck(ev, disp, mu)
