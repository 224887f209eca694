"""The paper's nonlinear validation (Sec. 4.2.4): controllers compared over the same dispersed
campaigns under the design wind profiles.

For each controller and each profile a campaign of ``n`` dispersed runs (:func:`run_campaign`:
every flag uniform on [-1, 1], one turbulence and noise seed per run), with the same seed for
every controller and profile, so that run ``i`` of every campaign has the same flags and seeds
("the same parameters' scattering but a different wind profile"). The folder layout is
``<out>/<controller>/<profile>/`` (``runs.parquet``, ``campaign.json``, ...).

:func:`fig20_table` gives the paper's Fig. 20 reading (the mean of each indicator/norm pair over
all runs of all profiles, normalised by the reference controller's), :func:`compliance_table` the
Table 2 flight bounds per controller and profile, :func:`paper_comparison` the side-by-side with
the paper's numbers (:data:`PAPER_FIG20`). :func:`campaign_histories` flies a campaign's runs
again with their histories kept (decimated) for Fig. 19, checking every re-flown run against its
record.
"""
from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from ..mission import Mission
from ._campaign import INDICATORS, dispersed_cases, load_meta, run_campaign, summarise

__all__ = ["flight_set_objective", "worst_case_flights", "PAPER_FIG20", "COMPLIANCE", "validation_profiles", "run_validation", "load_validation", "fig20_table",
           "compliance_table", "paper_comparison", "CampaignHistories", "campaign_histories"]

#: the paper's Fig. 20 figures for its robust design (Sec. 4.2.4), as relative changes of the mean
#: against the baseline: "reduces the Qalpha peaks by 10 %, the energy of the attitude error also by
#: 10 % ..., the drift-rate performance is significantly improved by 20 % in both infinity- and
#: 2-norms ... the average TVC deflection peaks are reduced by 5 %"
PAPER_FIG20 = {"Qalpha_inf": -0.10, "psi_e_rms": -0.10, "z_dot_inf": -0.20, "z_dot_rms": -0.20, "beta_inf": -0.05}

#: the Table 2 flight bounds of a campaign: (column of runs.parquet, label)
COMPLIANCE = (("qalpha_ok", "Qalpha envelope"), ("z_ok", "drift"), ("z_dot_ok", "drift rate"),
              ("beta_ok", "deflection"))


def validation_profiles() -> tuple[str, ...]:
    """The four named design wind profiles.

    Returns
    -------
    tuple of str
        :data:`vegasim.environment.wind.DESIGN_PROFILES`.
    """
    from ..environment.wind import DESIGN_PROFILES

    return tuple(DESIGN_PROFILES)


def run_validation(mission: Mission, controllers: Mapping[str, object], out, profiles: Sequence[str] | None = None,
                   n: int = 500, seed: int = 0, turbulence: str = "moderate", workers: int = 2,
                   progress: bool = True) -> dict:
    """Run (or resume) the campaigns of every controller under every profile.

    Parameters
    ----------
    mission : Mission
        The mission.
    controllers : mapping
        ``label -> controller`` (``"baseline"``, a gain-schedule CSV or a
        :class:`vegasim.controller.GainSchedule`); the label names the folder.
    out : path-like
        The root folder: ``<out>/<label>/<profile>/``.
    profiles : sequence of str, optional
        Wind profiles (default :func:`validation_profiles`), each flown with ``+turbulence``.
    n, seed, workers, progress
        As :func:`run_campaign`; the same ``seed`` for every campaign.
    turbulence : str or None
        Dryden level added to every profile (``"moderate"``; None: the profile alone).

    Returns
    -------
    dict
        ``(label, profile) -> Campaign``.
    """
    profiles = validation_profiles() if profiles is None else tuple(profiles)
    out = pathlib.Path(out)
    res = {}
    for label, ctrl in controllers.items():
        for prof in profiles:
            wind = f"{prof}+{turbulence}" if turbulence else prof
            res[(label, prof)] = run_campaign(mission, out / label / prof, n=n, controller=ctrl, wind=wind, seed=seed,
                                              workers=workers, progress=progress)
    return res


