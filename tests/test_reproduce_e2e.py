"""``vega reproduce --quick`` end to end: every figure and table its report names exists, the HTML
renders in a real browser, a kill in the middle of a stage resumes to the same report, and one
changed input makes stale only the stages that depend on it (the plan) and re-runs them (a run).

Minutes, not seconds: marked ``reproduce`` and run as a CI step of its own (``python -m pytest -m
reproduce``; ``.ci/run``). One uninterrupted quick run (the module's fixture) is the reference;
the other checks start from a copy of it, so they redo only the stages they are about.
"""
import json
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from test_reproduce import _chromium, check_page_in_browser
from vegasim.environment.wind import DESIGN_PROFILES

pytestmark = pytest.mark.reproduce

ROOT = pathlib.Path(__file__).resolve().parent.parent
#: the sections of REPORT.md that change from run to run: when it was written, and what each stage
#: did in this run and how long it took
VOLATILE = ("Written ", "## Stages")
#: the design wind profiles, the campaigns' (their folders are named <profile>+moderate)
PROFILES = tuple(DESIGN_PROFILES)


def _vega(*args, cwd, check=True, **kw):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, "-m", "vegasim.cli", *args], cwd=cwd, env=env, capture_output=True,
                         text=True, **kw)
    if check:
        assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return res


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """An uninterrupted ``vega reproduce --quick`` (the reference of the other checks)."""
    root = tmp_path_factory.mktemp("reproduce")
    t0 = time.perf_counter()
    res = _vega("reproduce", "--quick", "--out", "A", cwd=root)
    print(f"vega reproduce --quick: {time.perf_counter() - t0:.0f} s wall clock")
    return root, root / "A", res


def stable_report(path: pathlib.Path) -> str:
    """REPORT.md without its volatile parts (the date line, the stage table)."""
    text = path.read_text()
    keep, skip = [], False
    for line in text.splitlines():
        if line.startswith("## "):
            skip = line.startswith(VOLATILE[1])
        if skip or line.startswith(VOLATILE[0]) or line.startswith("Status:"):
            continue
        keep.append(line)
    return "\n".join(keep)


def tables(out: pathlib.Path) -> dict[str, pd.DataFrame]:
    """Every CSV output of a reproduction, by value (their header lines say which inputs made them)."""
    doc = json.loads((out / "reproduce.json").read_text())
    files = sorted({f for r in doc["stages"].values() for f in r["outputs"] if f.endswith(".csv")})
    return {f: pd.read_csv(out / f, comment="#") for f in files}


def test_every_stage_finished_and_every_named_file_exists(quick):
    root, out, res = quick
    doc = json.loads((out / "reproduce.json").read_text())
    assert "FAILED" not in res.stdout and "not run" not in res.stdout, res.stdout
    md = (out / "REPORT.md").read_text()
    links = set(re.findall(r"\]\(([^)#\s]+)\)", md))
    assert len(links) > 40
    missing = [p for p in links if not (out / p).exists()]
    assert not missing, missing
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", md)
    # the paper's figures the project draws, each named with its counterpart
    for n in (2, 3, 5, 9, 10, 11, 12, 13, 14, 16, 17, 18, 19, 20):
        assert re.search(rf"\*Fig\. {n}[ a-z(:]", md), f"Fig. {n} not named in the report"
    assert len(figures) >= 20
    outputs = {f for r in doc["stages"].values() for f in r["outputs"]}
    assert set(figures) <= outputs  # every figure shown is a stage's output, by its digest
    page = (out / "report.html").read_text()
    assert page.count("<img ") == len(figures)
    assert "<script" not in page and "http://" not in page and "https://" not in page


def test_the_report_names_the_claims_and_the_matrix(quick):
    _, out, _ = quick
    md = (out / "REPORT.md").read_text()
    for heading in ("## The paper's claims and ours", "## Table 2 compliance of every design", "## Stages",
                    "## Inputs", "## Package versions", "## Monte Carlo campaigns"):
        assert heading in md
    claims = md.split("## The paper's claims and ours", 1)[1].split("\n## ", 1)[0]
    assert "not in this run" not in claims  # every claim the project can check was checked
    assert "**not reproduced**" in claims or "reproduced" in claims
    # the compliance matrix holds a value for every design
    matrix = md.split("## Table 2 compliance of every design", 1)[1].split("\n## ", 1)[0]
    assert "not run" not in matrix


