"""The search of the baseline rule's parameters: what ``vega baseline --search`` runs.

The classical baseline of :mod:`vegasim.controller` (PD and drift gains by pole placement, the
bending filters H3 H4 and the lead-lag H1; the rules, the sign convention and the mission's filter
architecture are documented there) takes at each design point the parameters of a
:class:`vegasim.controller.BaselineRule`. They live in the mission folder, ``baseline_rule.csv``
(:data:`vegasim.controller.RULE_FILE`), one row per design time, written by
``vega baseline --search`` (:func:`search_schedule`, stored by
:func:`vegasim.controller.save_rules`) with the hash of the mission inputs it was derived from; a
stale or missing file is an error that says to run the search.

The search (:func:`search_rule`): per point, Nelder-Mead in the log of ``w, zeta`` and the filter
parameters (:data:`SEARCH_BOX`) on a margin-violation cost with slack (:func:`rule_cost`):
:data:`SLACK` (1 dB and 15 ms) on the Table 2 nominal bounds; every bending mode gain-stabilised
as the paper's architecture makes them, or phase-stabilised where the mission's architecture
says so (:func:`vegasim.controller.architecture`); the bending peaks checked at flag corners
(:data:`CORNERS`: bending frequencies at +-1 with the modal shapes and the actuator bandwidth at
+1; with a phase-stabilised mode also :data:`PHASE_CORNERS`) against the dispersed GMf and DMf
bounds; the attitude bandwidth pulled towards the mission's target ``[baseline] w_target``.
:func:`search_schedule` runs it at every design point in two passes.

What a result is: a local search. A zero cost (without the bandwidth preference) certifies that
every slacked bound is met at the nominal and the corner loops; a positive one is no proof of
infeasibility, and the corners are a few points of the flag box, not all of it. The margins
actually achieved are printed by ``vega margins`` and checked by the tests.
"""
from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np

from ..controller import BaselineRule, architecture, design_point
from ..controller._baseline import _targets
from ..analysis import EVERY
from ..mission import Mission
from ._progress import tick

__all__ = ["CORNERS", "PHASE_CORNERS", "SEARCH_BOX", "SLACK", "between_cost", "between_times", "refine_schedule",
           "rule_cost", "schedule_failures", "search_rule", "search_schedule"]


#: the parameters :func:`search_rule` moves, with their search box
SEARCH_BOX = {"w": (0.5, 5.0), "zeta": (0.3, 1.2), "notch_ratio": (0.8, 1.25), "notch_zn": (0.002, 0.5),
              "notch_zd": (0.1, 1.5), "lp_ratio": (0.2, 3.0), "lp_zeta": (0.15, 1.2), "h1_z": (0.02, 5.0),
              "h1_p": (0.02, 5.0)}


#: slack of the search on the Table 2 nominal bounds (1 dB, 15 ms, 5 ms on DMf)
SLACK = {"lf_gm_db_min": 1.0, "dm_s_min": 0.015, "hf_gm_db_max": -1.0, "gmf_db_max": -1.0, "dmf_s_min": 0.005}


#: flag corners at which the search checks the bending peaks against the dispersed GMf bound: the
#: bending frequencies at either end of their dispersion with every modal-shape flag and the
#: actuator bandwidth at +1 (the directions that raise a mode's loop gain, as the failing samples
#: of a dispersed run showed: docs/results.md)
CORNERS = tuple({"omega_q": s, "psi_pvp": 1.0, "dpsi_pvp": 1.0, "psi_ins": 1.0, "dpsi_ins": 1.0, "TVC": 1.0}
                for s in (-1.0, 1.0))