def load_validation(out, labels: Sequence[str], profiles: Sequence[str] | None = None) -> dict:
    """The finished campaigns of :func:`run_validation`.

    Parameters
    ----------
    out : path-like
        The root folder.
    labels : sequence of str
        Controller labels.
    profiles : sequence of str, optional
        Wind profiles (default :func:`validation_profiles`).

    Returns
    -------
    dict
        ``(label, profile) -> runs DataFrame`` (:func:`vegasim.sim.load_runs`).

    Raises
    ------
    ValueError
        One line naming a missing or empty campaign folder.
    """
    from ._batch import load_runs

    profiles = validation_profiles() if profiles is None else tuple(profiles)
    frames = {}
    for lab in labels:
        for prof in profiles:
            p = pathlib.Path(out) / lab / prof
            if not p.is_dir():
                raise ValueError(f"{p}: no campaign folder (run vega validate first)")
            df = load_runs(p)
            if df.empty:
                raise ValueError(f"{p}: no campaign records (runs.jsonl or runs.parquet)")
            frames[(lab, prof)] = df
    return frames


def _pooled(frames: Mapping, label: str) -> pd.DataFrame:
    return pd.concat([df for (lab, _), df in frames.items() if lab == label], ignore_index=True)


def fig20_table(frames: Mapping, reference: str) -> pd.DataFrame:
    """Fig. 20: the indicator means of each controller over all its runs, normalised by the reference.

    Parameters
    ----------
    frames : mapping
        ``(label, profile) -> runs DataFrame`` (:func:`load_validation`).
    reference : str
        The reference controller's label.

    Returns
    -------
    pandas.DataFrame
        Index :data:`INDICATORS`, one column per controller: the mean over every run ending ``ok``
        of all profiles, divided by the reference's (below 1: better).

    Raises
    ------
    ValueError
        An unknown reference.
    """
    labels = list(dict.fromkeys(lab for lab, _ in frames))
    if reference not in labels:
        raise ValueError(f"reference controller '{reference}' not among {labels}")
    means = {lab: summarise(_pooled(frames, lab))["mean"] for lab in labels}
    return pd.DataFrame({lab: means[lab] / means[reference] for lab in labels}).loc[list(INDICATORS)]


def compliance_table(frames: Mapping) -> pd.DataFrame:
    """The Table 2 flight bounds per controller and profile.

    Parameters
    ----------
    frames : mapping
        ``(label, profile) -> runs DataFrame`` (:func:`load_validation`).

    Returns
    -------
    pandas.DataFrame
        ``controller, profile, runs, ok``, the pass fraction of each bound of :data:`COMPLIANCE`
        (of all runs: a run that did not end ``ok`` fails them) and ``min Qalpha margin`` [-].
    """
    rows = []
    for (lab, prof), df in frames.items():
        ok = df["status"] == "ok"
        row = {"controller": lab, "profile": prof, "runs": int(len(df)), "ok": int(ok.sum())}
        for col, name in COMPLIANCE:
            row[name] = float((df[col].astype(bool) & ok).mean()) if col in df else math.nan
        row["min Qalpha margin"] = float(pd.to_numeric(df.loc[ok, "qalpha_margin"], errors="coerce").min())
        rows.append(row)
    return pd.DataFrame(rows)


def paper_comparison(fig20: pd.DataFrame, label: str) -> pd.DataFrame:
    """The side-by-side of the paper's Fig. 20 figures and ours.

    Parameters
    ----------
    fig20 : pandas.DataFrame
        :func:`fig20_table`.
    label : str
        The controller compared.

    Returns
    -------
    pandas.DataFrame
        ``indicator, paper [%], ours [%]``: relative changes of the mean against the reference
        (:data:`PAPER_FIG20`; NaN where the paper gives none).
    """
    rows = []
    for k in INDICATORS:
        rows.append({"indicator": k, "paper [%]": 100 * PAPER_FIG20[k] if k in PAPER_FIG20 else math.nan,
                     "ours [%]": 100 * (float(fig20.loc[k, label]) - 1.0)})
    return pd.DataFrame(rows)


@dataclass(frozen=True)
class CampaignHistories:
    """Decimated histories of a campaign's runs (:func:`campaign_histories`).

    Attributes
    ----------
    t : numpy.ndarray
        ``(runs, samples)`` times [s] (NaN after a run's end).
    mach : numpy.ndarray
        Mach [-].
    Qalpha : numpy.ndarray
        Aerodynamic load [Pa rad].
    beta : numpy.ndarray
        TVC deflection [rad].
    index : numpy.ndarray
        Run indices.
    """

    t: np.ndarray
    mach: np.ndarray
    Qalpha: np.ndarray
    beta: np.ndarray
    index: np.ndarray


