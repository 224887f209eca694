"""Tests of the robust design (vegasim.design: the worst-case loop, the design plant at flags and
its LFT form, the scheduled law between the points, the requirements read by the analysis tools)."""

from __future__ import annotations

import itertools
import json
import pathlib

import numpy as np
import pandas as pd
import pytest

import vegasim
from synthesis import hinf_norm, lft_lower
from synthesis.lft import relative_response_error
from vegasim.analysis import (case_margins, corner_cases, margins_table, nominal_requirements, schedule_times,
                              scheduled_margins, violation)
from vegasim.controller import GainSchedule, baseline_schedule
from vegasim.design import (between_constraints, channel_plant, design_plant, design_plant_lft,
                            fold_gain, margin_goals, worst_case_loop)


@pytest.fixture(scope="module")
def m():
    return vegasim.load_mission("vv05-like")


@pytest.fixture(scope="module")
def base(m):
    return baseline_schedule(m)


def _filters(p):
    return {k: float(getattr(p, k)) for k in ("notch_w", "notch_zn", "notch_zd", "lp_w", "lp_zeta")}


# ---------------------------------------------------------------- the worst-case loop on a toy problem

def test_worst_case_loop_finds_a_known_corner_and_stops():
    """Toy: choose k >= 0 minimising k subject to k >= a + b for every (a, b) in the box [-1, 1]^2
    (the requirement), designing only against the models found so far. The worst case is the corner
    (1, 1), the answer k = 2: the loop must add that corner and stop with nothing violated."""
    box = [dict(zip("ab", c)) for c in itertools.product((-1.0, -0.3, 0.4, 1.0), repeat=2)]

    def design(models, it):
        return max(0.0, max(d.get("a", 0.0) + d.get("b", 0.0) for d in models))

    def search(k):  # every grid case whose requirement k >= a + b fails, worst first
        bad = [(d["a"] + d["b"] - k, d) for d in box if d["a"] + d["b"] - k > 1e-12]
        return sorted(bad, key=lambda x: -x[0])

    k, models, hist, status = worst_case_loop(design, search, [{}], max_iter=5, add=1)
    assert status == "met"
    assert k == pytest.approx(2.0)
    assert {"a": 1.0, "b": 1.0} in models
    assert len(hist) == 2  # one design, the worst corner added, one re-design
    # with a zero iteration budget the loop stops and says so (the requirement still fails)
    k0, _, _, st0 = worst_case_loop(design, search, [{}], max_iter=0, add=1)
    assert st0 == "iterations" and k0 == 0.0


def test_worst_case_loop_stalls_when_no_new_case():
    """A search that keeps returning a case already among the models ends the loop ("stalled")
    instead of designing again for nothing."""
    calls = []

    def design(models, it):
        calls.append(len(models))
        return 0.0

    k, models, hist, status = worst_case_loop(design, lambda k: [(1.0, {"a": 1.0})], [{"a": 1.0}], max_iter=10)
    assert status == "stalled" and calls == [1]


class _ToyProblem:
    """A robust_point problem whose 'tuning' moves Kp by +1 from its start and whose worst-case
    search (patched below) reads a violation off Kp: enough to follow robust_point's choices
    without a plant."""

    t, mission, modes, point = 50.0, None, 2, None

    def __init__(self, load=None):
        self.load = load
        self.tunes = 0

    def with_gains(self, K):
        return np.asarray(K, float)

    def tune(self, models, K0, starts, seed, max_iter):
        import types

        self.tunes += 1
        return types.SimpleNamespace(K=np.asarray(K0, float) + np.array([1.0, 0, 0, 0]), gamma=2.0 + self.tunes)

    def nominal_failures(self, point):
        return []


def _toy_search(violation_of_kp):
    """A worst_case_search stand-in: one case (flag dTc = 1) whose LF-GM misses the dispersed
    bound by violation_of_kp(Kp) dB (met when that is negative)."""
    from vegasim.analysis import WorstCaseSearch
    from vegasim.analysis._dispersed import ALL_FLAGS

    req = nominal_requirements(vegasim.load_mission("vv05-like"), "dispersed")

    def search(mission, t, point, **kw):
        search.calls += 1
        v = float(violation_of_kp(float(point[0])))
        row = {f: 0.0 for f in ALL_FLAGS} | {"dTc": 1.0, "source": "corner", "stable": True, "violation": v,
                                               "lf_gm_db": req["lf_gm_db_min"] - v, "dm_s": 1.0, "hf_gm_db": -20.0,
                                               "gmf_db": -20.0, "dmf_s": 1.0}
        return WorstCaseSearch(t, pd.DataFrame([row]), req)
    search.calls = 0
    return search