#: extra flag corners when a mode is phase-stabilised (:func:`rule_cost` ``phase_modes``): the phase
#: at a mode moves with its frequency, the delay and the actuator bandwidth, and its peak is lowest
#: with every modal-shape flag at -1; the first two corners turn the mode's phase either way (more
#: lag: higher frequency, longer delay, slower actuator; less lag: the opposite), and there the
#: mode's peak must stay above 0 dB (:func:`_mode_terms`). The third is
#: :data:`CORNERS` at the nominal frequencies with the longest delay: a gain-stabilised mode between
#: a low-pass tuned to the mode below and a notch can peak highest there, inside the frequency
#: dispersion, not at its ends (first seen on vega-c-like as a dispersed sample above the GMf
#: bound: docs/results.md)
PHASE_CORNERS = tuple({"omega_q": s, "tau": s, "TVC": -s, "psi_pvp": -1.0, "dpsi_pvp": -1.0, "psi_ins": -1.0,
                       "dpsi_ins": -1.0} for s in (-1.0, 1.0)) + (
    {"omega_q": 0.0, "tau": 1.0, "TVC": 1.0, "psi_pvp": 1.0, "dpsi_pvp": 1.0, "psi_ins": 1.0, "dpsi_ins": 1.0},)


def rule_cost(mission: Mission, t: float, rule: BaselineRule, corners=CORNERS,
              w_target: float | None = None, detail: bool = False, phase_modes=None,
              phase_corners=PHASE_CORNERS):
    """Margin-violation cost of a rule at ``t`` (0 when every slacked bound is met).

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    rule : vegasim.controller.BaselineRule
        The rule parameters at ``t``.
    corners : sequence of dict
        Flag corners ``{flag: value}`` checked against the dispersed bounds.
    w_target : float, optional
        The mission's attitude bandwidth target [rad/s]; None: no preference term.
    detail : bool
        Also return the terms.
    phase_modes : sequence of int, optional
        The 1-based modes that must be phase-stabilised; default the mission's architecture.
    phase_corners : sequence of dict
        Extra flag corners checked when a mode is phase-stabilised.

    Returns
    -------
    float or tuple
        The cost (dimensionless, in units of slack; 1e3, plus the preference, for a rule the
        model rejects), or
        ``(cost, {term: value})`` with ``detail``.

    Notes
    -----
    Terms (each in units of its bound's slack, so 1 = one slack missed): the Table 2 nominal
    margins with :data:`SLACK`; every bending mode gain-stabilised with its peak below the GMf bound
    minus slack (the paper's architecture: H3 notches mode 1, H4 attenuates the upper modes), except
    the ``phase_modes`` (default: the mission's, :func:`architecture`), which must be
    phase-stabilised with their delay margin above the DMf bound plus slack (:func:`_mode_terms`);
    the same checks at the ``corners`` of the flags (default :data:`CORNERS`, plus
    ``phase_corners`` when a mode is phase-stabilised) against the dispersed GMf and DMf bounds;
    closed-loop stability; plus ``0.1 |ln(w / w_target)|`` (a preference, never a requirement, for
    the mission's attitude bandwidth).

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Table 2 (the bounds), Sec. 2.4 (the filters' roles).
    """
    from ..analysis import is_stable, nominal_requirements, point_margins

    req = nominal_requirements(mission)
    dreq = nominal_requirements(mission, "dispersed")
    phase_modes = architecture(mission)["phase_modes"] if phase_modes is None else tuple(phase_modes)
    terms = {}
    try:
        pt = design_point(mission, t, rule)
        terms.update(_nominal_terms(mission, t, pt, req, phase_modes))
        terms["corners"] = 0.0
        for d in tuple(corners) + (tuple(phase_corners) if phase_modes else ()):
            rc = point_margins(mission, t, pt, d)
            terms["corners"] += sum(_mode_terms(rc, dreq, None, phase_modes))
            terms["corners"] += 0.0 if is_stable(mission, t, pt, d) else 5.0
    except ValueError:
        terms = {"invalid": 1e3}
    if w_target is not None:
        terms["w_target"] = 0.1 * abs(math.log(rule.w / w_target))
    c = float(sum(terms.values()))
    return (c, terms) if detail else c


