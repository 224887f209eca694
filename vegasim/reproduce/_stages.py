"""The stages of ``vega reproduce``: the paper's workflow in dependency order, each with its inputs by
content and its outputs (the layout of the bundled ``results/``).

Order: the mission checks, the ascent and Table 1 levels, Fig. 2-3, the design winds (Fig. 11),
the LFT (Fig. 5); the baseline; the legacy recovery (Fig. 9) and the wind designs (Fig. 12-13);
every design's nominal and dispersed margins (Table 2, Fig. 16-17); the nominal flights (Fig. 10,
14); mu at the design points (Fig. 18) and the worst cases flown; the campaigns and their
comparison (Fig. 20); the report. :class:`Settings` holds what ``--quick`` changes: sample, run
and frequency counts, the same stages.

Inputs by content: the mission is its files' bytes (:func:`mission_inputs`) except its calibrated
legacy weights, an input of the wind designs only; a wind by its numbers
(:func:`vegasim.sim.wind_digest`); a gain file by its numbers
(:func:`vegasim.sim.schedule_digest`); the settings a stage reads; the outputs of the stages it
needs (:mod:`vegasim.reproduce._engine`).

Length: the list of every stage of the paper's workflow and the function each runs; they share
the settings, the design list and the folder conventions defined here, and the list reads best
next to what it runs (the engine, the report and the claims are modules of their own).
"""
from __future__ import annotations

import dataclasses
import json
import pathlib
import threading
from typing import Any, Mapping

import numpy as np
import pandas as pd

from .._io import save_figure, write_csv, write_json, write_text
from ._engine import Stage, StageContext, content_digest

__all__ = ["Settings", "Context", "Design", "build_stages", "mission_inputs", "mu_point", "design_list", "DESIGN_WIND",
           "PROFILE_TURBULENCE"]

#: the profile flown with moderate turbulence for the worst cases (the paper's VV05 wind: the design
#: profile closest to it)
DESIGN_WIND = "kourou-strong-10.5km"
#: the Dryden level on top of each profile in the campaigns (docs/results.md, Monte Carlo campaigns)
PROFILE_TURBULENCE = "moderate"


@dataclasses.dataclass(frozen=True)
class Settings:
    """What a reproduction computes: the counts ``--quick`` lowers, the rest fixed.

    Parameters
    ----------
    quick : bool
        The quick variant (the same stages, fewer samples, runs and frequencies).
    runs : int
        Flights per campaign (the paper: 500 per profile).
    dispersed : int
        Dispersed samples per design point for the margins (through the exact LFT).
    lft_samples : int
        Samples of Fig. 5's coverage plots (the paper: 1000).
    mu_frequencies : int
        Log-spaced frequencies of each mu sweep (0.1-300 rad/s; the lightly damped poles added).
    starts : int
        Random starts per design point of the H-infinity designs (the paper: 5).
    seed : int
        The seed of every random draw (dispersions, starts, samples, noise).
    mu_t : float
        The design point of Fig. 18a and of the worst cases [s] (the paper: 60 s).
    lft_t : float
        The time of the LFT and Fig. 5 [s] (the paper: 50 s).
    calibrate : bool
        The legacy recovery calibrates its weights again (``--calibrate``: minutes per point);
        False (the default): it tunes with the mission's stored calibration
        (``legacy_weights.json``, mission data that ``vega tune --design legacy --save-weights``
        derives) when it has one.
    """

    quick: bool = False
    runs: int = 500
    dispersed: int = 150
    lft_samples: int = 1000
    mu_frequencies: int = 100
    starts: int = 5
    seed: int = 0
    mu_t: float = 60.0
    lft_t: float = 50.0
    calibrate: bool = False

    @classmethod
    def full(cls, seed: int = 0, calibrate: bool = False) -> "Settings":
        """The reproduction of the bundled results.

        Parameters
        ----------
        seed : int
            The seed.
        calibrate : bool
            Calibrate the legacy weights again instead of using the mission's stored calibration.

        Returns
        -------
        Settings
        """
        return cls(seed=seed, calibrate=calibrate)

    @classmethod
    def quick_run(cls, seed: int = 0) -> "Settings":
        """``--quick``: every stage with 20 runs per campaign, 20 dispersed samples per point, 100
        Fig. 5 samples, 24 mu frequencies, 2 starts per design point, and the legacy recovery tuned
        with the mission's stored calibration instead of calibrating it again.

        Parameters
        ----------
        seed : int
            The seed.

        Returns
        -------
        Settings
        """
        return cls(quick=True, runs=20, dispersed=20, lft_samples=100, mu_frequencies=24, starts=2, seed=seed,
                   calibrate=False)

    def to_json(self) -> dict:
        """The settings as a dict.

        Returns
        -------
        dict
        """
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Design:
    """A controller the reproduction analyses: where its gains come from.

    Parameters
    ----------
    label : str
        Its name in folders and tables (``baseline``, ``legacy``, ``wind-severe``, a user's label).
    stage : str or None
        The stage that writes its gains (None: the baseline rule or a user's file).
    gains : str
        ``"baseline"``, the path of its ``gains.csv`` relative to the output folder (a stage's
        output), or a user's CSV path (absolute).
    paper : str
        Its counterpart in the paper.
    """

    label: str
    stage: str | None
    gains: str
    paper: str = ""

    def spec(self, out: pathlib.Path) -> str:
        """The controller spec for :func:`vegasim.controller.resolve_controller`.

        Parameters
        ----------
        out : pathlib.Path
            The output folder.

        Returns
        -------
        str
        """
        if self.gains == "baseline" or self.stage is None:
            return self.gains
        return str(out / self.gains)


