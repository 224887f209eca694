"""Tests of :mod:`synthesis.hinfstruct`: analytic optima, 1-D scans, the full-order bound,
structure, the failure classes of the COMPleib benchmark (imaginary-axis poles, integrators, bad
scaling) with their oracles, honest success flags, the evaluator, parallel starts."""


import control
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from synthesis.hinfstruct import HinfstructResult, auto_gain_scale, default_grid, hinfstruct, lft_lower
from synthesis.norms import hinf_norm

# ---------------------------------------------------------------------------------------------
# plants
# ---------------------------------------------------------------------------------------------


def scalar_stable_plant(a: float = -1.0, r: float = 0.5) -> control.StateSpace:
    """x' = a x + w + u, z = [x; r u], y = x.

    With u = k y the closed loop is [1; r k]/(s + c), c = -(a + k) > 0, whose gain is maximal at
    w = 0: ||T||_inf = sqrt(1 + r^2 k^2) / (-(a + k)). For a = -1 the derivative vanishes at
    k* = -1/r^2, giving gamma* = r / sqrt(1 + r^2) (and gamma -> r as k -> -inf, so k* is the
    global minimiser).
    """
    return control.ss([[a]], [[1.0, 1.0]], [[1.0], [0.0], [1.0]], [[0.0, 0.0], [0.0, r], [0.0, 0.0]])


def scalar_unstable_plant() -> control.StateSpace:
    """x' = x + w1 + u, z = [x; u], y = x + w2 (open-loop pole at +1, stable iff k < -1)."""
    A = [[1.0]]
    B = [[1.0, 0.0, 1.0]]
    C = [[1.0], [0.0], [1.0]]
    D = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]
    return control.ss(A, B, C, D)


def two_state_plant() -> control.StateSpace:
    """Unstable 2-state plant, 2 noisy measurements, 1 control; D12, D21 full rank.

    x' = A x + B1 w_d + B2 u, z = [x; u], y = x + 0.1 w_n.
    """
    A = np.array([[0.0, 1.0], [2.0, -0.5]])
    B1 = np.array([[0.0, 0.0], [1.0, 0.0]])
    B2 = np.array([[0.0], [1.0]])
    C1 = np.vstack([np.eye(2), np.zeros((1, 2))])
    D12 = np.array([[0.0], [0.0], [1.0]])
    C2 = np.eye(2)
    D21 = 0.1 * np.eye(2)
    B = np.hstack([B1, np.zeros((2, 2)), B2])
    C = np.vstack([C1, C2])
    D = np.block([[np.zeros((3, 4)), D12], [np.hstack([np.zeros((2, 2)), D21]), np.zeros((2, 1))]])
    return control.ss(A, B, C, D)


def scan_optimum(P, lo, hi, n=400):
    """1-D optimum of the exact norm over k in (lo, hi): dense scan, then bounded Brent.

    Used as an independent oracle; the exact norm is from hinf_norm (certified to 2e-6).
    """
    def f(k):
        cl = lft_lower(P, np.array([[k]]), 1, 1)
        if np.max(np.linalg.eigvals(cl.A).real) >= 0:
            return np.inf
        return hinf_norm(cl).gamma

    ks = np.linspace(lo, hi, n)
    fs = np.array([f(k) for k in ks])
    i = int(np.argmin(fs))
    res = minimize_scalar(f, bounds=(ks[max(i - 1, 0)], ks[min(i + 1, n - 1)]), method="bounded",
                          options={"xatol": 1e-10})
    return float(res.x), float(res.fun)


# ---------------------------------------------------------------------------------------------
# lft_lower
# ---------------------------------------------------------------------------------------------


def test_lft_lower_matches_frequency_domain_formula_with_d22():
    rng = np.random.default_rng(3)
    n, nw, nu, nz, ny = 3, 2, 2, 2, 3
    P = control.ss(rng.standard_normal((n, n)) - 3 * np.eye(n), rng.standard_normal((n, nw + nu)),
                   rng.standard_normal((nz + ny, n)), rng.standard_normal((nz + ny, nw + nu)))
    K = 0.2 * rng.standard_normal((nu, ny))
    cl = lft_lower(P, K, ny, nu)
    for w in (0.1, 1.0, 10.0):
        H = np.asarray(P(1j * w))
        P11, P12, P21, P22 = H[:nz, :nw], H[:nz, nw:], H[nz:, :nw], H[nz:, nw:]
        T = P11 + P12 @ K @ np.linalg.solve(np.eye(ny) - P22 @ K, P21)
        np.testing.assert_allclose(np.asarray(cl(1j * w)), T, rtol=1e-10, atol=1e-12)


