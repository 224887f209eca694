"""The aerodynamic deck from the outline (vegasim.mission._aero): textbook cases, identities, bad input.

Oracles, strongest first: the published closed forms of slender-body theory as Barrowman (1967)
gives them (a cone: CN_alpha = 2 at 2/3 of its length; a conical transition: 2 (d2^2 - d1^2)/d^2
at L/3 (1 + (1 - d1/d2)/(1 - (d1/d2)^2)) behind its front; a cylinder: 0), the identity
x_cp = L - V/S_base of a pointed body, and the values RocketPy 1.13.0 (an independent
implementation of Barrowman's body terms: rocketpy.NoseCone, rocketpy.Tail) printed for the same
shapes on 2026-12-27.
"""
from __future__ import annotations

import math
import pathlib
import shutil

import numpy as np
import pytest

from vegasim.mission import (MissionError, Outline, derive_aero_tables, load_mission, read_outline,
                             read_normal_force_distribution, slender_body_distribution)

MISSION = pathlib.Path(__file__).resolve().parents[1] / "missions" / "vv05-like"
# the arithmetic is closed form per frustum: agreement to rounding (1e-12 relative) is the check
EXACT = 1e-12


def _s(r):
    return math.pi * r * r


def test_cone_barrowman():
    """A cone of length L and base radius R: CN_alpha = 2 at 2 L/3 (Barrowman 1967, nose cone;
    RocketPy NoseCone(kind='conical', length=1, base_radius=0.5): clalpha 2.0, cpz 0.66667)."""
    d = slender_body_distribution(Outline(np.array([0.0, 1.0]), np.array([0.0, 0.5])), _s(0.5))
    assert d.cn_alpha == pytest.approx(2.0, rel=EXACT)
    assert d.x_cp == pytest.approx(2.0 / 3.0, rel=EXACT)


def test_cone_cylinder_adds_nothing_behind_the_shoulder():
    """A cone-cylinder: the cylinder carries no potential normal force (Barrowman: body CN_alpha = 0),
    so CN_alpha and x_cp are the nose cone's whatever the cylinder's length."""
    for length in (1.0, 10.0):
        o = Outline(np.array([0.0, 2.0, 2.0 + length]), np.array([0.0, 0.5, 0.5]))
        d = slender_body_distribution(o, _s(0.5))
        assert d.cn_alpha == pytest.approx(2.0, rel=EXACT)
        assert d.x_cp == pytest.approx(4.0 / 3.0, rel=EXACT)
        assert d.panel_cn[1] == 0.0


@pytest.mark.parametrize("r1, r2, length, cn_rocketpy, cp_rocketpy", [
    (0.95, 1.50, 0.80, 1.1977777777777778, 0.42993197278911566),    # the bundled flare (P80 front skirt)
    (1.30, 0.95, 0.88, -0.7000000000000002, 0.4171851851851852),    # the fairing's boat-tail
])
def test_conical_transition_barrowman_and_rocketpy(r1, r2, length, cn_rocketpy, cp_rocketpy):
    """A flare and a boat-tail behind a cylinder of the reference radius 1.5 m: Barrowman's
    conical-transition formulas, and RocketPy's Tail(top_radius, bottom_radius, length,
    rocket_radius=1.5) values (to their printed 16 digits: same closed form)."""
    xp = 3.0
    o = Outline(np.array([0.0, xp, xp + length]), np.array([r1, r1, r2]))
    d = slender_body_distribution(o, _s(1.5))
    cn_barrowman = 2 * ((2 * r2) ** 2 - (2 * r1) ** 2) / 3.0**2
    q = r1 / r2
    cp_barrowman = xp + length / 3 * (1 + (1 - q) / (1 - q * q))
    assert d.cn_alpha == pytest.approx(cn_barrowman, rel=EXACT)
    assert d.cn_alpha == pytest.approx(cn_rocketpy, rel=EXACT)
    assert d.x_cp == pytest.approx(cp_barrowman, rel=EXACT)
    assert d.x_cp - xp == pytest.approx(cp_rocketpy, rel=EXACT)


def test_tangent_ogive_volume_identity():
    """A pointed body's slender-body CP is L - V/S_base (integrate x dS by parts). The tangent
    ogive of the bundled fairing (L = 3.2 m, R = 1.3 m) on 2000 frusta: the frusta's V is exact
    for them, so the identity holds to rounding; RocketPy's NoseCone(kind='tangent') gives cpz
    1.414947569761328 (its exact ogive volume), which the 2000 frusta reach within 1e-6 m (the
    discretisation of the curved wall, O(h^2))."""
    R, L = 1.3, 3.2
    rho = (R * R + L * L) / (2 * R)
    x = np.linspace(0.0, L, 2001)
    r = np.sqrt(np.maximum(rho**2 - (L - x) ** 2, 0.0)) + R - rho
    r[0] = 0.0
    d = slender_body_distribution(Outline(x, r), _s(1.5))
    # frustum volumes, exactly
    v = np.sum(math.pi * np.diff(x) * (r[:-1] ** 2 + r[:-1] * r[1:] + r[1:] ** 2) / 3)
    assert d.x_cp == pytest.approx(L - v / _s(R), rel=1e-12)
    assert d.cn_alpha == pytest.approx(2 * (R / 1.5) ** 2, rel=EXACT)   # 1.50222 as RocketPy's clalpha
    assert abs(d.x_cp - 1.414947569761328) < 1e-6


