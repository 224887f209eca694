"""vegasim.thrust: a thrust table from an estimated shape and the public impulse."""
import math
import shutil

import numpy as np
import pytest

import vegasim
from vegasim import MissionError
from vegasim.mission import P0, check_derived, data_digest, derive_thrust_table, thrust_curve


def test_impulse_propellant_and_start_thrust_are_the_public_ones():
    tk = [0.0, 0.5, 3.0, 20.0, 60.0, 79.0, 80.0]
    sk = [0.0, 1.0, 1.0, 1.2, 0.8, 0.3, 0.0]
    tc = thrust_curve(tk, sk, burn_time=80.0, total_impulse=1.0e8, start_thrust_vac=1.5e6, propellant_mass=3.6e4)
    # identities of the construction: the trapezoid integrals are solved for exactly (round-off only)
    assert np.trapezoid(tc.thrust_vac, tc.t) == pytest.approx(1.0e8, rel=1e-12)
    assert np.trapezoid(tc.mdot, tc.t) == pytest.approx(3.6e4, rel=1e-12)
    assert tc.isp_eff == pytest.approx(1.0e8 / (3.6e4 * 9.80665), rel=1e-15)
    # before the ramp the shape is the start thrust times the knots, unscaled
    early = tc.t <= 3.0
    assert np.allclose(tc.thrust_vac[early], 1.5e6 * np.interp(tc.t[early], tk, sk), rtol=1e-15, atol=0)
    # after the ramp, shape times the closed-form scale
    late = tc.t >= 15.0
    assert np.allclose(tc.thrust_vac[late], tc.scale * 1.5e6 * np.interp(tc.t[late], tk, sk), rtol=1e-14, atol=0)
    assert tc.t[0] == 0.0 and tc.t[-1] == 80.0 and np.all(np.diff(tc.t) > 0)


def test_constant_thrust_closed_form():
    # a rectangle with linear ramps of 1 s: impulse T (B - 1), so the scale is exactly 1 when
    # the public impulse is that
    T, B = 2.0e6, 60.0
    tc = thrust_curve([0.0, 1.0, B - 1.0, B], [0.0, 1.0, 1.0, 0.0], B, T * (B - 1.0), T, 5.0e4, step=0.5,
                      ramp=(2.0, 4.0))
    assert tc.scale == pytest.approx(1.0, abs=1e-12)
    assert tc.thrust_vac[(tc.t >= 1.0) & (tc.t <= B - 1.0)] == pytest.approx(T, rel=1e-12)


@pytest.mark.parametrize("kw,match", [
    (dict(t_knots=[0.0, 50.0, 79.0], shape=[0.0, 1.0, 0.0]), "from 0 to the burn time 80"),
    (dict(t_knots=[0.0, 50.0, 50.0, 80.0], shape=[0.0, 1.0, 1.0, 0.0]), "increase strictly"),
    (dict(t_knots=[0.0, 50.0, 80.0], shape=[0.0, -1.0, 0.0]), ">= 0"),
    (dict(t_knots=[0.0, 50.0, 80.0], shape=[0.0, 1.0, 0.0], ramp=(30.0, 20.0)), "ramp"),
    (dict(t_knots=[0.0, 50.0, 80.0], shape=[0.0, 1.0, 0.0], propellant_mass=-1.0), "propellant_mass must be"),
    # the ignition transient alone (0-3 s at 1.5 MN) delivers more than a 1 MN s impulse
    (dict(t_knots=[0.0, 0.5, 79.0, 80.0], shape=[0.0, 1.0, 1.0, 0.0], total_impulse=1.0e6), "negative scale"),
])
def test_bad_shape_is_refused(kw, match):
    args = dict(burn_time=80.0, total_impulse=1.0e8, start_thrust_vac=1.5e6, propellant_mass=3.6e4)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        thrust_curve(**args)


def test_bundled_thrust_table_is_reproduced(tmp_path):
    # the bundled vv05-like thrust.csv comes from this function with the knots of its
    # derive_tables.py: regenerating it in a copy gives the same data, and the record is current
    dst = tmp_path / "m"
    shutil.copytree(vegasim.mission.MISSIONS_DIR / "vv05-like", dst)
    bt = vegasim.load_mission(dst).burn_time
    # the knots of derive_tables.py (fitted to the VV01 timeline, issue 23), written out: the test
    # fails if the script's knots and the bundled table part
    tk = [0.0, 0.4, 3.0, 15.0, 25.0, 40.0, 50.0, 62.0, 75.0, 92.0, 100.0, 104.0, 107.0, bt - 1.0, bt]
    sk = [0.0, 1.0, 1.07, 1.2185, 1.0246, 0.7277, 1.0279, 1.1764, 0.951, 0.56, 0.56, 0.46, 0.27, 0.08, 0.0]
    src = (vegasim.mission.MISSIONS_DIR / "vv05-like" / "derive_tables.py").read_text()
    assert "t_knots = [0.0, 0.4, 3.0, 15.0, 25.0, 40.0, 50.0, 62.0, 75.0, 92.0, 100.0, 104.0, 107.0," in src
    assert "shape = [0.0, 1.0, 1.07, 1.2185, 1.0246, 0.7277, 1.0279, 1.1764, 0.951, 0.56, 0.56, 0.46, 0.27, 0.08, 0.0]" in src
    before = data_digest(dst / "thrust.csv")
    tc = derive_thrust_table(dst, tk, sk, "P80 thrust-time curve (vacuum) and mass flow.")
    assert data_digest(dst / "thrust.csv") == before
    check_derived(dst, "thrust.csv")
    d = vegasim.load_mission(dst).value("propulsion", "nozzle_exit_diameter")
    assert tc.start_thrust_vac == 2.3e6 + P0 * math.pi * d**2 / 4


def test_missing_shape_input_names_the_file(tmp_path):
    dst = tmp_path / "m"
    shutil.copytree(vegasim.mission.MISSIONS_DIR / "vv05-like", dst)
    with pytest.raises(MissionError, match=r"m/knots.csv: not found \(an input of the thrust table\)"):
        derive_thrust_table(dst, [0.0, 1.0, 109.0, 110.0], [0.0, 1.0, 1.0, 0.0], "t", inputs=("knots.csv",))
