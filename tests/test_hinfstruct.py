"""Tests of :mod:`synthesis.hinfstruct` (analytic optima, 1-D scans, full-order bound, structure)."""

import sys

import numpy as np
import pytest
import control
from scipy.optimize import minimize_scalar

from synthesis.hinfstruct import HinfstructResult, hinfstruct, lft_lower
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
    # 2e-6 certification of hinf_norm); IPOPT converges to 1e-8 on the grid and the grid error at
    # the lowest frequency (1e-2 rad/s, pole at 5 rad/s) is (1e-2/5)^2/2 = 2e-6: 1e-5 bound.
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



def test_joining_a_known_optimum_keeps_the_best_and_reports_each_start():
    """Starts that reach an optimum already certified stop there (join_radius); the best gain and
    its exact gamma are those of the full multi-start (join_radius=0) to the certification
    tolerance, and every joined start reports the exact norm of its own gain (never below the
    best: the best is the minimum over the records)."""
    P = two_state_plant()
    full = hinfstruct(P, 2, 1, starts=5, seed=1, join_radius=0.0, tol=1e-5)
    fast = hinfstruct(P, 2, 1, starts=5, seed=1, join_radius=0.05, tol=1e-5)
    assert full.success and fast.success
    assert fast.gamma == pytest.approx(full.gamma, rel=1e-4)
    np.testing.assert_allclose(fast.K, full.K, rtol=1e-2)
    joined = [r for r in fast.starts if r.status.startswith("joined")]
    assert joined, "no start joined: the test does not exercise the mechanism"
    assert sum(r.iterations for r in fast.starts) < sum(r.iterations for r in full.starts)
    for r in fast.starts:
        if np.isfinite(r.gamma):
            cl = lft_lower(P, r.K, 2, 1)
            assert r.gamma == pytest.approx(hinf_norm(cl).gamma, rel=1e-12)
            assert r.gamma >= fast.gamma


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


def test_scaling_of_tiny_gains():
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
    with pytest.raises(ValueError, match="hessian must be"):
        hinfstruct(P, 1, 1, hessian="exact")
    with pytest.raises(ValueError, match="join_radius"):
        hinfstruct(P, 1, 1, join_radius=-0.1)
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
    assert "no stabilising gain" in res.message
    assert all(r.status == "stabilisation failed" for r in res.starts)


# ---------------------------------------------------------------------------------------------
# the NLP's constraint function: values and gradients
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


