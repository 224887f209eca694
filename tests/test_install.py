"""A non-editable install works away from the repository: the bundled missions are package data.

The project is built and installed with ``pip install --no-deps .`` (a wheel, not a link to the
source tree) into a new virtual environment; the dependencies come from this test's environment
through a path file, so nothing is downloaded but the build backend. ``vega mission`` and
``vega figures`` then run from a folder outside the repository, and the package they import is the
installed copy.
"""
import os
import pathlib
import subprocess
import sysconfig
import venv

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _clean_env() -> dict:
    """This environment without what would put the repository's source on sys.path
    (scripts/test_blas_kernels.py sets PYTHONPATH to the checkout)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env["MPLBACKEND"] = "Agg"
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    env_dir = tmp_path_factory.mktemp("venv")
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    site = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True, env=_clean_env()).stdout.strip()
    # this environment's packages (numpy, casadi, ...) without its editable vegasim: a plain path
    # line, so the .pth files there (the editable finder) are not executed
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    pathlib.Path(site, "_test_deps.pth").write_text("\n".join(sorted(deps)) + "\n")
    build = tmp_path_factory.mktemp("build")
    r = subprocess.run([py, "-m", "pip", "install", "--quiet", "--no-deps", "--no-warn-script-location", str(ROOT)],
                       capture_output=True, text=True, cwd=build, env=_clean_env())
    if r.returncode != 0:
        pytest.fail(f"pip install . failed:\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}")
    return env_dir


def _run(env_dir, args, cwd):
    return subprocess.run([env_dir / "bin" / "vega", *args], capture_output=True, text=True, cwd=cwd,
                          env=_clean_env(), timeout=600)


def test_installed_package_is_the_copy_with_its_missions(installed, tmp_path):
    r = subprocess.run([installed / "bin" / "python", "-c",
                        "import vegasim, vegasim.mission as m; print(vegasim.__file__); print(m.MISSIONS_DIR)"],
                       capture_output=True, text=True, cwd=tmp_path, check=True, env=_clean_env())
    pkg, missions = (pathlib.Path(x) for x in r.stdout.split())
    assert installed in pkg.parents and ROOT not in pkg.parents
    assert (missions / "vv05-like" / "mission.toml").is_file() and (missions / "vega-c-like" / "derived.json").is_file()
    assert (missions / "vv05-like" / "legacy_weights.json").is_file()


def test_vega_mission_and_figures_outside_the_repository(installed, tmp_path):
    r = _run(installed, ["mission"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "mission valid." in r.stdout
    r = _run(installed, ["figures", "--out", "figs"], tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ("fig2_mission.png", "fig3_launcher.png"):
        assert (tmp_path / "figs" / name).stat().st_size > 10_000
