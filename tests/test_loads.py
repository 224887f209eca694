"""Loads of the trimmed vehicle and the Qalpha envelope (vegasim.loads).

Oracles: a hand calculation written here from the raw mission files (stack.csv,
stack_items.csv, mission.toml, thrust.csv, outline.csv, parsed with csv/tomllib: the normal force
integrated numerically along the outline, the walls from their mass and construction, NASA
SP-8007's knock-downs and interaction formula typed in from the report) at two Mach numbers; limiting cases with closed forms (no inertia relief: the aerodynamic moment alone;
CP at the CG of a uniform rod: M(L/2) = -N L/8); the equilibrium of the free-free trimmed
vehicle (the moment vanishes at both ends); the bundled table against a regeneration.
"""
import csv
import io
import math

import numpy as np
import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

import vegasim
from vegasim import MissionError
from vegasim.mission import check_derived
from vegasim.structure import (KPA_DEG, Grain, Segment, Stack, derive_qalpha_envelope_table, load_stack,
                               qalpha_envelope, unit_bending_moment)

_UNIT = {"m": 1.0, "kg": 1.0, "kg m^2": 1.0, "-": 1.0, "bar": 1e5, "kg/m^3": 1.0, "s": 1.0}


def _rows(path):
    body = "\n".join(ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#"))
    return list(csv.DictReader(io.StringIO(body)))


def _hand(mission, t):
    """The envelope at time t by hand: the minimum over the ends of the checked segments."""
    folder = mission.path
    doc = tomllib.loads((folder / "mission.toml").read_text())

    def v(sec, key):
        e = doc[sec][key]
        return e["value"] * _UNIT[e["unit"]]

    segs = _rows(folder / "stack.csv")
    items = [r for r in _rows(folder / "stack_items.csv") if r["name"] != "nozzle"]
    x_pvp = v("geometry", "x_pvp")
    pieces = []  # (x_from, x_to, mass) uniform line masses, and point masses (x_attach, x_cg, mass)
    for s in segs:
        pieces.append((float(s["x_fwd"]), float(s["x_aft"]), float(s["m_struct"]) + float(s["m_fill"])))
    th = _rows(folder / "thrust.csv")
    tt = np.array([float(r["t"]) for r in th])
    md = np.array([float(r["mdot"]) for r in th])
    Tv = np.array([float(r["thrust_vac"]) for r in th])
    grid = np.union1d(tt[tt < t], [t])
    burnt = np.trapezoid(np.interp(grid, tt, md), grid)
    g_fwd, g_aft = v("structure", "grain_x_fwd"), v("structure", "grain_x_aft")
    pieces.append((g_fwd, g_aft, v("mass", "p80_propellant") - burnt))
    points = [(float(r["x_attach"]), float(r["x_cg"]), float(r["mass"])) for r in items]
    points.append((x_pvp, x_pvp - v("nozzle", "l_n"), v("nozzle", "m_n")))
    m = sum(p[2] for p in pieces) + sum(p[2] for p in points)
    x_cg = (sum(p[2] * (p[0] + p[1]) / 2 for p in pieces) + sum(p[2] * p[1] for p in points)) / m

    tr = vegasim.nominal_trajectory(mission)
    ti = tr.index.to_numpy()
    mach, acc, D = (float(np.interp(t, ti, tr[c].to_numpy())) for c in ("mach", "acc", "D"))
    # the normal force along the outline, (2/S_ref) dS/dx per unit CN, integrated numerically frustum
    # by frustum (the integrands are polynomials of degree 2: 2001 trapezoid points are within 1e-7)
    s_ref = math.pi * v("geometry", "diameter") ** 2 / 4
    ol = _rows(folder / "outline.csv")
    ox, orad = np.array([float(r["x"]) for r in ol]), np.array([float(r["radius"]) for r in ol])
    fr = [np.linspace(ox[k], ox[k + 1], 2001) for k in range(len(ox) - 1)]
    dSdx = [np.gradient(math.pi * np.interp(u, ox, orad) ** 2, u) for u in fr]

    def aero_ahead(x):  # (2 int dS/ds (x - s) ds, frontal area ahead) over s < x
        mom = front = 0.0
        for u, g in zip(fr, dSdx):
            k = u <= x
            if k.sum() > 1:
                mom += 2 * np.trapezoid(g[k] * (x - u[k]), u[k])
                if g[k][0] > 0:
                    front += np.trapezoid(g[k], u[k])
        return mom, front

    N = 2 * math.pi * orad[-1] ** 2                       # S_ref CN_alpha = 2 S_base
    mom_all, front_all = aero_ahead(ox[-1])
    x_cp = ox[-1] - mom_all / N
    F = N * (x_cg - x_cp) / (x_pvp - x_cg)
    a = (N + F) / m
    fos, p_c = v("structure", "ultimate_factor"), v("structure", "chamber_pressure")
    ratio = float(np.interp(t, tt, Tv)) / Tv.max()
    nu = 0.3

    best = (math.inf, None)
    for s in segs:
        if not s["sigma_c"]:
            continue
        R, E, sc = float(s["radius"]), float(s["E"]) * 1e9, float(s["sigma_c"]) * 1e6
        L = float(s["x_aft"]) - float(s["x_fwd"])
        if s.get("wall") == "sandwich":
            areal = float(s["wall_mass"]) / (2 * math.pi * R * L)
            tf = (areal - float(s["core_depth"]) * float(s["core_density"])) / (2 * float(s["wall_density"]))
            h = float(s["core_depth"]) + tf
            n_cl = 2 * E * tf * h / (R * math.sqrt(1 - nu**2))           # SP-8007 sandwich
            phi = math.sqrt(R / (h / (2 * math.sqrt(1 - nu**2)))) / 29.8
            n_mat = 2 * tf * sc
        else:
            tw = (float(s["wall_mass"]) / (float(s["wall_density"]) * 2 * math.pi * R * L)
                  if s.get("wall") == "monolithic" else float(s["thickness"]))
            n_cl = E * tw**2 / (R * math.sqrt(3 * (1 - nu**2)))
            phi = math.sqrt(R / tw) / 16
            n_mat = sc * tw
        P_allow = 2 * math.pi * R * min((1 - 0.901 * (1 - math.exp(-phi))) * n_cl, n_mat) / fos
        M_allow = math.pi * R**2 * min((1 - 0.731 * (1 - math.exp(-phi))) * n_cl, n_mat) / fos
        holds_grain = float(s["x_aft"]) > g_fwd and float(s["x_fwd"]) < g_aft
        p = p_c * ratio if holds_grain else 0.0
        for x in (float(s["x_fwd"]), float(s["x_aft"])):
            m_ah = lever = 0.0
            for a0, b0, mass in pieces:
                c = min(max(x, a0), b0)
                m_ah += mass * (c - a0) / (b0 - a0)
                lever += mass / (b0 - a0) * ((x - a0) ** 2 - (x - c) ** 2) / 2
            for xa, xc, mass in points:
                if xa < x:
                    m_ah += mass
                    lever += mass * (x - xc)
            mom, front = aero_ahead(x)
            Mu = mom + F * max(x - x_pvp, 0.0) - a * lever
            P = m_ah * acc + D * front / front_all
            Ma = M_allow * (1 - (P - p * math.pi * R**2) / P_allow)    # SP-8007 interaction
            q = Ma / abs(Mu) if Mu != 0 else math.inf
            if q < best[0]:
                best = (q, (x, s["name"], Ma, abs(Mu)))
    return best


@pytest.mark.parametrize("mach", [1.5, 3.0])
def test_envelope_equals_hand_calculation(mission, mach):
    tr = vegasim.nominal_trajectory(mission)
    flying = tr[tr["V"] > 0]
    t = float(np.interp(mach, flying["mach"].to_numpy(), flying.index.to_numpy()))
    q_hand, (x, name, Ma, Mu) = _hand(mission, t)
    env = qalpha_envelope("vv05-like", t=[t])
    # same physics, the aerodynamic load integrated numerically by hand: 1e-6 relative (the
    # quadrature's error is below 1e-7; the library also checks stations inside the segments, the
    # minimum sits at a segment end here)
    assert env.qalpha_max[0] == pytest.approx(q_hand, rel=1e-6)
    assert env.segment[0] == name and env.x_crit[0] == pytest.approx(x, abs=1e-12)
    assert env.M_allow[0] == pytest.approx(Ma, rel=1e-6) and env.M_unit[0] == pytest.approx(Mu, rel=1e-6)
    # the bundled table samples the 1 s grid at 0.1 Mach steps: within 2 % of the exact
    # value (measured 0.3 % at Mach 1.5 and 0.03 % at 3)
    assert mission.qalpha_max(mach) == pytest.approx(q_hand, rel=2e-2)


def test_no_relief_is_the_aerodynamic_moment(mission):
    st = load_stack("vv05-like")
    x = np.linspace(0.0, 30.0, 61)
    M = unit_bending_moment(st, 50.0, x, 2.1, 6.8, mission.s_ref, inertia_relief=False)
    np.testing.assert_allclose(M, mission.s_ref * 2.1 * np.maximum(x - 6.8, 0.0), rtol=1e-15)


def _uniform_stack(L=20.0, mass=1000.0):
    seg = Segment(name="rod", group="g", x_fwd=0.0, x_aft=L, m_struct=mass, m_fill=0.0, radius=1.0,
                  thickness=0.01, E=70e9, EI=1e9)
    return Stack(folder=None, segments=(seg,), items=(), grain=Grain(0.0, L, 0.5, 1000.0, 0.0), damping=(0.01,),
                 element_length=0.5, x_pvp=L, x_ins=0.0, burn_time=10.0, length=L,
                 burn_t=np.array([0.0, 10.0]), burn_mass=np.zeros(2), burn_mdot=np.zeros(2))


def test_cp_at_cg_of_a_uniform_rod():
    """No trim force; the rod accelerates as a whole: M(x) = N [(x - L/2)^+ - x^2/(2L)]."""
    L, S, cn = 20.0, 3.0, 2.0
    st = _uniform_stack(L)
    x = np.linspace(0.0, L, 41)
    M = unit_bending_moment(st, 0.0, x, cn, L / 2, S)
    N = S * cn
    np.testing.assert_allclose(M, N * (np.maximum(x - L / 2, 0.0) - x**2 / (2 * L)), atol=1e-12 * N * L)
    assert M[20] == pytest.approx(-N * L / 8, rel=1e-12)


@pytest.mark.parametrize("t", [1.0, 50.0, 100.0])
def test_trimmed_vehicle_is_in_equilibrium(mission, t):
    st = load_stack("vv05-like")
    x = np.array([0.0, 5.0, st.x_aft])
    M = unit_bending_moment(st, t, x, 2.0, 6.5, mission.s_ref)
    scale = mission.s_ref * 2.0 * st.x_aft
    assert abs(M[0]) < 1e-12 * scale and abs(M[2]) < 1e-12 * scale  # both free ends
    # relief: the trimmed moment stays well under the aerodynamic moment alone
    x = np.linspace(10.0, 25.0, 16)
    Mr = unit_bending_moment(st, t, x, 2.0, 6.5, mission.s_ref)
    M0 = unit_bending_moment(st, t, x, 2.0, 6.5, mission.s_ref, inertia_relief=False)
    assert np.all(np.abs(Mr) < M0)


def test_bundled_envelope_is_current_and_regenerates(mission):
    check_derived(mission.path, "qalpha_envelope.csv")  # registered and current
    df = derive_qalpha_envelope_table("vv05-like", write=False)
    tab = mission.tables["qalpha_envelope"]
    np.testing.assert_allclose(tab["mach"], df["mach"], rtol=1e-6)  # 6 printed digits
    np.testing.assert_allclose(tab["qalpha_max"], df["qalpha_max"], rtol=1e-5)  # 6 printed digits
    assert df["qalpha_max"].min() / KPA_DEG > 100  # a finite, positive envelope


@pytest.mark.parametrize("fname,old,new,match", [
    ("stack.csv", "0.0077,45,9.4,300,", "0.0077,45,9.4,-300,", r"stack.csv: field 'sigma_c': non-positive allowable"),
    ("mission.toml", "ultimate_factor = { value = 1.25,", "ultimate_factor = { value = 0.9,",
     r"field 'structure.ultimate_factor'.*non-physical"),
])
def test_bad_loads_input(mission_copy, edit, fname, old, new, match):
    edit(mission_copy / fname, old, new)
    with pytest.raises(MissionError, match=match):
        qalpha_envelope(mission_copy, t=[50.0])


def test_nothing_to_check(mission_copy):
    p = mission_copy / "stack.csv"
    rows = p.read_text().splitlines()
    out = []
    for ln in rows:
        if ln and not ln.startswith("#") and not ln.startswith("name,"):
            parts = ln.split(",", 11)
            parts[10] = ""
            ln = ",".join(parts)
        out.append(ln)
    p.write_text("\n".join(out) + "\n")
    with pytest.raises(MissionError, match=r"stack.csv: field 'sigma_c': no segment gives a compressive allowable"):
        qalpha_envelope(mission_copy, t=[50.0])


def test_distributed_load_on_a_uniform_rod():
    """A uniform free-free rod under a linearly growing normal load q0 s/L (a cone's slender-body
    distribution), trimmed at its aft end: N = q0 L/2 at 2L/3, F = -N/3, a = 2N/(3m), and by
    hand M(x) = q0 x^2 (x - L)/(6 L) (zero at both ends); a uniform load gives M = 0 everywhere."""
    from vegasim.mission import NormalForceDistribution

    L, S = 20.0, 3.0
    st = _uniform_stack(L)
    x = np.linspace(0.0, L, 41)
    q0 = 0.2
    cone = NormalForceDistribution(np.array([0.0]), np.array([L]), np.array([0.0]), np.array([q0]))
    M = unit_bending_moment(st, 0.0, x, cone.cn_alpha, 0.0, S, distribution=cone)
    np.testing.assert_allclose(M, S * q0 * x**2 * (x - L) / (6 * L), atol=1e-12 * S * q0 * L * L)
    flat = NormalForceDistribution(np.array([0.0]), np.array([L]), np.array([q0]), np.array([q0]))
    M = unit_bending_moment(st, 0.0, x, flat.cn_alpha, 0.0, S, distribution=flat)
    np.testing.assert_allclose(M, 0.0, atol=1e-12 * S * q0 * L * L)


def test_distributed_moment_differs_from_the_point_force(mission):
    """The bundled outline's load: same total and CP as the point force, so the same trim and the
    same moment behind the last loaded panel (the flare, from 18.29 m); ahead of it the moments differ."""
    from vegasim.mission import read_normal_force_distribution

    st = load_stack("vv05-like")
    dist = read_normal_force_distribution(mission.path)
    x = np.array([11.6, 17.0, 20.0, 25.0])
    Md = unit_bending_moment(st, 50.0, x, dist.cn_alpha, dist.x_cp, mission.s_ref, distribution=dist)
    Mp = unit_bending_moment(st, 50.0, x, dist.cn_alpha, dist.x_cp, mission.s_ref)
    np.testing.assert_allclose(Md[2:], Mp[2:], rtol=1e-12)
    assert abs(Md[0] / Mp[0] - 1) > 0.01


def test_wall_allowables_by_hand():
    """The monolithic wall with the axial knock-down for both loads is the former envelope's
    allowable; the sandwich follows SP-8007's sandwich formula typed in here."""
    from vegasim.structure import wall_allowables

    R, t, E, sc, fos = 0.95, 0.004, 52e9, 400e6, 1.25
    seg = Segment(name="w", group="g", x_fwd=0.0, x_aft=1.0, m_struct=100.0, m_fill=0.0, radius=R,
                  thickness=t, E=E, EI=1.0, sigma_c=sc)
    s_cl = E * t / (R * math.sqrt(3 * (1 - 0.3**2)))
    g_a = 1 - 0.901 * (1 - math.exp(-math.sqrt(R / t) / 16))
    g_b = 1 - 0.731 * (1 - math.exp(-math.sqrt(R / t) / 16))
    w = wall_allowables(seg, fos, "axial")
    assert w.P_allow == pytest.approx(2 * math.pi * R * t * g_a * s_cl / fos, rel=1e-14)
    assert w.M_allow == pytest.approx(math.pi * R**2 * t * g_a * s_cl / fos, rel=1e-14)
    assert wall_allowables(seg, fos).M_allow == pytest.approx(math.pi * R**2 * t * g_b * s_cl / fos, rel=1e-14)
    tf, c = 0.001, 0.025
    sw = Segment(name="s", group="g", x_fwd=0.0, x_aft=1.0, m_struct=100.0, m_fill=0.0, radius=R,
                 thickness=2 * tf, E=E, EI=1.0, sigma_c=sc, wall="sandwich", core_depth=c, face_thickness=tf)
    h = c + tf
    n_cl = 2 * E * tf * h / (R * math.sqrt(1 - 0.3**2))
    phi = math.sqrt(R / (h / (2 * math.sqrt(1 - 0.3**2)))) / 29.8
    n_a = min((1 - 0.901 * (1 - math.exp(-phi))) * n_cl, 2 * tf * sc)
    assert wall_allowables(sw, fos).P_allow == pytest.approx(2 * math.pi * R * n_a / fos, rel=1e-14)


def test_frontal_drag_share(mission):
    """Behind the fairing's nose the frontal area ahead is the nose's (2.6 m) of nose plus flare
    (1.9 to 3.0 m): 1.3^2 / (1.3^2 + 1.5^2 - 0.95^2)."""
    from vegasim.mission import read_normal_force_distribution
    from vegasim.structure import drag_share

    dist = read_normal_force_distribution(mission.path)
    share = drag_share([0.0, 11.6, 30.0], dist)
    # the distribution file prints 8 digits
    np.testing.assert_allclose(share, [0.0, 1.3**2 / (1.3**2 + 1.5**2 - 0.95**2), 1.0], rtol=1e-7)
    np.testing.assert_allclose(drag_share([11.6], dist, "nose"), 1.0)


def test_band_brackets_the_envelope(mission):
    """Each variant changes one assumption: the axial knock-down is lower than the bending one,
    so that variant never raises the envelope; the bundled band brackets the nominal curve."""
    from vegasim.structure import envelope_band

    band = envelope_band("vv05-like", t=[40.0, 53.0])
    assert set(band) >= {"nominal", "knockdown axial for bending", "drag at the nose"}
    assert np.all(band["knockdown axial for bending"].qalpha_max <= band["nominal"].qalpha_max)
    tab = mission.tables["qalpha_envelope"]
    assert np.all(tab["qalpha_low"] <= tab["qalpha_max"]) and np.all(tab["qalpha_max"] <= tab["qalpha_high"])


@pytest.mark.parametrize("old,new,field", [
    (",sandwich,75,", ",honeycomb,75,", "'wall'"),                 # unknown wall type
    (",sandwich,75,", ",sandwich,750,", "'wall_mass'"),            # more than m_struct
    ("0.95,,52,20,400,sandwich,75", "0.95,0.004,52,20,400,sandwich,75", "'thickness'"),  # both given
])
def test_bad_wall_one_line(mission_copy, edit, old, new, field):
    edit(mission_copy / "stack.csv", old, new)
    with pytest.raises(MissionError) as e:
        load_stack(mission_copy)
    msg = str(e.value)
    assert "\n" not in msg and "stack.csv" in msg and f"field {field}" in msg