def _fly_histories(args):
    mission_path, controller, items, every = args
    from ..mission import load_mission
    from ._flight import simulate_many

    m = load_mission(mission_path)
    out = []
    runs = simulate_many(m, controller, [case for _, case in items], _history=True)  # lockstep on the lanes
    for (i, _case), r in zip(items, runs):
        if isinstance(r, BaseException):
            raise r
        h = r.history
        out.append((i, r.metrics["Qalpha_inf"], h["t"].to_numpy()[::every], h["mach"].to_numpy()[::every],
                    h["Qalpha"].to_numpy()[::every], h["beta"].to_numpy()[::every]))
    return out


def campaign_histories(mission: Mission, folder, controller=None, every: int = 5, runs: Sequence[int] | None = None,
                       workers: int = 2, check: bool = True, progress: bool = True) -> CampaignHistories:
    """Fly a finished campaign's runs again with their histories, decimated (Fig. 19).

    The cases are those of its ``campaign.json`` (:func:`dispersed_cases` with its run count,
    seed, distribution, flags and wind).

    Parameters
    ----------
    mission : Mission
        The mission.
    folder : path-like
        The campaign folder.
    controller : optional
        The controller (default the campaign's: ``baseline`` or the CSV it names).
    every : int
        Keep every ``every``-th control instant.
    runs : sequence of int, optional
        The runs (default all).
    workers : int
        Processes.
    check : bool
        Every re-flown run's Qalpha peak must equal its record (the flights are deterministic).
    progress : bool
        A tqdm bar.

    Returns
    -------
    CampaignHistories

    Raises
    ------
    ValueError
        No ``campaign.json``, or (``check``) a run that does not fly to its record.
    """
    from concurrent.futures import ProcessPoolExecutor

    from tqdm.auto import tqdm

    from ._batch import load_runs

    folder = pathlib.Path(folder)
    meta = load_meta(folder)
    if meta is None:
        raise ValueError(f"{folder}: no campaign.json")
    cases = dispersed_cases(int(meta["n"]), seed=int(meta["seed"]), wind=meta.get("wind"),
                            flags=tuple(meta["flags"]), distribution=meta.get("distribution", "uniform"))
    ctrl = controller if controller is not None else meta.get("controller", "baseline")
    idx = list(range(len(cases))) if runs is None else [int(i) for i in runs]
    recs = load_runs(folder)
    size = max(1, math.ceil(len(idx) / (8 * max(1, workers))))
    jobs = [(str(mission.path), ctrl, [(i, cases[i]) for i in idx[j:j + size]], int(every))
            for j in range(0, len(idx), size)]
    got = []
    bar = tqdm(total=len(idx), desc=f"histories {folder.parent.name}/{folder.name}", unit="run", disable=not progress)
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            for part in ex.map(_fly_histories, jobs):
                got += part
                bar.update(len(part))
    else:
        for j in jobs:
            part = _fly_histories(j)
            got += part
            bar.update(len(part))
    bar.close()
    got.sort(key=lambda x: x[0])
    if check:
        for i, qa, *_ in got:
            if i in recs.index and not math.isclose(qa, float(recs.loc[i, "Qalpha_inf"]), rel_tol=1e-12):
                raise ValueError(f"{folder}: run {i} flies to Qalpha peak {qa!r}, its record says "
                                 f"{float(recs.loc[i, 'Qalpha_inf'])!r}: the campaign was made with other inputs")
    L = max(len(g[2]) for g in got)

    def stack(k):
        a = np.full((len(got), L), np.nan)
        for r, g in enumerate(got):
            a[r, :len(g[k])] = g[k]
        return a

    return CampaignHistories(stack(2), stack(3), stack(4), stack(5), np.array([g[0] for g in got]))


#: the indicators ranked by :func:`worst_case_flights`
WORST_CASE_INDICATORS = ("Qalpha_inf", "beta_inf", "psi_e_inf", "z_inf", "z_dot_inf")


