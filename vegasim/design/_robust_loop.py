"""The robust design's method (paper Sec. 4.2.2): the worst-case loop of one design point, as
MATLAB's robust tuning does.

Design over the nominal plant and a seeded sample of the 13 flags (:class:`RobustProblem`); search
the worst cases of the result (:func:`vegasim.analysis.worst_case_search`: the box's corners, the
mu lower bound's perturbation at every frequency, an LFT Monte Carlo of the margins); add the worst
violating cases to the models and re-tune from the current gains, until no requirement is violated
or a stated limit (iterations, time) is reached (:func:`worst_case_loop`, generic, and
:func:`robust_point`). The last search is the check of the point: the dispersed margins of every
case it read, the mu upper bound, the nominal margins.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from ._robust import RobustProblem, RobustSettings

__all__ = ["worst_case_loop", "RobustIteration", "RobustPoint", "robust_point"]


def worst_case_loop(design: Callable, search: Callable, models: list, max_iter: int, add: int = 3,
                    budget: float = math.inf, log: Callable[[str], None] | None = None):
    """The generic worst-case loop, as MATLAB's robust tuning.

    Design, search the worst cases, add up to ``add`` new ones and design again, until the search
    finds nothing, ``max_iter`` iterations after the first design, ``budget`` seconds (checked
    before each new design), or no new case remains.

    Parameters
    ----------
    design : callable
        ``design(models, iteration) -> controller``.
    search : callable
        ``search(controller) -> [(violation, case), ...]``: the cases violating a requirement,
        worst first (empty when none).
    models : list
        The first design's models.
    max_iter : int
        Largest number of iterations after the first design.
    add : int
        Largest number of cases added per iteration.
    budget : float
        Wall-clock seconds.
    log : callable, optional
        Called with one line per iteration.

    Returns
    -------
    controller
        The last design.
    models : list
        Its models.
    history : list of (controller, found)
        One per design.
    status : str
        ``"met"``, ``"iterations"``, ``"time budget"`` or ``"stalled"`` (every violating case is
        already a model: the goals cannot be met with these weights).
    """
    t0 = time.monotonic()
    say = log or (lambda _s: None)
    models = list(models)
    history = []
    it = 0
    while True:
        K = design(models, it)
        found = search(K)
        history.append((K, found))
        if not found:
            return K, models, history, "met"
        if it >= max_iter:
            return K, models, history, "iterations"
        if time.monotonic() - t0 > budget:
            return K, models, history, "time budget"
        new = []
        for v, case in found:
            if any(_same_case(case, c) for c in models + new):
                continue
            new.append(case)
            if len(new) >= add:
                break
        if not new:  # every violating case is already a model: the goals cannot be met with these weights
            return K, models, history, "stalled"
        say(f"iteration {it + 1}: {len(found)} violating case(s), worst {found[0][0]:.3g}; adding {len(new)}")
        models += new
        it += 1


def _same_case(a: dict, b: dict, tol: float = 1e-6) -> bool:
    keys = set(a) | set(b)
    return all(abs(float(a.get(k, 0.0)) - float(b.get(k, 0.0))) <= tol for k in keys)


@dataclass(frozen=True)
class RobustIteration:
    """One design of the worst-case loop.

    Attributes
    ----------
    K : numpy.ndarray
        ``[Kp, Kd, Kz, Kzd]``.
    gamma : float
        Exact worst norm over the models.
    models : int
        Number of models.
    seconds : float
        Wall clock of the tuning.
    search : dict
        What the search found (:meth:`vegasim.analysis.WorstCaseSearch.summary`).
    nominal_failures : list of str
        Nominal Table 2 checks missed at the point and between (:meth:`RobustProblem.nominal_failures`).
    added : list of dict
        The cases added for the next design (``violation``, ``source`` and the flags).
    """

    K: np.ndarray
    gamma: float
    models: int
    seconds: float
    search: dict
    nominal_failures: list
    added: list


@dataclass(frozen=True)
class RobustPoint:
    """The robust design of one point (:func:`robust_point`).

    Attributes
    ----------
    t : float
    K : ndarray
        ``[Kp, Kd, Kz, Kzd]``.
    gamma : float
        Exact worst norm over the models of the last tuning.
    status : str
        ``"met"`` (the last search found no violation), ``"kept"`` (the point is held at its start
        gains: they meet every requirement and the point has no load goal,
        :attr:`RobustSettings.keep_met_start`), ``"iterations"``, ``"time budget"``, ``"stalled"``.
    note : str
        Why the returned gains are not the last design's (empty when they are): the start kept, or
        the start or an earlier design chosen because it violates the requirements less.
    models : list of dict
        The models of the last tuning (the nominal first).
    iterations : list of RobustIteration
    search : vegasim.analysis.WorstCaseSearch or None
        The last search (the check of the requirements).
    seconds : float
        Wall clock of the point.
    """

    t: float
    K: np.ndarray
    gamma: float
    status: str
    models: list
    iterations: list
    search: object = field(default=None, repr=False, compare=False)
    seconds: float = 0.0
    note: str = ""

    def worst_cases(self) -> pd.DataFrame:
        """The worst cases added at each iteration.

        Returns
        -------
        pandas.DataFrame
            ``t, iteration, violation, source`` and the flags (empty when none was added).
        """
        rows = []
        for k, it in enumerate(self.iterations):
            for c in it.added:
                rows.append({"t": self.t, "iteration": k + 1, **c})
        return pd.DataFrame(rows)


def robust_point(problem: RobustProblem, settings: RobustSettings = RobustSettings(), K0=None,
                 log: Callable[[str], None] | None = None, models: Sequence[dict] | None = None) -> RobustPoint:
    """The worst-case loop of one point (module docstring).

    Without a load goal, the start gains ``K0`` are searched first, and kept if they meet every
    requirement (no violating case, no nominal failure; :attr:`RobustSettings.keep_met_start`). Otherwise the first design over the nominal plant and
    ``settings.samples`` seeded dispersed models from ``K0`` and random starts, then re-tunes from
    the current gains with the worst cases added (:func:`worst_case_loop`,
    :func:`vegasim.analysis.worst_case_search`). A loop that ends without meeting the requirements
    returns the least violating of the start and its designs (:func:`_least_violating`): the
    robust design never hands back a law that violates the dispersed requirements more than the
    one it started from.

    Parameters
    ----------
    problem : RobustProblem
        The point's problem.
    settings : RobustSettings
        The method.
    K0 : array_like, optional
        Start gains (default the point's, the baseline's).
    log : callable, optional
        Called with one line per iteration.
    models : sequence of dict, optional
        The first design's models, the nominal first (e.g. an earlier loop's); default the
        nominal and ``settings.samples`` samples (seed ``settings.seed + 1``).

    Returns
    -------
    RobustPoint
    """
    from ..analysis import sample_flags, worst_case_search

    t0 = time.monotonic()
    s = settings
    t = problem.t
    K0 = problem.point.gains if K0 is None else np.asarray(K0, float)
    # the design's samples come from another stream than the search's Monte Carlo (seed + 1)
    first_starts = s.starts if models is None else 1  # a continuation starts from its gains alone
    if models is None:
        models = [{}] + (sample_flags(t, s.samples, seed=s.seed + 1) if s.samples else [])
    models = [dict(d) for d in models]
    iters: list = []
    state = {"K": K0, "search": None}

    def design(models, it):
        ti = time.monotonic()
        tp = problem.tune(models, state["K"], starts=first_starts if it == 0 else 1, seed=s.seed, max_iter=s.sqp_iter)
        state["K"] = tp.K
        state["gamma"] = tp.gamma
        state["tune_s"] = time.monotonic() - ti
        return tp.K

    def searched(K):
        pt = problem.with_gains(K)
        ws = worst_case_search(problem.mission, t, pt, corners=s.corners, mu=bool(s.mu_omega), n_mc=s.n_mc,
                               seed=s.seed, mu_omega=s.mu_omega, modes=problem.modes)
        return ws, problem.nominal_failures(pt)

    start = None  # the start's (search, nominal failures), searched only where a rule reads it
    if s.keep_met_start and problem.load is None:
        start = searched(K0)
        if not len(start[0].worst_per_margin()) and not start[1]:
            it0 = RobustIteration(np.asarray(K0, float).copy(), math.nan, len(models), 0.0, start[0].summary(), [], [])
            return RobustPoint(float(t), np.asarray(K0, float), math.nan, "kept", models, [it0], start[0],
                               time.monotonic() - t0, "the start gains meet every requirement (no load goal)")
    searches: list = []

    def search(K):
        ws, nf = searched(K)
        state["search"] = ws
        searches.append((ws, nf))
        bad = ws.worst_per_margin()
        found = [(float(r["violation"]), _flags_of(r)) for _, r in bad.iterrows()]
        # a nominal failure (at the point or between) has no case to add: the goals already hold it
        iters.append(RobustIteration(np.asarray(K, float).copy(), float(state["gamma"]), len(state["models"]),
                                     float(state["tune_s"]), ws.summary(), nf,
                                     [{"violation": v, "source": str(r["source"]), **c}
                                      for (v, c), (_, r) in zip(found, bad.iterrows())]))
        return found

    state["models"] = models

    def design_counted(models, it):
        state["models"] = models
        return design(models, it)

    K, models, hist, status = worst_case_loop(design_counted, search, models, s.max_iter, s.add, s.time_budget, log)
    # the added cases of each iteration: those the next design used
    iters = [dataclasses.replace(it, added=[a for a in it.added if any(_same_case(_strip(a), m) for m in models)])
             for it in iters]
    gamma, ws, note = float(state["gamma"]), state["search"], ""
    if status != "met":
        start = start or searched(K0)
        ranks = [_rank(*c) for c in [start] + searches]
        k = _least_violating(ranks)
        if k != len(searches):  # not the last design
            what = "the start gains" if k == 0 else f"design {k}"
            note = (f"{status}: {what} kept, the least violating (worst {ranks[k][1]:.3g} against the last design's "
                    f"{ranks[-1][1]:.3g})")
            K, ws = (K0, start[0]) if k == 0 else (iters[k - 1].K, searches[k - 1][0])
            gamma = math.nan if k == 0 else iters[k - 1].gamma
    return RobustPoint(float(t), np.asarray(K, float), gamma, status, models, iters, ws, time.monotonic() - t0,
                       note)


def _rank(ws, nominal_failures) -> tuple:
    """The rank of a searched law: (nominal checks missed, largest violation of the search)."""
    return (len(nominal_failures), float(ws.worst["violation"]) if len(ws.cases) else -math.inf)


def _least_violating(ranks: Sequence[tuple]) -> int:
    """The index of the least violating of :func:`_rank` ranks: fewest nominal checks missed, then
    the smallest largest violation; a tie within 1e-9 goes to the later one (the loop's own result
    first)."""
    best = len(ranks) - 1
    for i in range(len(ranks) - 2, -1, -1):
        a, b = ranks[i], ranks[best]
        if a[0] < b[0] or (a[0] == b[0] and a[1] < b[1] - 1e-9):
            best = i
    return best


def _flags_of(row) -> dict:
    from ..analysis._dispersed import ALL_FLAGS

    return {f: float(row[f]) for f in ALL_FLAGS if abs(float(row[f])) > 0}


def _strip(case: dict) -> dict:
    return {k: v for k, v in case.items() if k not in ("violation", "source")}
