"""Tests for vegasim.wind: MIL-F-8785C turbulence, Dryden filter (eq. 34), envelope (eq. 35),
profiles, sampler."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal

from vegasim.environment import wind as w
from vegasim.plots import plot_wind_profiles

FT = 0.3048
KT = 1852.0 / 3600.0
WINDS_DIR = Path(__file__).resolve().parents[1] / "vegasim" / "missions" / "winds"


# ----------------------------------------------------------------------------- eq. 35


def test_buildup_breakpoints():
    A, H_l, H_u, H_f = 14.0, 2000.0, 2500.0, 20000.0
    h = np.array([0.0, H_l, 10000.0, H_f - H_u, H_f - H_u / 2, H_f, H_f + 1.0, 30000.0, -5.0])
    expected = [0.0, A, A, A, A / 2, 0.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(w.buildup_profile(h), expected, atol=1e-12)
    # inside the leading edge, hand computed: 10 A (0.5^0.9 - 0.45) at h = H_l/2
    assert w.buildup_profile(1000.0) == pytest.approx(140.0 * (0.5**0.9 - 0.45), rel=1e-12)


@pytest.mark.parametrize("h0", [2000.0, 17500.0, 20000.0])
def test_buildup_continuity(h0):
    eps = 1e-6
    lo, at, hi = w.buildup_profile([h0 - eps, h0, h0 + eps])
    assert abs(lo - at) < 1e-6 and abs(hi - at) < 1e-6


def test_buildup_shape_and_parameters():
    h = np.linspace(0.0, 25000.0, 5001)
    v = w.buildup_profile(h)
    assert np.all(v >= 0) and np.all(v <= 14.0 + 1e-12)
    rising = v[h <= 2000.0]
    assert np.all(np.diff(rising) > 0)
    # amplitude scales linearly
    np.testing.assert_allclose(w.buildup_profile(h, A=7.0), 0.5 * v)
    assert w.buildup_profile(np.zeros((2, 3))).shape == (2, 3)
    with pytest.raises(w.WindError):
        w.buildup_profile(1.0, H_l=2000.0, H_u=2500.0, H_f=3000.0)


# ----------------------------------------------------------------------------- MIL-F-8785C

# MIL-F-8785C high-altitude table (reference/public-data.md, JSBSim FGWinds.cpp), ft and ft/s.
TABLE_FT = {
    3750: (7.4, 10.6, 23.0),
    7500: (6.7, 10.1, 23.6),
    15000: (4.6, 8.0, 22.1),
    25000: (2.7, 6.6, 20.0),
    35000: (0.4, 5.0, 16.0),
    45000: (0.0, 4.2, 15.1),
    55000: (0.0, 2.7, 12.1),
    65000: (0.0, 0.0, 7.9),
    75000: (0.0, 0.0, 6.2),
    80000: (0.0, 0.0, 5.1),
}


@pytest.mark.parametrize("h_ft", sorted(TABLE_FT))
def test_sigma_high_altitude_table(h_ft):
    for level, sig_ftps in zip(("light", "moderate", "severe"), TABLE_FT[h_ft]):
        assert w.turbulence_sigma(h_ft * FT, level) == pytest.approx(sig_ftps * FT, abs=1e-12)


def test_sigma_above_table_held_constant():
    assert w.turbulence_sigma(60000.0, "severe") == pytest.approx(5.1 * FT)
    assert w.turbulence_sigma(60000.0, "moderate") == 0.0


def test_sigma_low_altitude_hand_computed():
    # h = 500 ft, moderate: sigma_w = 0.1 * 30 kt = 1.543333 m/s;
    # 0.177 + 0.000823 * 500 = 0.5885; 0.5885^0.4 = 0.808908 -> sigma_v = 1.907925 m/s
    assert w.turbulence_sigma(500 * FT, "moderate") == pytest.approx(1.907925, rel=2e-6)
    # at 1000 ft the denominator is exactly 1: sigma_v = sigma_w = 0.1 W20
    for level, w20 in (("light", 15.0), ("moderate", 30.0), ("severe", 45.0)):
        assert w.turbulence_sigma(1000 * FT, level) == pytest.approx(0.1 * w20 * KT, rel=1e-12)


def test_sigma_blend_between_1000_and_2000_ft():
    lo = 0.1 * 30.0 * KT  # 1000 ft, low-altitude model
    hi = (9.6 + 250.0 / 2000.0 * (10.6 - 9.6)) * FT  # 2000 ft, table interpolated 1750-3750 ft
    assert w.turbulence_sigma(2000 * FT, "moderate") == pytest.approx(hi, rel=1e-12)
    assert w.turbulence_sigma(1500 * FT, "moderate") == pytest.approx(0.5 * (lo + hi), rel=1e-12)


def test_scale_length():
    # 500 ft: L_v = 500 / 0.5885^1.2 = 944.64 ft (hand computed)
    assert w.turbulence_scale_length(500 * FT) == pytest.approx(944.64 * FT, rel=1e-4)
    assert w.turbulence_scale_length(1000 * FT) == pytest.approx(1000 * FT, rel=1e-12)
    assert w.turbulence_scale_length(1500 * FT) == pytest.approx(1375 * FT, rel=1e-12)
    np.testing.assert_allclose(w.turbulence_scale_length([2000 * FT, 1e4, 6e4]), 533.4)
    # clamp at 10 ft: h = 0 and h = 10 ft are the same
    assert w.turbulence_scale_length(0.0) == w.turbulence_scale_length(10 * FT)


def test_turbulence_vectorised_and_levels():
    h = np.linspace(0.0, 60000.0, 24).reshape(4, 6)
    s = {lv: w.turbulence_sigma(h, lv) for lv in w.TURBULENCE_LEVELS}
    assert all(x.shape == h.shape and np.all(np.isfinite(x)) and np.all(x >= 0) for x in s.values())
    assert np.all(s["severe"] >= s["moderate"]) and np.all(s["moderate"] >= s["light"])
    assert w.turbulence_scale_length(h).shape == h.shape
    with pytest.raises(w.WindError, match="light, moderate, severe"):
        w.turbulence_sigma(1000.0, "extreme")


# ----------------------------------------------------------------------------- eq. 34


@pytest.mark.parametrize("V,h,level,v_wp", [(500.0, 12000.0, "moderate", 14.0),
                                            (60.0, 200.0, "severe", 0.0),
                                            (1200.0, 30000.0, "light", 0.0)])
def test_dryden_variance_integral(V, h, level, v_wp):
    G = w.dryden_filter(V, h, level, v_wp)
    sigma = float(w.turbulence_sigma(h, level))
    a = (V - v_wp) / float(w.turbulence_scale_length(h))
    if sigma == 0.0:  # light turbulence vanishes above 45000 ft: zero filter
        assert abs(G(0.0)) == 0.0
        return
    np.testing.assert_allclose(G.poles(), [-a], rtol=1e-12)
    # one-sided unit PSD input: variance = int_0^inf |G(jw)|^2 dw  (split at the corner a)
    f = lambda om: abs(G(1j * om)) ** 2  # noqa: E731
    var = sum(scipy.integrate.quad(f, lo, hi, epsabs=0, epsrel=1e-10)[0]
              for lo, hi in ((0.0, a), (a, np.inf)))
    assert var == pytest.approx(sigma**2, rel=1e-7)
    # second method: Lyapunov equation with noise intensity pi (E n(t)n(t+tau) = pi delta)
    num, den = G.num[0][0], G.den[0][0]
    A_, B_, C_ = -den[1] / den[0], 1.0, num[-1] / den[0]
    P = scipy.linalg.solve_continuous_lyapunov(np.array([[A_]]), -np.array([[math.pi * B_**2]]))
    assert C_**2 * P[0, 0] == pytest.approx(sigma**2, rel=1e-12)


def test_dryden_rejects_non_positive_convection():
    with pytest.raises(w.WindError, match="V - v_wp"):
        w.dryden_filter(10.0, 1000.0, "moderate", v_wp=14.0)


# ----------------------------------------------------------------------------- AR(1) sampler


def test_sampler_stationary_std_and_correlation():
    # constant flight point: a = V/L, stationary AR(1) with phi = exp(-a dt)
    h, V, dt, N = 12000.0, 50.0, 0.05, 200_000
    sigma = float(w.turbulence_sigma(h, "moderate"))
    a = V / float(w.turbulence_scale_length(h))
    phi = math.exp(-a * dt)
    t = np.arange(N) * dt
    x = w.Wind(turbulence="moderate").sample(t, h, V, seed_or_rng=1234)
    # mean of x^2 (known zero mean): Var = 2 sigma^4 (1 + phi^2) / ((1 - phi^2) N) for AR(1)
    s2 = np.mean(x**2)
    sd_s2 = sigma**2 * math.sqrt(2.0 * (1 + phi**2) / ((1 - phi**2) * N))
    assert abs(s2 - sigma**2) < 5.0 * sd_s2
    # lag-1 autocorrelation: Bartlett, Var(r1) ~ (1 - phi^2)/N
    r1 = np.sum(x[1:] * x[:-1]) / np.sum(x**2)
    assert abs(r1 - phi) < 5.0 * math.sqrt((1 - phi**2) / N)
    # lag-k: exp(-a k dt), check k = 10 loosely (Bartlett bound for AR(1))
    k = 10
    rk = np.sum(x[k:] * x[:-k]) / np.sum(x**2)
    var_rk = ((1 + phi**2) * (1 - phi ** (2 * k)) / (1 - phi**2) - 2 * k * phi ** (2 * k)) / N
    assert abs(rk - phi**k) < 5.0 * math.sqrt(var_rk)


def test_sampler_exact_recursion_nonuniform_grid():
    # reconstruct the standard normal draws: the recursion must be exactly the ZOH discretisation
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.01, 0.3, 400))
    h = np.linspace(0.0, 30000.0, t.size)
    V = np.linspace(0.0, 1500.0, t.size)
    prof = w.DESIGN_PROFILES["kourou-strong-10.5km"]
    wind = w.Wind(profile=prof, turbulence="severe")
    comp = wind.sample_components(t, h, V, 99)
    n = np.random.default_rng(99).standard_normal(t.size)
    L = w.turbulence_scale_length(h)
    a = np.maximum(V - prof(h), wind.v_min) / L
    phi = np.exp(-a[:-1] * np.diff(t))
    x = comp.turbulence
    sig = comp.sigma
    n_rec = (x[1:] - phi * x[:-1]) / (sig[:-1] * np.sqrt(1 - phi**2))
    np.testing.assert_allclose(n_rec, n[1:], rtol=1e-8, atol=1e-8)
    assert x[0] == pytest.approx(sig[0] * n[0])
    np.testing.assert_allclose(comp.steady, prof(h))
    np.testing.assert_allclose(wind.sample(t, h, V, 99), comp.total)


def test_sampler_seeding_and_gain():
    t = np.arange(0.0, 100.0, 0.05)
    h = 150.0 * t
    V = 10.0 * t
    wind = w.make_wind("kourou-strong-18.5km+moderate")
    x1 = wind.sample(t, h, V, 42)
    x2 = wind.sample(t, h, V, np.random.default_rng(42))
    x3 = wind.sample(t, h, V, 43)
    np.testing.assert_array_equal(x1, x2)
    assert not np.array_equal(x1, x3)
    assert np.all(np.isfinite(x1))
    # gain is linear for turbulence alone (with a profile the pole a also sees the scaled steady
    # wind, so only the steady part is exactly linear there)
    x_t = w.make_wind("moderate").sample(t, h, V, 42)
    x_g = w.make_wind({"turbulence": "moderate", "gain": 3}).sample(t, h, V, 42)
    np.testing.assert_allclose(x_g, 3.0 * x_t)
    comp = w.make_wind({"profile": "kourou-strong-18.5km", "gain": 3}).sample_components(t, h, V)
    np.testing.assert_allclose(comp.steady, 3.0 * w.DESIGN_PROFILES["kourou-strong-18.5km"](h))
    # no turbulence: deterministic, equal to the profile
    steady = w.make_wind("kourou-strong-18.5km").sample(t, h, V)
    np.testing.assert_allclose(steady, w.DESIGN_PROFILES["kourou-strong-18.5km"](h))
    np.testing.assert_array_equal(w.make_wind(None).sample(t, h, V), 0.0)


def test_sampler_input_validation():
    wind = w.Wind(turbulence="light")
    with pytest.raises(w.WindError, match="increasing"):
        wind.sample([0.0, 1.0, 1.0], 0.0, 10.0, 0)
    with pytest.raises(w.WindError, match="shape"):
        wind.sample([0.0, 1.0, 2.0], [0.0, 1.0], 10.0, 0)


def test_sample_to_pandas():
    comp = w.make_wind("moderate").sample_components([0.0, 0.1, 0.2], 1000.0, 100.0, 0)
    df = comp.to_pandas()
    assert list(df.columns) == ["h_m", "V_mps", "steady_mps", "turbulence_mps", "v_w_mps"]
    np.testing.assert_allclose(df["v_w_mps"].to_numpy(), comp.total)


# ----------------------------------------------------------------------------- make_wind


def test_make_wind_forms(tmp_path):
    assert w.make_wind(None) == w.Wind() == w.make_wind("none")
    assert w.make_wind("Moderate").turbulence == "moderate"
    wd = w.make_wind("kourou-strong-10.5km+severe")
    assert wd.profile is w.DESIGN_PROFILES["kourou-strong-10.5km"] and wd.turbulence == "severe"
    p = tmp_path / "my wind.csv"
    w.DESIGN_PROFILES["kourou-moderate-14km"].to_csv(p)
    assert w.make_wind(f"csv:{p}").profile.name == "my wind"
    assert w.make_wind(str(p) + "+light").turbulence == "light"
    assert w.make_wind(p).profile(14000.0) == pytest.approx(w.DESIGN_PROFILES["kourou-moderate-14km"](14000.0))
    assert w.make_wind({"turbulence": "light"}).profile is None
    assert w.make_wind("envelope-eq35").profile(10000.0) == pytest.approx(14.0)


@pytest.mark.parametrize("spec", ["kourou-strong", "hurricane", "kourou-strong-10.5km+extreme"])
def test_make_wind_unknown_lists_names(spec):
    with pytest.raises(w.WindError) as exc:
        w.make_wind(spec)
    msg = str(exc.value)
    assert "kourou-strong-10.5km" in msg and "moderate" in msg and "\n" not in msg


def test_make_wind_bad_dict_key():
    with pytest.raises(w.WindError, match="turbulence"):
        w.make_wind({"turbulance": "light"})


# ----------------------------------------------------------------------------- CSV


def test_csv_roundtrip(tmp_path):
    p = tmp_path / "ok.csv"
    p.write_text("# a comment\n\naltitude_m, speed_mps\n0,0\n1000,5 # trailing\n2000,10\n")
    prof = w.WindProfile.from_csv(p)
    assert prof.name == "ok" and "a comment" in prof.source
    np.testing.assert_allclose(prof([-1.0, 500.0, 1500.0, 5000.0]), [0.0, 2.5, 7.5, 10.0])


@pytest.mark.parametrize(
    "body,line,what",
    [
        ("altitude_m,speed_mps\n0,0\n1000,abc\n", 3, "non-numeric"),
        ("altitude_m,speed_mps\n0,0\n1000,5,7\n", 3, "2 columns"),
        ("# c\naltitude_m,speed_mps\n0,0\n2000,1\n1000,2\n", 5, "increasing"),
        ("altitude_m,speed_mps\n0,0\n1000,nan\n", 3, "NaN"),
        ("# header missing\n0,0\n1000,1\n", 2, "missing header"),
    ],
)
def test_csv_errors_name_file_and_line(tmp_path, body, line, what):
    p = tmp_path / "bad.csv"
    p.write_text(body)
    with pytest.raises(w.WindError, match=what) as exc:
        w.WindProfile.from_csv(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}:{line}:") and "\n" not in msg
    assert isinstance(exc.value, ValueError)


def test_csv_missing_and_empty(tmp_path):
    missing = tmp_path / "nope.csv"
    with pytest.raises(w.WindError, match="nope.csv"):
        w.get_profile(str(missing))
    empty = tmp_path / "empty.csv"
    empty.write_text("# only a comment\n")
    with pytest.raises(w.WindError, match="empty.csv.*missing header"):
        w.WindProfile.from_csv(empty)
    header_only = tmp_path / "header.csv"
    header_only.write_text("altitude_m,speed_mps\n")
    with pytest.raises(w.WindError, match="header.csv.*no data"):
        w.WindProfile.from_csv(header_only)


def test_profile_validation():
    with pytest.raises(w.WindError, match="increasing"):
        w.WindProfile("x", [0.0, 0.0], [1.0, 2.0])
    with pytest.raises(w.WindError, match="non-finite"):
        w.WindProfile("x", [0.0, 1.0], [1.0, np.inf])
    prof = w.WindProfile("x", [0.0, 1.0], [1.0, 2.0])
    with pytest.raises(ValueError):
        prof.speed[0] = 5.0  # read-only arrays: the frozen dataclass really is frozen


def test_get_profile_unknown():
    with pytest.raises(w.WindError, match="valid names: kourou-strong-10.5km"):
        w.get_profile("vv05")


def test_plot_wind_profiles():
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    ax = plot_wind_profiles()
    # one line per design profile + eq. 35 + the envelope max(eq. 35, QBO)
    assert len(ax.get_lines()) == len(w.DESIGN_PROFILES) + 2
    assert set(w.DESIGN_PROFILES) <= {ln.get_label() for ln in ax.get_lines()}
    ax2 = Figure().add_subplot()
    assert plot_wind_profiles(ax2) is ax2