def test_lft_lower_ill_posed():
    # D22 = 1 and K = 1: I - K D22 = 0
    P = control.ss([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 0.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="ill-posed"):
        lft_lower(P, np.array([[1.0]]), 1, 1)
    with pytest.raises(ValueError, match="shape"):
        lft_lower(P, np.ones((2, 2)), 1, 1)


# ---------------------------------------------------------------------------------------------
# optima
# ---------------------------------------------------------------------------------------------


def test_scalar_analytic_optimum():
    r_w = 0.5
    res = hinfstruct(scalar_stable_plant(-1.0, r_w), 1, 1, starts=3, seed=1)
    k_star, g_star = -1.0 / r_w**2, r_w / np.sqrt(1 + r_w**2)
    assert isinstance(res, HinfstructResult) and res.success
    # gamma is exact for the returned K, so it cannot be below the analytic optimum (up to the
    # 2e-6 certification of hinf_norm); the peak is at omega = 0, below the grid (lowest point
    # 1e-2 rad/s, pole at 5 rad/s: the sampled peak is (1e-2/5)^2/2 = 2e-6 low) and the SQP stops
    # at a relative stationarity of tol/100 = 1e-5: 1e-5 bound.
    assert res.gamma >= g_star * (1 - 2e-6)
    assert res.gamma == pytest.approx(g_star, rel=1e-5)
    # the optimum is quadratic in k, so k is only determined to ~sqrt(1e-5): 1e-2 relative
    assert res.K[0, 0] == pytest.approx(k_star, rel=1e-2)
    assert res.gamma_grid <= res.gamma * (1 + 1e-12)


def test_unstable_scalar_needs_stabilisation_and_matches_scan():
    P = scalar_unstable_plant()
    res = hinfstruct(P, 1, 1, starts=4, seed=0)
    assert res.success
    # random N(0, 1) starts are unstable unless k < -1: the stabilising phase must have run
    assert any(r.stab_attempts > 0 for r in res.starts)
    k_scan, g_scan = scan_optimum(P, -20.0, -1.001)
    # the scan oracle is a local 1-D optimum of the exact norm: agreement to 1e-4 (grid
    # certification tol is 1e-3 relative; the value at the optimum is flat, so it is much better)
    assert res.gamma == pytest.approx(g_scan, rel=1e-4)
    assert res.K[0, 0] == pytest.approx(k_scan, rel=1e-2)
    # full-order H-infinity gamma is a lower bound for any static gain
    g_full = control.hinfsyn(P, 1, 1)[2]
    assert res.gamma >= g_full * (1 - 1e-6)


def test_structured_never_below_full_order_and_gamma_is_exact():
    P = two_state_plant()
    res = hinfstruct(P, 2, 1, starts=3, seed=0)
    assert res.success
    g_full = control.hinfsyn(P, 2, 1)[2]
    # hinfsyn's gamma is from a bisection (tolerance ~1e-3 relative in SB10AD); static is a subset
    assert res.gamma >= g_full * (1 - 1e-3)
    cl = lft_lower(P, res.K, 2, 1)
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    assert res.gamma == pytest.approx(hinf_norm(cl).gamma, rel=1e-12)
    assert res.gamma == pytest.approx(control.linfnorm(cl, tol=1e-10)[0], rel=1e-5)
    # gridded value is a lower bound, within tol of the exact value
    assert res.gamma * (1 - 1e-3) <= res.gamma_grid <= res.gamma * (1 + 1e-12)
    df = res.to_pandas()
    assert len(df) == 3 and {"gamma", "iterations", "time", "status"} <= set(df.columns)





# ---------------------------------------------------------------------------------------------
# structure: fixed entries, bounds, multi-model
# ---------------------------------------------------------------------------------------------


def test_fixed_entries_nan_and_mask_forms():
    P = two_state_plant()
    K_fixed = np.array([[np.nan, -3.0]])
    res = hinfstruct(P, 2, 1, starts=2, seed=0, K_fixed=K_fixed)
    assert res.K[0, 1] == -3.0
    res2 = hinfstruct(P, 2, 1, starts=2, seed=0, K_fixed=(np.array([[False, True]]), np.array([[0.0, -3.0]])))
    assert res2.K[0, 1] == -3.0
    # same problem, same seed: same answer (the NLP is deterministic)
    assert res2.gamma == pytest.approx(res.gamma, rel=1e-9)
    # 1-D oracle on the remaining gain
    def f(k):
        cl = lft_lower(P, np.array([[k, -3.0]]), 2, 1)
        return np.inf if np.max(np.linalg.eigvals(cl.A).real) >= 0 else hinf_norm(cl).gamma
    ks = np.linspace(-40, 0, 81)
    i = int(np.argmin([f(k) for k in ks]))
    g_scan = minimize_scalar(f, bounds=(ks[max(i - 1, 0)], ks[min(i + 1, 80)]), method="bounded",
                             options={"xatol": 1e-10}).fun  # dense scan + Brent on the exact norm
    # hinfstruct optimises on the grid and stops refining once the gridded value is within
    # tol = 1e-3 of the exact one, so it may be suboptimal by up to ~tol relative
    assert res.gamma <= g_scan * (1 + 1e-3)
    assert res.gamma >= g_scan * (1 - 1e-3)


def test_bounds_respected_and_active():
    r_w = 0.5
    P = scalar_stable_plant(-1.0, r_w)
    # unconstrained optimum k* = -4 lies outside [-2, 0.5]: f is decreasing on (-4, 1), so the
    # constrained optimum is the lower bound k = -2, gamma = sqrt(1 + r^2 4) / 3
    res = hinfstruct(P, 1, 1, starts=3, seed=2, K_bounds=(-2.0, 0.5))
    assert -2.0 - 1e-12 <= res.K[0, 0] <= 0.5
    assert res.K[0, 0] == pytest.approx(-2.0, abs=1e-6)
    assert res.gamma == pytest.approx(np.sqrt(1 + r_w**2 * 4) / 3, rel=1e-5)
    for rec in res.starts:
        assert -2.0 - 1e-12 <= rec.K0[0, 0] <= 0.5 + 1e-12


def test_multi_model_returns_worst_case():
    plants = [scalar_stable_plant(-1.0, 0.5), scalar_stable_plant(-3.0, 0.5)]
    res = hinfstruct(plants, 1, 1, starts=3, seed=0)
    assert res.success
    exact = [hinf_norm(lft_lower(p, res.K, 1, 1)).gamma for p in plants]
    assert res.gamma == pytest.approx(max(exact), rel=1e-12)
    # min-max is at least each single-plant optimum (r / sqrt(1 + r^2) is the a = -1 optimum)
    assert res.gamma >= 0.5 / np.sqrt(1.25) * (1 - 2e-6)
    # oracle: 1-D scan of the worst case
    def worst(k):
        return max(hinf_norm(lft_lower(p, np.array([[k]]), 1, 1)).gamma for p in plants)
    r = minimize_scalar(worst, bounds=(-20.0, 0.5), method="bounded", options={"xatol": 1e-10})
    assert res.gamma == pytest.approx(r.fun, rel=1e-4)


def test_scaling_of_tiny_gains_given_scale():
    # same analytic problem with the control input scaled by 1e-3: k* = -4e3 (x = k / K_scale)
    r_w = 0.5
    P0 = scalar_stable_plant(-1.0, r_w)
    P = control.ss(P0.A, np.asarray(P0.B) @ np.diag([1.0, 1e-3]), P0.C, np.asarray(P0.D) @ np.diag([1.0, 1e-3]))
    res = hinfstruct(P, 1, 1, starts=2, seed=0, K_scale=1e3)
    assert res.gamma == pytest.approx(r_w / np.sqrt(1 + r_w**2), rel=1e-5)


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------


def test_bad_dimensions_and_data():
    P = scalar_stable_plant()
    with pytest.raises(ValueError, match="nmeas"):
        hinfstruct(P, 3, 1)
    with pytest.raises(ValueError, match="ncon"):
        hinfstruct(P, 1, 2)
    with pytest.raises(ValueError, match="positive integers"):
        hinfstruct(P, 0, 1)
    bad = control.ss([[np.nan]], [[1.0, 1.0]], [[1.0], [0.0], [1.0]], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        hinfstruct(bad, 1, 1)
    with pytest.raises(ValueError, match="broadcastable"):
        hinfstruct(P, 1, 1, K_fixed=np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match="lower bound exceeds"):
        hinfstruct(P, 1, 1, K_bounds=(1.0, -1.0))
    with pytest.raises(ValueError, match="no free gain"):
        hinfstruct(P, 1, 1, K_fixed=[[1.0]])
    with pytest.raises(ValueError, match="same input/output"):
        hinfstruct([P, two_state_plant()], 1, 1)
    with pytest.raises(ValueError, match="workers"):
        hinfstruct(P, 1, 1, workers=0)
    with pytest.raises(ValueError, match="order"):
        hinfstruct(P, 1, 1, order=-1)
    with pytest.raises(ValueError, match="excludes"):
        hinfstruct(P, 1, 1, order=1, K_bounds=(-1.0, 1.0))
    with pytest.raises(ValueError, match="constraint plant"):
        hinfstruct(P, 1, 1, constraints=[control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])])
    with pytest.raises(ValueError, match="frequencies >= 0"):
        hinfstruct(P, 1, 1, omega=[-1.0, 1.0])


