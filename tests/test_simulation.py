"""Closed-loop nonlinear simulator: oracles first (exact discretisation, identities), then
agreement between methods, then behaviour (saturation, notch, divergence, batch, resume).

The baseline schedule lives in another module; these tests use
:func:`vegasim.simulation.pole_placement_schedule` (rigid poles at 2.5 rad/s, notch on mode 1).
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import scipy.linalg

import vegasim
from vegasim.controller import ControllerPoint, GainSchedule, discrete_law, pole_placement_schedule
from vegasim.environment.wind import WindError
from vegasim.plant import actuator_parameters, delay_value
from vegasim.sim import CaseRecord, _flight as S, read_records, run_batch

T = 0.04  # 25 Hz


@pytest.fixture(scope="module")
def sched(mission):
    return pole_placement_schedule(mission)


# ---------------------------------------------------------------- controller discretisation

def test_controller_coefficients_equal_discrete_law():
    """The DF2T coefficients realise exactly discrete_law(pt, T) (Tustin, prewarped notch/low-pass)."""
    pt = ControllerPoint(50.0, 1.3, 0.4, -5e-4, -2e-3, v_ng=900.0, h1_wz=0.8, h1_wp=2.0, notch_w=18.0,
                         notch_zn=0.03, notch_zd=0.4, lp_w=40.0, lp_zeta=0.6)
    tab = np.array([[getattr(pt, c) for c in ("Kp", "Kd", "Kz", "Kzd", "h1_wz", "h1_wp", "notch_w", "notch_zn",
                                               "notch_zd", "lp_w", "lp_zeta")]])
    c = S.controller_coefficients(tab, T)[0]
    w = np.array([0.3, 2.0, 10.0, 18.0, 40.0, 70.0])
    z = np.exp(1j * w * T)
    h1 = (c[4] + c[5] / z) / (1 + c[6] / z)
    h3 = (c[7] + c[8] / z + c[9] / z**2) / (1 + c[10] / z + c[11] / z**2)
    h4 = (c[12] + c[13] / z + c[14] / z**2) / (1 + c[15] / z + c[16] / z**2)
    mine = np.stack([c[0] * h1, c[1] + 0 * z, c[2] + 0 * z, c[3] + 0 * z]) * h3 * h4
    ref = discrete_law(pt, T)(z)[0]  # (4 inputs, n_w)
    err = np.max(np.abs(mine - ref) / np.abs(ref))
    assert err < 1e-10, err
    # disabled filters are the identity
    tab0 = tab.copy()
    tab0[0, 4:7] = [1.0, 1.0, 0.0]
    tab0[0, 9] = 0.0
    c0 = S.controller_coefficients(tab0, T)[0]
    assert np.allclose(c0[4:], [1, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0])


def test_parameters_are_the_models_params(mission):
    """p on the control grid equals the model's own params Function (p0 + sigma delta)."""
    delta = {"dTc": 0.7, "rho": -0.4, "disp_CN": 0.9, "omega_q": -0.6}
    su = S._setup(mission, pole_placement_schedule(mission), None, delta, 0, 2, T, 1.0, 60.0, None, 0.0, None)
    mdl = vegasim.build_model(2)
    for k in (0, 500, 1474):
        op = vegasim.operating_point(mission, float(su.t[k]), delta)
        p = np.asarray(mdl.params(op.p0, op.sigma, op.delta)).ravel()
        assert np.allclose(su.p[k], p, rtol=1e-12, atol=1e-9)


# ---------------------------------------------------------------- actuation chain

def _step_run(mission, amp, delta, n_sub=S.N_SUB, periods=40, k0=5):
    """Actuator step harness: Kp = 1e-9 and a noise step of amp/1e-9 on psi from period k0, so
    beta_c is the step (the launcher feedback contributes 1e-9 psi, negligible)."""
    su = S._setup(mission, pole_placement_schedule(mission), None, delta, 0, 2, T, 50.0, 50.0 + periods * T,
                  50.0, 0.0, None)
    law = np.zeros((1, su.law.shape[1]))  # one row: Kp = 1e-9, the other gains 0, H1 the identity, no
    law[:, 0] = 1e-9                       # notch, no low-pass, at every period
    law[:, 4:6] = 1.0
    noise = np.zeros_like(su.noise)
    noise[k0:, 0] = amp / 1e-9
    su = dataclasses.replace(su, law_xp=np.zeros(1), law_fp=law, noise=noise)
    assert np.array_equal(su.law, np.repeat(law, len(su.noise), axis=0))
    X, O, _ = S._run_kernel(su, 2, T, n_sub, "auto", S.DIVERGENCE_LIMITS)
    return su, X[:, 8], X[:, 9], O[:, 6]