@pytest.mark.skipif(_chromium() is None, reason="no chromium installed (.ci/run installs Debian's chromium)")
def test_the_report_renders_in_a_browser(quick, tmp_path):
    _, out, _ = quick
    n = (out / "report.html").read_text().count("<img ")
    check_page_in_browser(out / "report.html", tmp_path, n)


def test_a_second_run_skips_every_stage(quick, tmp_path):
    root, out, _ = quick
    b = tmp_path / "B"
    shutil.copytree(out, b)
    res = _vega("reproduce", "--quick", "--out", str(b), cwd=root)
    ran = [ln for ln in res.stdout.splitlines() if re.match(r"\[\s*\d+/\d+\] \S+\s+(ran|resumed)", ln)]
    assert not ran, ran
    assert stable_report(b / "REPORT.md") == stable_report(out / "REPORT.md")


def test_kill_in_a_stage_then_resume_gives_the_same_report(quick, tmp_path):
    """``kill -9`` in the middle of a stage (mu at the 9 points, once some points are done), then the
    same command: the stage resumes from its finished points, and the report equals the
    uninterrupted run's (tables by value)."""
    root, out, _ = quick
    b = tmp_path / "B"
    shutil.copytree(out, b)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), MPLBACKEND="Agg")
    p = subprocess.Popen([sys.executable, "-m", "vegasim.cli", "reproduce", "--quick", "--out", str(b), "--redo",
                          "mu-baseline", "campaign-baseline-kourou-strong-10.5km"], cwd=root, env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    work = b / ".reproduce-work" / "mu-baseline" / "mu"
    deadline = time.time() + 900
    while time.time() < deadline and p.poll() is None and len(list(work.glob("*.point.json"))) < 2:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGKILL)  # kill -9 of the command and its workers
    p.wait()
    n_done = len(list(work.glob("*.point.json")))
    assert 2 <= n_done < 9, n_done
    doc = json.loads((b / "reproduce.json").read_text())
    assert "mu-baseline" not in doc["stages"]  # dropped by --redo, not recorded again: not done
    res = _vega("reproduce", "--quick", "--out", str(b), cwd=root)
    assert re.search(r"mu-baseline\s+resumed ", res.stdout), res.stdout
    assert f"resuming: {n_done} of 9 points done" in res.stderr
    assert stable_report(b / "REPORT.md") == stable_report(out / "REPORT.md")
    ta, tb = tables(out), tables(b)
    assert ta.keys() == tb.keys()
    for f in ta:
        pd.testing.assert_frame_equal(ta[f], tb[f], check_exact=True, obj=f)
    camp = "campaigns/baseline/kourou-strong-10.5km+moderate/runs.parquet"  # re-run from its start: the same records
    pd.testing.assert_frame_equal(pd.read_parquet(out / camp), pd.read_parquet(b / camp), check_exact=True)


