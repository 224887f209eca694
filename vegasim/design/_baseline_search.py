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

import numpy as np

from ..controller import BaselineRule, architecture, design_point
from ..controller._baseline import _targets
from ..mission import Mission

__all__ = ["CORNERS", "PHASE_CORNERS", "SEARCH_BOX", "SLACK", "rule_cost", "search_rule", "search_schedule"]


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
#: lag: higher frequency, longer delay, slower actuator; less lag: the opposite). The third is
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
        r = point_margins(mission, t, pt)
        rr = r.rigid
        terms["lf_gm"] = max(0.0, req["lf_gm_db_min"] + SLACK["lf_gm_db_min"] - rr.lf_gm_db) if math.isfinite(rr.lf_gm_db) else 0.0
        terms["dm"] = (max(0.0, req["dm_s_min"] + SLACK["dm_s_min"] - rr.dm_s) / 0.01) if math.isfinite(rr.dm_s) else 10.0
        terms["hf_gm"] = max(0.0, rr.hf_gm_db - (req["hf_gm_db_max"] + SLACK["hf_gm_db_max"])) if math.isfinite(rr.hf_gm_db) else 0.0
        terms["modes"] = sum(_mode_terms(r, req, SLACK, phase_modes))
        terms["stable"] = 0.0 if is_stable(mission, t, pt) else 5.0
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


def _mode_terms(reading, req: dict, slack: dict | None, phase_modes) -> list[float]:
    """Cost terms of each bending mode of a :class:`vegasim.analysis.LoopReading` (units of slack).

    A mode of ``phase_modes`` (1-based) must be phase-stabilised: its band peak above 0 dB (by
    1 dB with ``slack``) and its delay margin above the DMf bound (plus slack; 5 ms = one unit);
    without ``slack`` (a flag corner) a mode the reading classifies as gain-stabilised
    (``mode_phase_stabilised``: its peak below 0 dB) is judged as the margins judge it, against the
    GMf bound. Every other mode must be gain-stabilised below the GMf
    bound (minus slack)."""
    sg = slack["gmf_db_max"] if slack else 0.0
    sd = slack["dmf_s_min"] if slack else 0.0
    out = []
    for i, (pk, dmf, phase) in enumerate(zip(reading.mode_peak_db, reading.mode_dmf_s,
                                             reading.mode_phase_stabilised), start=1):
        if i in phase_modes and (slack or phase):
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


def search_rule(mission: Mission, t: float, start: BaselineRule | None = None, maxfev: int = 400
               ) -> tuple[BaselineRule, float]:
    """Search the :data:`SEARCH_BOX` parameters of the rule at one design time.

    Nelder-Mead in log parameters on :func:`rule_cost`, with the bandwidth preference.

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

    Returns
    -------
    rule : vegasim.controller.BaselineRule
        The best rule found.
    cost : float
        Its cost (bandwidth preference included).

    Notes
    -----
    A local search: the cost without the bandwidth preference being zero is a certificate
    (every slacked bound met, at the nominal and corner loops), a positive one is not a proof
    of infeasibility.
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
        if np.any(y < lo) or np.any(y > hi):
            return 1e3 + float(np.sum(np.maximum(lo - y, 0) + np.maximum(y - hi, 0)))
        return rule_cost(mission, t, make(y), w_target=w_target)

    simplex = np.vstack([y0, y0 + 0.25 * np.eye(len(names))])
    res = minimize(f, y0, method="Nelder-Mead",
                   options={"maxfev": maxfev, "xatol": 1e-3, "fatol": 1e-5, "initial_simplex": simplex})
    return make(res.x), float(res.fun)


def _search_job(args):
    folder, t, maxfev, start = args
    from ..mission import load_mission

    m = load_mission(folder)
    r, c = search_rule(m, t, start=start, maxfev=maxfev)
    w_target = _targets(m)["w_target"]
    return t, r, c, c - 0.1 * abs(math.log(r.w / w_target))


def search_schedule(mission: Mission, workers: int = 2, maxfev: int = 400, progress: bool = True
                    ) -> tuple[dict[float, BaselineRule], dict[float, float]]:
    """:func:`search_rule` at every design point, in two passes.

    First from the mission's targets, then, at each point still missing a slacked bound, from its
    neighbours' first-pass rules; the best of the (up to three) results is kept, judged on the
    cost without the bandwidth preference first. :func:`vegasim.controller.save_rules` stores
    them in the mission folder.

    Parameters
    ----------
    mission : Mission
        The mission (workers load it from its folder).
    workers : int
        Processes.
    maxfev : int
        Largest number of cost evaluations per search.
    progress : bool
        A tqdm bar.

    Returns
    -------
    rules : dict
        ``{t [s]: vegasim.controller.BaselineRule}``.
    costs : dict
        ``{t [s]: cost}`` (bandwidth preference included).
    """
    from tqdm.auto import tqdm

    times = [float(t) for t in mission.design_points]
    folder = str(mission.path)

    def run(jobs, desc):
        out = []
        bar = tqdm(total=len(jobs), desc=desc, unit="search", disable=not progress)
        if workers > 1 and len(jobs) > 1:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=int(workers)) as ex:
                for res in ex.map(_search_job, jobs):
                    out.append(res)
                    bar.update()
        else:
            for j in jobs:
                out.append(_search_job(j))
                bar.update()
        bar.close()
        return out

    best = {t: (r, c, v) for t, r, c, v in run([(folder, t, maxfev, None) for t in times], "baseline rule search")}
    first = {t: best[t][0] for t in times}
    jobs = [(folder, t, maxfev, first[n]) for i, t in enumerate(times) if best[t][2] > 1e-9
            for n in (times[i - 1] if i > 0 else None, times[i + 1] if i + 1 < len(times) else None) if n is not None]
    if jobs:
        for t, r, c, v in run(jobs, "baseline rule search from neighbours"):
            if (v, c) < (best[t][2], best[t][1]):
                best[t] = (r, c, v)
    return {t: best[t][0] for t in times}, {t: best[t][1] for t in times}

