"""Per-mission bending-filter architecture of the baseline (``[baseline] notch_mode, lp_mode,
phase_modes``): validation on load, the cost terms of phase-stabilised modes, and the bundled
vega-c-like baseline, which phase-stabilises mode 1.

Oracles: one-line loader errors naming the file and field; the cost terms against hand
arithmetic on a reading built by the test; the margins reading of the full loop (bending,
actuator, exact delay) against Table 2, and each filter shown necessary by removing it.
"""
from __future__ import annotations

import dataclasses
import types

import pytest

import vegasim
from vegasim.analysis import margins_table, nominal_requirements, point_margins
from vegasim.controller import BASELINE_ARCHITECTURE, architecture, baseline_schedule, design_point, rule_at
from vegasim.design import SLACK
from vegasim.design._baseline_search import _mode_terms
from vegasim.mission import MissionError

VV05_BASELINE = 'zeta_drift = { value = 0.7, unit = "-", source = "estimate: well-damped drift pair" }'


@pytest.mark.parametrize("line,match", [
    ('notch_mode = { value = 1.5, unit = "-", source = "x" }', r"mission.toml: field 'baseline.notch_mode': value 1.5 is not a mode number"),
    ('lp_mode = { value = 0, unit = "-", source = "x" }', r"field 'baseline.lp_mode'.*non-physical"),
    ('phase_modes = { value = [1, 3], unit = "-", source = "x" }', r"field 'baseline.phase_modes': mode 3 but the bending model has 2 modes"),
    ('phase_modes = { value = [2, 1], unit = "-", source = "x" }', r"field 'baseline.phase_modes'.*increasing"),
    ('notch_modes = { value = 2, unit = "-", source = "x" }', r"field 'baseline.notch_modes': unknown field"),
    ('notch_mode = { value = 2, unit = "deg", source = "x" }', r"field 'baseline.notch_mode': unit 'deg'"),
    ('notch_mode = { value = [2], unit = "-", source = "x" }', r"field 'baseline.notch_mode': value \[2.0\] is a list"),
    ('notch_mode = { value = 1, unit = "-", source = "x" }\nphase_modes = { value = [1], unit = "-", source = "x" }',
     r"field 'baseline.notch_mode': mode 1 is also in phase_modes"),
])
def test_bad_architecture_fields(mission_copy, edit, line, match):
    edit(mission_copy / "mission.toml", VV05_BASELINE, VV05_BASELINE + "\n" + line)
    with pytest.raises(MissionError, match=match):
        vegasim.load_mission(mission_copy)


def test_architecture_read_from_the_mission(mission, mission_copy, edit):
    assert architecture(mission) == BASELINE_ARCHITECTURE  # vv05-like keeps the paper's roles
    edit(mission_copy / "mission.toml", VV05_BASELINE, VV05_BASELINE + '\nnotch_mode = { value = 2, unit = "-", '
         'source = "x" }\nphase_modes = { value = [1], unit = "-", source = "x" }')
    m = vegasim.load_mission(mission_copy)
    assert architecture(m) == {"notch_mode": 2, "lp_mode": 2, "phase_modes": (1,)}


def test_mode_terms_by_hand(mission):
    """Units of slack: 1 dB on peaks, 5 ms on delay margins (hand arithmetic)."""
    req, dreq = nominal_requirements(mission), nominal_requirements(mission, "dispersed")
    assert SLACK["dmf_s_min"] == 0.005 and SLACK["gmf_db_max"] == -1.0
    rd = types.SimpleNamespace(mode_peak_db=(12.0, -3.5), mode_dmf_s=(req["dmf_s_min"] - 0.005, float("inf")),
                               mode_phase_stabilised=(True, False))
    # nominal: mode 1 phase-stabilised 10 ms short of DMf + slack (2 units); mode 2 0.5 dB above GMf - slack
    assert _mode_terms(rd, req, SLACK, (1,)) == pytest.approx([2.0, 0.5])
    # the paper's roles: mode 1 read as gain-stabilised, 15 dB above GMf - slack
    assert _mode_terms(rd, req, SLACK, ()) == pytest.approx([16.0, 0.5])
    # a phase mode must stay 1 dB above 0 dB nominally
    low = types.SimpleNamespace(mode_peak_db=(0.25,), mode_dmf_s=(1.0,), mode_phase_stabilised=(True,))
    assert _mode_terms(low, req, SLACK, (1,)) == pytest.approx([0.75])
    # at a corner (no slack) a phase mode must stay above 0 dB: 1 dB below costs 1 (the margins
    # would judge it against GMf, but samples between it and the nominal flags fall between GMf and
    # 0 dB); far below the GMf bound costs as much, not nothing
    dipped = types.SimpleNamespace(mode_peak_db=(-1.0,), mode_dmf_s=(float("inf"),), mode_phase_stabilised=(False,))
    assert _mode_terms(dipped, dreq, None, (1,)) == pytest.approx([1.0])
    deep = types.SimpleNamespace(mode_peak_db=(-8.0,), mode_dmf_s=(float("inf"),), mode_phase_stabilised=(False,))
    assert _mode_terms(deep, dreq, None, (1,)) == pytest.approx([8.0])
    ok = types.SimpleNamespace(mode_peak_db=(8.0,), mode_dmf_s=(dreq["dmf_s_min"] + 1e-3,), mode_phase_stabilised=(True,))
    assert _mode_terms(ok, dreq, None, (1,)) == [0.0]