@pytest.mark.parametrize("tau_flag", [-1.0, 0.0, 0.35, 1.0])
def test_delay_is_exact(mission, tau_flag):
    """beta follows the analytic actuator step response started exactly at t_k0 + tau.

    tau = 29, 39, 42.5, 49 ms (the last one beyond one control period). With the switch on a
    sub-step node the error is the RK4 error alone: 4th order, so halving the sub-step divides
    it by about 16 (a switch inside a sub-step would give first order)."""
    delta = {"tau": tau_flag}
    amp = math.radians(0.01)  # far below the rate limit: linear actuator
    tau = delay_value(mission, delta)
    wn, zeta = actuator_parameters(mission, delta)

    def step(t):
        wd = wn * math.sqrt(1 - zeta**2)
        t = np.maximum(t, 0.0)
        return amp * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))

    errs = []
    for n_sub in (4, 8):
        su, beta, _, bc = _step_run(mission, amp, delta, n_sub=n_sub)
        assert np.allclose(bc[5:], amp, rtol=1e-6) and np.all(np.abs(bc[:5]) < 1e-12)
        tt = su.t[:len(beta)] - su.t[5] - tau
        errs.append(np.max(np.abs(beta - step(tt))))
    tol = 2e-4 * amp  # measured 0.5-0.8e-4 amp at 5 ms sub-steps
    assert errs[1] < tol, errs[1] / tol
    assert 10.0 < errs[0] / errs[1] < 25.0, errs
    # the test resolves the delay: a 1 ms error would be 60x the tolerance
    assert np.max(np.abs(step(tt + 1e-3) - step(tt))) > 50 * tol


def test_saturations_act(mission):
    """A 10 deg step: beta stops at max_deflection, |beta_dot| is clamped at max_rate and reaches it."""
    bmax, rmax = mission.value("tvc", "max_deflection"), mission.value("tvc", "max_rate")
    _, beta, bdot, bc = _step_run(mission, math.radians(10.0), {}, periods=60)
    assert np.max(bc) > 1.7 * bmax
    assert np.max(beta) <= bmax * (1 + 1e-12)
    assert np.max(np.abs(bdot)) <= rmax * (1 + 1e-12)
    assert np.max(np.abs(bdot)) == pytest.approx(rmax, rel=1e-9)  # rate limited on the way
    assert beta[-1] == pytest.approx(bmax, rel=1e-6)
    # rise time set by the rate limit: bmax/rmax = 0.285 s at least
    k_hit = np.argmax(beta >= bmax * (1 - 1e-9))
    assert (k_hit - 5) * T >= bmax / rmax


# ---------------------------------------------------------------- against the linear model

