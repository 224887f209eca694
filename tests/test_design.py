"""Tests of the structured H-infinity design problem (synthesis.weights, vegasim.design)."""

from __future__ import annotations

import json
import math
import pathlib
import warnings

import control
import numpy as np
import pytest

import vegasim
from synthesis import hinf_norm, lft_lower
from synthesis.weights import RAD2DEG, ConstantWeight, ShapingWeight, db2mag, diag
from vegasim.design import (DISTURBANCES, ERRORS, DesignWeights, baseline_filters, baseline_h1, design_plant,
                            load_weights, save_weights, tune_point, unweighted_plant)

ROOT = pathlib.Path(__file__).resolve().parents[1]
LEGACY_WEIGHTS = ROOT / "missions" / "vv05-like" / "legacy_weights.json"
#: the gains the bundled legacy design tuned with those weights (vega tune --design legacy)
LEGACY_GAINS = ROOT / "results" / "tune" / "legacy" / "gains.csv"


@pytest.fixture(scope="module")
def m():
    return vegasim.load_mission("vv05-like")


def standin_gains(m, t):
    """Some stabilising gains for the structural checks (asymptotes hold for any): the baseline's."""
    g = vegasim.baseline_gains(m).set_index("t").loc[float(t)]
    return np.array([g.Kp, g.Kd, g.Kz, g.Kzd])


def _resp(sys, w):
    return np.asarray(sys(1j * w))


# ---------------------------------------------------------------- weights (analytic asymptotes)

def test_shaping_weight_asymptotes():
    W = ShapingWeight.from_db(w=20.0, l=2.0, h_db=-60.0)
    assert W.h == pytest.approx(1e-3)
    Wi = W.inverse_ss()
    # DC and HF levels of W and W^-1 (exact by construction)
    assert abs(_resp(W.ss(), 0.0)[()] if np.ndim(_resp(W.ss(), 0.0)) == 0 else _resp(W.ss(), 0.0)) == pytest.approx(RAD2DEG / 2.0)
    assert W.dc_gain == pytest.approx(RAD2DEG / 2.0) and W.hf_gain == pytest.approx(RAD2DEG * 1e3)
    assert abs(complex(_resp(W.ss(), 1e9))) == pytest.approx(RAD2DEG * 1e3, rel=1e-6)
    assert abs(complex(_resp(Wi, 1e-9))) * RAD2DEG == pytest.approx(2.0, rel=1e-9)
    assert abs(complex(_resp(Wi, 1e12))) * RAD2DEG == pytest.approx(1e-3, rel=1e-6)
    # |W^-1| crosses 1/g at the analytic crossover; W W^-1 = 1
    wc = W.crossover
    assert abs(complex(_resp(Wi, wc))) * RAD2DEG == pytest.approx(1.0, rel=1e-10)
    assert wc == pytest.approx(20.0 * math.sqrt(0.75 / (1 - 1e-6)))
    for w in (0.1, 3.0, 300.0):
        assert complex(_resp(W.ss(), w)) * complex(_resp(Wi, w)) == pytest.approx(1.0, rel=1e-10)
    # tf and ss agree
    assert complex(_resp(W.tf(), 7.0)) == pytest.approx(complex(_resp(W.ss(), 7.0)), rel=1e-12)


def test_weight_validation_and_diag():
    with pytest.raises(ValueError, match="ShapingWeight.h"):
        ShapingWeight(w=1.0, l=2.0, h=0.0)
    with pytest.raises(ValueError, match="ConstantWeight.gain"):
        ConstantWeight(-1.0)
    D = diag(ConstantWeight(2.0), ShapingWeight(30.0, 6.5, 1.5), np.eye(2))
    assert (D.ninputs, D.noutputs, D.nstates) == (4, 4, 1)
    H = _resp(D, 1.0)
    assert H[0, 0] == pytest.approx(2.0) and H[2, 2] == pytest.approx(1.0) and H[0, 1] == 0
    assert db2mag(-60) == pytest.approx(1e-3)
    with pytest.raises(ValueError, match="W_n"):
        DesignWeights(W_n=(1, 2, 3))
    with pytest.raises(ValueError, match="unknown weight"):
        DesignWeights.from_dict({"W_psic": 1.0, "bogus": 2.0})


