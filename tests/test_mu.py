"""Tests of :mod:`synthesis.mu` (``mussv``).

Oracles, strongest first: cases with a closed-form mu (one full complex block = sigma_max; one
repeated complex scalar = spectral radius; one repeated real scalar = largest real eigenvalue;
rank-one ``M`` with scalar blocks, Young 1994 / Chen, Fan & Nett 1994; diagonal ``M``), the
bounds ``rho_R(M) <= mu <= sigma_max(M)``, invariances of mu, agreement with SLICOT AB13MD
(the same D-G bound for non-repeated real scalars and full blocks, by another method), and a
property test on 240 seeded random mixed structures where every upper bound's certificate and
every lower bound's perturbation is re-checked here with independent code.
"""

import control
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from synthesis import BlockStructure, mussv, verify_lower, verify_upper
from synthesis.mu._upper import _UpperSolver


def _cm(rng, *shape):
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


def _random_structure(rng, max_blocks=4, max_size=3):
    blk = []
    for _ in range(int(rng.integers(1, max_blocks + 1))):
        k = rng.integers(3)
        r = int(rng.integers(1, max_size + 1))
        blk.append([-r, 0] if k == 0 else [r, 0] if k == 1 else [r, int(rng.integers(1, 3))])
    return blk


def _check_upper_independently(M, S, beta, D_out, D_in, G):
    """The D-G inequality from scratch: D block-diagonal Hermitian positive definite, d I on
    full blocks, G Hermitian and zero outside the real blocks, X = beta^2 D_in - M^H D_out M
    - j (G M - M^H G^H) positive semidefinite (eigvalsh: rounding ~1e-15 relative to ||X||)."""
    for b in S.blocks:
        Di = D_in[b.in_slice, b.in_slice]
        assert np.allclose(Di, Di.conj().T, atol=1e-13 * np.abs(Di).max())
        assert np.linalg.eigvalsh(Di)[0] > 0
        if b.kind == "full":
            assert np.allclose(Di, Di[0, 0] * np.eye(b.rows), atol=1e-13 * abs(Di[0, 0]))
            assert np.allclose(D_out[b.out_slice, b.out_slice], Di[0, 0] * np.eye(b.cols), atol=1e-13 * abs(Di[0, 0]))
        else:
            assert np.allclose(D_out[b.out_slice, b.out_slice], Di, atol=1e-13 * np.abs(Di).max())
        Gi = G[b.in_slice, b.out_slice]
        if b.kind == "real":
            assert np.allclose(Gi, Gi.conj().T, atol=1e-12 * max(np.abs(Gi).max(), 1.0))
        else:
            assert np.abs(Gi).max(initial=0.0) == 0.0
    mask = np.zeros(D_in.shape, bool)
    for b in S.blocks:
        mask[b.in_slice, b.in_slice] = True
    assert np.abs(D_in[~mask]).max(initial=0.0) == 0.0
    GM = G @ M
    X = beta**2 * D_in - M.conj().T @ D_out @ M - 1j * (GM - GM.conj().T)
    X = 0.5 * (X + X.conj().T)
    assert np.linalg.eigvalsh(X)[0] >= -1e-13 * np.linalg.norm(X, 2)


def _check_lower_independently(M, S, lower, Delta):
    """Delta has the structure, sigma_max(Delta) = 1/lower, and I - M Delta is singular: its
    smallest singular value (SVD, independent of the null vector mussv used) is below 1e-8
    relative to ||M|| ||Delta|| (the verified residual is 1e-9 along the null vector)."""
    S.check_member(Delta)
    assert np.linalg.norm(Delta, 2) == pytest.approx(1.0 / lower, rel=1e-10)
    smin = np.linalg.svd(np.eye(M.shape[0]) - M @ Delta, compute_uv=False)[-1]
    assert smin <= 1e-8 * np.linalg.norm(M, 2) * np.linalg.norm(Delta, 2)