def _linear_reference(mission, sched, t_f, x0, n):
    """Exactly discretised linear closed loop: eq. 16 plant + linear TVC actuator, true delay
    split at tau_f, discrete_law at v_ng(t_f) (python-control), ZOH."""
    G = vegasim.linearise(mission, t_f)
    op = vegasim.operating_point(mission, t_f)
    wn, zeta = actuator_parameters(mission)
    nx = G.nstates
    A, B, C = G.A, G.B, G.C
    Ac = np.zeros((nx + 2, nx + 2))
    Bc = np.zeros((nx + 2, 1))
    Ac[:nx, :nx] = A
    Ac[nx, nx + 1] = 1.0
    row = np.array([-wn**2, -2 * zeta * wn])  # beta_ddot = wn^2 (u - beta) - 2 zeta wn beta_dot
    Ac[nx + 1, nx:] = row
    Bc[nx + 1, 0] = wn**2
    Ac[:nx, nx] += B[:, 0] + B[:, 1] * row[0]
    Ac[:nx, nx + 1] += B[:, 1] * row[1]
    Bc[:nx, 0] = B[:, 1] * wn**2

    def zoh(h):
        M = np.zeros((nx + 3, nx + 3))
        M[:nx + 2, :nx + 2], M[:nx + 2, nx + 2:] = Ac * h, Bc * h
        E = scipy.linalg.expm(M)
        return E[:nx + 2, :nx + 2], E[:nx + 2, nx + 2:]

    tau = delay_value(mission)
    nd = int(tau // T)
    tf_ = tau - nd * T
    P1, G1 = zoh(tf_)
    P2, G2 = zoh(T - tf_)
    K = discrete_law(sched.at(op.v_ng), T)
    xc = np.zeros(K.nstates)
    x = np.concatenate([x0, [0.0, 0.0]])
    buf = np.zeros(nd + 2)
    xs = []
    for _ in range(n):
        xs.append(x.copy())
        e = C[1:5] @ x[:nx]
        u = float((K.C @ xc + K.D @ e)[0])
        xc = K.A @ xc + K.B @ e
        buf = np.concatenate([[u], buf[:-1]])
        x = P2 @ (P1 @ x + G1[:, 0] * buf[nd + 1]) + G2[:, 0] * buf[nd]
    return np.array(xs)


def test_small_perturbation_matches_linear_model(mission, sched):
    """Frozen t = 50 s, psi0 = 0.05 deg, no wind/noise: nonlinear RK4 flight = linear model.

    Tolerance 0.2 % of the peak of each signal: the nonlinearities (trigonometry, local dynamic
    pressure, beta_dot^2) are second order, relative size ~psi0 ~ 1e-3 rad; RK4 (10 ms) on the
    actuator ~1e-3 of a step (test_delay_is_exact). Measured: 3e-5 (psi) to 4e-4 (beta)."""
    t_f, n = 50.0, 125  # 5 s
    x0 = np.zeros(8)
    x0[2] = math.radians(0.05)
    r = S.simulate(mission, sched, t0=t_f, t_end=t_f + n * T, freeze_t=t_f, noise=0.0, x0=x0, seed=None)
    ref = _linear_reference(mission, sched, t_f, x0, n)
    h = r.history
    assert len(h) == n
    for col, j in (("psi", 2), ("psi_dot", 3), ("z_dot", 1), ("beta", 8), ("q1", 4)):
        peak = np.max(np.abs(ref[:, j]))
        err = np.max(np.abs(h[col].to_numpy() - ref[:, j])) / (2e-3 * peak)
        assert err < 1.0, (col, err)
    # the response is a real closed-loop transient (not a trivially zero comparison)
    assert np.max(np.abs(ref[:, 8])) > 1e-5


def test_sub_step_converged(mission, sched):
    """Halving the sub-step (10 -> 5 ms) changes the metrics by < 0.5 % (dispersed, turbulent, max Q)."""
    kw = dict(wind="kourou-strong-10.5km+moderate", seed=4, t0=35.0, t_end=60.0,
              delta={"dTc": 0.5, "disp_CN": 0.8, "unc_xcp": 0.7, "omega_q": -0.6, "tau": 0.9, "TVC": -0.7})
    a = S.simulate(mission, sched, **kw).metrics
    b = S.simulate(mission, sched, dt=T / (2 * S.N_SUB), **kw).metrics
    for k in a:
        if k.endswith(("_inf", "_rms")):
            assert abs(a[k] - b[k]) <= 5e-3 * abs(b[k]), (k, a[k], b[k])


def test_scipy_peer_agrees(mission, sched):
    """The solve_ivp peer (same Functions, same loop, RK45 rtol 1e-7) agrees with the compiled kernel.

    Tolerance 0.5 % of the peak: the kernel's RK4 at 10 ms has ~1.3e-3 relative error on the
    actuator (see test_delay_is_exact), the rest of the loop is identical arithmetic."""
    kw = dict(wind="moderate", seed=2, t0=48.0, t_end=50.0, delta={"tau": 0.5, "disp_CN": 0.5})
    a = S.simulate(mission, sched, **kw)
    b = S.simulate(mission, sched, backend="scipy", **kw)
    assert b.options["backend"] == "scipy"
    for c in ("psi", "z_dot", "beta", "q1"):
        x, y = a.history[c].to_numpy(), b.history[c].to_numpy()
        assert np.max(np.abs(x - y)) < 5e-3 * np.max(np.abs(y)), c


def test_compiled_kernel_equals_casadi_vm(mission, sched):
    """The code-generated C kernel and the CasADi VM evaluate the same graph (the lane kernel
    against the scalar one: tests/test_lanes.py)."""
    kw = dict(wind="severe", seed=7, t0=45.0, t_end=47.0, delta={"tau": 1.0, "TVC": -1.0, "omega_q": 1.0})
    a = S.simulate(mission, sched, backend="c", **kw)
    b = S.simulate(mission, sched, backend="vm", **kw)
    assert a.options["backend"] == "c" and b.options["backend"] == "vm"
    cols = ["psi", "z", "z_dot", "beta", "beta_c", "q1", "q2", "Qalpha"]
    assert np.allclose(a.history[cols].to_numpy(), b.history[cols].to_numpy(), rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------------- closed-loop behaviour

def test_notch_attenuates_mode_1(mission):
    """Frozen t = 20 s, moderate turbulence: the notch cuts the q1 RMS.

    The low-pass sits at 40 rad/s (the loop is stable at 20 s with it), above mode 1, so that
    the notch's own effect is measured. Measured ratio 0.69 with the FE beam modes (omega_1
    21.9 rad/s, 1 % damping: a resonant amplification 1/(2 zeta) = 50): q1 keeps the
    quasi-static part of its response to the TVC (``T Psi_pvp beta / omega_1^2``), which no
    notch removes; the former uniform-beam data with 0.5 % damping gave 1/8. The bound asserts
    the direction with margin for the data."""
    kw = dict(wind="moderate", seed=1, freeze_t=20.0, t0=20.0, t_end=26.0)
    rms = {}
    for notch in (True, False):
        h = S.simulate(mission, pole_placement_schedule(mission, notch=notch, lp_w=40.0), **kw).history
        rms[notch] = np.sqrt(np.mean(h.q1[h.t > 22.0] ** 2))
    assert rms[True] < 0.85 * rms[False], rms


def test_full_flight_result(mission, sched):
    r = vegasim.simulate(mission, sched, wind="kourou-strong-10.5km+moderate", seed=3, delta={"rho": 0.5})
    assert isinstance(r, vegasim.FlightResult) and r.status == "ok"
    assert r.t_end == pytest.approx(mission.burn_time)
    for c in ("t", "mach", "Q", "alpha", "Qalpha", "beta", "beta_c", "psi", "psi_e", "z", "z_dot", "q1", "q2", "v_w"):
        assert c in r.history.columns
    assert r.history["t"].iloc[0] == S.T_START
    for k in ("Qalpha", "beta", "psi_e", "z", "z_dot"):
        assert r.metrics[f"{k}_inf"] >= r.metrics[f"{k}_rms"] > 0
    assert r.metrics["z_ok"] and r.metrics["beta_ok"] and isinstance(r.metrics["qalpha_ok"], bool)
    # the margin is the flight's smallest relative distance to the envelope, and qalpha_ok says
    # it is positive (an identity on the history; its value depends on the VEGA data and wind)
    h = r.history
    margin = float(np.min((h["qalpha_max"] - h["Qalpha"].abs()) / h["qalpha_max"]))
    assert r.metrics["qalpha_margin"] == pytest.approx(margin, rel=1e-12) and margin < 1
    assert r.metrics["qalpha_ok"] == (margin > 0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.status = "x"
    json.dumps(r.inputs())  # reproducible record
    # same inputs -> same flight; another seed -> another flight
    r2 = vegasim.simulate(mission, sched, wind="kourou-strong-10.5km+moderate", seed=3, delta={"rho": 0.5})
    assert r2.history.equals(r.history)
    r3 = vegasim.simulate(mission, sched, wind="kourou-strong-10.5km+moderate", seed=4, delta={"rho": 0.5})
    assert r3.metrics["psi_e_rms"] != r.metrics["psi_e_rms"]


def test_sensor_noise_levels(mission, sched):
    h = S.simulate(mission, sched, seed=5, t_end=40.0).history
    for c, s in zip(("psi_e", "psi_dot_e", "z_e", "z_dot_e"), vegasim.sim.NOISE_STD):
        d = h[c + "_meas"] - h[c]
        assert d.std() == pytest.approx(s, rel=0.06) and abs(d.mean()) < 0.1 * s


def _unstable(sched):
    return GainSchedule("unstable", tuple(dataclasses.replace(p, Kp=-p.Kp) for p in sched.points))


def test_divergence_is_reported(mission, sched):
    r = S.simulate(mission, _unstable(sched), t_end=30.0)
    assert r.status == "diverged" and r.t_end < 30.0
    assert r.history["t"].iloc[-1] == pytest.approx(r.t_end)
    assert not r.metrics["z_ok"] and not r.metrics["qalpha_ok"]


def test_bad_wind_file(mission, sched, tmp_path):
    p = tmp_path / "gusty.csv"
    p.write_text("altitude_m,speed_mps\n0,0\n1000,abc\n")
    with pytest.raises(WindError) as ei:
        S.simulate(mission, sched, wind=str(p), t_end=2.0)
    msg = str(ei.value)
    assert str(p) in msg and ":3:" in msg and "\n" not in msg


# ---------------------------------------------------------------- batches

def test_batch_order_seeds_errors_and_resume(mission, sched, tmp_path):
    cases = [{"delta": {"rho": 0.3 * i - 0.6}, "wind": "moderate", "seed": 10 + i, "t0": 40.0, "t_end": 44.0}
             for i in range(5)]
    cases.insert(2, {"t0": 40.0, "t_end": 200.0, "delta": {"rho": 0.5}})         # fails when run: error record
    cases.insert(4, {"t0": 40.0, "t_end": 60.0, "x0": [0, 0, 0.3, 0, 0, 0, 0, 0]})  # diverges
    out = tmp_path / "camp"
    res = run_batch(mission, cases, controller=sched, workers=2, progress=False,
                    out=out, chunk=1)
    assert len(res) == len(cases)
    assert res[2].status == "error" and "outside the ascent" in res[2].error
    assert res[4].status == "diverged"
    for i in (0, 1, 3, 5, 6):  # order and reproducibility: equal to a serial run with the same seed
        c = {k: v for k, v in cases[i].items()}
        ref = S.simulate(mission, sched, **c)
        assert res[i].status == "ok" and res[i].metrics == ref.metrics
    assert res[0].metrics != res[1].metrics
    recs = read_records(out)
    assert len(recs) == len(cases) and all("seed" in r["inputs"] for r in recs if r["status"] != "error")
    # crash: drop the last two records (one truncated mid-line) and resume
    lines = (out / "runs.jsonl").read_text().splitlines()
    kept = [ln for ln in lines if json.loads(ln)["index"] not in (5, 6)]
    (out / "runs.jsonl").write_text("\n".join(kept) + "\n" + '{"index": 6, "tru')
    res2 = run_batch(mission, cases, controller=sched, workers=2, progress=False, out=out)
    assert isinstance(res2[0], CaseRecord) and res2[0].metrics == res[0].metrics
    assert isinstance(res2[5], vegasim.FlightResult) and isinstance(res2[6], vegasim.FlightResult)
    assert res2[5].metrics == res[5].metrics and res2[6].metrics == res[6].metrics
    assert res2[2].status == "error"  # failed cases are retried (and fail again)


def test_baseline_nominal_flight_meets_table2(mission):
    pytest.importorskip("vegasim.baseline")
    r = vegasim.simulate(mission, "baseline", wind="kourou-strong-10.5km+moderate", seed=0)
    assert r.status == "ok" and r.controller == "baseline"
    assert all(r.metrics[k] for k in ("z_ok", "z_dot_ok", "beta_ok", "qalpha_ok")), r.metrics


@pytest.mark.slow
def test_batch_on_dask_client(mission, sched):
    distributed = pytest.importorskip("dask.distributed")
    cases = [{"seed": i, "wind": "moderate", "t0": 40.0, "t_end": 43.0} for i in range(4)]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cl, distributed.Client(cl) as client:
        res = run_batch(mission, cases, controller=sched, progress=False, client=client)
    ref = run_batch(mission, cases, controller=sched, workers=1, progress=False)
    assert [r.metrics for r in res] == [r.metrics for r in ref]


def test_cli_simulate(mission, sched, tmp_path, capsys):
    from vegasim import cli

    csv = tmp_path / "pp.csv"
    sched.to_csv(csv)
    rc = cli.main(["simulate", "--controller", str(csv), "--wind", "kourou-strong-10.5km+light", "--seed", "2",
                   "--delta", "rho=0.5", "tau=1", "--t-end", "20", "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert rc == 0 and "Table 2" in out
    for f in ("history.csv", "qalpha_mach.png", "beta_t.png"):
        assert (tmp_path / "o" / f).stat().st_size > 0
    rc = cli.main(["simulate", "--controller", str(csv), "--wind", str(tmp_path / "nope.csv"), "--t-end", "2",
                   "--out", str(tmp_path / "o")])
    assert rc == 2 and "nope.csv" in capsys.readouterr().err