def test_ahead_against_quadrature():
    """The closed-form force and moment ahead of a station agree with adaptive quadrature
    (scipy.integrate.quad) of the same linear intensities, panel by panel (two methods; quad's
    default tolerance 1.5e-8 bounds the difference)."""
    from scipy.integrate import quad

    o = read_outline(MISSION / "outline.csv")
    d = slender_body_distribution(o, _s(1.5))
    for x in (2.0, 7.0, 11.6, 18.0, 25.0, 30.0):
        cn_q = mom_q = 0.0
        for a, b, qa, qb in zip(d.x_fwd, d.x_aft, d.dcn_fwd, d.dcn_aft):
            c = min(max(x, a), b)
            if c <= a:
                continue
            f = lambda s_, a=a, b=b, qa=qa, qb=qb: qa + (qb - qa) * (s_ - a) / (b - a)  # noqa: E731
            cn_q += quad(f, a, c)[0]
            mom_q += quad(lambda s_: f(s_) * (x - s_), a, c)[0]
        cn, mom = d.ahead(x)
        assert cn[0] == pytest.approx(cn_q, rel=1e-8, abs=1e-10)
        assert mom[0] == pytest.approx(mom_q, rel=1e-8, abs=1e-10)
    cn, mom = d.ahead(30.0)
    assert cn[0] == pytest.approx(d.cn_alpha, rel=EXACT)
    assert 30.0 - mom[0] / cn[0] == pytest.approx(d.x_cp, rel=EXACT)


def test_bundled_deck():
    """The bundled vv05-like deck: a body whose base is the reference diameter has CN_alpha = 2
    exactly (Ward 1949); the CP is the nose (1.50 at 1.41 m), boat-tail (-0.70 at 6.72 m) and flare
    (1.20 at 17.92 m) combined; the tables equal a regeneration from outline.csv (they are derived)."""
    m = load_mission("vv05-like")
    aero = m.tables["aero"]
    assert np.allclose(aero["CN_alpha"], 2.0, rtol=1e-6)      # 6 printed digits
    assert np.allclose(aero["x_cp"], 9.45281, rtol=1e-6)
    dist = read_normal_force_distribution(MISSION)
    assert dist.cn_alpha == pytest.approx(2.0, rel=1e-7)       # 8 printed digits
    deck, fresh = derive_aero_tables(MISSION, aero["mach"], aero["CA"], "test", write=False)
    assert np.allclose(deck["x_cp"], aero["x_cp"], rtol=1e-6)
    assert np.allclose(fresh.dcn_aft, dist.dcn_aft, rtol=1e-7, atol=1e-12)



@pytest.mark.parametrize("name", ["vv05-like", "vega-c-like"])
def test_bundled_decks_cp_is_the_volume_identity(name):
    """Both bundled decks against slender-body theory's volume identity: with the base at the
    reference area, CN_alpha = 2 and x_cp = L - V/S_ref (integrate x dS/dx by parts), V the volume of
    the outline's frusta, pi h (r1^2 + r1 r2 + r2^2)/3 each: an oracle that never forms the
    distribution. aero.csv prints 6 significant digits: half a unit in the last is at most 5e-6
    relative."""
    import pandas as pd

    m = load_mission(name)
    out = pd.read_csv(pathlib.Path(m.path) / "outline.csv", comment="#")
    x, r = out["x"].to_numpy(), out["radius"].to_numpy()
    vol = float(np.sum(np.pi * np.diff(x) * (r[:-1] ** 2 + r[:-1] * r[1:] + r[1:] ** 2) / 3))
    s_ref = m.s_ref
    assert np.pi * r[-1] ** 2 == pytest.approx(s_ref, rel=1e-12)  # the base is the reference area
    aero = m.tables["aero"]
    assert np.allclose(aero["CN_alpha"], 2.0, rtol=1e-6)
    assert np.allclose(aero["x_cp"], x[-1] - vol / s_ref, rtol=5e-6, atol=0)

def _folder(tmp_path, outline_text):
    dst = tmp_path / "m"
    shutil.copytree(MISSION, dst)
    (dst / "outline.csv").write_text(outline_text)
    return dst


HEAD = "# x [m]: test\n# radius [m]: test\nx,radius\n"


@pytest.mark.parametrize("body, field", [
    ("0,0\n3,1.3\n2.5,1.3\n30,1.5\n", "'x'"),          # non-monotonic
    ("0,0\n3,1.3\n6,-0.5\n30,1.5\n", "'radius'"),        # negative radius
    ("0,0\n3,1.3\n40,1.5\n", "'x'"),                    # longer than the vehicle
])
def test_bad_outline_one_line(tmp_path, body, field):
    folder = _folder(tmp_path, HEAD + body)
    with pytest.raises(MissionError) as e:
        derive_aero_tables(folder, [0.0, 1.0], [0.2, 0.3], "test", write=False)
    msg = str(e.value)
    assert "\n" not in msg and "outline.csv" in msg and field in msg
