"""Tests for vegasim.baseline: design formulas, gain signs, Table 2 nominal margins, filters, CLI.

Oracles: the PD/drift formulas against the closed-loop polynomials they are derived from
(identities), then the margins reading of the full loop (bending, actuator, exact delay) against
Table 2 and against closed-loop eigenvalues (Pade delay).
"""
from __future__ import annotations

import dataclasses
import pathlib

import numpy as np
import pytest

import vegasim
from vegasim.analysis import margins_table, nominal_requirements
from vegasim.controller import baseline_gains, baseline_schedule, design_point, drift_gains, pd_gains


@pytest.fixture(scope="module")
def schedule(mission):
    return baseline_schedule(mission)


@pytest.fixture(scope="module")
def table(mission, schedule):
    return margins_table(mission, schedule, delay="exact")


def test_schedule_read_from_the_rule_file_and_deterministic(mission):
    """The schedule is the rule file's closed-form gains (no search: the controller layer cannot
    import the search, import-linter checks it; it said so by a wall time under 5 s, which a loaded
    machine missed), the same from two Mission objects."""
    m2 = vegasim.load_mission("vv05-like")
    a = baseline_schedule(m2)
    assert pathlib.Path(a.meta["rule"]) == m2.path / "baseline_rule.csv"
    m3 = vegasim.load_mission("vv05-like")
    b = baseline_schedule(m3)
    np.testing.assert_array_equal(a.table(), b.table())
    assert list(a.t) == list(mission.design_points)


def test_gain_signs(mission):
    df = baseline_gains(mission)
    assert list(df.columns) == ["t", "Kp", "Kd", "Kz", "Kzd"]
    assert len(df) == 9
    assert (df["Kp"] > 0).all() and (df["Kd"] > 0).all()
    assert (df["Kz"] < 0).all() and (df["Kzd"] < 0).all()
    # same order of magnitude as the public VEGA-like LPV set (Kp 0.63-1.80, Kd 0.21-0.52, ...)
    assert df["Kp"].between(0.3, 3.0).all() and df["Kd"].between(0.1, 1.5).all()
    # (Kzd at 5 s is -0.0104 with the rule searched on issue 23's data: within a factor 4 of the
    # public set's largest, so the bound is -2e-2, still the public set's order of magnitude)
    assert df["Kz"].between(-3e-3, -1e-5).all() and df["Kzd"].between(-2e-2, -5e-5).all()


@pytest.mark.parametrize("t", [5.0, 50.0, 90.0])
def test_pd_formula_places_attitude_poles(mission, t):
    op = vegasim.operating_point(mission, t)
    w, zeta = 2.5, 0.75
    Kp, Kd = pd_gains(op, w, zeta)
    a4 = op.N_alpha * op.l_cp / (op.I_yy * op.V)
    a5 = -a4 * op.l_cp
    # psi_ddot = a6 psi + a5 psi_dot + k1 (Kp psi + Kd psi_dot)
    A = np.array([[0.0, 1.0], [op.a6 + op.k1 * Kp, a5 + op.k1 * Kd]])
    p = np.linalg.eigvals(A)
    assert np.allclose(np.abs(p), w, rtol=1e-12)
    assert np.allclose(-p.real / np.abs(p), zeta, rtol=1e-12)


@pytest.mark.parametrize("t", [20.0, 60.0])
def test_drift_formula_places_drift_poles(mission, t):
    """On the quasi-static reduced drift model the drift pair sits at (w_d, zeta_d) exactly."""
    op = vegasim.operating_point(mission, t)
    w, wd, zd = 2.0, 0.1, 0.7
    Kz, Kzd = drift_gains(op, w, wd, zd)
    a1 = -op.N_alpha / (op.m * op.V)
    a3, ap, mu_c = -op.acc + a1 * op.V, -op.T / op.m, -op.k1
    b = -(a3 + ap * op.a6 / mu_c) * mu_c / w**2
    A = np.array([[0.0, 1.0], [b * Kz, a1 + b * Kzd]])
    p = np.linalg.eigvals(A)
    assert np.allclose(np.abs(p), wd, rtol=1e-12)
    assert np.allclose(-p.real / np.abs(p), zd, rtol=1e-12)