# ---------------------------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("r, c", [(4, 4), (3, 5)])
def test_full_block_is_sigma_max(r, c):
    # mu of one full complex block is sigma_max(M) (no structure); the one scaling parameter
    # cancels, so both bounds equal it to rounding (the certificate inflates by <= 1e-10)
    rng = np.random.default_rng(1)
    M = _cm(rng, c, r)
    res = mussv(M, [[r, c]])
    s = np.linalg.norm(M, 2)
    assert res.upper[0] == pytest.approx(s, rel=1e-9)
    assert res.lower[0] == pytest.approx(s, rel=1e-9)
    assert res.certificate[0] == "DG"
    _check_lower_independently(M, res.structure, res.lower[0], res.delta)


@pytest.mark.parametrize("n", [3, 6])
def test_repeated_complex_scalar_is_spectral_radius(n):
    # mu for delta I_n (delta complex) is rho(M): inf over D of sigma_max(D M D^-1) = rho for a
    # diagonalisable M (D from the eigenvectors), and Delta = I / lambda_max is singular.
    # tol=1e-4: the soft maximum's bias is below 1e-4; measured 1e-12..1e-6
    rng = np.random.default_rng(n)
    M = _cm(rng, n, n)
    rho = np.abs(np.linalg.eigvals(M)).max()
    res = mussv(M, [[n, 0]], tol=1e-4)
    assert res.lower[0] == pytest.approx(rho, rel=1e-10)
    assert rho * (1 - 1e-12) <= res.upper[0] <= rho * (1 + 1e-4)
    _check_lower_independently(M, res.structure, res.lower[0], res.delta)


def test_repeated_real_scalar_is_largest_real_eigenvalue():
    # mu for delta I_3 with delta real is rho_R(M) = max |real eigenvalue|: here 1 + noise,
    # below the complex pair of modulus ~3, so rho(M) would be the wrong answer
    rng = np.random.default_rng(7)
    M = np.array([[0.0, -3.0, 0.0], [3.0, 0.0, 0.0], [0.0, 0.0, 1.0]]) + 0.1 * rng.standard_normal((3, 3))
    ev = np.linalg.eigvals(M)
    rho_r = np.abs(ev[np.abs(ev.imag) < 1e-12]).max()
    assert np.abs(ev).max() > 2.5 * rho_r
    res = mussv(M, [[-3, 0]], tol=1e-4)
    assert res.lower[0] == pytest.approx(rho_r, rel=1e-10)
    assert rho_r * (1 - 1e-12) <= res.upper[0] <= rho_r * (1 + 1e-4)
    assert np.isrealobj(res.delta) or np.abs(res.delta.imag).max() == 0.0


def _rank_one_mu(z, real):
    """Closed form of mu(a b^H) for scalar blocks (Young 1994; Chen, Fan & Nett 1994):
    ``det(I - a b^H Delta) = 1 - sum_i delta_i z_i`` with ``z_i = b_i^H a_i``, so mu is the
    largest ``s >= 0`` in the convex set ``{sum delta_i z_i : |delta_i| <= 1}``; its support
    function gives ``mu = inf_x sum_real |Re z_i + x Im z_i| + sqrt(1 + x^2) sum_complex |z_i|``
    (``x = tan`` of the support direction). Convex in ``x``; with no complex block it is
    piecewise linear and its minimum lies at a breakpoint ``x = -Re z_i / Im z_i``."""
    z = np.asarray(z)
    real = np.asarray(real)

    def f(x):
        return np.sum(np.abs(z[real].real + x * z[real].imag)) + np.sqrt(1 + x * x) * np.sum(np.abs(z[~real]))

    bps = [-zi.real / zi.imag for zi in z[real] if zi.imag != 0]
    vals = [f(x) for x in bps] + [f(0.0)]
    if (~real).any():
        lo, hi = min(bps + [-1.0]) - 10, max(bps + [1.0]) + 10
        for a, b in zip(sorted(bps + [lo, hi])[:-1], sorted(bps + [lo, hi])[1:]):
            vals.append(minimize_scalar(f, bounds=(a, b), method="bounded",
                                        options={"xatol": 1e-12}).fun)
    return min(vals)


