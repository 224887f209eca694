"""Closed-loop peaks of ``sigma_max(T(j w))`` and spectral abscissae with gradients, for
:func:`synthesis.hinfstruct`.

The controller is a static gain ``Kbig`` of the plant augmented by the controller states
(:func:`augment`), a function of the tuner's variables ``x``
(:class:`synthesis.tunable.CompiledController`).

At a gain, every response is computed from the closed loop's own realisation
``T(s) = D_cl + C_cl (s I - A_cl)^-1 B_cl`` (never from open-loop responses, which are huge next
to open-loop poles on the imaginary axis or at low frequency for a plant with integrators, where
an LFT of them cancels in floating point and a gridded value can exceed the exact norm by
orders of magnitude): in modal form ``C_cl V diag(1/(s - lambda)) V^-1 B_cl`` when the
eigenvectors are well conditioned (the eigendecomposition is needed for the stability test
anyway), else by a solve per frequency. The performance channels are first compressed exactly
(the K-independent ranges of ``[C1 D11 D12]`` and ``[B1; D11; D21]'``).

The pieces of the minimax are the *local peaks*: the grid's local maxima within a band of the
largest value, each refined to the peak of the continuous curve next to it (regula falsi on
``d sigma / d log w``, analytic), with the gradient ``Re(u^H dT v)``, ``dT = Tu dK Ty``, at the
peak frequency (envelope theorem). The sampled curves' maxima would jump between grid points as
the gains move.

Length: the closed-loop evaluation the SQP, the polish and the stabilisation all call (the
partition, the static LFT, the grid, the peak refinement and their gradients); one numerical
kernel whose pieces are tested against each other, kept in one place so that the compiled
modal kernel (``_kernel``) has one reference to equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from .._freq import range_basis, sigma_max_of, ss_matrices
from ..norms import _balance
from ._kernel import kernel as _modal_kernel

__all__ = ["Partition", "partition", "augment", "compress", "closed_loop_matrices", "ClosedLoop", "Evaluator",
           "Peaks", "MODAL_COND_MAX", "top_singular_triplet", "abscissa_grad", "worst_abscissa",
           "smoothed_abscissa"]

#: condition number of the closed-loop eigenvector matrix above which the response is computed by
#: solves instead of the modal form (whose error grows as ``eps cond(V)``)
MODAL_COND_MAX = 1e6


@dataclass(frozen=True)
class Partition:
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

    @property
    def n(self) -> int:
        return self.A.shape[0]


def partition(P: control.StateSpace, nmeas: int, ncon: int, what: str = "plant", balance: bool = False) -> Partition:
    """Split ``P`` (last ``nmeas`` outputs measured, last ``ncon`` inputs controls); with
    ``balance`` the realisation is first balanced (SLICOT TB01ID: same response, better scaled
    resolvents). ``what`` names the plant in error messages."""
    if not isinstance(P, control.StateSpace):
        raise ValueError(f"{what} must be a control.StateSpace, got {type(P).__name__}")
    if P.dt not in (0, None):
        raise ValueError(f"{what}: only continuous-time plants are supported")
    if int(nmeas) != nmeas or int(ncon) != ncon or nmeas < 1 or ncon < 1:
        raise ValueError(f"nmeas and ncon must be positive integers, got {nmeas}, {ncon}")
    if nmeas >= P.noutputs or ncon >= P.ninputs:
        raise ValueError(
            f"{what} has {P.noutputs} outputs and {P.ninputs} inputs: nmeas={nmeas} and "
            f"ncon={ncon} must leave at least one performance output and one disturbance input"
        )
    mats = ss_matrices(P)
    if not all(np.all(np.isfinite(m)) for m in mats):
        raise ValueError(f"{what}: plant matrices contain non-finite entries")
    A, B, C, D = _balance(mats) if balance else mats
    nw, nz = P.ninputs - ncon, P.noutputs - nmeas
    return Partition(A, B[:, :nw], B[:, nw:], C[:nz], C[nz:], D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:])


def augment(pt: Partition, nk: int) -> Partition:
    """The plant augmented by ``nk`` controller states: inputs ``[w; u; dx_k/dt]``, outputs
    ``[z; y; x_k]``, so that a controller ``(Ak, Bk, Ck, Dk)`` is the static gain
    ``[[Dk, Ck], [Bk, Ak]]`` from ``[y; x_k]`` to ``[u; dx_k/dt]``."""
    if nk == 0:
        return pt
    n, ncon, nmeas = pt.n, pt.B2.shape[1], pt.C2.shape[0]
    Z = np.zeros
    return Partition(
        np.block([[pt.A, Z((n, nk))], [Z((nk, n)), Z((nk, nk))]]),
        np.vstack([pt.B1, Z((nk, pt.nw))]),
        np.block([[pt.B2, Z((n, nk))], [Z((nk, ncon)), np.eye(nk)]]),
        np.hstack([pt.C1, Z((pt.nz, nk))]),
        np.block([[pt.C2, Z((nmeas, nk))], [Z((nk, n)), np.eye(nk)]]),
        pt.D11,
        np.hstack([pt.D12, Z((pt.nz, nk))]),
        np.vstack([pt.D21, Z((nk, pt.nw))]),
        np.block([[pt.D22, Z((nmeas, nk))], [Z((nk, ncon)), Z((nk, nk))]]),
    )


def static_lft_gain(pt: Partition, K: np.ndarray):
    """``L = (I - K D22)^-1 K`` and the inverses ``Mi = (I - K D22)^-1``, ``Ni = (I - D22 K)^-1``."""
    ncon, nmeas = K.shape
    if not pt.D22.any():  # strictly proper from u to y (the usual case)
        return K, np.eye(ncon), np.eye(nmeas)
    M = np.eye(ncon) - K @ pt.D22
    N = np.eye(nmeas) - pt.D22 @ K
    try:
        Mi = np.linalg.inv(M)
        cond = np.linalg.norm(M, np.inf) * np.linalg.norm(Mi, np.inf)
    except np.linalg.LinAlgError:
        cond = np.inf
    if not cond <= 1e12:
        raise ValueError("ill-posed feedback loop: I - D22 K is (numerically) singular")
    return Mi @ K, Mi, np.linalg.inv(N)


def closed_loop_matrices(pt: Partition, K: np.ndarray):
    """``(A_cl, B_cl, C_cl, D_cl, Mi, Ni)`` of ``u = K y``."""
    L, Mi, Ni = static_lft_gain(pt, K)
    return (pt.A + pt.B2 @ L @ pt.C2, pt.B1 + pt.B2 @ L @ pt.D21, pt.C1 + pt.D12 @ L @ pt.C2,
            pt.D11 + pt.D12 @ L @ pt.D21, Mi, Ni)


# --------------------------------------------------------------------------------------------
# singular triplets, spectral abscissa
# --------------------------------------------------------------------------------------------

#: relative shift of the inverse iteration of :func:`top_singular_triplet`: above the rounding
#: error of the computed eigenvalue (~n eps), so that ``shift I - Gram`` stays positive definite,
#: and small, so that one step amplifies the top eigenvector by ``gap / shift``
_INV_SHIFT = 1e-12


def top_singular_triplet(T: np.ndarray):
    """Largest singular value and unit singular vectors ``(s1, u1, v1)`` of a ``(n, p, q)`` stack.

    ``s1 = sqrt(lambda_max)`` of the smaller Gram matrix, its eigenvector by one step of inverse
    iteration with the shift ``lambda_max (1 + 1e-12)`` (``eigh`` as the fallback). For
    ``s1 = 0`` the vectors are zero (zero gradient).
    """
    Th = np.conj(np.swapaxes(T, 1, 2))
    left = T.shape[1] <= T.shape[2]
    M = T @ Th if left else Th @ T
    lam = np.maximum(np.linalg.eigvalsh(M)[:, -1], 0.0)
    n = M.shape[1]
    j = np.argmax(np.einsum("wij,wij->wj", M.conj(), M).real, axis=1)
    b = np.take_along_axis(M, j[:, None, None], axis=2)
    shifted = (lam * (1.0 + _INV_SHIFT) + np.finfo(float).tiny)[:, None, None] * np.eye(n) - M
    try:
        with np.errstate(all="ignore"):
            z = np.linalg.solve(shifted, b)[:, :, 0]
            z = z / np.linalg.norm(z, axis=1)[:, None]
    except np.linalg.LinAlgError:
        z = np.full((lam.size, n), np.nan, complex)
    bad = ~np.all(np.isfinite(z), axis=1) & (lam > 0.0)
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


def _eig_real_grad_K(pt: Partition, Mi, Ni, w, v) -> np.ndarray:
    """``d Re(lambda) / dK`` for ``dA_cl = B2 Mi dK Ni C2`` (left/right eigenvectors ``w``, ``v``)."""
    den = w.conj() @ v
    return np.real(np.outer(w.conj() @ pt.B2 @ Mi, Ni @ pt.C2 @ v / den))


def abscissa_grad(pt: Partition, cl, ctrl, x) -> tuple[float, np.ndarray]:
    """Spectral abscissa of ``A_cl`` and its gradient in ``x`` (rightmost eigenvalue)."""
    if pt.n == 0:
        return -1.0, np.zeros(ctrl.nx)
    Acl, _, _, _, Mi, Ni = cl
    lam, V = np.linalg.eig(Acl)
    k = int(np.argmax(lam.real))
    try:
        w = np.linalg.solve(V.T, np.eye(lam.size)[k]).conj()
        if not np.all(np.isfinite(w)):
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        import scipy.linalg as sla

        lam, vl, V = sla.eig(Acl, left=True, right=True)
        k = int(np.argmax(lam.real))
        w = vl[:, k]
    return float(lam[k].real), ctrl.grad(_eig_real_grad_K(pt, Mi, Ni, w, V[:, k]), x)


def worst_abscissa(parts, K) -> float:
    """Largest spectral abscissa of the closed loops of all plants (``inf`` if ill-posed)."""
    out = -np.inf
    for pt in parts:
        if pt.n:
            try:
                Acl = closed_loop_matrices(pt, K)[0]
            except ValueError:
                return np.inf
            out = max(out, float(np.max(np.linalg.eigvals(Acl).real)))
    return out


def smoothed_abscissa(parts, ctrl, x: np.ndarray, t: float):
    """``(1/t) log sum exp(t Re lambda)`` over all closed-loop eigenvalues of all plants (an upper
    bound on the worst abscissa, smooth where the eigenvalues are simple): value, gradient in
    ``x`` and the exact worst abscissa."""
    import scipy.linalg as sla

    K = ctrl.K(x)
    re_all, facs = [], []
    for pt in parts:
        if pt.n == 0:
            continue
        Acl, _, _, _, Mi, Ni = closed_loop_matrices(pt, K)
        lam, vl, vr = sla.eig(Acl, left=True, right=True)
        re_all.append(lam.real)
        # every eigenvalue's d Re(lambda_k) / dK = Re(outer(a_k, b_k)) at once (as
        # _eig_real_grad_K, one matrix product instead of a Python loop over the eigenvalues)
        den = np.einsum("ik,ik->k", vl.conj(), vr)
        facs.append((vl.conj().T @ (pt.B2 @ Mi), (Ni @ pt.C2 @ vr) / den))
    re_cat = np.concatenate(re_all)
    m = re_cat.max()
    wts = np.exp(t * (re_cat - m))
    f = m + np.log(wts.sum()) / t
    wts /= wts.sum()
    G, i0 = 0.0, 0
    for a, b in facs:
        k = a.shape[0]
        G = G + np.real(a.T @ (wts[i0:i0 + k, None] * b.T))
        i0 += k
    return float(f), ctrl.grad(G, x), float(m)


# --------------------------------------------------------------------------------------------
# evaluator
# --------------------------------------------------------------------------------------------

#: singular values of ``[C1 D11 D12]`` (``[B1; D11; D21]'``) below this fraction of the largest are
#: dropped by :func:`compress` (round-off; as ``synthesis.norms._IO_RTOL``)
_IO_RTOL = 1e-13


def compress(pt: Partition) -> Partition:
    """Exact compression of the performance channels: with orthonormal bases ``Q`` of the range of
    ``[C1 D11 D12]`` and ``Z`` of the range of ``[B1; D11; D21]'``, every closed loop satisfies
    ``T = Q (Q' T Z) Z'``, so ``Q' T Z`` has the same singular values with fewer channels (as
    when commands and sensor noises enter a plant alike)."""
    Q, _ = range_basis(np.hstack([pt.C1, pt.D11, pt.D12])[None], _IO_RTOL)
    Z, _ = range_basis(np.vstack([pt.B1, pt.D11, pt.D21]).T[None], _IO_RTOL)
    C1, D11, D12, B1, D21 = pt.C1, pt.D11, pt.D12, pt.B1, pt.D21
    if Q is not None:
        Q = Q[0]
        C1, D11, D12 = Q.T @ C1, Q.T @ D11, Q.T @ D12
    if Z is not None:
        Z = Z[0]
        B1, D11, D21 = B1 @ Z, D11 @ Z, D21 @ Z
    return Partition(pt.A, B1, pt.B2, C1, pt.C2, D11, D12, D21, pt.D22)


def _triplet_svd(T: np.ndarray):
    """Top singular triplet of a small stack by one batched SVD (cheaper than
    :func:`top_singular_triplet` for the few frequencies of the peaks)."""
    if T.shape[1] == 1 or T.shape[2] == 1:  # a column or a row: closed form
        if T.shape[2] == 1:
            s = np.linalg.norm(T[:, :, 0], axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                u = np.where(s[:, None] > 0, T[:, :, 0] / s[:, None], 0.0)
            return s, u, np.ones((T.shape[0], 1))
        s = np.linalg.norm(T[:, 0, :], axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            v = np.where(s[:, None] > 0, T[:, 0, :].conj() / s[:, None], 0.0)
        return s, np.ones((T.shape[0], 1)), v
    U, s, Vh = np.linalg.svd(T)
    return s[:, 0], U[:, :, 0], Vh[:, 0, :].conj()


class ClosedLoop:
    """The closed loop of one plant at one gain: matrices, eigenvalues, spectral abscissa, and
    its frequency response (modal form when the eigenvectors are well conditioned)."""

    def __init__(self, pt: Partition, K: np.ndarray):
        self.pt = pt
        self.Acl, self.Bcl, self.Ccl, self.Dcl, self.Mi, self.Ni = closed_loop_matrices(pt, K)
        n = pt.n
        self.modal = False
        if n == 0:
            self.lam = np.zeros(0)
            self.alpha = -1.0
            return
        lam, V = np.linalg.eig(self.Acl)
        self.lam, self.V = lam, V
        self.alpha = float(np.max(lam.real))
        try:
            Vi = np.linalg.inv(V)
            cond = np.linalg.norm(V, 1) * np.linalg.norm(Vi, 1)
        except np.linalg.LinAlgError:
            Vi, cond = None, np.inf
        self.Vi = Vi
        if cond <= MODAL_COND_MAX:
            self.modal = True
            self.Cm = self.Ccl @ V  # C_cl V
            self.Bm = Vi @ self.Bcl  # V^-1 B_cl
            self.Bu = Vi @ pt.B2  # V^-1 B2 (for Tu)
            self.Cy = pt.C2 @ V  # C2 V (for Ty)

    def kernel_ops(self, grid: bool = False):
        """``(kernel, operands)`` of the compiled modal kernel (:mod:`._kernel`) for this loop, or
        ``None`` (not modal, no states, sizes beyond the kernel's, or no compiler)."""
        if not self.modal or self.pt.n == 0:
            return None
        k = _modal_kernel()
        if k is None or not k.fits(self.pt.n, self.pt.nz, self.pt.nw, grid):
            return None
        ops = getattr(self, "_ops", None)
        if ops is None:
            ops = self._ops = k.prepare(self.lam, self.Cm, self.Bm, self.Dcl)
        return k, ops

    def sigma(self, w: np.ndarray) -> np.ndarray:
        """``sigma_max(T(j w))`` (the compiled kernel when it applies, else numpy)."""
        ko = self.kernel_ops(grid=True)
        if ko is not None:
            return ko[0].sigma(ko[1], w)
        return sigma_max_of(self.response(w)[0])

    def abscissa_grad(self, ctrl, x) -> np.ndarray:
        """Gradient in ``x`` of the spectral abscissa (rightmost eigenvalue, assumed simple)."""
        if self.pt.n == 0:
            return np.zeros(ctrl.nx)
        k = int(np.argmax(self.lam.real))
        if self.Vi is not None and np.all(np.isfinite(self.Vi[k])):
            w = self.Vi[k].conj()
            v = self.V[:, k]
        else:
            import scipy.linalg as sla

            lam, vl, vr = sla.eig(self.Acl, left=True, right=True)
            k = int(np.argmax(lam.real))
            w, v = vl[:, k], vr[:, k]
        return ctrl.grad(_eig_real_grad_K(self.pt, self.Mi, self.Ni, w, v), x)

    def response(self, w: np.ndarray, factors: bool = False, slope: bool = False):
        """``T(j w)`` (``(N, nz, nw)``), and with ``factors`` ``Tu``, ``Ty`` (``dT = Tu dK Ty``),
        with ``slope`` a function ``(u1, v1) -> d sigma / d log w`` for given top singular vectors
        (``w`` finite; ``0`` for ``w = 0`` or ``inf``). ``w = inf`` gives ``D_cl``."""
        pt = self.pt
        w = np.asarray(w, float)
        N = w.size
        fin = np.isfinite(w)
        T = np.empty((N, pt.nz, pt.nw), complex)
        T[:] = self.Dcl
        Tu = Ty = None
        if factors:
            Tu = np.empty((N, pt.nz, pt.B2.shape[1]), complex)
            Tu[:] = pt.D12 @ self.Mi
            Ty = np.empty((N, pt.C2.shape[0], pt.nw), complex)
            Ty[:] = self.Ni @ pt.D21
        slope_fun = None
        if pt.n == 0 or not fin.any():
            if slope:
                slope_fun = lambda u1, v1: np.zeros(N)  # noqa: E731
            return T, Tu, Ty, slope_fun
        wf = w[fin]
        if self.modal:
            r = 1.0 / (1j * wf[:, None] - self.lam[None, :])  # (Nf, n)
            Cr = self.Cm[None] * r[:, None, :]  # C_cl V diag(r)
            nf, n = wf.size, pt.n
            # products with a constant right factor as one matrix product over the stacked rows
            # (a broadcast batched matmul of small matrices costs several times more)
            Crf = Cr.reshape(nf * pt.nz, n)
            T[fin] = self.Dcl + (Crf @ self.Bm).reshape(nf, pt.nz, pt.nw)
            if factors:
                Tu[fin] = ((Crf @ self.Bu).reshape(nf, pt.nz, -1) + pt.D12) @ self.Mi
                ny = pt.C2.shape[0]
                CyB = ((self.Cy[None] * r[:, None, :]).reshape(nf * ny, n) @ self.Bm).reshape(nf, ny, pt.nw)
                Ty[fin] = self.Ni @ (pt.D21 + CyB)
            if slope:
                def slope_fun(u1, v1):
                    # d/dw of u^H C V diag(1/(jw - lam)) V^-1 B v = -j sum (u^H C V)_k r_k^2 (V^-1 B v)_k
                    a = np.einsum("wz,zk->wk", u1[fin].conj(), self.Cm)
                    b = np.einsum("kq,wq->wk", self.Bm, v1[fin])
                    out = np.zeros(N)
                    out[fin] = np.real(-1j * np.einsum("wk,wk,wk->w", a, r * r, b)) * wf
                    return out
        else:
            n, nwi = pt.n, pt.nw
            Mw = 1j * wf[:, None, None] * np.eye(n) - self.Acl
            rhs = np.broadcast_to(np.hstack([self.Bcl, pt.B2]), (wf.size, n, nwi + pt.B2.shape[1])).astype(complex)
            with np.errstate(all="ignore"):
                X = np.linalg.solve(Mw, rhs)
            Xb = X[:, :, :nwi]
            T[fin] = self.Dcl + self.Ccl @ Xb
            if factors:
                Tu[fin] = (pt.D12 + self.Ccl @ X[:, :, nwi:]) @ self.Mi
                Ty[fin] = self.Ni @ (pt.D21 + pt.C2 @ Xb)
            if slope:
                def slope_fun(u1, v1):
                    # a = R^H C_cl^H u, b = R B_cl v: d sigma / d w = Re(-j a^H b)
                    with np.errstate(all="ignore"):
                        a = np.linalg.solve(np.conj(np.swapaxes(Mw, 1, 2)),
                                            np.einsum("zn,wz->wn", np.conj(self.Ccl), u1[fin])[:, :, None])[:, :, 0]
                    b = np.einsum("wnq,wq->wn", Xb, v1[fin])
                    out = np.zeros(N)
                    out[fin] = np.real(-1j * np.einsum("wn,wn->w", a.conj(), b)) * wf
                    return out
        return T, Tu, Ty, slope_fun


@dataclass
class Peaks:
    """The pieces of one plant at one gain: peak frequencies ``w`` (rad/s), values ``s``
    (``sigma_max`` there) and gradients ``g`` (``(m, nx)``, or ``None``)."""

    w: np.ndarray
    s: np.ndarray
    g: np.ndarray | None


class Evaluator:
    """Local peaks of ``sigma_max(T_p(j w))`` over a frequency grid for all plants, with
    gradients in the tuner's variables ``x``, and the spectral abscissae.

    Parameters
    ----------
    parts : list of Partition
        (Augmented) plants, the ``n_obj`` objective plants first.
    ctrl : synthesis.tunable.CompiledController
    omega : ndarray
        Grid (rad/s, sorted, ``0`` and ``inf`` allowed).
    n_obj : int
        Objective plants (the rest are constraint plants, whose band is relative to 1).
    """

    #: band of the pieces: local maxima within this fraction of the largest value (objective
    #: plants) or of 1 (constraint plants)
    BAND = 0.5
    #: at most this many pieces per plant (the highest)
    MAX_PEAKS = 12
    #: regula falsi iterations on d sigma / d log w (fewer once every bracket is below 1e-9)
    PEAK_ITER = 30

    def __init__(self, parts: list[Partition], ctrl, omega: np.ndarray, n_obj: int | None = None):
        self.parts, self.ctrl = [compress(pt) for pt in parts], ctrl
        self.omega = np.unique(np.asarray(omega, float))
        self.n_obj = len(parts) if n_obj is None else int(n_obj)
        self._lw = np.log(np.where((self.omega > 0) & np.isfinite(self.omega), self.omega, 1.0))
        self._prev: dict = {}  # log peak frequencies of the last evaluation, per plant

    def refined(self, new_omega) -> "Evaluator":
        """The evaluator on ``omega U new_omega``."""
        ev = object.__new__(Evaluator)
        ev.parts, ev.ctrl, ev.n_obj = self.parts, self.ctrl, self.n_obj
        ev.omega = np.unique(np.concatenate([self.omega, np.asarray(new_omega, float)]))
        ev._lw = np.log(np.where((ev.omega > 0) & np.isfinite(ev.omega), ev.omega, 1.0))
        ev._prev = dict(self._prev)
        return ev

    def closed_loops(self, K: np.ndarray) -> list[ClosedLoop]:
        return [ClosedLoop(pt, K) for pt in self.parts]

    def sigma(self, K: np.ndarray) -> np.ndarray:
        """``sigma_max`` on the grid for each plant, shape ``(n_plants, n_omega)`` (the sampled
        values; ``inf`` for an unstable loop)."""
        out = np.full((len(self.parts), self.omega.size), np.inf)
        for k, cl in enumerate(self.closed_loops(K)):
            if cl.alpha < 0:
                out[k] = cl.sigma(self.omega)
        return out

    def evaluate(self, x: np.ndarray, jac: bool, screen=None):
        """``(peaks, alpha, dalpha)``: the :class:`Peaks` of each plant (``None`` for an unstable
        one), the abscissae ``(n_plants,)`` and, with ``jac``, their gradients ``(n_plants, nx)``.

        ``screen``, optional, is called with the largest *sampled* value of each plant
        (``(n_plants,)``, before any refinement: a lower bound on every plant's largest piece,
        which refinement only raises); if it returns False the evaluation stops there and
        ``peaks`` is ``None`` (a line-search trial point that the lower bound already rejects
        needs neither its refined peaks nor their gradients). The warm starts of the peak
        refinement are then left as they were."""
        ctrl = self.ctrl
        K = ctrl.K(x)
        cls = self.closed_loops(K)
        alpha = np.array([cl.alpha for cl in cls])
        if np.any(alpha >= 0):
            dalpha = np.array([cl.abscissa_grad(ctrl, x) for cl in cls]) if jac else None
            return [None] * len(cls), alpha, dalpha
        samples = [self._samples(cl) for cl in cls]
        grids = [cl.sigma(om) for cl, om in zip(cls, samples)]
        if screen is not None and not screen(np.array([float(np.max(g)) for g in grids])):
            return None, alpha, None
        dalpha = np.array([cl.abscissa_grad(ctrl, x) for cl in cls]) if jac else None
        top = max(float(np.max(g)) for g in grids[:self.n_obj]) if self.n_obj else 1.0
        peaks = []
        for k, (cl, sg, om) in enumerate(zip(cls, grids, samples)):
            peaks.append(self._peaks(k, cl, sg, om, top if k < self.n_obj else 1.0, x, jac))
        self._prev = {k: np.log(np.clip(p.w[np.isfinite(p.w) & (p.w > 0)], 1e-300, None)) for k, p in enumerate(peaks)}
        return peaks, alpha, dalpha

    #: closed-loop poles with a damping ratio below this seed the samples (see :meth:`_samples`)
    LIGHT_DAMPING = 0.3

    def _samples(self, cl: ClosedLoop) -> np.ndarray:
        """The frequencies sampled at this gain: the grid plus, for each lightly damped closed-loop
        pole ``lambda`` (damping ratio ``z < LIGHT_DAMPING``) inside the grid's range, its damped
        frequency ``w_d = |Im lambda|`` and ``w_d (1 -+ z)``, the half-power points of its
        resonance. A barely stable loop (a freshly stabilised start) has resonances far narrower
        than the grid spacing: found from the poles, they are peaks of the minimax from the first
        iteration.

        Closed-loop poles *outside* the grid's finite range (feedback can move poles far beyond
        the open-loop ones the default grid comes from) add ``|lambda| (1/2, 1, 2)`` and, lightly
        damped, the three frequencies above: between the last grid point and ``inf`` the response
        is otherwise not sampled, and the minimax can push the peak there (then neither converging
        nor certifying)."""
        lam = cl.lam
        if lam.size == 0:
            return self.omega
        mag = np.abs(lam)
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(mag > 0, -lam.real / mag, 1.0)
        wd = np.abs(lam.imag)
        fin = self.omega[np.isfinite(self.omega) & (self.omega > 0)]
        if fin.size == 0:
            return self.omega
        outside = (mag > fin[-1]) | ((mag > 0) & (mag < fin[0]))
        sel = (z < self.LIGHT_DAMPING) & (lam.imag > 0) & (((wd >= fin[0]) & (wd <= fin[-1])) | outside)
        if not sel.any() and not outside.any():
            return self.omega
        zs = np.maximum(z[sel], 1e-12)
        mo = mag[outside]
        extra = np.concatenate([wd[sel], wd[sel] * (1 - zs), wd[sel] * (1 + zs), 0.5 * mo, mo, 2.0 * mo])
        return np.union1d(self.omega, extra)

    def _peaks(self, k: int, cl: ClosedLoop, sg: np.ndarray, om: np.ndarray, top: float, x, jac: bool) -> Peaks:
        with np.errstate(divide="ignore"):
            lw = np.log(np.where((om > 0) & np.isfinite(om), om, 1.0))
        N = sg.size
        thr = (1.0 - self.BAND) * top
        if N >= 3:
            i = np.arange(1, N - 1)
            inner = i[(sg[1:-1] >= sg[:-2]) & (sg[1:-1] >= sg[2:]) & (sg[1:-1] >= thr)]
        else:
            inner = np.zeros(0, int)
        ends = [j for j in ({0, N - 1} if N > 1 else {0})
                if sg[j] >= thr and (N == 1 or sg[j] >= sg[1 if j == 0 else N - 2])]
        cand = np.unique(np.concatenate([inner, np.array(ends, int), [int(np.argmax(sg))]]))
        if cand.size > self.MAX_PEAKS:
            cand = cand[np.argsort(sg[cand])[-self.MAX_PEAKS:]]
        wpk, spk = om[cand].copy(), sg[cand].copy()
        # refine the interior maxima whose neighbours are finite and positive
        ref = np.flatnonzero((cand > 0) & (cand < N - 1))
        if ref.size:
            c = cand[ref]
            ok = (om[c - 1] > 0) & np.isfinite(om[c + 1])
            ref, c = ref[ok], c[ok]
        if ref.size:
            prev = np.full(c.size, np.nan)
            old = self._prev.get(k)
            if old is not None and old.size:
                lo_, hi_ = lw[c - 1], lw[c + 1]
                for j in range(c.size):
                    inside = old[(old > lo_[j]) & (old < hi_[j])]
                    if inside.size:
                        prev[j] = inside[np.argmin(np.abs(inside - lw[c[j]]))]
            wr, sr = self._refine(cl, lw[c - 1], lw[c], lw[c + 1], prev)
            better = sr > spk[ref]
            wpk[ref[better]], spk[ref[better]] = wr[better], sr[better]
        g = None
        if jac:
            T, Tu, Ty, _ = cl.response(wpk, factors=True)
            s1, u1, v1 = _triplet_svd(T)
            a = np.einsum("wz,wzc->wc", u1.conj(), Tu)
            b = np.einsum("wyn,wn->wy", Ty, v1)
            g = self.ctrl.grad(np.real(a[:, :, None] * b[:, None, :]), x)
            spk = s1
        return Peaks(wpk, spk, g)

    def _refine(self, cl: ClosedLoop, lo, mid, hi, prev, scalar: bool | None = None):
        """Peak of ``sigma_max`` over ``[lo, hi]`` (log w) next to the grid maximum at ``mid``:
        regula falsi (Illinois) on the slope ``d sigma / d log w``. The bracket is
        ``prev -+ 1e-4`` when a peak of the previous evaluation (``prev``, log w, ``nan`` if none)
        lies in ``[lo, hi]`` and the slope changes sign across it (the peak moves little between
        two evaluations: two or three iterations), else the half of ``[lo, hi]`` that the slope's
        sign at ``mid`` selects. Returns the best frequencies and values found.

        A single peak (the usual case) runs the same steps on Python floats
        (:meth:`_refine_one`, the same operations in the same order, so the same iterates to the
        last bit; ``scalar=False`` forces the array version, for the tests): the bookkeeping of
        the array version is some forty numpy calls of a few microseconds each, more than its
        five slope evaluations."""
        m = lo.size

        ko = cl.kernel_ops()
        if ko is not None:
            kern, ops = ko

            def val_slope(u):
                return kern.slope(ops, u)
        elif cl.modal and cl.pt.n:
            pt, lam, Cm, Bm, Dcl = cl.pt, cl.lam, cl.Cm, cl.Bm, cl.Dcl
            n, nz, nw = pt.n, pt.nz, pt.nw

            def val_slope(u):
                # the modal branch of ClosedLoop.response with its slope, inlined (the refinement
                # calls it five times per peak and evaluation; frequencies finite and positive)
                w = np.exp(u)
                r = 1.0 / (1j * w[:, None] - lam[None, :])
                T = Dcl + ((Cm[None] * r[:, None, :]).reshape(w.size * nz, n) @ Bm).reshape(w.size, nz, nw)
                s1, u1, v1 = _triplet_svd(T)
                a = u1.conj() @ Cm
                b = v1 @ Bm.T
                return s1, np.real(-1j * np.einsum("wk,wk,wk->w", a, r * r, b)) * w
        else:
            def val_slope(u):
                T, _, _, sl = cl.response(np.exp(u), slope=True)
                s1, u1, v1 = _triplet_svd(T)
                return s1, sl(u1, v1)

        if m == 1 and scalar is not False:
            return self._refine_one(val_slope, float(lo[0]), float(mid[0]), float(hi[0]), float(prev[0]))
        warm = np.isfinite(prev) & (prev > lo) & (prev < hi)
        wl = np.clip(prev - 1e-4, lo, hi)
        wh = np.clip(prev + 1e-4, lo, hi)
        iw, ic = np.flatnonzero(warm), np.flatnonzero(~warm)
        pts = np.concatenate([wl[iw], wh[iw], lo[ic], mid[ic], hi[ic]])
        s_all, d_all = val_slope(pts)
        nw_, nc_ = iw.size, ic.size
        a, b = np.empty(m), np.empty(m)
        da, db = np.empty(m), np.empty(m)
        best_s = np.full(m, -np.inf)
        best_u = mid.copy()
        # warm brackets
        sa, sb = s_all[:nw_], s_all[nw_:2 * nw_]
        dwa, dwb = d_all[:nw_], d_all[nw_:2 * nw_]
        a[iw], b[iw], da[iw], db[iw] = wl[iw], wh[iw], dwa, dwb
        for ss, uu in ((sa, wl[iw]), (sb, wh[iw])):
            bt = ss > best_s[iw]
            best_s[iw] = np.where(bt, ss, best_s[iw])
            best_u[iw] = np.where(bt, uu, best_u[iw])
        lost_mask = ~((dwa > 0) & (dwb < 0))  # the peak moved out of the small bracket
        lost = iw[lost_mask]
        if lost.size:
            # the slope is nearly linear next to a peak: extrapolate its root from the two warm
            # slopes and try a small bracket there (two evaluations) before a cold start (three and
            # a wide bracket); the peak moves between the line search's trial points
            ja, jb = dwa[lost_mask], dwb[lost_mask]
            ua, ub_ = wl[lost], wh[lost]
            with np.errstate(all="ignore"):
                ue = np.where(jb != ja, ua - ja * (ub_ - ua) / (jb - ja), prev[lost])
            ue = np.clip(np.where(np.isfinite(ue), ue, prev[lost]), lo[lost], hi[lost])
            el, eh = np.clip(ue - 1e-4, lo[lost], hi[lost]), np.clip(ue + 1e-4, lo[lost], hi[lost])
            sE, dE = val_slope(np.concatenate([el, eh]))
            q = lost.size
            for ss, uu in ((sE[:q], el), (sE[q:], eh)):
                bt = ss > best_s[lost]
                best_s[lost] = np.where(bt, ss, best_s[lost])
                best_u[lost] = np.where(bt, uu, best_u[lost])
            found = (dE[:q] > 0) & (dE[q:] < 0)
            fl = lost[found]
            a[fl], b[fl], da[fl], db[fl] = el[found], eh[found], dE[:q][found], dE[q:][found]
            lost = lost[~found]
        # cold brackets
        o = 2 * nw_
        sl_, sm, sh = s_all[o:o + nc_], s_all[o + nc_:o + 2 * nc_], s_all[o + 2 * nc_:]
        dl, dm, dh = d_all[o:o + nc_], d_all[o + nc_:o + 2 * nc_], d_all[o + 2 * nc_:]
        for ss, uu in ((sl_, lo[ic]), (sm, mid[ic]), (sh, hi[ic])):
            bt = ss > best_s[ic]
            best_s[ic] = np.where(bt, ss, best_s[ic])
            best_u[ic] = np.where(bt, uu, best_u[ic])
        right = dm > 0
        a[ic], b[ic] = np.where(right, mid[ic], lo[ic]), np.where(right, hi[ic], mid[ic])
        da[ic], db[ic] = np.where(right, dm, dl), np.where(right, dh, dm)
        if lost.size:
            sL, dL = val_slope(np.concatenate([lo[lost], mid[lost], hi[lost]]))
            q = lost.size
            for ss, uu in ((sL[:q], lo[lost]), (sL[q:2 * q], mid[lost]), (sL[2 * q:], hi[lost])):
                bt = ss > best_s[lost]
                best_s[lost] = np.where(bt, ss, best_s[lost])
                best_u[lost] = np.where(bt, uu, best_u[lost])
            r2 = dL[q:2 * q] > 0
            a[lost], b[lost] = np.where(r2, mid[lost], lo[lost]), np.where(r2, hi[lost], mid[lost])
            da[lost] = np.where(r2, dL[q:2 * q], dL[:q])
            db[lost] = np.where(r2, dL[2 * q:], dL[q:2 * q])
        active = (da > 0) & (db < 0)
        side = np.zeros(m, int)
        for _ in range(self.PEAK_ITER):
            # converged when the peak is located to 1e-7 in log w: its gradient in x is then the
            # envelope's (the partial derivative at a slightly wrong frequency is off by
            # sigma_xw dw, which a flat peak makes large: a value-based stop, slope x width below
            # 1e-10, left COMPleib HE3's pieces with gradients off by 2x and stalled the line search)
            active &= (b - a) > 1e-7
            if not active.any():
                break
            idx = np.flatnonzero(active)
            with np.errstate(all="ignore"):
                u = (a[idx] * db[idx] - b[idx] * da[idx]) / (db[idx] - da[idx])
            width = b[idx] - a[idx]
            u = np.clip(u, a[idx] + 1e-3 * width, b[idx] - 1e-3 * width)
            su, du = val_slope(u)
            # distance to the peak by the bracket's secant curvature (the slope is nearly linear
            # there): below 1e-7 the point is the peak for every purpose, whatever the bracket
            with np.errstate(all="ignore"):
                err = np.abs(du) * width / np.abs(db[idx] - da[idx])
            active[idx[err < 1e-7]] = False
            bt = su > best_s[idx]
            best_s[idx] = np.where(bt, su, best_s[idx])
            best_u[idx] = np.where(bt, u, best_u[idx])
            pos = du > 0
            jp, jn = idx[pos], idx[~pos]
            a[jp], da[jp] = u[pos], du[pos]
            db[jp] = np.where(side[jp] == 1, 0.5 * db[jp], db[jp])
            side[jp] = 1
            b[jn], db[jn] = u[~pos], du[~pos]
            da[jn] = np.where(side[jn] == -1, 0.5 * da[jn], da[jn])
            side[jn] = -1
        return np.exp(best_u), best_s

    def _refine_one(self, val_slope, lo: float, mid: float, hi: float, prev: float):
        """:meth:`_refine` for one peak, on Python floats: the same steps, operations and slope
        evaluations (the same points, batched alike) as the array version, so the same result to
        the last bit (IEEE arithmetic; no division by zero: the guarded ones have nonzero
        denominators, ``da > 0 > db`` in the loop)."""

        def clip(v, a, b):  # np.clip: min(max(v, a), b), NaN propagated
            return min(max(v, a), b)

        def evals(*us):
            s, d = val_slope(np.array(us))
            return [float(v) for v in s], [float(v) for v in d]

        best = [-np.inf, mid]

        def keep(ss, uu):
            for sv, uv in zip(ss, uu):
                if sv > best[0]:
                    best[0], best[1] = sv, uv

        lost = False
        if math.isfinite(prev) and lo < prev < hi:  # warm bracket
            wl, wh = clip(prev - 1e-4, lo, hi), clip(prev + 1e-4, lo, hi)
            (sa, sb), (dwa, dwb) = evals(wl, wh)
            a, b, da, db = wl, wh, dwa, dwb
            keep((sa, sb), (wl, wh))
            if not (dwa > 0 and dwb < 0):  # the peak moved out of the small bracket: extrapolate
                ue = wl - dwa * (wh - wl) / (dwb - dwa) if dwb != dwa else prev
                ue = clip(ue if math.isfinite(ue) else prev, lo, hi)
                el, eh = clip(ue - 1e-4, lo, hi), clip(ue + 1e-4, lo, hi)
                sE, dE = evals(el, eh)
                keep(sE, (el, eh))
                if dE[0] > 0 and dE[1] < 0:
                    a, b, da, db = el, eh, dE[0], dE[1]
                else:
                    lost = True
        else:
            lost = True
        if lost:  # cold bracket: the half of [lo, hi] that the slope at mid selects
            (sl, sm, sh), (dl, dm, dh) = evals(lo, mid, hi)
            keep((sl, sm, sh), (lo, mid, hi))
            if dm > 0:
                a, b, da, db = mid, hi, dm, dh
            else:
                a, b, da, db = lo, mid, dl, dm
        active = da > 0 and db < 0
        side = 0
        for _ in range(self.PEAK_ITER):
            # the stopping rules of the array version (see there)
            if not (active and (b - a) > 1e-7):
                break
            u = (a * db - b * da) / (db - da)
            width = b - a
            u = clip(u, a + 1e-3 * width, b - 1e-3 * width)
            (su,), (du,) = evals(u)
            if abs(du) * width / abs(db - da) < 1e-7:
                active = False
            keep((su,), (u,))
            if du > 0:
                a, da = u, du
                if side == 1:
                    db = 0.5 * db
                side = 1
            else:
                b, db = u, du
                if side == -1:
                    da = 0.5 * da
                side = -1
        return np.exp(np.array([best[1]])), np.array([best[0]])