@dataclasses.dataclass
class Context:
    """The shared inputs of every stage of one reproduction.

    Parameters
    ----------
    mission : vegasim.mission.Mission
        The mission (checked).
    settings : Settings
        The counts.
    out : pathlib.Path
        The output folder.
    workers : int
        Processes for the parallel parts (the numbers do not depend on it).
    client : dask.distributed.Client or None
        Runs the campaigns' flights on a Dask cluster.
    controllers : dict
        ``{label: CSV path}``: the user's extra designs.
    """

    mission: Any
    settings: Settings
    out: pathlib.Path
    workers: int = 2
    client: Any = None
    controllers: Mapping[str, pathlib.Path] = dataclasses.field(default_factory=dict)
    _cache: dict = dataclasses.field(default_factory=dict, repr=False)

    def cached(self, key, make):
        """A value computed once per reproduction.

        Parameters
        ----------
        key : hashable
            Its name.
        make : callable
            ``make() -> value``.

        Returns
        -------
        object
        """
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    def mission_digests(self) -> dict[str, str | None]:
        """The mission's input digests (:func:`mission_inputs`), computed once.

        Returns
        -------
        dict
        """
        return self.cached("mission", lambda: mission_inputs(self.mission))

    def wind_digest(self, spec) -> str:
        """The digest of a wind spec's numbers (:func:`vegasim.sim.wind_digest`), computed once.

        Parameters
        ----------
        spec : object
            The wind spec.

        Returns
        -------
        str
        """
        from ..sim import wind_digest

        return self.cached(("wind", str(spec)), lambda: wind_digest(spec))


def mission_inputs(mission) -> dict[str, str | None]:
    """The digests of a mission as the stages read it.

    Parameters
    ----------
    mission : vegasim.mission.Mission
        The mission.

    Returns
    -------
    dict
        ``mission``: SHA-256 over the name and bytes of each of its files
        (:func:`vegasim.sim.mission_files`) but its calibrated legacy weights, with that file's
        entry left out of ``derived.json``; ``legacy_weights``: the digest of the weights and
        their ``derived.json`` entry (None without the file). The wind designs read both, the
        other stages the first only: recalibrated weights re-run only what depends on them.
    """
    from ..design import LEGACY_WEIGHTS_FILE
    from ..mission import RECORD
    from ..sim import file_digest, mission_files

    files, legacy = {}, None
    entry = None
    for f in mission_files(mission):
        if f.name == LEGACY_WEIGHTS_FILE:
            legacy = file_digest(f)
        elif f.name == RECORD:
            try:
                doc = json.loads(f.read_text())
            except (OSError, json.JSONDecodeError):
                files[f.name] = file_digest(f)
                continue
            entry = doc.pop(LEGACY_WEIGHTS_FILE, None) if isinstance(doc, dict) else None
            files[f.name] = content_digest(doc)
        else:
            files[f.name] = file_digest(f)
    return {"mission": content_digest(files),
            "legacy_weights": None if legacy is None else content_digest({"file": legacy, "record": entry})}


# ----------------------------------------------------------------------------------------- helpers

def _schedule(ctx: StageContext, design: Design):
    from ..controller import resolve_controller

    return resolve_controller(ctx.context.mission, design.spec(ctx.out))[0]


def _gains_digest(context: Context, design: Design) -> dict:
    """A user's gain file by its numbers (the designs made by a stage are keyed by that stage's outputs)."""
    if design.stage is not None or design.gains == "baseline":
        return {}
    from ..controller import resolve_controller
    from ..sim import schedule_digest

    return {f"gains:{design.label}": context.cached(("gains", design.gains), lambda: schedule_digest(
        resolve_controller(context.mission, design.gains)[0]))}


def _mission_only(context: Context) -> dict:
    return {"mission": context.mission_digests()["mission"]}


def _tag(t: float) -> str:
    return f"t{t:g}".replace(".", "_")


def _margins_dir(label: str) -> str:
    return "margins" if label == "baseline" else f"margins/{label}"


def _sfx(label: str) -> str:
    return "" if label == "baseline" else f"_{label}"


def _campaign_dir(label: str, profile: str) -> str:
    """A campaign's folder, named by its full wind spec (``<profile>+moderate``), as ``vega
    campaign`` names its default folder."""
    return f"campaigns/{label}/{profile}+{PROFILE_TURBULENCE}"


def mu_point(mission, settings: Settings) -> float:
    """The design point of Fig. 18a and of the worst cases: the one nearest to ``settings.mu_t``.

    Parameters
    ----------
    mission : vegasim.mission.Mission
        The mission.
    settings : Settings
        The settings.

    Returns
    -------
    float
        A design time [s].
    """
    pts = np.asarray(mission.design_points, dtype=float)
    return float(pts[np.argmin(np.abs(pts - settings.mu_t))])


# ----------------------------------------------------------------------------------------- the stages

def _run_mission(ctx: StageContext) -> dict:
    from ..mission import check_derived, derived_tables
    from ..sim import file_digest, mission_files

    m = ctx.context.mission
    check_derived(m.path)  # every derived table still matches its inputs
    n_src = len(m.sources) + sum(len(t.sources) for t in m.tables.values())
    n_est = sum("estimate" in s for s in m.sources.values()) + sum(
        "estimate" in s for t in m.tables.values() for s in t.sources.values())
    from .._io import portable_path

    summary = m.summary().replace(str(m.path), portable_path(m.path))  # no machine's absolute path in a result
    text = (summary + f"\n  sources         {n_src} fields documented, {n_est} marked as estimates\n"
            f"  derived tables  {', '.join(derived_tables(m.path)) or 'none'} (up to date with their inputs)\n")
    write_text(ctx.path("mission/summary.txt"), text)
    files = {f.name: file_digest(f) for f in mission_files(m)}
    write_json(ctx.path("mission/inputs.json"), {"mission": m.name, "files": files,
                                                 "digests": ctx.context.mission_digests()})
    return {"sources": n_src, "estimates": n_est}


def _run_trajectory(ctx: StageContext) -> dict:
    import vegasim

    m = ctx.context.mission
    tr = vegasim.nominal_trajectory(m)
    ev = {k: float(v) for k, v in vegasim.ascent_events(tr).items()}
    write_csv(ctx.path("trajectory/trajectory.csv"), tr, f"nominal ascent of mission {m.name}; SI units (m, m/s, "
              "rad, Pa, kg, N); index t [s]", index=True)
    ctx.bar.update()
    sig = vegasim.rigid_sigma_levels(m)
    write_csv(ctx.path("trajectory/rigid_sigma_levels.csv"), sig.iloc[::10], "Table 1 levels of the rigid flags "
              "read off the +-1 ascent runs: column '<param>:<flag>' = (x(+1) - x(-1))/2, SI units of the "
              "parameter; index t [s]", index=True)
    write_json(ctx.path("trajectory/events.json"), ev)
    return ev