def test_robust_point_keeps_a_start_that_meets_every_requirement(monkeypatch):
    """Start gains whose search finds no violation are kept without a tuning when the point has no
    load goal (status "kept", gamma NaN: nothing tuned); with a load goal, or with
    keep_met_start=False, the point is designed."""
    import vegasim.analysis
    from vegasim.design import LoadGoal, RobustSettings
    from vegasim.design._robust_loop import robust_point

    search = _toy_search(lambda kp: -1.0)
    monkeypatch.setattr(vegasim.analysis, "worst_case_search", search)
    K0 = [0.5, 0.2, -1e-4, -1e-3]
    p = _ToyProblem()
    r = robust_point(p, RobustSettings(max_iter=2), K0=K0, models=[{}])
    assert r.status == "kept" and p.tunes == 0 and np.array_equal(r.K, K0) and np.isnan(r.gamma)
    assert "meet every requirement" in r.note and len(r.iterations) == 1 and search.calls == 1
    for prob, s in ((_ToyProblem(load=LoadGoal()), RobustSettings(max_iter=2)),
                    (_ToyProblem(), RobustSettings(max_iter=2, keep_met_start=False))):
        search.calls = 0
        r = robust_point(prob, s, K0=K0, models=[{}])
        assert r.status == "met" and prob.tunes == 1 and r.K[0] == pytest.approx(1.5) and r.note == ""
        assert search.calls == 1  # the design's search only: no rule reads the start's here


def test_robust_point_never_returns_a_law_more_violating_than_its_start(monkeypatch):
    """When the loop ends unmet (here: stalled, every design violating more than the start), the
    least violating of the start and the designs is returned, with a note saying so; when a later
    design is the least violating, it is returned as before."""
    import vegasim.analysis
    from vegasim.design import RobustSettings
    from vegasim.design._robust_loop import robust_point

    K0 = [0.5, 0.2, -1e-4, -1e-3]
    # the start violates by 0.2 dB, each design (Kp = 1.5, 2.5, ...) by 1 dB
    monkeypatch.setattr(vegasim.analysis, "worst_case_search", _toy_search(lambda kp: 0.2 if kp < 1 else 1.0))
    p = _ToyProblem()
    r = robust_point(p, RobustSettings(max_iter=3), K0=K0, models=[{}])
    assert r.status == "stalled" and p.tunes == 2  # the second design found the same case again
    assert np.array_equal(r.K, K0) and np.isnan(r.gamma) and "start gains kept" in r.note
    assert float(r.search.worst["violation"]) == pytest.approx(0.2)
    # designs improving on the start (1 dB, then 0.5, then 0.1): the last design stands
    monkeypatch.setattr(vegasim.analysis, "worst_case_search",
                        _toy_search(lambda kp: {0.5: 1.0, 1.5: 0.5}.get(kp, 0.1)))
    p = _ToyProblem()
    r = robust_point(p, RobustSettings(max_iter=1), K0=K0, models=[{}])
    assert r.status == "iterations" and r.K[0] == pytest.approx(2.5) and r.note == "" and r.gamma == 4.0
    # the first design the least violating (1, 0.1, then 0.5): it is returned with its own gamma
    monkeypatch.setattr(vegasim.analysis, "worst_case_search",
                        _toy_search(lambda kp: {0.5: 1.0, 1.5: 0.1}.get(kp, 0.5)))
    p = _ToyProblem()
    r = robust_point(p, RobustSettings(max_iter=1), K0=K0, models=[{}])
    assert r.status == "iterations" and r.K[0] == pytest.approx(1.5) and r.gamma == 3.0 and "design 1 kept" in r.note
    assert float(r.search.worst["violation"]) == pytest.approx(0.1)


# ---------------------------------------------------------------- design plant at flags and as an LFT

def test_design_plant_lft_equals_the_direct_plant(m, base):
    """Two methods: the LFT of the weighted design plant (exact LFTs of the launcher, delay and
    actuator) evaluated at flags equals design_plant at those flags (linearise, pade_delay,
    tvc_actuator), bending modes and Dryden filter included. Tolerance 1e-9 relative on a 300-point
    grid: both are exact, the difference is rounding (measured 1e-12)."""
    t = 50.0
    p = [q for q in base.points if q.t == t][0]
    h1, f = (p.h1_wz, p.h1_wp), _filters(p)
    L = design_plant_lft(m, t, wind="severe", h1=h1, filters=f, modes=2)
    w = np.logspace(-3, 3, 300)
    for d in ({}, {"rho": 0.7, "dTc": -0.5, "tau": 0.8, "TVC": -0.6, "omega_q": 0.4, "psi_ins": 1.0, "unc_xcp": -1.0}):
        P2 = design_plant(m, t, wind="severe", h1=h1, filters=f, delta=d or None, modes=2)
        assert relative_response_error(L.evaluate(d), P2, w) < 1e-9
    # the flags matter (the comparison is not of two nominal plants)
    P0 = design_plant(m, t, wind="severe", h1=h1, filters=f, modes=2)
    assert relative_response_error(P0, P2, w) > 1e-3