def test_weights_json_roundtrip(tmp_path):
    w = {50.0: DesignWeights(W_psidc=1.7, h_u=1.2), 5.0: DesignWeights()}
    save_weights(tmp_path / "w.json", w, meta={"seed": 0})
    assert load_weights(tmp_path / "w.json") == w
    (tmp_path / "bad.json").write_text(json.dumps({"points": [{"t": 1.0, "weights": {"S_max": 0.5}}]}))
    with pytest.raises(ValueError, match="bad.json: point 0.*S_max"):
        load_weights(tmp_path / "bad.json")


# ---------------------------------------------------------------- generalised plant vs Table 3

@pytest.fixture(scope="module")
def plant50(m):
    return unweighted_plant(m, 50.0)


def test_plant_dimensions_and_names(m):
    P = design_plant(m, 50.0)
    assert P.ninputs == len(DISTURBANCES) + 1 and P.noutputs == len(ERRORS) + 4
    assert list(P.input_labels[:9]) == list(DISTURBANCES)
    Pw = design_plant(m, 50.0, wind="severe")
    assert Pw.nstates == P.nstates + 1
    with pytest.raises(ValueError, match="wind"):
        design_plant(m, 50.0, wind="gale")


def test_table3_asymptotes(m, plant50):
    """Closed loop with unit weights and the stand-in gains, our sign convention (errors measured
    minus commanded): at w -> 0 psi_e/psi_c = -1, z_ins/psi_c = Kp/Kz, z_ins/psi_dot_c = Kd/Kz,
    z_ins/z_c = 1, z_ins/z_dot_c = Kzd/Kz, beta_c/psi_c = 0; at w -> inf beta_c/psi_c = -Kp,
    beta_c/psi_dot_c = -Kd, psi_e/psi_c = -1, z_ins/psi_c = 0. (Table 3 lists magnitudes.)"""
    K = standin_gains(m, 50.0)
    Kp, Kd, Kz, Kzd = K
    cl = lft_lower(plant50, K.reshape(1, 4), 4, 1)
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    lo, hi = _resp(cl, 1e-7), _resp(cl, 1e7)
    i = {n: k for k, n in enumerate(ERRORS)}
    j = {n: k for k, n in enumerate(DISTURBANCES)}
    assert lo[i["psi_e"], j["psi_c"]].real == pytest.approx(-1.0, abs=1e-5)
    assert lo[i["z_ins"], j["psi_c"]].real == pytest.approx(Kp / Kz, rel=1e-4)
    assert lo[i["z_ins"], j["psi_dot_c"]].real == pytest.approx(Kd / Kz, rel=1e-4)
    assert lo[i["z_ins"], j["z_c"]].real == pytest.approx(1.0, rel=1e-4)
    assert lo[i["z_ins"], j["z_dot_c"]].real == pytest.approx(Kzd / Kz, rel=1e-4)
    assert abs(lo[i["beta_c"], j["psi_c"]]) < 1e-5
    assert hi[i["beta_c"], j["psi_c"]].real == pytest.approx(-Kp, rel=1e-5)
    assert hi[i["beta_c"], j["psi_dot_c"]].real == pytest.approx(-Kd, rel=1e-5)
    assert hi[i["psi_e"], j["psi_c"]].real == pytest.approx(-1.0, rel=1e-5)
    assert abs(hi[i["z_ins"], j["psi_c"]]) < 1e-6


def test_table4_wind_steady_state(m, plant50):
    """Table 4 (steady state of the wind channels; our signs, v_w enters as in eq. 16)."""
    K = standin_gains(m, 50.0)
    Kp, Kz = K[0], K[2]
    op = vegasim.operating_point(m, 50.0)
    N, V, lcp, lcg, T, D = op.N_alpha, op.V, op.l_cp, op.l_cg, op.T, op.D
    den = N * (lcp + lcg) + lcg * (T - D)
    lo = _resp(lft_lower(plant50, K.reshape(1, 4), 4, 1), 1e-8)
    jw = DISTURBANCES.index("v_w")
    assert abs(lo[1, jw]) == pytest.approx(N * (lcp + lcg) / den / V, rel=1e-3)
    assert abs(lo[4, jw]) == pytest.approx(op.Q / V * lcg * (T - D) / den, rel=1e-3)
    assert abs(lo[5, jw]) == pytest.approx(N * lcp * (T - D) / (V * T * den), rel=1e-3)
    zz = (Kp * T * N * (lcp + lcg) + N * lcp * (T - D)) / (Kz * T * den) / V
    assert abs(lo[2, jw]) == pytest.approx(abs(zz), rel=1e-3)