def test_no_stabilising_gain_gives_failure():
    # unstable mode x1' = x1 + w is not reachable from u: no gain stabilises
    A = np.diag([1.0, -1.0])
    B = np.array([[1.0, 0.0], [0.0, 1.0]])
    C = np.array([[1.0, 0.0], [0.0, 1.0]])
    D = np.zeros((2, 2))
    res = hinfstruct(control.ss(A, B, C, D), 1, 1, starts=2, seed=0, stab_retries=3)
    assert not res.success
    assert res.gamma == np.inf
    assert "no stabilising controller" in res.message
    assert all(r.status == "stabilisation failed" for r in res.starts)



# ---------------------------------------------------------------------------------------------
# dynamic controllers in lft_lower
# ---------------------------------------------------------------------------------------------


def test_lft_lower_with_a_dynamic_controller_matches_the_frequency_domain_formula():
    rng = np.random.default_rng(5)
    P = control.ss(rng.standard_normal((3, 3)) - 3 * np.eye(3), rng.standard_normal((3, 4)),
                   rng.standard_normal((5, 3)), np.zeros((5, 4)))  # 2 w, 2 u, 3 z, 2 y
    Ks = control.ss(-2 * np.eye(2), rng.standard_normal((2, 2)), rng.standard_normal((2, 2)),
                    0.1 * rng.standard_normal((2, 2)))
    cl = lft_lower(P, Ks, 2, 2)
    assert cl.nstates == 5
    for w in (0.05, 1.0, 20.0):
        H = np.asarray(P(1j * w))
        P11, P12, P21, P22 = H[:3, :2], H[:3, 2:], H[3:, :2], H[3:, 2:]
        K = np.asarray(Ks(1j * w))
        T = P11 + P12 @ K @ np.linalg.solve(np.eye(2) - P22 @ K, P21)
        np.testing.assert_allclose(np.asarray(cl(1j * w)), T, rtol=1e-10, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# the evaluator: local peaks, gradients, closed-loop evaluation
# ---------------------------------------------------------------------------------------------


def integrator_plant_with_d22() -> control.StateSpace:
    """3 states with an open-loop integrator (response singular at omega = 0), 2 measurements,
    2 controls, nonzero D22 (ill-posedness handled through (I - K D22)^-1)."""
    rng = np.random.default_rng(7)
    A = np.array([[0.0, 1.0, 0.0], [-2.0, -0.3, 1.0], [0.0, 0.0, -4.0]])
    nw, nu, nz, ny = 2, 2, 3, 2
    B = rng.standard_normal((3, nw + nu))
    C = rng.standard_normal((nz + ny, 3))
    D = 0.1 * rng.standard_normal((nz + ny, nw + nu))
    return control.ss(A, B, C, D)


def _evaluator(P, nmeas, ncon, omega, K_scale=None):
    from synthesis.hinfstruct._evaluation import Evaluator, augment, partition
    from synthesis.hinfstruct._problem import _static_block
    from synthesis.tunable import compile_controller

    block = _static_block(ncon, nmeas, None, None, K_scale)
    ctrl = compile_controller(block, ncon, nmeas, auto_gain_scale(P, nmeas, ncon))
    return Evaluator([augment(partition(P, nmeas, ncon, balance=True), 0)], ctrl, omega), ctrl


def test_evaluator_peaks_are_the_local_maxima_of_the_closed_loop_response():
    """Oracles: the closed-loop response of lft_lower (numpy SVD), its values next to each
    refined peak (a local maximum: both neighbours at 1e-4 relative frequency are lower) and the
    grid (never above the peak next to it)."""
    P = integrator_plant_with_d22()
    omega = np.concatenate([[0.0], np.logspace(-2, 2, 30), [np.inf]])
    ev, ctrl = _evaluator(P, 2, 2, omega, K_scale=np.array([[1.0, 0.5], [0.2, 2.0]]))
    x = np.array([0.3, -0.4, 0.2, 0.1])
    cl = lft_lower(P, ctrl.K(x), 2, 2)
    assert np.max(np.linalg.eigvals(cl.A).real) < 0

    def smax(w):
        return np.linalg.svd(np.asarray(cl(1j * w)) if np.isfinite(w) else cl.D, compute_uv=False)[0]

    peaks, alpha, _ = ev.evaluate(x, False)
    pk = peaks[0]
    assert alpha[0] == pytest.approx(np.max(np.linalg.eigvals(cl.A).real), rel=1e-10)
    for w, s in zip(pk.w, pk.s):
        assert s == pytest.approx(smax(w), rel=1e-10)
        if 0 < w < np.inf and w not in omega:  # a refined interior peak
            assert smax(w * (1 + 1e-4)) <= s * (1 + 1e-12) and smax(w * (1 - 1e-4)) <= s * (1 + 1e-12)
    grid = np.array([smax(w) for w in omega])
    np.testing.assert_allclose(ev.sigma(ctrl.K(x))[0], grid, rtol=1e-10)
    assert np.max(pk.s) >= np.max(grid) * (1 - 1e-14)
    # the largest peak is the H-infinity norm (here the exact norm's peak is interior)
    assert np.max(pk.s) == pytest.approx(hinf_norm(cl).gamma, rel=1e-8)


def test_evaluator_peak_gradients_match_central_differences():
    """The gradient at a peak is that of the peak value (envelope theorem: the peak frequency
    moves, but d sigma / d w = 0 there). Central differences of the refined peak value, step 1e-6
    in scaled gains: truncation ~1e-12, round-off and peak-location error ~1e-9: rtol 1e-5."""
    P = integrator_plant_with_d22()
    omega = np.logspace(-2, 2, 40)
    ev, ctrl = _evaluator(P, 2, 2, omega)
    x = np.array([0.3, -0.4, 0.2, 0.1]) / auto_gain_scale(P, 2, 2).ravel()
    peaks, _, dalpha = ev.evaluate(x, True)
    j = int(np.argmax(peaks[0].s))
    g = peaks[0].g[j]
    h = 1e-6

    def top(xx):
        return float(np.max(ev.evaluate(xx, False)[0][0].s))

    fd = np.array([(top(x + h * e) - top(x - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7 * np.max(np.abs(g)))
    # the abscissa gradient, against central differences of the eigenvalues
    K0 = ctrl.K

    def absc(xx):
        return np.max(np.linalg.eigvals(lft_lower(P, K0(xx), 2, 2).A).real)

    fd_a = np.array([(absc(x + h * e) - absc(x - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(dalpha[0], fd_a, rtol=1e-5, atol=1e-8)


def test_evaluator_at_an_unstable_gain_returns_no_peaks():
    P = integrator_plant_with_d22()
    ev, ctrl = _evaluator(P, 2, 2, np.logspace(-2, 2, 30))
    rng = np.random.default_rng(0)
    n_unstable = 0
    for _ in range(40):
        x = 2.0 * rng.standard_normal(4)
        a = np.max(np.linalg.eigvals(lft_lower(P, ctrl.K(x), 2, 2).A).real)
        peaks, alpha, _ = ev.evaluate(x, False)
        if a >= 0:
            n_unstable += 1
            assert peaks[0] is None and alpha[0] >= 0
        else:
            assert np.all(np.isfinite(peaks[0].s))
    assert 0 < n_unstable < 40  # both cases exercised


def test_top_singular_triplet_matches_svd():
    from synthesis.hinfstruct._evaluation import _triplet_svd, top_singular_triplet

    rng = np.random.default_rng(3)
    for shape in ((20, 6, 9), (20, 9, 6), (5, 1, 4), (5, 4, 1)):
        T = rng.standard_normal(shape) + 1j * rng.standard_normal(shape)
        for fun in (top_singular_triplet, _triplet_svd):
            s1, u1, v1 = fun(T)
            np.testing.assert_allclose(s1, np.linalg.svd(T, compute_uv=False)[:, 0], rtol=1e-12)
            # T v1 = s1 u1 and unit vectors (phase-independent checks)
            np.testing.assert_allclose(np.einsum("wpq,wq->wp", T, v1), s1[:, None] * u1, atol=1e-10)
            np.testing.assert_allclose(np.linalg.norm(u1, axis=1), 1.0, rtol=1e-12)


def test_refinement_frequencies_cluster_dc_and_infinity():
    from synthesis.hinfstruct._starts import _CLUSTER, _refinement_frequencies

    w = _refinement_frequencies([2.0, np.inf, 0.0, np.nan])
    expected = [2.0] + [2.0 * (1 + sg * r) for r in _CLUSTER for sg in (-1, 1)] + [np.inf, 0.0]
    np.testing.assert_allclose(w, expected, rtol=1e-15)


# ---------------------------------------------------------------------------------------------
# the failure classes of the COMPleib benchmark (issue 10)
# ---------------------------------------------------------------------------------------------


def nn2_plant() -> control.StateSpace:
    """COMPleib NN2 (Leibfritz 2004): an undamped oscillator, poles +-j on the imaginary axis,
    ``x1' = x2 + w1, x2' = -x1 + w2 + u, y = x2, z = [x1; u]``."""
    A = [[0.0, 1.0], [-1.0, 0.0]]
    B = [[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]]
    C = [[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]]
    D = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]
    return control.ss(A, B, C, D)


def test_imaginary_axis_poles_on_the_grid():
    """Class 1: the default grid holds the open-loop pole frequency (1 rad/s) neighbourhood and
    the former open-loop evaluation raised 'singular on the grid'. The optimum of this 1-gain
    problem is the 1-D scan of the exact norm (dense scan + Brent, an independent oracle); the
    issue measured 2.2216 for NN2 with the grid points moved off the pole."""
    P = nn2_plant()
    grid = default_grid([P])
    assert not np.any(np.isclose(grid, 1.0, rtol=1e-9, atol=0))  # no point on the pole itself
    res = hinfstruct(P, 1, 1, starts=3, seed=0, omega=np.union1d(grid, [1.0]))  # and one on it
    assert res.success
    k_scan, g_scan = scan_optimum(P, -10.0, -1e-3)
    assert res.gamma == pytest.approx(g_scan, rel=1e-4)  # the certification tol is 1e-3; flat optimum
    assert g_scan == pytest.approx(2.2216, abs=1e-4)
    assert res.gamma_grid <= res.gamma * (1 + 1e-6)


def integrator_noise_plant(r: float = 0.5) -> control.StateSpace:
    """``x' = u + w1`` (a pole at the origin), ``y = x + w2``, ``z = [x; r u]``. With ``u = k y``
    (``k < 0``), ``T(0) = [[-1/k, -1], [-r, 0]]`` and ``T(inf) = [[0, 0], [0, r k]]``: the DC
    peak falls and the feedthrough ``r |k|`` grows with ``|k|``; the optimum balances the two
    (for ``r = 0.5``: ``k* = -sqrt(5)``, ``gamma* = sqrt(5)/2``, by the 1-D scan of the exact
    norm), a two-peak optimum at ``omega = 0`` and ``omega = inf``."""
    return control.ss([[0.0]], [[1.0, 0.0, 1.0]], [[1.0], [0.0], [1.0]],
                      [[0.0, 0.0, 0.0], [0.0, 0.0, r], [0.0, 1.0, 0.0]])


def test_integrator_with_a_grid_down_to_1e_10():
    """Class 2: a pole at the origin and grid frequencies down to 1e-10 rad/s, where the open-loop
    resolvent has a condition number of 1e10: every value comes from the closed loop, so the
    gridded value stays a lower bound (never above the exact norm); the optimum (two peaks, at
    DC and infinity, see the plant) agrees with the 1-D scan; the certification adds 0 and inf."""
    r = 0.5
    P = integrator_noise_plant(r)
    res = hinfstruct(P, 1, 1, starts=3, seed=0, omega=np.logspace(-10, 2, 100))
    assert res.success
    k_scan, g_scan = scan_optimum(P, -20.0, -0.01)
    assert g_scan == pytest.approx(np.sqrt(5) / 2, rel=1e-8) and k_scan == pytest.approx(-np.sqrt(5), rel=1e-4)
    # a kink, not a smooth minimum: the SQP lands on it (the certification tol 1e-3 bounds the rest)
    assert res.gamma == pytest.approx(g_scan, rel=1e-4)
    assert res.K[0, 0] == pytest.approx(k_scan, rel=1e-3)
    for rec in res.starts:
        if np.isfinite(rec.gamma):
            assert rec.gamma_grid <= rec.gamma * (1 + 1e-6)


def test_chain_of_integrators_evaluated_from_the_closed_loop():
    """Class 2 at its root (as COMPleib ROC9: several integrators, grid to 6e-11 rad/s, where an
    LFT of the open-loop response was wrong by 1e3-1e15): four integrators in a chain under a
    pole-placement gain. The evaluator's values equal the closed-loop realisation's response
    (lft_lower, SVD) at 1e-10..1 rad/s to 1e-9, while the open-loop LFT is wrong there (the
    condition number of (jw - A) is ~1e40 at 1e-10 rad/s): the test would catch a regression."""
    n = 4
    A = np.diag(np.ones(n - 1), 1)
    Bu = np.eye(n)[:, [-1]]
    Bw = np.eye(n)
    C1 = np.eye(n)
    P = control.ss(A, np.hstack([Bw, Bu]), np.vstack([C1, np.eye(n)]),
                   np.block([[np.zeros((n, n)), np.ones((n, 1))], [np.zeros((n, n + 1))]]))
    K = -control.place(A, Bu, [-1.0, -2.0, -3.0, -4.0])  # u = K x
    omega = np.array([1e-10, 1e-6, 1e-2, 1.0])
    from synthesis.hinfstruct._evaluation import Evaluator, augment, partition
    from synthesis.hinfstruct._problem import _static_block
    from synthesis.tunable import compile_controller

    ctrl = compile_controller(_static_block(1, n, None, None, 1.0), 1, n, np.ones((1, n)))
    ev = Evaluator([augment(partition(P, n, 1, balance=True), 0)], ctrl, omega)
    cl = lft_lower(P, K, n, 1)
    ref = np.array([np.linalg.svd(np.asarray(cl(1j * w)), compute_uv=False)[0] for w in omega])
    np.testing.assert_allclose(ev.sigma(K)[0], ref, rtol=1e-9)
    # the open-loop LFT at 1e-10 rad/s (what the former evaluator computed)
    w = 1e-10
    H = np.asarray(P(1j * w))
    P11, P12, P21, P22 = H[:n, :n], H[:n, n:], H[n:, :n], H[n:, n:]
    # wrong by more than 1e-3, or no value at all: how it fails is rounding (I - P22 K is singular
    # to working precision, ~1e40 entries: numpy raises under OpenBLAS Sandybridge, returns a
    # wrong value under Haswell)
    try:
        T_ol = P11 + P12 @ K @ np.linalg.solve(np.eye(n) - P22 @ K, P21)
        wrong = not np.all(np.isfinite(T_ol)) or abs(np.linalg.svd(T_ol, compute_uv=False)[0] / ref[0] - 1) > 1e-3
    except np.linalg.LinAlgError:
        wrong = True
    assert wrong


def test_bad_scaling_chooses_the_gain_scale_automatically():
    """Class 4 (as COMPleib PAS, whose best gains are ~1e8): the analytic scalar problem with the
    control input scaled by 1e-8, so that k* = -4e8 (k* = -1/r^2 for the unscaled plant). No
    K_scale is given: auto_gain_scale (rho / (|B2| |C2|) after balancing, 1e8 here) puts the
    random starts at the right magnitude; every start reaches the analytic optimum."""
    r_w = 0.5
    P0 = scalar_stable_plant(-1.0, r_w)
    P = control.ss(P0.A, np.asarray(P0.B) @ np.diag([1.0, 1e-8]), P0.C, np.asarray(P0.D) @ np.diag([1.0, 1e-8]))
    assert auto_gain_scale(P, 1, 1)[0, 0] == pytest.approx(1e8, rel=1e-12)
    res = hinfstruct(P, 1, 1, starts=3, seed=0)
    g_star = r_w / np.sqrt(1 + r_w**2)
    assert res.success and res.gamma == pytest.approx(g_star, rel=1e-5)
    assert res.K[0, 0] == pytest.approx(-4e8, rel=1e-2)
    assert all(rec.gamma == pytest.approx(g_star, rel=1e-4) for rec in res.starts)


def test_success_is_false_when_the_grid_value_exceeds_the_exact_norm(monkeypatch):
    """A success flag cannot lie: if the exact norm came out below a gridded value (one of them
    is wrong), the start is not certified and the result not a success. Simulated by making the
    fast exact check and hinf_norm return half the true norm."""
    from synthesis.hinfstruct import _api, _starts

    real_fast, real_exact = _starts._exact_fast, _api._exact
    monkeypatch.setattr(_starts, "_exact_fast", lambda ev, x, pk: [(v / 2, w) for v, w in real_fast(ev, x, pk)])
    monkeypatch.setattr(_api, "_exact", lambda *a: [(v / 2, w, c) for v, w, c in real_exact(*a)])
    res = hinfstruct(scalar_stable_plant(), 1, 1, starts=2, seed=0)
    assert not res.success
    assert all(not r.certified for r in res.starts)
    assert "not certified" in res.message


def test_parallel_starts_give_the_same_result_as_serial():
    """workers=2 runs the starts in two processes; every start draws from its own child of the
    seed, so the result (and every start's record) is the same as with one worker."""
    P = two_state_plant()
    r1 = hinfstruct(P, 2, 1, starts=4, seed=3, workers=1)
    r2 = hinfstruct(P, 2, 1, starts=4, seed=3, workers=2)
    assert r1.gamma == r2.gamma
    np.testing.assert_array_equal(r1.K, r2.K)
    assert [s.gamma for s in r1.starts] == [s.gamma for s in r2.starts]
    assert [s.status for s in r1.starts] == [s.status for s in r2.starts]


def test_transfer_function_plant_is_refused_with_a_message():
    """Issue 11 item 7: a transfer function (or anything not a StateSpace) is a one-line
    ValueError saying what to pass, not an OSError from deep inside python-control."""
    import control
    import pytest

    from synthesis import hinfstruct

    for bad in (control.tf([1], [1, 1]), [control.tf([1], [1, 1])], 3.0):
        with pytest.raises(ValueError, match="control.StateSpace"):
            hinfstruct(bad, 1, 1)


def test_evaluator_samples_a_closed_loop_resonance_beyond_the_grid():
    """A closed-loop resonance far above the last finite grid frequency (the grid ends at 1 rad/s,
    the mode is at 100 rad/s, damping 0.02) is sampled from the closed-loop poles and refined to
    its analytic peak 1 / (2 z sqrt(1 - z^2)) at w_n sqrt(1 - 2 z^2) (refinement to 1e-7 in
    log w: value to ~1e-10; rtol 1e-8). Without it the largest piece was the DC gain, 1."""
    wn, z = 100.0, 0.02
    A = [[0.0, 1.0], [-wn**2, -2 * z * wn]]
    P = control.ss(A, [[0.0, 0.0], [wn**2, 1.0]], [[1.0, 0.0], [1.0, 0.0]], np.zeros((2, 2)))
    omega = np.concatenate([[0.0], np.logspace(-2, 0, 20), [np.inf]])
    ev, ctrl = _evaluator(P, 1, 1, omega)
    peaks, alpha, _ = ev.evaluate(np.zeros(1), False)  # K = 0: the open loop
    j = int(np.argmax(peaks[0].s))
    assert peaks[0].s[j] == pytest.approx(1 / (2 * z * np.sqrt(1 - z * z)), rel=1e-8)
    assert peaks[0].w[j] == pytest.approx(wn * np.sqrt(1 - 2 * z * z), rel=1e-5)


def test_default_boundary_margin_is_relative_to_the_largest_pole_capped_by_the_smallest():
    from synthesis.hinfstruct import BOUNDARY_MARGIN_CAP, BOUNDARY_MARGIN_REL, default_boundary_margin

    # poles -1 and -300 (and a plant without states): 1e-4 * 300 = 0.03 < 0.1 * 1; poles -1e-3
    # and -300: capped at 0.1 * 1e-3; a plant at 1e-3 only: 1e-7 below the floor 1e-6
    fast = control.ss(np.diag([-1.0, -300.0]), np.ones((2, 2)), np.ones((2, 2)), np.zeros((2, 2)))
    wide = control.ss(np.diag([-1e-3, -300.0]), np.ones((2, 2)), np.ones((2, 2)), np.zeros((2, 2)))
    slow = control.ss(np.diag([-1e-3]), np.ones((1, 2)), np.ones((2, 1)), np.zeros((2, 2)))
    static = control.ss([], [], [], np.ones((2, 2)))
    assert default_boundary_margin([fast, static]) == pytest.approx(BOUNDARY_MARGIN_REL * 300.0, rel=1e-12)
    assert default_boundary_margin([wide]) == pytest.approx(BOUNDARY_MARGIN_CAP * 1e-3, rel=1e-12)
    assert default_boundary_margin([slow]) == 1e-6
    assert default_boundary_margin([static]) == 1e-6
    for bad in (-1.0, np.inf, np.nan):
        with pytest.raises(ValueError, match="boundary_margin"):
            hinfstruct(scalar_stable_plant(), 1, 1, starts=1, boundary_margin=bad)
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError, match="stability_margin"):
            hinfstruct(scalar_stable_plant(), 1, 1, starts=1, stability_margin=bad)