def test_channel_plant_is_that_channel_of_the_design_plant(m, base):
    """The padded load channel v_w -> Qalpha closed with K equals the Qalpha/v_w entry of the
    unweighted closed loop times its weight (here 1), and is zero elsewhere."""
    t = 40.0
    p = [q for q in base.points if q.t == t][0]
    like = design_plant(m, t, filters=_filters(p), h1=(p.h1_wz, p.h1_wp))
    H = channel_plant(m, t, ["v_w"], ["Qalpha"], 1.0, weights=None, filters=_filters(p), h1=(p.h1_wz, p.h1_wp),
                      like=like)
    assert (H.ninputs, H.noutputs) == (like.ninputs, like.noutputs)
    K = p.gains.reshape(1, 4)
    T = lft_lower(H, K, 4, 1)
    w = np.array([0.05, 0.5, 2.0])
    R = np.array([T(1j * x) for x in w])
    nz = np.abs(R) > 0
    assert nz[:, 4, 4].all() and nz.sum() == len(w)  # only Qalpha <- v_w
    # against the design plant without its Qalpha weight: W_Qalpha = 1 / Qalpha_max

    wq = float(m.qalpha_max(vegasim.operating_point(m, t).mach))
    T2 = lft_lower(like, K, 4, 1)
    R2 = np.array([T2(1j * x) for x in w])[:, 4, 4] * wq
    assert np.allclose(R[:, 4, 4], R2, rtol=1e-9)


# ---------------------------------------------------------------- the law between the points

def test_fold_gain_is_the_affine_law(m, base):
    """Fl(fold_gain(H, Kf, w), K) = Fl(H, Kf + w K): an identity, checked on a margin goal plant at
    30 s (exact to rounding)."""
    p = [q for q in base.points if q.t == 30.0][0]
    H = list(margin_goals(m, 30.0, p).values())[0]
    Kf = 0.4 * p.gains.reshape(1, 4)
    K = 1.1 * p.gains.reshape(1, 4)
    w = 0.6
    A = lft_lower(fold_gain(H, Kf, w, 4, 1), K, 4, 1)
    B = lft_lower(H, Kf + w * K, 4, 1)
    om = np.logspace(-2, 2, 50)
    assert relative_response_error(A, B, om) < 1e-9


def test_between_goals_read_the_margins_of_the_scheduled_law(m, base):
    """The between goal at 12.5 s of the law between 5 and 20 s with the baseline's gains: its
    LF-gain-margin goal is met (<= 1) exactly when the scheduled law's exact LF-GM at 12.5 s clears
    the bound (the goals are sufficient-and-necessary for a loop whose stable gain set is one
    interval); the delay-margin goal the same for DM."""
    from vegasim.design import between_goals

    sched = GainSchedule("b", tuple(q for q in base.points if q.t in (5.0, 20.0)))
    goals = between_goals(m, sched, 1, [12.5])
    assert len(goals) == 1 and goals[0].t == 12.5 and 0 < goals[0].w < 1
    cons = between_constraints(m, goals)
    K = sched.points[1].gains.reshape(1, 4)
    vals = {k: hinf_norm(lft_lower(v, K, 4, 1)).gamma for k, v in cons.items()}
    mt = margins_table(m, sched, times=[12.5])
    req = nominal_requirements(m)
    lf = [v for k, v in vals.items() if k.startswith("LF")][0]
    dm = [v for k, v in vals.items() if k.startswith("delay")][0]
    assert (lf <= 1.0) == bool(mt["lf_gm_db"].iloc[0] > req["lf_gm_db_min"] + 0.2)
    assert (dm <= 1.0) == bool(mt["dm_s"].iloc[0] > req["dm_s_min"] + 0.002)