def test_weighted_channels(m):
    """Weighted plant = W_out P W_in: e.g. psi_e/psi_c weighted at DC is 1/S_max in closed loop."""
    w = DesignWeights(S_max=2.5)
    K = standin_gains(m, 50.0).reshape(1, 4)
    cl = lft_lower(design_plant(m, 50.0, w), K, 4, 1)
    assert abs(_resp(cl, 1e-8)[0, 0]) == pytest.approx(1 / 2.5, rel=1e-5)
    # HF beta_c/psi_c weighted: W_u(inf) Kp (pi/180) W_psic = Kp/h_u
    assert abs(_resp(cl, 1e8)[5, 0]) == pytest.approx(K[0, 0] / w.h_u, rel=1e-4)


# ---------------------------------------------------------------- tuning

@pytest.fixture(scope="module")
def tuned50(m):
    w = DesignWeights.from_guidelines(*standin_gains(m, 50.0))
    return tune_point(m, 50.0, w, starts=2, seed=0)


def test_gamma_is_exact_norm(m, tuned50):
    P = design_plant(m, 50.0, tuned50.weights, h1=baseline_h1(m, 50.0), filters=baseline_filters(m, 50.0))
    cl = lft_lower(P, tuned50.K.reshape(1, 4), 4, 1)
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    g = hinf_norm(cl).gamma
    assert tuned50.gamma == pytest.approx(g, rel=1e-6)
    assert tuned50.gamma_grid <= tuned50.gamma * (1 + 1e-6)  # a lower bound, to hinfstruct's round-off allowance (_GRID_ABOVE)
    assert tuned50.K[0] > 0 and tuned50.K[1] > 0


def test_structured_not_below_full_order(m, tuned50):
    """Full-order hinfsyn on the design plant is a lower bound of the structured optimum.

    hinfsyn needs D12 full column rank and D21 full row rank: D12 (beta_c -> W_u) already is;
    D21 (d -> y) has full row rank through the noise. The Pade/W_psi_ins poles are fine; the
    rigid drift integrator (pole at 0) is shifted by 1e-6 (tiny regularisation for this check only)."""
    P = design_plant(m, 50.0, tuned50.weights, h1=baseline_h1(m, 50.0), filters=baseline_filters(m, 50.0))
    A = np.asarray(P.A) - 1e-6 * np.eye(P.nstates)
    Pr = control.ss(A, P.B, P.C, P.D)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            _, _, gfull, _ = control.hinfsyn(Pr, 4, 1)
        except Exception as exc:  # slycot may reject the problem
            pytest.skip(f"hinfsyn not applicable: {exc}")
    assert gfull <= tuned50.gamma * (1 + 1e-6)


def _baseline(m):
    from vegasim.controller import baseline_gains

    return {float(r.t): np.array([r.Kp, r.Kd, r.Kz, r.Kzd]) for r in baseline_gains(m).itertuples()}


needs_weights = pytest.mark.skipif(not LEGACY_WEIGHTS.is_file(), reason="no stored calibrated weights")


