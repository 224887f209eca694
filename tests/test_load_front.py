"""scripts/load_front.py: its contract (one row per load level, written at once; a re-run skips the
finished levels; other settings refused; Ctrl-C keeps what finished), with stand-ins for the robust
design, the campaign and the margins (each minutes in the real script; the real front is
results/load_front/, written by the command in docs/results.md)."""
from __future__ import annotations

import dataclasses
import importlib.util
import pathlib

import numpy as np
import pandas as pd
import pytest

SCRIPT = pathlib.Path(__file__).resolve().parent.parent / "scripts" / "load_front.py"


def _script():
    spec = importlib.util.spec_from_file_location("load_front", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@dataclasses.dataclass
class _Flight:
    status: str
    metrics: dict


@pytest.fixture
def stand_ins(monkeypatch):
    """The robust design scales Kp by 1 + gain/100 at the tuned points; a flight's indicators fall
    with Kp (so a level's change against the baseline is known in closed form); the margins are the
    sum of the schedule's Kp."""
    import vegasim.analysis
    import vegasim.design
    import vegasim.sim

    calls = {"design": [], "flights": 0}

    class _RS:
        def __init__(self, schedule):
            self.schedule = schedule

    def robust_schedule(m, weights, settings=None, keep=(), load=None, load_window=None, workers=2, progress=True):
        from vegasim.controller import GainSchedule, baseline_schedule

        g = 0.0 if load is None else load.gain
        calls["design"].append((g, tuple(keep), load_window))
        base = baseline_schedule(m)
        pts = tuple(p if p.t in keep else dataclasses.replace(p, Kp=p.Kp * (1 + g / 100)) for p in base.points)
        return _RS(GainSchedule(f"front-{g:g}", pts))

    def run_batch(m, cases, controller=None, workers=2, progress=True):
        kp = sum(p.Kp for p in controller.points)
        calls["flights"] += len(cases)
        return [_Flight("ok", {k: 100.0 / kp for k in ("Qalpha_inf", "z_inf", "z_dot_inf", "psi_e_rms", "beta_inf")})
                for _ in cases]

    def scheduled_margins(m, schedule, every=2.5):
        kp = sum(p.Kp for p in schedule.points)
        ok = kp < 8.0  # the strongest stand-in level (200) misses the LF-GM bound at 50 s
        return pd.DataFrame({"t": [40.0, 50.0], "lf_gm_db": [6.0 + kp, 7.0 + kp], "dm_s": [0.1, 0.2],
                             "hf_gm_db": [-7.0, -6.5], "stable": [True, True], "pass_lf_gm_db_min": [True, ok],
                             "pass_all": [True, ok]})

    monkeypatch.setattr(vegasim.design, "robust_schedule", robust_schedule)
    monkeypatch.setattr(vegasim.sim, "run_batch", run_batch)
    monkeypatch.setattr(vegasim.analysis, "scheduled_margins", scheduled_margins)
    return calls


def test_front_rows_resume_and_refusals(tmp_path, stand_ins, monkeypatch, capsys):
    import vegasim
    from vegasim.controller import baseline_schedule

    mod = _script()
    out = tmp_path / "front"
    args = ["--gains", "0", "50", "--flights", "3", "--out", str(out), "--workers", "1"]
    assert mod.main(args) == 0
    df = pd.read_csv(out / "front.csv")
    assert list(df["load_gain"]) == [0.0, 50.0] and (df["runs_ok"] == 3).all()
    # the changes against the baseline in closed form: the tuned points' Kp scaled by 1.5
    m = vegasim.load_mission("vv05-like")
    kp = np.array([p.Kp for p in baseline_schedule(m).points])
    tuned = np.isin([p.t for p in baseline_schedule(m).points], [40.0, 50.0, 60.0])
    expect = kp.sum() / (kp.sum() + 0.5 * kp[tuned].sum()) - 1
    assert df.loc[1, "Qalpha_inf_change"] == pytest.approx(expect, rel=1e-12)
    assert df.loc[0, "Qalpha_inf_change"] == pytest.approx(0.0, abs=1e-15)
    assert df.loc[1, "lf_gm_db_min"] == pytest.approx(6.0 + kp.sum() + 0.5 * kp[tuned].sum())
    # the points outside the load window are kept at the baseline, the window is the tuned points'
    g, keep, window = stand_ins["design"][-1]
    assert set(keep) == set(float(t) for t in m.design_points) - {40.0, 50.0, 60.0} and window == (40.0, 60.0)
    assert (out / "front.png").stat().st_size > 10_000 and (out / "baseline.json").is_file()
    assert (out / "gains_50.csv").is_file() and df["nominal_ok"].all() and df["nominal_failures"].isna().all()

    # a re-run with one more level designs only that one
    n = len(stand_ins["design"])
    assert mod.main(args[:3] + ["200"] + args[3:]) == 0
    assert len(stand_ins["design"]) == n + 1 and len(pd.read_csv(out / "front.csv")) == 3
    # the level 50 stays below the stand-in bound (Kp sum 8), the level 200 (Kp tripled at three points) does not
    big = pd.read_csv(out / "front.csv").iloc[-1]
    assert kp.sum() + 0.5 * kp[tuned].sum() < 8.0 <= kp.sum() + 2 * kp[tuned].sum()
    assert not big["nominal_ok"] and big["nominal_failures"] == "50 s: lf_gm_db_min"

    # other settings in the same folder: refused in one line, nothing written
    before = (out / "front.csv").read_text()
    capsys.readouterr()
    assert mod.main(["--gains", "0", "--flights", "4", "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "other settings" in err and str(out / "front.csv") in err
    assert (out / "front.csv").read_text() == before

    # Ctrl-C in the second level: the first is saved, exit 130, the same command resumes
    out2 = tmp_path / "front2"
    import vegasim.design

    real = vegasim.design.robust_schedule
    seen = []

    def interrupted(*a, **k):
        seen.append(1)
        if len(seen) == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(vegasim.design, "robust_schedule", interrupted)
    args2 = ["--gains", "10", "20", "--flights", "2", "--out", str(out2), "--workers", "1"]
    assert mod.main(args2) == 130
    assert list(pd.read_csv(out2 / "front.csv")["load_gain"]) == [10.0]
    assert "1 levels saved" in capsys.readouterr().err
    monkeypatch.setattr(vegasim.design, "robust_schedule", real)
    assert mod.main(args2) == 0
    assert list(pd.read_csv(out2 / "front.csv")["load_gain"]) == [10.0, 20.0]


def test_bad_arguments_are_refused(tmp_path, capsys):
    mod = _script()
    with pytest.raises(SystemExit) as e:
        mod.main(["--gains", "-1", "--out", str(tmp_path / "f")])
    assert e.value.code == 2 and "--gains" in capsys.readouterr().err
    assert not (tmp_path / "f").exists()
