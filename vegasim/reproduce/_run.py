"""``reproduce``: the paper's workflow for one mission into one folder, then its report.

:func:`reproduce` checks every input before any work (the mission, the user's gain files, the
output folder, the scheduler), builds the stages (:func:`vegasim.reproduce.build_stages`), runs
them (:func:`vegasim.reproduce.run_stages`: skipped while their inputs are unchanged, resumed
after a kill) and writes ``REPORT.md`` and ``report.html`` whatever happened, so a failed or
interrupted run still says what is done.
"""
from __future__ import annotations

import dataclasses
import functools
import os
import pathlib
import re
from typing import Any, Callable, Mapping, Sequence

from ._engine import NUMERICAL_PACKAGES, RunSummary, output_lock, package_versions, run_stages, source_digest
from ._stages import Context, Settings, build_stages

__all__ = ["reproduce", "plan", "ReproduceResult", "default_out", "code_digest", "REPORT_FILES", "USER_RESULTS"]

#: the report files written into the output folder
REPORT_FILES = ("REPORT.md", "report.html")
#: modules left out of the stages' code digest: the command line, the report (which is rewritten
#: at every run, so a change of its layout re-runs no computation) and the bundled missions' scripts
#: (their ``derive_tables.py`` writes the mission's data files, which enter every stage's key through
#: the mission digest, :func:`vegasim.sim.mission_files`; editing another mission's script re-runs
#: nothing of this one)
_NOT_IN_DIGEST = ("vegasim/cli", "vegasim/reproduce/_report.py", "vegasim/reproduce/_claims.py",
                  "vegasim/reproduce/_html.py", "vegasim/missions")


@dataclasses.dataclass(frozen=True)
class ReproduceResult:
    """What :func:`reproduce` did.

    Parameters
    ----------
    out : pathlib.Path
        The output folder.
    summary : RunSummary
        Each stage's status, reason and time in this run.
    report : tuple of pathlib.Path
        ``REPORT.md`` and ``report.html``.
    settings : Settings
        The counts used.
    """

    out: pathlib.Path
    summary: RunSummary
    report: tuple
    settings: Settings

    @property
    def ok(self) -> bool:
        """Whether every stage finished or does not apply (:attr:`RunSummary.ok`).

        Returns
        -------
        bool
        """
        return self.summary.ok


#: the root of the default output folders: a user's own folder, never the repository's bundled
#: ``results/`` (which only an explicit ``--out results`` writes)
USER_RESULTS = pathlib.Path("vega-results")


def default_out(mission, quick: bool = False) -> pathlib.Path:
    """The default output folder of a reproduction.

    Parameters
    ----------
    mission : vegasim.mission.Mission
        The mission.
    quick : bool
        The quick variant (its own folder: a quick run never replaces a full one).

    Returns
    -------
    pathlib.Path
        ``vega-results/reproduce`` (``reproduce-quick``) for the reference mission ``vv05-like``,
        ``vega-results/<mission name>/reproduce[-quick]`` for any other.
    """
    leaf = "reproduce-quick" if quick else "reproduce"
    if mission.name == "vv05-like":
        return USER_RESULTS / leaf
    return USER_RESULTS / (re.sub(r"[^A-Za-z0-9._-]+", "_", str(mission.name)).strip("._") or "mission") / leaf


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """The code every stage's key holds: the source digest of ``vegasim`` and ``synthesis`` (command
    line and report left out) and the versions of the numerical packages.

    Returns
    -------
    str
        ``"<source digest> <package>=<version> ..."`` (computed once per process).
    """
    import synthesis

    import vegasim

    roots = [pathlib.Path(vegasim.__file__).parent, pathlib.Path(synthesis.__file__).parent]
    vers = package_versions(NUMERICAL_PACKAGES)
    return source_digest(roots, exclude=_NOT_IN_DIGEST) + " " + " ".join(f"{k}={v}" for k, v in sorted(vers.items()))


def _check_controllers(mission, controllers: Mapping[str, Any]) -> dict[str, pathlib.Path]:
    from ..controller import resolve_controller

    reserved = {"baseline", "legacy", "wind-moderate", "wind-severe", "robust"}
    out = {}
    for label, path in controllers.items():
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", label) or label in reserved:
            raise ValueError(f"--controller {label}={path}: the label must be letters, digits, '.', '_', '-' and not one "
                             f"of {', '.join(sorted(reserved))}")
        p = pathlib.Path(path)
        if not p.is_file():
            raise ValueError(f"--controller {label}={path}: no such gains file")
        resolve_controller(mission, str(p))  # a bad CSV fails here, naming the file and column
        out[label] = p.resolve()
    return out