@needs_weights
def test_stored_baseline_is_current(m):
    """The baseline the stored weights were calibrated against is ``baseline_gains(m)`` (a
    changed baseline must be noticed: recalibrate with ``vega tune --design legacy``), and the
    recorded mismatch ``max_rel_error`` is, to the precision of the tuned gains, that of the
    bundled legacy gains (``gains.csv``: ``vega reproduce --out results`` tunes with the stored
    weights; the record is the calibration's own last tuning, from other starts).

    Tolerance 1e-5 relative on the baseline gains: they are closed-form in the operating point,
    which comes from the RK45 ascent (``rtol = atol = 1e-9``); that integration's error in the
    gains is 9e-7 (measured against ``rtol = 1e-12``), and rounding (the BLAS kernel) moves the
    step sequence and so that error: stored and fresh gains differ by up to 7.5e-7 (measured
    under four OpenBLAS kernels). 1e-5 is 7x below the smallest recorded calibration mismatch
    (7.7e-5 at 30 s), so any baseline change the calibration could feel is caught. The tuned gains
    are determined to 1 % by the certificate (``test_legacy_recovery_stored_weights``), so two
    tunings' mismatches to the baseline differ by at most 1 % of ``|K| / |K_b| = 1 + e``: the
    tolerance ``0.01 (1 + e)`` (measured: 2.96 % against the recorded 2.62 % at 5 s, 0.055 %
    against 0.105 % at 30 s, equal to 0.001 % at the other points)."""
    import pandas as pd

    doc = json.loads(LEGACY_WEIGHTS.read_text())
    Kb = _baseline(m)
    stored = {float(t): np.array(k) for t, k in doc["meta"]["K_baseline"].items()}
    assert sorted(stored) == sorted(Kb)
    for t in Kb:
        np.testing.assert_allclose(stored[t], Kb[t], rtol=1e-5, err_msg=f"t = {t:g} s")
    g = pd.read_csv(LEGACY_GAINS, comment="#")
    for t, k in stored.items():
        Ks = g.loc[np.isclose(g["t"], t), ["Kp", "Kd", "Kz", "Kzd"]].to_numpy().ravel()
        e = doc["meta"]["max_rel_error"][f"{t:g}"]
        assert np.max(np.abs(Ks - k) / np.abs(k)) == pytest.approx(e, abs=0.01 * (1 + e)), t
    for t, w in load_weights(LEGACY_WEIGHTS).items():
        assert w.S_max > 1 and all(v > 0 for k, v in w.to_dict().items() if isinstance(v, float) and k != "h_psi_db"), t


@needs_weights
@pytest.mark.parametrize("t", [50.0, 60.0])
def test_legacy_recovery_stored_weights(m, t):
    """Tuning with the stored calibrated weights from 5 random starts (seed 0, never the baseline
    gains) reproduces the bundled legacy design (``gains.csv``, tuned with these weights by ``vega
    reproduce --out results``), as far as the
    certificate determines it; where the record says the calibration reached 1 %, the gains are
    within 1 % of the baseline. The design plant is the one the file records
    (``meta.bending_filters``; absent: made before the bending filters entered the design plant,
    without them): whether it is today's default is
    ``test_stored_legacy_weights_have_the_default_design_plant``.

    What the optimiser certifies is gamma: a certified start's exact gamma lies in
    ``[g*, g* (1 + tol + tol/100)]`` of its basin's optimum ``g*`` (its gridded value, a lower
    bound within ``tol`` of it, is stationary to ``tol/100`` on a grid whose optimum is below
    ``g*``), so two certified optima of the same problem agree to ``1.01 tol``
    (``tol = TUNE_TOL = 1e-4``). The gains are only as determined as that: the five certified
    starts at 60 s spread by up to 0.16 % at gammas equal to 4e-6 (measured), and which of them
    is best moves with the BLAS kernel's rounding (fresh against stored: up to 0.165 %, four kernels). The
    gains are checked to 1 %: ``TUNE_TOL``'s record (tol 1e-3 moves the gains by up to 1.65 %)
    scaled by sqrt(tol), as at a smooth minimum, gives 0.5 % at 1e-4; 1 % is also the precision
    the recovery claims (``CAL_TOL``). The recorded mismatch to the baseline is that of the
    stored gains (``test_stored_baseline_is_current``)."""
    import pandas as pd

    from vegasim.design import TUNE_TOL

    doc = json.loads(LEGACY_WEIGHTS.read_text())
    w = load_weights(LEGACY_WEIGHTS)[t]
    Kb = _baseline(m)[t]
    filters = "baseline" if doc["meta"].get("bending_filters", False) else None
    tp = tune_point(m, t, w, starts=5, seed=0, filters=filters)
    assert tp.result.success  # certified to TUNE_TOL
    g = pd.read_csv(LEGACY_GAINS, comment="#")
    row = g.loc[np.isclose(g["t"], t)].iloc[0]
    Ks = row[["Kp", "Kd", "Kz", "Kzd"]].to_numpy(float)
    # the same optimum: the stored certified gamma, and the stored gains on today's design plant
    assert tp.gamma == pytest.approx(row["gamma_exact"], rel=1.01 * TUNE_TOL)
    P = design_plant(m, t, w, h1=baseline_h1(m, t), filters=baseline_filters(m, t) if filters else None)
    assert hinf_norm(lft_lower(P, Ks.reshape(1, 4), 4, 1)).gamma == pytest.approx(tp.gamma, rel=1.01 * TUNE_TOL)
    np.testing.assert_allclose(tp.K, Ks, rtol=1e-2)
    if doc["meta"]["max_rel_error"][f"{t:g}"] < 0.01:
        err = np.abs(tp.K - Kb) / np.abs(Kb)
        assert np.max(err) < 0.01, err