def _nominal_terms(mission: Mission, t: float, pt, req: dict, phase_modes, slack: dict = SLACK) -> dict:
    """The nominal terms of :func:`rule_cost` for the control law ``pt`` at ``t`` (units of slack):
    ``lf_gm, dm, hf_gm`` against the Table 2 nominal bounds with ``slack``, ``modes``
    (:func:`_mode_terms`) and ``stable`` (5 for an unstable closed loop)."""
    from ..analysis import is_stable, point_margins

    r = point_margins(mission, t, pt)
    rr = r.rigid
    return {
        "lf_gm": max(0.0, req["lf_gm_db_min"] + slack["lf_gm_db_min"] - rr.lf_gm_db) if math.isfinite(rr.lf_gm_db) else 0.0,
        "dm": (max(0.0, req["dm_s_min"] + slack["dm_s_min"] - rr.dm_s) / 0.01) if math.isfinite(rr.dm_s) else 10.0,
        "hf_gm": max(0.0, rr.hf_gm_db - (req["hf_gm_db_max"] + slack["hf_gm_db_max"])) if math.isfinite(rr.hf_gm_db) else 0.0,
        "modes": sum(_mode_terms(r, req, slack, phase_modes)),
        "stable": 0.0 if is_stable(mission, t, pt) else 5.0,
    }


def between_times(mission: Mission, a: float, b: float, every: float = EVERY) -> list[float]:
    """The check times of the scheduled law strictly between two design points.

    Parameters
    ----------
    mission : Mission
        The mission (its check grid, :func:`vegasim.analysis.schedule_times`).
    a, b : float
        The two design times [s], either order.
    every : float
        Spacing of the grid [s].

    Returns
    -------
    list of float
        The grid times strictly between ``a`` and ``b`` [s].
    """
    from ..analysis import schedule_times

    lo, hi = min(a, b), max(a, b)
    return [float(t) for t in schedule_times(mission, every) if lo + 1e-9 < t < hi - 1e-9]


def between_cost(mission: Mission, t: float, rule: BaselineRule, neighbours: dict, every: float = EVERY,
                 phase_modes=None, detail: bool = False):
    """Margin-violation cost of the scheduled law between a design point and its neighbours.

    The nominal terms of :func:`rule_cost` (Table 2 nominal bounds with :data:`SLACK`, the bending
    modes, stability) of the law the simulator flies, ``GainSchedule.at(v_ng)`` of the two points,
    at every :func:`between_times` of each interval, summed.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        The design time of ``rule`` [s].
    rule : vegasim.controller.BaselineRule
        Its rule.
    neighbours : dict
        ``{design time [s]: BaselineRule}``, held fixed.
    every : float
        Spacing of the checks [s].
    phase_modes : sequence of int, optional
        Phase-stabilised modes (default the mission's architecture).
    detail : bool
        Also return the terms.

    Returns
    -------
    float or (float, dict)
        The cost (0 when every slacked bound is met between the points), with ``detail`` also
        ``{check time: term}``.
    """
    from ..analysis import nominal_requirements
    from ..controller import GainSchedule
    from ..plant import operating_point

    req = nominal_requirements(mission)
    phase_modes = architecture(mission)["phase_modes"] if phase_modes is None else tuple(phase_modes)
    terms: dict = {}
    try:
        me = design_point(mission, t, rule)
        for tn, rn in sorted(neighbours.items()):
            other = design_point(mission, tn, rn)
            sched = GainSchedule("interval", tuple(sorted((me, other), key=lambda p: p.v_ng)))
            for tm in between_times(mission, t, tn, every):
                pt = sched.at(operating_point(mission, tm).v_ng)
                terms[f"{tm:g}"] = float(sum(_nominal_terms(mission, tm, pt, req, phase_modes).values()))
    except ValueError:
        terms = {"invalid": 1e3}
    c = float(sum(terms.values()))
    return (c, terms) if detail else c