def _run_figures(ctx: StageContext) -> None:
    from .. import plots
    from ..plant import linearise, operating_point

    m = ctx.context.mission
    plots.write_all(m, ctx.path("figures/x").parent)
    rows = []
    for t in m.design_points:  # the open-loop poles Fig. 3b draws, as numbers
        p = np.linalg.eigvals(linearise(m, float(t)).A)
        unstable = p[p.real > 1e-9]
        rows.append({"t": float(t), "a6": float(operating_point(m, float(t)).a6), "unstable": int(unstable.size),
                     "largest_unstable": float(unstable.real.max()) if unstable.size else float("nan")})
    write_csv(ctx.path("figures/rigid_poles.csv"), pd.DataFrame(rows), f"open-loop poles of the launcher of {m.name} "
              "at the design points (rigid and 2 bending modes): a6 [1/s^2], the number of poles with a positive real "
              "part and the largest [1/s]")


def _run_winds(ctx: StageContext) -> None:
    from ..environment.wind import design_profiles_table
    from ..plots import plot_wind_profiles

    table = design_profiles_table()
    write_csv(ctx.path("winds/design_profiles.csv"), table, "properties of the design wind profiles "
              "(vegasim.environment.design_profiles_table); SI units (m, m/s)", index=True, float_format="%.6g")
    ax = plot_wind_profiles()
    save_figure(ax.figure, ctx.path("winds/design_profiles.png"), dpi=120)


def _run_lft(ctx: StageContext) -> dict:
    from ..mission import FLAGS
    from ..plant import lft_exactness, lft_repetitions, uncertain_plant
    from ..plots import fig5_lft_coverage

    m, s = ctx.context.mission, ctx.context.settings
    tag = _tag(s.lft_t)
    df = lft_repetitions(m, s.lft_t)
    write_csv(ctx.path(f"lft/lft_blocks_{tag}.csv"), df, f"repetitions of the LFT of {m.name} at t = {s.lft_t:g} s, "
              "2 modes: reduced (structured Kalman), as walked (the model's graph linearised in LFT arithmetic), "
              "the Jacobian entries walked one by one and reduced, the paper's eq. 20")
    ctx.bar.update()
    P = uncertain_plant(m, s.lft_t)
    M = P.M
    with open(ctx.path(f"lft/lft_M_{tag}.npz"), "wb") as fh:
        np.savez(fh, A=M.A, B=M.B, C=M.C, D=M.D, blocks=np.array([b for b, _ in P.blocks]),
                 repetitions=np.array([r for _, r in P.blocks]), inputs=M.input_labels, outputs=M.output_labels,
                 states=M.state_labels, t=s.lft_t)
    err = lft_exactness(m, s.lft_t, n=5, seed=s.seed)
    ctx.bar.update()
    save_figure(fig5_lft_coverage(m, s.lft_t, n=s.lft_samples, seed=s.seed), ctx.path(f"lft/fig5_lft_coverage_{tag}.png"),
                dpi=120)
    lv = df.iloc[:len(FLAGS)]
    out = {"t": s.lft_t, "repetitions": int(lv["repetitions"].sum()), "walked": int(lv["walked"].sum()),
           "entries_walked": int(lv["jacobian_entries_walked"].sum()),
           "entries_reduced": int(lv["jacobian_entries_reduced"].sum()), "exactness": err, "samples": s.lft_samples}
    write_json(ctx.path("lft/lft_summary.json"), out)
    return out


def _run_baseline(ctx: StageContext) -> None:
    from ..controller import baseline_schedule

    baseline_schedule(ctx.context.mission).to_csv(ctx.path("baseline/gains.csv"))


def _run_tune(design: str):
    def run(ctx: StageContext) -> dict:
        from .. import plots
        from ..design import design_inputs, legacy_weights_path, tune_design

        m, s = ctx.context.mission, ctx.context.settings
        stored = design == "legacy" and not _calibrates(ctx.context)
        inputs = design_inputs(m, design, weights=legacy_weights_path(m) if stored else None)
        if stored:
            ctx.log("the mission's stored calibration (legacy_weights.json), not calibrated again (--calibrate does)")
        robust = None
        if design == "robust":
            robust = robust_settings(s)
            ctx.log(f"robust design: {robust.samples} dispersed models, at most {robust.max_iter} worst-case "
                    f"iterations per point, {robust.n_mc} LFT samples per search")
        # the robust design's requirements are read by the margins and mu stages (check=False here)
        res = tune_design(inputs, starts=s.starts, seed=s.seed, workers=ctx.context.workers, progress=False,
                          log=ctx.log, robust=robust, check=False)
        folder = ctx.path(f"tune/{design}/x").parent
        res.write(folder)
        # siblings: an empty folder, so the design's own Fig. 12 holds the baseline and itself only (the
        # figure of every design is the designs stage's)
        plots.design_figures(res, folder, siblings=ctx.work / ".no-siblings")
        cmp = res.comparison
        errs = cmp[[c for c in cmp if c.startswith("err_")]].abs().max(axis=1)
        return {"failures": list(res.failures), "calibrated": not stored,
                "max_error_pct": {f"{t:g}": float(e) for t, e in zip(cmp["t"], errs)}}
    return run


def robust_settings(settings: Settings):
    """The robust design's method in a reproduction: the defaults of ``vega tune --design robust``
    (:class:`vegasim.design.RobustSettings`), and with ``--quick`` 2 dispersed models, one
    worst-case iteration, 100 LFT samples and 20 mu frequencies per search.

    Parameters
    ----------
    settings : Settings
        The reproduction's settings (its seed and ``quick``).

    Returns
    -------
    vegasim.design.RobustSettings
    """
    from ..design import RobustSettings

    if settings.quick:
        return RobustSettings(samples=2, max_iter=1, n_mc=100, mu_omega=20, starts=min(settings.starts, 2),
                              seed=settings.seed)
    return RobustSettings(seed=settings.seed, starts=min(settings.starts, 2))


