"""Tests for vegasim.design_wind: shear build-up law, 1-cosine gust, the synthetic-profile
generator, the VEGA launch-site background/envelope and the named design profiles."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from vegasim.environment import wind as w
from vegasim.environment.wind import _design as d

FT = 0.3048
WINDS_DIR = Path(__file__).resolve().parents[1] / "missions" / "winds"
ROUND = 1e-3  # profiles are stored rounded to 1 mm/s (CSV round trip)


# ----------------------------------------------------------------------------- shear build-up


def test_shear_buildup_power_law_identities():
    dh = np.array([50.0, 300.0, 1000.0, 2200.0])
    du = d.shear_buildup(dh, shear_1km=10.0)
    # Fichtl's law: doubling the layer multiplies the change by 2^0.7, exactly
    np.testing.assert_allclose(d.shear_buildup(2 * dh, shear_1km=10.0) / du, 2.0**0.7, rtol=1e-14)
    assert d.shear_buildup(1000.0, shear_1km=10.0) == pytest.approx(10.0, rel=1e-15)
    assert d.shear_buildup(-1000.0, shear_1km=10.0) == pytest.approx(10.0, rel=1e-15)  # |dH|
    assert d.shear_buildup(0.0, shear_1km=10.0) == 0.0
    # the two parametrisations agree: excess over thickness 1 km is the 1 km shear
    np.testing.assert_allclose(d.shear_buildup(dh, excess=10.0, thickness=1000.0), du, rtol=1e-14)
    # the build-up spans its excess in its thickness
    assert d.shear_buildup(2500.0, excess=14.8, thickness=2500.0) == pytest.approx(14.8, rel=1e-15)
    # exponent 1: a linear shear
    assert d.shear_buildup(500.0, shear_1km=8.0, exponent=1.0) == pytest.approx(4.0, rel=1e-15)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"shear_1km": 5.0, "excess": 1.0, "thickness": 1.0}, "not both"),
        ({"excess": 1.0}, "needs excess and thickness"),
        ({"excess": 1.0, "thickness": 0.0}, "thickness must be > 0"),
        ({"shear_1km": -1.0}, "shear_1km must be >= 0"),
        ({"shear_1km": 1.0, "exponent": 1.5}, "exponent must be in"),
    ],
)
def test_shear_buildup_bad_arguments(kwargs, match):
    with pytest.raises(w.WindError, match=match):
        d.shear_buildup(100.0, **kwargs)


# ----------------------------------------------------------------------------- 1-cosine gust


def test_gust_matches_mil_f_8785c_ramp_and_integral():
    A, lam, h0 = 9.0, 1066.8, 10500.0
    d_m = lam / 2.0
    x = np.linspace(0.0, d_m, 41)  # distance into the gust
    g = d.one_minus_cosine_gust(h0 - d_m + x, A, lam, h0)
    # MIL-F-8785C discrete gust over its build-up length d_m: v_m/2 (1 - cos(pi x/d_m))
    np.testing.assert_allclose(g, A / 2.0 * (1.0 - np.cos(np.pi * x / d_m)), rtol=1e-12, atol=1e-12)
    # then it falls back symmetrically, peak = amplitude at the gust altitude, zero outside
    np.testing.assert_allclose(d.one_minus_cosine_gust(h0 + d_m - x, A, lam, h0), g, atol=1e-12)
    assert d.one_minus_cosine_gust(h0, A, lam, h0) == pytest.approx(A, rel=1e-15)
    np.testing.assert_array_equal(
        d.one_minus_cosine_gust([h0 - d_m - 1.0, h0 + d_m + 1.0, 0.0], A, lam, h0), 0.0
    )
    # integral of A/2 (1 - cos(2 pi x/lam)) over one wavelength: A lam/2 (quad error ~1e-10)
    area, _ = scipy.integrate.quad(lambda h: float(d.one_minus_cosine_gust(h, A, lam, h0)),
                                   h0 - d_m, h0 + d_m)
    assert area == pytest.approx(A * lam / 2.0, rel=1e-9)


def test_gust_bad_arguments():
    with pytest.raises(w.WindError, match="gust_wavelength must be > 0"):
        d.one_minus_cosine_gust(0.0, 9.0, 0.0, 1000.0)
    with pytest.raises(w.WindError, match="gust_amplitude must be >= 0"):
        d.one_minus_cosine_gust(0.0, -1.0, 100.0, 1000.0)


# ----------------------------------------------------------------------------- generator


def test_design_profile_analytic_constant_envelope():
    """On a constant envelope U and floor F the profile is F + (U - F)(1 - (dH/H_b)^0.7)."""
    U, F, H_r, H_b = 30.0, 10.0, 10000.0, 2000.0
    prof = d.design_profile("t", U, H_r, floor=F, buildup=H_b, gust_amplitude=0.0)
    dh = np.abs(prof.altitude - H_r)
    expect = np.where(dh <= H_b, F + (U - F) * (1.0 - (dh / H_b) ** 0.7), F)
    np.testing.assert_allclose(prof.speed, expect, atol=ROUND / 2)
    # the docstring's claim: the speed change across dH is the build-up law
    k = np.searchsorted(prof.altitude, H_r - 700.0)
    assert U - prof.speed[k] == pytest.approx(
        float(d.shear_buildup(700.0, excess=U - F, thickness=H_b)), abs=ROUND)
    # asymmetric build-up and the gust on top
    prof2 = d.design_profile("t2", U, H_r, floor=F, buildup=(3000.0, 1000.0), gust_amplitude=9.0)
    assert prof2(H_r) == pytest.approx(U + 9.0, abs=ROUND)
    assert prof2(H_r + 1500.0) == pytest.approx(F, abs=ROUND)  # above: 1 km build-up, gust ended
    assert prof2(H_r - 1500.0) > F + 1.0  # below: 3 km build-up still going
    # shear given per km instead: U - s (dH/1 km)^0.7 down to the floor
    prof3 = d.design_profile("t3", U, H_r, floor=F, shear_1km=8.0, gust_amplitude=0.0)
    dh3 = np.abs(prof3.altitude - H_r)
    np.testing.assert_allclose(prof3.speed, np.maximum(F, U - 8.0 * (dh3 / 1000.0) ** 0.7),
                               atol=ROUND / 2)


def test_design_profile_takes_a_windprofile_envelope_and_validates():
    env = w.WindProfile("env", [0.0, 30000.0], [10.0, 40.0])  # e.g. a handbook table from CSV
    prof = d.design_profile("t", env, 15000.0, gust_amplitude=0.0)
    assert prof(15000.0) == pytest.approx(25.0, abs=ROUND)
    assert np.all(prof.speed <= env(prof.altitude) + ROUND)
    with pytest.raises(w.WindError, match="peak_altitude 40000 m outside"):
        d.design_profile("t", env, 40000.0)
    with pytest.raises(w.WindError, match="below the floor"):
        d.design_profile("t", 5.0, 1000.0, floor=8.0)
    with pytest.raises(w.WindError, match=r"buildup \(below\) must be > 0"):
        d.design_profile("t", 20.0, 1000.0, buildup=(0.0, 100.0))
    with pytest.raises(w.WindError, match="envelope must be"):
        d.design_profile("t", "fast", 1000.0)


# ----------------------------------------------------------------------------- launch-site envelope


def test_qbo_reference_altitude_by_hand():
    # US76 layer 20-32 km (geopotential): T = 216.65 + 1.0e-3 (H - 20000), p = p_b (T_b/T)^(g M/(R L))
    g, M, R, L, Tb, pb, r0 = 9.80665, 28.9644e-3, 8.31432, 1.0e-3, 216.65, 5474.889, 6356766.0
    T = Tb * (pb / d.QBO_PRESSURE) ** (R * L / (g * M))
    H = 20000.0 + (T - Tb) / L
    z = r0 * H / (r0 - H)  # geometric altitude
    assert d.QBO_TOP == pytest.approx(z, abs=0.5)  # bisection to < 1 mm; 0.5 m is round-off slack
    assert 23800.0 < d.QBO_TOP < 24000.0


def test_background_by_hand():
    h = np.array([0.0, 10000.0, 17500.0, d.QBO_BASE, 0.5 * (d.QBO_BASE + d.QBO_TOP), d.QBO_TOP, 29000.0])
    np.testing.assert_allclose(d.qbo_wind(h), [0, 0, 0, 0, 10.0, 20.0, 20.0], atol=1e-12)
    # eq. 35 below 20 km (plateau 14 m/s), the QBO above, both zero at exactly 20 km
    np.testing.assert_allclose(d.kourou_background(h), [0, 14.0, 14.0, 0, 10.0, 20.0, 20.0], atol=1e-12)


def test_envelope_is_eq35_with_the_qbo():
    # no aircraft-turbulence sigma on top any more: the envelope is the background, labelled as
    # what it is (eq. 35 fitted to measured winds, not a percentile)
    h = np.linspace(0.0, 30000.0, 301)
    np.testing.assert_array_equal(d.kourou_envelope(h), d.kourou_background(h))
    assert d.kourou_envelope(10500.0) == pytest.approx(14.0)
    assert d.PROFILE_LEVELS == {"strong": 9.0, "moderate": 4.5}


# ----------------------------------------------------------------------------- named profiles


def test_named_profiles_at_distinct_altitudes():
    specs = d.DESIGN_PROFILE_SPECS
    assert len(specs) >= 4 and set(specs) == set(d.DESIGN_PROFILES)
    alts = sorted(s.peak_altitude for s in specs.values())
    assert len(set(alts)) == len(alts)  # every build-up at a different altitude
    # strong and moderate gusts, each level both below and above 16 km
    for lvl in ("strong", "moderate"):
        lv = [s.peak_altitude for s in specs.values() if s.level == lvl]
        assert lv and min(lv) < 16000.0 < max(lv), lvl
    # every wavelength inside the swept range
    assert all(min(d.GUST_SWEEP) <= s.gust_wavelength <= max(d.GUST_SWEEP) for s in specs.values())


@pytest.mark.parametrize("name", sorted(d.DESIGN_PROFILE_SPECS))
def test_named_profile_properties(name):
    spec = d.DESIGN_PROFILE_SPECS[name]
    prof = d.DESIGN_PROFILES[name]
    h_r, A = spec.peak_altitude, spec.gust_amplitude
    assert prof.name == name and w.get_profile(name) is prof
    assert w.make_wind(f"{name}+severe").profile is prof
    # a local peak at the gust altitude: within one 25 m grid step, plus the shift a sloping
    # background s gives the sum (gust curvature A/2 (2 pi/lambda)^2 at its crest balances s)
    k, _ = scipy.signal.find_peaks(prof.speed, prominence=0.5 * A)
    slope = abs(float(d.kourou_background(h_r + 1.0) - d.kourou_background(h_r - 1.0))) / 2.0
    shift = slope / (0.5 * A * (2.0 * np.pi / spec.gust_wavelength) ** 2)
    assert np.min(np.abs(prof.altitude[k] - h_r)) <= 25.0 + 1.1 * shift
    env_r = float(d.kourou_envelope(h_r))
    assert prof(h_r) == pytest.approx(env_r + A, abs=ROUND)
    # without the gust the profile lies under the envelope and is calm outside the build-up
    steady = prof.speed - d.one_minus_cosine_gust(prof.altitude, A, spec.gust_wavelength, h_r)
    assert np.all(steady <= d.kourou_envelope(prof.altitude) + ROUND)
    assert np.all(steady >= -ROUND)
    far = np.abs(prof.altitude - h_r) > spec.buildup + spec.gust_wavelength / 2
    assert np.all(prof.speed[far] == 0.0)
    # and it is continuous: on the 25 m grid no step exceeds the cusp of the 0.7 law plus the
    # gust's steepest rise (each < 0.7 m/s per 25 m here); the first build-up code had 6 m/s jumps
    assert np.max(np.abs(np.diff(prof.speed))) < 1.5
    # the provenance cites every source
    for cite in ("TM-2008-215633", "Fichtl", "Swinbank", "MIL-F-8785C", "eq. 35", "not a measured",
                 "not a percentile", "a parameter"):
        assert cite in prof.source, cite


@pytest.mark.parametrize("name", sorted(d.DESIGN_PROFILE_SPECS))
def test_bundled_csv_files_match_code(name):
    # golden text files, regenerated by missions/winds/make_profiles.py
    from_file = w.get_profile(f"csv:{WINDS_DIR / (name + '.csv')}")
    prof = d.DESIGN_PROFILES[name]
    np.testing.assert_allclose(from_file.altitude, prof.altitude)
    np.testing.assert_allclose(from_file.speed, prof.speed, atol=ROUND)
    assert "Swinbank" in from_file.source  # the header carries the citations


def test_no_stale_csv_files():
    assert {p.stem for p in WINDS_DIR.glob("*.csv")} == set(d.DESIGN_PROFILES)


def test_design_profiles_table():
    df = d.design_profiles_table()
    assert list(df.index) == list(d.DESIGN_PROFILES)
    for name, row in df.iterrows():
        spec = d.DESIGN_PROFILE_SPECS[name]
        assert row["gust_altitude_m"] == spec.peak_altitude and row["level"] == spec.level
        assert row["gust_peak_speed_mps"] == pytest.approx(
            row["envelope_at_gust_mps"] + row["gust_amplitude_mps"], abs=ROUND)
        assert row["max_speed_mps"] >= row["gust_peak_speed_mps"]
        assert row["background_at_gust_mps"] == 0.0
        assert row["shear_1km_mps"] == pytest.approx(row["envelope_at_gust_mps"] * 0.4**0.7)


def test_spec_validation():
    with pytest.raises(w.WindError, match="unknown profile level 'extreme'"):
        d.DesignWindSpec("x", "extreme", 10000.0)
    with pytest.raises(w.WindError, match="x: peak_altitude must be >= 0"):
        d.DesignWindSpec("x", "strong", -1.0)
    assert math.isclose(d.GUST_WAVELENGTH, 2 * 1750 * FT)
    assert d.DesignWindSpec("x", "moderate", 1.0).gust_amplitude == 4.5


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(d.DESIGN_PROFILE_SPECS))
def test_qalpha_peak_at_the_named_altitude_and_worst_wavelength(mission, name):
    """The nominal baseline flight through each profile peaks in Qalpha inside its build-up (the
    named altitude +- half the 2.5 km build-up: the peak sits where Q v_w/V is largest, which the
    climb's falling density moves below the wind's own peak); and the bundled wavelength is the
    worst of the sweep (the largest Qalpha peak), as make_profiles.py --sweep chose it."""
    from vegasim.sim import gust_wavelength_sweep

    spec = d.DESIGN_PROFILE_SPECS[name]
    sweep = gust_wavelength_sweep(mission, spec, progress=False)
    row = sweep[sweep["wavelength_m"] == spec.gust_wavelength].iloc[0]
    assert abs(row["h_at_Qalpha_peak"] - spec.peak_altitude) < 0.5 * spec.buildup
    assert row["worst"]