@pytest.mark.parametrize("blk", [
    [[-2, 0], [1, 0], [-2, 0]],              # mixed
    [[-2, 0], [-1, 0], [-2, 0], [-1, 0]],    # purely real
    [[2, 0], [1, 0], [3, 0]],                # purely complex: mu = sum |z_i|
    [[-1, 0], [3, 0], [-2, 0], [1, 0]],
])
def test_rank_one_closed_form(blk):
    # the D-G upper bound is exact for rank-one M (Young 1994) and the lower bound reaches it:
    # both within 1e-4 of the closed form (tol=1e-5; the infimum over D may be approached only
    # in the limit, measured gap <= 2e-5)
    rng = np.random.default_rng(len(blk) + 10 * abs(blk[0][0]))
    S = BlockStructure.from_blk(blk)
    a, b = _cm(rng, S.n_out), _cm(rng, S.n_in)
    M = np.outer(a, b.conj())
    z = [np.vdot(b[bl.in_slice], a[bl.out_slice]) for bl in S.blocks]
    mu = _rank_one_mu(z, [bl.kind == "real" for bl in S.blocks])
    if all(bl.kind != "real" for bl in S.blocks):
        assert mu == pytest.approx(sum(abs(x) for x in z), rel=1e-12)
    res = mussv(M, blk, tol=1e-5)
    assert res.lower[0] == pytest.approx(mu, rel=1e-8)
    assert mu * (1 - 1e-12) <= res.upper[0] <= mu * (1 + 1e-4)
    _check_lower_independently(M, S, res.lower[0], res.delta)


@pytest.mark.parametrize("mode", ["peak", "everywhere", "off"])
def test_local_search_modes_on_a_stack_with_known_mu(mode):
    # a stack of rank-one matrices c_k a b^H with purely real blocks: mu = c_k mu(a b^H) (closed
    # form above), peak at k = 3; the power iteration alone finds no destabilising real
    # perturbation here, the local search does. Every mode brackets mu at every frequency
    # (lower: to the verified residual, 1e-8; upper: exact for rank one, to 1e-4 at tol = 1e-5);
    # 'everywhere' reaches it at every frequency, 'peak' at the peak (1e-8) and runs no search
    # where the upper bound is below the peak lower bound
    blk = [[-2, 0], [-1, 0], [-2, 0], [-1, 0]]
    rng = np.random.default_rng(0)
    S = BlockStructure.from_blk(blk)
    a, b = _cm(rng, S.n_out), _cm(rng, S.n_in)
    z = [np.vdot(b[bl.in_slice], a[bl.out_slice]) for bl in S.blocks]
    mu1 = _rank_one_mu(z, [True] * len(blk))
    c = np.array([0.2, 0.5, 0.8, 1.0, 0.7, 0.3])
    stack = np.array([ck * np.outer(a, b.conj()) for ck in c])
    res = mussv(stack, blk, tol=1e-5, local_search=mode)
    mu = c * mu1
    assert np.all(res.lower <= mu * (1 + 1e-8))
    assert np.all(res.upper >= mu * (1 - 1e-12)) and np.all(res.upper <= mu * (1 + 1e-4))
    for k in range(c.size):
        if res.lower[k] > 0:
            _check_lower_independently(stack[k], S, res.lower[k], res.deltas[k])
    if mode == "everywhere":
        np.testing.assert_allclose(res.lower, mu, rtol=1e-8)
    elif mode == "peak":
        assert res.peak_index == 3 and res.lower_peak == pytest.approx(mu1, rel=1e-8)
        assert not np.any(np.delete(res.lower_method, 3) == "local")


