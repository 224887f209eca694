"""Structured H-infinity synthesis: static gains, fixed-order and tunable-block controllers, hard
constraints, multi-start, certified against the exact norm.

Problem: given generalised plants ``P_1..P_m`` (``control.StateSpace``, last ``nmeas`` outputs
are measurements ``y``, last ``ncon`` inputs are controls ``u``), find the free parameters of a
controller ``u = K(s) y`` minimising ``max_p ||Fl(P_p, K)||_inf`` subject to the hard goals
``||Fl(H_j, K)||_inf <= 1`` (constraint plants ``H_j`` sharing ``y`` and ``u``) and closed-loop
stability. The controller is a static gain (entries possibly fixed, bounded), a state-space
controller of fixed order (``order=k``), or any combination of tunable blocks
(:mod:`synthesis.tunable`: gains, PIDs, second-order filters, series/parallel/block diagonal).

Method:

* every controller is the static gain ``Kbig(x) = [[Dk, Ck], [Bk, Ak]]`` of the plant augmented
  by the controller states (:func:`synthesis._hinfeval.augment`), a function of the scaled free
  parameters ``x`` with its Jacobian (CasADi, :func:`synthesis.tunable.compile_controller`);
* the pieces of a minimax are the *local peaks* of ``log sigma_max(T_p(j w; x))``: the local
  maxima of the response sampled on a frequency grid (plus the damped frequencies of the lightly
  damped closed-loop poles), each refined to the continuous peak next to it, with the gradient
  ``Re(u^H dT v) / sigma`` at the peak frequency (:class:`synthesis._hinfeval.Evaluator`; every
  response from the closed loop's own realisation, in modal form when it is well conditioned, so
  that open-loop poles on the imaginary axis or at the origin never enter a computation). The
  problem ``min_x max peaks(P_p)`` s.t. ``peaks(H_j) <= 1`` and every loop stable is solved by
  SQP (:func:`synthesis._minimax.minimax_sqp`: a QP over the pieces near the maximum, damped
  BFGS of the Lagrangian, exact-penalty line search with a second-order correction);
* only stable loops are evaluated: at an unstable trial point the line search steps back, so
  every iterate is stable; the QP carries the linearised spectral abscissa ``<= -eps``; a
  backtracking trial point whose sampled (unrefined) maxima already put its merit above the
  acceptance level is rejected without refining its peaks or computing gradients (the refined
  peaks are never below the samples, so the decision is the same);
* the boundary re-run: a start whose SQP came closer to the imaginary axis than the plant's own
  time scale allows (a closed loop evaluated at a spectral abscissa above ``-boundary_margin``,
  :func:`default_boundary_margin`: ``1e-4`` of the largest open-loop pole magnitude, at most
  10 % of the smallest), or whose steps were limited by the linearised stability constraint, is
  solved again from the same stabilised point with the SQP's margin raised to
  ``boundary_margin``, and the better certified result kept; a second pass after all starts,
  skipped when two certified starts already agree on the best value within ``tol`` (an optimum
  found from two starts: the VEGA design points, whose five starts all reach the same gains,
  take no re-run). With the margin ``1e-6`` alone the
  iterates of COMPleib ROC2, ROC10, HE3 crawled along the stability boundary at abscissae
  ``-1e-5..-1e-3`` (hundreds of iterations) or stopped on it (ROC2: 77.6, certified optimum
  13.27), and a step cut by the constraint sent HF2D15 to a poorer minimum (+1.1 %); the
  relative margin alone fixes those but loses the flexible structures whose optimum keeps
  lightly damped modes near the axis (EB5 2.06 -> 6.08, JE3 5.81 -> 61.6): the better of the
  two keeps both. No re-run when ``boundary_margin < 10 stability_margin`` (plants with poles
  near the origin: the relative margin would be the plain one);
* random starts (each start's random numbers from its own child of ``seed``, so the result does
  not depend on ``workers``), in scaled variables; unstable starts go through a stabilising
  phase (smoothed spectral abscissa minimised by L-BFGS-B, then the exact abscissa by a
  nonsmooth BFGS, then random perturbations) until ``alpha < -eps``;
* the scale of each gain entry (``K_scale=None``) comes from the plant: after balancing,
  ``rho / (|B2_j| |C2_i|)`` with ``rho`` the spectral radius of ``A``, the gain that moves the
  closed-loop poles by their own size;
* certification: per start the exact norm of every closed loop (SLICOT AB13DD, re-evaluated at
  its frequency, against the refined peaks); the exact peaks not resolved by the grid are added
  (with a cluster of neighbours, :data:`_CLUSTER`) and the SQP continues from the current point
  and BFGS matrix, until the gridded value is within ``tol`` of the exact one. The best start is
  checked again by :func:`synthesis.norms.hinf_norm` (three methods); a start it corrects
  upwards loses its certification and the next is checked. A start is *certified* when
  ``gamma (1 - tol) <= gamma_grid <= gamma (1 + 1e-6)`` (a gridded value above the exact norm
  means one of them is wrong: never certified) and every hard goal holds exactly
  (``<= 1 + tol``).

``gamma_grid`` is a *lower bound* (the refined peaks of the final grid); ``gamma`` is always the *exact* norm of
the returned controller's closed loop (worst over the plants). The optimum is local: multi-start
reduces, but does not remove, the risk of a poor local minimum.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import control
import numpy as np
import threadpoolctl
from scipy.optimize import minimize

from ._freq import pole_frequency_range, sigma_max_of, ss_matrices
from ._hinfeval import (Evaluator, Partition, augment, closed_loop_matrices, partition, smoothed_abscissa,
                        abscissa_grad, worst_abscissa)
from ._minimax import Point, SQPState, minimax_sqp
from .norms import hinf_norm
from .tunable import Block, Gain, StateSpace, compile_controller

__all__ = ["HinfstructResult", "StartRecord", "GoalResult", "hinfstruct", "lft_lower", "default_grid",
           "auto_gain_scale", "default_boundary_margin"]


# --------------------------------------------------------------------------------------------
# Closed loop
# --------------------------------------------------------------------------------------------


def lft_lower(P: control.StateSpace, K, nmeas: int, ncon: int) -> control.StateSpace:
    """Closed loop ``Fl(P, K)`` of ``u = K y``.

    Parameters
    ----------
    P : control.StateSpace
        Generalised plant; the last ``nmeas`` outputs are measurements ``y`` and the last
        ``ncon`` inputs are controls ``u``.
    K : array_like or control.StateSpace
        Static gain, shape ``(ncon, nmeas)``, or a dynamic controller with ``nmeas`` inputs and
        ``ncon`` outputs.
    nmeas, ncon : int
        Number of measurements and controls.

    Returns
    -------
    control.StateSpace
        Closed loop from the remaining inputs to the remaining outputs (states: the plant's,
        then the controller's). A nonzero ``D22`` is handled through ``(I - K D22)^-1``.

    Raises
    ------
    ValueError
        On inconsistent dimensions or an ill-posed loop (``I - K D22`` singular).
    """
    pt = partition(P, nmeas, ncon)
    if isinstance(K, (control.StateSpace, control.TransferFunction)):
        Ks = control.ss(K) if isinstance(K, control.TransferFunction) else K
        if (Ks.ninputs, Ks.noutputs) != (nmeas, ncon):
            raise ValueError(f"K must have {nmeas} inputs and {ncon} outputs, got {Ks.ninputs} and {Ks.noutputs}")
        Ak, Bk, Ck, Dk = ss_matrices(Ks)
        pt = augment(pt, Ak.shape[0])
        K = np.block([[Dk, Ck], [Bk, Ak]])
    else:
        K = np.atleast_2d(np.asarray(K, dtype=float))
        if K.shape != (ncon, nmeas):
            raise ValueError(f"K must have shape ({ncon}, {nmeas}), got {K.shape}")
    Acl, Bcl, Ccl, Dcl, _, _ = closed_loop_matrices(pt, K)
    return control.ss(Acl, Bcl, Ccl, Dcl)


def default_grid(plants: Sequence[control.StateSpace], n: int = 120) -> np.ndarray:
    """Log-spaced grid from ``1e-2 min|pole|`` to ``1e2 max|pole|`` over all plants (rad/s).

    Zero poles are ignored; the damped frequencies of lightly damped poles are added, and for
    undamped poles (on the imaginary axis, where the open-loop response is infinite) the two
    frequencies ``|w_p| (1 -+ 0.01)`` instead; ``0`` and ``inf`` close the range (responses are
    evaluated from the closed loop, exact there): a curve whose maximum is at either end is then
    sampled at its true end, not at the last grid point, whose value moves differently with the
    gains (COMPleib HE3: a piece at the lowest grid frequency stalled the line search).
    """
    poles = np.concatenate([np.linalg.eigvals(ss_matrices(p)[0]) if p.nstates else [] for p in plants])
    lo, hi = pole_frequency_range(poles, default=(1.0, 1.0))
    grid = np.logspace(np.log10(lo) - 2, np.log10(hi) + 2, n)
    mag = np.abs(poles)
    light = poles[(mag > 1e-10) & (np.abs(poles.real) < 0.2 * mag) & (poles.imag > 0)]
    undamped = np.abs(light.real) <= 1e-9 * np.abs(light)
    extra = np.concatenate([light.imag[~undamped], light.imag[undamped] * 0.99, light.imag[undamped] * 1.01])
    return np.unique(np.concatenate([[0.0], grid, extra, [np.inf]]))


def auto_gain_scale(P: control.StateSpace, nmeas: int, ncon: int, nk: int = 0) -> np.ndarray:
    """Typical magnitude of each entry of the (augmented) gain ``Kbig`` of a plant.

    After balancing the realisation (SLICOT TB01ID), the entry from measurement ``i`` to control
    ``j`` gets ``rho / (|B2_j| |C2_i|)``, with ``rho`` the spectral radius of ``A`` (``|A|_F /
    sqrt(n)`` if it is 0, 1 without states): a gain of that size moves the closed-loop poles by
    about their own magnitude (``B2_j K_ji C2_i`` has norm ``rho``), whatever the units of ``u``
    and ``y``. Columns or rows that are zero get ``1``.

    Returns
    -------
    ndarray, shape ``(ncon + nk, nmeas + nk)``
    """
    pt = augment(partition(P, nmeas, ncon, balance=True), nk)
    if pt.n == 0:
        return np.ones((ncon + nk, nmeas + nk))
    rho = float(np.max(np.abs(np.linalg.eigvals(pt.A))))
    if not rho > 1e-12 * max(1.0, np.linalg.norm(pt.A)):
        rho = float(np.linalg.norm(pt.A) / math.sqrt(pt.n)) or 1.0
    b = np.linalg.norm(pt.B2, axis=0)
    c = np.linalg.norm(pt.C2, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        S = rho / np.outer(b, c)
    return np.where(np.isfinite(S) & (S > 0), S, 1.0)


#: the boundary margin relative to the largest nonzero open-loop pole magnitude, and its cap
#: relative to the smallest (see :func:`default_boundary_margin`)
BOUNDARY_MARGIN_REL = 1e-4
BOUNDARY_MARGIN_CAP = 1e-1
#: no boundary re-run when the boundary margin is less than this times the SQP's own margin
BOUNDARY_MIN_RATIO = 10.0


def default_boundary_margin(plants: Sequence[control.StateSpace], floor: float = 1e-6) -> float:
    """Default stability margin (rad/s) of the boundary re-run of :func:`hinfstruct`.

    ``max(floor, min(BOUNDARY_MARGIN_REL * p_max, BOUNDARY_MARGIN_CAP * p_min))`` with ``p_max``,
    ``p_min`` the largest and smallest nonzero pole magnitudes of the (open-loop) plants: the same
    relative distance from the imaginary axis at any time scale, but never more than 10 % of the
    slowest mode's own magnitude. A start whose final closed loop has a spectral abscissa above
    ``-boundary_margin`` is solved again with the SQP kept at that margin.
    """
    mags = [np.abs(np.linalg.eigvals(ss_matrices(p)[0])) for p in plants if p.nstates]
    mags = np.concatenate(mags) if mags else np.zeros(0)
    mags = mags[mags > 1e-10 * max(1.0, float(np.max(mags, initial=0.0)))]
    if mags.size == 0:
        return float(floor)
    return max(float(floor), min(BOUNDARY_MARGIN_REL * float(np.max(mags)),
                                 BOUNDARY_MARGIN_CAP * float(np.min(mags))))


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GoalResult:
    """Exact check of one hard goal ``||Fl(H_j, K)||_inf <= 1`` at the returned controller.

    ``value`` is the exact norm, ``value_grid`` its gridded lower bound, ``omega_peak`` the
    frequency of the exact peak (rad/s), ``satisfied`` is ``value <= 1 + tol``.
    """

    name: str
    value: float
    value_grid: float
    omega_peak: float
    satisfied: bool


@dataclass(frozen=True)
class StartRecord:
    """One random start of :func:`hinfstruct`.

    ``gamma`` is the exact norm of this start's final closed loop (``inf`` if it failed);
    ``gamma_grid`` its gridded lower bound; ``iterations`` the SQP iterations over the
    certification continuations (``evaluations`` the grid evaluations); ``stab_attempts`` the
    stabilising-phase attempts (0 if the random start was already stable); ``K0``, ``K_stab``,
    ``K`` the (augmented) gains at the random start, after the stabilising phase and at the end;
    ``status`` the last SQP status or the failure reason; ``omega_peak`` the frequency (rad/s)
    of the exact norm of the worst plant (``nan`` if it failed); ``goals`` the worst exact hard-
    goal value (``nan`` without hard goals); ``norm_certified`` whether every exact norm was
    also certified by the Hamiltonian test of :func:`synthesis.norms.hinf_norm`.
    """

    index: int
    K0: np.ndarray
    K_stab: np.ndarray
    K: np.ndarray
    gamma: float
    gamma_grid: float
    iterations: int
    time: float
    status: str
    stab_attempts: int
    refinements: int
    certified: bool
    omega_peak: float = np.nan
    evaluations: int = 0
    goals: float = np.nan
    norm_certified: bool = False
    x: np.ndarray | None = field(default=None, repr=False)


@dataclass(frozen=True)
class HinfstructResult:
    """Result of :func:`hinfstruct`.

    Attributes
    ----------
    K : ndarray
        Best gain found: the ``(ncon, nmeas)`` gain of a static controller; for a dynamic one the
        augmented gain ``[[Dk, Ck], [Bk, Ak]]`` (see :attr:`controller`).
    gamma : float
        *Exact* H-infinity norm of ``Fl(P, K)`` (worst over the plants), from
        :func:`synthesis.norms.hinf_norm`; ``inf`` if no stabilising controller was found.
    gamma_grid : float
        Largest singular value over the best start's final grid ``omega`` (worst plant): a
        *lower bound*.
    omega_peak : float
        Frequency of the exact peak (rad/s) on the worst plant.
    success : bool
        True only if the certification held: the closed loops are stable, ``gamma_grid`` is
        within ``tol`` of ``gamma`` and not above it, and every hard goal holds exactly.
    message : str
        Human-readable summary (names a violated hard goal).
    starts : list of StartRecord
        Per-start records.
    omega : ndarray
        The best start's final frequency grid (initial grid plus certification frequencies).
    controller : control.StateSpace or None
        The tuned controller (``nmeas`` inputs, ``ncon`` outputs).
    params : dict
        Value of every controller parameter (free and fixed) by name.
    goals : list of GoalResult
        Exact check of each hard goal.
    norm_certified : bool
        Whether the exact norms of the best controller were also certified by the Hamiltonian
        test of :func:`synthesis.norms.hinf_norm` (informative: that test does not certify
        loops with several near-equal peaks, such as the VEGA design loops).
    """

    K: np.ndarray
    gamma: float
    gamma_grid: float
    omega_peak: float
    success: bool
    message: str
    starts: list = field(default_factory=list)
    omega: np.ndarray = field(default_factory=lambda: np.zeros(0))
    controller: control.StateSpace | None = None
    params: dict = field(default_factory=dict)
    goals: list = field(default_factory=list)
    norm_certified: bool = False

    def to_pandas(self):
        """Per-start statistics as a ``pandas.DataFrame`` (one row per start)."""
        import pandas as pd

        rows = []
        for r in self.starts:
            rows.append({
                "start": r.index, "gamma": r.gamma, "gamma_grid": r.gamma_grid,
                "omega_peak": r.omega_peak, "iterations": r.iterations, "evaluations": r.evaluations,
                "time": r.time, "status": r.status, "stab_attempts": r.stab_attempts,
                "refinements": r.refinements, "certified": r.certified, "goals": r.goals,
                "K0": r.K0.ravel().tolist(), "K_stab": r.K_stab.ravel().tolist(), "K": r.K.ravel().tolist(),
            })
        return pd.DataFrame(rows).set_index("start")


# --------------------------------------------------------------------------------------------
# Stabilisation
# --------------------------------------------------------------------------------------------


class _Stabilised(Exception):
    def __init__(self, x):
        super().__init__()
        self.x = x


def _nonsmooth_bfgs(fun, x0: np.ndarray, lb, ub, maxit: int = 1000) -> None:
    """BFGS on the inverse Hessian with the weak Wolfe line search of Lewis and Overton (the
    method of HANSO/HIFOO for nonsmooth functions such as the spectral abscissa), iterates clipped
    to the bounds. ``fun(x) -> (f, g)``; it returns when ``fun`` raises (the caller's stop) or
    the line search fails."""
    x = np.clip(x0, lb, ub)
    f, g = fun(x)
    n = x.size
    H = np.eye(n)
    for it in range(maxit):
        d = -H @ g
        gd = g @ d
        if not gd < 0:
            H = np.eye(n)
            d, gd = -g, -(g @ g)
            if not gd < 0:
                return
        t, lo, hi = 1.0, 0.0, np.inf
        for _ in range(60):
            xt = np.clip(x + t * d, lb, ub)
            ft, gt = fun(xt)
            if not ft < f:
                hi = t
            elif gt @ d < 0.5 * gd:
                lo = t
            else:
                break
            t = 0.5 * (lo + hi) if np.isfinite(hi) else 2.0 * lo
        else:
            return
        s_, y_ = xt - x, gt - g
        sy = s_ @ y_
        if sy > 0:
            if it == 0:
                H = (sy / (y_ @ y_)) * np.eye(n)
            rho = 1.0 / sy
            V = np.eye(n) - rho * np.outer(s_, y_)
            H = V @ H @ V.T + rho * np.outer(s_, s_)
        x, f, g = xt, ft, gt


def _stabilise(parts, ctrl, x0: np.ndarray, eps: float, rng, retries: int):
    """Drive the worst closed-loop spectral abscissa below ``-2 eps`` from ``x0``.

    Attempts: smoothed abscissa (L-BFGS-B) from ``x0``; the exact abscissa by a nonsmooth BFGS
    with the weak Wolfe line search (:func:`_nonsmooth_bfgs`, HIFOO's stabilisation: it found the
    stabilising gains of COMPleib ROC8, open-loop poles all on the imaginary axis, where
    L-BFGS-B did not); then smoothed from random perturbations of growing size.
    Returns ``(x or None, attempts used)``.
    """
    target = -2.0 * eps
    lb, ub = ctrl.lb, ctrl.ub
    bounds = list(zip(np.where(np.isfinite(lb), lb, None), np.where(np.isfinite(ub), ub, None)))
    for attempt in range(retries):
        if attempt < 2:
            xs = x0.copy()
        else:
            xs = np.clip(x0 + (attempt - 1) * rng.standard_normal(ctrl.nx), lb, ub)
        a0 = worst_abscissa(parts, ctrl.K(xs))
        if not np.isfinite(a0):
            continue
        if a0 < target:
            return xs, attempt + 1
        t = 0.0 if attempt == 1 else 5.0 / max(abs(a0), 1e-3)

        def fun(x):
            try:
                if t == 0.0:
                    K = ctrl.K(x)
                    f, g = -np.inf, np.zeros(ctrl.nx)
                    for pt in parts:
                        if pt.n == 0:
                            continue
                        a_, g_ = abscissa_grad(pt, closed_loop_matrices(pt, K), ctrl, x)
                        if a_ > f:
                            f, g = a_, g_
                    m = f
                else:
                    f, g, m = smoothed_abscissa(parts, ctrl, x, t)
            except (ValueError, np.linalg.LinAlgError):
                return 1e6, np.zeros(ctrl.nx)
            if not np.isfinite(f):
                return 1e6, np.zeros(ctrl.nx)
            if m < target:
                raise _Stabilised(x.copy())
            return f, g

        try:
            if t == 0.0:
                _nonsmooth_bfgs(fun, xs, lb, ub)
            else:
                minimize(fun, xs, jac=True, method="L-BFGS-B", bounds=bounds,
                         options={"maxiter": 300, "ftol": 1e-14, "gtol": 1e-12})
        except _Stabilised as exc:
            return exc.x, attempt + 1
    return None, retries


# --------------------------------------------------------------------------------------------
# One start
# --------------------------------------------------------------------------------------------


#: relative offsets of the frequencies added around each finite exact peak at a refinement: a
#: cluster keeps the peak resolved while the gains move (a single point lets a sharp resonance
#: slide off it), so the gridded optimum approaches the exact one and the gains do not depend on
#: the refinement path (measured on the VEGA problem: gains reproducible to ~0.1 %)
_CLUSTER = (0.003, 0.01, 0.03)

#: a gridded value may exceed the exact norm by this relative amount (round-off) before the
#: start is refused certification (both are singular values of the same response)
_GRID_ABOVE = 1e-6


def _refinement_frequencies(peaks) -> np.ndarray:
    """Frequencies to add for the exact peaks ``peaks`` (rad/s): a finite peak adds itself and
    ``w (1 +- r)``, ``r`` in :data:`_CLUSTER`; ``inf`` (feedthrough) and ``0`` (DC) add themselves."""
    out = []
    for w in peaks:
        if np.isnan(w):
            continue
        if np.isinf(w):
            out.append(np.inf)
        elif w <= 0:
            out.append(0.0)
        else:
            out.append(float(w))
            out.extend(float(w) * (1.0 + sgn * r) for r in _CLUSTER for sgn in (-1.0, 1.0))
    return np.asarray(out, float)


@dataclass
class _Problem:
    """Everything a start needs (picklable, for the worker processes)."""

    plants: list  # objective plants then constraint plants (control.StateSpace)
    n_obj: int
    goal_names: list
    nmeas: int
    ncon: int
    block: Block
    auto_scale: np.ndarray
    grid: np.ndarray
    tol: float
    opt_tol: float
    max_refine: int
    eps: float
    stab_retries: int
    max_iter: int
    boundary_eps: float = 0.0  # the re-run's SQP margin (0: no re-run)

    def build(self):
        ctrl = compile_controller(self.block, self.ncon, self.nmeas, self.auto_scale)
        parts = [augment(partition(P, self.nmeas, self.ncon, f"plant {k}" if k < self.n_obj else
                                   f"constraint plant {k - self.n_obj}", balance=True), ctrl.nk)
                 for k, P in enumerate(self.plants)]
        return ctrl, parts


class _Adapter:
    """The tuning problem on one grid as the minimax problem of :func:`minimax_sqp`: objective
    pieces ``sigma / g_scale`` at the local peaks of the objective plants, constraint pieces
    ``sigma - 1`` at those of the constraint plants, admissibility rows ``alpha + eps``."""

    def __init__(self, ev: Evaluator, n_obj: int, g_scale: float, eps: float, a_path: list | None = None):
        self.ev, self.n_obj, self.g, self.eps = ev, n_obj, g_scale, eps
        # [largest abscissa of the stable points evaluated after the first, count], shared over
        # a start's grids
        self.a_path = [-np.inf, 0] if a_path is None else a_path

    def peaks(self, x):
        """The :class:`synthesis._hinfeval.Peaks` of every plant at ``x`` (``None`` if unstable)."""
        try:
            return self.ev.evaluate(x, False)[0]
        except (ValueError, np.linalg.LinAlgError):
            return None

    def __call__(self, x, jac: bool, merit_bound=None):
        no, nx = self.n_obj, x.size
        screen = None
        if merit_bound is not None:
            # the merit from the sampled maxima (a lower bound: refinement only raises a piece)
            # against the line search's acceptance level; above it, the point is rejected anyway
            mu, level = merit_bound
            tiny = 1e-300

            def screen(smax):
                if not np.all(np.isfinite(smax)):
                    return True  # the full evaluation decides (and refuses the point)
                lo_f = math.log(max(float(np.max(smax[:no])), tiny) / self.g) if no else 0.0
                lo_c = np.log(np.maximum(smax[no:], tiny))
                lo = lo_f + mu * max(0.0, float(np.max(lo_c)) if lo_c.size else 0.0)
                if lo > level + 1e-12 * (1.0 + abs(level)):
                    self._bound = (lo_f, lo_c)
                    return False
                return True
        try:
            peaks, alpha, dalpha = self.ev.evaluate(x, jac, screen)
        except (ValueError, np.linalg.LinAlgError):  # an ill-posed loop (I - K D22 singular)
            return None
        if alpha.size and np.all(alpha < 0.0):  # a stable loop: accepted, or a trial point screened out
            if self.a_path[1]:
                self.a_path[0] = max(self.a_path[0], float(np.max(alpha)))
            self.a_path[1] += 1
        if peaks is None and not np.any(alpha >= 0.0):  # screened out: the lower bounds only
            lo_f, lo_c = self._bound
            return Point(x.copy(), np.array([lo_f]), lo_c, alpha + self.eps, bound_only=True)
        if np.any(alpha >= 0.0) or any(p is None or not np.all(np.isfinite(p.s)) for p in peaks):
            return None

        def stack(ps, k0):
            if not ps:
                return np.zeros(0), (np.zeros(0, int), np.zeros(0)), np.zeros((0, nx))
            s = np.concatenate([p.s for p in ps])
            grp = np.concatenate([np.full(p.s.size, k0 + k) for k, p in enumerate(ps)])
            pos = np.concatenate([np.log(np.clip(p.w, 1e-300, 1e300)) for p in ps])
            J = np.vstack([p.g for p in ps]) if jac else None
            return s, (grp, pos), J

        f, fk, Jf = stack(peaks[:no], 0)
        c, ck, Jc = stack(peaks[no:], no)
        if not jac:
            Jf = Jc = None
        a = alpha + self.eps
        # pieces in log units: log(sigma / g_scale) and log(sigma) for the hard goals. The same
        # minimisers, but a relative change costs the same at any level: a stabilised start
        # (barely stable) can have a norm 1e12 times the optimum (COMPleib ROC9), and the linear
        # model of sigma itself is then useless far from the start
        tiny = 1e-300
        lf = np.log(np.maximum(f, tiny) / self.g)
        lc = np.log(np.maximum(c, tiny))
        if not jac:
            return Point(x.copy(), lf, lc, a, f_key=fk, c_key=ck)
        return Point(x.copy(), lf, lc, a, Jf / np.maximum(f, tiny)[:, None], Jc / np.maximum(c, tiny)[:, None],
                     dalpha, f_key=fk, c_key=ck)


def _exact(plants, ctrl, x, nmeas, ncon):
    """Exact norm, its peak frequency and the Hamiltonian-certificate flag of every closed loop
    (``inf`` for an unstable or ill-posed one)."""
    Ks = ctrl.ss(x)
    out = []
    for P in plants:
        try:
            r = hinf_norm(lft_lower(P, Ks if ctrl.nk else ctrl.K(x), nmeas, ncon))
            out.append((r.gamma, r.omega_peak, r.certified))
        except ValueError:
            out.append((np.inf, np.nan, False))
    return out


def _exact_fast(ev: Evaluator, x, peaks) -> list:
    """Per plant ``(value, frequency)``: the larger of SLICOT AB13DD's norm (re-evaluated at the
    frequency it reports, so a lower bound) and the refined grid peaks ``peaks`` (a second,
    independent method); ``inf`` for an unstable loop. Cheaper than :func:`synthesis.norms.hinf_norm`
    (used on the returned controller) by an order of magnitude on small plants."""
    from slycot import ab13dd

    out = []
    for cl, pk in zip(ev.closed_loops(ev.ctrl.K(x)), peaks):
        if cl.alpha >= 0 or pk is None:
            out.append((np.inf, np.nan))
            continue
        j = int(np.argmax(pk.s))
        best = (float(pk.s[j]), float(pk.w[j]))
        n = cl.pt.n
        if n:
            try:
                _, fpk = ab13dd("C", "I", "S", "D", n, cl.Bcl.shape[1], cl.Ccl.shape[0], cl.Acl, np.eye(n),
                                cl.Bcl, cl.Ccl, cl.Dcl, 1e-9)
                w = float(np.real(fpk))
                w = w if np.isfinite(w) and w >= 0 else np.inf
                s = float(sigma_max_of(cl.response(np.array([w]))[0])[0])
                if s > best[0]:
                    best = (s, w)
            except Exception:  # AB13DD failed: the grid peaks stand (hinf_norm checks the result)
                pass
        out.append(best)
    return out


def _run_start(prob: _Problem, ctrl, parts, i: int, x0: np.ndarray, seed_seq) -> tuple[StartRecord, np.ndarray, tuple | None]:
    """Stabilise, solve, certify one start with the SQP margin ``prob.eps``. Returns its record,
    its final grid and, when it qualifies for the boundary re-run (:func:`_boundary_rerun`),
    ``(xs, a_path, n_active)`` (its stabilised point, the closest abscissa of its path, the steps
    cut by the stability constraint), else ``None``."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed_seq)
    K0 = ctrl.K(x0)
    a0 = worst_abscissa(parts, K0)
    stab_attempts = 0
    if not a0 < -2 * prob.eps:
        xs, stab_attempts = _stabilise(parts, ctrl, x0, prob.eps, rng, prob.stab_retries)
        if xs is None:
            return StartRecord(i, K0, K0, K0, np.inf, np.inf, 0, time.perf_counter() - t0, "stabilisation failed",
                               stab_attempts, 0, False, x=x0), prob.grid, None
    else:
        xs = x0
    rec, omega, a_path, n_active = _solve(prob, ctrl, parts, i, xs, prob.eps, K0, ctrl.K(xs), stab_attempts, t0)
    beps = prob.boundary_eps
    if beps >= BOUNDARY_MIN_RATIO * prob.eps and np.isfinite(rec.gamma) and (a_path > -beps or n_active):
        return rec, omega, (xs, a_path, n_active)
    return rec, omega, None


def _boundary_rerun(prob: _Problem, ctrl, parts, rec: StartRecord, omega: np.ndarray, info: tuple
                    ) -> tuple[StartRecord, np.ndarray]:
    """The boundary re-run of one start: its SQP came closer to the imaginary axis than the
    boundary margin ``beps``, or its steps were cut by the linearised stability constraint; it is
    solved again from the same stabilised point with the SQP kept at ``-beps`` (no random numbers
    are drawn) and the better result kept: the certified one, then the one meeting the hard
    goals; between equals, the re-run only if lower by more than ``tol`` (a result that the
    plain margin reaches is not moved by round-off)."""
    xs, a_path, n_active = info
    beps = prob.boundary_eps
    t0 = time.perf_counter()
    rec2, omega2, _, _ = _solve(prob, ctrl, parts, rec.index, xs, beps, rec.K0, rec.K_stab, rec.stab_attempts, t0)

    def rank(r):
        return (not r.certified, not (np.isnan(r.goals) or r.goals <= 1.0 + prob.tol))

    better = bool(np.isfinite(rec2.gamma) and (rank(rec2) < rank(rec) or (
        rank(rec2) == rank(rec) and rec2.gamma < rec.gamma * (1.0 - prob.tol))))
    note = (f"; closest abscissa {a_path:.3g}, {n_active} step(s) cut by the stability constraint: re-run with "
            f"SQP margin {beps:.3g} "
            f"(gamma {rec2.gamma:.6g}{'' if rec2.certified else ', not certified'}, "
            f"against {rec.gamma:.6g}{'' if rec.certified else ', not certified'}): {'kept' if better else 'not kept'}")
    keep, om = (rec2, omega2) if better else (rec, omega)
    return dataclasses.replace(keep, iterations=rec.iterations + rec2.iterations,
                               evaluations=rec.evaluations + rec2.evaluations, time=rec.time + rec2.time,
                               status=keep.status + note), om


def _best_confirmed(records: list[StartRecord], tol: float) -> bool:
    """Whether at least two certified starts reached the best certified value within ``tol``
    (relative): the optimum of a basin found from two starts, so that the boundary re-runs are
    skipped."""
    g = sorted(r.gamma for r in records if r.certified and np.isfinite(r.gamma))
    return len(g) >= 2 and g[1] <= g[0] * (1.0 + tol) + 1e-300


def _solve(prob: _Problem, ctrl, parts, i: int, xs: np.ndarray, eps: float, K0, K_stab, stab_attempts: int,
           t0: float) -> tuple[StartRecord, np.ndarray, float, int]:
    """SQP and certification of one start from its stabilised point ``xs``, the linearised
    spectral abscissa kept ``<= -eps``. Returns its record, its final grid, the largest spectral
    abscissa of the stable points evaluated after ``xs`` (``-inf`` if none) and the number of SQP
    iterations whose step the linearised stability constraint limited."""
    grid = prob.grid
    ev = Evaluator(parts, ctrl, grid, n_obj=prob.n_obj)
    sig0 = ev.sigma(K_stab)
    g_scale = float(np.max(sig0[:prob.n_obj])) if np.all(np.isfinite(sig0)) else np.nan
    if not (np.isfinite(g_scale) and g_scale > 0):
        g_scale = 1.0
    n_goal = len(prob.plants) - prob.n_obj
    f_floor = 1.0  # the pieces are logarithms: tolerances are relative changes of sigma
    f_stop = math.log(1e-7)  # an optimum at 0 (COMPleib AC1): stop at 1e-7 of the start norm
    x, state, iters, nev, refinements, status = xs, None, 0, 0, 0, "not run"
    point = None
    certified, gamma_ex, gamma_gr, w_pk, worst_goal, norm_cert = False, np.inf, np.inf, np.nan, np.nan, False
    a_path = [-np.inf, 0]  # the largest abscissa over the evaluated points after the first, and their count
    n_active = 0  # SQP iterations limited by the linearised stability constraint
    while True:
        adapter = _Adapter(ev, prob.n_obj, g_scale, eps, a_path)
        res = minimax_sqp(adapter, x, ctrl.lb, ctrl.ub, tol=prob.opt_tol, f_floor=f_floor, f_target=f_stop,
                          max_iter=max(prob.max_iter - iters, 1), state=state, p0=point, screening=True)
        iters += res.iterations
        nev += res.evaluations
        n_active += res.admissibility_active
        state, status = res.state, res.status
        if res.status == "inadmissible start":
            break
        x = res.point.x
        pk = adapter.peaks(x)
        grid_max = np.array([np.max(p.s) for p in pk])  # the grid's refined peaks
        ex = [(v, w, False) for v, w in _exact_fast(ev, x, pk)]
        obj_ex = [e[0] for e in ex[:prob.n_obj]]
        kw = int(np.argmax(obj_ex))
        gamma_ex, w_pk = float(obj_ex[kw]), float(ex[kw][1])
        gamma_gr = float(np.max(grid_max[:prob.n_obj]))
        norm_cert = all(e[2] for e in ex)
        atol = 1e-9 * g_scale
        unresolved = []
        for k, (g_e, w_e, _) in enumerate(ex):
            if grid_max[k] < g_e * (1.0 - prob.tol) - atol:
                unresolved.append(w_e)
        above = gamma_gr > gamma_ex * (1.0 + _GRID_ABOVE) + atol or any(
            grid_max[k] > ex[k][0] * (1.0 + _GRID_ABOVE) + 1e-12 for k in range(prob.n_obj, len(ex)))
        goals_ok = True
        if n_goal:
            worst_goal = max(e[0] for e in ex[prob.n_obj:])
            goals_ok = worst_goal <= 1.0 + prob.tol
        resolved = gamma_gr >= gamma_ex * (1.0 - prob.tol) - atol
        certified = bool(resolved and not above and goals_ok and np.isfinite(gamma_ex))
        if above:
            status += "; a gridded value exceeds the exact norm (not certified)"
        if (not unresolved) or refinements >= prob.max_refine or above or iters >= prob.max_iter:
            if unresolved and not certified:
                status += "; grid not certified to tol"
            break
        new_w = np.setdiff1d(_refinement_frequencies(unresolved), ev.omega)
        if new_w.size == 0:
            break
        ev = ev.refined(new_w)
        refinements += 1
        point = None
    rec = StartRecord(i, K0, K_stab, ctrl.K(x), gamma_ex, gamma_gr, iters, time.perf_counter() - t0, status,
                      stab_attempts, refinements, certified, w_pk, nev, worst_goal, norm_cert, x.copy())
    return rec, ev.omega, float(a_path[0]), n_active


# --------------------------------------------------------------------------------------------
# worker processes
# --------------------------------------------------------------------------------------------

_WORKER: dict = {}


def _worker_init(prob: _Problem) -> None:
    ctrl, parts = prob.build()
    _WORKER.update(prob=prob, ctrl=ctrl, parts=parts)


def _worker_start(args):
    i, x0, seed_seq = args
    w = _WORKER
    with threadpoolctl.threadpool_limits(1):
        return _run_start(w["prob"], w["ctrl"], w["parts"], i, x0, seed_seq)


def _worker_rerun(args):
    rec, omega, info = args
    w = _WORKER
    with threadpoolctl.threadpool_limits(1):
        return _boundary_rerun(w["prob"], w["ctrl"], w["parts"], rec, omega, info)


# --------------------------------------------------------------------------------------------
# Public entry point
# --------------------------------------------------------------------------------------------


def _static_block(ncon, nmeas, K_fixed, K_bounds, K_scale) -> Gain:
    """The static gain of the ``K_fixed``/``K_bounds``/``K_scale`` interface as a :class:`Gain`."""
    shape = (ncon, nmeas)

    def _arr(a, name):
        a = np.asarray(a, dtype=float)
        try:
            return np.broadcast_to(a, shape).astype(float)
        except ValueError:
            raise ValueError(f"{name} must be broadcastable to {shape}, got shape {a.shape}") from None

    if K_fixed is None:
        fixed_mask = np.zeros(shape, bool)
        base = np.zeros(shape)
    elif isinstance(K_fixed, tuple):
        if len(K_fixed) != 2:
            raise ValueError("K_fixed as a tuple must be (mask, values)")
        fixed_mask = np.broadcast_to(np.asarray(K_fixed[0], bool), shape).copy()
        base = np.where(fixed_mask, _arr(K_fixed[1], "K_fixed values"), 0.0)
    else:
        Kf = _arr(K_fixed, "K_fixed")
        fixed_mask = ~np.isnan(Kf)
        base = np.where(fixed_mask, Kf, 0.0)
    if not np.all(np.isfinite(base)):
        raise ValueError("fixed gain values must be finite")
    if fixed_mask.all():
        raise ValueError("K_fixed leaves no free gain to tune")
    if K_bounds is None:
        lb, ub = np.full(shape, -np.inf), np.full(shape, np.inf)
    else:
        if len(K_bounds) != 2:
            raise ValueError("K_bounds must be a pair (lower, upper)")
        lb, ub = _arr(K_bounds[0], "K_bounds lower"), _arr(K_bounds[1], "K_bounds upper")
        if np.any(np.isnan(lb)) or np.any(np.isnan(ub)):
            raise ValueError("K_bounds must not contain NaN (use +-inf for no bound)")
        if np.any(lb > ub):
            raise ValueError("K_bounds: lower bound exceeds upper bound")
    lb = np.where(fixed_mask, -np.inf, lb)
    ub = np.where(fixed_mask, np.inf, ub)
    if K_scale is None:
        # half-width of a finite box, else the magnitude of a finite bound, else automatic
        both = np.isfinite(lb) & np.isfinite(ub)
        one = np.where(np.isfinite(lb), np.abs(lb), np.where(np.isfinite(ub), np.abs(ub), 0.0))
        scale = np.where(both, 0.5 * (ub - lb), np.where(one > 0, one, np.nan))
        scale = np.where(scale > 0, scale, np.nan)
        scale = None if np.all(np.isnan(scale)) else scale
    else:
        scale = _arr(K_scale, "K_scale")
        if np.any(~np.isfinite(scale)) or np.any(scale <= 0):
            raise ValueError("K_scale must be positive and finite")
    return Gain("K", shape, value=base, lower=lb, upper=ub, free=~fixed_mask, scale=scale)


def hinfstruct(
    P: control.StateSpace | Sequence[control.StateSpace],
    nmeas: int,
    ncon: int,
    starts: int = 5,
    seed: int | np.random.Generator = 0,
    omega: np.ndarray | None = None,
    K_fixed=None,
    K_bounds=None,
    K_scale=None,
    order: int = 0,
    controller: Block | Sequence[Block] | None = None,
    constraints: Sequence[control.StateSpace] | Mapping[str, control.StateSpace] | None = None,
    tol: float = 1e-3,
    opt_tol: float | None = None,
    max_refine: int = 10,
    stability_margin: float = 1e-6,
    boundary_margin: float | None = None,
    stab_retries: int = 6,
    max_iter: int = 300,
    workers: int = 1,
    progress: bool = False,
    init_start: bool = False,
) -> HinfstructResult:
    """Structured H-infinity synthesis with optional hard constraints.

    Parameters
    ----------
    P : control.StateSpace or sequence of control.StateSpace
        Generalised plant(s). The last ``nmeas`` outputs are measurements and the last ``ncon``
        inputs are controls. With several plants the worst norm over the list is minimised
        (multi-model design); all plants must have the same dimensions.
    nmeas, ncon : int
        Number of measurements and controls.
    starts : int
        Number of random starts.
    seed : int or numpy.random.Generator
        Seed of the random starts (reproducible; the same result for any ``workers``).
    omega : array_like, optional
        Initial frequency grid (rad/s, ``>= 0``, ``inf`` allowed). Default
        :func:`default_grid` of all plants.
    K_fixed : array_like or (mask, values), optional
        Static gain only: fixed entries, either an array shaped ``(ncon, nmeas)`` with ``NaN`` at
        the free entries, or ``(mask, values)`` with ``mask`` True at the fixed entries.
    K_bounds : (lower, upper), optional
        Static gain only: elementwise bounds (``+-inf`` allowed).
    K_scale : array_like, optional
        Static gain only: typical magnitude of each gain; the optimisation runs on
        ``K / K_scale``. Default: half the width of a finite box, else the magnitude of a finite
        bound, else :func:`auto_gain_scale` of the first plant.
    order : int
        Order of a full state-space controller (``A, B, C, D`` all tuned; 0: static gain).
    controller : Block or sequence of Block, optional
        Tunable structure (:mod:`synthesis.tunable`); a sequence is stacked block-diagonally
        (inputs and outputs in order). It must have ``nmeas`` inputs and ``ncon`` outputs.
        Excludes ``order`` and the ``K_*`` arguments.
    constraints : sequence or mapping of control.StateSpace, optional
        Hard goals: constraint plants ``H_j`` with the same last ``nmeas`` outputs and ``ncon``
        inputs as ``P`` (same ``y`` and ``u``), required to satisfy ``||Fl(H_j, K)||_inf <= 1``
        (normalise the plant by the bound). A mapping gives them names.
        :func:`synthesis.goals.disk_margin_plant` builds one from a loop and a disk margin.
    tol : float
        Relative tolerance of the certification (gridded against exact norm; hard goals).
    opt_tol : float, optional
        Relative stationarity tolerance of the SQP on the grid (default ``tol / 100``).
    max_refine : int
        Maximum number of grid refinements per start.
    stability_margin : float
        ``eps`` (rad/s) of the linearised constraint ``spectral abscissa(A_cl) <= -eps``.
    boundary_margin : float, optional
        A start whose SQP evaluated a closed loop with a spectral abscissa above
        ``-boundary_margin`` (rad/s), or had steps cut by the linearised stability constraint, is
        solved again from its stabilised point with the SQP's margin raised to
        ``boundary_margin``, unless two certified starts already agree on the best value within
        ``tol``; the better of the two is kept (the certified one, then the one meeting the hard
        goals; between equals, the re-run only if it is lower by more than ``tol``). Default :func:`default_boundary_margin`
        of the plants (``1e-4`` times the largest nonzero open-loop pole magnitude, at most
        ``0.1`` times the smallest); ``0`` (or any value below ``10 * stability_margin``, where the
        re-run would barely differ from the first run): no re-run.
    stab_retries : int
        Attempts of the stabilising phase per start.
    max_iter : int
        SQP iteration limit per start (over its refinements).
    workers : int
        Processes running the starts (``1``: in this process). The result does not depend on it.
    progress : bool
        Show a progress bar over the starts (tqdm).
    init_start : bool
        Make the first start the controller's current parameter values (the blocks' ``value``;
        zero gains for the ``K_*`` interface), as MATLAB's hinfstruct does; the others are random.

    Returns
    -------
    HinfstructResult
        ``gamma`` is the exact norm of the returned closed loop (worst plant); ``gamma_grid`` a
        lower bound over the final grid; ``success`` is True only if the certification held.
        The controller is a local optimum (best of the starts; among the starts that meet the
        hard goals, if any does).

    Raises
    ------
    ValueError
        On inconsistent dimensions, non-finite plant data or invalid structure/bounds.
    """
    if isinstance(P, control.TransferFunction) or not isinstance(P, (control.StateSpace, Sequence)):
        raise ValueError(f"P must be a control.StateSpace (or a sequence of them), got {type(P).__name__}: "
                         "convert a transfer function with control.ss(P)")
    plants = [P] if isinstance(P, control.StateSpace) else list(P)
    if not plants:
        raise ValueError("no plant given")
    for k, p in enumerate(plants):
        if not isinstance(p, control.StateSpace):
            raise ValueError(f"plant {k} must be a control.StateSpace, got {type(p).__name__}: "
                             "convert a transfer function with control.ss(...)")
        partition(p, nmeas, ncon, f"plant {k}")
    dims = {(p.ninputs, p.noutputs) for p in plants}
    if len(dims) != 1:
        raise ValueError(f"all plants must have the same input/output dimensions, got {dims}")
    if isinstance(constraints, Mapping):
        goal_names, goal_plants = [str(k) for k in constraints], list(constraints.values())
    else:
        goal_plants = list(constraints or [])
        goal_names = [f"constraint {k}" for k in range(len(goal_plants))]
    for name, h in zip(goal_names, goal_plants):
        partition(h, nmeas, ncon, f"constraint plant {name!r}")
    if int(starts) < 1:
        raise ValueError("starts must be >= 1")
    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if int(order) != order or order < 0:
        raise ValueError(f"order must be an integer >= 0, got {order!r}")
    if not (0 < tol < 1):
        raise ValueError(f"tol must be in (0, 1), got {tol!r}")

    # controller structure
    if controller is not None:
        if order or K_fixed is not None or K_bounds is not None or K_scale is not None:
            raise ValueError("controller= excludes order= and K_fixed/K_bounds/K_scale")
        from .tunable import append as _append

        block = controller if isinstance(controller, Block) else _append(*controller)
    elif order:
        if K_fixed is not None or K_bounds is not None or K_scale is not None:
            raise ValueError("order= (a full state-space controller) excludes K_fixed/K_bounds/K_scale")
        block = StateSpace("K", int(order), (ncon, nmeas))
    else:
        block = _static_block(ncon, nmeas, K_fixed, K_bounds, K_scale)
    nk = block.nstates
    auto = auto_gain_scale(plants[0], nmeas, ncon, nk)

    grid = default_grid(plants + goal_plants) if omega is None else np.asarray(omega, float).ravel()
    if grid.size == 0 or np.any(np.isnan(grid)) or np.any(grid < 0):
        raise ValueError("omega must be a non-empty array of frequencies >= 0 (np.inf allowed)")
    grid = np.unique(grid)
    opt_tol = float(tol) / 100.0 if opt_tol is None else float(opt_tol)
    if not (np.isfinite(stability_margin) and stability_margin > 0):
        raise ValueError(f"stability_margin must be positive and finite, got {stability_margin!r}")
    if boundary_margin is None:
        beps = default_boundary_margin(plants + goal_plants, float(stability_margin))
    elif np.isfinite(boundary_margin) and boundary_margin >= 0:
        beps = float(boundary_margin)
    else:
        raise ValueError(f"boundary_margin must be >= 0 and finite (0: no re-run), got {boundary_margin!r}")
    prob = _Problem(plants + goal_plants, len(plants), goal_names, int(nmeas), int(ncon), block, auto, grid,
                    float(tol), opt_tol, int(max_refine), float(stability_margin), int(stab_retries),
                    int(max_iter), beps)
    ctrl, parts = prob.build()

    # random starts: all drawn first from one stream (as before: the same starts for a static
    # gain), each start's stabilisation from its own child sequence
    if isinstance(seed, np.random.Generator):
        rng = seed
        children = rng.bit_generator.seed_seq.spawn(int(starts)) if hasattr(rng.bit_generator, "seed_seq") \
            else np.random.SeedSequence(int(rng.integers(2**63))).spawn(int(starts))
    else:
        rng = np.random.default_rng(seed)
        children = np.random.SeedSequence([int(seed), 0x5EED]).spawn(int(starts))
    x0s = [ctrl.random_x(rng) for _ in range(int(starts))]
    if init_start:
        x0s[0] = np.clip(ctrl.x_of({}), ctrl.lb, ctrl.ub)

    tasks = list(zip(range(int(starts)), x0s, children))

    def reruns(out):
        # the boundary re-runs (second pass, after every start: the same for any worker count),
        # skipped when two certified starts already agree on the best value
        recs = [r for r, _, _ in out]
        todo = [] if _best_confirmed(recs, prob.tol) else [(r, g, info) for r, g, info in out if info is not None]
        return todo

    def merge(out, done):
        by = {r.index: (r, g) for r, g, _ in out}
        by.update({r.index: (r, g) for r, g in done})
        return [by[i] for i in sorted(by)]

    if workers == 1 or starts == 1:
        it = tasks
        if progress:
            from tqdm import tqdm

            it = tqdm(tasks, desc="hinfstruct starts", unit="start")
        # single-threaded BLAS: the matrices are small, and threaded OpenBLAS only competes for the
        # cores (COMPleib AC10, 55 states, on the loaded 2-core machine: 30 s with 2 threads, 19 s
        # with one)
        with threadpoolctl.threadpool_limits(1):
            out = [_run_start(prob, ctrl, parts, i, x0, ss) for i, x0, ss in it]
            done = [_boundary_rerun(prob, ctrl, parts, r, g, info) for r, g, info in reruns(out)]
    else:
        from ._parallel import process_pool

        with process_pool(min(int(workers), int(starts)), initializer=_worker_init, initargs=(prob,)) as ex:
            res_it = ex.map(_worker_start, tasks)
            if progress:
                from tqdm import tqdm

                res_it = tqdm(res_it, total=len(tasks), desc="hinfstruct starts", unit="start")
            out = list(res_it)
            done = list(ex.map(_worker_rerun, reruns(out)))
    out = merge(out, done)
    records = [r for r, _ in out]
    grids = {r.index: g for r, g in out}
    return _assemble(prob, ctrl, parts, records, grids)


def _assemble(prob: _Problem, ctrl, parts, records: list[StartRecord], grids: dict) -> HinfstructResult:
    """Best start, exact checks of the hard goals, message."""
    n_stab_fail = sum(r.status == "stabilisation failed" for r in records)
    good = [r for r in records if np.isfinite(r.gamma)]
    if not good:  # noqa: SIM102
        r = records[-1]
        return HinfstructResult(r.K, np.inf, np.inf, np.nan, False,
                                f"no stabilising controller found from {len(records)} starts "
                                f"({n_stab_fail} stabilisation failures)", records, prob.grid,
                                ctrl.ss(r.x) if r.x is not None else None,
                                ctrl.values(r.x) if r.x is not None else {})
    n_goal = len(prob.plants) - prob.n_obj
    # the best start, confirmed by synthesis.norms.hinf_norm (three methods); a start whose
    # exact values it corrects upwards by more than tol loses its certification and the next
    # is checked
    records = list(records)
    checked: set = set()
    while True:
        good = [r for r in records if np.isfinite(r.gamma)]
        feasible = [r for r in good if not n_goal or r.goals <= 1.0 + prob.tol]
        best = min(feasible, key=lambda r: r.gamma) if feasible else min(good, key=lambda r: r.goals)
        if best.index in checked:
            break
        checked.add(best.index)
        ex = _exact(prob.plants, ctrl, best.x, prob.nmeas, prob.ncon)
        g_ex = max(e[0] for e in ex[:prob.n_obj])
        worst_goal = max((e[0] for e in ex[prob.n_obj:]), default=np.nan)
        norm_cert = all(e[2] for e in ex)
        k = int(np.argmax([e[0] for e in ex[:prob.n_obj]]))
        upd = dict(norm_certified=norm_cert)
        moved = g_ex > best.gamma * (1 + prob.tol) or (n_goal and worst_goal > best.goals * (1 + prob.tol) + 1e-12)
        if g_ex > best.gamma or (n_goal and worst_goal > best.goals):
            upd.update(gamma=max(g_ex, best.gamma), omega_peak=float(ex[k][1]) if g_ex > best.gamma else best.omega_peak,
                       goals=max(worst_goal, best.goals) if n_goal else best.goals)
        if moved:
            upd.update(certified=False, status=best.status + "; hinf_norm found a higher peak (not certified)")
        new = dataclasses.replace(best, **upd)
        records[records.index(best)] = new
        if not moved:
            best = new
            break
    x = best.x
    goals = []
    if n_goal:
        ex = _exact(prob.plants[prob.n_obj:], ctrl, x, prob.nmeas, prob.ncon)
        sg = [float(np.max(p.s)) for p in Evaluator(parts[prob.n_obj:], ctrl, grids[best.index], n_obj=0).evaluate(x, False)[0]]
        for name, (v, w, _), s in zip(prob.goal_names, ex, sg):
            goals.append(GoalResult(name, float(v), float(s), float(w), bool(v <= 1.0 + prob.tol)))
    msg = (f"best of {len(records)} starts: gamma = {best.gamma:.6g} (exact), grid bound {best.gamma_grid:.6g}; "
           f"{len(good)} starts converged to a stable loop, {n_stab_fail} stabilisation failures")
    if n_goal:
        bad = [g for g in goals if not g.satisfied]
        if bad:
            msg += "; hard goal(s) violated: " + ", ".join(
                f"{g.name} = {g.value:.6g} > 1 at {g.omega_peak:.4g} rad/s" for g in bad)
        else:
            msg += f"; {len(goals)} hard goal(s) met (worst {max(g.value for g in goals):.6g} <= 1)"
    if not best.certified:
        msg += f"; not certified to tol={prob.tol:g} ({best.status})"
    success = bool(best.certified and all(g.satisfied for g in goals))
    return HinfstructResult(best.K.copy(), best.gamma, best.gamma_grid, best.omega_peak, success, msg, records,
                            grids[best.index], ctrl.ss(x), ctrl.values(x), goals, best.norm_certified)