def test_one_changed_input_reruns_only_its_dependents(quick, tmp_path):
    """Recalibrated legacy weights (one weight of one point changed).

    ``--plan`` (nothing run) names the designs that read them (the wind and robust designs; with
    --quick the legacy design too, which then tunes with the stored calibration) as stale, what
    depends on their gains as waiting on them, and the ascent, the LFT, the baseline and the
    baseline's margins, mu and campaigns as up to date. A run of the legacy chain (``--only``: the
    full dependent set would re-tune the robust design, minutes of CI for no other check) re-runs
    exactly what the plan said, records why in the report's stage table, and the next plan sees
    the legacy gains it changed: the legacy campaigns it did not run are now stale."""
    import vegasim
    from vegasim.design import save_legacy_weights
    from vegasim.mission import mission_folder

    root, out, _ = quick
    mission = tmp_path / "mission"
    shutil.copytree(mission_folder("vv05-like"), mission, ignore=shutil.ignore_patterns("__pycache__"))
    w = json.loads((mission / "legacy_weights.json").read_text())
    w["points"][1]["weights"]["z_max"] *= 1.5  # t = 20 s
    f = tmp_path / "weights.json"
    f.write_text(json.dumps(w))
    save_legacy_weights(vegasim.load_mission(mission), f)
    c = tmp_path / "C"
    shutil.copytree(out, c)
    args = ("reproduce", "--quick", "--mission", str(mission), "--out", str(c))
    baseline_chain = ("trajectory", "figures", "winds", "lft", "baseline", "margins-baseline", "mu-baseline",
                      "worst-case-baseline", *(f"campaign-baseline-{p}" for p in PROFILES))

    def plan():
        lines = _vega(*args, "--plan", cwd=root).stdout.splitlines()
        return {ln.split()[0]: ln.split(None, 1)[1] for ln in lines if ln.strip()}

    before = plan()
    for st in ("mission", "tune-legacy", "tune-wind-moderate", "tune-wind-severe", "tune-robust"):
        assert before[st].startswith("will run       inputs changed: legacy_weights"), (st, before[st])
    for st in ("margins-legacy", "margins-robust", "mu-robust", "fig19", *(f"campaign-legacy-{p}" for p in PROFILES)):
        assert before[st].startswith("after upstream runs if "), (st, before[st])
    for st in baseline_chain:
        assert before[st].startswith("up to date"), (st, before[st])
    assert (c / "reproduce.json").read_text() == (out / "reproduce.json").read_text()  # --plan wrote nothing

    only = ("margins-legacy", f"campaign-legacy-{PROFILES[0]}")
    res = _vega(*args, "--only", *only, cwd=root)
    status = dict(re.findall(r"\[\s*\d+/\d+\] (\S+)\s+(ran|resumed|skipped)", res.stdout))
    assert {k for k, v in status.items() if v == "ran"} == {"mission", "tune-legacy", *only}, res.stdout
    assert status["baseline"] == "skipped", res.stdout  # needed by the legacy margins, inputs unchanged
    stages = (c / "REPORT.md").read_text().split("## Stages", 1)[1]
    assert re.search(r"`tune-legacy` .*\| ran \| inputs changed: legacy_weights", stages)
    assert re.search(r"`margins-legacy` .*\| ran \| inputs changed: tune-legacy's outputs", stages)
    assert re.search(r"`tune-robust` .*\| skipped \| not selected \(--only\)", stages)
    n_unselected = int(re.search(r"\[\s*\d+/(\d+)\]", res.stdout).group(1)) - len(status)  # the lines not printed
    assert f"ran, 1 skipped with their inputs unchanged, {n_unselected} not selected (--only)" in stages, stages[:600]

    after = plan()
    for st in ("mission", "tune-legacy", *only, *baseline_chain):
        assert after[st].startswith("up to date"), (st, after[st])
    for st in ("tune-wind-moderate", "tune-wind-severe", "tune-robust"):
        assert after[st].startswith("will run       inputs changed: legacy_weights"), (st, after[st])
    for p in PROFILES[1:]:  # the legacy gains changed: their other campaigns are stale, not waiting
        assert after[f"campaign-legacy-{p}"].startswith("will run       inputs changed: upstream:tune-legacy"), p


def test_the_campaigns_on_a_dask_scheduler_give_the_same_records(quick, tmp_path, monkeypatch):
    """``--scheduler``: a campaign stage run again on a Dask cluster (a local one, its scheduler's
    tcp address) gives the records of the local processes, exactly."""
    distributed = pytest.importorskip("dask.distributed")
    root, out, _ = quick
    b = tmp_path / "B"
    shutil.copytree(out, b)
    stage = "campaign-wind-severe-kourou-moderate-14km"
    monkeypatch.setenv("PYTHONPATH", str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))  # the workers' vegasim
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as cl:
        res = _vega("reproduce", "--quick", "--out", str(b), "--redo", stage, "--only", stage, "--scheduler",
                    cl.scheduler_address, cwd=root)
    assert re.search(rf"{stage}\s+ran", res.stdout), res.stdout
    f = "campaigns/wind-severe/kourou-moderate-14km+moderate/runs.parquet"
    # every number equal; the controller column names the gains file by its path, which moves with
    # the copied folder and the working directory (A/tune/wind-severe/... against wind-severe/...)
    a_, b_ = pd.read_parquet(out / f), pd.read_parquet(b / f)
    assert a_["controller"].str.endswith("wind-severe/gains.csv").all()
    assert b_["controller"].str.endswith("wind-severe/gains.csv").all()
    pd.testing.assert_frame_equal(a_.drop(columns=["controller"]), b_.drop(columns=["controller"]), check_exact=True)
