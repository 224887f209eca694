"""scripts/compare_schedules.py: the evidence behind the robust design's choices. Identities: a
schedule against itself changes nothing; a schedule with every point reset to the reference is the
reference; a bad --reset time is one line and exit 2."""

from __future__ import annotations

import dataclasses
import importlib.util
import pathlib

import numpy as np
import pandas as pd
import pytest

import vegasim
from vegasim.controller import GainSchedule, baseline_schedule

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cs():
    spec = importlib.util.spec_from_file_location("compare_schedules", ROOT / "scripts" / "compare_schedules.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_reset_every_point_gives_the_reference(cs):
    m = vegasim.load_mission("vv05-like")
    base = baseline_schedule(m)
    other = GainSchedule("x", tuple(dataclasses.replace(p, Kp=2 * p.Kp) for p in base.points))
    assert other.table().tolist() != base.table().tolist()
    assert cs.with_points_from(other, base, list(base.t)).table().tolist() == base.table().tolist()
    half = cs.with_points_from(other, base, [30.0])
    kp = half.table()[:, 0]
    assert kp[list(base.t).index(30.0)] == base.points[list(base.t).index(30.0)].Kp
    assert np.count_nonzero(kp != base.table()[:, 0]) == len(base.t) - 1


def test_a_schedule_against_itself_changes_nothing(cs, tmp_path, capsys):
    out = tmp_path / "c.csv"
    rc = cs.main(["baseline", "baseline", "--reset", "30", "--winds", "kourou-strong-10.5km", "--flights", "2",
                  "--workers", "1", "--out", str(out)])
    assert rc == 0
    df = pd.read_csv(out)
    assert len(df) == 3 * 2  # 3 schedules x (1 profile + all)
    assert (df[[c for c in df if c.endswith("_change")]].to_numpy() == 0).all()  # the same flights, bit for bit
    assert (df["runs_ok"] == [2, 2] * 3).all() and df["nominal_failures"].isna().all()
    assert cs.main(["baseline", "baseline", "--reset", "33", "--flights", "1"]) == 2
    assert "--reset [33.0]: not design times" in capsys.readouterr().err
