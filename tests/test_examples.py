"""Every script of examples/ runs as written (small arguments where the default is long), each in a
scratch folder; the printed lines are checked for what each example says it shows."""
import math
import pathlib
import runpy
import sys

import pytest

import vegasim

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"


def run_example(name: str, args: list[str], monkeypatch, capsys) -> str:
    monkeypatch.setattr(sys, "argv", [str(EXAMPLES / name), *args])
    runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    return capsys.readouterr().out


def test_every_example_is_tested():
    tested = {"linearise_and_tune.py", "campaign_table.py", "mu_of_a_loop.py", "my_mission.py", "vega_filter_tuning.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


def test_linearise_and_tune(monkeypatch, capsys):
    out = run_example("linearise_and_tune.py", ["--t", "50", "--starts", "2"], monkeypatch, capsys)
    assert "unstable open-loop poles" in out and "Table 2 margins of the tuned law" in out
    assert "gamma = " in out and out.count("baseline") >= 4


def test_campaign_table(tmp_path, monkeypatch, capsys):
    out = run_example("campaign_table.py", ["--runs", "8", "--out", str(tmp_path / "c")], monkeypatch, capsys)
    assert out.startswith("8 runs, ") and (tmp_path / "c" / "runs.parquet").is_file()
    assert "flags most correlated with the Q alpha peak: " in out and "Qalpha_inf" in out


def test_mu_of_a_loop(monkeypatch, capsys):
    out = run_example("mu_of_a_loop.py", ["--t", "60", "--n-omega", "12"], monkeypatch, capsys)
    assert "peak mu upper bound" in out and "worst case: boundary at" in out and "flown nonlinearly: ok" in out


def test_my_mission(tmp_path, monkeypatch, capsys):
    out = run_example("my_mission.py", ["--out", str(tmp_path / "m")], monkeypatch, capsys)
    lines = out.splitlines()
    assert lines[0].startswith("stale: ") and "pitchover_angle" in lines[0]  # the edit is seen, by field
    assert lines[1].startswith("vv05-like") and lines[2].startswith("my-launcher")
    # the copy's pitch-over is the bundled one plus the example's default 1 deg (printed to 0.01 deg)
    po = math.degrees(vegasim.load_mission("vv05-like").value("trajectory", "pitchover_angle"))  # SI: rad
    assert f"pitch-over {po:.2f} deg" in lines[1] and f"pitch-over {po + 1:.2f} deg" in lines[2]


@pytest.mark.slow
def test_vega_filter_tuning(monkeypatch, capsys):
    out = run_example("vega_filter_tuning.py", ["--starts", "2", "--workers", "1"], monkeypatch, capsys)
    assert "LF-GM" in out