def test_baseline_meets_table2_nominal(mission, table):
    req = nominal_requirements(mission)
    failed = {row.t: [k for k in req if not row[f"pass_{k}"]] for _, row in table.iterrows()
              if not row["pass_all"]}
    assert not failed, f"Table 2 nominal requirements missed: {failed}\n{table.to_string()}"
    assert table["stable"].all()


def test_stability_agrees_with_margin_reading(table):
    positive = (table["dm_s"] > 0) & (table["lf_gm_db"] > 0) & (table["hf_gm_db"] < 0)
    assert (table.loc[positive, "stable"]).all()


def test_modes_classified_as_designed(table, mission):
    """The paper's filter roles (Sec. 2.4): both bending modes gain-stabilised, below GMf."""
    gmf = nominal_requirements(mission)["gmf_db_max"]
    assert (table["mode1_stab"] == "gain").all() and (table["mode2_stab"] == "gain").all()
    assert (table["mode1_peak_db"] <= gmf).all() and (table["mode2_peak_db"] <= gmf).all()


@pytest.mark.parametrize("t", [5.0, 50.0, 90.0])
def test_each_filter_does_its_job(mission, t):
    """H3 notches mode 1 and H4 attenuates mode 2: each filter is what gain-stabilises its mode.

    Oracle: the mode's peak (read as in the margins table) with the filter is below the GMf bound,
    and without that filter (the other one kept) the same mode rises above it, i.e. the filter is
    needed, not decoration."""
    from vegasim.analysis import point_margins
    from vegasim.controller import rule_at

    rule = rule_at(mission, t)
    pt = design_point(mission, t)
    wq = vegasim.operating_point(mission, t).omega_q
    assert rule.notch_mode == 1 and rule.lp_mode == 2
    assert pt.notch_w == pytest.approx(rule.notch_ratio * wq[0]) and pt.lp_w == pytest.approx(rule.lp_ratio * wq[1])
    gmf = nominal_requirements(mission)["gmf_db_max"]
    full = point_margins(mission, t, pt)
    no_notch = point_margins(mission, t, dataclasses.replace(pt, notch_w=0.0))
    no_lp = point_margins(mission, t, dataclasses.replace(pt, lp_w=0.0))
    assert full.mode_peak_db[0] <= gmf < no_notch.mode_peak_db[0]
    assert full.mode_peak_db[1] <= gmf < no_lp.mode_peak_db[1]


def test_cli_baseline_writes_gains(tmp_path, mission):
    from vegasim.cli.baseline import cmd_baseline
    from vegasim.controller import GainSchedule

    class Args:
        mission = "vv05-like"
        out = str(tmp_path)

    assert cmd_baseline(Args()) == 0
    back = GainSchedule.from_csv(tmp_path / "gains.csv")
    np.testing.assert_allclose(back.table(), baseline_schedule(mission).table(), rtol=1e-9)


def test_cli_margins_from_csv(tmp_path, mission):
    """``vega margins --controller gains.csv``: filters missing from the file come from the baseline."""
    import pandas as pd

    from vegasim.cli import main

    gains = tmp_path / "gains.csv"
    baseline_gains(mission).to_csv(gains, index=False)
    assert main(["margins", "--controller", str(gains), "--out", str(tmp_path / "m")]) == 0
    df = pd.read_csv(tmp_path / "m" / "margins.csv", comment="#")
    assert len(df) == 9 and df["pass_all"].all()
    assert (tmp_path / "m" / "nichols.png").stat().st_size > 10_000
    assert main(["margins", "--controller", str(tmp_path / "nope.csv"), "--out", str(tmp_path)]) == 2
