"""CLI smoke tests: each subcommand runs, writes its files; bad input is one line, no traceback."""
import shutil
import subprocess
import sys

from vegasim.cli import main


def test_mission(capsys):
    assert main(["mission"]) == 0
    assert "mission valid." in capsys.readouterr().out


def test_trajectory(tmp_path, capsys):
    assert main(["trajectory", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "max Q" in out and (tmp_path / "trajectory.csv").is_file()


def test_linearise(tmp_path, capsys):
    assert main(["linearise", "--t", "50", "--modes", "1", "--delta", "rho=0.5", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "poles:" in out and (tmp_path / "linear_t50.npz").is_file()


def test_figures(tmp_path):
    assert main(["figures", "--out", str(tmp_path)]) == 0
    for name in ("fig2_mission.png", "fig3_launcher.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_bad_flag_one_line(capsys):
    assert main(["linearise", "--t", "50", "--delta", "roh=1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown uncertainty flag 'roh'" in err


def test_baseline_refine_needs_search(tmp_path, capsys):
    # --refine is a way of running --search: alone it is refused before anything is written
    assert main(["baseline", "--refine", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--refine" in err and "--search" in err
    assert not (tmp_path / "b" / "gains.csv").exists()


def test_bad_mission_one_line_no_traceback(tmp_path):
    import vegasim

    dst = tmp_path / "m"
    shutil.copytree(vegasim.mission.MISSIONS_DIR / "vv05-like", dst)
    p = dst / "mission.toml"
    p.write_text(p.read_text().replace("fairing = { value = 470.0", "fairing = { value = -470.0"))
    r = subprocess.run([sys.executable, "-m", "vegasim.cli", "mission", "--mission", str(dst)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and r.stderr.strip().count("\n") == 0
    assert "mission.toml: field 'mass.fairing'" in r.stderr