def test_schedule_times_and_the_bundled_baseline_between_the_points(m, base):
    """The check grid holds the design points and every 2.5 s; the bundled baseline (its rule
    searched with the scheduled law between the points in the cost) meets every nominal Table 2
    margin on it (vega margins --every 2.5)."""
    ts = schedule_times(m, 2.5)
    assert ts[0] == 5.0 and ts[-1] == 90.0 and len(ts) == 35
    assert all(np.any(np.isclose(ts, p)) for p in m.design_points)
    df = scheduled_margins(m, base, every=2.5)
    assert df["design_point"].sum() == 9
    assert df["pass_all"].all(), df.loc[~df["pass_all"], ["t", "dm_s", "hf_gm_db", "lf_gm_db"]]


def test_violation_units_and_signs():
    """Shortfalls in units of 1 dB / 10 ms against the dispersed bounds; unstable is inf."""
    req = {"lf_gm_db_min": 3.0, "dm_s_min": 0.05, "hf_gm_db_max": -4.0, "gmf_db_max": -3.0, "dmf_s_min": 0.03}
    df = pd.DataFrame({"lf_gm_db": [4.0, 2.5, 4.0], "dm_s": [0.06, 0.06, 0.03], "hf_gm_db": [-5.0, -5.0, -5.0],
                       "gmf_db": [-4.0, -4.0, -np.inf], "dmf_s": [np.inf, np.inf, np.inf],
                       "stable": [True, True, False]})
    v = violation(df, req)
    assert v[0] == pytest.approx(-1.0)  # every bound met, 1 dB to spare at worst (LF-GM, HF-GM, GMf)
    assert v[1] == pytest.approx(0.5)  # LF-GM 0.5 dB short
    assert v[2] == np.inf


def test_corner_cases_and_their_margins_through_the_lft(m, base):
    """256 rigid corners; their margins through the LFT equal point_margins at the same flags
    (agreement of two methods, to the root tolerances: 1e-6 dB, 1e-7 s)."""
    cs = corner_cases()
    assert len(cs) == 256 and len({tuple(sorted(c.items())) for c in cs}) == 256
    p = [q for q in base.points if q.t == 50.0][0]
    df = case_margins(m, 50.0, p, cs[::64])
    from vegasim.analysis import point_margins

    for c, (_, r) in zip(cs[::64], df.iterrows()):
        ref = point_margins(m, 50.0, p, c).rigid
        assert r["lf_gm_db"] == pytest.approx(ref.lf_gm_db, abs=1e-6)
        assert r["dm_s"] == pytest.approx(ref.dm_s, abs=1e-7)


# ---------------------------------------------------------------- the robust design's outputs

ROOT = pathlib.Path(__file__).resolve().parents[1]
ROBUST = ROOT / "results" / "tune" / "robust"


def test_campaign_row_of_the_robust_design_equals_vega_simulate(m, tmp_path):
    """One run of a campaign of the robust design flown again by `vega simulate` with the same
    flags (a case file), wind and seed gives the same flight: its history's peaks equal the run's
    metrics to the 8 digits the history CSV keeps (the flights are deterministic)."""
    import json

    from vegasim.cli import main
    from vegasim.sim import load_runs, run_campaign

    gains = ROBUST / "gains.csv"
    if not gains.is_file():
        pytest.skip("no bundled robust design (vega tune --design robust)")
    c = run_campaign(m, tmp_path / "c", n=2, controller=str(gains), wind="kourou-strong-10.5km+moderate", seed=5,
                     workers=1, progress=False)
    runs = load_runs(c.path)
    row = runs.iloc[1]
    case = c.meta["flags"]
    (tmp_path / "case.json").write_text(json.dumps({"delta": {f: float(row[f"delta_{f}"]) for f in case}}))
    out = tmp_path / "sim"
    assert main(["simulate", "--controller", str(gains), "--wind", "kourou-strong-10.5km+moderate", "--seed",
                 str(int(row["seed"])), "--delta", str(tmp_path / "case.json"), "--out", str(out)]) == 0
    h = pd.read_csv(out / "history.csv", comment="#")
    for col, key in (("Qalpha", "Qalpha_inf"), ("beta", "beta_inf"), ("z", "z_inf"), ("z_dot", "z_dot_inf")):
        assert np.max(np.abs(h[col])) == pytest.approx(float(row[key]), rel=1e-7), col
    # the two runs differ (the comparison is not of two identical flights)
    assert runs.iloc[0]["Qalpha_inf"] != row["Qalpha_inf"]


