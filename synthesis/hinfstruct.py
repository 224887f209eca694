"""Structured (static-gain) H-infinity synthesis by multi-start nonsmooth-friendly NLP.

Problem: given generalised plants ``P_1..P_m`` (``control.StateSpace``, last ``nmeas`` outputs
are measurements, last ``ncon`` inputs are controls), find a static gain ``K`` (``ncon x nmeas``,
some entries possibly fixed, elementwise bounds) minimising ``max_p ||Fl(P_p, K)||_inf``.

Method (chosen after a prototype comparison; a per-frequency PSD/Cholesky NLP was 40-200x
slower and did not converge):

* epigraph NLP on a frequency grid ``w_i``::

      min gamma  s.t.  sigma_max(T_p(j w_i; K)) <= gamma,   alpha(A_cl,p(K)) <= -eps

  solved by IPOPT (CasADi) with a dense damped-BFGS Hessian of the Lagrangian (:class:`_BFGSHessian`;
  IPOPT's own limited-memory mode is an option). The singular values are a
  ``casadi.Callback`` with the analytic gradient ``d sigma = Re(u^H dT v)``; the closed loop on the
  grid is ``T = P11 + P12 K (I - P22 K)^-1 P21`` from the open-loop responses computed once per
  grid, so ``dT = P12 (I - K P22)^-1 dK (I - P22 K)^-1 P21``. ``alpha`` is the spectral
  abscissa with the eigenvalue-perturbation gradient ``Re(w^H dA v / w^H v)``.
* the NLP is evaluated only on stable loops: at an unstable gain the singular values are
  ``inf`` (the norm is infinite there, while the grid may not see the instability), which
  IPOPT treats as an evaluation error and answers by cutting the step, so every iterate is
  stable (this halved the iterations on the VEGA problem);
* the closed loop is evaluated in reduced form, ``Q^H T Z``, with ``Q``, ``Z`` orthonormal bases
  of the range of ``[P11 P12]`` and the row space of ``[P11; P21]`` at each frequency (exact:
  the VEGA 6 x 9 loop is 3 x 6); the top singular triplet comes from the eigenvalues of the
  small Gram matrix and one inverse-iteration step;
* random starts (seeded ``numpy.random.Generator``), in scaled variables ``x = K / K_scale``;
  unstable starts go through a stabilising phase (smoothed spectral abscissa minimised by
  L-BFGS-B, then the exact abscissa, then random perturbations) until ``alpha < -eps``;
* certification: the exact norm (:func:`synthesis.norms.hinf_norm`) of the returned closed loop;
  its peak frequency is added to the grid and the NLP re-solved from the current point until the
  gridded value is within ``tol`` (relative) of the exact one. The re-solves are warm-started
  (IPOPT multipliers, small barrier parameter), so they take a few iterations; each adds a
  cluster of frequencies around the peak (:data:`_CLUSTER`), so the gridded optimum approaches
  the exact one and the gains do not depend on the refinement path.
* a start whose iterate comes within ``join_radius`` of an optimum already certified by an
  earlier start stops there (:class:`_JoinCallback`, the idea of multi-level single linkage):
  its record says so and carries the exact norm of its own gain;
* ``omega = 0`` may be on the grid (the certification adds it for a DC peak): it is evaluated
  from the closed-loop matrices, ``T(0) = D_cl - C_cl A_cl^-1 B_cl``, valid for plants with
  integrators.

The gridded value ``gamma_grid`` is a *lower bound* over the grid; ``gamma`` is always the
*exact* norm of the returned gain's closed loop (worst over the plants). The optimum is local:
multi-start reduces, but does not remove, the risk of a poor local minimum.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Sequence

import casadi as ca
import numpy as np
import control
import scipy.linalg as sla
from scipy.optimize import minimize

from ._freq import freq_resp_matrices, pole_frequency_range, range_basis, sigma_max_of, ss_matrices
from .norms import hinf_norm

__all__ = ["HinfstructResult", "StartRecord", "hinfstruct", "lft_lower", "default_grid"]


# --------------------------------------------------------------------------------------------
# Closed loop
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Partition:
    """Generalised plant split as ``[z; y] = [[P11, P12], [P21, P22]] [w; u]``."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray

    @property
    def nw(self) -> int:
        return self.B1.shape[1]

    @property
    def nz(self) -> int:
        return self.C1.shape[0]


def _partition(P: control.StateSpace, nmeas: int, ncon: int) -> _Partition:
    if not isinstance(P, control.StateSpace):
        raise ValueError(f"plant must be a control.StateSpace, got {type(P).__name__}")
    if P.dt not in (0, None):
        raise ValueError("only continuous-time plants are supported")
    if int(nmeas) != nmeas or int(ncon) != ncon or nmeas < 1 or ncon < 1:
        raise ValueError(f"nmeas and ncon must be positive integers, got {nmeas}, {ncon}")
    if nmeas >= P.noutputs or ncon >= P.ninputs:
        raise ValueError(
            f"plant has {P.noutputs} outputs and {P.ninputs} inputs: nmeas={nmeas} and "
            f"ncon={ncon} must leave at least one performance output and one disturbance input"
        )
    A, B, C, D = ss_matrices(P)
    if not all(np.all(np.isfinite(m)) for m in (A, B, C, D)):
        raise ValueError("plant matrices contain non-finite entries")
    nw, nz = P.ninputs - ncon, P.noutputs - nmeas
    return _Partition(
        A, B[:, :nw], B[:, nw:], C[:nz], C[nz:], D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    )


