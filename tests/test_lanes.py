"""The lane kernel (several flights in lockstep on SIMD lanes, :mod:`vegasim.sim._lanes`).

Oracles by strength:

1. the generator's translation of every SX operation against CasADi's own evaluation of the same
   Function: arithmetic, comparisons, logic and selects bit for bit; the libmvec transcendentals
   within their documented 4 ulp;
2. determinism: a flight gives the same bits alone (``simulate``), in any lane, beside any
   other flights (shorter, longer, diverging), in any group and in a campaign;
3. agreement of two methods: the lane kernel against the scalar kernel (libm) on dispersed flights.

Skipped where the machine has no lane kernel (not x86-64 Linux with glibc >= 2.35, no compiler).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from vegasim.controller import pole_placement_schedule
from vegasim.mission import FLAGS
from vegasim.sim import _flight as S
from vegasim.sim._kernel import controller_coefficients
from vegasim.sim import _lanes

T = 0.04


def _have_lanes() -> bool:
    return _lanes.lane_kernel(2, T, 4) is not None


needs_lanes = pytest.mark.skipif(not _have_lanes(), reason="no lane kernel on this machine (vegasim.sim._lanes)")


@pytest.fixture(scope="module")
def sched(mission):
    return pole_placement_schedule(mission)


# ---------------------------------------------------------------- the generator, op by op

def _all_ops_function():
    """One SX Function with every operation the generator translates (and the ones CasADi
    builds from them: if_else is two if_else_zero and an add)."""
    x, y, z = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("z")
    outs = [x + y, x - y, x * y, x / y, -x, 2 * x, x**2, x < y, x <= y, x == y, x != y, ca.logic_not(x < y),
            ca.logic_and(x < y, y < z), ca.logic_or(x < y, y < z), ca.if_else(x < y, z, y / x),
            ca.fmin(x, y), ca.fmax(x, y), ca.fabs(x), ca.sqrt(ca.fabs(y)), ca.sin(x), ca.cos(x), ca.exp(x / 10),
            ca.log(ca.fabs(y) + 1), ca.tan(x / 4), ca.tanh(x), ca.atan(y), ca.asin(z / 10), ca.acos(z / 10),
            ca.atan2(x, y), ca.fabs(y) ** z, 3.25 * x]
    return ca.Function("allops", [ca.vertcat(x, y, z)], [ca.vertcat(*outs)]), len(outs)


_EXACT = 18  # the first outputs are arithmetic, comparisons, logic and selects: bit for bit


def _compile_source(tmp_path, src: str, isa: str):
    import ctypes
    import shutil
    import subprocess

    cc = shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    c = tmp_path / "f.c"
    c.write_text(src)
    so = tmp_path / "f.so"
    flags = _lanes._ISAS[isa][3].split()
    r = subprocess.run([cc, *_lanes._CFLAGS.split(), *flags, "-fPIC", "-shared", str(c), "-o", str(so), "-lmvec",
                        "-lm"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return ctypes.CDLL(str(so))


@needs_lanes
def test_every_operation_matches_casadi(tmp_path):
    import ctypes

    isa = _lanes.vector_isa()
    _need, letter, L, _flags = _lanes._ISAS[isa]
    f, nout = _all_ops_function()
    src = _lanes.lane_source(f, "allops", L, letter)
    src += f"void run(const double* x, double* o) {{ allops(x, o); }}\n"
    lib = _compile_source(tmp_path, src, isa)
    lib.run.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    rng = np.random.default_rng(3)
    for trial in range(50):
        X = rng.uniform(-3, 3, (3, L))
        if trial % 5 == 0:  # ties and signed zeros for the comparisons, fmin/fmax and fabs
            X[1] = X[0]
            X[0, 0], X[1, 0] = -0.0, 0.0
        X = np.ascontiguousarray(X)
        O = np.zeros((nout, L))
        lib.run(X.ctypes.data, O.ctypes.data)
        ref = np.column_stack([np.asarray(f(X[:, lane])).ravel() for lane in range(L)])
        exact, approx = slice(0, _EXACT), slice(_EXACT, nout)
        same = (O[exact] == ref[exact]) | (np.isnan(O[exact]) & np.isnan(ref[exact]))
        assert same.all(), np.argwhere(~same)
        # libmvec: at most 4 ulp (glibc manual, "Errors in Math Functions"); sqrt is exact
        a, r = O[approx], ref[approx]
        with np.errstate(invalid="ignore"):
            err = np.abs(a - r)
        ulp = np.spacing(np.abs(r))
        ok = (err <= 4 * ulp) | (a == r) | (np.isnan(a) & np.isnan(r))
        assert ok.all(), (np.argwhere(~ok), err[~ok], ulp[~ok])


@needs_lanes
def test_if_else_does_not_leak_a_nan_from_the_unused_arm(tmp_path):
    """if_else(c, x, y) with a NaN in the arm not taken is the other arm (bitwise select), as the
    scalar code's ternary."""
    import ctypes

    isa = _lanes.vector_isa()
    _need, letter, L, _flags = _lanes._ISAS[isa]
    a = ca.SX.sym("a", 2)
    f = ca.Function("sel", [a], [ca.if_else(a[0] > 0, a[1], 7.0), ca.fmin(a[0], 1.0)])
    src = _lanes.lane_source(f, "sel", L, letter) + "void run(const double* x, double* o, double* p) { sel(x, o, p); }\n"
    lib = _compile_source(tmp_path, src, isa)
    lib.run.argtypes = [ctypes.c_void_p] * 3
    X = np.ascontiguousarray(np.array([[1.0, -1.0] * (L // 2), [np.nan, np.nan] * (L // 2)]))
    O, P = np.zeros(L), np.zeros(L)
    lib.run(X.ctypes.data, O.ctypes.data, P.ctypes.data)
    assert np.isnan(O[0]) and O[1] == 7.0  # c true: the NaN arm (as CasADi); c false: 7, no NaN


def test_unsupported_operation_is_refused():
    x = ca.SX.sym("x")
    f = ca.Function("fl", [x], [ca.floor(x)])
    with pytest.raises(NotImplementedError, match="no lane translation"):
        _lanes.lane_source(f, "fl", 4, "d")


def test_simd_off_falls_back_to_the_scalar_kernel(mission, sched, monkeypatch):
    monkeypatch.setenv("VEGASIM_SIMD", "off")
    assert _lanes.vector_isa() is None and _lanes.lane_kernel(2, T, 4) is None
    r = S.simulate(mission, sched, t0=40.0, t_end=41.0)
    assert r.options["backend"] in ("c", "vm")
    with pytest.raises(RuntimeError, match="no lane kernel"):
        S.simulate(mission, sched, t0=40.0, t_end=41.0, backend="simd")
    res = S.simulate_many(mission, sched, [dict(t0=40.0, t_end=41.0)])
    assert res[0].metrics == r.metrics


def test_unknown_backend_is_refused(mission, sched):
    with pytest.raises(ValueError, match="backend must be one of"):
        S.simulate(mission, sched, t0=40.0, t_end=41.0, backend="gpu")


# ---------------------------------------------------------------- determinism

def _cases(n, seed=0, **kw):
    rng = np.random.default_rng(seed)
    return [dict(delta={f: float(rng.uniform(-1, 1)) for f in FLAGS}, wind="kourou-strong-10.5km+moderate",
                 seed=int(rng.integers(1 << 30)), **kw) for _ in range(n)]


@needs_lanes
def test_a_flight_is_the_same_in_any_lane_and_company(mission, sched):
    """simulate (one flight, the free lanes padded with its copies) equals its result in groups of
    other flights, at other lane positions, beside shorter and diverging flights: bit for bit."""
    base = _cases(6, t0=30.0, t_end=50.0)
    short = dict(base[0], t_end=36.0, seed=99)
    diverging = dict(t0=30.0, t_end=50.0, x0=[0, 0, 0.3, 0, 0, 0, 0, 0])
    alone = [S.simulate(mission, sched, _history=True, **c) for c in base]
    for order in (base, base[::-1], [short, diverging] + base, [diverging] + base[3:] + [short] + base[:3]):
        res = S.simulate_many(mission, sched, order, _history=True)
        for c, r in zip(order, res):
            if c in base:
                a = alone[base.index(c)]
                assert r.metrics == a.metrics and r.status == a.status
                assert r.history.equals(a.history)
            elif c is diverging:
                assert r.status == "diverged"
            else:
                assert r.status == "ok" and r.t_end == pytest.approx(36.0)
    assert S.simulate_many(mission, sched, [diverging])[0].metrics == S.simulate(mission, sched, **diverging).metrics


@needs_lanes
def test_campaign_rows_equal_simulate_whatever_the_workers(mission, sched):
    from vegasim.sim import run_batch

    cases = _cases(7, seed=5, t0=40.0, t_end=46.0)
    one = run_batch(mission, cases, controller=sched, workers=1, progress=False, chunk=3)
    two = run_batch(mission, cases, controller=sched, workers=2, progress=False, chunk=2)
    for c, a, b in zip(cases, one, two):
        ref = S.simulate(mission, sched, **c)
        assert a.metrics == ref.metrics == b.metrics
        assert a.options["backend"] == "simd"


def test_simulate_many_records_bad_cases_per_case(mission, sched):
    good = dict(t0=40.0, t_end=41.0)
    res = S.simulate_many(mission, sched, [good, dict(t0=40.0, t_end=200.0), dict(good, bogus=1), good])
    assert res[0].metrics == res[3].metrics == S.simulate(mission, sched, **good).metrics
    assert isinstance(res[1], ValueError) and "outside the ascent" in str(res[1])
    assert isinstance(res[2], TypeError) and "bogus" in str(res[2])


# ---------------------------------------------------------------- against the scalar kernel

@needs_lanes
def test_lane_kernel_agrees_with_the_scalar_kernel(mission):
    """Dispersed 110 s flights with turbulence and noise: the lane kernel (libmvec) against the
    scalar kernel (libm) on the same graph.

    The two differ by the transcendentals' last bits (libmvec <= 4 ulp, libm < 1), and the closed
    loop carries such differences along without growing them much: measured 1e-15 relative on the
    metrics and 1e-13 on the states (of their peak). The bound 1e-10 on the metrics leaves room for
    a flight whose saturation switches one sample apart, without hiding a real error (a wrong
    operation moves the metrics by far more than 1e-6)."""
    cases = _cases(8, seed=11)
    lanes = S.simulate_many(mission, "baseline", cases, _history=True)
    for c, a in zip(cases, lanes):
        b = S.simulate(mission, "baseline", backend="c", **c)
        assert a.options["backend"] == "simd" and b.options["backend"] == "c" and a.status == b.status == "ok"
        for k, v in b.metrics.items():
            if isinstance(v, float):
                assert a.metrics[k] == pytest.approx(v, rel=1e-10, abs=1e-300), k
        for col in ("psi", "z", "beta", "q1", "q2", "Qalpha"):
            x, y = a.history[col].to_numpy(), b.history[col].to_numpy()
            assert np.max(np.abs(x - y)) <= 1e-9 * np.max(np.abs(y)), col


# ---------------------------------------------------------------- the set-up's vectorised parts

def test_interp_rows_is_np_interp_per_column():
    rng = np.random.default_rng(0)
    xp = np.sort(rng.uniform(0, 100, 9))
    fp = rng.normal(size=(9, 11))
    x = np.concatenate([[-5.0, xp[0], xp[-1], 120.0], xp, rng.uniform(-10, 110, 500)])
    rows = S._interp_rows(x, xp, fp)
    ref = np.stack([np.interp(x, xp, fp[:, j]) for j in range(11)], axis=1)
    assert np.array_equal(rows, ref)
    assert np.array_equal(S._interp_rows(x, xp[:1], fp[:1]), np.repeat(fp[:1], len(x), axis=0))


def test_dispersed_parameters_in_rounds_equal_column_by_column(mission, sched):
    """p = p0 + sum_k sig_k delta_f(k), added in rounds, equals the column-by-column sum."""
    delta = {f: 0.37 * (i % 3 - 1) + 0.11 * i / len(FLAGS) for i, f in enumerate(FLAGS)}
    su = S._setup(mission, sched, None, delta, 0, 2, T, 1.0, 60.0, None, 0.0, None)
    g = S._grid(mission, 2, T, 1.0, 60.0, None)
    dvec = np.array([delta.get(f, 0.0) for f in FLAGS])
    p = g["p0"].copy()
    for k, (j, f) in enumerate(zip(g["sig_param"], g["sig_flag"])):
        p[:, j] += g["sig"][:, k] * dvec[f]
    assert np.array_equal(su.p, p)
    assert len(g["sig_rounds"]) >= 1 and sum(len(ks) for ks, _ in g["sig_rounds"]) == len(g["sig_param"])
    for j in range(p.shape[1]):  # the columns and elements the flight reads without forming p
        assert np.array_equal(su.column(j), p[:, j])
        assert S._p_value(g, su.dv, j, 777) == p[777, j]


def _echo_kernel(tmp_path, isa: str):
    """The lane driver around a step that outputs its input ``w`` (and keeps the state): what the
    driver forms for every period, to compare with what the scalar kernel is given."""
    from vegasim.plant import build_model
    from vegasim.sim._kernel import _N_LAW

    _need, letter, L, _flags = _lanes._ISAS[isa]
    npar = build_model(2).np
    nw = 2 * npar + 2 + 4 + _N_LAW
    X, w, c = ca.SX.sym("X", 3), ca.SX.sym("w", nw), ca.SX.sym("c", 2)
    step = ca.Function("echo_step", [X, w, c], [X + c[0], w])
    src = _lanes.lane_source(step, "echo_step", L, letter)
    src += _lanes._driver("echo_step", "echo", 3, npar, 4, _N_LAW, nw, 2)
    (tmp_path / "echo.c").write_text(src)
    _compile_source(tmp_path, src, isa)
    return _lanes.LaneKernel(tmp_path / "f.so", "echo", isa), npar


@needs_lanes
@pytest.mark.parametrize("group", ["shared", "mixed"])
def test_lane_driver_forms_the_scalar_kernels_inputs(tmp_path, mission, sched, group):
    """Every period's step input formed by the lane driver (p = p0 + sigma delta, the law
    interpolated in v_ng, wind, noise; the last period again, noiseless, past a flight's end)
    equals, bit for bit, the rows the scalar kernel is given (:attr:`_Setup.p`, ``.law``).
    "shared": one grid, every flight dispersed (the vector path); "mixed": a nominal flight, a
    shorter one and a frozen one beside dispersed ones (the lane-by-lane path)."""
    isa = _lanes.vector_isa()
    kern, npar = _echo_kernel(tmp_path, isa)
    L = kern.lanes
    rng = np.random.default_rng(4)
    specs = []
    for i in range(L):
        delta = {f: float(rng.uniform(-1, 1)) for f in FLAGS}
        spec = dict(delta=delta, seed=i, t0=30.0, t_end=42.0, freeze_t=None)
        if group == "mixed" and i == 0:
            spec["delta"] = {}
        if group == "mixed" and i == 1:
            spec["t_end"] = 37.0
        if group == "mixed" and i == 2 and L > 2:
            spec["freeze_t"] = 35.0
        specs.append(spec)
    sus = [S._setup(mission, sched, "kourou-strong-10.5km+severe", sp["delta"], sp["seed"], 2, T, sp["t0"],
                    sp["t_end"], sp["freeze_t"], 1.0, None) for sp in specs]
    npad = max(len(su.noise) for su in sus) + 7  # padding periods past every flight's end
    Xs = [np.zeros((npad + 1, 3)) for _ in sus]
    O = [np.zeros((npad, kern.nout)) for _ in sus]
    run = kern.bind(Xs, [S._lane_input(su) for su in sus], np.ascontiguousarray(np.ones((2, L))), O)
    run(0, 5)
    run(5, npad - 5)  # two calls: the second starts from a fresh input buffer
    for su, o, x in zip(sus, O, Xs):
        n = len(su.noise)
        k = np.minimum(np.arange(npad), n - 1)
        ref = np.concatenate([su.p[k], su.p[k + 1], su.v_w[k][:, None], su.v_w[k + 1][:, None],
                              np.where((np.arange(npad) < n)[:, None], su.noise[k], 0.0), su.law[k]], axis=1)
        assert np.array_equal(o, ref)
        assert np.array_equal(x[:, 0], np.arange(npad + 1.0))  # the state rows, chunk to chunk
    if group == "shared":
        assert all(su.dv is not None and su.grid is sus[0].grid for su in sus)
    else:
        assert sus[0].dv is None


def test_cached_wind_sampler_equals_a_fresh_sample(mission, sched):
    from vegasim.environment.wind import make_wind

    spec = "kourou-strong-10.5km+severe"
    a = S._setup(mission, sched, spec, {"dTc": 0.8}, 4, 2, T, 1.0, 60.0, None, 1.0, None)
    b = S._setup(mission, sched, spec, {"dTc": -0.8}, 4, 2, T, 1.0, 60.0, None, 1.0, None)
    for su in (a, b):
        ss, ww = np.random.SeedSequence(4).spawn(2)
        ref = make_wind(spec).sample(su.t, su.h, su.V, np.random.default_rng(ww))
        assert np.array_equal(su.v_w, ref)
    assert not np.array_equal(a.V, b.V) and not np.array_equal(a.v_w, b.v_w)  # the speed enters the Dryden pole


def _numpy_coefficients(tab, dt):
    """An independent numpy transcription of the Tustin discretisation (the kernel's own is SX)."""
    g = dict(zip(("Kp", "Kd", "Kz", "Kzd", "h1_wz", "h1_wp", "notch_w", "notch_zn", "notch_zd", "lp_w", "lp_zeta"),
                 np.asarray(tab, float).T))
    c = 2.0 / dt
    ident = g["h1_wz"] == g["h1_wp"]
    wz, wp = np.where(ident, 1.0, g["h1_wz"]), np.where(ident, 1.0, g["h1_wp"])
    h1 = [np.where(ident, 1.0, (c / wz + 1) / (c / wp + 1)), np.where(ident, 0.0, (1 - c / wz) / (c / wp + 1)),
          np.where(ident, 0.0, (1 - c / wp) / (c / wp + 1))]

    def biquad(n2, n1, n0, d1, d0, w):
        on = w > 0
        ws = np.where(on, w, 1.0)
        cw = np.where(on, ws / np.tan(ws * dt / 2), c)
        a0 = cw**2 + d1 * cw + d0
        vals = [(n2 * cw**2 + n1 * cw + n0) / a0, 2 * (n0 - n2 * cw**2) / a0, (n2 * cw**2 - n1 * cw + n0) / a0,
                2 * (d0 - cw**2) / a0, (cw**2 - d1 * cw + d0) / a0]
        return [np.where(on, v, o) for v, o in zip(vals, (1.0, 0.0, 0.0, 0.0, 0.0))]

    w3, w4 = g["notch_w"], g["lp_w"]
    h3 = biquad(1.0, 2 * g["notch_zn"] * w3, w3**2, 2 * g["notch_zd"] * w3, w3**2, w3)
    h4 = biquad(0.0, 0.0, w4**2, 2 * g["lp_zeta"] * w4, w4**2, w4)
    return np.column_stack([g["Kp"], g["Kd"], g["Kz"], g["Kzd"], *h1, *h3, *h4])


def test_kernel_discretisation_equals_a_numpy_transcription():
    """The law's coefficients the kernel computes (SX, every period) against an independent numpy
    transcription of the same formulas: equal to a few ulp (the two order the same operations
    differently in places, e.g. c^2 as a square)."""
    rng = np.random.default_rng(1)
    tab = rng.uniform(0.2, 30.0, (60, 11))
    tab[::4, 6] = 0.0  # notch off
    tab[1::5, 9] = 0.0  # low-pass off
    tab[2::3, 5] = tab[2::3, 4]  # H1 the identity
    a, b = controller_coefficients(tab, T), _numpy_coefficients(tab, T)
    assert np.allclose(a, b, rtol=1e-13, atol=1e-15)
    assert np.array_equal(a[::4, 7:12], np.tile([1.0, 0.0, 0.0, 0.0, 0.0], (15, 1)))
    assert np.array_equal(a[2::3, 4:7], np.tile([1.0, 0.0, 0.0], (20, 1)))


def test_controller_coefficients_rows_are_independent():
    """Rows with the filters on, off and H1 the identity, computed together, equal each row
    computed alone (the fast paths for all-on rows give the same numbers)."""
    rng = np.random.default_rng(1)
    tab = rng.uniform(0.2, 30.0, (40, 11))
    tab[::4, 6] = 0.0  # notch off
    tab[1::5, 9] = 0.0  # low-pass off
    tab[2::3, 5] = tab[2::3, 4]  # H1 identity
    all_rows = controller_coefficients(tab, T)
    for i in range(len(tab)):
        assert np.array_equal(all_rows[i], controller_coefficients(tab[i:i + 1], T)[0])
    assert math.isfinite(all_rows.sum())
