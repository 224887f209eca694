"""The compiled modal kernel of ``synthesis.hinfstruct`` (``_kernel``) against numpy.

Oracles: numpy's SVD of ``T(j w) = D + C_m diag(1/(j w - lambda)) B_m`` built by hand here (an
independent construction: no code of the evaluator), central differences in ``log w`` for the
slope, and the tuner's own numpy path (``SYNTHESIS_KERNEL=numpy`` in effect) for a whole design.

Tolerances: the kernel computes the largest eigenvalue of the Gram matrix by cyclic Jacobi
rotations (closed forms for 1 and 2 channels), accurate to a few ulps of that eigenvalue, and
sigma is its square root: 1e-12 relative leaves a factor of ~5000 over the ulp level for the
sums of up to 60 modal terms drawn here. The slope's oracle is a central difference with step
``h = 1e-5`` in ``log w``: truncation ``h^2 |sigma'''| / 6`` and rounding ``eps sigma / h`` are both
below 1e-8 of ``sigma`` for these smooth, well-separated responses (poles at least 0.05 from the
imaginary axis), so 1e-6 relative to ``sigma`` (plus the same absolute) bounds the error with
room. A whole design with and without the kernel follows the same iterations on round-off-level
differences, so its certified gammas agree within the certification tolerance.
"""
from __future__ import annotations

import numpy as np
import pytest

from synthesis.hinfstruct import _kernel

kern = _kernel.kernel()
needs_kernel = pytest.mark.skipif(kern is None, reason="no working C compiler (or SYNTHESIS_KERNEL=numpy): "
                                                       "the tuner uses numpy, which the other tests cover")


def _system(rng, n, nz, nw):
    lam = -rng.uniform(0.05, 5.0, n) + 1j * rng.uniform(-30.0, 30.0, n)
    Cm = rng.standard_normal((nz, n)) + 1j * rng.standard_normal((nz, n))
    Bm = rng.standard_normal((n, nw)) + 1j * rng.standard_normal((n, nw))
    D = 0.3 * rng.standard_normal((nz, nw))
    return lam, Cm, Bm, D


def _sigma_numpy(lam, Cm, Bm, D, w):
    out = np.empty(w.size)
    for i, wi in enumerate(w):
        T = D.astype(complex) if not np.isfinite(wi) else D + (Cm / (1j * wi - lam)) @ Bm
        out[i] = np.linalg.svd(T, compute_uv=False)[0]
    return out


SIZES = [(1, 1, 1), (4, 1, 3), (6, 2, 2), (10, 3, 2), (20, 2, 5), (30, 5, 4), (60, 8, 8), (12, 7, 1)]


@needs_kernel
@pytest.mark.parametrize("n,nz,nw", SIZES)
def test_sigma_equals_numpy_svd(n, nz, nw):
    rng = np.random.default_rng(1000 * n + 10 * nz + nw)
    lam, Cm, Bm, D = _system(rng, n, nz, nw)
    w = np.concatenate([[0.0], np.logspace(-2, 3, 200), [np.inf]])
    ops = kern.prepare(lam, Cm, Bm, D)
    np.testing.assert_allclose(kern.sigma(ops, w), _sigma_numpy(lam, Cm, Bm, D, w), rtol=1e-12, atol=0)


@needs_kernel
@pytest.mark.parametrize("n,nz,nw", SIZES)
def test_slope_equals_a_central_difference(n, nz, nw):
    rng = np.random.default_rng(7 + n * nz * nw)
    lam, Cm, Bm, D = _system(rng, n, nz, nw)
    lw = np.log(np.logspace(-1.5, 2.5, 40))
    ops = kern.prepare(lam, Cm, Bm, D)
    s, ds = kern.slope(ops, lw)
    np.testing.assert_allclose(s, _sigma_numpy(lam, Cm, Bm, D, np.exp(lw)), rtol=1e-12)
    h = 1e-5
    fd = (_sigma_numpy(lam, Cm, Bm, D, np.exp(lw + h)) - _sigma_numpy(lam, Cm, Bm, D, np.exp(lw - h))) / (2 * h)
    # the slope of sigma_max exists where the top singular value is simple: skip near-ties
    sv = np.array([np.linalg.svd(D + (Cm / (1j * np.exp(x) - lam)) @ Bm, compute_uv=False) for x in lw])
    simple = (sv[:, 0] - sv[:, 1]) > 1e-3 * sv[:, 0] if sv.shape[1] > 1 else np.ones(lw.size, bool)
    assert simple.sum() >= 20
    np.testing.assert_allclose(ds[simple], fd[simple], rtol=1e-6, atol=1e-6 * float(np.max(s)))


@needs_kernel
def test_sizes_beyond_the_kernel_are_refused_not_computed():
    assert not kern.fits(10, 9, 9)
    assert kern.fits(10, 9, 3) and not kern.fits(10, 9, 4, grid=True)
    lam, Cm, Bm, D = _system(np.random.default_rng(0), 4, 9, 9)
    with pytest.raises(ValueError, match="sizes out of range"):
        kern.sigma(kern.prepare(lam, Cm, Bm, D), np.array([1.0]))


@needs_kernel
def test_a_design_with_the_kernel_equals_the_numpy_design(monkeypatch):
    """The whole tuner with and without the kernel: the same certified gamma (within the
    certification tolerance) and gains, on a 4-state plant with a two-channel performance output."""
    import control

    from synthesis import hinfstruct
    from synthesis.hinfstruct import _evaluation

    rng = np.random.default_rng(3)
    A = np.array([[0.0, 1.0, 0.0, 0.0], [2.0, -0.2, 1.0, 0.0], [0.0, 0.0, -1.0, 4.0], [0.0, 0.0, -4.0, -1.0]])
    B = rng.standard_normal((4, 3))
    B[:, 2] = [0.0, 1.0, 0.0, 0.5]  # the control input
    C = np.vstack([rng.standard_normal((2, 4)), np.eye(4)[:2]])
    D = np.zeros((4, 3))
    D[0, 2] = 0.1
    P = control.ss(A, B, C, D)
    with_kernel = hinfstruct(P, nmeas=2, ncon=1, starts=3, seed=0)
    monkeypatch.setattr(_evaluation, "_modal_kernel", lambda: None)
    plain = hinfstruct(P, nmeas=2, ncon=1, starts=3, seed=0)
    assert with_kernel.success and plain.success
    assert with_kernel.gamma == pytest.approx(plain.gamma, rel=2e-4)
    np.testing.assert_allclose(with_kernel.K, plain.K, rtol=1e-3, atol=1e-6)