def _static_lft_gain(pt: _Partition, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``L = (I - K D22)^-1 K`` and the two inverses used in gradients; error if ill-posed."""
    ncon, nmeas = K.shape
    if not pt.D22.any():  # strictly proper from u to y (the usual case): no inverse needed
        return K, np.eye(ncon), np.eye(nmeas)
    M = np.eye(ncon) - K @ pt.D22
    N = np.eye(nmeas) - pt.D22 @ K
    try:
        Mi = np.linalg.inv(M)
        # infinity-norm condition number (cheaper than the 2-norm one of np.linalg.cond)
        cond = np.linalg.norm(M, np.inf) * np.linalg.norm(Mi, np.inf)
    except np.linalg.LinAlgError:
        cond = np.inf
    if not cond <= 1e12:
        raise ValueError("ill-posed feedback loop: I - D22 K is (numerically) singular")
    Ni = np.linalg.inv(N)
    return Mi @ K, Mi, Ni


def _closed_loop_matrices(pt: _Partition, K: np.ndarray):
    L, Mi, Ni = _static_lft_gain(pt, K)
    Acl = pt.A + pt.B2 @ L @ pt.C2
    Bcl = pt.B1 + pt.B2 @ L @ pt.D21
    Ccl = pt.C1 + pt.D12 @ L @ pt.C2
    Dcl = pt.D11 + pt.D12 @ L @ pt.D21
    return Acl, Bcl, Ccl, Dcl, Mi, Ni


def lft_lower(P: control.StateSpace, K: np.ndarray, nmeas: int, ncon: int) -> control.StateSpace:
    """Closed loop ``Fl(P, K)`` for a static gain ``u = K y``.

    Parameters
    ----------
    P : control.StateSpace
        Generalised plant; the last ``nmeas`` outputs are measurements ``y`` and the last
        ``ncon`` inputs are controls ``u``.
    K : array_like
        Static gain, shape ``(ncon, nmeas)``.
    nmeas, ncon : int
        Number of measurements and controls.

    Returns
    -------
    control.StateSpace
        Closed loop from the remaining inputs to the remaining outputs. A nonzero ``D22`` is
        handled through ``(I - K D22)^-1``.

    Raises
    ------
    ValueError
        On inconsistent dimensions or an ill-posed loop (``I - K D22`` singular).
    """
    pt = _partition(P, nmeas, ncon)
    K = np.atleast_2d(np.asarray(K, dtype=float))
    if K.shape != (ncon, nmeas):
        raise ValueError(f"K must have shape ({ncon}, {nmeas}), got {K.shape}")
    Acl, Bcl, Ccl, Dcl, _, _ = _closed_loop_matrices(pt, K)
    return control.ss(Acl, Bcl, Ccl, Dcl)


def default_grid(plants: Sequence[control.StateSpace], n: int = 120) -> np.ndarray:
    """Log-spaced grid from ``1e-2 min|pole|`` to ``1e2 max|pole|`` over all plants (rad/s).

    Zero poles are ignored; lightly damped pole frequencies are added to the grid. ``omega = 0``
    is not included: the certification adds it when the exact peak is there (on the VEGA problem
    a DC point from the start made IPOPT's path much longer: 2x the iterations, measured).
    """
    poles = np.concatenate([np.linalg.eigvals(ss_matrices(p)[0]) if p.nstates else [] for p in plants])
    lo, hi = pole_frequency_range(poles, default=(1.0, 1.0))
    grid = np.logspace(np.log10(lo) - 2, np.log10(hi) + 2, n)
    light = poles[(np.abs(poles) > 1e-10) & (np.abs(poles.real) < 0.2 * np.abs(poles))]
    return np.unique(np.concatenate([grid, np.abs(light.imag[light.imag > 0])]))


# --------------------------------------------------------------------------------------------
# Tunable structure
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Structure:
    """Map between the free scaled variables ``x`` and the gain matrix ``K``."""

    shape: tuple[int, int]
    free: np.ndarray  # flat indices of the free entries (row-major)
    K_base: np.ndarray  # fixed values, zeros at the free entries
    scale: np.ndarray  # per free entry
    lb: np.ndarray  # bounds on K (free entries)
    ub: np.ndarray

    @property
    def nx(self) -> int:
        return self.free.size

    def K(self, x: np.ndarray) -> np.ndarray:
        K = self.K_base.copy().ravel()
        K[self.free] = x * self.scale
        return K.reshape(self.shape)

    def x(self, K: np.ndarray) -> np.ndarray:
        return np.asarray(K, dtype=float).ravel()[self.free] / self.scale

    def grad_x(self, G: np.ndarray) -> np.ndarray:
        """Gradient with respect to ``x`` from gradients wrt ``K``, ``G`` shaped ``(..., ncon, nmeas)``."""
        Gf = G.reshape(G.shape[:-2] + (-1,))
        return Gf[..., self.free] * self.scale


def _structure(ncon: int, nmeas: int, K_fixed, K_bounds, K_scale) -> _Structure:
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
    free = np.flatnonzero(~fixed_mask.ravel())
    if free.size == 0:
        raise ValueError("K_fixed leaves no free gain to tune")
    if K_bounds is None:
        lb = np.full(shape, -np.inf)
        ub = np.full(shape, np.inf)
    else:
        if len(K_bounds) != 2:
            raise ValueError("K_bounds must be a pair (lower, upper)")
        lb, ub = _arr(K_bounds[0], "K_bounds lower"), _arr(K_bounds[1], "K_bounds upper")
        if np.any(np.isnan(lb)) or np.any(np.isnan(ub)):
            raise ValueError("K_bounds must not contain NaN (use +-inf for no bound)")
        if np.any(lb > ub):
            raise ValueError("K_bounds: lower bound exceeds upper bound")
    lb, ub = lb.ravel()[free], ub.ravel()[free]
    if K_scale is None:
        # typical magnitude: half-width of a finite box, else the magnitude of a finite bound, else 1
        both = np.isfinite(lb) & np.isfinite(ub)
        one = np.where(np.isfinite(lb), np.abs(lb), np.where(np.isfinite(ub), np.abs(ub), 0.0))
        scale = np.where(both, 0.5 * (ub - lb), np.where(one > 0, one, 1.0))
        scale = np.where(scale > 0, scale, 1.0)
    else:
        scale = _arr(K_scale, "K_scale").ravel()[free]
        if np.any(~np.isfinite(scale)) or np.any(scale <= 0):
            raise ValueError("K_scale must be positive and finite")
    return _Structure(shape, free, base, scale, lb, ub)


def _random_start(st: _Structure, rng: np.random.Generator) -> np.ndarray:
    """Random ``x`` (scaled): uniform in finite boxes, ``N(0, 1)`` otherwise, folded into bounds."""
    xl, xu = st.lb / st.scale, st.ub / st.scale
    x = rng.standard_normal(st.nx)
    u = rng.uniform(size=st.nx)
    for k in range(st.nx):
        if np.isfinite(xl[k]) and np.isfinite(xu[k]):
            x[k] = xl[k] + u[k] * (xu[k] - xl[k])
        elif np.isfinite(xl[k]):
            x[k] = xl[k] + abs(x[k])
        elif np.isfinite(xu[k]):
            x[k] = xu[k] - abs(x[k])
    return x


# --------------------------------------------------------------------------------------------
# Evaluation of sigma_max on the grid and of the spectral abscissa, with gradients
# --------------------------------------------------------------------------------------------


#: relative shift of the inverse iteration of :func:`_top_singular_triplet`: above the rounding
#: error of the computed eigenvalue (~n eps), so that ``shift I - Gram`` stays positive definite,
#: and small, so that one step amplifies the top eigenvector by ``gap / shift`` (1e6 for a
#: relative gap of 1e-6 to the second singular value)
_INV_SHIFT = 1e-12


def _top_singular_triplet(T: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Largest singular value and its unit singular vectors ``(s1, u1, v1)`` of a ``(n, p, q)`` stack.

    ``s1 = sqrt(lambda_max)`` of the smaller Gram matrix ``M`` (``T T^H`` or ``T^H T``; accurate to
    machine precision relative to ``s1``), and its eigenvector by one step of inverse iteration
    with the shift ``lambda_max (1 + 1e-12)``, which is above the spectrum so that the shifted
    matrix is positive definite. Eigenvalues only plus one batched solve cost about 0.7 of a
    batched ``eigh`` for the 6 x 6 Gram matrices of the VEGA problem (measured); ``eigh`` remains
    the fallback if the solve fails. For ``s1 = 0`` the vectors are zero (zero gradient).
    """
    Th = np.conj(np.swapaxes(T, 1, 2))
    left = T.shape[1] <= T.shape[2]
    M = T @ Th if left else Th @ T
    lam = np.maximum(np.linalg.eigvalsh(M)[:, -1], 0.0)
    n = M.shape[1]
    # start vector: the column of M with the largest norm (it has a component along the top
    # eigenvector unless M = 0)
    j = np.argmax(np.einsum("wij,wij->wj", M.conj(), M).real, axis=1)
    b = np.take_along_axis(M, j[:, None, None], axis=2)  # (n_omega, n, 1)
    shifted = (lam * (1.0 + _INV_SHIFT) + np.finfo(float).tiny)[:, None, None] * np.eye(n) - M
    try:
        with np.errstate(all="ignore"):
            z = np.linalg.solve(shifted, b)[:, :, 0]
            z = z / np.linalg.norm(z, axis=1)[:, None]
    except np.linalg.LinAlgError:  # an exactly singular shifted matrix (never seen): all by eigh
        z = np.full((lam.size, n), np.nan, complex)
    bad = ~np.all(np.isfinite(z), axis=1) & (lam > 0.0)  # lam = 0: zero vectors below
    if np.any(bad):
        z[bad] = np.linalg.eigh(M[bad])[1][:, :, -1]
    s1 = np.sqrt(lam)
    with np.errstate(divide="ignore", invalid="ignore"):
        if left:
            u1 = np.where(s1[:, None] > 0, z, 0.0)
            v1 = np.where(s1[:, None] > 0, np.einsum("wqp,wp->wq", Th, z) / s1[:, None], 0.0)
        else:
            v1 = np.where(s1[:, None] > 0, z, 0.0)
            u1 = np.where(s1[:, None] > 0, np.einsum("wpq,wq->wp", T, z) / s1[:, None], 0.0)
    return s1, u1, v1


#: singular values of the stacked open-loop blocks below this fraction of the largest (per
#: frequency) are round-off: on the VEGA plant the kept ones are >= 1e-5 and the dropped ones
#: <= 1e-18 of the largest
_RANK_RTOL = 1e-12


class _Evaluator:
    """Gridded singular values and spectral abscissae of all closed loops, with gradients in x.

    ``omega > 0`` (``inf`` allowed) uses the open-loop responses computed once and the LFT
    ``T = P11 + P12 K (I - P22 K)^-1 P21``. ``omega = 0`` uses the closed-loop matrices,
    ``T(0) = D_cl - C_cl A_cl^-1 B_cl``, because the open-loop response is singular there for
    plants with integrators (a launcher's drift); with it on the grid a closed-loop pole creeping
    to the origin (invisible to a grid starting at ``omega_min > 0``) makes ``T(0)`` large.

    At a gain with an unstable closed loop (spectral abscissa ``>= 0``) the singular values are
    ``inf``: the H-infinity norm is infinite there while the gridded response is finite and
    often smaller (an unstable real pole barely shows on the grid). IPOPT takes a non-finite
    constraint value as an evaluation error and halves the step, so its iterates stay in the
    stable set instead of crossing it on the infeasible path of the abscissa constraint. On the
    VEGA legacy problem (9 points x 5 starts) this halved the IPOPT iterations (3120 to 1537)
    with the same optima.

    Exact reduction: the columns of ``T(jw)`` lie in the range of ``[P11 P12](jw)`` and its rows
    in the row space of ``[P11; P21](jw)``, whatever ``K``. With orthonormal bases ``Q_w``, ``Z_w``
    of these spaces (SVD once per grid), ``T = Q (Q^H T Z) Z^H`` has the singular values of the
    smaller ``Q^H T Z``, which is what is evaluated. The VEGA design plant's 6 x 9 closed loop
    reduces to 3 x 6 (commands and sensor noises enter alike), so the Gram eigenproblems are
    3 x 3 instead of 6 x 6.
    """

    def __init__(self, parts: list[_Partition], st: _Structure, omega: np.ndarray, _resp=None):
        self.parts, self.st, self.omega = parts, st, np.asarray(omega, float)
        self.has_dc = bool(self.omega.size) and self.omega[0] == 0.0
        if _resp is None:
            w_ol = self.omega[1:] if self.has_dc else self.omega
            _resp = [self._reduced_blocks(pt, w_ol) for pt in parts]
        # per plant: the reduced (P11, P12, P21, P22) on the open-loop grid and the ranks (rQ, rZ)
        self.resp = [r[0] for r in _resp]
        self.ranks = [r[1] for r in _resp]
        self._key = None

    @staticmethod
    def _reduced_blocks(pt: _Partition, w: np.ndarray, ranks=None):
        """Reduced open-loop blocks at the frequencies ``w`` (all ``> 0``) and the ranks used;
        ``ranks = (rQ, rZ)`` imposes at least these (to extend a grid consistently)."""
        B = np.hstack([pt.B1, pt.B2])
        C = np.vstack([pt.C1, pt.C2])
        D = np.block([[pt.D11, pt.D12], [pt.D21, pt.D22]])
        with np.errstate(all="raise"):
            H = freq_resp_matrices(pt.A, B, C, D, w)
        nw, nz = pt.nw, pt.nz
        P11, P12, P21, P22 = H[:, :nz, :nw], H[:, :nz, nw:], H[:, nz:, :nw], H[:, nz:, nw:]
        rq0, rz0 = (None, None) if ranks is None else ranks
        Q, rq = range_basis(H[:, :nz, :], _RANK_RTOL, rq0)  # range of [P11 P12]
        Z, rz = range_basis(np.conj(np.swapaxes(H[:, :, :nw], 1, 2)), _RANK_RTOL, rz0)  # row space of [P11; P21]
        if Q is not None:
            Qh = np.conj(np.swapaxes(Q, 1, 2))
            P11, P12 = Qh @ P11, Qh @ P12
        if Z is not None:
            P11, P21 = P11 @ Z, P21 @ Z
        # contiguous blocks: batched matmuls on strided views cost 2-3x more (measured)
        return tuple(np.ascontiguousarray(b) for b in (P11, P12, P21, P22)), (rq, rz)

    def refined(self, new_omega) -> _Evaluator:
        """The evaluator on ``omega U new_omega``, computing only the new frequencies' responses
        (the same numbers as a new evaluator, unless a new frequency needs a higher rank: then
        everything is recomputed)."""
        omega = np.unique(np.concatenate([self.omega, np.asarray(new_omega, float)]))
        add = np.setdiff1d(omega, self.omega)
        add = add[add != 0.0]  # omega = 0 is evaluated from the closed-loop matrices
        w_old = self.omega[1:] if self.has_dc else self.omega
        w_all = np.concatenate([w_old, add])
        order = np.argsort(w_all, kind="stable")
        if add.size == 0:  # only omega = 0 (or nothing) is new: the open-loop grid is unchanged
            return _Evaluator(self.parts, self.st, omega, _resp=list(zip(self.resp, self.ranks)))
        resp = []
        for k, pt in enumerate(self.parts):
            blocks, ranks = self._reduced_blocks(pt, add, self.ranks[k])
            if ranks != self.ranks[k]:
                return _Evaluator(self.parts, self.st, omega)
            resp.append((tuple(np.ascontiguousarray(np.concatenate([a, b])[order])
                               for a, b in zip(self.resp[k], blocks)), ranks))
        return _Evaluator(self.parts, self.st, omega, _resp=resp)

    @property
    def n_sigma(self) -> int:
        return len(self.parts) * self.omega.size

    @staticmethod
    def _dc(pt: _Partition, cl):
        """``T(0)`` and the factors of ``dT(0) = Tu dK Ty`` (shapes ``(1, ., .)``) from the
        closed-loop matrices ``cl``; ``T(0) = inf`` if ``A_cl`` is singular."""
        Acl, Bcl, Ccl, Dcl, Mi, Ni = cl
        if pt.A.size == 0:
            return Dcl[None], (pt.D12 @ Mi)[None], (Ni @ pt.D21)[None]
        try:
            with np.errstate(all="ignore"):
                X = np.linalg.solve(Acl, Bcl)  # A_cl^-1 B_cl
                Y = np.linalg.solve(Acl.T, Ccl.T).T  # C_cl A_cl^-1
                T0 = Dcl - Ccl @ X
        except np.linalg.LinAlgError:
            T0 = np.full(Dcl.shape, np.inf)
        if not np.all(np.isfinite(T0)):
            inf = np.full(Dcl.shape, np.inf)
            return inf[None], np.zeros((1,) + pt.D12.shape), np.zeros((1,) + pt.D21.shape)
        return T0[None], ((pt.D12 - Y @ pt.B2) @ Mi)[None], (Ni @ (pt.D21 - pt.C2 @ X))[None]

    def _closed_loop_grid(self, k: int, K: np.ndarray, cl=None):
        """``T`` on the grid and the factors ``Tu``, ``Ty`` with ``dT = Tu dK Ty``, as a list of
        chunks ``(T, Tu, Ty)`` in grid order (``omega = 0`` first, unreduced, then the reduced
        open-loop grid); ``cl`` are the closed-loop matrices of plant ``k``
        (:func:`_closed_loop_matrices`) if already known."""
        chunks = []
        if self.has_dc:
            pt = self.parts[k]
            chunks.append(self._dc(pt, _closed_loop_matrices(pt, K) if cl is None else cl))
        P11, P12, P21, P22 = self.resp[k]
        ncon = K.shape[0]
        # push-through: K (I - P22 K)^-1 = (I - K P22)^-1 K, so only ncon x ncon systems are
        # solved: T = P11 + P12 Mi K P21 and (I - P22 K)^-1 P21 = P21 + P22 Mi K P21
        Mi = np.linalg.inv(np.eye(ncon) - K @ P22)  # (n_omega, ncon, ncon)
        KP21 = Mi @ (K @ P21)  # (n_omega, ncon, nw)
        Ty = P21 + P22 @ KP21  # (n_omega, nmeas, nw)
        Tu = P12 @ Mi  # (n_omega, nz, ncon)
        T = P11 + P12 @ KP21
        chunks.append((T, Tu, Ty))
        return chunks

    def sigma(self, K: np.ndarray) -> np.ndarray:
        """Shape ``(n_plants, n_omega)``; no gradient."""
        out = []
        for k in range(len(self.parts)):
            sk = []
            for T, _, _ in self._closed_loop_grid(k, K):
                s = np.full(T.shape[0], np.inf)
                fin = np.all(np.isfinite(T), axis=(1, 2))
                s[fin] = sigma_max_of(T[fin])
                sk.append(s)
            out.append(np.concatenate(sk))
        return np.array(out)

    def _compute(self, x: np.ndarray) -> None:
        key = x.tobytes()
        if key == self._key:
            return
        st = self.st
        K = st.K(x)
        vals, jacs, ab, gab = [], [], [], []
        for k, pt in enumerate(self.parts):
            cl = _closed_loop_matrices(pt, K)
            a_, g_ = _abscissa_grad(pt, cl, st)
            ab.append(a_)
            gab.append(g_)
            # An unstable loop (infinite norm; the grid does not see it, e.g. a real pole through
            # the origin) or a singular A_cl at omega = 0: an evaluation error, so that IPOPT's
            # line search cuts the step back and every iterate stays stable. The grid is not
            # evaluated at an unstable gain.
            chunks = [] if a_ >= 0.0 else self._closed_loop_grid(k, K, cl)
            if a_ >= 0.0 or not all(np.all(np.isfinite(c[0])) for c in chunks):
                vals.append(np.full(self.omega.size, np.inf))
                jacs.append(np.zeros((self.omega.size, st.nx)))
                continue
            for T, Tu, Ty in chunks:
                s1, u1, v1 = _top_singular_triplet(T)
                a = np.einsum("wz,wzc->wc", u1.conj(), Tu)
                b = np.einsum("wyn,wn->wy", Ty, v1)
                G = np.real(a[:, :, None] * b[:, None, :])
                vals.append(s1)
                jacs.append(st.grad_x(G))
        self._vals = np.concatenate(vals + [np.array(ab)])
        self._jac = np.vstack(jacs + [np.array(gab)])
        self._key = key

    def values(self, x: np.ndarray) -> np.ndarray:
        self._compute(np.asarray(x, float).ravel())
        return self._vals

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        self._compute(np.asarray(x, float).ravel())
        return self._jac


def _eig_lr(A: np.ndarray):
    lam, vl, vr = sla.eig(A, left=True, right=True)
    return lam, vl, vr


def _abscissa_grad(pt: _Partition, cl, st: _Structure) -> tuple[float, np.ndarray]:
    """Spectral abscissa of ``A_cl`` and its gradient in ``x`` (rightmost eigenvalue, simple);
    ``cl`` are the closed-loop matrices (:func:`_closed_loop_matrices`)."""
    if pt.A.size == 0:
        return -1.0, np.zeros(st.nx)
    Acl, _, _, _, Mi, Ni = cl
    lam, V = np.linalg.eig(Acl)
    k = int(np.argmax(lam.real))
    # left eigenvector: w^H = row k of V^-1, so that w^H v = 1 (cheaper than LAPACK's left
    # vectors of all eigenvalues, which only this one needs)
    try:
        w = np.linalg.solve(V.T, np.eye(lam.size)[k]).conj()
    except np.linalg.LinAlgError:  # defective: fall back on LAPACK's left eigenvector
        lam, vl, V = _eig_lr(Acl)
        k = int(np.argmax(lam.real))
        w = vl[:, k]
    return float(lam[k].real), st.grad_x(_eig_real_grad(pt, Mi, Ni, w, V[:, k]))


def _eig_real_grad(pt: _Partition, Mi, Ni, w, v) -> np.ndarray:
    """``d Re(lambda) / dK`` for ``dA_cl = B2 Mi dK Ni C2`` (left/right eigenvectors ``w``, ``v``)."""
    den = w.conj() @ v
    r = w.conj() @ pt.B2 @ Mi
    c = Ni @ pt.C2 @ v / den
    return np.real(np.outer(r, c))


def _smoothed_abscissa(parts, st: _Structure, x: np.ndarray, t: float):
    """``(1/t) log sum exp(t Re lambda)`` over all closed-loop eigenvalues of all plants.

    It is an upper bound on the worst spectral abscissa, smooth where the eigenvalues are simple.
    Returns (value, gradient in x, exact worst abscissa).
    """
    K = st.K(x)
    re_all, grads = [], []
    for pt in parts:
        Acl, _, _, _, Mi, Ni = _closed_loop_matrices(pt, K)
        lam, vl, vr = _eig_lr(Acl)
        for k in range(lam.size):
            re_all.append(lam[k].real)
            grads.append(_eig_real_grad(pt, Mi, Ni, vl[:, k], vr[:, k]))
    re_all = np.array(re_all)
    m = re_all.max()
    wts = np.exp(t * (re_all - m))
    f = m + np.log(wts.sum()) / t
    wts /= wts.sum()
    G = np.tensordot(wts, np.array(grads), axes=1)
    return float(f), st.grad_x(G), float(m)


def _worst_abscissa(parts, K) -> float:
    out = -np.inf
    for pt in parts:
        if pt.A.size:
            Acl = _closed_loop_matrices(pt, K)[0]
            out = max(out, float(np.max(np.linalg.eigvals(Acl).real)))
    return out


class _Stabilised(Exception):
    def __init__(self, x):
        super().__init__()
        self.x = x


def _stabilise(parts, st: _Structure, x0: np.ndarray, eps: float, rng, retries: int):
    """Drive the worst closed-loop spectral abscissa below ``-eps`` from ``x0``.

    Attempts: smoothed abscissa (L-BFGS-B) from ``x0``; exact abscissa (BFGS handles the
    nonsmooth max well in practice); then smoothed from random perturbations of growing size.
    Returns ``(x or None, attempts used)``.
    """
    target = -2.0 * eps
    bounds = list(zip(np.where(np.isfinite(st.lb), st.lb / st.scale, None),
                      np.where(np.isfinite(st.ub), st.ub / st.scale, None)))
    for attempt in range(retries):
        if attempt < 2:
            xs = x0.copy()
        else:
            xs = x0 + (attempt - 1) * rng.standard_normal(st.nx)
            xs = np.clip(xs, st.lb / st.scale, st.ub / st.scale)
        try:
            a0 = _worst_abscissa(parts, st.K(xs))
        except ValueError:  # ill-posed at this point
            continue
        if a0 < target:
            return xs, attempt + 1
        t = 0.0 if attempt == 1 else 5.0 / max(abs(a0), 1e-3)

        def fun(x):
            try:
                if t == 0.0:
                    K = st.K(x)
                    f = -np.inf
                    g = np.zeros(st.nx)
                    for pt in parts:
                        a_, g_ = _abscissa_grad(pt, _closed_loop_matrices(pt, K), st)
                        if a_ > f:
                            f, g = a_, g_
                    m = f
                else:
                    f, g, m = _smoothed_abscissa(parts, st, x, t)
            except (ValueError, np.linalg.LinAlgError):
                return 1e6, np.zeros(st.nx)
            if m < target:
                raise _Stabilised(x.copy())
            return f, g

        try:
            minimize(fun, xs, jac=True, method="L-BFGS-B", bounds=bounds,
                     options={"maxiter": 300, "ftol": 1e-14, "gtol": 1e-12})
        except _Stabilised as exc:
            return exc.x, attempt + 1
    return None, retries


# --------------------------------------------------------------------------------------------
# CasADi callbacks
# --------------------------------------------------------------------------------------------


class _JacCallback(ca.Callback):
    def __init__(self, name, ev: _Evaluator, nx: int, nout: int, opts=None):
        ca.Callback.__init__(self)
        self.ev, self.nx, self.nout = ev, nx, nout
        self.construct(name, opts or {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.nx, 1) if i == 0 else ca.Sparsity.dense(self.nout, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.nout, self.nx)

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        # copy-free: the dense (nout, nx) Jacobian in column-major order
        x = np.frombuffer(arg[0], dtype=np.float64)
        np.frombuffer(res[0], dtype=np.float64)[:] = self.ev.jacobian(x).ravel(order="F")
        return 0


class _ConstraintCallback(ca.Callback):
    """``x -> [sigma_max on the grid for each plant; spectral abscissa of each plant]``."""

    def __init__(self, name, ev: _Evaluator, nx: int, opts=None):
        ca.Callback.__init__(self)
        self.ev, self.nx = ev, nx
        self.nout = ev.n_sigma + len(ev.parts)
        self._jac = None
        self.construct(name, opts or {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.nx, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.nout, 1)

    def has_eval_buffer(self):
        # copy-free evaluation on the raw buffers: the DM conversions of eval() cost about 10 %
        # of a VEGA tuning (measured)
        return True

    def eval_buffer(self, arg, res):
        np.frombuffer(res[0], dtype=np.float64)[:] = self.ev.values(np.frombuffer(arg[0], dtype=np.float64))
        return 0

    def has_jacobian(self, *args):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _JacCallback(name, self.ev, self.nx, self.nout, opts)
        return self._jac


class _JoinCallback(ca.Callback):
    """IPOPT iteration callback: stop once the iterate is within ``r`` of a known local optimum.

    A multi-start search need not converge a start again to an optimum that an earlier start has
    already found and certified (the idea of multi-level single linkage): the start is recorded
    as having *joined* it. Closeness is per scaled gain, ``|x - x_k| <= r (|x_k| + 0.1)``.
    """

    def __init__(self, name, known: list[np.ndarray], nx: int, ng: int, r: float):
        ca.Callback.__init__(self)
        self.known, self.nx, self.ng, self.r = known, nx, ng, r
        self.joined: int | None = None
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx + 1, 1)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng, 1)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        x = np.array(arg[0]).ravel()[: self.nx]
        for k, xk in enumerate(self.known):
            if np.all(np.abs(x - xk) <= self.r * (np.abs(xk) + 0.1)):
                self.joined = k
                return [1]
        return [0]


#: initial BFGS matrix ``B0 * I``, used for the first step only (then Shanno-Phua rescaling)
_BFGS_B0 = 1e-3


#: smallest eigenvalue of the BFGS matrix relative to its largest (measured on the 9 VEGA
#: points: 1e-8 left 400-iteration crawls under IPOPT's inertia regularisation, 1e-6 none)
_BFGS_COND_MIN = 1e-6


class _BFGSHessian(ca.Callback):
    """Dense damped-BFGS approximation of the Hessian of the Lagrangian, as IPOPT's ``hess_lag``.

    The NLP has only ``nx + 1`` variables (gains and gamma; gamma enters linearly), so a dense
    BFGS matrix of the ``x`` block costs nothing, while IPOPT's own limited-memory mode spends
    about 1 ms per iteration in low-rank updates of its KKT solves (measured: 1.5 ms against
    0.5 ms per iteration with 101 constraints). Each call takes the pair ``s = x - x_prev``,
    ``y = (J(x) - J(x_prev))^T lam`` (the current multipliers, as in SQP), Powell-damped so that
    ``s^T y >= 0.2 s^T B s``, with eigenvalues clipped to ``_BFGS_COND_MIN`` of the largest so
    that the matrix stays positive definite in floating point; the first pair rescales the
    initial ``B0 I`` to ``(y^T y / s^T y) I`` (Shanno-Phua). Each solve starts afresh (carrying
    ``B`` over to the warm-started re-solves made them slower: it had the old gamma scale).
    """

    def __init__(self, name, ev: _Evaluator, nx: int, ng: int, g_scale: float):
        ca.Callback.__init__(self)
        self.ev, self.nx, self.ng, self.g_scale = ev, nx, ng, g_scale
        self.B = None
        self._scaled = False
        self._x = self._J = None
        # nonzeros of the upper triangle in column-major order: column j holds rows 0..j
        rows, cols = np.triu_indices(nx + 1)
        order = np.lexsort((rows, cols))
        self._triu = (rows[order], cols[order])
        self.construct(name, {})

    def get_n_in(self):
        return 4  # x, p, lam_f, lam_g

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return [ca.Sparsity.dense(self.nx + 1, 1), ca.Sparsity(0, 0), ca.Sparsity.dense(1, 1),
                ca.Sparsity.dense(self.ng, 1)][i]

    def get_sparsity_out(self, i):
        return ca.Sparsity.upper(self.nx + 1)

    def _hessian(self, x: np.ndarray, lam: np.ndarray) -> np.ndarray:
        lam = np.concatenate([lam[: self.ev.n_sigma] / self.g_scale, lam[self.ev.n_sigma:]])
        J = self.ev.jacobian(x).copy()
        if self.B is None:
            self.B = _BFGS_B0 * np.eye(self.nx)
        elif self._x is not None:
            self._update(x - self._x, (J - self._J).T @ lam)
        self._x, self._J = x.copy(), J
        H = np.zeros((self.nx + 1, self.nx + 1))
        H[: self.nx, : self.nx] = self.B
        return H

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        H = self._hessian(np.frombuffer(arg[0], dtype=np.float64)[: self.nx],
                          np.frombuffer(arg[3], dtype=np.float64))
        np.frombuffer(res[0], dtype=np.float64)[:] = H[self._triu]
        return 0

    def _update(self, s: np.ndarray, y: np.ndarray) -> None:
        if not np.all(np.isfinite(y)) or np.linalg.norm(s) <= 1e-14 * (1.0 + np.linalg.norm(self._x)):
            return
        if not self._scaled:
            sy = s @ y
            if sy > 0:
                self.B = np.eye(self.nx) * (y @ y) / sy
                self._scaled = True
        Bs = self.B @ s
        sBs = s @ Bs
        if sBs <= 0:
            return
        sy = s @ y
        if sy < 0.2 * sBs:  # Powell damping
            th = 0.8 * sBs / (sBs - sy)
            y = th * y + (1.0 - th) * Bs
            sy = s @ y
        B = self.B - np.outer(Bs, Bs) / sBs + np.outer(y, y) / sy
        # keep B numerically positive definite: an eigenvalue ratio near 1/eps makes MUMPS see
        # negative pivots and IPOPT regularise every step (seen: steps of 1e-4 for 400 iterations)
        lam, V = np.linalg.eigh(0.5 * (B + B.T))
        lam = np.maximum(lam, _BFGS_COND_MIN * lam[-1])
        self.B = (V * lam) @ V.T


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StartRecord:
    """One random start of :func:`hinfstruct`.

    ``gamma`` is the exact norm of this start's final closed loop (``inf`` if it failed);
    ``gamma_grid`` its gridded lower bound; ``iterations`` the total IPOPT iterations over the
    certification re-solves; ``stab_attempts`` the stabilising-phase attempts (0 if the random
    start was already stable); ``K_stab`` the gain after the stabilising phase (``K0`` if none was
    needed); ``status`` the last IPOPT status or the failure reason; ``omega_peak`` the frequency
    (rad/s) of the exact norm of the worst plant (``nan`` if it failed).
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


@dataclass(frozen=True)
class HinfstructResult:
    """Result of :func:`hinfstruct`.

    Attributes
    ----------
    K : ndarray
        Best gain found, shape ``(ncon, nmeas)``.
    gamma : float
        *Exact* H-infinity norm of ``Fl(P, K)`` (worst over the plants), from
        :func:`synthesis.norms.hinf_norm`; ``inf`` if no stabilising gain was found.
    gamma_grid : float
        Largest singular value over the final grid ``omega`` (worst plant): a *lower bound*.
    omega_peak : float
        Frequency of the exact peak (rad/s) on the worst plant.
    success : bool
        True if the closed loops are stable and ``gamma_grid`` is within ``tol`` of ``gamma``.
    message : str
        Human-readable summary.
    starts : list of StartRecord
        Per-start records.
    omega : ndarray
        Final frequency grid (initial grid plus certification frequencies).
    """

    K: np.ndarray
    gamma: float
    gamma_grid: float
    omega_peak: float
    success: bool
    message: str
    starts: list = field(default_factory=list)
    omega: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def to_pandas(self):
        """Per-start statistics as a ``pandas.DataFrame`` (one row per start)."""
        import pandas as pd

        rows = []
        for r in self.starts:
            rows.append({
                "start": r.index, "gamma": r.gamma, "gamma_grid": r.gamma_grid,
                "omega_peak": r.omega_peak, "iterations": r.iterations, "time": r.time, "status": r.status,
                "stab_attempts": r.stab_attempts, "refinements": r.refinements,
                "certified": r.certified, "K0": r.K0.ravel().tolist(),
                "K_stab": r.K_stab.ravel().tolist(), "K": r.K.ravel().tolist(),
            })
        return pd.DataFrame(rows).set_index("start")


# --------------------------------------------------------------------------------------------
# Solver
# --------------------------------------------------------------------------------------------


#: relative offsets of the frequencies added around each finite exact peak at a refinement: a
#: cluster keeps the peak resolved while the gains move (a single point lets a sharp resonance
#: slide off it), so the gridded optimum approaches the exact one and the gains do not depend on
#: the refinement path (measured on the VEGA problem: gains reproducible to ~0.1 %)
_CLUSTER = (0.003, 0.01, 0.03)


def _refinement_frequencies(peaks) -> np.ndarray:
    """Frequencies to add to the grid for the exact peaks ``peaks`` (rad/s).

    A finite peak adds itself and the cluster ``w (1 +- r)``, ``r`` in :data:`_CLUSTER`. A peak
    at ``omega = inf`` (the closed-loop feedthrough, ``sigma_max(D_cl)``) adds ``inf`` itself:
    the open-loop response there is ``D``, evaluated exactly. A peak at ``omega = 0`` adds ``0``
    (evaluated from the closed-loop matrices, see :class:`_Evaluator`).
    """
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


def _exact_worst(plants, K, nmeas, ncon) -> tuple[float, float, list[float]]:
    """Exact worst-plant norm, its peak frequency and the peak frequency of every plant."""
    worst, wpk, peaks = -np.inf, np.nan, []
    for P in plants:
        r = hinf_norm(lft_lower(P, K, nmeas, ncon))
        peaks.append(r.omega_peak)
        if r.gamma > worst:
            worst, wpk = r.gamma, r.omega_peak
    return float(worst), float(wpk), peaks


@dataclass
class _Warm:
    """IPOPT primal-dual point of a previous solve, to warm-start the re-solve on a refined grid."""

    omega: np.ndarray  # grid of the previous solve
    lam_sigma: np.ndarray  # (n_plants, n_omega) multipliers of the sigma constraints
    lam_abscissa: np.ndarray  # (n_plants,)
    lam_x: np.ndarray  # bound multipliers of (x, gamma)
    g_scale: float  # scale of gamma in the previous solve

    def multipliers(self, omega: np.ndarray, g_scale: float) -> tuple[np.ndarray, np.ndarray]:
        """``(lam_g, lam_x)`` for the new grid ``omega`` (a superset of the old one, 0 at the new
        points) and gamma scale: the sigma multipliers sum to 1 whatever the scale, those of the
        abscissa and of the gain bounds scale as ``1 / g_scale``."""
        idx = np.searchsorted(omega, self.omega)
        lam = np.zeros((self.lam_sigma.shape[0], omega.size))
        lam[:, idx] = self.lam_sigma
        r = self.g_scale / g_scale
        lam_x = self.lam_x.copy()
        lam_x[:-1] *= r
        return np.concatenate([lam.ravel(), r * self.lam_abscissa]), lam_x


#: IPOPT options of a warm-started re-solve after a grid refinement: start near the previous
#: optimum with a small barrier parameter (the previous duals are nearly optimal)
_WARM_OPTIONS = {"warm_start_init_point": "yes", "mu_init": 1e-6, "warm_start_bound_push": 1e-9,
                 "warm_start_bound_frac": 1e-9, "warm_start_slack_bound_push": 1e-9,
                 "warm_start_slack_bound_frac": 1e-9, "warm_start_mult_bound_push": 1e-9}


def _solve_nlp(ev: _Evaluator, st: _Structure, x0, eps, ipopt_opts, max_iter, warm: _Warm | None = None,
               hessian: str = "bfgs", join: tuple | None = None):
    """One IPOPT solve of the epigraph NLP on the grid of ``ev`` from ``x0``.

    ``join = (known optima (scaled x), r)`` stops the solve when the iterate comes within ``r`` of
    one of them (:class:`_JoinCallback`). Returns ``(x, iterations, status, warm, joined)``:
    ``warm`` holds the final multipliers, ``joined`` the index of the optimum joined or ``None``.
    """
    nx = st.nx
    cb = _ConstraintCallback("hinf_cons", ev, nx)
    sig0 = ev.values(x0)[: ev.n_sigma]
    if not np.all(np.isfinite(sig0)):  # callers pass stable points; never start on an error
        return x0, 0, "nlp error: the starting point is not a stable loop", None, None
    g_scale = max(float(np.max(sig0)), 1e-12)
    X = ca.MX.sym("x", nx)
    G = ca.MX.sym("g")
    c = cb(X)
    cons = ca.vertcat(c[: ev.n_sigma] / g_scale - G, c[ev.n_sigma:])
    opts = {
        # an evaluation error (inf: unstable loop, or A_cl singular at omega = 0) makes IPOPT cut
        # the step back, which is the intended handling: CasADi need not print a warning for it
        "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "show_eval_warnings": False,
        "ipopt.max_iter": max_iter, "ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-6,
        "ipopt.acceptable_iter": 10, "ipopt.mu_strategy": "adaptive",
        # no forced iterative-refinement step of the KKT solves (IPOPT still refines when the
        # residual test asks for it): a quarter less of IPOPT's own time on the VEGA problem,
        # the same optima and iteration counts within 2 % (measured)
        "ipopt.min_refinement_steps": 0,
    }
    if hessian == "bfgs":  # validated by hinfstruct: else 'limited-memory'
        opts["hess_lag"] = _BFGSHessian("hinf_hess", ev, nx, cb.nout, g_scale)
    else:
        opts["ipopt.hessian_approximation"] = "limited-memory"
    joiner = None
    if join is not None and join[0]:
        joiner = _JoinCallback("hinf_join", list(join[0]), nx, cb.nout, join[1])
        opts["iteration_callback"] = joiner
    if warm is not None:
        opts.update({f"ipopt.{k}": v for k, v in _WARM_OPTIONS.items()})
    opts.update({f"ipopt.{k}": v for k, v in (ipopt_opts or {}).items()})
    solver = ca.nlpsol("hinfstruct", "ipopt", {"x": ca.vertcat(X, G), "f": G, "g": cons}, opts)
    xl = np.where(np.isfinite(st.lb), st.lb / st.scale, -np.inf)
    xu = np.where(np.isfinite(st.ub), st.ub / st.scale, np.inf)
    lbx = np.concatenate([xl, [0.0]])
    ubx = np.concatenate([xu, [np.inf]])
    ubg = np.concatenate([np.zeros(ev.n_sigma), np.full(len(ev.parts), -eps)])
    v0 = np.concatenate([x0, [float(np.max(sig0)) / g_scale * (1 + 1e-6)]])
    args = dict(x0=v0, lbx=lbx, ubx=ubx, lbg=-np.inf, ubg=ubg)
    if warm is not None:
        lam_g0, lam_x0 = warm.multipliers(ev.omega, g_scale)
        args.update(lam_g0=lam_g0, lam_x0=lam_x0)
    try:
        sol = solver(**args)
    except RuntimeError as exc:  # e.g. a singular loop met inside the callback
        return x0, 0, f"nlp error: {exc}"[:200], None, None
    stats = solver.stats()
    # IPOPT relaxes bounds by ~1e-8 (bound_relax_factor): clip so that bounds hold exactly
    x = np.clip(np.array(sol["x"]).ravel()[:nx], xl, xu)
    lam_g = np.array(sol["lam_g"]).ravel()
    new_warm = _Warm(ev.omega.copy(), lam_g[: ev.n_sigma].reshape(len(ev.parts), -1),
                     lam_g[ev.n_sigma:], np.array(sol["lam_x"]).ravel(), g_scale)
    joined = None if joiner is None else joiner.joined
    return x, int(stats.get("iter_count", 0)), str(stats.get("return_status", "?")), new_warm, joined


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
    tol: float = 1e-3,
    max_refine: int = 10,
    stability_margin: float = 1e-6,
    stab_retries: int = 6,
    max_iter: int = 500,
    ipopt_options: dict | None = None,
    hessian: str = "bfgs",
    join_radius: float = 0.05,
) -> HinfstructResult:
    """Structured H-infinity synthesis of a static gain ``u = K y``.

    Parameters
    ----------
    P : control.StateSpace or sequence of control.StateSpace
        Generalised plant(s). The last ``nmeas`` outputs are measurements and the last ``ncon``
        inputs are controls. With several plants the worst norm over the list is minimised
        (multi-model design); all plants must have the same dimensions.
    nmeas, ncon : int
        Number of measurements and controls; ``K`` has shape ``(ncon, nmeas)``.
    starts : int
        Number of random starts.
    seed : int or numpy.random.Generator
        Seed of the random starts (reproducible).
    omega : array_like, optional
        Initial frequency grid (rad/s, ``>= 0``). Default :func:`default_grid` (about 120 points
        between ``1e-2 min|pole|`` and ``1e2 max|pole|``). ``0`` is evaluated from the
        closed-loop matrices (valid for plants with integrators). Certification frequencies are
        appended (``np.inf`` for a feedthrough peak: the response there is ``D``; ``0`` for a
        DC peak).
    K_fixed : array_like or (mask, values), optional
        Fixed entries. Either an array shaped ``(ncon, nmeas)`` with ``NaN`` at the free entries
        and the fixed values elsewhere, or a tuple ``(mask, values)`` with ``mask`` True at the
        fixed entries.
    K_bounds : (lower, upper), optional
        Elementwise bounds on ``K`` (broadcastable to ``(ncon, nmeas)``, ``+-inf`` allowed).
        Ignored for fixed entries.
    K_scale : array_like, optional
        Typical magnitude of each gain; the optimisation runs on ``K / K_scale``. Default: half
        the width of a finite box, else the magnitude of a finite bound, else 1.
    tol : float
        Relative tolerance between the gridded and the exact norm for certification.
    max_refine : int
        Maximum number of grid refinements (re-solves) per start.
    stability_margin : float
        ``eps`` of the constraint ``spectral abscissa(A_cl) <= -eps``.
    stab_retries : int
        Attempts of the stabilising phase per start.
    max_iter : int
        IPOPT iteration limit per solve.
    ipopt_options : dict, optional
        Extra IPOPT options (without the ``ipopt.`` prefix).
    hessian : {'bfgs', 'limited-memory'}
        Hessian of the Lagrangian: a dense damped BFGS matrix passed to IPOPT as its exact
        Hessian (default; cheap for the few gains of a structured controller), or IPOPT's own
        limited-memory quasi-Newton approximation.
    join_radius : float
        A start whose iterate comes within this relative distance of an optimum already found and
        certified by an earlier start (``|x - x_k| <= r (|x_k| + 0.1)`` per scaled gain) stops
        there: its record says which start it joined, with the exact norm of its own last gain,
        not certified. ``0`` converges (and certifies) every start fully. On the VEGA legacy
        problem (9 points x 5 starts) 0.05 took 7 % fewer IPOPT iterations than 0.02, with the
        same optima (measured).

    Returns
    -------
    HinfstructResult
        ``gamma`` is the exact norm of the returned closed loop (worst plant); ``gamma_grid`` is a
        lower bound over the final grid. The gain is a local optimum (best of the starts).

    Raises
    ------
    ValueError
        On inconsistent dimensions, non-finite plant data or invalid structure/bounds.
    """
    plants = [P] if isinstance(P, control.StateSpace) else list(P)
    if not plants:
        raise ValueError("no plant given")
    parts = [_partition(p, nmeas, ncon) for p in plants]
    dims = {(p.ninputs, p.noutputs) for p in plants}
    if len(dims) != 1:
        raise ValueError(f"all plants must have the same input/output dimensions, got {dims}")
    if int(starts) < 1:
        raise ValueError("starts must be >= 1")
    if hessian not in ("bfgs", "limited-memory"):
        raise ValueError(f"hessian must be 'bfgs' or 'limited-memory', got {hessian!r}")
    if not (np.isfinite(join_radius) and join_radius >= 0):
        raise ValueError(f"join_radius must be finite and >= 0, got {join_radius!r}")
    st = _structure(ncon, nmeas, K_fixed, K_bounds, K_scale)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    grid = default_grid(plants) if omega is None else np.asarray(omega, float).ravel()
    if grid.size == 0 or np.any(np.isnan(grid)) or np.any(grid < 0):
        raise ValueError("omega must be a non-empty array of frequencies >= 0 (np.inf allowed)")
    grid = np.unique(grid)
    eps = float(stability_margin)

    try:
        ev = _Evaluator(parts, st, grid)
    except (FloatingPointError, np.linalg.LinAlgError):
        raise ValueError("open-loop plant response is singular on the grid (pole on the grid?)") from None

    records: list[StartRecord] = []
    optima_x: list[np.ndarray] = []  # scaled gains of the certified optima found so far
    optima_start: list[int] = []
    join_radius = float(join_radius)
    n_stab_fail = 0
    for i in range(int(starts)):
        t0 = time.perf_counter()
        x0 = _random_start(st, rng)
        K0 = st.K(x0)
        try:
            a0 = _worst_abscissa(parts, K0)
        except ValueError:
            a0 = np.inf
        stab_attempts = 0
        if not a0 < -2 * eps:
            xs, stab_attempts = _stabilise(parts, st, x0, eps, rng, stab_retries)
            if xs is None:
                n_stab_fail += 1
                records.append(StartRecord(i, K0, K0, K0, np.inf, np.inf, 0, time.perf_counter() - t0,
                                           "stabilisation failed", stab_attempts, 0, False))
                continue
        else:
            xs = x0
        x, iters, refinements, status, certified = xs, 0, 0, "", False
        gamma_ex, gamma_gr = np.inf, np.inf
        warm = None
        while True:
            join = (optima_x, join_radius) if (warm is None and join_radius > 0) else None
            x_new, it, status, warm, joined = _solve_nlp(ev, st, x, eps, ipopt_options, max_iter, warm, hessian,
                                                         join)
            iters += it
            K = st.K(x_new)
            try:
                stable = _worst_abscissa(parts, K) < 0
            except ValueError:
                stable = False
            if not stable:
                # keep the last stable iterate (the starting point of this solve is stable)
                status = f"{status}; unstable result discarded"
                K = st.K(x)
                x_new = x
            x = x_new
            gamma_ex, w_pk, peaks = _exact_worst(plants, K, nmeas, ncon)
            gamma_gr = float(np.max(ev.sigma(K)))
            certified = gamma_gr >= gamma_ex * (1.0 - tol)
            if joined is not None and stable:
                status = f"joined the optimum of start {optima_start[joined]}"
                break
            if certified or refinements >= max_refine or not stable:
                break
            # add the exact peak of every plant not resolved by the grid, then re-solve
            new_w = np.setdiff1d(_refinement_frequencies(peaks), grid)
            if new_w.size == 0:
                break
            grid = np.unique(np.concatenate([grid, new_w]))
            ev = ev.refined(new_w)
            refinements += 1
        records.append(StartRecord(i, K0, st.K(xs), K, gamma_ex, gamma_gr, iters, time.perf_counter() - t0,
                                   status, stab_attempts, refinements, bool(certified), float(w_pk)))
        if certified and joined is None and np.isfinite(gamma_ex):
            optima_x.append(x.copy())
            optima_start.append(i)

    good = [r for r in records if np.isfinite(r.gamma)]
    if not good:
        K_last = records[-1].K
        return HinfstructResult(K_last, np.inf, np.inf, np.nan, False,
                                f"no stabilising gain found from {starts} starts "
                                f"({n_stab_fail} stabilisation failures)", records, grid)
    best = min(good, key=lambda r: r.gamma)
    # Re-evaluate the best gain on the final grid (it may have grown after this start); its exact
    # norm is the one in its record (same gain).
    gamma_ex, w_pk = best.gamma, best.omega_peak
    gamma_gr = float(np.max(ev.sigma(best.K)))  # ev: the evaluator of the final grid
    certified = gamma_gr >= gamma_ex * (1.0 - tol)
    msg = (f"best of {starts} starts: gamma = {gamma_ex:.6g} (exact), grid bound {gamma_gr:.6g}; "
           f"{len(good)} starts converged to a stable loop, {n_stab_fail} stabilisation failures")
    if not certified:
        msg += f"; grid not certified to tol={tol:g}"
    return HinfstructResult(best.K.copy(), gamma_ex, gamma_gr, w_pk, bool(certified), msg, records, grid)