def _run_margins(design: Design):
    def run(ctx: StageContext) -> dict:
        from ..analysis import dispersed_margins, margins_table, nominal_requirements
        from ..plots import dispersed_nichols_figure, fig16a_nichols, fig17_margins_vs_time

        m, s = ctx.context.mission, ctx.context.settings
        sched = _schedule(ctx, design)
        d = _margins_dir(design.label)
        req = nominal_requirements(m)
        df = margins_table(m, sched, delay="exact", requirements=req)
        write_csv(ctx.path(f"{d}/margins.csv"), df, f"margins of schedule '{sched.name}' ({design.label}) on {m.name}, "
                  "nominal, Table 2 nominal bounds; gains [dB], delay margins [s], frequencies [rad/s], t [s]")
        save_figure(fig16a_nichols(m, sched, req), ctx.path(f"{d}/nichols.png"), dpi=130)
        from ..analysis import EVERY, failing_times, scheduled_margins

        ev = scheduled_margins(m, sched, EVERY)
        write_csv(ctx.path(f"{d}/margins_every.csv"), ev, f"margins of the scheduled law of '{sched.name}' "
                  f"({design.label}) on {m.name} every {EVERY:g} s (gains and filters interpolated in v_ng, as "
                  "flown; frozen-time loops, exact delay, 2 bending modes); Table 2 nominal bounds; gains [dB], "
                  "delay margins [s], frequencies [rad/s], t [s]")
        between_fail = [t for t, _ in failing_times(ev)]
        ctx.bar.update()
        res = dispersed_margins(m, sched, n=s.dispersed, seed=s.seed, workers=ctx.context.workers, via="lft",
                                progress=False)
        summ = res.summary()
        write_csv(ctx.path(f"{d}/dispersed.csv"), summ, f"dispersed margins of schedule '{sched.name}' "
                  f"({design.label}) on {m.name}: {res.n} samples per point, flags {' '.join(res.flags)} uniform on "
                  f"[-1, 1], seed {res.seed}, loops through the exact LFT; Table 2 dispersed bounds; "
                  "nominal/worst/requirement in the margin's SI unit (dB or s); flag columns: the worst sample")
        write_csv(ctx.path(f"{d}/dispersed_samples.csv"), res.samples, f"every dispersed sample of schedule "
                  f"'{sched.name}' ({design.label}) on {m.name} (seed {res.seed}): flags, margins [dB, s, rad/s], "
                  "stable (Pade delay)")
        ctx.bar.update()
        save_figure(fig17_margins_vs_time(summ, f"'{design.label}' on {m.name}: margins versus time, nominal and "
                                                f"MC-based worst case of {res.n} samples per point (Fig. 17)"),
                    ctx.path(f"{d}/dispersed_margins.png"), dpi=130)
        save_figure(dispersed_nichols_figure(m, sched, res, s.mu_t), ctx.path(f"{d}/nichols_dispersed.png"), dpi=130)
        return {"nominal_pass": bool(df["pass_all"].all()), "dispersed_pass": bool((summ["pass_rate"] == 1.0).all()),
                "scheduled_law_failing_times": between_fail}
    return run


def _run_flights(designs: list[Design]):
    def run(ctx: StageContext) -> None:
        from ..environment.wind import DESIGN_PROFILES
        from ..sim import nominal_flights

        m, s = ctx.context.mission, ctx.context.settings
        ctrls = {d.label: _schedule(ctx, d) for d in designs}
        fs = nominal_flights(m, ctrls, list(DESIGN_PROFILES), turbulence=None, seed=s.seed, progress=False)
        write_csv(ctx.path("flights/flights.csv"), fs.to_pandas(), f"nominal flights on {m.name} (flags nominal, no "
                  f"turbulence, noise seed {s.seed}); SI units (Pa rad, rad, m, m/s)")
        for fig, name in ((fs.plot_qalpha(), "fig10_qalpha_mach.png"), (fs.plot_beta(), "fig11_beta.png"),
                          (fs.plot_drift(), "fig14_drift.png")):
            save_figure(fig, ctx.path(f"flights/{name}"), dpi=120)
    return run


def _mu_at(args):
    """mu of one design point (a worker process: the mission by its folder, the schedule pickled)."""
    folder, sched, label, t, n = args
    import dataclasses as dc

    from ..analysis import robust_stability
    from ..mission import load_mission
    from ..plant import operating_point

    m = load_mission(folder)
    r = robust_stability(m, t, sched.at(operating_point(m, t).v_ng), omega=n, controller=label, workers=1)
    return dc.replace(r, mu=None)  # the arrays and the worst case; not mussv's whole result


def _to_plain(x):
    if isinstance(x, dict):
        return {str(k): _to_plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_to_plain(v) for v in x]
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x)
    return x


def _save_point(path: pathlib.Path, r) -> None:
    """A finished mu point, kept for a resume (JSON: floats round-trip exactly)."""
    doc = {f.name: _to_plain(getattr(r, f.name)) for f in dataclasses.fields(r) if f.name != "mu"}
    write_json(path, doc)


def _load_point(path: pathlib.Path):
    from ..analysis import RobustStabilityResult

    d = json.loads(path.read_text())
    return RobustStabilityResult(d["t"], d["controller"], np.array(d["omega"], float), np.array(d["upper"], float),
                                 np.array(d["lower"], float), d["nominally_stable"], d["peak_omega"], d["peak_lower"],
                                 d["peak_upper"], d["worst_case"], np.array(d["certificate"], dtype=object))