@pytest.fixture(scope="module")
def vegac():
    return vegasim.load_mission("vega-c-like")


NEAR_MAX_Q = [30.0, 40.0, 50.0]


def test_vegac_baseline_meets_table2_nominal_near_max_q(vegac):
    """The points where the paper's architecture missed LF-GM (README, "What the vega-c-like results say")."""
    table = margins_table(vegac, baseline_schedule(vegac), times=NEAR_MAX_Q)
    failed = {row.t: [c for c in table.columns if c.startswith("pass_") and not row[c]]
              for _, row in table.iterrows() if not row["pass_all"]}
    assert not failed, f"{failed}\n{table.to_string()}"
    assert (table["mode1_stab"] == "phase").all() and (table["mode2_stab"] == "gain").all()


@pytest.mark.parametrize("t", NEAR_MAX_Q)
def test_vegac_each_filter_does_its_job(vegac, t):
    """H4 (just above mode 1) turns mode 1's phase away from -1 and H3 notches mode 2.

    Oracle: with both filters mode 1 is phase-stabilised above the nominal DMf bound and above
    the dispersed one at the phase corners, mode 2 below GMf; without H4 (H3 kept) a nominal
    Table 2 bound is missed (measured: HF-GM -1.3 to -3.9 dB, the rigid loop's gain beyond
    crossover) and mode 1's delay margin at one of the phase corners falls below the dispersed
    DMf bound (measured 6-13 ms against 20 ms); without H3 mode 2 rises above the GMf bound."""
    from vegasim.design import PHASE_CORNERS

    rule = rule_at(vegac, t)
    assert (rule.notch_mode, rule.lp_mode) == (2, 1)
    pt = design_point(vegac, t)
    wq = vegasim.operating_point(vegac, t).omega_q
    assert pt.notch_w == pytest.approx(rule.notch_ratio * wq[1]) and pt.lp_w == pytest.approx(rule.lp_ratio * wq[0])
    req, dreq = nominal_requirements(vegac), nominal_requirements(vegac, "dispersed")

    def corner_dmf(p):
        return min(point_margins(vegac, t, p, d).mode_dmf_s[0] for d in PHASE_CORNERS)

    full = point_margins(vegac, t, pt)
    assert full.mode_phase_stabilised[0] and full.mode_dmf_s[0] >= req["dmf_s_min"]
    assert corner_dmf(pt) >= dreq["dmf_s_min"]
    no_lp = dataclasses.replace(pt, lp_w=0.0)
    assert not all(point_margins(vegac, t, no_lp).check(req).values())
    assert corner_dmf(no_lp) < dreq["dmf_s_min"]
    no_notch = point_margins(vegac, t, dataclasses.replace(pt, notch_w=0.0))
    assert full.mode_peak_db[1] <= req["gmf_db_max"] < no_notch.mode_peak_db[1]


def test_vegac_phase_mode_stays_phase_stabilised_over_the_dispersion(vegac):
    """Mode 1, phase-stabilised, keeps its loop peak above 0 dB at the search's phase corners at
    every design point (what the search's corner term asks), and a Monte Carlo check the search
    never saw agrees: 50 dispersed samples (all 13 flags, seed 0) at 90 s, where a rule whose peak
    fell below 0 dB at a corner left 4 of 50 samples between the GMf bound and 0 dB (read as
    gain-stabilised, failing GMf; docs/results.md), all pass every dispersed bound."""
    from vegasim.analysis import dispersed_margins
    from vegasim.design import PHASE_CORNERS

    sched = baseline_schedule(vegac)
    for t in vegac.design_points:
        pt = design_point(vegac, t, rule_at(vegac, t))
        for d in PHASE_CORNERS[:2]:
            r = point_margins(vegac, t, pt, d)
            assert r.mode_peak_db[0] >= 0.0, (t, d, r.mode_peak_db)
    dm = dispersed_margins(vegac, sched, n=50, seed=0, times=[90.0], progress=False)
    s = dm.summary()
    assert (s["pass_rate"] == 1.0).all(), s.to_string()
