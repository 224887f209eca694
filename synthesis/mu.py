"""Structured singular value (mu) with repeated real scalars: certified bounds and worst cases.

``mussv(M, blk)`` gives what MATLAB's ``mussv`` gives, with MATLAB's block-structure rows
(``[-r, 0]`` repeated real scalar ``delta I_r``, ``[r, 0]`` repeated complex scalar, ``[r, c]``
full complex ``r x c`` block). ``Delta = diag(Delta_1, ..., Delta_N)`` is ``sum(r) x sum(c)``, so
``M`` is ``sum(c) x sum(r)`` and ``mu(M) = 1 / min{sigma_max(Delta) : det(I - M Delta) = 0}``.

Upper bound (Fan, Tits & Doyle 1991; Young, Newlin & Doyle 1995)
    ``mu(M) < beta`` if Hermitian ``D_out >= 0`` (on M's rows), ``D_in >= 0`` (on M's columns)
    and ``G`` (zero outside the real blocks) commuting with ``Delta`` make::

        X = beta^2 D_in - M^H D_out M - j (G M - M^H G^H)  >  0.

    (With ``u = M v``, ``v = Delta u``: each block gives ``u_i^H D_i u_i >= beta^2 v_i^H D_i v_i``
    when ``sigma_max(Delta_i) <= 1/beta``, and ``j (v_i^H G_i u_i - u_i^H G_i v_i) = 0`` when
    ``Delta_i = delta I`` with ``delta`` real; the sum contradicts ``v^H X v > 0``.) For repeated
    scalars ``D_i`` and ``G_i`` are full Hermitian ``r x r`` blocks, for full blocks ``d_i I``.
    The smallest ``beta`` for given scalings is the square root of the largest generalised
    eigenvalue of ``(M^H D_out M + j(G M - M^H G^H), D_in)``, a quasi-convex function of
    ``(D, G)`` whose local minima are global (on the segment towards a better point the pencil
    stays below the level). It is minimised by BFGS with a weak Wolfe line search (Lewis &
    Overton 2013) on a soft maximum (log-sum-exp, temperature ``tol``) of the eigenvalues, in
    the variables ``D = T^H L L^H T`` (``L`` block lower-triangular with a log-diagonal, ``T``
    a fixed base) and ``G``; the best exact eigenvalue met is kept. The start is Osborne
    balancing (one factor per channel) or, along a frequency grid, the previous frequency's
    point and BFGS matrix, with a cold probe against a stalled warm state (abandoned early when
    clearly losing); if the better run's scalings fail the certificate check, the other run's
    are taken and the grid goes on from them. After the sweep, a backward pass reruns each
    frequency from its upper neighbour's state (``repair``). A grid of 40 frequencies or more is
    swept as two such chains over its halves (``segments``), each from a cold start, which
    ``workers=2`` runs in two processes with the same result. (An SQP on the eigenvalue cluster, Overton-style, was prototyped: the
    optimal ``D`` of LFT-like problems is nearly singular, ``cond(D) ~ 1e6``, and the
    first-order BFGS was both simpler and faster to 0.5 %.) Every returned ``upper`` is
    certified: ``X`` is formed in the original coordinates and its smallest eigenvalue must
    exceed a rounding-error bound (:func:`verify_upper`), ``beta`` being inflated just enough
    (``1e-12`` relative upwards) for that; if the check still fails, the D-only bound of the same
    ``D`` and then ``sigma_max(M)`` are tried, and ``MuResult.certificate`` says which one holds.

Lower bound
    ``mu(M) = max{rho_R(Q M) : Q in Q}`` (Young & Doyle 1990), ``Q`` the structured matrices with
    real entries in ``[-1, 1]`` and unitary complex blocks. A mixed power iteration (Packard &
    Doyle 1993 for the complex blocks; the real blocks by a projected step on
    ``Re(w_i^H a_i)``, the stationarity condition of Young & Doyle) from the upper bound's top
    eigenvector, the real eigenvalues of ``M`` (``Delta = I / lambda``) and the previous
    frequency's worst case give exact candidates ``Delta = Q / lambda`` (``lambda`` real when
    there are real blocks). A local search then minimises ``t`` subject to
    ``v_i = delta_i (M v)_i`` (scalar blocks, ``|delta_i| <= t``, real where the block is real),
    ``||v_i|| <= t ||(M v)_i||`` (full blocks, ``Delta_i = v_i u_i^H / |u_i|^2``) and
    ``||v|| = 1``, by IPOPT on a CasADi NLP built once per structure, from the largest
    eigenvalue of ``M Q``, the previous frequency's and the neighbours' worst cases, and at the
    largest upper bounds also from a few random members of ``Q``. By default
    (``local_search='peak'``) the searches run after the sweep and only where the upper bound
    exceeds the largest lower bound found so far (in decreasing order of the upper bound): the
    peak lower bound, the one robust stability needs, is what they can raise; elsewhere the
    lower bound is the power iteration's (``'everywhere'`` searches at every frequency, several
    times slower on the VEGA loop). These searches run on the channel-balanced ``T M T^-1`` (``T`` from the Osborne
    balancing, commuting with ``Delta``: the same ``Delta`` is singular for both). Every lower
    bound comes with its perturbation ``Delta`` (the block structure exactly) and a null vector
    ``x`` of ``I - M Delta``; it is kept only if
    ``||(I - M Delta) x|| <= 1e-9 ||M|| ||Delta|| ||x||`` on the original ``M``
    (:func:`verify_lower`), and
    ``lower = 1 / sigma_max(Delta)``. The lower bound is a local optimum (real mu is NP-hard
    and can be discontinuous): a gap to the upper bound says mu lies in between, nothing more.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import zheevd as _zheevd, ztrtrs as _ztrtrs

__all__ = ["MuBlock", "BlockStructure", "MuResult", "mussv", "verify_upper", "verify_lower"]

_EPS = np.finfo(float).eps


# --------------------------------------------------------------------------------------------
# Block structure
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MuBlock:
    """One block ``Delta_i`` of the structure.

    Attributes
    ----------
    kind : str
        ``'real'`` (``delta I_r``, ``delta`` real), ``'complex'`` (``delta I_r``, ``delta``
        complex) or ``'full'`` (full complex ``rows x cols`` matrix).
    rows, cols : int
        Size of ``Delta_i``: it drives ``rows`` inputs of ``M`` and reads ``cols`` outputs.
    in_start, out_start : int
        First input (column) and output (row) of ``M`` belonging to the block.
    """

    kind: str
    rows: int
    cols: int
    in_start: int
    out_start: int

    @property
    def in_slice(self) -> slice:
        return slice(self.in_start, self.in_start + self.rows)

    @property
    def out_slice(self) -> slice:
        return slice(self.out_start, self.out_start + self.cols)

    @property
    def scalar(self) -> bool:
        """True for repeated scalar blocks (real or complex)."""
        return self.kind != "full"


@dataclass(frozen=True)
class BlockStructure:
    """A validated block structure (MATLAB ``mussv`` rows).

    Build it with :meth:`from_blk`; ``M`` must be ``n_out x n_in``.
    """

    blocks: tuple[MuBlock, ...]
    n_in: int
    n_out: int

    @classmethod
    def from_blk(cls, blk) -> "BlockStructure":
        """Parse MATLAB block-structure rows ``[[r, c], ...]``.

        ``[-r, 0]``: repeated real scalar ``delta I_r``; ``[r, 0]``: repeated complex scalar;
        ``[r, c]`` with ``c >= 1``: full complex ``r x c`` block (``[1, 1]`` is a complex scalar).

        Raises
        ------
        ValueError
            One line naming the offending row.
        """
        if isinstance(blk, BlockStructure):
            return blk
        try:
            arr = np.asarray(blk, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"blk: expected rows [r, c] of integers, got {blk!r}") from None
        if arr.ndim == 1 and arr.size == 2:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
            raise ValueError(f"blk: expected an (N, 2) array of rows [r, c], got shape {arr.shape}")
        blocks = []
        n_in = n_out = 0
        for i, (r, c) in enumerate(arr):
            row = f"[{_fmt(r)}, {_fmt(c)}]"
            if not (np.isfinite(r) and np.isfinite(c)) or r != round(r) or c != round(c):
                raise ValueError(f"blk row {i} {row}: block sizes must be integers")
            r, c = int(round(r)), int(round(c))
            if r < 0:
                if c != 0:
                    raise ValueError(f"blk row {i} {row}: a real block must be [-r, 0] "
                                     "(repeated real scalar); real full blocks are not supported")
                kind, rows, cols = "real", -r, -r
            elif r == 0:
                raise ValueError(f"blk row {i} {row}: block sizes must be nonzero")
            elif c == 0:
                kind, rows, cols = "complex", r, r
            elif c < 0:
                raise ValueError(f"blk row {i} {row}: the column size of a full block must be positive")
            else:
                kind, rows, cols = "full", r, c
            blocks.append(MuBlock(kind, rows, cols, n_in, n_out))
            n_in += rows
            n_out += cols
        return cls(tuple(blocks), n_in, n_out)

    @property
    def square(self) -> bool:
        """True if every block is square (then ``M`` is square and ``delta I`` is a member)."""
        return all(b.rows == b.cols for b in self.blocks)

    @property
    def has_real(self) -> bool:
        return any(b.kind == "real" for b in self.blocks)

    def to_blk(self) -> np.ndarray:
        """The MATLAB rows again, shape ``(N, 2)``."""
        return np.array([[-b.rows, 0] if b.kind == "real" else [b.rows, 0] if b.kind == "complex"
                         else [b.rows, b.cols] for b in self.blocks], dtype=int)

    def assemble(self, values: Sequence) -> np.ndarray:
        """``Delta`` (``n_in x n_out``) from one value per block: a real number (real block), a
        complex number (complex scalar) or a ``rows x cols`` matrix (full block)."""
        if len(values) != len(self.blocks):
            raise ValueError(f"assemble: expected {len(self.blocks)} block values, got {len(values)}")
        D = np.zeros((self.n_in, self.n_out), dtype=complex)
        for b, v in zip(self.blocks, values):
            if b.kind == "full":
                D[b.in_slice, b.out_slice] = np.asarray(v, dtype=complex).reshape(b.rows, b.cols)
            else:
                if b.kind == "real" and np.iscomplexobj(v) and np.imag(v) != 0:
                    raise ValueError(f"assemble: block {b} is real, got {v!r}")
                D[b.in_slice, b.out_slice] = complex(v) * np.eye(b.rows)
        return D

    def values_of(self, Delta: np.ndarray) -> list:
        """Inverse of :meth:`assemble` (reads the first diagonal entry of scalar blocks)."""
        out = []
        for b in self.blocks:
            blk = Delta[b.in_slice, b.out_slice]
            if b.kind == "full":
                out.append(np.array(blk))
            elif b.kind == "real":
                out.append(float(blk[0, 0].real))
            else:
                out.append(complex(blk[0, 0]))
        return out

    def check_member(self, Delta: np.ndarray, rtol: float = 1e-12) -> None:
        """Raise ``ValueError`` unless ``Delta`` has this block structure (zeros outside the
        blocks, scalar blocks ``delta I``, real blocks real) to ``rtol`` of its norm."""
        Delta = np.asarray(Delta)
        if Delta.shape != (self.n_in, self.n_out):
            raise ValueError(f"Delta has shape {Delta.shape}, the structure needs ({self.n_in}, {self.n_out})")
        tol = rtol * max(np.abs(Delta).max(initial=0.0), 1e-300)
        rest = Delta.copy()
        for i, b in enumerate(self.blocks):
            blk = Delta[b.in_slice, b.out_slice]
            if b.scalar:
                d = blk[0, 0]
                if np.abs(blk - d * np.eye(b.rows)).max() > tol:
                    raise ValueError(f"Delta block {i} is not a scalar times the identity")
                if b.kind == "real" and abs(d.imag) > tol:
                    raise ValueError(f"Delta block {i} is real in the structure, has imaginary part {d.imag:.3g}")
            rest[b.in_slice, b.out_slice] = 0.0
        if np.abs(rest).max(initial=0.0) > tol:
            raise ValueError("Delta has nonzero entries outside the diagonal blocks")

    def delta_norm(self, Delta: np.ndarray) -> float:
        """``sigma_max(Delta)`` = the largest block norm."""
        n = 0.0
        for b in self.blocks:
            blk = Delta[b.in_slice, b.out_slice]
            n = max(n, abs(blk[0, 0]) if b.scalar else float(np.linalg.norm(blk, 2)))
        return n


def _fmt(x: float) -> str:
    return str(int(x)) if np.isfinite(x) and x == round(x) else repr(float(x))


# --------------------------------------------------------------------------------------------
# Certificates
# --------------------------------------------------------------------------------------------


def verify_upper(M: np.ndarray, beta: float, D_out: np.ndarray, D_in: np.ndarray,
                 G: np.ndarray | None = None, structure: BlockStructure | None = None) -> bool:
    """Check the D-G certificate ``mu(M) <= beta`` numerically.

    True if ``D_out`` and ``D_in`` are Hermitian positive definite and
    ``X = beta^2 D_in - M^H D_out M - j (G M - M^H G^H)`` is positive definite with a margin
    that covers rounding: ``X`` is scaled by its diagonal (``S X S``, ``S = diag(X)^-1/2``, an
    exact congruence up to relative rounding), and the smallest eigenvalue of ``S X S`` must
    exceed ``S E S`` (2-norm bound), ``E = 4 (n + 2) eps (beta^2 |D_in| + |M|^H |D_out| |M|
    + 2 |G| |M|)`` the entrywise bound on the error of forming ``X``, plus the eigensolver's
    ``4 n eps ||S X S||``. With a ``structure``, the scalings must also commute with it
    (block-diagonal, ``d I`` on full blocks, ``G`` Hermitian and zero outside the real blocks).
    """
    M = np.asarray(M, dtype=complex)
    n_out, n_in = M.shape
    G = np.zeros((n_in, n_out), complex) if G is None else np.asarray(G, dtype=complex)
    D_out = np.asarray(D_out, dtype=complex)
    D_in = np.asarray(D_in, dtype=complex)
    if not (np.all(np.isfinite(D_out)) and np.all(np.isfinite(D_in)) and np.all(np.isfinite(G))
            and np.isfinite(beta) and beta >= 0):
        return False
    if structure is not None and not _scalings_commute(structure, D_out, D_in, G):
        return False
    for D in (D_out, D_in):
        if np.abs(D - D.conj().T).max(initial=0.0) > 1e-12 * np.abs(D).max(initial=1.0):
            return False
        if not _pd_scaled(D, np.zeros(D.shape)):
            return False
    GM = G @ M
    X = beta**2 * D_in - M.conj().T @ (D_out @ M) - 1j * (GM - GM.conj().T)
    X = 0.5 * (X + X.conj().T)
    aM = np.abs(M)
    aGM = np.abs(G) @ aM
    E = 4 * (max(n_in, n_out) + 2) * _EPS * (beta**2 * np.abs(D_in) + aM.T @ (np.abs(D_out) @ aM)
                                             + aGM + aGM.T)
    return _pd_scaled(X, E)


def _norm(x: np.ndarray) -> float:
    """2-norm of a vector, Frobenius norm of a matrix: numpy's ``linalg.norm(x)`` computation
    (the same rounding) without its dispatch overhead, for the inner loops."""
    x = x.ravel()
    if np.iscomplexobj(x):
        xr, xi = x.real, x.imag
        return np.sqrt(xr.dot(xr) + xi.dot(xi))
    return np.sqrt(x.dot(x))


def _fro(X: np.ndarray) -> float:
    """Frobenius norm by one BLAS dot (where the rounding of :func:`_norm` need not be matched:
    the conditioning test of :meth:`_UpperSolver._ill_conditioned`)."""
    return float(np.sqrt(np.vdot(X, X).real))


def _lower_inverse(L: np.ndarray, I: np.ndarray) -> np.ndarray:
    """``L^-1`` for a C-ordered complex lower-triangular ``L``: the LAPACK call scipy's
    ``solve_triangular(L, I, lower=True)`` makes (``trtrs`` on the transposed system, the same
    rounding), without its wrapper's overhead (a third of the pencil's cost at n = 36). A
    singular ``L`` gives non-finite entries."""
    x, info = _ztrtrs(L.T, I, lower=0, trans=1)
    if info != 0:
        x = np.full(L.shape, np.nan, complex)
    return x


def _pd_scaled(X: np.ndarray, E: np.ndarray) -> bool:
    """Is the Hermitian ``X`` positive definite, whatever a Hermitian perturbation bounded
    entrywise by ``E``? Checked on the diagonally scaled ``S X S``."""
    d = np.real(np.diag(X))
    if X.size == 0:
        return True
    if np.any(d <= np.diag(E)):
        return False
    s = 1.0 / np.sqrt(d)
    Xs = X * s[:, None] * s[None, :]
    Es = E * s[:, None] * s[None, :]
    lam = np.linalg.eigvalsh(0.5 * (Xs + Xs.conj().T))
    n = X.shape[0]
    return bool(lam[0] > np.linalg.norm(Es) + 4 * n * _EPS * max(abs(lam[-1]), 1.0))


def _scalings_commute(S: BlockStructure, D_out, D_in, G, rtol: float = 1e-12) -> bool:
    """Do ``D_out``, ``D_in``, ``G`` have the block form that commutes with the structure?"""
    scale = max(np.abs(D_out).max(initial=0.0), np.abs(D_in).max(initial=0.0), 1e-300)
    tol = rtol * scale
    mask_out = np.zeros(D_out.shape, bool)
    mask_in = np.zeros(D_in.shape, bool)
    mask_g = np.zeros(G.shape, bool)
    for b in S.blocks:
        mask_out[b.out_slice, b.out_slice] = True
        mask_in[b.in_slice, b.in_slice] = True
        if b.kind == "full":
            d = D_in[b.in_start, b.in_start]
            if (np.abs(D_in[b.in_slice, b.in_slice] - d * np.eye(b.rows)).max() > tol
                    or np.abs(D_out[b.out_slice, b.out_slice] - d * np.eye(b.cols)).max() > tol):
                return False
        else:
            if np.abs(D_in[b.in_slice, b.in_slice] - D_out[b.out_slice, b.out_slice]).max() > tol:
                return False
        if b.kind == "real":
            mask_g[b.in_slice, b.out_slice] = True
    gscale = max(np.abs(G).max(initial=0.0), 1e-300)
    return bool(np.abs(D_out[~mask_out]).max(initial=0.0) <= tol
                and np.abs(D_in[~mask_in]).max(initial=0.0) <= tol
                and np.abs(G[~mask_g]).max(initial=0.0) <= rtol * gscale)


def verify_lower(M: np.ndarray, Delta: np.ndarray, x: np.ndarray | None = None) -> float:
    """Relative singularity residual of ``I - M Delta``.

    With a null-vector estimate ``x``: ``||(I - M Delta) x|| / (||M|| ||Delta|| ||x||)`` (an
    upper bound on ``sigma_min(I - M Delta)`` relative to ``||M Delta||``); without: the smallest
    singular value of ``I - M Delta`` over ``||M|| ||Delta||`` (2-norms).
    """
    M = np.asarray(M, dtype=complex)
    Delta = np.asarray(Delta, dtype=complex)
    scale = max(np.linalg.norm(M, 2) * np.linalg.norm(Delta, 2), 1e-300)
    A = np.eye(M.shape[0]) - M @ Delta
    if x is None:
        return float(np.linalg.svd(A, compute_uv=False)[-1] / scale)
    x = np.asarray(x, dtype=complex)
    return float(np.linalg.norm(A @ x) / (scale * np.linalg.norm(x)))


# --------------------------------------------------------------------------------------------
# Upper bound: D-G scalings
# --------------------------------------------------------------------------------------------


@dataclass
class _Scalings:
    """Scalings in factored form: ``D_in = T_in^H T_in``, ``D_out = T_out^H T_out`` and
    ``G = T_in^H Gt T_out`` (``T`` block upper-triangular, ``Gt`` Hermitian on real blocks)."""

    T_in: np.ndarray
    T_out: np.ndarray
    Gt: np.ndarray

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        D_in = self.T_in.conj().T @ self.T_in
        D_out = self.T_out.conj().T @ self.T_out
        G = self.T_in.conj().T @ self.Gt @ self.T_out
        return 0.5 * (D_out + D_out.conj().T), 0.5 * (D_in + D_in.conj().T), G


class _UpperSolver:
    """Minimise the largest generalised eigenvalue of the D-G pencil for one structure.

    Parameters ``x``, around a base ``T`` (``x = 0`` is ``L = I``, ``D = T^H T``): per scalar
    block the log-diagonal and the complex strictly-lower entries of ``L_i``
    (``D_i = T_i^H L_i L_i^H T_i``), per full block one log-scale, per real block the real
    diagonal and complex lower entries of ``Gt_i`` (``G = T_in^H Gt T_out``).
    """

    def __init__(self, S: BlockStructure):
        self.S = S
        self.square = S.square
        # parameter index arrays
        p = 0
        dg_p, dg_in, dg_out = [], [], []            # L diagonals (in and out positions)
        full_p, full_in, full_out = [], [], []      # one log-scale per full block, many positions
        off_p, off_in_r, off_in_c, off_out_r, off_out_c = [], [], [], [], []
        g_p, g_in, g_out = [], [], []               # G diagonal
        go_p, go_ai, go_bi, go_ao, go_bo = [], [], [], [], []
        for b in S.blocks:
            if b.kind == "full":
                full_p.append(p)
                full_in.append(np.arange(b.in_start, b.in_start + b.rows))
                full_out.append(np.arange(b.out_start, b.out_start + b.cols))
                p += 1
                continue
            r = b.rows
            for a in range(r):
                dg_p.append(p); dg_in.append(b.in_start + a); dg_out.append(b.out_start + a)
                p += 1
            for a in range(r):
                for c in range(a):
                    off_p.append(p)
                    off_in_r.append(b.in_start + a); off_in_c.append(b.in_start + c)
                    off_out_r.append(b.out_start + a); off_out_c.append(b.out_start + c)
                    p += 2
        self.nL = p
        for b in S.blocks:
            if b.kind != "real":
                continue
            r = b.rows
            for a in range(r):
                g_p.append(p); g_in.append(b.in_start + a); g_out.append(b.out_start + a)
                p += 1
            for a in range(r):
                for c in range(a):
                    go_p.append(p)
                    go_ai.append(b.in_start + a); go_bi.append(b.in_start + c)
                    go_ao.append(b.out_start + a); go_bo.append(b.out_start + c)
                    p += 2
        self.n = p
        ia = lambda v: np.asarray(v, dtype=int)
        self.dg_p, self.dg_in, self.dg_out = ia(dg_p), ia(dg_in), ia(dg_out)
        self.full_p = ia(full_p)
        self.exp_p = np.concatenate([self.dg_p, self.full_p])     # the log-scale parameters
        self.full_in_p = ia(np.concatenate([[pp] * len(x) for pp, x in zip(full_p, full_in)])) if full_p else ia([])
        self.full_out_p = ia(np.concatenate([[pp] * len(x) for pp, x in zip(full_p, full_out)])) if full_p else ia([])
        self.full_in = ia(np.concatenate(full_in)) if full_p else ia([])
        self.full_out = ia(np.concatenate(full_out)) if full_p else ia([])
        self.off_p = ia(off_p)
        self.off_in_r, self.off_in_c = ia(off_in_r), ia(off_in_c)
        self.off_out_r, self.off_out_c = ia(off_out_r), ia(off_out_c)
        self.g_p, self.g_in, self.g_out = ia(g_p), ia(g_in), ia(g_out)
        self.go_p = ia(go_p)
        self.go_ai, self.go_bi, self.go_ao, self.go_bo = ia(go_ai), ia(go_bi), ia(go_ao), ia(go_bo)
        self.I_in = np.eye(S.n_in)
        self.I_out = np.eye(S.n_out)
        self._groups = None
        # flat (row-major) positions for the evaluation's gathers and scatters: the gradient reads
        # the entries of dense rank-2a products at the parameters' positions
        ni, no = S.n_in, S.n_out
        self.f_dg_in, self.f_dg_out = self.dg_in * (ni + 1), self.dg_out * (no + 1)
        self.f_full_in, self.f_full_out = self.full_in * (ni + 1), self.full_out * (no + 1)
        self.f_off_in, self.f_off_out = self.off_in_r * ni + self.off_in_c, self.off_out_r * no + self.off_out_c
        self.f_g = self.g_out * ni + self.g_in                 # P = Yw V^H (n_out x n_in)
        self.f_s1, self.f_s2 = self.go_bo * ni + self.go_ai, self.go_ao * ni + self.go_bi
        self.f_gt_g = self.g_in * no + self.g_out              # Gt (n_in x n_out)
        self.f_gt_a, self.f_gt_b = self.go_ai * no + self.go_bo, self.go_bi * no + self.go_ao
        # L_in positions, in unpack's order: diagonal, full-block diagonal, strictly lower
        self.f_L_in = np.concatenate([self.f_dg_in, self.f_full_in, self.f_off_in])
        self.f_L_out = np.concatenate([self.f_dg_out, self.f_full_out, self.f_off_out])

    # -- parameter maps ---------------------------------------------------------------------

    def unpack(self, x: np.ndarray):
        S = self.S
        off = x[self.off_p] + 1j * x[self.off_p + 1]
        vals = np.concatenate([np.exp(x[self.dg_p]), np.exp(x[self.full_in_p]), off])
        L_in = np.zeros((S.n_in, S.n_in), complex)
        L_in.ravel()[self.f_L_in] = vals
        if self.square:
            L_out = L_in
        else:
            L_out = np.zeros((S.n_out, S.n_out), complex)
            L_out.ravel()[self.f_L_out] = np.concatenate([vals[:self.dg_p.size], np.exp(x[self.full_out_p]), off])
        Gt = np.zeros((S.n_in, S.n_out), complex)
        gf = Gt.ravel()
        gf[self.f_gt_g] = x[self.g_p]
        go = x[self.go_p] + 1j * x[self.go_p + 1]
        gf[self.f_gt_a] = go
        gf[self.f_gt_b] = go.conj()
        return L_in, L_out, Gt

    def pack_G(self, Gt: np.ndarray) -> np.ndarray:
        """Parameters of ``L = I`` and the given ``Gt``."""
        x = np.zeros(self.n)
        x[self.g_p] = Gt[self.g_in, self.g_out].real
        go = 0.5 * (Gt[self.go_ai, self.go_bo] + Gt[self.go_bi, self.go_ao].conj())
        x[self.go_p] = go.real
        x[self.go_p + 1] = go.imag
        return x

    # -- objective ---------------------------------------------------------------------------

    def _pencil_lower(self, x: np.ndarray, Mt: np.ndarray):
        """The pencil's matrix ``L_in^-1 (M^H D_out M + j (G M - M^H G^H)) L_in^-H`` (Hermitian up
        to rounding; LAPACK's Hermitian solvers read its lower triangle) and the factors:
        ``(H, L_in, L_out, Li_in, Li_out, N, Gt)``. With ``A = Mt L_in^-H``: ``N = L_out^H A`` and
        ``Gh N = L_in^-1 Gt A`` (``L_out^-H L_out^H = I``), one product fewer than forming ``Gh``."""
        L_in, L_out, Gt = self.unpack(x)
        Li_in = _lower_inverse(L_in, self.I_in)
        Li_out = Li_in if self.square else _lower_inverse(L_out, self.I_out)
        A = Mt @ Li_in.conj().T
        N = L_out.conj().T @ A
        GN = Li_in @ (Gt @ A)
        H = N.conj().T @ N + 1j * (GN - GN.conj().T)
        return H, L_in, L_out, Li_in, Li_out, N, Gt

    def pencil(self, x: np.ndarray, Mt: np.ndarray):
        """Normalised Hermitian matrix ``L_in^-1 H L_in^-H`` of the pencil (symmetrised) and the
        factors, with ``Gh = L_in^-1 Gt L_out^-H``: ``(H, L_in, L_out, Li_in, Li_out, N, Gh)``."""
        H, L_in, L_out, Li_in, Li_out, N, Gt = self._pencil_lower(x, Mt)
        Gh = Li_in @ Gt @ Li_out.conj().T
        return 0.5 * (H + H.conj().T), L_in, L_out, Li_in, Li_out, N, Gh

    def fun_grad(self, x: np.ndarray, Mt: np.ndarray, lam_ref: float, tau: float, rec: dict):
        """:meth:`_fun_grad` with the guards: ``(inf, 0)`` at a non-finite point, a log-scale
        beyond 40, or a non-finite result. Floating-point warnings are the caller's to silence
        (:meth:`_run` evaluates under ``np.errstate(all='ignore')``)."""
        rec["nev"] = rec.get("nev", 0) + 1
        if not np.isfinite(x).all() or (self.exp_p.size and np.abs(x[self.exp_p]).max() > 40.0):
            return np.inf, np.zeros(self.n)
        f, g = self._fun_grad(x, Mt, lam_ref, tau, rec)
        if not np.isfinite(g).all() or not np.isfinite(f):
            return np.inf, np.zeros(self.n)
        return f, g

    def _fun_grad(self, x: np.ndarray, Mt: np.ndarray, lam_ref: float, tau: float, rec: dict):
        """Soft maximum ``tau log sum exp(lambda_k / (lam_ref tau))`` and its gradient; records
        the best exact ``lambda_max`` seen in ``rec``. A non-finite trial point (overflow of
        the exponential parametrisation) gives ``+inf``, which the line search rejects."""
        # only its lower triangle is read (zheevd, lower=1): no symmetrisation
        H, L_in, L_out, Li_in, Li_out = self._pencil_lower(x, Mt)[:5]
        if not np.all(np.isfinite(H)):
            return np.inf, np.zeros(self.n)
        if self._ill_conditioned(L_in, Li_in, L_out, Li_out):
            rec["capped"] = rec.get("capped", 0) + 1
            return np.inf, np.zeros(self.n)
        lam, U, info = _zheevd(H, compute_v=1, lower=1)
        if info != 0:
            return np.inf, np.zeros(self.n)
        lmax = lam[-1]
        if lmax < rec["lam"]:
            rec["lam"], rec["x"] = lmax, x.copy()
        z = (lam - lmax) / (lam_ref * tau)
        e = np.exp(z)
        s = e.sum()
        f = lmax / lam_ref + tau * np.log(s)
        w = e / s
        act = w > 1e-14
        w = w[act] / lam_ref
        # the gradient is low-rank (a = number of active eigenvalues, often 1-3):
        # dD_out = Y diag(w) Y^H, dD_in = -V diag(w lam) V^H, dG = j-part of Y diag(w) V^H, and
        # d/dL of trace(dD L L^H) = 2 dD L; the entries of (dD L) at the parameters' positions are
        # read from dense rank-2a products (flat gathers)
        V = Li_in.conj().T @ U[:, act]
        Y = Mt @ V
        Yw = Y * w
        Vn = V * (-w * lam[act])
        g = np.zeros(self.n)
        if self.square:
            C = np.concatenate([Vn, Yw], axis=1)                                   # (n, 2a)
            F = (C @ (L_in.T @ np.concatenate([V, Y], axis=1).conj()).T).ravel()   # dD L, (n, n)
            Lf = L_in.ravel()
            g[self.dg_p] = 2.0 * F[self.f_dg_in].real * Lf[self.f_dg_in].real
            if self.full_p.size:
                np.add.at(g, self.full_in_p, 2.0 * F[self.f_full_in].real * Lf[self.f_full_in].real)
            go = 2.0 * F[self.f_off_in]
        else:
            Fi = (Vn @ (L_in.T @ V.conj()).T).ravel()
            Fo = (Yw @ (L_out.T @ Y.conj()).T).ravel()
            Lfi, Lfo = L_in.ravel(), L_out.ravel()
            g[self.dg_p] = 2.0 * (Fi[self.f_dg_in].real * Lfi[self.f_dg_in].real
                                  + Fo[self.f_dg_out].real * Lfo[self.f_dg_out].real)
            if self.full_p.size:
                np.add.at(g, self.full_in_p, 2.0 * Fi[self.f_full_in].real * Lfi[self.f_full_in].real)
                np.add.at(g, self.full_out_p, 2.0 * Fo[self.f_full_out].real * Lfo[self.f_full_out].real)
            go = 2.0 * (Fi[self.f_off_in] + Fo[self.f_off_out])
        g[self.off_p] = go.real
        g[self.off_p + 1] = go.imag
        if self.g_p.size:
            P = (Yw @ V.conj().T).ravel()                  # Y diag(w) V^H, (n_out, n_in)
            g[self.g_p] = -2.0 * P[self.f_g].imag
            s1, s2 = P[self.f_s1], P[self.f_s2]
            g[self.go_p] = -2.0 * (s1 + s2).imag
            g[self.go_p + 1] = -2.0 * (s1 - s2).real
        return f, g

    _COND_MAX = 1e5

    def _ill_conditioned(self, L_in, Li_in, L_out, Li_out) -> bool:
        """``cond(L) > 1e5`` (``cond(D) > 1e10``, Frobenius estimate): the pencil would be
        evaluated with a relative error near ``eps cond(D)``, so such steps are refused (the
        certificate check would reject the result anyway)."""
        c = _fro(L_in) * _fro(Li_in)
        if not self.square:
            c = max(c, _fro(L_out) * _fro(Li_out))
        return c > self._COND_MAX * np.sqrt(L_in.shape[0])

    def lam_max(self, x: np.ndarray, Mt: np.ndarray) -> tuple[float, np.ndarray]:
        H = self.pencil(x, Mt)[0]
        lam, U = np.linalg.eigh(H)
        return lam[-1], U[:, -1]

    # -- driver ------------------------------------------------------------------------------

    def transformed(self, M: np.ndarray, sc: _Scalings) -> np.ndarray:
        Ti_in = sla.solve_triangular(sc.T_in, self.I_in, lower=False)
        return sc.T_out @ M @ Ti_in

    def recentre(self, x: np.ndarray, Mt: np.ndarray, sc: _Scalings) -> tuple[_Scalings, np.ndarray]:
        _, L_in, L_out, _, _, N, Gh = self.pencil(x, Mt)
        T_in = L_in.conj().T @ sc.T_in
        T_out = T_in if self.square else L_out.conj().T @ sc.T_out
        # keep the scalings O(1): D and G are homogeneous of degree 1 (T of degree 1/2)
        c = 1.0 / np.sqrt(np.abs(np.diag(T_in)).max())
        new = _Scalings(T_in * c, T_out * c, 0.5 * (Gh + self._gt_herm(Gh)))
        return new, N

    def _gt_herm(self, Gt: np.ndarray) -> np.ndarray:
        """The Hermitian partner of ``Gt`` within each real block (``G_i^H`` placed back)."""
        out = np.zeros_like(Gt)
        for b in self.S.blocks:
            if b.kind == "real":
                out[b.in_slice, b.out_slice] = Gt[b.in_slice, b.out_slice].conj().T
        return out

    def osborne(self, M: np.ndarray, sweeps: int = 30) -> _Scalings:
        """Osborne balancing: the diagonal ``D`` (one entry per channel of a repeated scalar,
        which commutes with ``delta I``; one per full block) minimising ``||D M D^-1||_F``.
        Per channel, not per block: LFT channels carry physical scales over many decades (on the
        VEGA loop with its channels rescaled by 2^-14..2^14 a per-block start left the bound
        65x too high after the optimiser's budget)."""
        if self._groups is None:
            gin, gout, g = np.empty(self.S.n_in, int), np.empty(self.S.n_out, int), 0
            for b in self.S.blocks:
                if b.kind == "full":
                    gin[b.in_slice], gout[b.out_slice] = g, g
                    g += 1
                else:
                    gin[b.in_slice] = np.arange(g, g + b.rows)
                    gout[b.out_slice] = np.arange(g, g + b.rows)
                    g += b.rows
            self._groups = (gin, gout, g)
        gin, gout, ng = self._groups
        E_out = np.zeros((ng, self.S.n_out))
        E_out[gout, np.arange(self.S.n_out)] = 1.0
        E_in = np.zeros((ng, self.S.n_in))
        E_in[gin, np.arange(self.S.n_in)] = 1.0
        B2 = E_out @ (np.abs(M) ** 2) @ E_in.T
        np.fill_diagonal(B2, 0.0)
        tiny = 1e-300
        logd = np.zeros(ng)
        B2T = np.ascontiguousarray(B2.T)
        for _ in range(sweeps):
            before = logd.copy()
            for i in range(ng):
                d2 = np.exp(2 * logd)
                num = d2 @ B2T[i]                     # column i: (d_j / d_i)^2 B_ji^2
                den = B2[i] @ (1.0 / d2)              # row i: (d_i / d_j)^2 B_ij^2
                if num > tiny and den > tiny:
                    logd[i] = 0.25 * np.log(num / den)
            logd -= logd.mean()
            # converged: a sweep moved no scale by more than 1e-9 (relative); the balancing only
            # starts the optimisation and frames the lower-bound searches
            if np.abs(logd - before).max(initial=0.0) < 1e-9:
                break
        logd = np.clip(logd, -15, 15)
        t_in = np.exp(logd[gin])
        t_out = np.exp(logd[gout])
        c = 1.0 / np.sqrt(t_in.max())
        return _Scalings(np.diag(t_in * c).astype(complex), np.diag(t_out * c).astype(complex),
                         np.zeros((self.S.n_in, self.S.n_out), complex))

    def solve(self, M: np.ndarray, warm: "_Warm | None", tol: float, max_eval: int,
              cold: _Scalings | None = None, alternatives: bool = False, beat: float | None = None):
        """Minimise the pencil's largest eigenvalue for ``M``.

        From ``warm`` (the previous frequency's point, coordinates and BFGS inverse Hessian)
        with ``max_eval`` evaluations, then a cold probe (Osborne balancing, or
        ``D = I`` if lower) with a quarter of them, continued with another half if it is
        already lower; the better result is kept. Along a grid the warm start is usually much
        the better one, but near lightly damped resonances, where the optimal ``D`` changes
        fast, a warm start carried over many frequencies was seen to stall 27 % above the cold
        result. Without ``warm``, the cold start gets ``max_eval``. ``cold``: the Osborne
        balancing of ``M`` if already computed; ``beat``: a ``lambda`` the cold start must
        beat (it is then abandoned by :func:`_abandon_rule` when clearly losing). Returns
        ``(lambda_max, scalings, v, warm)`` with ``v`` the top generalised eigenvector
        (original coordinates, unit norm) and ``warm`` the state for the next frequency; with
        ``alternatives``, a list of such tuples, the best first and then the other run's result
        (for when the best one's scalings fail the certificate check).
        """
        out = lambda *runs: ([self._finish(M, *r[1:5]) for r in sorted(runs, key=lambda r: r[0])]
                             if alternatives else self._finish(M, *min(runs, key=lambda r: r[0])[1:5]))
        cold = self.osborne(M) if cold is None else cold
        Mt_c = self.transformed(M, cold)
        x_c = self.pack_G(cold.Gt)
        lam_c = self.lam_max(x_c, Mt_c)[0]
        ident = _Scalings(self.I_in.astype(complex), self.I_out.astype(complex),
                          np.zeros((self.S.n_in, self.S.n_out), complex))
        lam_i = self.lam_max(self.pack_G(ident.Gt), M)[0]      # D = I: sigma_max(M)^2
        if lam_i < lam_c:
            cold, Mt_c, x_c, lam_c = ident, M, self.pack_G(ident.Gt), lam_i
        if warm is None or self.n == 0:
            return out(self._run(M, cold, Mt_c, x_c, None, lam_c, tol, int(max_eval),
                                 abandon=() if beat is None else _abandon_rule(beat)))
        Mt_w, lam_w, Hinv = self._carried(M, warm)
        rw = self._run(M, warm.base, Mt_w, warm.x, Hinv, lam_w, tol, int(max_eval))
        if rw[0] <= 0.0:
            return out(rw)
        # a cold probe with a quarter of the budget; if it already beats the warm run, it goes on.
        # It is abandoned when clearly losing (:func:`_abandon_rule`).
        rc = self._run(M, cold, Mt_c, x_c, None, lam_c, tol, max(int(max_eval) // 4, 1),
                       abandon=_abandon_rule(rw[0]))
        if rc[0] < rw[0]:
            st = rc[4]
            lam_s = self.lam_max(st.x, rc[2])[0]
            rc2 = self._run(M, st.base, rc[2], st.x, st.Hinv, lam_s, tol, max(int(max_eval) // 2, 1))
            rc = rc2 if rc2[0] <= rc[0] else rc
        return out(rw, rc)

    def resume(self, M: np.ndarray, state: "_Warm", tol: float, max_eval: int):
        """Continue the optimisation at the same frequency from the state ``solve`` returned
        for it (same outputs as :meth:`solve`)."""
        Mt = self.transformed(M, state.base)
        lam0 = self.lam_max(state.x, Mt)[0]
        r = self._run(M, state.base, Mt, state.x, state.Hinv, lam0, tol, max_eval)
        return self._finish(M, *r[1:5])

    def _carried(self, M: np.ndarray, state: "_Warm"):
        """``(Mt, lambda, Hinv)`` of another frequency's ``state`` at ``M``: its inverse Hessian
        rescaled (the objective is scaled by ``1 / lam_ref``)."""
        Mt = self.transformed(M, state.base)
        lam0 = self.lam_max(state.x, Mt)[0]
        Hinv = state.Hinv
        if Hinv is not None and state.lam_ref > 0 and lam0 > 0:
            Hinv = Hinv * (lam0 / state.lam_ref)
        return Mt, lam0, Hinv

    #: evaluations after which a run from a neighbour's state gives up unless it already beats the
    #: bound in hand (a warm start that will win is below it by then; measured effect of the pass:
    #: ``benchmarks/bench_mu.py --sweep-check`` with and without ``--no-repair``)
    NEIGHBOUR_GIVE_UP = 10

    def from_neighbour(self, M: np.ndarray, state: "_Warm", tol: float, max_eval: int, beat: float):
        """A warm run at ``M`` from another frequency's ``state`` (as :meth:`solve`'s warm run, no
        cold probe), abandoned if after :attr:`NEIGHBOUR_GIVE_UP` evaluations its ``lambda`` is not
        below ``beat``. Returns ``(lambda_max, scalings, v, warm)``, or None if it ends (abandoned
        or not) without beating ``beat``."""
        Mt, lam0, Hinv = self._carried(M, state)
        r = self._run(M, state.base, Mt, state.x, Hinv, lam0, tol, max_eval, abandon=((self.NEIGHBOUR_GIVE_UP, beat),))
        if r[0] >= beat:
            return None
        return self._finish(M, *r[1:5])

    def _run(self, M, base, Mt, x0, Hinv, lam0, tol, budget, abandon=()):
        """BFGS from one start, re-centring when the optimum lies far from the base. Returns
        ``(lambda_best, base, Mt, x_best, warm, evaluations)``. ``abandon``: pairs
        ``(evaluations, lambda)``: the run stops once it has used that many evaluations with its
        best ``lambda_max`` still above that value."""
        if self.n == 0 or lam0 <= 0.0 or budget <= 0:
            return lam0, base, Mt, x0, _Warm(base, x0, None, lam0), 0
        tau = float(np.clip(tol, 1e-5, 0.05))
        left = int(budget)
        best = lam0
        while True:
            rec = {"lam": np.inf, "x": x0, "capped": 0, "nev": 0,
                   "abandon": [(n - (budget - left), lam) for n, lam in abandon]}
            f = lambda x, Mt=Mt, lam0=lam0, rec=rec: self.fun_grad(x, Mt, lam0, tau, rec)
            with np.errstate(all="ignore"):
                Hinv = _bfgs(f, x0, Hinv, left, rec, tol)
            left -= rec["nev"]
            xb = rec["x"]
            best = min(best, rec["lam"])
            if rec.get("abandoned"):
                return best, base, Mt, xb, _Warm(base, xb, Hinv, lam0), budget - left
            drift = max(np.abs(xb[self.dg_p]).max(initial=0.0), np.abs(xb[self.full_p]).max(initial=0.0))
            if not (rec["capped"] or drift > 3.0):
                return best, base, Mt, xb, _Warm(base, xb, Hinv, lam0), budget - left
            # the optimum lies far from the base (steps were refused for conditioning, or the
            # log-scales moved by e^3): re-centre there, restart the Hessian, go on with the
            # remaining evaluations
            gain = (lam0 - rec["lam"]) / lam0
            base, Mt = self.recentre(xb, Mt, base)
            x0, Hinv, lam0 = self.pack_G(base.Gt), None, rec["lam"]
            if left < 10 or lam0 <= 0.0 or (gain < 0.1 * tol and not rec["capped"]):
                return best, base, Mt, x0, _Warm(base, x0, None, lam0), budget - left

    def _finish(self, M, base, Mt, x, warm):
        """Scalings at ``x`` (re-centred copy), the exact ``lambda_max`` and top eigenvector."""
        sc, Mt2 = self.recentre(x, Mt, base)
        lam, u = self.lam_max(self.pack_G(sc.Gt), Mt2)
        Ti_in = sla.solve_triangular(sc.T_in, self.I_in, lower=False)
        v = Ti_in @ u
        return lam, sc, v / np.linalg.norm(v), warm


def _abandon_rule(lam_ref: float) -> tuple:
    """When a cold probe stops, against the ``lambda`` (= beta^2) it has to beat: above 10x
    after 10 evaluations, 3x after 20, 1.5x after 35. Measured on the VEGA loop at 60 s (104
    frequencies): at the 6 where the cold probe beat the warm run, it stood at <= 3.1x after 10,
    <= 1.5x after 20 and <= 1.16x after 30 evaluations; at the others, 1.2x to 40x after 20."""
    return ((10, 10.0 * lam_ref), (20, 3.0 * lam_ref), (35, 1.5 * lam_ref))


@dataclass
class _Warm:
    """Optimiser state carried from one frequency to the next."""

    base: _Scalings
    x: np.ndarray
    Hinv: np.ndarray | None
    lam_ref: float


def _bfgs(f, x, Hinv, max_eval: int, rec: dict, tol: float, c1: float = 1e-4, c2: float = 0.9):
    """BFGS with a weak Wolfe bisection line search (Lewis & Overton 2013: reliable on
    nonsmooth eigenvalue functions). Stops after ``max_eval`` evaluations or when the best
    exact ``lambda_max`` in ``rec`` improved by less than ``tol / 10`` (relative) over the last
    10 iterations, or as ``rec["abandon"]`` says (see :meth:`_UpperSolver._run`). Returns the inverse-Hessian approximation (its upper triangle is the
    reference: the updates are BLAS symmetric rank-1/rank-2 updates in place)."""
    from scipy.linalg.blas import dsymv, dsyr, dsyr2
    n = x.size
    fx, g = f(x)
    nev = 1
    fresh = Hinv is None
    Hinv = np.asfortranarray(np.eye(n) if Hinv is None else Hinv, dtype=float)
    hist = [rec["lam"]]
    while nev < max_eval:
        d = -dsymv(1.0, Hinv, g)
        gd = g @ d
        if not gd < 0:
            Hinv = np.asfortranarray(np.eye(n))
            fresh = True
            d = -g
            gd = -(g @ g)
            if gd == 0:
                break
        # first trial step at most 5 in any coordinate (log-scales: a factor e^5)
        lo, hi, t = 0.0, np.inf, min(1.0, 5.0 / max(np.abs(d).max(), 1e-300))
        xn, fn, gn = x, fx, g
        for _ in range(25):
            xt = x + t * d
            ft, gt = f(xt)
            nev += 1
            if ft > fx + c1 * t * gd:
                hi = t
            elif gt @ d < c2 * gd:
                lo = t
                xn, fn, gn = xt, ft, gt
            else:
                xn, fn, gn = xt, ft, gt
                break
            t = 0.5 * (lo + hi) if np.isfinite(hi) else 2.0 * t
            if nev >= max_eval or (np.isfinite(hi) and hi - lo < 1e-12):
                break
        if xn is x:
            if fresh:
                break
            Hinv = np.asfortranarray(np.eye(n))      # no descent along the quasi-Newton direction
            fresh = True
            continue
        s = xn - x
        y = gn - g
        sy = s @ y
        if sy > 1e-12 * _norm(s) * _norm(y):
            if fresh:
                Hinv = np.asfortranarray(np.eye(n) * (sy / (y @ y)))
                fresh = False
            Hy = dsymv(1.0, Hinv, y)
            rho = 1.0 / sy
            # H + (rho^2 y'Hy + rho) s s' - rho (s Hy' + Hy s')
            Hinv = dsyr2(-rho, s, Hy, a=Hinv, overwrite_a=True)
            Hinv = dsyr(rho * rho * (y @ Hy) + rho, s, a=Hinv, overwrite_a=True)
        x, fx, g = xn, fn, gn
        hist.append(rec["lam"])
        if len(hist) > 10 and hist[-11] - hist[-1] < 0.1 * tol * abs(hist[-1]):
            break
        if any(nev >= n and rec["lam"] > lam for n, lam in rec.get("abandon", ())):
            rec["abandoned"] = True
            break
    return Hinv


# --------------------------------------------------------------------------------------------
# Lower bound: power iteration, real eigenvalues, local search
# --------------------------------------------------------------------------------------------


@dataclass
class _Candidate:
    """A structured perturbation with ``I - M Delta`` (numerically) singular.

    ``values`` per block (see :meth:`BlockStructure.assemble`), ``x`` a null vector of
    ``I - M Delta`` (the loop signal ``u = M v``), ``method`` where it came from."""

    values: list
    x: np.ndarray
    method: str
    norm: float = np.nan
    residual: float = np.nan
    Delta: np.ndarray | None = None


_NLP_CACHE: dict = {}   # block structure -> compiled IPOPT problem (building one takes ~0.5 s at n = 51)


class _LowerSolver:
    """Lower-bound machinery for one block structure (the IPOPT problem is built on first use
    and cached for the structure)."""

    def __init__(self, S: BlockStructure):
        self.S = S
        nb = len(S.blocks)
        self.nb = nb
        self.bid_in = np.concatenate([np.full(b.rows, i) for i, b in enumerate(S.blocks)])
        self.bid_out = np.concatenate([np.full(b.cols, i) for i, b in enumerate(S.blocks)])
        self.kind = np.array([b.kind for b in S.blocks])
        self.real = self.kind == "real"
        self.cplx = self.kind == "complex"
        self.full = self.kind == "full"
        # in-space index -> out-space index for scalar blocks (same size); -1 for full blocks
        self.in2out = np.full(S.n_in, -1)
        for b in S.blocks:
            if b.scalar:
                self.in2out[b.in_slice] = np.arange(b.out_start, b.out_start + b.cols)
        self.sc_in = self.in2out >= 0
        self._nlp = None

    # -- helpers ------------------------------------------------------------------------------

    def _bsum(self, vals: np.ndarray, ids: np.ndarray) -> np.ndarray:
        if np.iscomplexobj(vals):
            return (np.bincount(ids, vals.real, self.nb) + 1j * np.bincount(ids, vals.imag, self.nb))
        return np.bincount(ids, vals, self.nb)

    def assemble_Q(self, q: np.ndarray, phi: np.ndarray, a: np.ndarray, w: np.ndarray) -> list:
        """Block values of ``Q``: ``q`` (real blocks), ``phi`` (complex), and the rank-one
        unitary part ``w_i a_i^H / (|w_i| |a_i|)`` of full blocks."""
        vals = []
        for i, b in enumerate(self.S.blocks):
            if b.kind == "real":
                vals.append(float(q[i]))
            elif b.kind == "complex":
                vals.append(complex(phi[i]))
            else:
                wi, ai = w[b.in_slice], a[b.out_slice]
                nw, na = np.linalg.norm(wi), np.linalg.norm(ai)
                vals.append(np.outer(wi, ai.conj()) / (nw * na) if nw > 0 and na > 0 else
                            np.zeros((b.rows, b.cols), complex))
        return vals

    # -- power iteration ----------------------------------------------------------------------

    def power(self, M: np.ndarray, b0: np.ndarray, w0: np.ndarray, iters: int = 80, check_at: int = 30) -> list:
        """Mixed power iteration; returns the block values of ``Q`` at the end.

        The iteration seldom meets its 1e-12 test (with real blocks it cycles), so it runs to
        ``iters``; it stops at ``check_at`` already if ``M Q`` has a real eigenvalue there (an
        exact candidate for :meth:`from_Q`; with no real block any eigenvalue is, so such
        structures always stop at ``check_at``). Measured 2026-12-15: on the VEGA loops at the 9
        points (936 frequencies) a plain stop at 30 left every peak lower bound equal or higher
        and changed 3 off-peak lower bounds (-23 %, -0.06 %, +770 %), 10-20 % less time, and this
        rule gave the same ``vega mu`` results as the plain stop; on the half-size random stand-in
        of ``bench_mu`` the plain stop lost the lower bound at 47 of 100 frequencies, which the
        check keeps."""
        S = self.S
        tiny = 1e-300
        b = b0 / max(_norm(b0), tiny)
        w = w0 / max(_norm(w0), tiny)
        q = np.zeros(self.nb)
        phi = np.ones(self.nb, complex)
        a = M @ b
        for it in range(iters):
            a = M @ b
            na = _norm(a)
            if na < tiny:
                break
            a /= na
            # block quantities with w (in-space) mapped onto the out-space blocks
            wo = np.zeros(S.n_out, complex)
            wo[self.in2out[self.sc_in]] = w[self.sc_in]
            s = self._bsum(wo.conj() * a, self.bid_out)
            a2 = self._bsum(np.abs(a) ** 2, self.bid_out)
            w2 = self._bsum(np.abs(w) ** 2, self.bid_in)
            # real blocks: projected step on Re(w_i^H a_i) (stationarity of rho_R(QM) in q_i)
            q = np.where(self.real, np.clip(q + s.real / np.sqrt(np.maximum(a2 * w2, tiny)), -1.0, 1.0), q)
            phi = np.where(self.cplx, np.conj(s) / np.maximum(np.abs(s), tiny), phi)
            zc = np.where(self.real, q, np.where(self.cplx, np.conj(phi), 0.0))   # z_i = conj(Q_i) w_i
            zfull = np.sqrt(w2 / np.maximum(a2, tiny))                            # full: |w_i|/|a_i| a_i
            z = np.where(self.full[self.bid_out], zfull[self.bid_out] * a, zc[self.bid_out] * wo)
            w = M.conj().T @ z
            nw = _norm(w)
            if nw < tiny:
                break
            w /= nw
            w2 = self._bsum(np.abs(w) ** 2, self.bid_in)
            # b_i = Q_i a_i (scalar blocks) or |a_i|/|w_i| w_i (full blocks)
            ai = np.zeros(S.n_in, complex)
            ai[self.sc_in] = a[self.in2out[self.sc_in]]
            bc = np.where(self.real, q, np.where(self.cplx, phi, 0.0))
            bfull = np.sqrt(a2 / np.maximum(w2, tiny))
            b_new = np.where(self.full[self.bid_in], bfull[self.bid_in] * w, bc[self.bid_in] * ai)
            nb_ = _norm(b_new)
            if nb_ < tiny:
                break
            b_new /= nb_
            done = _norm(b_new - b) < 1e-12
            b = b_new
            if done or (it + 1 == check_at < iters and self._real_eigenvalue(M, self.assemble_Q(q, phi, a, w))):
                break
        return self.assemble_Q(q, phi, a, w)

    def _real_eigenvalue(self, M: np.ndarray, Qvals: list) -> bool:
        """Does ``M Q`` have a real eigenvalue that :meth:`from_Q` would take (any eigenvalue
        when the structure has no real block)?"""
        if not self.real.any():
            return True
        lam = np.linalg.eigvals(M @ self.S.assemble(Qvals))
        return bool(lam.size and _exact_real(lam).any())

    def from_Q(self, M: np.ndarray, Qvals: list, method: str) -> tuple[_Candidate | None, _Candidate | None]:
        """Eigenvalues of ``M Q``: an exact candidate ``Delta = Q / lambda`` (``lambda`` real if
        the structure has real blocks) and, for the local search, a start from the largest
        eigenvalue whatever its phase."""
        Q = self.S.assemble(Qvals)
        lam, X = np.linalg.eig(M @ Q)
        if lam.size == 0:
            return None, None
        mag = np.abs(lam)
        k_any = int(np.argmax(mag))
        if mag[k_any] == 0:
            return None, None
        start = self._scaled(Qvals, lam[k_any], X[:, k_any], method)
        if self.real.any():
            ok = _exact_real(lam)
            if not ok.any():
                return None, start
            k = int(np.argmax(np.where(ok, mag, -1.0)))
            exact = self._scaled(Qvals, lam[k].real, X[:, k], method)
        else:
            exact = start
        return exact, start

    def _scaled(self, Qvals, lam, x, method) -> _Candidate:
        vals = []
        for b, v in zip(self.S.blocks, Qvals):
            if b.kind == "real":
                vals.append(float(np.real(v / lam)))
            elif b.kind == "complex":
                vals.append(complex(v / lam))
            else:
                vals.append(np.asarray(v) / lam)
        return _Candidate(vals, x, method)

    def real_eigenvalues(self, M: np.ndarray) -> _Candidate | None:
        """``Delta = I / lambda`` for the largest real eigenvalue of a square ``M``
        (``delta I`` belongs to every square structure, so ``mu >= rho_R(M)``)."""
        if not self.S.square:
            return None
        lam, X = np.linalg.eig(M)
        mag = np.abs(lam)
        ok = (np.abs(lam.imag) <= 1e-12 * mag) & (mag > 1e-14 * mag.max(initial=0.0))
        if not ok.any():
            return None
        k = int(np.argmax(np.where(ok, np.abs(lam), -1.0)))
        vals = [1.0 / lam[k].real if b.kind != "full" else np.eye(b.rows) / lam[k].real for b in self.S.blocks]
        return _Candidate(vals, X[:, k], "eig")

    def random_Q(self, rng: np.random.Generator) -> list:
        """A random member of ``Q``: real entries uniform in [-1, 1], unit complex scalars, full
        blocks with unit largest singular value."""
        vals = []
        for b in self.S.blocks:
            if b.kind == "real":
                vals.append(float(rng.uniform(-1.0, 1.0)))
            elif b.kind == "complex":
                vals.append(complex(np.exp(2j * np.pi * rng.uniform())))
            else:
                A = rng.standard_normal((b.rows, b.cols)) + 1j * rng.standard_normal((b.rows, b.cols))
                vals.append(A / np.linalg.norm(A, 2))
        return vals

    # -- verification -------------------------------------------------------------------------

    def verify(self, M: np.ndarray, c: _Candidate, nM: float, rtol: float = 1e-9) -> bool:
        """Fill ``c.Delta``, ``c.norm``, ``c.residual``; True if ``I - M Delta`` is singular to
        ``rtol`` (relative to ``||M|| ||Delta||``) along ``c.x`` and the norm is positive."""
        Delta = self.S.assemble(c.values)
        c.Delta = Delta
        c.norm = self.S.delta_norm(Delta)
        x = np.asarray(c.x, complex)
        nx = np.linalg.norm(x)
        if not (np.isfinite(c.norm) and c.norm > 0 and nx > 0):
            c.residual = np.inf
            return False
        c.residual = float(np.linalg.norm(x - M @ (Delta @ x)) / (nM * c.norm * nx))
        return bool(c.residual <= rtol)

    # -- local search (IPOPT) -----------------------------------------------------------------

    def _build_nlp(self):
        import casadi as ca
        S = self.S
        n_in, n_out = S.n_in, S.n_out
        Mr = ca.SX.sym("Mr", n_out, n_in)
        Mi = ca.SX.sym("Mi", n_out, n_in)
        vr = ca.SX.sym("vr", n_in)
        vi = ca.SX.sym("vi", n_in)
        nr = int(self.real.sum())
        nc = int(self.cplx.sum())
        dr = ca.SX.sym("dr", nr)
        dcr = ca.SX.sym("dcr", nc)
        dci = ca.SX.sym("dci", nc)
        t = ca.SX.sym("t")
        ur = ca.mtimes(Mr, vr) - ca.mtimes(Mi, vi)
        ui = ca.mtimes(Mr, vi) + ca.mtimes(Mi, vr)
        eq, ineq = [], []
        ir = ic = 0
        for b in S.blocks:
            vsr, vsi = vr[b.in_start:b.in_start + b.rows], vi[b.in_start:b.in_start + b.rows]
            usr, usi = ur[b.out_start:b.out_start + b.cols], ui[b.out_start:b.out_start + b.cols]
            if b.kind == "real":
                d = dr[ir]
                ir += 1
                eq += [vsr - d * usr, vsi - d * usi]
                ineq += [t - d, t + d]
            elif b.kind == "complex":
                xr, xi = dcr[ic], dci[ic]
                ic += 1
                eq += [vsr - (xr * usr - xi * usi), vsi - (xr * usi + xi * usr)]
                ineq += [t * t - xr * xr - xi * xi]
            else:
                ineq += [t * t * (ca.sumsqr(usr) + ca.sumsqr(usi)) - ca.sumsqr(vsr) - ca.sumsqr(vsi)]
        eq += [ca.sumsqr(vr) + ca.sumsqr(vi) - 1.0]
        g = ca.vertcat(*eq, *ineq)
        self._n_eq = int(sum(e.numel() for e in eq))
        self._n_ineq = int(sum(e.numel() for e in ineq))
        x = ca.vertcat(vr, vi, dr, dcr, dci, t)
        p = ca.vertcat(ca.vec(Mr), ca.vec(Mi))
        # variables are O(1) (M scaled to sigma_max = 1, |v| = 1): tolerances tighter than 1e-10
        # made IPOPT wander off a converged point; the result is verified independently anyway
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": 1e-10, "ipopt.constr_viol_tol": 1e-12, "ipopt.max_iter": 100,
                "ipopt.acceptable_tol": 1e-8, "ipopt.acceptable_constr_viol_tol": 1e-11,
                "ipopt.acceptable_iter": 3}
        self._nlp = ca.nlpsol("mu_lower", "ipopt", {"x": x, "p": p, "f": t, "g": g}, opts)
        self._nr, self._nc = nr, nc
        key = tuple(map(tuple, S.to_blk()))
        if len(_NLP_CACHE) >= 16:
            _NLP_CACHE.pop(next(iter(_NLP_CACHE)))
        _NLP_CACHE[key] = (self._nlp, self._n_eq, self._n_ineq, nr, nc)

    def _cached_nlp(self) -> bool:
        hit = _NLP_CACHE.get(tuple(map(tuple, self.S.to_blk())))
        if hit is None:
            return False
        self._nlp, self._n_eq, self._n_ineq, self._nr, self._nc = hit
        return True

    def local(self, M: np.ndarray, start: _Candidate) -> _Candidate | None:
        """Minimise ``||Delta||`` subject to ``I - M Delta`` singular, from ``start``."""
        S = self.S
        if self._nlp is None and not self._cached_nlp():
            self._build_nlp()
        scale = max(np.linalg.norm(M, 2), 1e-300)
        Mn = M / scale
        Delta0 = S.assemble(start.values) * scale
        u0 = np.asarray(start.x, complex)
        v0 = Delta0 @ u0
        nv = np.linalg.norm(v0)
        if not nv > 0:
            return None
        v0 = v0 / nv
        u0 = Mn @ v0
        d_r, d_c = [], []
        t0 = 0.0
        for b, val in zip(S.blocks, S.values_of(Delta0)):
            if b.kind == "real":
                d_r.append(float(np.real(val)))
                t0 = max(t0, abs(d_r[-1]))
            elif b.kind == "complex":
                d_c.append(complex(val))
                t0 = max(t0, abs(d_c[-1]))
            else:
                t0 = max(t0, float(np.linalg.norm(val, 2)))
        d_c = np.array(d_c, complex)
        x0 = np.concatenate([v0.real, v0.imag, d_r, d_c.real, d_c.imag, [t0]])
        p = np.concatenate([Mn.real.ravel(order="F"), Mn.imag.ravel(order="F")])
        lbg = np.concatenate([np.zeros(self._n_eq), np.zeros(self._n_ineq)])
        ubg = np.concatenate([np.zeros(self._n_eq), np.full(self._n_ineq, np.inf)])
        nx = x0.size
        lbx = np.full(nx, -np.inf)
        lbx[-1] = 0.0
        try:
            sol = self._nlp(x0=x0, p=p, lbg=lbg, ubg=ubg, lbx=lbx, ubx=np.full(nx, np.inf))
        except RuntimeError:
            return None
        xs = np.asarray(sol["x"]).ravel()
        n_in = S.n_in
        v = xs[:n_in] + 1j * xs[n_in:2 * n_in]
        k = 2 * n_in
        dr = xs[k:k + self._nr]
        k += self._nr
        dc = xs[k:k + self._nc] + 1j * xs[k + self._nc:k + 2 * self._nc]
        u = Mn @ v
        vals = []
        ir = ic = 0
        for b in S.blocks:
            if b.kind == "real":
                vals.append(float(dr[ir]) / scale)
                ir += 1
            elif b.kind == "complex":
                vals.append(complex(dc[ic]) / scale)
                ic += 1
            else:
                ui, vi = u[b.out_slice], v[b.in_slice]
                nu2 = float(np.vdot(ui, ui).real)
                vals.append(np.outer(vi, ui.conj()) / (nu2 * scale) if nu2 > 0 else
                            np.zeros((b.rows, b.cols), complex))
        return _Candidate(vals, u, "local")


# --------------------------------------------------------------------------------------------
# Driver and result
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MuResult:
    """Result of :func:`mussv` (arrays over the frequency axis, length ``n_omega``).

    Attributes
    ----------
    omega : ndarray
        Frequencies in rad/s (``nan`` where ``M`` was given as matrices without ``omega``).
    upper : ndarray
        Certified upper bounds: ``mu <= upper`` holds by the scalings (:func:`verify_upper`).
    lower : ndarray
        Lower bounds: ``lower = 1 / sigma_max(Delta)`` with ``I - M Delta`` singular for the
        structured ``deltas[k]`` (0 where no destabilising perturbation was found).
    certificate : ndarray of str
        Which certificate holds for ``upper``: ``'DG'`` (the optimised D-G scalings), ``'D'``
        (their D alone, G = 0), ``'sigma_max'`` (D = I, G = 0) or ``'zero'`` (``M = 0``).
    lower_method : ndarray of str
        Where the lower bound's perturbation came from: ``'power'`` (power iteration),
        ``'eig'`` (a real eigenvalue of ``M``), ``'warm'`` (the previous frequency's worst case,
        re-scaled), ``'local'`` (local search) or ``'none'``.
    residual : ndarray
        ``||(I - M Delta) x|| / (||M|| ||Delta|| ||x||)`` for the perturbation's null vector
        ``x`` (``nan`` without a perturbation).
    deltas : tuple of ndarray or None
        Per frequency, the worst-case ``Delta`` (shape ``(n_in, n_out)``, the block structure
        exactly, real blocks real), with ``sigma_max(Delta) = 1 / lower``.
    D_out, D_in, G : ndarray
        Scalings behind ``upper`` (shapes ``(n_omega, n_out, n_out)``, ``(n_omega, n_in, n_in)``,
        ``(n_omega, n_in, n_out)``): ``upper^2 D_in - M^H D_out M - j (G M - M^H G^H) > 0``.
    structure : BlockStructure
        The block structure.
    """

    omega: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    certificate: np.ndarray
    lower_method: np.ndarray
    residual: np.ndarray
    deltas: tuple
    D_out: np.ndarray
    D_in: np.ndarray
    G: np.ndarray
    structure: BlockStructure

    @property
    def peak_index(self) -> int:
        """Index of the largest lower bound (ties: the largest upper bound among them)."""
        if np.all(self.lower <= 0):
            return int(np.argmax(self.upper))
        return int(np.lexsort((self.upper, self.lower))[-1])

    @property
    def delta(self) -> np.ndarray | None:
        """The perturbation behind the peak lower bound (``sigma_max = 1 / max(lower)``)."""
        return self.deltas[self.peak_index]

    @property
    def delta_blocks(self) -> list | None:
        """``delta`` per block: real number, complex number or matrix (full blocks)."""
        d = self.delta
        return None if d is None else self.structure.values_of(d)

    @property
    def upper_peak(self) -> float:
        return float(np.max(self.upper))

    @property
    def lower_peak(self) -> float:
        return float(np.max(self.lower))

    def to_pandas(self):
        """DataFrame indexed by ``omega`` [rad/s]: ``upper``, ``lower``, ``certificate``,
        ``lower_method``, ``residual``."""
        import pandas as pd
        return pd.DataFrame({"upper": self.upper, "lower": self.lower, "certificate": self.certificate,
                             "lower_method": self.lower_method, "residual": self.residual},
                            index=pd.Index(self.omega, name="omega"))


def _frequency_stack(M, omega) -> tuple[np.ndarray, np.ndarray]:
    """``(n_omega, n_out, n_in)`` complex stack and the frequencies (nan if not given)."""
    import control
    from ._freq import freq_resp_matrices, ss_matrices
    if isinstance(M, control.StateSpace):
        if omega is None:
            raise ValueError("mussv: omega (rad/s) is required when M is a control.StateSpace")
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        if w.ndim != 1 or not np.all(np.isfinite(w) | (w == np.inf)) or np.any(w < 0):
            raise ValueError("mussv: omega must be a 1-D array of frequencies >= 0 (rad/s)")
        if M.isdtime(strict=True):
            raise ValueError("mussv: M must be a continuous-time system")
        return freq_resp_matrices(*ss_matrices(M), w), w
    if isinstance(M, control.FrequencyResponseData):
        if omega is not None:
            raise ValueError("mussv: omega must not be given with a FrequencyResponseData (it has its own)")
        data = M.frdata if hasattr(M, "frdata") else M.fresp
        H = np.moveaxis(np.asarray(data, dtype=complex), -1, 0)
        return H, np.asarray(M.omega, dtype=float)
    try:
        H = np.asarray(M, dtype=complex)
    except (TypeError, ValueError):
        raise ValueError(f"mussv: M must be a matrix, a (n_omega, n, n) array or a control.StateSpace, "
                         f"got {type(M).__name__}") from None
    if H.ndim == 2:
        H = H[None]
    if H.ndim != 3:
        raise ValueError(f"mussv: M must be 2-D (n, n) or 3-D (n_omega, n, n), got {H.ndim}-D")
    if omega is None:
        w = np.full(H.shape[0], np.nan)
    else:
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        if w.shape != (H.shape[0],):
            raise ValueError(f"mussv: omega has {w.size} entries, M has {H.shape[0]} frequencies")
    return H, w


def _certify(us: _UpperSolver, M: np.ndarray, lam: float, sc: _Scalings, nM: float):
    """Certified ``(beta, D_out, D_in, G, kind)`` for the optimised scalings, else fallbacks."""
    S = us.S
    D_out, D_in, G = sc.matrices()
    s = np.abs(D_in).max()
    D_out, D_in, G = D_out / s, D_in / s, G / s
    if np.isfinite(lam):
        if lam <= 0:
            if verify_upper(M, 0.0, D_out, D_in, G, S):
                return 0.0, D_out, D_in, G, "DG"
            lam = 0.0
        # inflate beta^2 until the margin of X beats the rounding bound (1e-12 relative first;
        # an ill-conditioned D needs more)
        infl = 1e-12
        while infl < 1e-2:
            beta = np.sqrt(lam * (1 + infl)) if lam > 0 else np.sqrt(infl) * nM
            if verify_upper(M, beta, D_out, D_in, G, S):
                return beta, D_out, D_in, G, "DG"
            infl *= 10
        # D alone
        Ti = sla.solve_triangular(sc.T_in, us.I_in, lower=False)
        bd = float(np.linalg.norm(sc.T_out @ M @ Ti, 2))
        Gz = np.zeros_like(G)
        for f in (1e-12, 1e-9, 1e-6, 1e-3):
            if verify_upper(M, bd * (1 + f), D_out, D_in, Gz, S):
                return bd * (1 + f), D_out, D_in, Gz, "D"
    I_out, I_in = np.eye(S.n_out, dtype=complex), np.eye(S.n_in, dtype=complex)
    Gz = np.zeros((S.n_in, S.n_out), complex)
    for f in (1e-12, 1e-9, 1e-6, 1e-3):
        if verify_upper(M, nM * (1 + f), I_out, I_in, Gz, S):
            return nM * (1 + f), I_out, I_in, Gz, "sigma_max"
    raise RuntimeError("mussv: even sigma_max(M) could not be certified (M has non-finite entries?)")


#: with ``segments=None``, :func:`mussv` splits a grid of at least twice this many frequencies
#: into two warm chains (see ``segments``)
SEGMENT_MIN_FREQS = 20


@dataclass
class _Segment:
    """The per-frequency results of a sweep over consecutive frequencies (arrays indexed from
    the segment's first frequency, ``states`` by the global frequency index); :meth:`join` puts
    segments end to end, and the second pass of :func:`mussv` keeps working on the joined one."""

    upper: np.ndarray
    low: np.ndarray
    cert: np.ndarray
    lmeth: np.ndarray
    resid: np.ndarray
    deltas: list
    D_out: np.ndarray
    D_in: np.ndarray
    G: np.ndarray
    solved: np.ndarray          # the upper-bound optimisation ran there (M != 0)
    states: dict                # frequency index -> optimiser state, the ``keep`` largest bounds
    frames: list
    best_c: list
    osb: list
    starts: list

    @classmethod
    def empty(cls, S: BlockStructure, nw: int) -> "_Segment":
        return cls(np.zeros(nw), np.zeros(nw), np.empty(nw, dtype=object),
                   np.empty(nw, dtype=object), np.full(nw, np.nan), [None] * nw,
                   np.zeros((nw, S.n_out, S.n_out), complex), np.zeros((nw, S.n_in, S.n_in), complex),
                   np.zeros((nw, S.n_in, S.n_out), complex), np.zeros(nw, bool), {},
                   [None] * nw, [None] * nw, [None] * nw, [[] for _ in range(nw)])

    @classmethod
    def join(cls, parts: list) -> "_Segment":
        if len(parts) == 1:
            return parts[0]
        cat = lambda name: np.concatenate([getattr(p, name) for p in parts])
        lst = lambda name: [x for p in parts for x in getattr(p, name)]
        states = {}
        for p in parts:
            states.update(p.states)
        return cls(cat("upper"), cat("low"), cat("cert"), cat("lmeth"), cat("resid"), lst("deltas"),
                   cat("D_out"), cat("D_in"), cat("G"), cat("solved"), states, lst("frames"),
                   lst("best_c"), lst("osb"), lst("starts"))

    def keep_lower(self, k: int, c: "_Candidate | None") -> None:
        """Keep ``c`` at (local) index ``k`` if it is the smallest destabilising perturbation yet."""
        if c is not None and (self.best_c[k] is None or c.norm < self.best_c[k].norm):
            self.best_c[k] = c
            self.low[k] = 1.0 / c.norm
            self.deltas[k], self.resid[k], self.lmeth[k] = c.Delta, c.residual, c.method

    def keep_upper(self, us: _UpperSolver, k: int, M: np.ndarray, lam, sc, v, nM, dg_only: bool = False) -> bool:
        """Certify a refined upper bound at (local) ``k`` and keep it if it is smaller (and, with
        ``dg_only``, if its D-G certificate holds, not a fallback's)."""
        cand = _certify(us, M, lam, sc, nM)
        if cand[0] >= self.upper[k] or (dg_only and cand[4] != "DG"):
            return False
        self.upper[k], self.D_out[k], self.D_in[k], self.G[k], self.cert[k] = cand
        self.frames[k] = _Frame.of(us, M, self.osb[k], v)
        return True


def _sweep_segment(S: BlockStructure, H: np.ndarray, lo: int, *, tol: float, max_eval: int, lower: bool,
                   search: str, repair: bool, keep: int, tick=None) -> _Segment:
    """The first pass of :func:`mussv` over the stack ``H`` (global frequency indices
    ``lo, lo + 1, ...``): one warm chain from a cold start at ``H[0]`` with the lower bounds of
    that pass, then (``repair``) the backward pass. Keeps the optimiser states of the ``keep``
    largest upper bounds (those the second pass can refine)."""
    us = _UpperSolver(S)
    ls = _LowerSolver(S)
    nw = H.shape[0]
    seg = _Segment.empty(S, nw)
    upper, cert, lmeth, frames, best_c, osb, starts = seg.upper, seg.cert, seg.lmeth, seg.frames, seg.best_c, seg.osb, seg.starts
    states: list = [None] * nw
    warm = None
    prev = None
    for k in range(nw):
        Mk = H[k]
        nM = float(np.linalg.norm(Mk, 2)) if Mk.size else 0.0
        lmeth[k] = "none"
        if nM == 0.0:
            upper[k], cert[k] = 0.0, "zero"
            seg.D_out[k], seg.D_in[k] = np.eye(S.n_out), np.eye(S.n_in)
            if tick is not None:
                tick()
            continue
        osb[k] = us.osborne(Mk)
        # the best run whose scalings pass the certificate check (a warm state carried along
        # the grid can drift to cond(D) ~ 1e18, beyond what the check can certify: seen on the
        # VEGA loop; the chain then goes on from the other run's state); if none passes, the
        # smallest fallback bound
        chosen = None
        for i, (lam, sc, v, st) in enumerate(us.solve(Mk, warm, tol, max_eval, cold=osb[k], alternatives=True)):
            c = _certify(us, Mk, lam, sc, nM)
            if chosen is None or (c[4] == "DG" and chosen[0][4] != "DG") or (
                    chosen[0][4] != "DG" and c[0] < chosen[0][0]):
                chosen = (c, v, st)
            if c[4] == "DG":
                if i > 0:
                    # the better run failed the check: the other one (the cold probe, perhaps
                    # abandoned early) goes on with a full budget
                    lam, sc, v, st = us.resume(Mk, st, tol, max_eval)
                    c2 = _certify(us, Mk, lam, sc, nM)
                    if c2[4] == "DG" and c2[0] < c[0]:
                        chosen = (c2, v, st)
                break
        (upper[k], seg.D_out[k], seg.D_in[k], seg.G[k], cert[k]), v, warm = chosen
        states[k], frames[k] = warm, _Frame.of(us, Mk, osb[k], v)
        seg.solved[k] = True
        if lower:
            fr = frames[k]
            c, starts[k] = _lower_bound(ls, fr.M, fr.nM, fr.v, fr.v_alt, prev, upper[k], search == "everywhere")
            seg.keep_lower(k, fr.back(ls, Mk, nM, c))
            prev = best_c[k] if best_c[k] is not None else prev
        if tick is not None:
            tick()
    if repair:
        # the backward pass: each frequency tried from its upper neighbour's state (the sweep's
        # warm chain can stall where the optimal scalings change fast along the grid, and
        # recover further on: a walk back from there follows the better branch)
        for k in range(nw - 2, -1, -1):
            if states[k + 1] is None or states[k] is None or upper[k] <= 0:
                continue
            r = us.from_neighbour(H[k], states[k + 1], tol, max_eval, upper[k] ** 2)
            if r is not None and seg.keep_upper(us, k, H[k], r[0], r[1], r[2], float(np.linalg.norm(H[k], 2)),
                                                dg_only=True):
                states[k] = r[3]
    seg.states = {lo + int(k): states[k] for k in np.argsort(-upper, kind="stable")[:keep] if states[k] is not None}
    return seg


def _segment_task(args) -> _Segment:
    """:func:`_sweep_segment` in a worker process (single-threaded BLAS)."""
    from threadpoolctl import threadpool_limits

    S, H, lo, opts = args
    with threadpool_limits(1, "blas"):
        return _sweep_segment(S, H, lo, **opts)


def mussv(M, blk, omega: np.ndarray | None = None, *, tol: float = 3e-3, max_eval: int = 200,
          lower: bool = True, local_search: bool | str = "peak", refine: int = 3, random_starts: int = 3,
          seed: int = 0, progress: bool | None = None, repair: bool = True,
          segments: int | None = None, workers: int = 1) -> MuResult:
    """Structured singular value bounds with repeated real scalars (MATLAB ``mussv``).

    Parameters
    ----------
    M : array_like, control.StateSpace or control.FrequencyResponseData
        ``(n_out, n_in)`` matrix, ``(n_omega, n_out, n_in)`` stack (complex), a state-space
        system evaluated at ``omega`` (continuous time, ``s = j omega``), or frequency-response
        data. ``n_out = sum`` of the block column sizes, ``n_in = sum`` of the row sizes.
    blk : array_like or BlockStructure
        MATLAB rows: ``[-r, 0]`` repeated real scalar ``delta I_r``, ``[r, 0]`` repeated
        complex scalar, ``[r, c]`` full complex ``r x c`` block.
    omega : array_like, optional
        Frequencies in rad/s (required for a ``StateSpace``; labels for a stack).
    tol : float
        Target relative accuracy of the upper-bound optimisation (the soft-max temperature and
        the stopping test); the returned bound is certified whatever the accuracy reached.
    max_eval : int
        Evaluations of the D-G objective per frequency (each one Hermitian eigenproblem).
    lower : bool
        Compute lower bounds (power iteration and real eigenvalues).
    local_search : {'peak', 'everywhere', 'off'} or bool
        Where the lower bound is refined by IPOPT (CasADi) local searches. ``'peak'`` (default):
        after the sweep, at the frequencies in decreasing order of the upper bound, as long as
        the upper bound exceeds the largest lower bound found so far (only there can a search
        raise the peak lower bound, the number robust stability reads); elsewhere the lower
        bound is the power iteration's or a real eigenvalue's. ``'everywhere'`` (or ``True``):
        at every frequency in the sweep where the gap is open (tighter off-peak lower bounds,
        several times slower on large structures). ``'off'`` (or ``False``): none.
    refine : int
        After the sweep, up to ``refine`` frequencies of the largest upper bounds get a second
        pass: the upper-bound optimisation continues (``2 max_eval`` more evaluations at
        ``tol / 3``) and also restarts cold with the same budget (abandoned when clearly losing,
        and then run in full if the gap to the peak lower bound is still open; the smaller
        certified bound is kept), and where the gap is open the lower bound gets local searches from the
        neighbouring frequencies' worst cases and from ``random_starts`` random members of ``Q``.
        With ``local_search='peak'`` (and ``lower``) the pass follows the peak: the frequency of the largest
        upper bound is refined until that is one already refined or it meets the peak lower
        bound to ``tol / 3``, and the random starts go where the upper bound exceeds the peak
        lower bound by more than ``tol``; otherwise the ``refine`` largest upper bounds of the
        sweep.
    random_starts : int
        Random starts of that second search, drawn from ``numpy.random.default_rng([seed, k])``
        at frequency index ``k`` (reproducible).
    seed : int
        Seed of those starts.
    progress : bool, optional
        tqdm progress bar over frequencies (default: on for 20 or more frequencies on a
        terminal).
    repair : bool
        After the sweep, a backward pass: each frequency's upper-bound optimisation is run again
        from its upper neighbour's final state, given up after 10 evaluations unless it already
        beats the bound in hand; a smaller bound is kept if its D-G certificate holds. The
        sweep's warm chain can stall where the optimal scalings change fast along the grid and
        recover further on; walking back from there follows the better branch (VEGA loop at
        60 s, two segments, ``bench_mu.py --sweep-check``, the largest excess over a cold
        single-frequency run: 49.5 -> 8.2 %, frequencies more than 1 % above it 23 -> 21 of 104;
        with one chain, on earlier days, 49.5 -> 8.2 % and 29 -> 26, 66 -> 11.5 % and 28 -> 16;
        for ~20 % more evaluations and 10-25 % more time). ``False`` for the plain forward sweep. Off the peak
        a tighter upper bound can leave a frequency without a local search
        (``local_search='peak'`` searches only where the upper bound exceeds the peak lower
        bound found so far), so its lower bound may be lower than without the pass; the peak
        lower bound is not affected.
    segments : int, optional
        The first pass (the warm-started sweep and the backward pass) runs as this many
        independent chains over consecutive, equal parts of the grid, each from a cold start at
        its first frequency. Default: 2 for grids of 40 frequencies or more, 1 below. The result
        depends on ``segments``, never on ``workers``.
    workers : int
        Processes running the segments (``1``: in this process; more than ``segments`` are not
        used). The second pass (refinement, local searches) runs in this process. On the VEGA
        loop at 60 s (104 frequencies, 2 segments) 2 workers on the 2-core machine are 1.56x
        and 1.64x as fast as 1 (with and without the backward pass; the two halves take 5-6 s
        each, the second pass and the pool ~1 s: ``results/benchmarks/bench_mu.log``).

    Returns
    -------
    MuResult
        ``upper``, ``lower``, the worst-case perturbations and the scalings per frequency.

    Raises
    ------
    ValueError
        A malformed block structure, a non-finite ``M``, or sizes that do not match.

    Notes
    -----
    Frequencies are processed in the given order and each warm-starts the next within a
    segment (the first frequency of each segment starts cold, and the backward pass does not
    cross from one segment into the previous one), so a sorted grid is fastest. The lower bound is a local optimum; the upper bound is the D-G bound,
    which is exact for one complex full block, one repeated complex scalar, rank-one ``M``
    and some other cases, and conservative in general.

    Off the peak the sweep's upper bounds are certified but not always converged: where the
    optimal scalings change fast along the grid, the warm-started optimisation can stall above
    the D-G optimum that a fresh start at that frequency reaches with the second pass's budget;
    the backward pass (``repair``) recovers much of it (VEGA loop at 60 s, measured with
    ``benchmarks/bench_mu.py --sweep-check``: without it up to 50-66 % above, 23-29 of 104
    frequencies by more than 1 %; see ``repair`` for the figures with it). The peak, which
    robust stability reads, gets the second pass (there the two agree). ``mussv`` at each
    frequency alone (about 4x the time) is a second opinion, not the optimum either: it moves
    with rounding-level changes too, and the sweep is below it at some frequencies (by up to
    10 % on the VEGA loop).
    """
    from threadpoolctl import threadpool_limits

    S = BlockStructure.from_blk(blk)
    H, w = _frequency_stack(M, omega)
    # C-contiguous: a segment is then the same memory layout in this process and in a worker
    # (a pickled view arrives contiguous, and the products would round differently)
    H = np.ascontiguousarray(H)
    if H.shape[0] == 0:
        raise ValueError("mussv: M has no frequencies (an empty (0, n_out, n_in) stack)")
    if H.shape[1:] != (S.n_out, S.n_in):
        n_out, n_in = H.shape[1:]
        raise ValueError(f"mussv: M is {n_out}x{n_in} but blk needs {S.n_out}x{S.n_in} "
                         "(rows = sum of block column sizes, columns = sum of block row sizes)")
    bad = ~np.isfinite(H)
    if bad.any():
        k = int(np.argwhere(bad.any(axis=(1, 2)))[0, 0])
        raise ValueError(f"mussv: M has {int(bad.sum())} non-finite entries (NaN or inf), "
                         f"first at frequency index {k}")
    if not (np.isfinite(tol) and 0 < tol < 1):
        raise ValueError(f"mussv: tol must be in (0, 1), got {tol}")
    if int(max_eval) < 1:
        raise ValueError(f"mussv: max_eval must be >= 1, got {max_eval}")
    modes = {True: "everywhere", False: "off", "peak": "peak", "everywhere": "everywhere", "off": "off"}
    if not isinstance(local_search, (bool, str)) or local_search not in modes:
        raise ValueError(f"mussv: local_search must be 'peak', 'everywhere', 'off' or a bool, got {local_search!r}")
    search = modes[local_search] if lower else "off"
    nw = H.shape[0]
    n_seg = (2 if nw >= SEGMENT_MIN_FREQS * 2 else 1) if segments is None else int(segments)
    if n_seg < 1:
        raise ValueError(f"mussv: segments must be >= 1, got {segments}")
    if int(workers) < 1:
        raise ValueError(f"mussv: workers must be >= 1, got {workers}")
    n_seg = min(n_seg, nw)
    edges = np.linspace(0, nw, n_seg + 1).round().astype(int)
    from tqdm.auto import tqdm
    # default: a bar for 20 or more frequencies, on a terminal only (tqdm's disable=None)
    bar = tqdm(total=nw, desc="mussv", unit="freq",
               disable=(True if nw < 20 else None) if progress is None else not progress)
    opts = dict(tol=tol, max_eval=int(max_eval), lower=lower, search=search, repair=repair,
                keep=max(int(refine), 0))
    tasks = [(S, H[a:b], a, opts) for a, b in zip(edges[:-1], edges[1:])]
    if int(workers) == 1 or n_seg == 1:
        with threadpool_limits(1, "blas"):
            parts = [_sweep_segment(S, Hs, a, tick=bar.update, **o) for S, Hs, a, o in tasks]
    else:
        from ._parallel import process_pool

        with process_pool(min(int(workers), n_seg)) as ex:
            parts = []
            for p in ex.map(_segment_task, tasks):
                parts.append(p)
                bar.update(p.upper.size)
    seg = _Segment.join(parts)
    us = _UpperSolver(S)
    ls = _LowerSolver(S)
    upper, low, cert, lmeth, resid, deltas = seg.upper, seg.low, seg.cert, seg.lmeth, seg.resid, seg.deltas
    D_out, D_in, G = seg.D_out, seg.D_in, seg.G
    states, solved, frames, best_c, osb, starts = seg.states, seg.solved, seg.frames, seg.best_c, seg.osb, seg.starts

    keep = seg.keep_lower

    def keep_upper(k, lam, sc, v, nM) -> bool:
        return seg.keep_upper(us, k, H[k], lam, sc, v, nM)

    with threadpool_limits(1, "blas"):
        # second pass where it matters: at the frequencies of the largest upper bounds the
        # upper-bound optimisation goes on (2 max_eval more, tol / 3) and the lower bound gets
        # random starts and the neighbours' worst cases

        def refine_upper(k):
            nM = float(np.linalg.norm(H[k], 2))
            lam, sc, v, states[k] = us.resume(H[k], states[k], tol / 3, 2 * int(max_eval))
            keep_upper(k, lam, sc, v, nM)
            # and a cold start there: a warm state carried along the sweep can stall above the
            # cold optimum (VEGA loop at 60 s, its peak at 70 rad/s: 0.4775 warm, 0.4677 cold);
            # both bounds are certified, the smaller is kept. The cold start is abandoned when
            # clearly losing (:func:`_abandon_rule`), and then run again with its full budget if the
            # upper bound here still stands above the peak lower bound (an abandoned cold start
            # kept the VEGA loop's 50 s peak at 0.5364, 56.8 rad/s, where the full run certifies
            # 0.4897)
            for beat in (upper[k] ** 2, None):
                lam, sc, v, st = us.solve(H[k], None, tol / 3, 2 * int(max_eval), cold=osb[k], beat=beat)
                if keep_upper(k, lam, sc, v, nM):
                    states[k] = st
                if upper[k] <= low.max() * (1 + tol / 3):
                    break

        def peak_searches():
            # local searches where they can raise the peak lower bound: in decreasing order of
            # the upper bound while it exceeds the largest lower bound so far by more than the
            # requested accuracy (upper[k] bounds whatever a search at k can find)
            for k in np.argsort(-upper, kind="stable"):
                if upper[k] <= low.max() * (1 + tol):
                    break
                if not solved[k]:
                    continue
                nM = float(np.linalg.norm(H[k], 2))
                fr = frames[k]             # (the balancing, hence fr.M, is that of the sweep)
                cand = list(starts[k])
                if best_c[k] is not None and best_c[k].method == "warm":
                    cand.append(fr.into(best_c[k]))
                cand += _seed_starts(ls, fr.M, [best_c[j] for j in (k - 1, k + 1)
                                                if 0 <= j < nw and best_c[j] is not None])
                keep(k, fr.back(ls, H[k], nM, _local_from(ls, fr.M, fr.nM, cand, fr.into(best_c[k]), upper[k],
                                                          enough=upper[k] / (1 + tol))))

        if search == "peak":
            peak_searches()
            # the upper bound's peak: refine the frequency of the largest upper bound until that
            # is one already refined, or it meets the peak lower bound to tol / 3 (refining
            # elsewhere cannot change max(upper))
            done: set = set()
            for _ in range(max(int(refine), 0)):
                k = int(np.argmax(upper))
                if k in done or upper[k] <= 0 or upper[k] <= low.max() * (1 + tol / 3):
                    break
                done.add(k)
                if k in states:
                    refine_upper(k)
            order = [k for k in np.argsort(-upper, kind="stable")[: max(int(refine), 0)]
                     if upper[k] > low.max() * (1 + tol)]
        else:
            order = [k for k in np.argsort(-upper, kind="stable") if upper[k] > 0][: max(int(refine), 0)]
            for k in order:
                if k in states:
                    refine_upper(k)
        if search != "off" and refine > 0:
            for k in order:
                if low[k] >= upper[k] * (1 - 1e-6) or not solved[k]:
                    continue
                nM = float(np.linalg.norm(H[k], 2))
                seeds = [best_c[j] for j in (k - 1, k + 1) if 0 <= j < nw and best_c[j] is not None]
                fr = frames[k]
                keep(k, fr.back(ls, H[k], nM, _refine_lower(
                    ls, fr.M, fr.nM, fr.into(best_c[k]), [fr.to(c) for c in seeds], upper[k],
                    int(random_starts), np.random.default_rng([seed, k]))))
    bar.close()
    if np.any(cert != "DG") and np.any(cert[cert != "zero"] != "DG"):
        n_fb = int(np.sum((cert != "DG") & (cert != "zero")))
        warnings.warn(f"mussv: at {n_fb} of {nw} frequencies the D-G certificate failed the numerical "
                      "check; the fallback bound is returned there (see MuResult.certificate)",
                      RuntimeWarning, stacklevel=2)
    return MuResult(w, upper, low, cert.astype(str), lmeth.astype(str), resid, tuple(deltas),
                    D_out, D_in, G, S)


@dataclass
class _Frame:
    """``M`` seen through the channel balancing of :meth:`_UpperSolver.osborne`:
    ``Mt = T_out M T_in^-1`` (``T`` diagonal).

    ``T`` commutes with ``Delta`` (``T_i`` times ``delta I``, ``t_i I`` times a full block), so
    ``I - Mt Delta = T_out (I - M Delta) T_out^-1``: the same ``Delta`` is a worst case of both,
    and a null vector ``xt`` of ``I - Mt Delta`` gives ``x = T_out^-1 xt`` for ``M``. The
    lower-bound searches run on the balanced ``Mt``: the power iteration and IPOPT are not
    invariant under channel scaling (on the VEGA loop with its channels rescaled by
    2^-14..2^14 they lost every lower bound without it). The optimal D-G scalings are not used:
    they are nearly singular (cond ~1e6) and made the searches worse (the peak lower bound
    fell from 0.6325 to 0.045)."""

    M: np.ndarray
    nM: float
    v: np.ndarray
    v_alt: np.ndarray
    Ti_out: np.ndarray

    @classmethod
    def of(cls, us: "_UpperSolver", M: np.ndarray, sc: _Scalings, v: np.ndarray) -> "_Frame":
        Ti_in = sla.solve_triangular(sc.T_in, us.I_in, lower=False)
        Ti_out = Ti_in if us.square else sla.solve_triangular(sc.T_out, us.I_out, lower=False)
        Mt = sc.T_out @ M @ Ti_in
        vt = sc.T_in @ v
        vt = vt / np.linalg.norm(vt)
        va = Mt.conj().T @ (Mt @ vt)
        nva = np.linalg.norm(va)
        return cls(Mt, float(np.linalg.norm(Mt, 2)), vt, va / nva if nva > 0 else vt, Ti_out)

    def to(self, c: _Candidate | None) -> _Candidate | None:
        """A candidate of ``M`` as one of ``Mt`` (same ``Delta``; the null vector is not used)."""
        return None if c is None else _Candidate(c.values, c.x, c.method, c.norm, c.residual, c.Delta)

    def into(self, c: _Candidate | None) -> _Candidate | None:
        """A verified candidate of ``M`` as one of ``Mt``, its null vector mapped too
        (``xt = T_out x``)."""
        if c is None:
            return None
        xt = np.linalg.solve(self.Ti_out, np.asarray(c.x, complex))
        return _Candidate(c.values, xt, c.method, c.norm, c.residual, c.Delta)

    def back(self, ls: "_LowerSolver", M: np.ndarray, nM: float, c: _Candidate | None) -> _Candidate | None:
        """The candidate for the original ``M``, verified there (``None`` if it fails)."""
        if c is None:
            return None
        out = _Candidate(c.values, self.Ti_out @ np.asarray(c.x, complex), c.method)
        if ls.verify(M, out, nM):
            return out
        # T^-1 amplifies the null vector's error by up to cond(T): two inverse-iteration steps on
        # I - M Delta itself give the null vector of the original M (the same Delta: singular
        # for M iff for Mt, the two matrices being similar)
        A = np.eye(M.shape[0]) - M @ out.Delta
        x = out.x
        try:
            lu = sla.lu_factor(A, check_finite=False)
            for _ in range(2):
                x = sla.lu_solve(lu, x / np.linalg.norm(x), check_finite=False)
        except (ValueError, np.linalg.LinAlgError):
            return None
        if not np.all(np.isfinite(x)):
            return None
        out.x = x
        return out if ls.verify(M, out, nM) else None


def _exact_real(lam: np.ndarray) -> np.ndarray:
    """The eigenvalues of ``M Q`` that :meth:`_LowerSolver.from_Q` takes as real: imaginary part
    within 1e-10 of the modulus, modulus above 1e-14 of the largest."""
    mag = np.abs(lam)
    return (np.abs(lam.imag) <= 1e-10 * mag) & (mag > 1e-14 * mag.max(initial=0.0))


def _lower_bound(ls: _LowerSolver, M, nM, v, v_alt, prev, upper, local_search: bool
                 ) -> tuple[_Candidate | None, list]:
    """Best verified perturbation at one frequency (first pass), for ``M`` in the frame of the
    upper bound's scalings (:class:`_Frame`), and the local-search starts it chose (for a later
    search: ``local_search='peak'``): ``(best or None, starts)``.

    Exact candidates: the power iteration from the upper bound's eigenvector ``v`` (with
    ``w = v`` and ``w = v_alt``), the real eigenvalues of ``M`` and the previous frequency's
    worst case re-scaled. The local search then starts from the largest eigenvalue of ``M Q``
    (power iteration or previous worst case, whatever its phase) and from the previous worst case."""
    exact, starts = [], []
    for w0 in (v, v_alt):
        e, s = ls.from_Q(M, ls.power(M, v, w0), "power")
        if e is not None:
            exact.append(e)
        if s is not None:
            starts.append(s)
    e = ls.real_eigenvalues(M)
    if e is not None:
        exact.append(e)
    if prev is not None:
        e, s = ls.from_Q(M, [val / prev.norm for val in prev.values], "warm")
        if e is not None:
            exact.append(e)
        if s is not None:
            starts.append(s)
    verified = [c for c in exact if ls.verify(M, c, nM)]
    best = min(verified, key=lambda c: c.norm) if verified else None
    cand = sorted(starts, key=lambda c: _cand_size(ls, c))[:1]
    if not local_search or (best is not None and 1.0 / best.norm >= upper * (1 - 1e-6)):
        return best, cand
    # local searches in this pass: from the largest eigenvalue of M Q (power iteration or the
    # previous frequency's worst case, whatever its phase) and from the previous frequency's
    # exact worst case if that is the best so far. (Starting from the exact candidates alone lost
    # the lower bound on the VEGA loop: there the real eigenvalue of M, mu >= 0.045, is a local
    # optimum, while the power iteration's start led to 0.20-0.63, within 1-25 % of the upper.)
    first = list(cand)
    if best is not None and best.method == "warm":
        cand.append(best)
    return _local_from(ls, M, nM, cand, best, upper), first


def _refine_lower(ls: _LowerSolver, M, nM, best, seeds, upper, n_random: int,
                  rng: np.random.Generator) -> _Candidate | None:
    """Second pass: local searches from the neighbouring frequencies' worst cases (re-scaled
    to this frequency) and from ``n_random`` random members of ``Q``."""
    cand = _seed_starts(ls, M, seeds)
    for _ in range(n_random):
        s = ls.from_Q(M, ls.random_Q(rng), "local")[1]
        if s is not None:
            cand.append(s)
    return _local_from(ls, M, nM, cand, best, upper)


def _seed_starts(ls: _LowerSolver, M, seeds) -> list:
    """Local-search starts at ``M`` from other frequencies' worst cases ``seeds`` (their values
    re-scaled to unit size), in order; seeds that give no start are skipped."""
    out = []
    for c in seeds:
        s = ls.from_Q(M, [val / c.norm for val in c.values], "local")[1]
        if s is not None:
            out.append(s)
    return out


def _local_from(ls, M, nM, cand, best, upper, enough: float | None = None):
    """Local searches from ``cand`` in turn until a lower bound reaches ``enough`` (default: the
    upper bound to 1e-6)."""
    enough = upper * (1 - 1e-6) if enough is None else enough
    for c0 in cand:
        if best is not None and 1.0 / best.norm >= enough:
            break
        r = ls.local(M, c0)
        if r is not None and ls.verify(M, r, nM) and (best is None or r.norm < best.norm):
            best = r
    return best


def _cand_size(ls: _LowerSolver, c: _Candidate) -> float:
    return ls.S.delta_norm(ls.S.assemble(c.values))