def _run_mu(design: Design):
    def run(ctx: StageContext) -> dict:
        from ..plots import fig18b_mu_upper

        m, s = ctx.context.mission, ctx.context.settings
        sched = _schedule(ctx, design)
        sfx = _sfx(design.label)
        w = ctx.context.workers
        times = [float(t) for t in m.design_points]
        point = {t: ctx.path(f"mu/{design.label}-{_tag(t)}.point.json") for t in times}
        done = {t: _load_point(point[t]) for t in times if point[t].is_file()}  # an interrupted run's points
        if done:
            ctx.log(f"resuming: {len(done)} of {len(times)} points done")
            ctx.bar.update(len(done))
        # the points in parallel, each sweep in one process (the bounds do not depend on how)
        jobs = [(str(m.path), sched, design.label, t, s.mu_frequencies) for t in times if t not in done]
        if w > 1 and len(jobs) > 1:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=min(w, len(jobs))) as ex:
                for r in ex.map(_mu_at, jobs):
                    _save_point(point[r.t], r)
                    done[r.t] = r
                    ctx.bar.update()
        else:
            for j in jobs:
                r = _mu_at(j)
                _save_point(point[r.t], r)
                done[r.t] = r
                ctx.bar.update()
        results = [done[t] for t in times]
        peaks = []
        for r in results:
            k = int(np.argmax(r.upper))
            peaks.append({"t": r.t, "peak_upper": float(r.upper[k]), "omega_upper": float(r.omega[k]),
                          "peak_lower": r.peak_lower, "omega_lower": r.peak_omega, "nominally_stable": r.nominally_stable,
                          "robustly_stable": r.robustly_stable,
                          "fallback_bounds": int(np.sum(np.asarray(r.certificate, dtype=object) != "DG"))
                          if len(r.certificate) == len(r.upper) else 0})
            if r.t == mu_point(m, s):
                write_csv(ctx.path(f"mu/mu{sfx}.csv"), r.to_pandas(), f"mu bounds of '{design.label}' on {m.name} at "
                          f"t = {r.t:g} s; omega [rad/s]; upper certified by its D-G scalings, lower with a "
                          "destabilising perturbation")
                write_json(ctx.path(f"mu/worst_case{sfx}.json"), r.case())
        pts = pd.concat([r.to_pandas().assign(t=r.t) for r in results])
        cols = ["t", "omega", "upper", "lower"] + (["certificate"] if "certificate" in pts else [])
        write_csv(ctx.path(f"mu/mu_points{sfx}.csv"), pts[cols], f"mu bounds of '{design.label}' on {m.name} at the "
                  "design points; t [s], omega [rad/s]")
        write_csv(ctx.path(f"mu/mu_peaks{sfx}.csv"), pd.DataFrame(peaks), f"peak mu bounds of '{design.label}' on "
                  f"{m.name} per design point ({s.mu_frequencies} frequencies, 0.1-300 rad/s, plus the lightly damped "
                  "poles); omega [rad/s]; robustly_stable: every certified upper bound < 1 on the grid")
        save_figure(fig18b_mu_upper(results), ctx.path(f"mu/fig18b_mu_upper{sfx}.png"), dpi=130)
        return {"max_upper": max(p["peak_upper"] for p in peaks)}
    return run


def _mu_results_from_files(out: pathlib.Path, label: str, t: float):
    """The :class:`~vegasim.analysis.RobustStabilityResult` of one point, read back from a mu stage's files."""
    from ..analysis import RobustStabilityResult

    sfx = _sfx(label)
    df = pd.read_csv(out / f"mu/mu{sfx}.csv", comment="#")
    case = json.loads((out / f"mu/worst_case{sfx}.json").read_text())
    peaks = pd.read_csv(out / f"mu/mu_peaks{sfx}.csv", comment="#")
    row = peaks[peaks["t"] == t].iloc[0]
    cert = df["certificate"].to_numpy(dtype=object) if "certificate" in df else np.zeros(0, dtype=object)
    return RobustStabilityResult(t, label, df["omega"].to_numpy(float), df["upper"].to_numpy(float),
                                 df["lower"].to_numpy(float), bool(row["nominally_stable"]), float(row["omega_lower"]),
                                 float(row["peak_lower"]), float(case.get("mu_upper") or np.nan),
                                 {"delta": case.get("delta", {})}, cert)


def _run_mu_compare(labels: list[str]):
    def run(ctx: StageContext) -> None:
        from ..plots import fig18a_mu_bounds

        t = mu_point(ctx.context.mission, ctx.context.settings)
        results = [_mu_results_from_files(ctx.out, lab, t) for lab in labels]
        save_figure(fig18a_mu_bounds(results), ctx.path(f"mu/fig18a_mu_{_tag(t)}.png"), dpi=130)
    return run


def _run_worst_case(design: Design):
    def run(ctx: StageContext) -> dict:
        from ..plots import plot_flight
        from ..sim import simulate

        m, s = ctx.context.mission, ctx.context.settings
        case = json.loads(ctx.upstream(f"mu/worst_case{_sfx(design.label)}.json").read_text())
        delta = case.get("delta") or {}
        wind = f"{DESIGN_WIND}+{PROFILE_TURBULENCE}"
        r = simulate(m, controller=_schedule(ctx, design), wind=wind, delta=delta, seed=s.seed)
        d = f"simulate/{design.label}_mu-worst-case"
        write_csv(ctx.path(f"{d}/history.csv"), r.history, f"closed-loop flight ({r.status}) of '{design.label}' with "
                  f"the mu worst case at {case.get('t')} s, mission {m.name}, inputs {dict(r.inputs(), controller=design.label)}; "
                  "SI units (m, m/s, rad, rad/s, Pa, Pa rad); one row per control instant")
        f1, f2 = plot_flight(r, m)
        save_figure(f1, ctx.path(f"{d}/qalpha_mach.png"), dpi=120)
        save_figure(f2, ctx.path(f"{d}/beta_t.png"), dpi=120)
        metrics = {k: (float(v) if isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)
                       else bool(v) if isinstance(v, (bool, np.bool_)) else str(v)) for k, v in r.metrics.items()}
        out = {"status": r.status, "wind": wind, "delta": delta, "metrics": metrics}
        write_json(ctx.path(f"{d}/flight.json"), out)
        return {"status": r.status}
    return run


def _watch_records(ctx: StageContext, folder: pathlib.Path, total: int):
    """Move the stage's bar with the campaign's recorded runs (a thread counting ``runs.jsonl`` lines)."""
    stop = threading.Event()

    def poll():
        f = folder / "runs.jsonl"
        while not stop.wait(0.5):
            try:
                n = sum(1 for _ in open(f, "rb")) if f.is_file() else 0
            except OSError:
                continue
            if n > ctx.bar.n:
                ctx.bar.update(min(n, total) - ctx.bar.n)

    th = threading.Thread(target=poll, daemon=True)
    th.start()
    return stop, th