def _mode_terms(reading, req: dict, slack: dict | None, phase_modes) -> list[float]:
    """Cost terms of each bending mode of a :class:`vegasim.analysis.LoopReading` (units of slack).

    A mode of ``phase_modes`` (1-based) must be phase-stabilised: its band peak above 0 dB (by
    1 dB with ``slack``) and its delay margin above the DMf bound (plus slack; 5 ms = one unit),
    at a flag corner too (without ``slack``). There the margins would read a peak below 0 dB as a
    gain-stabilised mode, against the GMf bound; but the peak moves continuously with the flags
    from its nominal value above 0 dB, so a corner below 0 dB means dispersed samples between the
    two whose peak lies between the GMf bound and 0 dB, which fail it (seen on vega-c-like at 90 s:
    docs/results.md). Every other mode must be gain-stabilised below the GMf bound (minus slack)."""
    sg = slack["gmf_db_max"] if slack else 0.0
    sd = slack["dmf_s_min"] if slack else 0.0
    out = []
    for i, (pk, dmf) in enumerate(zip(reading.mode_peak_db, reading.mode_dmf_s), start=1):
        if i in phase_modes:
            lack = max(0.0, req["dmf_s_min"] + sd - dmf) if math.isfinite(dmf) else 0.0
            out.append(max(0.0, (1.0 if slack else 0.0) - pk) + lack / 0.005)
        else:
            out.append(max(0.0, pk - (req["gmf_db_max"] + sg)))
    return out


def _start_rule(mission: Mission, t: float) -> BaselineRule:
    """The search's start: the mission's targets and filter architecture (:func:`architecture`),
    generic filters (a low-pass referred to a phase-stabilised mode starts above it, at 1.2 times
    its frequency, well damped), and for H1 a mild phase lead a decade below the attitude
    bandwidth, where the low-frequency gain margin is read."""
    g = _targets(mission)
    arch = architecture(mission)
    lp = {"lp_ratio": 1.2, "lp_zeta": 0.7} if arch["lp_mode"] in arch["phase_modes"] else {}
    return BaselineRule(w=g["w_target"], zeta=g["zeta_target"], w_drift=g["w_drift"], zeta_drift=g["zeta_drift"],
                        notch_mode=arch["notch_mode"], lp_mode=arch["lp_mode"], h1_z=0.15, h1_p=0.25, **lp)


def search_rule(mission: Mission, t: float, start: BaselineRule | None = None, maxfev: int = 400,
                neighbours: dict | None = None, every: float = EVERY) -> tuple[BaselineRule, float]:
    """Search the :data:`SEARCH_BOX` parameters of the rule at one design time.

    Nelder-Mead in log parameters on :func:`rule_cost`, with the bandwidth preference; with
    ``neighbours`` the cost also holds the scheduled law between ``t`` and each neighbour
    (:func:`between_cost`): the joint pass of :func:`search_schedule`.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    start : vegasim.controller.BaselineRule, optional
        Starting rule; default the mission's targets with generic filters.
    maxfev : int
        Largest number of cost evaluations.
    neighbours : dict, optional
        ``{design time [s]: BaselineRule}`` of the neighbouring points, held fixed.
    every : float
        Spacing [s] of the checks between the points (:func:`between_times`).

    Returns
    -------
    rule : vegasim.controller.BaselineRule
        The best rule found.
    cost : float
        Its cost (bandwidth preference and, with ``neighbours``, the between terms included).

    Notes
    -----
    A local search: the cost without the bandwidth preference being zero is a certificate
    (every slacked bound met, at the nominal and corner loops, and between the points with
    ``neighbours``), a positive one is not a proof of infeasibility.
    """
    from scipy.optimize import minimize

    start = _start_rule(mission, t) if start is None else start
    w_target = _targets(mission)["w_target"]
    names = tuple(SEARCH_BOX)
    lo = np.log([SEARCH_BOX[n][0] for n in names])
    hi = np.log([SEARCH_BOX[n][1] for n in names])
    y0 = np.clip(np.log([getattr(start, n) for n in names]), lo, hi)

    def make(y):
        return dataclasses.replace(start, **dict(zip(names, (float(v) for v in np.exp(y)))))

    def f(y):
        tick()  # one cost evaluation, for the progress bar of search_schedule
        if np.any(y < lo) or np.any(y > hi):
            return 1e3 + float(np.sum(np.maximum(lo - y, 0) + np.maximum(y - hi, 0)))
        r = make(y)
        c = rule_cost(mission, t, r, w_target=w_target)
        if neighbours and c < 1e3:
            c += between_cost(mission, t, r, neighbours, every)
        return c

    simplex = np.vstack([y0, y0 + (0.25 if not neighbours else 0.1) * np.eye(len(names))])
    res = minimize(f, y0, method="Nelder-Mead",
                   options={"maxfev": maxfev, "xatol": 1e-3, "fatol": 1e-5, "initial_simplex": simplex})
    return make(res.x), float(res.fun)