def test_diagonal_matrix():
    # det(I - diag(m) Delta) = prod(1 - m_i delta_i): a complex block is destabilised at
    # |delta| = 1/|m_i|, a real one only if m_i is real. mu = max(|2.5| (complex), |2| (real
    # with real m)) = 2.5; the real blocks with m = 1+3j, 0.5+0.1j cannot be destabilised.
    m = np.array([2.0, 1 + 3j, -2.5, 0.5 + 0.1j])
    res = mussv(np.diag(m), [[-1, 0], [-1, 0], [1, 0], [-1, 0]], tol=1e-4)
    assert res.lower[0] == pytest.approx(2.5, rel=1e-12)
    assert 2.5 * (1 - 1e-12) <= res.upper[0] <= 2.5 * (1 + 1e-4)


def test_zero_and_undestabilisable():
    # M = 0: mu = 0 with no perturbation
    res = mussv(np.zeros((3, 3)), [[-2, 0], [1, 1]])
    assert res.upper[0] == 0.0 and res.lower[0] == 0.0 and res.certificate[0] == "zero"
    assert res.delta is None and res.lower_method[0] == "none"
    # one real block, M with non-real eigenvalues only: no real delta makes I - delta M
    # singular, mu = 0; the D-G certificate proves it at beta = 0
    M = np.array([[1 + 2j, 0.3], [0.1j, -1 + 1j]])
    assert np.all(np.abs(np.linalg.eigvals(M).imag) > 0.5)
    res = mussv(M, [[-2, 0]])
    assert res.upper[0] == 0.0 and res.certificate[0] == "DG"
    assert res.lower[0] == 0.0


# ---------------------------------------------------------------------------------------------
# bounds, invariances, another implementation
# ---------------------------------------------------------------------------------------------


def test_property_upper_above_lower_on_random_mixed_structures():
    # 240 seeded structures (1-4 blocks: real and complex repeated scalars, square and
    # rectangular full blocks), complex and (30 %) real M; every certificate re-checked here.
    # Where the structure is square: rho_R(M) <= lower (Delta = I/lambda is a member) and
    # upper <= sigma_max(M) (D = I, G = 0 is a certificate) up to the 1e-10 inflation.
    n_gap = 0
    for seed in range(240):
        rng = np.random.default_rng(seed)
        blk = _random_structure(rng)
        S = BlockStructure.from_blk(blk)
        M = _cm(rng, S.n_out, S.n_in)
        if rng.random() < 0.3:
            M = M.real + 0j
        res = mussv(M, blk, random_starts=1, max_eval=80)   # the claims hold at any accuracy
        u, lo = res.upper[0], res.lower[0]
        # where the bounds meet (mu exact) the lower one can pass the upper one by the lower
        # bound's verified singularity residual (1e-9 relative; seen: 3e-11): 1e-8
        assert u >= lo * (1 - 1e-8), (seed, blk, u, lo)
        assert u <= np.linalg.norm(M, 2) * (1 + 1e-10)
        assert res.certificate[0] == "DG"
        _check_upper_independently(M, S, u, res.D_out[0], res.D_in[0], res.G[0])
        if lo > 0:
            _check_lower_independently(M, S, lo, res.delta)
        else:
            assert res.delta is None
        if S.square:
            ev = np.linalg.eigvals(M)
            real = np.abs(ev.imag) <= 1e-12 * np.abs(ev)
            if real.any():
                assert lo >= np.abs(ev[real]).max() * (1 - 1e-10)
            if all(b.kind != "real" for b in S.blocks):
                assert lo >= np.abs(ev).max() * (1 - 1e-10)   # complex structures: rho(M) <= mu
        n_gap += (u - lo) > 0.05 * u
    # not an oracle, a guard against a silently weakened lower bound: measured 16 of 240 with a
    # gap above 5 % (5 of them purely real structures, where real mu is discontinuous)
    assert n_gap <= 30