@needs_weights
def test_weight_elasticities_h_u(m):
    """``h_u`` (the HF bound of ``W_u^-1``) scales every gain up at t = 50 s."""
    from vegasim.design import weight_elasticities

    e = weight_elasticities(m, 50.0, load_weights(LEGACY_WEIGHTS)[50.0], params=("h_u",), starts=1)
    assert list(e.columns) == ["Kp", "Kd", "Kz", "Kzd"] and list(e.index) == ["h_u"]
    assert (e.loc["h_u"] > 0.2).all(), e


@pytest.mark.slow
def test_calibration_t50(m):
    """From the Table 3 guidelines, four weights (the paper's tuned kind) recover the baseline;
    the weights the paper fixes (W_psic 1 deg, W_w 10 m/s, h_u = Kp H1(inf), ...) do not move.
    The design plant has the baseline's H1 and H3 H4 (the default): without H3 H4 this point
    stalled at 10.4 %."""
    from vegasim.design import CAL_CANDIDATES, PAPER_FIXED, calibrate_point, h1_hf_gain

    Kb = _baseline(m)[50.0]
    c = calibrate_point(m, 50.0, Kb)
    assert c.max_rel_error < 0.01, c.rel_error
    assert c.weights.S_max > 1
    h_u = abs(Kb[0]) * h1_hf_gain(baseline_h1(m, 50.0))
    g = DesignWeights.from_guidelines(*Kb).replace(h_u=h_u)
    for p in PAPER_FIXED:
        assert getattr(c.weights, p) == getattr(g, p), p
    assert c.weights.W_psic == 1.0 and c.weights.W_w == 10.0 and c.weights.h_u == pytest.approx(h_u)
    moved = [p for p in CAL_CANDIDATES if getattr(c.weights, p) != getattr(g, p)]
    assert len(c.params) == 4 and set(moved) <= set(p for h in c.history for p in h["params"])


def test_calibration_chain_restarts_a_missed_point_from_its_guidelines(monkeypatch):
    """Continuation: a point whose warm-started calibration misses ``tol`` is calibrated again
    from its own Table 3 guidelines (``weights0=None``) and the better kept, with both tunings
    counted; a point that met ``tol`` is never recalibrated. Oracle by construction: a stand-in
    ``calibrate_point`` whose error depends only on the start (warm 5 %, guidelines 0.1 % at
    t = 60 s; warm 0.2 % at 70 s)."""
    from vegasim.design import _calibrate as D

    calls = []

    def fake(mission, t, Kb, weights0=None, **kw):
        warm = weights0 is not None
        calls.append((t, warm))
        err = {(60.0, True): 0.05, (60.0, False): 0.001, (70.0, True): 0.002}[(t, warm)]
        w = DesignWeights.from_guidelines(*Kb).replace(z_max=1000.0 if warm else 2000.0)
        return D.CalibrationResult(t, w, np.asarray(Kb) * (1 + err), np.asarray(Kb), 1.0, np.full(4, err),
                                   7 if warm else 5)

    monkeypatch.setattr(D, "calibrate_point", fake)
    Kb = {t: np.array([1.0, 0.4, -2e-4, -3e-3]) for t in (60.0, 70.0)}
    w0 = DesignWeights.from_guidelines(*Kb[60.0])
    out = D._calibrate_chain(("vv05-like", [60.0, 70.0], Kb, w0.to_dict(), {}, False))
    assert calls == [(60.0, True), (60.0, False), (70.0, True)]
    assert out[0].max_rel_error == pytest.approx(0.001) and out[0].n_tunings == 12
    assert out[0].weights.z_max == 2000.0  # the guidelines' result was kept ...
    assert out[1].n_tunings == 7  # ... and 70 s met tol from its warm start: one calibration


