"""Issue 11 items 1-3 and 5 (numerical blow-ups), issue 12 item 4: campaign records keyed on
content, damaged records reported by line without touching the file, comparisons that say how
campaigns differ, and runs.parquet."""
import dataclasses
import hashlib
import json
import os
import re
import shutil

import numpy as np
import pandas as pd
import pytest

import vegasim
from vegasim.cli import main
from vegasim.mission import FLAGS
from vegasim.plant import ACTUATION_FLAGS
from vegasim.sim import INDICATORS, RecordsError, dispersed_cases, read_records, run_batch, run_campaign

N = 3  # flights per small campaign (about 0.1 s each once the kernel is compiled)


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def gains_csv(tmp_path_factory, mission):
    p = tmp_path_factory.mktemp("ctl") / "g.csv"
    vegasim.baseline_schedule(mission).to_csv(p)
    return p


def _scale_gains(path, factor):
    head = [ln for ln in path.read_text().splitlines() if ln.startswith("#")]
    df = pd.read_csv(path, comment="#")
    df[["Kp", "Kd"]] *= factor
    path.write_text("\n".join(head) + "\n" + df.to_csv(index=False))


# ---------------------------------------------------------------- item 1: content-keyed resume

def test_resume_refuses_a_gains_csv_edited_in_place(mission, gains_csv, tmp_path):
    g = tmp_path / "g.csv"
    shutil.copy(gains_csv, g)
    out = tmp_path / "S"
    c1 = run_campaign(mission, out, n=N, controller=str(g), wind="moderate", workers=1, progress=False)
    assert set(c1.records["status"]) == {"ok"}
    before = sha(out / "runs.jsonl")
    _scale_gains(g, 0.3)  # the reproduction: Kp, Kd x 0.3 (a fresh folder diverges)
    with pytest.raises(ValueError, match=r"campaign.json: field 'controller_digest' .*the controller's gains"):
        run_campaign(mission, out, n=N, controller=str(g), wind="moderate", workers=1, progress=False)
    # run_batch on its own refuses too (the record keys hold the gains by content)
    cases = dispersed_cases(N, wind="moderate")
    with pytest.raises(ValueError, match=r"runs.jsonl: line 1: case 0 was recorded from other inputs"):
        run_batch(mission, cases, controller=str(g), workers=1, progress=False, out=out)
    assert sha(out / "runs.jsonl") == before
    # a fresh folder with the edited gains gives other results: they would have been mixed
    fresh = run_campaign(mission, tmp_path / "F", n=N, controller=str(g), wind="moderate", workers=1, progress=False)
    assert not np.allclose(fresh.records["Qalpha_inf"], c1.records["Qalpha_inf"], rtol=1e-3)


def test_resume_refuses_an_edited_mission_copy_with_the_same_name(mission, tmp_path):
    dst = tmp_path / "m"
    shutil.copytree(vegasim.mission.MISSIONS_DIR / "vv05-like", dst)
    m1 = vegasim.load_mission(dst)
    assert m1.name == "vv05-like"
    out = tmp_path / "S"
    run_campaign(m1, out, n=2, wind="moderate", workers=1, progress=False)
    p = dst / "mission.toml"
    p.write_text(p.read_text().replace('omega_n = { value = 67.8', 'omega_n = { value = 60.0'))
    m2 = vegasim.load_mission(dst)
    assert m2.name == "vv05-like"
    # the baseline rule is derived from the mission: re-record it for the edited copy (standing in
    # for `vega baseline --search`, which would take minutes), so that only the resume can object
    from vegasim.controller import load_rules, save_rules

    save_rules(m2, load_rules(m1))
    with pytest.raises(ValueError, match=r"field 'mission_digest' .*the mission's files or values"):
        run_campaign(m2, out, n=2, wind="moderate", workers=1, progress=False)
    # the same content elsewhere (the bundled mission) is the same input: it resumes, nothing appended
    lines = (out / "runs.jsonl").read_text()
    m3 = vegasim.load_mission(vegasim.mission.MISSIONS_DIR / "vv05-like")
    run_campaign(m3, out, n=2, wind="moderate", workers=1, progress=False)
    assert (out / "runs.jsonl").read_text() == lines