def test_invariances():
    # mu(c M) = |c| mu(M) for real c; mu(D M D^-1) = mu(M) for D commuting with Delta; a
    # permutation of the blocks (and of M) leaves mu unchanged. The bounds of the transformed
    # problems agree to the optimiser's accuracy (tol=1e-4: 1e-3 relative).
    rng = np.random.default_rng(3)
    blk = [[-2, 0], [2, 0], [1, 2]]
    S = BlockStructure.from_blk(blk)
    M = _cm(rng, S.n_out, S.n_in)
    ref = mussv(M, blk, tol=1e-4)
    sc = mussv(-3.0 * M, blk, tol=1e-4)
    assert sc.upper[0] == pytest.approx(3 * ref.upper[0], rel=1e-3)
    # the lower bounds are local optima (the sign flip changes the search): each problem's
    # lower bound, carried over by the invariance, must stay below the other's upper bound
    assert sc.lower[0] <= 3 * ref.upper[0] * (1 + 1e-8)
    assert 3 * ref.lower[0] <= sc.upper[0] * (1 + 1e-8)
    T = np.zeros((S.n_in, S.n_in), complex)
    T[:2, :2] = _cm(rng, 2, 2) + 3 * np.eye(2)
    T[2:4, 2:4] = _cm(rng, 2, 2) + 3 * np.eye(2)
    T[4, 4] = 5.0
    To = np.zeros((S.n_out, S.n_out), complex)
    To[:4, :4] = T[:4, :4]
    To[4:, 4:] = 5.0 * np.eye(2)
    sim = mussv(To @ M @ np.linalg.inv(T), blk, tol=1e-4)
    assert sim.upper[0] == pytest.approx(ref.upper[0], rel=1e-3)
    # permute: blocks (full, real, complex)
    pin = np.r_[4, 0, 1, 2, 3]
    pout = np.r_[4, 5, 0, 1, 2, 3]
    per = mussv(M[np.ix_(pout, pin)], [[1, 2], [-2, 0], [2, 0]], tol=1e-4)
    assert per.upper[0] == pytest.approx(ref.upper[0], rel=1e-3)


def test_channel_scaling_invariance():
    # S M S^-1 with S diagonal positive (one factor per channel) commutes with Delta, so mu is
    # unchanged; LFT channels carry physical scales over decades (the VEGA loop's did), so both
    # bounds must survive factors 2^-12..2^12: upper bounds equal to the optimiser's accuracy
    # (tol=1e-4: 1e-3 relative), each lower bound below the other problem's upper bound
    rng = np.random.default_rng(11)
    blk = [[-3, 0], [2, 0], [-2, 0]]
    M = _cm(rng, 7, 7)
    s = 2.0 ** rng.integers(-12, 13, 7)
    a = mussv(M, blk, tol=1e-4)
    b = mussv(M * s[:, None] / s[None, :], blk, tol=1e-4)
    assert b.certificate[0] == "DG"
    assert b.upper[0] == pytest.approx(a.upper[0], rel=1e-3)
    assert b.lower[0] <= a.upper[0] * (1 + 1e-8) and a.lower[0] <= b.upper[0] * (1 + 1e-8)
    assert b.lower[0] >= 0.5 * a.lower[0]      # not lost to the scaling (measured: equal to 1e-9)


def test_agrees_with_slicot_ab13md():
    # SLICOT AB13MD (slycot) computes the same Fan-Tits-Doyle bound for non-repeated real
    # scalars and square full blocks by its own method. Ours must be as low (1e-4 relative:
    # our tol) and, where it is lower by more, our lower bound must meet it (AB13MD then was
    # not at the optimum: seen once in 20 draws, 2.6 % above the proven mu)
    slycot = pytest.importorskip("slycot")
    rng = np.random.default_rng(5)
    for _ in range(12):
        nblock = [1, 1, 2, 1, 3][: rng.integers(2, 6)]
        itype = [1 if (nb == 1 and rng.random() < 0.6) else 2 for nb in nblock]
        n = sum(nblock)
        Z = _cm(rng, n, n)
        bound = slycot.ab13md(Z, np.array(nblock), np.array(itype))[0]
        blk = [[-1, 0] if it == 1 else [nb, nb] for nb, it in zip(nblock, itype)]
        res = mussv(Z, blk, tol=1e-4)
        if bound == 0.0:     # AB13MD returns 0 for purely real structures of this kind
            continue
        assert res.upper[0] <= bound * (1 + 1e-4)
        if res.upper[0] < bound * (1 - 1e-4):
            assert res.lower[0] >= res.upper[0] * (1 - 1e-4)


