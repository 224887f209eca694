"""The Python peer of ``bench_compleib.py``: a HIFOO-style nonsmooth BFGS on the exact H-infinity
norm (benchmark code, not part of the package).

HIFOO (Burke, Henrion, Lewis, Overton, *HIFOO - a MATLAB package for fixed-order controller design
and H-infinity optimization*, IFAC ROCOND 2006; version 3.501) minimises the exact closed-loop
H-infinity norm over the controller entries with HANSO's BFGS: a *stabilisation phase* first
(BFGS on the spectral abscissa until it is negative), then BFGS on ``||Fl(P, K)||_inf``
(``inf`` for an unstable loop), its gradient ``Re(u^H dT v)`` from the singular vectors at the
peak frequency. This module follows HIFOO's defaults (``options.fast = 1``: no gradient
sampling afterwards):

* full BFGS on the inverse Hessian, ``H0 = I`` rescaled by ``s'y / y'y`` after the first step;
* weak Wolfe line search (Lewis-Overton bracketing), ``c1 = 0``, ``c2 = 0.5``, quit on failure;
* stop when the smallest vector in the convex hull of the last ``min(100, 2n, n + 10)`` gradients
  evaluated within ``evaldist = 1e-3`` of the current point has norm ``<= normtol = 1e-3``, or
  after ``maxit = 1000`` iterations;

with one difference, so that the tolerances mean the same on every problem: the variables are
the gains divided by the scales :func:`synthesis.hinfstruct` uses (the same random starts) and
the objective is divided by its value at the stabilised start (HIFOO works on the raw gains and
norm). The exact norm is SLICOT AB13DD (``slycot.ab13dd``, tolerance 1e-7 as HIFOO's
``hinftol``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.optimize import nnls
from slycot import ab13dd

__all__ = ["PeerResult", "hifoo_bfgs"]


@dataclass
class PeerResult:
    K: np.ndarray
    gamma: float  # exact norm at K (inf if no stabilising gain)
    iterations: int  # BFGS iterations (both phases)
    evaluations: int  # function evaluations (both phases)
    time: float
    status: str


class _Loop:
    """Closed loop of ``u = K y`` for the plant blocks (static gain, ``D22 = 0`` as in COMPleib)."""

    def __init__(self, P, nmeas, ncon):
        A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (P.A, P.B, P.C, P.D))
        n = A.shape[0]
        nw, nz = B.shape[1] - ncon, C.shape[0] - nmeas
        self.A, self.B1, self.B2 = A.reshape(n, n), B[:, :nw], B[:, nw:]
        self.C1, self.C2 = C[:nz], C[nz:]
        self.D11, self.D12, self.D21 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw]
        if np.any(D[nz:, nw:]):
            raise ValueError("the peer assumes D22 = 0")

    def matrices(self, K):
        return (self.A + self.B2 @ K @ self.C2, self.B1 + self.B2 @ K @ self.D21,
                self.C1 + self.D12 @ K @ self.C2, self.D11 + self.D12 @ K @ self.D21)

    def abscissa(self, K):
        """Spectral abscissa and its gradient in ``K`` (rightmost eigenvalue); ``(inf, None)``
        where either is not finite (gains that overflowed, or a defective rightmost eigenvalue,
        ``w' v = 0``: COMPleib FS), so that the line search steps back instead of carrying NaN."""
        Acl = self.matrices(K)[0]
        if not np.all(np.isfinite(Acl)):
            return np.inf, None
        lam, vl, vr = sla.eig(Acl, left=True, right=True)
        k = int(np.argmax(lam.real))
        w, v = vl[:, k], vr[:, k]
        with np.errstate(divide="ignore", invalid="ignore"):
            G = np.real(np.outer(w.conj() @ self.B2, self.C2 @ v) / (w.conj() @ v))
        if not np.all(np.isfinite(G)):
            return np.inf, None
        return float(lam[k].real), G

    def hinf(self, K):
        """Exact norm (AB13DD) and its gradient in ``K`` from the peak's singular vectors;
        ``(inf, None)`` for an unstable loop."""
        Acl, Bcl, Ccl, Dcl = self.matrices(K)
        n = Acl.shape[0]
        if not all(np.all(np.isfinite(M)) for M in (Acl, Bcl, Ccl, Dcl)) or np.max(np.linalg.eigvals(Acl).real) >= 0:
            return np.inf, None
        try:
            g, fpk = ab13dd("C", "I", "S", "D", n, Bcl.shape[1], Ccl.shape[0], Acl, np.eye(n), Bcl, Ccl, Dcl, 1e-7)
        except Exception:
            return np.inf, None
        w = float(np.real(fpk))
        if np.isfinite(w) and w >= 0:
            try:
                R = np.linalg.solve(1j * w * np.eye(n) - Acl, np.hstack([Bcl, self.B2]))
            except np.linalg.LinAlgError:  # the peak on a pole to working precision (COMPleib CSE2)
                return np.inf, None
            T = Dcl + Ccl @ R[:, :Bcl.shape[1]]
            Tu = self.D12 + Ccl @ R[:, Bcl.shape[1]:]
            Ty = self.D21 + self.C2 @ R[:, :Bcl.shape[1]]
        else:  # peak at infinite frequency: the feedthrough
            T, Tu, Ty = Dcl, self.D12, self.D21
        U, s, Vh = np.linalg.svd(T)
        u, v = U[:, 0], Vh[0].conj()
        G = np.real(np.outer(u.conj() @ Tu, Ty @ v))
        return float(s[0]), G


def _min_norm_hull(G: np.ndarray) -> np.ndarray:
    """Smallest vector in the convex hull of the columns of ``G`` (``n x k``), by NNLS on
    ``[G; M 1'] lam = [0; M]`` (the equality ``sum lam = 1`` weighted by a large ``M``)."""
    k = G.shape[1]
    if k == 1:
        return G[:, 0]
    M = 1e3 * max(1.0, float(np.max(np.abs(G))))
    lam, _ = nnls(np.vstack([G, M * np.ones((1, k))]), np.concatenate([np.zeros(G.shape[0]), [M]]))
    lam = lam / max(lam.sum(), 1e-300)
    return G @ lam


def _bfgs(fg, x0, *, maxit, normtol, evaldist, fvalquit=-np.inf, deadline=np.inf):
    """HANSO-style BFGS (inverse Hessian) with the weak Wolfe line search. ``fg(x)`` returns
    ``(f, g)`` (``g`` may be ``None`` when ``f = inf``). Returns ``(x, f, iterations, evals, status)``."""
    x = x0.copy()
    f, g = fg(x)
    nev = 1
    n = x.size
    if not np.isfinite(f):
        return x, f, 0, nev, "infinite at the start"
    H = np.eye(n)
    ngrad = min(100, 2 * n, n + 10)
    X, Gs = [x.copy()], [g.copy()]
    status = "max iterations"
    for it in range(1, maxit + 1):
        if f < fvalquit:
            return x, f, it - 1, nev, "target reached"
        if time.perf_counter() > deadline:
            return x, f, it - 1, nev, "time limit"
        d = -H @ g
        gd = g @ d
        if gd >= 0:  # not a descent direction (round-off): restart with the gradient
            H = np.eye(n)
            d, gd = -g, -(g @ g)
        # weak Wolfe line search (Lewis-Overton), c1 = 0, c2 = 0.5
        t, lo, hi = 1.0, 0.0, np.inf
        ok = False
        for _ in range(90):
            xt = x + t * d
            ft, gt = fg(xt)
            nev += 1
            if not (ft < f + 0.0 * t * gd) or not np.isfinite(ft):
                hi = t
            elif gt @ d < 0.5 * gd:
                lo = t
            else:
                ok = True
                break
            t = 0.5 * (lo + hi) if np.isfinite(hi) else 2.0 * lo
            if np.isfinite(hi) and hi - lo < 1e-16 * max(1.0, hi):
                break
        if not ok:
            status = "line search failed"
            break
        s, y = xt - x, gt - g
        sy = s @ y
        if it == 1 and sy > 0:
            H = (sy / (y @ y)) * np.eye(n)
        if sy > 0:
            rho = 1.0 / sy
            V = np.eye(n) - rho * np.outer(s, y)
            H = V @ H @ V.T + rho * np.outer(s, s)
        x, f, g = xt, ft, gt
        X.append(x.copy())
        Gs.append(g.copy())
        X, Gs = X[-ngrad:], Gs[-ngrad:]
        near = [k for k in range(len(X)) if np.linalg.norm(X[k] - x) <= evaldist]
        dn = _min_norm_hull(np.array([Gs[k] for k in near]).T)
        if np.linalg.norm(dn) <= normtol:
            status = "converged"
            break
    return x, f, it, nev, status


def hifoo_bfgs(P, nmeas: int, ncon: int, K0: np.ndarray, scale: np.ndarray, *, maxit: int = 1000,
               normtol: float = 1e-3, evaldist: float = 1e-3, cpumax: float = np.inf) -> PeerResult:
    """One HIFOO-style run from the gain ``K0`` (variables ``K / scale``): stabilisation phase,
    then nonsmooth BFGS on the exact norm. Returns the final gain and its exact norm. ``cpumax``
    (seconds, as HIFOO's ``options.cpumax``) stops the run with its best point so far."""
    t0 = time.perf_counter()
    deadline = t0 + cpumax
    loop = _Loop(P, nmeas, ncon)
    scale = np.asarray(scale, float)
    x0 = (np.asarray(K0, float) / scale).ravel()

    def K_of(x):
        return x.reshape(scale.shape) * scale

    def f_alpha(x):
        a, G = loop.abscissa(K_of(x))
        return a, (None if G is None else (G * scale).ravel())

    it_tot, nev_tot = 0, 0
    a0 = f_alpha(x0)[0]
    if a0 >= 0:
        x0, a0, it, nev, st = _bfgs(f_alpha, x0, maxit=1000, normtol=1e-12, evaldist=evaldist, fvalquit=0.0,
                                    deadline=deadline)
        it_tot, nev_tot = it, nev
        if not a0 < 0:
            return PeerResult(K_of(x0), np.inf, it_tot, nev_tot, time.perf_counter() - t0, "stabilisation failed")
    g0, _ = loop.hinf(K_of(x0))
    g_scale = g0 if np.isfinite(g0) and g0 > 0 else 1.0

    def f_hinf(x):
        g, G = loop.hinf(K_of(x))
        if not np.isfinite(g):
            return np.inf, None
        return g / g_scale, (G * scale).ravel() / g_scale

    x, f, it, nev, st = _bfgs(f_hinf, x0, maxit=maxit, normtol=normtol, evaldist=evaldist, deadline=deadline)
    K = K_of(x)
    gam, _ = loop.hinf(K)
    return PeerResult(K, gam, it_tot + it, nev_tot + nev, time.perf_counter() - t0, st)