def _prepare(mission, out, quick, workers, client, controllers, seed, create: bool = True, calibrate: bool = False):
    import vegasim

    from .._io import check_out_dir

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers must be a whole number >= 1, got {workers!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"--seed must be a whole number >= 0, got {seed!r}")
    m = mission if hasattr(mission, "tables") else vegasim.load_mission(mission)
    users = _check_controllers(m, controllers or {})
    out = pathlib.Path(out if out is not None else default_out(m, quick))
    if calibrate and quick:
        raise ValueError("--calibrate: a quick run tunes with the mission's stored calibration; calibrate in a full run")
    settings = Settings.quick_run(seed) if quick else Settings.full(seed, calibrate=calibrate)
    from ._engine import read_manifest

    before = read_manifest(out).get("meta", {}).get("settings") if out.is_dir() else None
    if before is not None and bool(before.get("quick")) != settings.quick:
        kind = "quick" if before.get("quick") else "full"
        raise ValueError(f"--out {out}: holds a {kind} reproduction; a {'quick' if quick else 'full'} run would replace "
                         "its results: use another --out folder")
    if create:
        out = check_out_dir(out)
    context = Context(m, settings, out, workers=workers, client=client, controllers=users)
    return m, out, settings, context, build_stages(context)


def plan(mission="vv05-like", out=None, quick: bool = False, controllers: Mapping[str, Any] | None = None,
         seed: int = 0, calibrate: bool = False) -> list[tuple[str, str, str, str]]:
    """What :func:`reproduce` would do now, without running or writing anything.

    Parameters
    ----------
    mission : str, path-like or Mission
        The mission.
    out : path-like, optional
        The output folder (default :func:`default_out`).
    quick : bool
        The quick settings.
    controllers : mapping, optional
        ``{label: gains CSV}``: extra designs.
    seed : int
        The seed.
    calibrate : bool
        The legacy weights calibrated again (a full run only).

    Returns
    -------
    list of tuple
        ``(stage, paper, state, why)`` (:func:`vegasim.reproduce.plan_stages`).
    """
    from ._engine import plan_stages

    m, out, settings, context, stages = _prepare(mission, out, quick, 1, None, controllers, seed, create=False,
                                                 calibrate=calibrate)
    paper = {s.name: s.paper for s in stages}
    return [(n, paper[n], st, why) for n, st, why in plan_stages(stages, out, context, code_digest())]


def reproduce(mission="vv05-like", out=None, quick: bool = False, workers: int = 2, client=None,
              controllers: Mapping[str, Any] | None = None, redo: Sequence[str] = (), only: Sequence[str] | None = None,
              seed: int = 0, progress: bool = True, log: Callable[[str], None] | None = None,
              command: str = "", calibrate: bool = False) -> ReproduceResult:
    """Run the paper's workflow for a mission into a folder and write its report.

    Parameters
    ----------
    mission : str, path-like or Mission
        A bundled mission name, a mission folder or a loaded mission.
    out : path-like, optional
        The output folder (default :func:`default_out`). The bundled ``results/`` is written only
        when named here. A folder holding a full reproduction refuses a quick one, and the other
        way round.
    quick : bool
        The same stages with fewer samples, runs and frequencies (:meth:`Settings.quick_run`).
    workers : int
        Processes for the parallel parts (the numbers do not depend on it).
    client : dask.distributed.Client, optional
        Runs the campaigns' flights on a Dask cluster.
    controllers : mapping, optional
        ``{label: gains CSV}``: extra designs analysed like the others (margins, mu, flights,
        campaigns).
    redo : sequence of str
        Stages to run again whatever their inputs (``"all"``: every stage).
    only : sequence of str, optional
        Run these stages and what they need; the others keep their earlier outputs.
    seed : int
        The seed of every random draw.
    progress : bool
        A progress bar per stage.
    log : callable, optional
        Called with one line per stage (default ``print``).
    command : str
        The command line, recorded in the report.
    calibrate : bool
        Calibrate the legacy weights again (minutes per point) instead of tuning with the
        mission's stored calibration (``legacy_weights.json``); a full run only.

    Returns
    -------
    ReproduceResult
        What each stage did and the report's paths.

    Raises
    ------
    ValueError
        A bad input, before any work: the mission (:class:`vegasim.mission.MissionError`), a
        gains file, ``workers``, ``seed``, the output folder, an unknown stage name, another
        writer on the folder.
    """
    from ._report import write_report

    m, out, settings, context, stages = _prepare(mission, out, quick, workers, client, controllers, seed,
                                                 calibrate=calibrate)
    names = [s.name for s in stages]
    for opt, sel in (("--redo", [n for n in redo if n != "all"]), ("--only", only or ())):
        unknown = [n for n in sel if n not in names]
        if unknown:  # before the code's digest and any work
            raise ValueError(f"{opt} {unknown[0]}: no such stage (see vega reproduce --plan)")
    redo = names if "all" in redo else list(redo)
    meta = {"command": command, "mission": m.name, "settings": settings.to_json(), "workers": workers,
            "scheduler": getattr(client, "scheduler_info", lambda: {})().get("address") if client else None,
            "controllers": {k: str(v) for k, v in context.controllers.items()}, "versions": package_versions(),
            "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}
    with output_lock(out):
        summary = run_stages(stages, out, context, code_digest(), redo=redo, only=only, progress=progress, log=log,
                             meta=meta, lock=False)
        report = write_report(out, summary, stages, context, meta)
    return ReproduceResult(out, summary, report, settings)