@pytest.mark.parametrize("blk", [
    [[-3, 0], [2, 0], [2, 3], [-1, 0], [1, 1]],     # every block kind, rectangular
    [[-3, 0], [2, 0], [-1, 0], [2, 2]],             # square: the gradient's shared in/out path
])
def test_gradient_of_the_dg_objective(blk):
    # the analytic gradient of the soft maximum against central differences (h = 1e-6:
    # truncation ~1e-12 relative, rounding ~1e-10)
    rng = np.random.default_rng(1)
    S = BlockStructure.from_blk(blk)
    M = _cm(rng, S.n_out, S.n_in)
    us = _UpperSolver(S)
    x = 0.3 * rng.standard_normal(us.n)
    rec = {"lam": np.inf, "x": None}
    f, g = us.fun_grad(x, M, 5.0, 0.3, rec)
    gn = np.zeros_like(g)
    for i in range(us.n):
        e = np.zeros_like(x)
        e[i] = 1e-6
        gn[i] = (us.fun_grad(x + e, M, 5.0, 0.3, rec)[0] - us.fun_grad(x - e, M, 5.0, 0.3, rec)[0]) / 2e-6
    assert np.abs(g - gn).max() <= 1e-7 * np.abs(g).max()


# ---------------------------------------------------------------------------------------------
# certificates can fail
# ---------------------------------------------------------------------------------------------


def test_verifiers_reject_wrong_certificates():
    rng = np.random.default_rng(2)
    blk = [[-2, 0], [2, 0]]
    S = BlockStructure.from_blk(blk)
    M = _cm(rng, 4, 4)
    res = mussv(M, blk)
    u, D_out, D_in, G = res.upper[0], res.D_out[0], res.D_in[0], res.G[0]
    assert verify_upper(M, u, D_out, D_in, G, S)
    assert not verify_upper(M, 0.999 * res.lower[0], D_out, D_in, G, S)   # below mu: impossible
    Gc = G.copy()
    Gc[2, 2] = 1.0                                                         # G on a complex block
    assert not verify_upper(M, u, D_out, D_in, Gc, S)
    assert verify_lower(M, res.delta) < 1e-9
    assert verify_lower(M, 0.9 * res.delta) > 1e-3


# ---------------------------------------------------------------------------------------------
# inputs and result
# ---------------------------------------------------------------------------------------------


def test_statespace_and_stack_agree():
    # a seeded stable plant (control.rss draws from numpy's global generator: a different
    # plant in every session, and on some the two paths differed by more than the tolerance)
    rng = np.random.default_rng(4)
    A = -np.diag([0.3, 1.0, 3.0, 8.0]) + 0.3 * rng.standard_normal((4, 4))
    assert np.linalg.eigvals(A).real.max() < 0
    sys = control.ss(A, rng.standard_normal((4, 3)), rng.standard_normal((3, 4)), 0.2 * rng.standard_normal((3, 3)))
    w = np.array([0.1, 1.0, 10.0])
    blk = [[-2, 0], [1, 1]]
    a = mussv(sys, blk, w)
    H = np.stack([sys(1j * wi) for wi in w])
    b = mussv(H, blk, w)
    # the two frequency responses agree to rounding, which the optimiser's path amplifies up to
    # its accuracy (measured 6e-6; a quasi-convex minimisation whose local minima are global):
    # the certified upper bounds agree to 1e-3 relative
    assert np.allclose(a.upper, b.upper, rtol=1e-3)
    # the lower bounds are a local search's (a path, which rounding moves): off the peak the
    # power iteration alone may find no destabilising Delta or one at mu itself (1 rad/s: 0 on
    # both paths under OpenBLAS Haswell, 0.51512 on the response-array path under Prescott, the
    # upper bound there 0.51512); what holds is that each lower bound is below the other path's
    # certified upper bound of the same mu (1e-3: as the upper bounds)
    assert np.all(a.lower <= b.upper * (1 + 1e-3)) and np.all(b.lower <= a.upper * (1 + 1e-3))
    df = a.to_pandas()
    assert list(df.columns) == ["upper", "lower", "certificate", "lower_method", "residual"]
    assert df.index.name == "omega" and np.allclose(df.index, w)
    k = a.peak_index
    assert a.lower[k] == a.lower_peak
    vals = a.delta_blocks
    assert isinstance(vals[0], float) and np.asarray(vals[1]).shape == (1, 1)
    assert a.structure.delta_norm(a.delta) == pytest.approx(1 / a.lower_peak, rel=1e-12)
    frd = control.frd(H.transpose(1, 2, 0), w)
    c = mussv(frd, blk)
    assert np.allclose(c.upper, b.upper, rtol=1e-12)       # the same matrices: the same numbers