def _search_job(args):
    folder, t, maxfev, start, neighbours, every = (tuple(args) + (None, EVERY))[:6]
    from ..mission import load_mission

    m = load_mission(folder)
    r, c = search_rule(m, t, start=start, maxfev=maxfev, neighbours=neighbours, every=every)
    w_target = _targets(m)["w_target"]
    return t, r, c, c - 0.1 * abs(math.log(r.w / w_target))


#: the modules whose code decides a search's result (a saved step made by other code is not reused)
_SEARCH_CODE = ("design/_baseline_search", "controller/_baseline", "analysis/_loops", "plant/_linearise",
                "plant/_model", "plant/_operating_point", "plant/_trajectory", "plant/_actuation")


def _search_base(mission: Mission, maxfev: int) -> str:
    """What every saved step of a search depends on: the rule's inputs (the fields and tables of
    :data:`vegasim.controller.RULE_INPUTS`, by content), ``maxfev`` and the code of the search."""
    import pathlib

    from .._io import source_digest
    from ..controller import RULE_INPUTS
    from ..mission import fingerprint
    from ._progress import digest

    root = pathlib.Path(__file__).resolve().parent.parent
    code = {m: source_digest(root / f"{m}.py") for m in _SEARCH_CODE}
    return digest(fingerprint(mission.path, RULE_INPUTS), int(maxfev), code)


def _job_key(base: str, job) -> str:
    """The saved-step key of one search job: its time, start, neighbours and check spacing."""
    from ._progress import digest

    _, t, _, start, neighbours, every = (tuple(job) + (None, EVERY))[:6]
    nb = None if not neighbours else {f"{k:g}": dataclasses.asdict(v) for k, v in sorted(neighbours.items())}
    return digest(base, t, None if start is None else dataclasses.asdict(start), nb,
                  None if not neighbours else float(every))


def _run_jobs(jobs, desc, workers, progress, base, saved, maxfev):
    """Run search jobs (:func:`_search_job`) in ``workers`` processes, a tqdm bar counting the cost
    evaluations; each finished job saved at once in ``saved`` (a :class:`~._progress.Checkpoint`)
    and taken from it on a re-run. Returns the jobs' results in their order."""
    from tqdm.auto import tqdm

    from ._progress import counting, init_counter, watch

    out = {}
    todo = []
    for j in jobs:
        rec = saved.get(_job_key(base, j))
        if rec is not None:
            out[_job_key(base, j)] = (rec["t"], BaselineRule(**rec["rule"]), rec["cost"], rec["v"])
        else:
            todo.append(j)
    bar = tqdm(total=len(jobs) * maxfev, initial=(len(jobs) - len(todo)) * maxfev, desc=desc, unit="eval",
               disable=not progress, file=sys.stderr)

    def keep(j, res):
        t, r, c, v = res
        out[_job_key(base, j)] = res
        saved.save(_job_key(base, j), {"t": t, "rule": dataclasses.asdict(r), "cost": c, "v": v})

    with counting() as counter:
        offset = bar.n
        if workers > 1 and len(todo) > 1:
            from synthesis._parallel import process_pool

            with process_pool(min(int(workers), len(todo)), initializer=init_counter, initargs=(counter,)) as ex:
                futs = {ex.submit(_search_job, j): j for j in todo}
                for f in watch(futs, bar, counter, offset):
                    keep(futs[f], f.result())
        else:
            from ._progress import bar_thread

            with bar_thread(bar, counter, offset=offset):  # the bar moves inside a search too
                for j in todo:
                    keep(j, _search_job(j))
    bar.n = bar.total
    bar.close()
    return [out[_job_key(base, j)] for j in jobs]