@pytest.mark.slow
def test_robust_design_is_deterministic_whatever_the_worker_count(m):
    """Two points of the robust design, in one process and on two workers: the same gains, models
    and statuses (each point from its own seed; the joint pass ordered by the points)."""
    from vegasim.design import RobustSettings, legacy_weights_path, load_weights, robust_schedule

    w = load_weights(legacy_weights_path(m))
    s = RobustSettings(samples=1, starts=1, max_iter=1, n_mc=50, mu_omega=12, seed=3)
    a = robust_schedule(m, w, settings=s, times=[40.0, 50.0], every=2.5, workers=1, progress=False)
    b = robust_schedule(m, w, settings=s, times=[40.0, 50.0], every=2.5, workers=2, progress=False)
    for t in (40.0, 50.0):
        assert np.array_equal(a.points[t].K, b.points[t].K)
        assert a.points[t].status == b.points[t].status
        assert a.points[t].models == b.points[t].models
    assert a.schedule.table().tolist() == b.schedule.table().tolist()


@pytest.mark.slow
def test_requirements_read_again_by_vega_margins_and_vega_mu(tmp_path):
    """The bundled robust design's requirements (requirements.csv, written by its check) are what
    `vega margins --dispersed N --via lft` and `vega mu` read on its gains.csv: the same dispersed
    pass rates and worst samples at every point (the same samples: seed and count of the check),
    the same peak mu upper bound at 60 s (the same grid)."""
    from vegasim.cli import main

    req = ROBUST / "requirements.csv"
    if not req.is_file():
        pytest.skip("no bundled robust design with its requirements check")
    tab = pd.read_csv(req, comment="#")
    meta = json.loads((ROBUST / "weights.json").read_text())["meta"]
    n = int(tab["dispersed_samples"].iloc[0])
    out = tmp_path / "m"
    assert main(["margins", "--controller", str(ROBUST / "gains.csv"), "--dispersed", str(n), "--via", "lft",
                 "--seed", str(meta["seed"]), "--every", "0", "--out", str(out)]) in (0, 1)
    disp = pd.read_csv(out / "dispersed.csv", comment="#")
    ours = pd.read_csv(ROBUST / "dispersed.csv", comment="#")
    # gains.csv keeps 10 significant digits: margins agree to ~1e-9 relative, rtol 1e-6 is 1000 times that
    assert np.array_equal(disp["pass_rate"].to_numpy(float), ours["pass_rate"].to_numpy(float))
    assert np.allclose(disp["worst"].to_numpy(float), ours["worst"].to_numpy(float), rtol=1e-6, atol=1e-9,
                       equal_nan=True)
    out2 = tmp_path / "mu"
    assert main(["mu", "--controller", str(ROBUST / "gains.csv"), "--t", "60", "--out", str(out2)]) == 0
    mu = pd.read_csv(out2 / "mu.csv", comment="#")
    pts = pd.read_csv(ROBUST / "mu_points.csv", comment="#")
    ours60 = pts[(pts["t"] == 60.0) & (pts["controller"] == meta["design"])]
    assert len(ours60) and float(mu["upper"].max()) == pytest.approx(float(ours60["upper"].max()), rel=1e-6)


def test_default_load_goal_is_the_fronts_strongest_admissible_level_and_is_recorded():
    """LoadGoal's default gain is the strongest level of the bundled load front
    (results/load_front/front.csv, scripts/load_front.py) whose scheduled law meets every nominal
    Table 2 margin over 5-90 s, and the bundled robust design records the load goal it was made
    with (robust.json), the default's."""
    import dataclasses

    from vegasim.design import LoadGoal
    from vegasim.design._robust import LOAD_WINDOW

    front = ROOT / "results" / "load_front" / "front.csv"
    if not front.is_file():
        pytest.skip("no bundled load front")
    f = pd.read_csv(front)
    ok = f[f["nominal_ok"].astype(bool)]
    assert LoadGoal().gain == float(ok["load_gain"].max())
    assert not f[f["load_gain"] > LoadGoal().gain]["nominal_ok"].astype(bool).any()
    rec = ROBUST / "robust.json"
    if not rec.is_file():
        pytest.skip("no bundled robust design")
    lg = json.loads(rec.read_text())["load_goal"]
    assert lg == {**dataclasses.asdict(LoadGoal()), "window_s": list(LOAD_WINDOW)}


def test_vega_tune_load_gain_is_checked_before_anything_runs(tmp_path, capsys):
    """`vega tune --load-gain` takes a finite number >= 0; anything else is a one-line usage error
    (exit 2) naming the option, and nothing is written."""
    from vegasim.cli import main

    for bad in ("-1", "nan", "inf", "x"):
        assert main(["tune", "--design", "robust", "--load-gain", bad, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--load-gain" in err[0], err
    assert not (tmp_path / "o").exists()