@pytest.mark.parametrize("blk, msg", [
    ([[-2, 3]], r"blk row 0 \[-2, 3\]: a real block must be \[-r, 0\]"),
    ([[1, 0], [0, 0]], r"blk row 1 \[0, 0\]: block sizes must be nonzero"),
    ([[1.5, 0]], r"blk row 0 \[1.5, 0\]: block sizes must be integers"),
    ([[2, -1]], r"blk row 0 \[2, -1\]: the column size of a full block must be positive"),
    ([1, 2, 3], r"blk: expected an \(N, 2\) array"),
    ("abc", r"blk: expected rows"),
])
def test_bad_block_structures(blk, msg):
    with pytest.raises(ValueError, match=msg):
        mussv(np.eye(2), blk)


def test_bad_matrices():
    with pytest.raises(ValueError, match=r"M is 3x4 but blk needs 4x4"):
        mussv(np.ones((3, 4)), [[-4, 0]])                      # non-square M, square structure
    with pytest.raises(ValueError, match=r"M is 3x3 but blk needs 4x4"):
        mussv(np.ones((3, 3)), [[-2, 0], [2, 0]])              # blocks do not add up
    M = np.ones((5, 3, 3))
    M[2, 1, 1] = np.nan
    with pytest.raises(ValueError, match=r"1 non-finite entries .* frequency index 2"):
        mussv(M, [[3, 0]])
    with pytest.raises(ValueError, match=r"omega \(rad/s\) is required"):
        mussv(control.rss(2, 2, 2), [[2, 0]])
    with pytest.raises(ValueError, match=r"omega has 2 entries, M has 5 frequencies"):
        mussv(np.ones((5, 3, 3)), [[3, 0]], omega=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"M must be 2-D"):
        mussv(np.ones(3), [[3, 0]])
    with pytest.raises(ValueError, match=r"local_search must be 'peak', 'everywhere', 'off' or a bool"):
        mussv(np.ones((3, 3)), [[3, 0]], local_search="all")


def _modal_stack():
    """A lightly damped 4-mode LFT with a mixed structure, on 40 frequencies: its optimal
    scalings move along the grid (the warm chain has work to do)."""
    rng = np.random.default_rng(7)
    blk = [[-3, 0], [-2, 0], [-1, 0], [1, 1], [2, 0]]
    S = BlockStructure.from_blk(blk)
    wn = np.array([0.5, 2.0, 7.0, 20.0])
    A = np.zeros((8, 8))
    for i, (w_, z_) in enumerate(zip(wn, [0.02, 0.05, 0.01, 0.1])):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [-w_ ** 2, -2 * z_ * w_]]
    B = rng.standard_normal((8, S.n_in))
    C = rng.standard_normal((S.n_out, 8)) * 0.3
    D = 0.2 * rng.standard_normal((S.n_out, S.n_in))
    return blk, S, control.ss(A, B, C, D), np.logspace(-1, 1.6, 40)