def test_evaluator_values_and_jacobian():
    """Oracles: the closed-loop state-space response of lft_lower (values, omega = 0 included,
    where the open-loop response is singular), numpy's SVD, and central differences of the
    gradients (step 1e-6 in scaled gains: truncation ~1e-12, round-off ~1e-10, hence rtol 1e-6)."""
    hs = sys.modules["synthesis.hinfstruct"]  # the module (the package exports a function of that name)
    P = integrator_plant_with_d22()
    st = hs._structure(2, 2, None, None, np.array([[1.0, 0.5], [0.2, 2.0]]))
    omega = np.concatenate([[0.0], np.logspace(-2, 2, 30), [np.inf]])
    ev = hs._Evaluator([hs._partition(P, 2, 2)], st, omega)
    x = np.array([0.3, -0.4, 0.2, 0.1])
    K = st.K(x)
    cl = lft_lower(P, K, 2, 2)
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    H = np.array([cl(1j * w) if np.isfinite(w) else cl.D for w in omega])  # (n_omega, nz, nw)
    sv = np.linalg.svd(H, compute_uv=False)[:, 0]
    vals = ev.values(x)
    np.testing.assert_allclose(vals[:-1], sv, rtol=1e-10)
    np.testing.assert_allclose(ev.sigma(K)[0], sv, rtol=1e-10)
    np.testing.assert_allclose(vals[-1], np.max(np.linalg.eigvals(cl.A).real), rtol=1e-10)
    J = ev.jacobian(x)
    h = 1e-6
    Jfd = np.column_stack([(ev.values(x + h * e) - ev.values(x - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(J, Jfd, rtol=1e-6, atol=1e-8 * np.max(np.abs(J)))


def dependent_io_plant() -> control.StateSpace:
    """integrator_plant_with_d22 with a third disturbance w3 = -2 w1 and a fourth performance
    output z4 = z1 + z2 (3 w, 2 u, 4 z, 2 y): its closed loop reduces to 3 x 2."""
    P0 = integrator_plant_with_d22()  # 2 w, 2 u, 3 z, 2 y
    A, B, C, D = P0.A, P0.B, P0.C, P0.D
    nw, nz = 2, 3
    B = np.hstack([B[:, :nw], -2.0 * B[:, :1], B[:, nw:]])
    D = np.hstack([D[:, :nw], -2.0 * D[:, :1], D[:, nw:]])
    C = np.vstack([C[:nz], C[:1] + C[1:2], C[nz:]])
    D = np.vstack([D[:nz], D[:1] + D[1:2], D[nz:]])
    return control.ss(A, B, C, D)


def test_evaluator_exact_subspace_reduction():
    """A plant whose disturbance inputs enter alike (a command and a sensor noise, as on the VEGA
    plant) and whose performance outputs are dependent: the evaluator works on the reduced
    closed loop Q^H T Z, with the singular values and gradients of the full one (oracles: SVD of
    lft_lower's response, central differences as in test_evaluator_values_and_jacobian)."""
    hs = sys.modules["synthesis.hinfstruct"]
    P = dependent_io_plant()
    st = hs._structure(2, 2, None, None, None)
    omega = np.concatenate([[0.0], np.logspace(-2, 2, 25), [np.inf]])
    ev = hs._Evaluator([hs._partition(P, 2, 2)], st, omega)
    P11r = ev.resp[0][0]
    assert P11r.shape[1:] == (3, 2)  # 4 x 3 reduced to 3 x 2
    x = np.array([0.3, -0.4, 0.2, 0.1])
    cl = lft_lower(P, st.K(x), 2, 2)
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    H = np.array([cl(1j * w) if np.isfinite(w) else cl.D for w in omega])
    np.testing.assert_allclose(ev.values(x)[:-1], np.linalg.svd(H, compute_uv=False)[:, 0], rtol=1e-10)
    J = ev.jacobian(x)
    h = 1e-6
    Jfd = np.column_stack([(ev.values(x + h * e) - ev.values(x - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(J, Jfd, rtol=1e-6, atol=1e-8 * np.max(np.abs(J)))


@pytest.mark.parametrize("plant", [integrator_plant_with_d22, dependent_io_plant])
def test_refined_evaluator_equals_a_new_one(plant):
    """Extending the grid (new finite points, omega = 0 and infinity) computes only the new
    responses; the values and Jacobian equal those of an evaluator built on the whole grid
    (without and with the subspace reduction)."""
    hs = sys.modules["synthesis.hinfstruct"]
    P = plant()
    st = hs._structure(2, 2, None, None, None)
    pt = hs._partition(P, 2, 2)
    grid = np.logspace(-2, 2, 25)
    x = np.array([0.3, -0.4, 0.2, 0.1])
    # new finite points with 0 and infinity; then 0 alone (the open-loop grid is unchanged)
    for base, new in ((grid, np.array([0.0, 0.37, 3.3, np.inf])), (grid, np.array([0.0]))):
        ev = hs._Evaluator([pt], st, base).refined(new)
        full = hs._Evaluator([pt], st, np.unique(np.concatenate([base, new])))
        np.testing.assert_array_equal(ev.omega, full.omega)
        np.testing.assert_allclose(ev.values(x), full.values(x), rtol=1e-13)
        np.testing.assert_allclose(ev.jacobian(x), full.jacobian(x), rtol=1e-12, atol=1e-14)


def test_evaluator_unstable_loop_is_an_evaluation_error():
    """At a gain with an unstable closed loop the norm is infinite: the constraint values are
    inf (IPOPT then cuts the step back), although the gridded response itself is finite."""
    hs = sys.modules["synthesis.hinfstruct"]
    P = integrator_plant_with_d22()
    st = hs._structure(2, 2, None, None, None)
    omega = np.logspace(-2, 2, 30)
    ev = hs._Evaluator([hs._partition(P, 2, 2)], st, omega)
    rng = np.random.default_rng(0)
    n_unstable = 0
    for _ in range(40):
        x = 2.0 * rng.standard_normal(4)
        K = st.K(x)
        a = np.max(np.linalg.eigvals(lft_lower(P, K, 2, 2).A).real)
        vals = ev.values(x)
        if a >= 0:
            n_unstable += 1
            assert np.all(np.isinf(vals[:-1]))
            assert np.all(np.isfinite(ev.sigma(K)))  # the grid alone would not see it
        else:
            assert np.all(np.isfinite(vals))
    assert 0 < n_unstable < 40  # both cases exercised


def test_top_singular_triplet_matches_svd():
    hs = sys.modules["synthesis.hinfstruct"]
    rng = np.random.default_rng(3)
    for shape in ((20, 6, 9), (20, 9, 6), (5, 1, 4)):
        T = rng.standard_normal(shape) + 1j * rng.standard_normal(shape)
        s1, u1, v1 = hs._top_singular_triplet(T)
        np.testing.assert_allclose(s1, np.linalg.svd(T, compute_uv=False)[:, 0], rtol=1e-12)
        # T v1 = s1 u1 and unit vectors (phase-independent checks)
        np.testing.assert_allclose(np.einsum("wpq,wq->wp", T, v1), s1[:, None] * u1, atol=1e-10)
        np.testing.assert_allclose(np.linalg.norm(u1, axis=1), 1.0, rtol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(v1, axis=1), 1.0, rtol=1e-12)
    # edge cases of the inverse iteration: a zero matrix (zero vectors), a repeated largest
    # singular value (any unit vector of its subspace) and a relative gap of 1e-7 to the second
    Q1, _ = np.linalg.qr(rng.standard_normal((6, 6)) + 1j * rng.standard_normal((6, 6)))
    Q2, _ = np.linalg.qr(rng.standard_normal((9, 9)) + 1j * rng.standard_normal((9, 9)))
    T = np.zeros((3, 6, 9), complex)
    T[1] = Q1[:, :6] @ np.diag([2.0, 2.0, 1.0, 0.5, 0.1, 0.0]) @ Q2[:, :6].conj().T
    T[2] = Q1[:, :6] @ np.diag([2.0, 2.0 * (1 - 1e-7), 1.0, 0.5, 0.1, 0.0]) @ Q2[:, :6].conj().T
    s1, u1, v1 = hs._top_singular_triplet(T)
    np.testing.assert_allclose(s1, [0.0, 2.0, 2.0], rtol=1e-14, atol=0)
    assert np.all(u1[0] == 0) and np.all(v1[0] == 0)
    np.testing.assert_allclose(np.einsum("wpq,wq->wp", T[1:], v1[1:]), 2.0 * u1[1:], atol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(u1[1:], axis=1), 1.0, rtol=1e-12)
    # gap 1e-7 vs the shift 1e-12: the second singular vector is damped by ~1e-5 in one step
    assert abs(np.vdot(Q2[:, 0], v1[2])) > 1 - 1e-8


def test_top_singular_triplet_falls_back_on_eigh(monkeypatch):
    """If the inverse-iteration solve fails, the triplet comes from eigh: same values, same
    vectors up to phase."""
    hs = sys.modules["synthesis.hinfstruct"]
    rng = np.random.default_rng(1)
    T = rng.standard_normal((5, 3, 4)) + 1j * rng.standard_normal((5, 3, 4))
    s_ref, u_ref, _ = hs._top_singular_triplet(T)

    def singular(*args, **kw):
        raise np.linalg.LinAlgError("singular matrix")

    monkeypatch.setattr(np.linalg, "solve", singular)
    s1, u1, _ = hs._top_singular_triplet(T)
    np.testing.assert_allclose(s1, s_ref, rtol=1e-14)
    np.testing.assert_allclose(np.abs(np.einsum("wi,wi->w", u1.conj(), u_ref)), 1.0, rtol=1e-12)


def test_refinement_frequencies_cluster_dc_and_infinity():
    hs = sys.modules["synthesis.hinfstruct"]
    w = hs._refinement_frequencies([2.0, np.inf, 0.0, np.nan])
    expected = [2.0] + [2.0 * (1 + sg * r) for r in hs._CLUSTER for sg in (-1, 1)] + [np.inf, 0.0]
    np.testing.assert_allclose(w, expected, rtol=1e-15)


def test_warm_start_multipliers_map_to_the_refined_grid():
    """Old grid points keep their multipliers (new points get 0, so the sigma multipliers still
    sum to the old total, which stationarity in gamma fixes to 1 whatever the scale); those of
    the abscissa and of the gain bounds scale as 1/g_scale."""
    hs = sys.modules["synthesis.hinfstruct"]
    old = np.array([0.1, 1.0, 10.0])
    lam = np.array([[0.2, 0.5, 0.3]])
    warm = hs._Warm(old, lam, np.array([0.7]), np.array([1.0, -2.0, 0.0]), g_scale=2.0)
    new = np.array([0.1, 0.5, 1.0, 3.0, 10.0])
    lam_g, lam_x = warm.multipliers(new, g_scale=4.0)
    np.testing.assert_allclose(lam_g, [0.2, 0.0, 0.5, 0.0, 0.3, 0.35])
    np.testing.assert_allclose(lam_x, [0.5, -1.0, 0.0])