def _run_campaign(design: Design, profile: str):
    def run(ctx: StageContext) -> dict:
        from ..sim import run_campaign

        m, s = ctx.context.mission, ctx.context.settings
        folder = ctx.path(f"{_campaign_dir(design.label, profile)}/x").parent
        if ctx.resumed and (folder / "runs.jsonl").is_file():
            n = sum(1 for _ in open(folder / "runs.jsonl", "rb"))
            ctx.log(f"resuming: {n} of {s.runs} runs recorded")
        wind = f"{profile}+{PROFILE_TURBULENCE}"
        stop, th = _watch_records(ctx, folder, s.runs)
        try:
            c = run_campaign(m, folder, n=s.runs, controller=design.spec(ctx.out), wind=wind, seed=s.seed,
                             workers=ctx.context.workers, progress=False, client=ctx.context.client)
        finally:
            stop.set()
            th.join()
        summ = c.summary()
        meta = {k: c.meta[k] for k in ("mission", "controller", "wind", "n", "seed", "distribution")}
        write_csv(folder / "summary.csv", summ, f"campaign {meta}; SI units (Pa rad, rad, m, m/s); runs ending 'ok' only",
                  index=True)
        a = summ.attrs
        return {"runs": a["runs"], "ok": a["ok"], "pass_rates": a.get("pass_rates", {})}
    return run


def _run_compare(designs: list[Design], profiles: list[str]):
    def run(ctx: StageContext) -> dict:
        from ..plots import fig20_campaign_means
        from ..sim import INDICATORS, campaign_differences, compare, load_meta, load_runs, summarise

        frames, metas, rows = {}, {}, []
        pooled: dict[str, list] = {}
        for p in profiles:
            for d in designs:
                f = ctx.upstream(_campaign_dir(d.label, p))
                df = load_runs(f)
                frames[f"{d.label}/{p}"] = df
                metas[f"{d.label}/{p}"] = load_meta(f)
                pooled.setdefault(d.label, []).append(df)
                summ = summarise(df)
                a = summ.attrs
                rows.append({"design": d.label, "profile": p, "runs": a["runs"], "ok": a["ok"],
                             **{f"pass_{k}": v for k, v in a.get("pass_rates", {}).items()},
                             "qalpha_margin_min": a["qalpha_margin_min"],
                             **{f"{k}_mean": summ.loc[k, "mean"] for k in INDICATORS},
                             **{f"{k}_max": summ.loc[k, "max"] for k in INDICATORS}})
        ref = designs[0].label
        lines = []
        for p in profiles:
            names = [f"{d.label}/{p}" for d in designs]
            table = compare({n: frames[n] for n in names}, reference=names[0])
            notes = campaign_differences({n: metas[n] for n in names}, {n: frames[n] for n in names}, names[0])
            lines += [f"note: {n}" for n in notes]
            lines.append(f"profile {p}: indicator means normalised by '{names[0]}' (below 1: better)")
            lines.append(table.to_string(float_format=lambda x: f"{x:.3f}", na_rep="n/a"))
            lines.append("")
        write_text(ctx.path("campaigns/comparison.txt"), "\n".join(lines))
        comp = pd.DataFrame(rows)
        write_csv(ctx.path("campaigns/compliance.csv"), comp, "campaigns per design and profile: runs, runs ended ok, "
                  "Table 2 pass rates of the ok runs (fractions), smallest Qalpha margin to the envelope, indicator "
                  "means and worst runs; SI units (Pa rad, rad, m, m/s)", float_format="%.6g")
        all_runs = {lab: pd.concat(fs, ignore_index=True) for lab, fs in pooled.items()}
        table = compare(all_runs, reference=ref)
        write_csv(ctx.path("campaigns/fig20_means.csv"), table, f"Fig. 20: indicator means over every run of every "
                  f"profile ({len(profiles)} profiles), normalised by '{ref}' (below 1: better); dimensionless",
                  index=True, float_format="%.6g")
        save_figure(fig20_campaign_means(table, reference=ref), ctx.path("campaigns/fig20_means.png"), dpi=130)
        return {}
    return run


#: the Mach numbers of the paper's highest Q alpha peaks in Fig. 19 (Sec. 4.2.4), and the half width
#: of the window around each where the peak of every run is read
FIG19_MACH = (1.5, 2.5, 2.9)
FIG19_HALF_WIDTH = 0.15


def _run_fig19(designs: list[Design], profiles: list[str]):
    def run(ctx: StageContext) -> dict:
        from ..plots import fig19_campaigns
        from ..sim import campaign_histories, simulate

        m = ctx.context.mission
        hist, nom, peaks = {}, {}, {}
        for d in designs:
            spec = d.spec(ctx.out)
            hist[d.label] = [campaign_histories(m, ctx.upstream(_campaign_dir(d.label, p)), controller=spec,
                                                workers=ctx.context.workers, progress=False) for p in profiles]
            nom[d.label] = [(p, simulate(m, spec, wind=p, seed=0)) for p in profiles]
            mach = np.concatenate([h.mach.ravel() for h in hist[d.label]])
            qa = np.concatenate([np.abs(h.Qalpha).ravel() for h in hist[d.label]])
            ok = np.isfinite(mach) & np.isfinite(qa)
            peaks[d.label] = {f"{M:g}": float(np.max(qa[ok & (np.abs(mach - M) <= FIG19_HALF_WIDTH)], initial=0.0))
                              for M in FIG19_MACH}
            ctx.bar.update()
        mach = np.linspace(0.0, float(np.nanmax([np.nanmax(h.mach) for v in hist.values() for h in v])), 400)
        runs = sum(len(h.index) for h in hist[designs[0].label])
        fig = fig19_campaigns(hist, nom, envelope=(mach, m.qalpha_max(mach)),
                              title=f"{runs} dispersed runs ({len(profiles)} profiles) per controller, the same flags "
                                    "(Fig. 19; dark: the nominal flight under each profile, no turbulence)")
        save_figure(fig, ctx.path("campaigns/fig19_campaigns.png"), dpi=110)
        return {"peaks_pa_rad": peaks, "half_width": FIG19_HALF_WIDTH}
    return run