def test_select_parameters_takes_the_best_conditioned_square_subset():
    """Oracle by construction: an inactive weight (zero row) is never taken; among the rest the
    subset with the largest smallest singular value is (checked by brute force here)."""
    import itertools

    import pandas as pd

    from vegasim.design import select_parameters

    rng = np.random.default_rng(0)
    J = pd.DataFrame(rng.normal(size=(6, 4)), index=list("abcdef"), columns=["Kp", "Kd", "Kz", "Kzd"])
    J.loc["c"] = 0.0
    sel = select_parameters(J)
    assert "c" not in sel and len(sel) == 4
    smin = {s: np.linalg.svd(J.loc[list(s)].to_numpy(), compute_uv=False)[-1]
            for s in itertools.combinations(J.index, 4)}
    assert smin[sel] == max(smin.values())

    sel2 = select_parameters(J, exclude={frozenset(sel)})
    assert set(sel2) != set(sel) and smin[sel2] == max(v for s, v in smin.items() if set(s) != set(sel))


def test_calibration_bounds_of_a_negative_weight_bracket_its_start(m):
    """``h_psi_db`` (-60 dB, a negative level) gets bounds ``[30 v, v/30]`` around its start, not the
    inverted pair that clamped every step to -1800 dB; a positive weight keeps ``[v/30, 30 v]`` and
    ``S_max`` its floor. Oracle: the definition of :data:`CAL_RANGE` (a factor either way)."""
    from vegasim.design import _calibrate as D

    w = DesignWeights.for_mission(m).replace(S_max=1.2)
    lo, hi = D._cal_bounds(m, 50.0, w, ("h_psi_db", "z_max", "S_max"))
    assert lo["h_psi_db"] == pytest.approx(-60.0 * D.CAL_RANGE) and hi["h_psi_db"] == pytest.approx(-60.0 / D.CAL_RANGE)
    assert lo["z_max"] == pytest.approx(w.z_max / D.CAL_RANGE) and hi["z_max"] == pytest.approx(w.z_max * D.CAL_RANGE)
    assert lo["S_max"] == D.S_MAX_FLOOR and hi["S_max"] == pytest.approx(1.2 * D.CAL_RANGE)


@pytest.mark.parametrize("cand, word", [(("W_psidc", "S_max", "z_max", "W_n"), "'W_n'"),
                                        (("W_psidc", "S_max", "z_max", "W_typo"), "'W_typo'"),
                                        (("W_psidc", "S_max", "z_max"), "at least four"),
                                        (("W_psidc", "S_max", "z_max", "z_max"), "at least four"),
                                        (("W_psidc", "S_max", "z_max", "W_zc", "z_max"), "'z_max' is given twice")])
def test_calibrate_point_rejects_bad_candidates_in_one_line(m, cand, word):
    """A candidate that is not a scalar weight (the 4-vector ``W_n``, a typo) or fewer than four distinct
    ones (or one given twice) fail before any tuning, in one line naming ``candidates``."""
    from vegasim.design import calibrate_point

    with pytest.raises(ValueError, match="candidates") as exc:
        calibrate_point(m, 50.0, [0.6, 0.37, -7e-5, -8e-4], candidates=cand)
    assert word in str(exc.value) and "\n" not in str(exc.value)


def test_tune_schedule_bad_mission_fails_before_the_pool():
    """A bad mission name is reported by the loader (naming the file), not as a broken pool."""
    from vegasim.design import tune_schedule
    from vegasim.mission import MissionError

    with pytest.raises(MissionError, match="no-such-mission.*mission not found"):
        tune_schedule("no-such-mission", [50.0], {50.0: None}, workers=2, progress=False)