def test_backward_pass_only_lowers_certified_bounds():
    # the backward pass (repair) reruns each frequency from its upper neighbour's state and keeps
    # a bound only if smaller and certified: with the second pass off (refine=0) the forward sweep
    # is the same with and without it, so the bounds can only go down, each one certified
    # (re-checked here); a lightly damped 4-mode stack whose optimal scalings move along the grid
    blk, S, P, omega = _modal_stack()
    A, B, C, D = (np.asarray(x) for x in (P.A, P.B, P.C, P.D))
    # max_eval=30: a short budget leaves the forward chain short of converged, so the pass has
    # something to recover (measured: 5 frequencies lowered by more than 1 %, up to 9.6 %; with the
    # default budget it lowers one by 0.04 %, too little to tell a pass that does nothing)
    plain = mussv(P, blk, omega, lower=False, refine=0, repair=False, max_eval=30)
    rep = mussv(P, blk, omega, lower=False, refine=0, repair=True, max_eval=30)
    # exact: the forward sweep is the same computation in both calls, the pass only keeps smaller
    assert np.all(rep.upper <= plain.upper)
    assert np.any(rep.upper < 0.99 * plain.upper)
    assert np.all(rep.certificate == "DG")
    H = np.array([C @ np.linalg.solve(1j * w_ * np.eye(8) - A, B) + D for w_ in omega])
    for k in range(omega.size):
        _check_upper_independently(H[k], S, rep.upper[k], rep.D_out[k], rep.D_in[k], rep.G[k])


def test_segments_are_independent_cold_chains_and_workers_do_not_change_the_result():
    # segments=2 splits the 40 frequencies into two first-pass chains (0:20, 20:40), each from a
    # cold start: without the second pass and the backward pass, the second half is exactly
    # mussv on that half alone (the same computation on the same matrices)
    blk, S, P, omega = _modal_stack()
    H = np.array(P(1j * omega)).transpose(2, 0, 1)
    kw = dict(lower=False, refine=0, repair=False, max_eval=30)
    two = mussv(H, blk, segments=2, **kw)
    half = mussv(H[20:], blk, segments=1, **kw)
    one = mussv(H, blk, segments=1, **kw)
    assert np.array_equal(two.upper[20:], half.upper)
    assert np.array_equal(two.upper[:20], one.upper[:20])
    # the chain through the middle differs from a fresh start there (else the test shows nothing)
    assert not np.array_equal(two.upper[20:], one.upper[20:])
    # the full defaults in 2 processes: bit for bit the result of 1 (each segment is computed
    # alone, the second pass in the calling process in the same order)
    # (H is a transposed view: mussv makes it contiguous, so that a segment has the same layout in
    # this process and in a worker; the residuals differed by 3e-3 relative without that)
    a = mussv(H, blk, max_eval=30, workers=1)
    b = mussv(H, blk, max_eval=30, workers=2)
    for f in ("upper", "lower", "D_out", "D_in", "G", "certificate", "lower_method", "residual"):
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=f == "residual"), f
    for da, db in zip(a.deltas, b.deltas):
        assert (da is None and db is None) or np.array_equal(da, db)
    # the second pass on the joined segments sees the second segment's optimiser states at their
    # global indices: refining every frequency (refine=40) gives on 20:40 exactly what mussv on
    # that half alone gives with refine=20 (a state put at the wrong index would resume the
    # wrong frequency's optimisation)
    kw = dict(lower=False, repair=False, max_eval=30)
    assert np.array_equal(mussv(H, blk, segments=2, refine=40, **kw).upper[20:],
                          mussv(H[20:], blk, segments=1, refine=20, **kw).upper)
    with pytest.raises(ValueError, match="segments must be >= 1"):
        mussv(H, blk, segments=0)
    with pytest.raises(ValueError, match="workers must be >= 1"):
        mussv(H, blk, workers=0)
    with pytest.raises(ValueError, match="M has no frequencies"):
        mussv(H[:0], blk)
