"""The fixed bending filters H3 H4 in the rigid design plant (vegasim.design ``filters``) and the
record of the design plant in weights.json (vegasim.tune_cli)."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

import vegasim
from synthesis import lft_lower
from vegasim.cli import main
from vegasim.design import (BENDING_FILTER_KEYS, ERRORS, DesignWeights, baseline_filters, baseline_h1,
                            bending_filter_ss, design_plant, save_weights, tune_point, weight_elasticities)

ROOT = pathlib.Path(__file__).resolve().parents[1]
LEGACY_WEIGHTS = ROOT / "missions" / "vv05-like" / "legacy_weights.json"


@pytest.fixture(scope="module")
def m():
    return vegasim.load_mission("vv05-like")


@pytest.fixture(scope="module")
def point50(m):
    from vegasim.controller import baseline_schedule

    return [p for p in baseline_schedule(m).points if p.t == 50.0][0]


def test_baseline_filters_are_the_flown_laws(m, point50):
    """``baseline_filters`` are the H3 H4 parameters of the baseline point, and ``bending_filter_ss``
    is ``H4 H3`` of :func:`vegasim.controller.filter_tfs` (a second construction, from the
    transfer functions; 1e-9: two realisations of the same 4th-order rational function, evaluated
    on the unit-scale band 1-100 rad/s)."""
    from vegasim.controller import filter_tfs

    f = baseline_filters(m, 50.0)
    assert set(f) == set(BENDING_FILTER_KEYS)
    assert all(f[k] == getattr(point50, k) for k in BENDING_FILTER_KEYS)
    tfs = filter_tfs(point50)
    s = 1j * np.array([1.0, 10.0, point50.notch_w, 100.0])
    F = bending_filter_ss(f)
    ref = np.array([complex((tfs["H4"] * tfs["H3"])(x)) for x in s])
    np.testing.assert_allclose(np.array([complex(F(x)) for x in s]), ref, rtol=1e-9)
    assert baseline_filters(m, 51.0) is None  # not a design point


def test_design_plant_with_the_filters_is_the_flown_law(m, point50):
    """Two constructions of the same weighted closed loop at 50 s: the design plant with the fixed
    H1 and H3 H4 closed by the four gains, against the plant without any fixed filter closed by
    the whole flown law :func:`vegasim.controller.control_law` (``H4 H3 [Kp H1, Kd, Kz, Kzd]``).
    Every performance output agrees except ``beta_c``, which in the design plant is the tuned
    law's output *before* H3 H4 (what ``W_u`` weights): there the flown law's command is
    ``H4 H3`` times it. Tolerance 1e-6 at 1-30 rad/s (the rigid and actuator band; a missing or
    misplaced filter is off by its 10-20 deg of phase there), as in the H1 identity test: two
    realisations of different order solved with ``(j w I - A)``, whose condition grows toward the
    slow drift poles (measured: 3e-7 at 1 rad/s, 3e-6 at 0.3, 9e-4 at 0.01 rad/s)."""
    from vegasim.controller import control_law

    w = DesignWeights.from_guidelines(point50.Kp, point50.Kd, point50.Kz, point50.Kzd)
    f = baseline_filters(m, 50.0)
    K = point50.gains.reshape(1, 4)
    cl_design = lft_lower(design_plant(m, 50.0, w, h1=baseline_h1(m, 50.0), filters=f), K, 4, 1)
    cl_flown = lft_lower(design_plant(m, 50.0, w), control_law(point50), 4, 1)
    s = 1j * np.array([1.0, 3.0, 10.0, 30.0])
    A, B = cl_design(s), cl_flown(s)  # (outputs, inputs, freq)
    k = ERRORS.index("beta_c")
    rows = [i for i in range(len(ERRORS)) if i != k]
    np.testing.assert_allclose(A[rows], B[rows], rtol=1e-6, atol=1e-9 * np.abs(B[rows]).max())
    Hf = np.array([complex(bending_filter_ss(f)(x)) for x in s])
    np.testing.assert_allclose(A[k] * Hf, B[k], rtol=1e-6, atol=1e-9 * np.abs(B[k]).max())
    # and the filters matter where the gains act: 12.6 deg of phase at the 1.2 rad/s crossover
    assert abs(np.angle(complex(bending_filter_ss(f)(1.2j)), deg=True)) > 5.0


def test_tune_point_solves_the_design_plant_with_the_filters(m, point50):
    """``tune_point``'s default plant has the baseline's H1 and H3 H4: its ``gamma`` is the exact
    norm of that closed loop (1e-6 as the exact-norm test) and not of the one without H3 H4."""
    from synthesis import hinf_norm

    w = DesignWeights.from_guidelines(point50.Kp, point50.Kd, point50.Kz, point50.Kzd)
    tp = tune_point(m, 50.0, w, starts=1, seed=0)
    K = tp.K.reshape(1, 4)
    h1 = baseline_h1(m, 50.0)
    g_with = hinf_norm(lft_lower(design_plant(m, 50.0, w, h1=h1, filters=baseline_filters(m, 50.0)), K, 4, 1)).gamma
    g_without = hinf_norm(lft_lower(design_plant(m, 50.0, w, h1=h1), K, 4, 1)).gamma
    assert tp.gamma == pytest.approx(g_with, rel=1e-6)
    # the two plants' norms differ by 100x the equality's tolerance (on issue 23's data by 6e-4 of gamma:
    # the filters act above the loop's crossover), so the equality above picks the filtered plant
    assert abs(g_without - g_with) > 1e-4 * g_with
    tp0 = tune_point(m, 50.0, w, starts=1, seed=0, filters=None)
    assert np.max(np.abs(tp0.K - tp.K) / np.abs(tp.K)) > 0.01  # the filters move the optimum


@pytest.mark.parametrize("bad, match", [
    ({"notch_w": 20.0}, "keys"),
    ({**dict.fromkeys(BENDING_FILTER_KEYS, 1.0), "notch_zd": 0.0}, "notch_zd"),
    ({**dict.fromkeys(BENDING_FILTER_KEYS, 1.0), "lp_w": -3.0}, "lp_w"),
    ({**dict.fromkeys(BENDING_FILTER_KEYS, 1.0), "notch_w": math.nan}, "notch_w"),
])
def test_bad_filters_name_the_field(m, bad, match):
    with pytest.raises(ValueError, match=match) as e:
        design_plant(m, 50.0, filters=bad)
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="filters must be 'baseline'"):
        tune_point(m, 50.0, filters="paper")


def test_elasticity_of_s_max_at_its_floor(m, point50):
    """At the calibration's floor ``S_max = 1.05`` the lower difference would ask for a peak below
    1 (a ValueError that stopped ``vega tune`` after its first point): it is one-sided there, and
    finite."""
    from vegasim.design import S_MAX_FLOOR

    w = DesignWeights.from_guidelines(point50.Kp, point50.Kd, point50.Kz, point50.Kzd).replace(S_max=S_MAX_FLOOR)
    e = weight_elasticities(m, 50.0, w, params=("S_max",), starts=1)
    assert np.isfinite(e.to_numpy()).all()


# ---------------------------------------------------------------- the record in weights.json

def _weights_file(path, meta):
    save_weights(path, {50.0: DesignWeights()}, meta=meta)
    return path


@pytest.mark.parametrize("meta, stored", [({}, False), ({"bending_filters": False}, False),
                                          ({"bending_filters": True}, True)])
def test_weights_record_of_the_design_plant(tmp_path, meta, stored):
    """A file without the record predates the filters (made without them); a mismatch is refused
    with a one-line error naming the file and the remedy, a match passes."""
    from vegasim.design import check_weights_design_plant, weights_bending_filters

    f = _weights_file(tmp_path / "w.json", meta)
    assert weights_bending_filters(f) is stored
    check_weights_design_plant(f, stored)
    with pytest.raises(ValueError, match=f"{f}: weights calibrated {'with' if stored else 'without'} the bending") as e:
        check_weights_design_plant(f, not stored)
    assert "\n" not in str(e.value) and "--no-bending-filters" in str(e.value)


def test_weights_record_must_be_a_bool(tmp_path):
    from vegasim.design import weights_bending_filters

    f = _weights_file(tmp_path / "w.json", {"bending_filters": "yes"})
    with pytest.raises(ValueError, match="meta.bending_filters must be true or false"):
        weights_bending_filters(f)


def test_tune_refuses_weights_of_another_design_plant(tmp_path, capsys):
    """``vega tune --weights`` with weights calibrated without the filters is refused before any
    tuning (and nothing is written); with ``--no-bending-filters`` the same file is accepted as far
    as that check goes (refused later only for its missing point)."""
    f = _weights_file(tmp_path / "old.json", {"design": "legacy"})
    out = tmp_path / "o"
    assert main(["tune", "--design", "wind-moderate", "--weights", str(f), "--points", "50",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "without the bending filters" in err and str(f) in err
    assert not (out / "gains.csv").exists()
    assert main(["tune", "--design", "legacy", "--weights", str(f), "--points", "60", "--no-bending-filters",
                 "--out", str(out)]) == 2
    assert "no weights for t = [60.0]" in capsys.readouterr().err


def test_design_filters_record(m):
    from vegasim.design import design_filters_record

    rec = design_filters_record(m, [50.0], True)
    assert rec["50"]["bending"] == baseline_filters(m, 50.0)
    assert rec["50"]["h1"] == list(baseline_h1(m, 50.0))
    assert design_filters_record(m, [50.0], False)["50"]["bending"] is None
    json.dumps(rec)  # serialisable


@pytest.mark.skipif(not LEGACY_WEIGHTS.is_file(), reason="no stored calibrated weights")
def test_stored_legacy_weights_have_the_default_design_plant(m):
    """The bundled legacy weights were calibrated on today's default design plant (the baseline's
    H1 and H3 H4) with the filters of today's baseline. Fails on results made before the filters
    entered the design plant: regenerate them (``vega tune --design legacy --save-weights``)."""
    doc = json.loads(LEGACY_WEIGHTS.read_text())
    assert doc["meta"].get("bending_filters") is True, (
        f"{LEGACY_WEIGHTS} was calibrated without the bending filters: run 'vega tune --design legacy'")
    for t, rec in doc["meta"]["design_filters"].items():
        assert rec["bending"] == pytest.approx(baseline_filters(m, float(t)), rel=1e-12), t


def test_weights_of_other_fixed_filters_are_refused(tmp_path, mission):
    """Weights recorded with the fixed filters the mission's baseline has today pass; a record whose
    notch frequency differs (a re-searched baseline rule) is refused, naming the file and the point."""
    from vegasim.design import check_weights_design_plant, design_filters_record

    rec = design_filters_record(mission, [50.0], True)
    f = _weights_file(tmp_path / "w.json", {"bending_filters": True, "design_filters": rec})
    check_weights_design_plant(f, True, mission, [50.0])
    rec["50"]["bending"]["notch_w"] *= 1.01
    g = _weights_file(tmp_path / "g.json", {"bending_filters": True, "design_filters": rec})
    with pytest.raises(ValueError, match=f"{g}: weights calibrated at t = 50 s with other fixed filters") as e:
        check_weights_design_plant(g, True, mission, [50.0])
    assert "\n" not in str(e.value)