def worst_case_flights(mission: Mission, controllers: Mapping[str, object], cases: Mapping[str, Mapping],
                       frames: Mapping | None = None, profiles: Sequence[str] | None = None,
                       turbulence: str | None = "moderate", seed: int = 0) -> pd.DataFrame:
    """Fly linear worst cases nonlinearly and rank them within the campaigns (paper Sec. 4.2.3).

    Parameters
    ----------
    mission : Mission
        The mission.
    controllers : mapping
        ``label -> controller`` (as :func:`run_validation`).
    cases : mapping
        ``label -> {design time: case}``, a case a flag dict or ``{"delta": {...}}`` (the
        ``mu_worst_cases.json`` of ``vega tune --design robust``); labels without a controller
        are skipped.
    frames : mapping, optional
        ``(label, profile) -> runs DataFrame`` (:func:`load_validation`): each flight's indicators
        are ranked within the same controller's campaign under the same profile.
    profiles : sequence of str, optional
        Wind profiles (default :func:`validation_profiles`), each with ``+turbulence``.
    turbulence : str or None
        Dryden level added to the profiles.
    seed : int
        Turbulence and noise seed of every flight.

    Returns
    -------
    pandas.DataFrame
        One row per controller, case and profile: ``controller, t, profile, status``, the
        indicators of :data:`WORST_CASE_INDICATORS`, and with ``frames`` for each its percentile
        ``<indicator>_pct`` among the campaign's runs ending ``ok`` (100: above every run) and the
        Table 2 checks.
    """
    from ._flight import simulate

    profiles = validation_profiles() if profiles is None else tuple(profiles)
    rows = []
    for lab, per_t in cases.items():
        if lab not in controllers:
            continue
        for t, case in sorted(per_t.items(), key=lambda kv: float(kv[0])):
            delta = case.get("delta", case) if isinstance(case, Mapping) else case
            for prof in profiles:
                wind = f"{prof}+{turbulence}" if turbulence else prof
                r = simulate(mission, controllers[lab], wind=wind, delta=delta, seed=seed, _history=False)
                row = {"controller": lab, "t": float(t), "profile": prof, "status": r.status}
                row.update({k: r.metrics[k] for k in WORST_CASE_INDICATORS})
                row.update({k: r.metrics[k] for k in ("z_ok", "z_dot_ok", "beta_ok", "qalpha_ok")})
                if frames is not None and (lab, prof) in frames:
                    df = frames[(lab, prof)]
                    ok = df[df["status"] == "ok"]
                    for k in WORST_CASE_INDICATORS:
                        v = pd.to_numeric(ok[k], errors="coerce").to_numpy(float)
                        row[f"{k}_pct"] = float(100.0 * np.mean(v < r.metrics[k])) if v.size else math.nan
                rows.append(row)
    return pd.DataFrame(rows)


def flight_set_objective(mission: Mission, winds: Sequence[str], n: int = 6, seed: int = 3,
                         indicators: Sequence[str] = INDICATORS):
    """A fixed set of dispersed flights as an objective of a schedule (for
    :func:`vegasim.design.refine_load`).

    Parameters
    ----------
    mission : Mission
        The mission.
    winds : sequence of str
        Wind specs (e.g. ``"kourou-strong-10.5km+moderate"``); ``n`` flights under each.
    n : int
        Flights per wind: :func:`dispersed_cases` with ``seed`` (the same flags and seeds at every
        call: common random numbers).
    seed : int
        Seed of the cases (use another than the campaigns': the refinement must not see them).
    indicators : sequence of str
        The metrics returned.

    Returns
    -------
    callable
        ``objective(schedule) -> {indicator: mean over the flights}``; a flight that does not end
        ``ok`` counts with ten times the largest value of its indicator among the others.
    """
    from ._flight import simulate_many

    cases = [c for w in winds for c in dispersed_cases(int(n), seed=int(seed), wind=w)]

    def objective(schedule) -> dict:
        rs = simulate_many(mission, schedule, cases)  # the flights in lockstep on the lanes
        for r in rs:
            if isinstance(r, BaseException):
                raise r
        out = {}
        for k in indicators:
            v = np.array([r.metrics[k] if r.status == "ok" else np.nan for r in rs], float)
            if np.isnan(v).any():
                v = np.where(np.isnan(v), 10.0 * np.nanmax(np.r_[v, 1.0]), v)
            out[k] = float(np.mean(v))
        return out

    return objective