def test_resume_keys_a_wind_csv_on_its_numbers_not_its_path(mission, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    w = tmp_path / "w.csv"
    w.write_text("altitude_m,speed_mps\n0,0\n10000,20\n20000,5\n")
    out = tmp_path / "S"
    run_campaign(mission, out, n=2, wind=str(w), workers=1, progress=False)
    text = (out / "runs.jsonl").read_text() + (out / "campaign.json").read_text()
    assert str(tmp_path) not in text and os.getcwd() not in text  # no machine path in the records
    assert json.loads((out / "campaign.json").read_text())["wind"] == "w.csv"
    # same numbers under another name: resumes
    w2 = tmp_path / "copy.csv"
    shutil.copy(w, w2)
    run_campaign(mission, out, n=2, wind=str(w2), workers=1, progress=False)
    assert len((out / "runs.jsonl").read_text().splitlines()) == 2
    w.write_text("altitude_m,speed_mps\n0,0\n10000,25\n20000,5\n")
    with pytest.raises(ValueError, match=r"field 'wind_digest'"):
        run_campaign(mission, out, n=2, wind=str(w), workers=1, progress=False)


def test_resume_refuses_other_flight_code(mission, tmp_path, monkeypatch):
    from vegasim.sim import _provenance as pv

    out = tmp_path / "S"
    run_campaign(mission, out, n=2, workers=1, progress=False)
    monkeypatch.setattr(pv, "_CODE", "0" * 64)  # as if model.py had changed
    with pytest.raises(ValueError, match=r"field 'code_digest' .*flight code"):
        run_campaign(mission, out, n=2, workers=1, progress=False)


def test_records_name_the_mission_portably(mission):
    r = vegasim.simulate(mission, t_end=2.0)
    blob = json.dumps(r.inputs())
    assert r.options["mission"] == "vv05-like" and str(vegasim.mission.MISSIONS_DIR) not in blob


# ---------------------------------------------------------------- item 2: validate before writing

@pytest.mark.parametrize("argv,match", [
    (["--wind", "synthetic-jet-12kmm+moderate"], "unknown wind"),
    (["--wind", "nope.csv"], "nope.csv: cannot read wind profile"),
    (["--runs", "0"], "--runs: must be a whole number >= 1, got 0"),
    (["--seed", "-1"], "--seed: must be a whole number >= 0"),
    (["--controller", "nope.csv"], "--controller: 'nope.csv' is neither"),
])
def test_campaign_arguments_checked_before_anything_is_written(argv, match, tmp_path, capsys):
    out = tmp_path / "S"
    assert main(["campaign", "--runs", "2", "--workers", "1", "--out", str(out)] + argv) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1
    assert not out.exists()  # not locked to the typo: a correct run can use the folder
    assert main(["campaign", "--runs", "2", "--workers", "1", "--wind", "moderate", "--out", str(out)]) == 0


def test_bad_wind_csv_rejected_before_the_campaign(mission, tmp_path):
    w = tmp_path / "bad.csv"
    w.write_text("altitude_m,speed_mps\n0,0\n1000,abc\n")
    with pytest.raises(vegasim.environment.WindError, match=r"bad.csv:3: non-numeric"):
        run_campaign(mission, tmp_path / "S", n=5, wind=str(w), progress=False)
    assert not (tmp_path / "S").exists()


# ---------------------------------------------------------------- item 3: damaged records

@pytest.fixture(scope="module")
def finished(mission, tmp_path_factory):
    out = tmp_path_factory.mktemp("camp") / "S"
    run_campaign(mission, out, n=N, wind="moderate", seed=4, workers=1, progress=False)
    return out


def _clone(src, dst):
    shutil.copytree(src, dst)
    return dst


GOOD = '{"index": 0, "key": "k", "status": "ok", "t_end": 1.0, "metrics": {"z_inf": 1.0}, "inputs": {}}'


@pytest.mark.parametrize("bad,why", [
    ("42", "not a record (JSON a number)"),
    ("null", "not a record (JSON null)"),
    ('["x"]', "not a record (JSON an array)"),
    (GOOD.replace(', "metrics": {"z_inf": 1.0}', ""), "field 'metrics' missing"),
    (GOOD.replace('"index": 0', '"index": "0"'), "field 'index' must be a non-negative integer"),
    (GOOD.replace('"index": 0', '"index": -3'), "field 'index' must be a non-negative integer"),
    (GOOD.replace('"ok"', '"fine"'), "field 'status' must be one of"),
    ('{"index": 1, "key": "abc", "sta', "not valid JSON"),  # a torn line in the middle is not the last one
    ("\udcff".encode("utf-8", "surrogateescape").decode("latin-1"), "not UTF-8 text"),
])
def test_malformed_record_reported_by_line_and_file_untouched(mission, finished, tmp_path, bad, why, capsys):
    out = _clone(finished, tmp_path / "S")
    p = out / "runs.jsonl"
    lines = p.read_bytes().split(b"\n")
    raw = bad.encode("latin-1") if why == "not UTF-8 text" else bad.encode()
    p.write_bytes(b"\n".join(lines[:1] + [raw] + lines[1:]))
    before = sha(p)
    with pytest.raises(RecordsError, match=rf"runs.jsonl: 1 line\(s\) are not campaign records: line 2: {re.escape(why)}"):
        read_records(out)
    with pytest.raises(RecordsError, match=r"line 2"):
        run_campaign(mission, out, n=N, wind="moderate", seed=4, workers=1, progress=False)
    assert main(["campaign", "--compare", str(finished), str(out)]) == 2
    err = capsys.readouterr().err
    assert "line 2" in err and err.count("\n") == 1
    assert sha(p) == before  # never a rewritten byte
    assert len(read_records(out, errors="skip")) == N


def test_torn_last_line_is_rerun_and_marked_without_rewriting(mission, finished, tmp_path):
    out = _clone(finished, tmp_path / "S")
    p = out / "runs.jsonl"
    full = p.read_bytes()
    lines = full.split(b"\n")[:-1]
    torn = b"\n".join(lines[:-1]) + b"\n" + lines[-1][: len(lines[-1]) // 2]  # crash mid-write
    p.write_bytes(torn)
    assert len(read_records(out)) == N - 1  # the cut line is ignored
    c = run_campaign(mission, out, n=N, wind="moderate", seed=4, workers=1, progress=False)
    data = p.read_bytes()
    assert data.startswith(torn)  # only appended to
    assert len(c.records) == N and set(c.records["status"]) == {"ok"}
    ref = pd.read_parquet(finished / "runs.parquet").set_index("index")
    np.testing.assert_array_equal(c.records["Qalpha_inf"].to_numpy(), ref["Qalpha_inf"].to_numpy())
    marker = json.loads(data.split(b"\n")[N])
    assert marker["torn"] == N
    # the marked line stays recognised: a second resume reads cleanly and appends nothing
    run_campaign(mission, out, n=N, wind="moderate", seed=4, workers=1, progress=False)
    assert p.read_bytes() == data


def test_compare_an_all_error_campaign_and_different_definitions(mission, finished, tmp_path, capsys):
    err_dir = tmp_path / "E"
    run_batch(mission, [{"t_end": 500.0}] * 2, workers=1, progress=False, out=err_dir)  # every run fails
    other = tmp_path / "O"
    run_campaign(mission, other, n=2, wind="light", seed=1, workers=1, progress=False)
    assert main(["campaign", "--compare", str(finished), str(err_dir), str(other)]) == 0
    out = capsys.readouterr().out
    assert "campaign 'E' has no run that ended ok: its indicators are NaN" in out
    assert "campaign 'E' has no campaign.json" in out
    assert "campaign 'O' differs from the reference 'S': wind 'light' (reference 'moderate'); seed 1 (reference 4); " \
           "run count 2 (reference 3)" in out
    assert "n/a" in out


# ---------------------------------------------------------------- item 5: a numerical blow-up is not a divergence

def _with_tvc(mission, **kw):
    vals = {k: dict(v) for k, v in mission.values.items()}
    vals["tvc"].update(kw)
    return dataclasses.replace(mission, values=vals, _cache={})


def test_numerical_blow_up_is_reported_as_such(mission):
    # zeta = 100 (now refused by the loader, possible in memory): RK4 at 10 ms blows up on the
    # actuator's fast pole -2 zeta wn = -1.36e4 1/s; it was reported as "diverged at 1.08 s"
    r = vegasim.simulate(_with_tvc(mission, zeta=100.0), t_end=5.0)
    assert r.status == "numerical" and "TVC actuator" in r.note and "not a flight divergence" in r.note
    assert not r.metrics["z_ok"]
    # within the mission's range (zeta 1.5) but a 40 ms step: |R(h lambda)| = 65 on the -177 1/s pole
    r = vegasim.simulate(_with_tvc(mission, zeta=1.5), dt=0.04, t_end=12.0)
    assert r.status == "numerical" and "40 ms" in r.note
    assert vegasim.simulate(_with_tvc(mission, zeta=1.5), t_end=12.0).status == "ok"  # 10 ms is fine


def test_rk4_stability_function():
    from vegasim.sim._flight import _rk4_gain

    # |R| = 1 on the real axis at z = -2.7853 (the classical RK4 stability bound)
    assert _rk4_gain(np.array([-2.78])) < 1 < _rk4_gain(np.array([-2.79]))
    assert _rk4_gain(np.array([0.0])) == 1.0


# ---------------------------------------------------------------- issue 12 item 4: runs.parquet

def test_runs_parquet_one_row_per_run(mission, finished):
    df = pd.read_parquet(finished / "runs.parquet")
    recs = {r["index"]: r for r in read_records(finished)}
    assert sorted(df["index"]) == list(range(N)) and len(recs) == N
    cases = dispersed_cases(N, seed=4, wind="moderate")
    for col in ["seed", "wind", "status", "t_end", *INDICATORS, "qalpha_margin", "z_ok", "z_dot_ok", "beta_ok",
                "qalpha_ok"] + [f"delta_{f}" for f in FLAGS + ACTUATION_FLAGS]:
        assert col in df.columns, col
    for _, row in df.iterrows():
        i = int(row["index"])
        assert row["seed"] == cases[i]["seed"] and row["wind"] == "moderate" and row["status"] == "ok"
        for f in FLAGS + ACTUATION_FLAGS:
            assert row[f"delta_{f}"] == cases[i]["delta"][f]  # exact: the same doubles
        for k in INDICATORS + ("qalpha_margin", "z_ok", "qalpha_ok"):
            assert row[k] == recs[i]["metrics"][k]
    assert df["z_ok"].dtype == bool or str(df["z_ok"].dtype) == "boolean"


def test_runs_parquet_of_a_batch_with_errors(mission, tmp_path):
    out = tmp_path / "B"
    run_batch(mission, [{"t_end": 3.0, "delta": {"rho": 0.5}}, {"t_end": 500.0}], workers=1, progress=False, out=out)
    df = pd.read_parquet(out / "runs.parquet").set_index("index")
    assert list(df["status"]) == ["ok", "error"] and "outside the ascent" in df.loc[1, "error"]
    assert df.loc[0, "delta_rho"] == 0.5 and df.loc[0, "delta_dTc"] == 0.0 and np.isnan(df.loc[1, "Qalpha_inf"])


def test_mission_digest_covers_every_data_file_of_the_folder(tmp_path):
    from vegasim.sim import mission_digest

    dst = tmp_path / "m"
    shutil.copytree(vegasim.mission.MISSIONS_DIR / "vv05-like", dst)
    d0 = mission_digest(vegasim.load_mission(dst))
    assert d0 == mission_digest(vegasim.load_mission(vegasim.mission.MISSIONS_DIR / "vv05-like"))  # by content
    (dst / "notes.py").write_text("# a script is not mission data\n")
    assert mission_digest(vegasim.load_mission(dst)) == d0
    rule = dst / "baseline_rule.csv"  # read by vegasim.baseline, not named in mission.toml
    text = rule.read_text()
    rule.write_text(text + "# edited\n")  # a comment is not content (issue 22 item 8): same digest
    assert mission_digest(vegasim.load_mission(dst)) == d0
    rows = text.splitlines()
    k = next(i for i, ln in enumerate(rows) if ln and ln[0].isdigit())  # the first data row
    rows[k] = rows[k].replace(rows[k].split(",")[1], rows[k].split(",")[1] + "1", 1)  # one digit more on w
    rule.write_text("\n".join(rows) + "\n")
    assert mission_digest(vegasim.load_mission(dst)) != d0


def test_bending_mode_outside_the_rk4_region_names_the_mode(mission):
    """A 40 ms sub-step leaves bending mode 2 (stiffened by its flag: up to 75 rad/s late in the
    flight, h omega 3.0 > 2.83 on the imaginary axis) outside the RK4 region, the actuator (its
    flag at -1) inside: the flight says so, and its reading of the dispersed bending columns gives
    the same note as :func:`integration_check` on the full parameter rows."""
    from vegasim.controller import pole_placement_schedule
    from vegasim.sim import _flight as S
    from vegasim.sim import integration_check

    delta = {"omega_q": 0.5, "TVC": -1.0, "dTc": 0.3}
    su = S._setup(mission, pole_placement_schedule(mission), None, delta, 0, 2, 0.04, 1.0, mission.burn_time,
                  None, 0.0, None)
    note = integration_check(mission, delta, 2, 0.04, su.p, su.grid["names"])
    assert "bending mode 2" in note and "40 ms" in note
    r = vegasim.simulate(mission, pole_placement_schedule(mission), delta=delta, dt=0.04)
    assert r.status == "numerical" and r.note == note
    assert integration_check(mission, delta, 2, 0.01, su.p, su.grid["names"]) == ""