def search_schedule(mission: Mission, workers: int = 2, maxfev: int = 400, progress: bool = True,
                    every: float = EVERY, sweeps: int = 3, start: dict | None = None, checkpoint=None
                    ) -> tuple[dict[float, BaselineRule], dict[float, float]]:
    """:func:`search_rule` at every design point, then the joint pass between the points.

    First from the mission's targets, then, at each point still missing a slacked bound, from its
    neighbours' first-pass rules; the best of the (up to three) results is kept, judged on the
    cost without the bandwidth preference first. Then :func:`refine_schedule`: the scheduled law
    between the points. :func:`vegasim.controller.save_rules` stores the rules in the mission
    folder.

    Parameters
    ----------
    mission : Mission
        The mission (workers load it from its folder).
    workers : int
        Processes (the rules do not depend on it).
    maxfev : int
        Largest number of cost evaluations per search.
    progress : bool
        A tqdm bar per pass counting the cost evaluations (``maxfev`` per search at most),
        updated while the searches run in the workers.
    every : float
        Spacing [s] of the checks of the scheduled law between the points (0: no joint pass).
    sweeps : int
        Largest number of sweeps of the joint pass.
    start : dict, optional
        ``{t [s]: BaselineRule}`` (e.g. :func:`vegasim.controller.load_rules`): skip the first two
        passes and refine these rules.
    checkpoint : path-like, optional
        A JSONL file where each finished search is saved at once, keyed on the rule's inputs,
        the start, the neighbours, ``maxfev`` and the search's code: the same call after a
        Ctrl-C or a crash takes the finished searches from it (the result is the same as an
        uninterrupted search's).

    Returns
    -------
    rules : dict
        ``{t [s]: vegasim.controller.BaselineRule}``.
    costs : dict
        ``{t [s]: cost}`` (:func:`rule_cost` without the bandwidth preference and the between terms).
    """
    from ._progress import Checkpoint

    times = [float(t) for t in mission.design_points]
    folder = str(mission.path)
    base = _search_base(mission, maxfev)
    saved = Checkpoint(checkpoint)
    if start is None:
        best = {t: (r, c, v) for t, r, c, v in _run_jobs([(folder, t, maxfev, None) for t in times],
                                                          "baseline rule search", workers, progress,
                                                          base, saved, maxfev)}
        first = {t: best[t][0] for t in times}
        jobs = [(folder, t, maxfev, first[n]) for i, t in enumerate(times) if best[t][2] > 1e-9
                for n in (times[i - 1] if i > 0 else None, times[i + 1] if i + 1 < len(times) else None)
                if n is not None]
        if jobs:
            for t, r, c, v in _run_jobs(jobs, "baseline rule search from neighbours", workers, progress,
                                        base, saved, maxfev):
                if (v, c) < (best[t][2], best[t][1]):
                    best[t] = (r, c, v)
        rules = {t: best[t][0] for t in times}
    else:
        rules = {t: start[t] for t in times}
    if every:
        rules = refine_schedule(mission, rules, workers=workers, maxfev=maxfev, progress=progress, every=every,
                                sweeps=sweeps, checkpoint=checkpoint)
    return rules, {t: rule_cost(mission, t, r) for t, r in rules.items()}