def test_default_weights_take_the_missions_table2_bounds(mission, tmp_path):
    # the bundled requirements are the paper's (500 m, 15 m/s, 6.5 deg): the defaults coincide
    # exactly; another mission's bounds become its default weights
    import shutil

    from vegasim.design import DesignWeights, mission_bounds

    assert DesignWeights.for_mission(mission) == DesignWeights()
    dst = tmp_path / "m"
    shutil.copytree(vegasim.mission.MISSIONS_DIR / "vv05-like", dst)
    s = (dst / "mission.toml").read_text()
    s = s.replace('beta_max = { value = 6.5', 'beta_max = { value = 5.0').replace(
        'z_max = { value = 500.0', 'z_max = { value = 800.0')
    (dst / "mission.toml").write_text(s)
    b = mission_bounds(vegasim.load_mission(dst))
    assert b == {"z_max": 800.0, "z_dot_max": 15.0, "beta_max_deg": 5.0}
    w = DesignWeights.for_mission(vegasim.load_mission(dst), S_max=2.5)
    assert (w.beta_max_deg, w.z_max, w.S_max) == (5.0, 800.0, 2.5)


def test_design_plant_h1_filters_only_the_attitude_measurement(m):
    """With the fixed lead-lag H1, the ``y_psi_e`` row of the design plant is H1 times the row
    without it and every other row is unchanged (identity of the series connection). Tolerance
    1e-6 at 1-30 rad/s (the rigid and actuator band): the two realisations differ (one more
    state) and their responses are solved with ``(j w I - A)``, whose condition grows toward the
    slow drift poles, times the 60 dB range of ``W_psi_ins`` (measured: 4e-7 at 1 rad/s, 1e-6 at
    0.3 rad/s, 1e-4 at 0.01 rad/s)."""
    h1 = (0.3, 0.5)
    P0 = design_plant(m, 50.0)
    P1 = design_plant(m, 50.0, h1=h1)
    w = np.array([1.0, 3.0, 10.0, 30.0])
    s = 1j * w
    H1 = (s / h1[0] + 1) / (s / h1[1] + 1)
    F0, F1 = P0(s), P1(s)  # (outputs, inputs, freq)
    k = len(ERRORS)
    np.testing.assert_allclose(F1[k], F0[k] * H1, rtol=1e-6, atol=1e-12 * np.abs(F0[k]).max())
    rows = [i for i in range(P0.noutputs) if i != k]
    np.testing.assert_allclose(F1[rows], F0[rows], rtol=1e-6, atol=1e-12 * np.abs(F0).max())
    with pytest.raises(ValueError, match="h1 must be two positive"):
        design_plant(m, 50.0, h1=(0.0, 1.0))


def test_margin_goals_follow_the_exact_margins(m):
    """The hard goals of the wind designs against the exact margins of the same law: the baseline
    at 50 s meets its Table 2 margins and every goal (norm <= 1); all four gains scaled by 0.85
    lower its LF-GM by 1.4 dB, below 6 dB, and the LF goal's closed loop must then be violated
    (unstable: the halved loop crosses -1, or norm > 1)."""
    import dataclasses

    from vegasim.analysis import nominal_requirements, point_margins
    from vegasim.controller import baseline_schedule
    from vegasim.design import margin_goals

    pt = [p for p in baseline_schedule(m).points if p.t == 50.0][0]
    goals = margin_goals(m, 50.0, pt)
    assert len(goals) == 3 and all(g.ninputs == 2 and g.noutputs == 5 for g in goals.values())
    req = nominal_requirements(m)

    def values(p):
        K = np.array([[p.Kp, p.Kd, p.Kz, p.Kzd]])
        out = {}
        for k, H in goals.items():
            try:
                out[k] = hinf_norm(lft_lower(H, K, 4, 1)).gamma
            except ValueError:  # unstable closed loop
                out[k] = math.inf
        return out

    assert all(point_margins(m, 50.0, pt).check(req).values())
    assert max(values(pt).values()) <= 1.0
    low = dataclasses.replace(pt, Kp=0.85 * pt.Kp, Kd=0.85 * pt.Kd, Kz=0.85 * pt.Kz, Kzd=0.85 * pt.Kzd)
    lf = point_margins(m, 50.0, low).rigid.lf_gm_db
    assert lf < req["lf_gm_db_min"]
    v = values(low)
    assert v[next(k for k in v if k.startswith("LF gain margin"))] > 1.0, (lf, v)