def _run_designs_figure(designs: list[Design]):
    def run(ctx: StageContext) -> None:
        from ..plots import fig12_gains

        scheds = {}
        for d in designs:
            if d.gains == "baseline":
                scheds["baseline"] = pd.read_csv(ctx.upstream("baseline/gains.csv"), comment="#")
            else:
                path = ctx.upstream(d.gains) if d.stage else pathlib.Path(d.gains)
                scheds[d.label] = pd.read_csv(path, comment="#")
        fig12_gains(scheds, ctx.path("tune/fig12_gains.png"))
    return run


# ----------------------------------------------------------------------------------------- the list

def _calibrates(context: Context) -> bool:
    """Whether the legacy stage calibrates (the full run, or a mission without stored weights)."""
    return context.settings.calibrate or context.mission_digests()["legacy_weights"] is None


def _needs_weights(context: Context) -> str | None:
    if context.mission_digests()["legacy_weights"] is None:
        return (f"mission {context.mission.name} has no calibrated legacy weights (legacy_weights.json; "
                "vega tune --design legacy --save-weights writes them)")
    return None


def build_stages(context: Context) -> list[Stage]:
    """The stages of a reproduction, in dependency order.

    Parameters
    ----------
    context : Context
        The mission, the settings and the user's extra designs.

    Returns
    -------
    list of Stage
        Mission checks, ascent, Fig. 2-3, winds, LFT, baseline, designs, margins, flights, mu, worst
        cases, campaigns, their comparison and the designs' Fig. 12 (the report is written after
        them, :func:`vegasim.reproduce.reproduce`).
    """
    from ..environment.wind import DESIGN_PROFILES

    s = context.settings
    profiles = list(DESIGN_PROFILES)
    mo = _mission_only

    def opts(*names):
        return lambda c: {**mo(c), **{f"setting:{n}": getattr(s, n) for n in names}}

    stages = [
        Stage("mission", "validate the mission: fields, ranges, derived tables up to date", run=_run_mission,
              inputs=lambda c: dict(c.mission_digests()), outputs=("mission/summary.txt", "mission/inputs.json"),
              paper="Sec. 2.1"),
        Stage("trajectory", "nominal ascent, Mach 1, max Q, burnout, Table 1 levels of the rigid flags",
              run=_run_trajectory, after=("mission",), inputs=mo, steps=2,
              outputs=("trajectory/trajectory.csv", "trajectory/rigid_sigma_levels.csv", "trajectory/events.json"),
              paper="Fig. 2, Table 1"),
        Stage("figures", "mission parameters and launcher model", run=_run_figures, after=("mission",), inputs=mo,
              outputs=("figures/fig2_mission.png", "figures/fig3_launcher.png", "figures/rigid_poles.csv"),
              paper="Fig. 2, Fig. 3"),
        Stage("winds", "design wind profiles and their envelopes", run=_run_winds, after=("mission",),
              inputs=lambda c: {f"wind:{p}": c.wind_digest(p) for p in profiles},
              outputs=("winds/design_profiles.csv", "winds/design_profiles.png"), paper="Fig. 11, eq. 35"),
        Stage("lft", "exact LFT of the launcher: repetitions, exactness, coverage", run=_run_lft, after=("mission",),
              inputs=opts("lft_t", "lft_samples", "seed"), steps=3,
              outputs=(f"lft/lft_blocks_{_tag(s.lft_t)}.csv", f"lft/fig5_lft_coverage_{_tag(s.lft_t)}.png",
                       "lft/lft_summary.json"), paper="Sec. 2.3, eq. 19-21, Fig. 4-5"),
        Stage("baseline", "the classical baseline schedule from the mission's rule", run=_run_baseline,
              after=("mission",), inputs=mo, outputs=("baseline/gains.csv",), paper="Sec. 2.4, Fig. 6"),
    ]
    designs = [Design("baseline", None, "baseline", "VV05 baseline (Sec. 2.4)")]
    tune = [("legacy", "legacy recovery: calibrated weights, structured H-infinity at the 9 points",
             "Sec. 3.3, Fig. 9", "legacy recovery (Sec. 3)"),
            ("wind-moderate", "wind design, moderate Dryden level, Table 2 margins as hard goals",
             "Sec. 4.1.3, Fig. 12-13", "moderate-wind design (Sec. 4.1)"),
            ("wind-severe", "wind design, severe Dryden level, Table 2 margins as hard goals",
             "Sec. 4.1.3, Fig. 12-13", "severe-wind design (Sec. 4.1)"),
            ("robust", "robust design: multi-model structured H-infinity with a worst-case loop, load channel "
             "at 30-60 s, t = 5 s kept at the baseline, other points kept where the baseline meets every "
             "requirement", "Sec. 4.2.1-4.2.2, Fig. 15-16", "robust design (Sec. 4.2)")]
    for name, title, paper, what in tune:
        wind = name != "legacy"
        outs = (f"tune/{name}/gains.csv", f"tune/{name}/weights.json", f"tune/{name}/comparison.csv",
                f"tune/{name}/margins.csv") + (
                    (f"tune/{name}/robust.json", f"tune/{name}/worst_cases.csv") if name == "robust" else
                    (f"tune/{name}/fig13_kzd.png", f"tune/{name}/fig13_margins.csv") if wind else
                    (f"tune/{name}/fig9_bode.png",))
        stages.append(Stage(f"tune-{name}", title, run=_run_tune(name), after=("mission",),
                            inputs=(lambda c, name=name: {**mo(c), "legacy_weights": c.mission_digests()["legacy_weights"],
                                                          "setting:starts": s.starts, "setting:seed": s.seed,
                                                          **({"setting:robust": dataclasses.asdict(robust_settings(s))}
                                                             if name == "robust" else {})})
                            if wind or not _calibrates(context) else opts("starts", "seed"),
                            applies=_needs_weights if wind else None, outputs=outs, paper=paper))
        if not wind or _needs_weights(context) is None:
            designs.append(Design(name, f"tune-{name}", f"tune/{name}/gains.csv", what))
    for label, path in context.controllers.items():
        designs.append(Design(label, None, str(pathlib.Path(path).resolve()), "a user's controller (--controller)"))

    def design_needs(d: Design) -> tuple[str, ...]:
        return ("baseline",) + ((d.stage,) if d.stage else ())

    def design_inputs(d: Design, *names):
        return lambda c: {**mo(c), **_gains_digest(c, d), **{f"setting:{n}": getattr(s, n) for n in names}}

    for d in designs:
        md = _margins_dir(d.label)
        stages.append(Stage(f"margins-{d.label}", f"Table 2 margins of '{d.label}': nominal, dispersed "
                            f"({s.dispersed} LFT samples per point)", run=_run_margins(d), needs=design_needs(d),
                            inputs=design_inputs(d, "dispersed", "seed", "mu_t"), steps=2,
                            outputs=(f"{md}/margins.csv", f"{md}/margins_every.csv", f"{md}/nichols.png",
                                     f"{md}/dispersed.csv",
                                     f"{md}/dispersed_margins.png", f"{md}/nichols_dispersed.png"),
                            paper="Table 2, Fig. 16-17"))
    stages.append(Stage("flights", "nominal flights of every design under the design profiles",
                        run=_run_flights(designs), needs=tuple(dict.fromkeys(n for d in designs for n in design_needs(d))),
                        inputs=lambda c: {**mo(c), **{k: v for d in designs for k, v in _gains_digest(c, d).items()},
                                          **{f"wind:{p}": c.wind_digest(p) for p in profiles}, "setting:seed": s.seed},
                        outputs=("flights/flights.csv", "flights/fig10_qalpha_mach.png", "flights/fig14_drift.png"),
                        paper="Fig. 10, Fig. 14"))
    mu_designs = [d for d in designs if d.label in ("baseline", "wind-severe", "robust") or d.stage is None]
    for d in mu_designs:
        sfx = _sfx(d.label)
        stages.append(Stage(f"mu-{d.label}", f"mu of '{d.label}' at the design points ({s.mu_frequencies} frequencies)",
                            run=_run_mu(d), needs=design_needs(d), inputs=design_inputs(d, "mu_frequencies", "mu_t"),
                            steps=len(context.mission.design_points), private=("*.point.json",),
                            outputs=(f"mu/mu{sfx}.csv", f"mu/mu_points{sfx}.csv", f"mu/mu_peaks{sfx}.csv",
                                     f"mu/worst_case{sfx}.json", f"mu/fig18b_mu_upper{sfx}.png"),
                            paper="Sec. 4.2.3, Fig. 18b"))
        stages.append(Stage(f"worst-case-{d.label}", f"the mu worst case of '{d.label}' flown nonlinearly "
                            f"({DESIGN_WIND}+{PROFILE_TURBULENCE})", run=_run_worst_case(d),
                            needs=design_needs(d) + (f"mu-{d.label}",),
                            inputs=lambda c, d=d: {**design_inputs(d, "seed")(c),
                                                   "wind": c.wind_digest(f"{DESIGN_WIND}+{PROFILE_TURBULENCE}")},
                            outputs=(f"simulate/{d.label}_mu-worst-case/history.csv",
                                     f"simulate/{d.label}_mu-worst-case/flight.json",
                                     f"simulate/{d.label}_mu-worst-case/qalpha_mach.png"), paper="Sec. 4.2.3"))
    stages.append(Stage("mu-compare", f"mu bounds at {s.mu_t:g} s of {', '.join(d.label for d in mu_designs)}",
                        run=_run_mu_compare([d.label for d in mu_designs]),
                        needs=tuple(f"mu-{d.label}" for d in mu_designs), inputs=opts("mu_t"),
                        outputs=(f"mu/fig18a_mu_{_tag(mu_point(context.mission, s))}.png",), paper="Fig. 18a"))
    for d in designs:
        for p in profiles:
            cd = _campaign_dir(d.label, p)
            stages.append(Stage(f"campaign-{d.label}-{p}", f"{s.runs} dispersed flights of '{d.label}' under "
                                f"{p}+{PROFILE_TURBULENCE}", run=_run_campaign(d, p), needs=design_needs(d),
                                inputs=lambda c, d=d, p=p: {**design_inputs(d, "runs", "seed")(c),
                                                            "wind": c.wind_digest(f"{p}+{PROFILE_TURBULENCE}")},
                                steps=s.runs, outputs=(f"{cd}/runs.parquet", f"{cd}/campaign.json", f"{cd}/summary.csv"),
                                private=("runs.jsonl",),
                                paper="Sec. 4.2.4"))
    stages.append(Stage("campaigns-compare", "campaign comparison: Table 2 compliance, means normalised by the baseline",
                        run=_run_compare(designs, profiles),
                        needs=tuple(f"campaign-{d.label}-{p}" for d in designs for p in profiles), inputs=lambda c: {},
                        outputs=("campaigns/comparison.txt", "campaigns/compliance.csv", "campaigns/fig20_means.csv",
                                 "campaigns/fig20_means.png"), paper="Fig. 20"))
    fig19 = [d for d in designs if d.label == "baseline"] + (
        [d for d in designs if d.label == "robust"] or [d for d in designs if d.label == "wind-severe"])
    if len(fig19) == 2:
        stages.append(Stage("fig19", f"every campaign run of '{fig19[0].label}' and '{fig19[1].label}' flown again with "
                            "its history: Q alpha versus Mach, TVC deflection versus time",
                            run=_run_fig19(fig19, profiles), steps=2,
                            needs=tuple(f"campaign-{d.label}-{p}" for d in fig19 for p in profiles),
                            inputs=lambda c: {k: v for d in fig19 for k, v in _gains_digest(c, d).items()},
                            outputs=("campaigns/fig19_campaigns.png",), paper="Fig. 19"))
    stages.append(Stage("designs-figure", "the gains of every design", run=_run_designs_figure(designs),
                        needs=tuple(dict.fromkeys(n for d in designs for n in design_needs(d))),
                        inputs=lambda c: {k: v for d in designs for k, v in _gains_digest(c, d).items()},
                        outputs=("tune/fig12_gains.png",), paper="Fig. 12"))
    # every stage waits for the mission check, whose outputs none of them reads
    return [dataclasses.replace(st, after=st.after or (("mission",) if st.name != "mission" else ())) for st in stages]


def design_list(stages) -> list[str]:
    """The design labels of a stage list (from its ``margins-<label>`` stages).

    Parameters
    ----------
    stages : sequence of Stage
        :func:`build_stages`.

    Returns
    -------
    list of str
    """
    return [st.name[len("margins-"):] for st in stages if st.name.startswith("margins-")]