def schedule_failures(mission: Mission, rules: dict, every: float = EVERY) -> list[tuple[float, list[str]]]:
    """Where the scheduled law of a rule set misses a nominal Table 2 bound.

    Parameters
    ----------
    mission : Mission
        The mission.
    rules : dict
        ``{design time [s]: BaselineRule}``.
    every : float
        Spacing of the checks [s] (:func:`vegasim.analysis.schedule_times`).

    Returns
    -------
    list of (float, list of str)
        ``(t [s], [checks])`` of every failing time (:func:`vegasim.analysis.failing_times`).
    """
    from ..analysis import failing_times, scheduled_margins
    from ..controller import GainSchedule

    pts = tuple(design_point(mission, t, r) for t, r in sorted(rules.items()))
    return failing_times(scheduled_margins(mission, GainSchedule("rules", pts), every))


def refine_schedule(mission: Mission, rules: dict, workers: int = 2, maxfev: int = 400, progress: bool = True,
                    every: float = EVERY, sweeps: int = 3, checkpoint=None) -> dict[float, BaselineRule]:
    """The joint pass: make the scheduled law meet the nominal Table 2 bounds between the points.

    Each sweep reads the law every ``every`` seconds (:func:`schedule_failures`); the design points
    at the ends of a failing interval are searched again (:func:`search_rule` with ``neighbours``:
    their own :func:`rule_cost` plus :func:`between_cost` of both adjacent intervals, the
    neighbours held fixed), first the points of even index, then those of odd index (each search
    sees the other colour's latest rules, and the searches of one colour are independent, so they
    run in parallel: red-black Gauss-Seidel). A new rule replaces the old one only where it lowers
    that point's joint cost. Stops when nothing fails between the points, or after ``sweeps``.

    Parameters
    ----------
    mission : Mission
        The mission.
    rules : dict
        ``{design time [s]: BaselineRule}``, the start.
    workers : int
        Processes (the searches of one colour).
    maxfev : int
        Largest number of cost evaluations per search.
    progress : bool
        tqdm bars.
    every : float
        Spacing of the checks [s].
    sweeps : int
        Largest number of sweeps.
    checkpoint : path-like, optional
        The saved searches (as :func:`search_schedule`'s).

    Returns
    -------
    dict
        ``{design time [s]: BaselineRule}``.
    """
    from ._progress import Checkpoint

    times = sorted(float(t) for t in rules)
    rules = dict(rules)
    folder = str(mission.path)
    base = _search_base(mission, maxfev)
    saved = Checkpoint(checkpoint)
    for _ in range(int(sweeps)):
        fails = [t for t, _ in schedule_failures(mission, rules, every)
                 if not any(abs(t - p) < 1e-9 for p in times)]
        if not fails:
            break
        bad = {k for tf in fails for k in range(len(times) - 1) if times[k] < tf < times[k + 1]}
        ends = sorted({k for b in bad for k in (b, b + 1)})
        for colour in (0, 1):
            idx = [i for i in ends if i % 2 == colour]
            if not idx:
                continue
            nbrs = {i: {times[j]: rules[times[j]] for j in (i - 1, i + 1) if 0 <= j < len(times)} for i in idx}
            jobs = [(folder, times[i], maxfev, rules[times[i]], nbrs[i], every) for i in idx]
            for t, r, c, _ in _run_jobs(jobs, "baseline rule: joint pass", workers, progress, base, saved, maxfev):
                i = times.index(t)
                old = rule_cost(mission, t, rules[t], w_target=_targets(mission)["w_target"]) + \
                    between_cost(mission, t, rules[t], nbrs[i], every)
                if c < old:
                    rules[t] = r
    return rules
