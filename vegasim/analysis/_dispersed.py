"""Dispersed loop margins (paper Table 2, right column; Sec. 4.2.3 "MC-based worst case").

At each design point, ``n`` samples of every uncertainty flag (the 11 launcher flags of Table 1
plus the actuation flags ``tau`` and ``TVC``) are drawn uniformly on ``[-1, 1]`` from a seeded
``numpy.random.Generator``; each sample's loop is linearised exactly (:func:`vegasim.linearise`,
the actuator and the delay at the sample's flags) and read by :func:`vegasim.analysis.point_margins`
(exact delay, both bending modes, the same reading as the nominal margins). The result keeps
every sample (:attr:`DispersedMargins.samples`) and summarises, per point and margin, the
nominal value, the worst sample, the dispersed requirement of the mission, the pass rate and the
flag values of the worst sample (:meth:`DispersedMargins.summary`), which is what
``vega margins --dispersed N`` writes to ``dispersed.csv``.

Reproducibility: the samples at time ``t`` come from ``default_rng([seed, round(1000 t)])``, so a
point's samples do not depend on which other points are evaluated, nor on the worker count.

A sample whose closed loop is unstable (Pade delay) fails every margin: its margins are reported
as read, but the pass rate counts it as a failure, and the ``stable`` row says how many there were.

The worst sample is a Monte Carlo estimate of the worst case over the unit box, not a bound: the
true worst case can only be worse (the mu analysis of :mod:`vegasim.analysis` bounds it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd

from ..controller import GainSchedule
from ..mission import FLAGS, Mission
from ..plant import ACTUATION_FLAGS, operating_point
from ._loops import is_stable, nominal_requirements, point_margins

__all__ = ["lft_loop_batches", "DISPERSED_MARGINS", "DispersedMargins", "dispersed_margins", "sample_flags"]

#: margins read on every sample: (margins.csv column, requirement key, worst is "min" or "max")
DISPERSED_MARGINS = (
    ("lf_gm_db", "lf_gm_db_min", "min"),
    ("dm_s", "dm_s_min", "min"),
    ("hf_gm_db", "hf_gm_db_max", "max"),
    ("gmf_db", "gmf_db_max", "max"),
    ("dmf_s", "dmf_s_min", "min"),
)
ALL_FLAGS = FLAGS + ACTUATION_FLAGS


def sample_flags(t: float, n: int, seed: int = 0, flags: Sequence[str] = ALL_FLAGS) -> list[dict[str, float]]:
    """``n`` uniform samples of ``flags`` on [-1, 1] for the design point ``t`` (module docstring).

    Parameters
    ----------
    t : float
        Design time [s]; with ``seed`` it seeds the generator (``default_rng([seed,
        round(1000 t)])``), so a point's samples do not depend on the other points.
    n : int
        Number of samples, at least 1.
    seed : int
        Seed of the samples.
    flags : sequence of str
        The flags drawn (Table 1 flags, ``tau``, ``TVC``); default all 13.

    Returns
    -------
    list of dict
        ``n`` dicts ``{flag: value}``, values uniform on [-1, 1].

    Raises
    ------
    ValueError
        ``n`` is not a positive integer, or a flag is unknown.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"the number of dispersed samples must be a positive integer, got {n!r}")
    unknown = [f for f in flags if f not in ALL_FLAGS]
    if unknown:
        raise ValueError(f"unknown uncertainty flag '{unknown[0]}' (known: {', '.join(ALL_FLAGS)})")
    rng = np.random.default_rng([int(seed), int(round(1000.0 * float(t)))])
    d = rng.uniform(-1.0, 1.0, (int(n), len(flags)))
    return [dict(zip(flags, map(float, row))) for row in d]


def _passes(value: float, key: str, bound: float) -> bool:
    if math.isnan(value):
        return False
    return value >= bound if key.endswith("_min") else value <= bound


@dataclass(frozen=True)
class DispersedMargins:
    """Dispersed margins of one schedule (SI: dB, s, rad/s); :func:`dispersed_margins` makes it.

    Parameters
    ----------
    samples : pandas.DataFrame
        One row per (design point, sample): ``t`` [s], ``sample``, the flag values, the margins
        of :data:`vegasim.analysis.MARGIN_COLUMNS` and per-mode readings, ``stable``.
    nominal : pandas.DataFrame
        :func:`vegasim.analysis.margins_table` rows of the nominal loops (one per point).
    requirements : dict
        The dispersed Table 2 bounds used (keys as :meth:`synthesis.LoopMargins.check`).
    flags : tuple of str
        The flags drawn.
    n : int
        Samples per design point.
    seed : int
        Seed of the samples.
    schedule_name : str
        Name of the gain schedule.
    meta : dict
        How the loops were read (``via``, ``modes``).

    Notes
    -----
    The worst values are those of the samples drawn: a Monte Carlo estimate of the worst case
    over the unit box, never a bound on it.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Table 2 (dispersed column), Sec. 4.2.3, Fig. 17 ("MC-based WC").
    """

    samples: pd.DataFrame
    nominal: pd.DataFrame
    requirements: dict
    flags: tuple[str, ...]
    n: int
    seed: int
    schedule_name: str = ""
    meta: dict = field(default_factory=dict)

    def summary(self) -> pd.DataFrame:
        """Per design point and margin: the nominal value, the worst sample and the pass rate.

        Returns
        -------
        pandas.DataFrame
            One row per design point and margin of :data:`DISPERSED_MARGINS`: ``t`` [s],
            ``margin``, ``nominal``, ``worst``, ``requirement`` (in the margin's unit, dB or s),
            ``pass_rate``, ``worst_sample`` and one column per flag with the worst sample's
            value. ``worst`` is the smallest value of a lower-bounded margin and the largest of
            an upper-bounded one over the *stable* samples; ``pass_rate`` is the fraction of all
            samples that are stable and meet the bound. A last row per point,
            ``margin = "stable"``, gives the fraction of stable samples (``requirement`` 1).
        """
        rows = []
        for t, grp in self.samples.groupby("t", sort=True):
            nom = self.nominal.loc[self.nominal["t"] == t].iloc[0]
            stable = grp["stable"].to_numpy(bool)
            for col, key, worst in DISPERSED_MARGINS:
                bound = self.requirements[key]
                vals = grp[col].to_numpy(float)
                ok = np.array([s and _passes(v, key, bound) for v, s in zip(vals, stable)])
                cand = np.where(stable & ~np.isnan(vals), vals, np.nan)
                if np.all(np.isnan(cand)):
                    j = int(np.argmin(stable)) if not stable.all() else 0
                    w = math.nan
                else:
                    j = int(np.nanargmin(cand) if worst == "min" else np.nanargmax(cand))
                    w = float(cand[j])
                row = {"t": float(t), "margin": col, "nominal": float(nom[col]), "worst": w,
                       "requirement": float(bound), "pass_rate": float(ok.mean()),
                       "worst_sample": int(grp["sample"].iloc[j])}
                row.update({f: float(grp[f].iloc[j]) for f in self.flags})
                rows.append(row)
            j = int(np.argmin(stable))
            row = {"t": float(t), "margin": "stable", "nominal": float(bool(nom["stable"])),
                   "worst": float(stable.min()), "requirement": 1.0, "pass_rate": float(stable.mean()),
                   "worst_sample": int(grp["sample"].iloc[j])}
            row.update({f: float(grp[f].iloc[j]) for f in self.flags})
            rows.append(row)
        return pd.DataFrame(rows)

    def worst_case(self) -> pd.DataFrame:
        """The paper's "MC-based WC" of Fig. 17: the worst stable sample of each margin per point.

        Returns
        -------
        pandas.DataFrame
            One row per design point: ``t`` [s], one column per margin of
            :data:`DISPERSED_MARGINS` (dB or s) and ``unstable_samples``.
        """
        s = self.summary()
        s = s[s["margin"] != "stable"]
        out = s.pivot(index="t", columns="margin", values="worst")[[c for c, _, _ in DISPERSED_MARGINS]]
        st = self.samples.groupby("t")["stable"].apply(lambda x: int((~x.astype(bool)).sum()))
        out["unstable_samples"] = st
        return out.reset_index()


def _point_rows(mission: Mission, schedule: GainSchedule, t: float, cases: list[dict], modes: int,
                via: str = "linearise") -> list[dict]:
    if via == "lft":
        return _point_rows_lft(mission, schedule, t, cases, modes)
    pt = schedule.at(operating_point(mission, t).v_ng)
    rows = []
    for j, d in enumerate(cases):
        r = point_margins(mission, t, pt, d, modes=modes, delay="exact")
        rows.append({"t": t, "sample": j, **d, **r.row(), "stable": is_stable(mission, t, pt, d, modes)})
    return rows


def lft_loop_batches(mission: Mission, schedule: GainSchedule, t: float, cases: list[dict], modes: int = 2):
    """The sampled loops of one design point through the LFT (:func:`vegasim.analysis.uncertain_loop`).

    Parameters
    ----------
    mission : Mission
        The mission.
    schedule : vegasim.controller.GainSchedule
        The gain schedule (the law at ``t`` is ``schedule.at(v_ng(t))``).
    t : float
        Design time [s].
    cases : list of dict
        Flag values ``{flag: value}`` in [-1, 1], one dict per sample (missing flags 0).
    modes : int
        Number of bending modes of the full loops.

    Returns
    -------
    tuple of synthesis.margins_batch.LoopBatch
        ``(exact-delay loops, rigid exact-delay loops, Pade loops)``: the first two carry each
        case's delay ``tau`` [s] as a factor ``exp(-j w tau)``, the Pade one has no delay
        factor; one loop per case, in the cases' order.
    """
    from synthesis.margins_batch import LoopBatch

    from ..plant import delay_value
    from ._uncertain_loop import uncertain_loop

    pt = schedule.at(operating_point(mission, t).v_ng)
    tau = np.array([delay_value(mission, {"tau": d.get("tau", 0.0)}) for d in cases])
    out = []
    for m, delay in ((modes, None), (0, None), (modes, "pade")):
        L = uncertain_loop(mission, t, pt, m, delay=delay)
        D = np.array([[d.get(b, 0.0) for b, _ in L.blocks] for d in cases])
        out.append(LoopBatch(*L.evaluate_matrices(D), tau=tau if delay is None else None))
    return tuple(out)


def _point_rows_lft(mission: Mission, schedule: GainSchedule, t: float, cases: list[dict], modes: int) -> list[dict]:
    """:func:`_point_rows` through the LFT: the same readings (:func:`vegasim.analysis.point_margins`:
    flexible band from the rigid loop, modes read band by band; stability with the Pade delay), all
    samples of the point at once (:func:`synthesis.margins_batch.batch_loop_margins`)."""
    from synthesis.margins_batch import batch_grid, batch_loop_margins

    from ..plant import delta_vector, schedule as param_schedule
    from ._loops import classify_modes, flex_edge, mode_band_edges

    full, rigid, pade = lft_loop_batches(mission, schedule, t, cases, modes)
    # first bending frequencies of each sample: p = p0 + sigma @ delta, as the model's params Function
    sch = param_schedule(mission, modes)
    p0, sig, _ = sch.at(t)
    iw = [sch.names.index(f"omega_{i}") for i in range(1, modes + 1)]
    dl = np.array([delta_vector(d) for d in cases])
    wq = p0[iw][None, :] + dl @ sig[iw].T
    r0, _ = batch_loop_margins(rigid, batch_grid(rigid))
    w1 = wq[:, 0] if modes else np.full(len(cases), np.nan)
    flex = np.array([flex_edge(m.hf_gm_w, w) for m, w in zip(r0, w1)])
    edges = np.array([mode_band_edges(f, q) for f, q in zip(flex, wq)])  # (N, modes + 1), last inf
    grid = batch_grid(full, extra=edges[:, :-1])
    bands = [(edges[:, k], edges[:, k + 1]) for k in range(edges.shape[1] - 1)]
    rig, bres = batch_loop_margins(full, grid, flex, bands)
    Acl = pade.A - pade.B @ pade.C / (1.0 + pade.D)
    stable = np.all(np.linalg.eigvals(Acl).real < -1e-9, axis=1)  # as loops.is_stable
    rows = []
    for j, d in enumerate(cases):
        reading = classify_modes(rig[j], [(b.gmf_db[j], b.gmf_w[j], b.dmf_s[j], b.dmf_w[j]) for b in bres], flex[j])
        rows.append({"t": t, "sample": j, **d, **reading.row(), "stable": bool(stable[j])})
    return rows


def _worker(args):
    folder, schedule, t, cases, modes, via = args
    from ..mission import load_mission

    return _point_rows(load_mission(folder), schedule, t, cases, modes, via)


def dispersed_margins(mission: Mission, schedule: GainSchedule, n: int = 150, seed: int = 0,
                      times: Sequence[float] | None = None, flags: Sequence[str] = ALL_FLAGS,
                      modes: int = 2, workers: int = 1, progress: bool = True, via: str = "linearise"
                      ) -> DispersedMargins:
    """Margins of ``n`` dispersed samples per design point (module docstring).

    Parameters
    ----------
    mission : Mission
        The mission.
    schedule : vegasim.controller.GainSchedule
        The gain schedule (the controller at ``t`` is ``schedule.at(v_ng(t))``, as in
        :func:`vegasim.analysis.margins_table`).
    n : int
        Samples per design point.
    seed : int
        Seed of the samples (:func:`sample_flags`).
    times : sequence of float, optional
        Design times [s]; default the mission's design points.
    flags : sequence of str
        The flags drawn; default the 11 of Table 1 plus ``tau`` and ``TVC``.
    modes : int
        Number of bending modes in the loops.
    workers : int
        Processes (the samples of a point run in one process; the numbers do not depend on the
        count).
    progress : bool
        Show a tqdm bar over the points.
    via : {"linearise", "lft"}
        ``"linearise"``: each sample's loop linearised and read one by one; ``"lft"``: the
        samples evaluated through the exact LFT of the point (:func:`uncertain_loop`) and read
        all at once (:mod:`synthesis.margins_batch`): the same margins to the root tolerances,
        several times faster (speed: ``benchmarks/bench_lft_margins.py``, see
        docs/benchmarks.md).

    Returns
    -------
    DispersedMargins
        Every sample, the nominal margins and the dispersed Table 2 bounds of the mission.

    Raises
    ------
    ValueError
        ``via`` is unknown, ``workers`` is not a positive integer, ``n`` is not a positive
        integer or a flag is unknown.

    Notes
    -----
    A Monte Carlo estimate: the worst of ``n`` samples is never worse than the worst case over
    the unit box, and may be better; it is not a bound.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Table 2, Sec. 4.2.3 (MC-based worst case), Fig. 17.
    """
    if via not in ("linearise", "lft"):
        raise ValueError(f"via must be 'linearise' or 'lft', got {via!r}")
    from ._loops import margins_table

    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    times = [float(t) for t in (mission.design_points if times is None else np.atleast_1d(times))]
    flags = tuple(flags)
    jobs = [(t, sample_flags(t, n, seed, flags)) for t in times]
    nominal = margins_table(mission, schedule, delay="exact", modes=modes, times=times)
    rows: list[dict] = []
    from tqdm.auto import tqdm

    bar = tqdm(total=len(jobs), desc=f"dispersed margins ({n} samples/point)", unit="point", disable=not progress)
    if workers > 1 and len(jobs) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=min(int(workers), len(jobs))) as ex:
            for out in ex.map(_worker, [(str(mission.path), schedule, t, c, modes, via) for t, c in jobs]):
                rows.extend(out)
                bar.update()
    else:
        for t, c in jobs:
            rows.extend(_point_rows(mission, schedule, t, c, modes, via))
            bar.update()
    bar.close()
    req = nominal_requirements(mission, "dispersed")
    return DispersedMargins(pd.DataFrame(rows), nominal, req, flags, int(n), int(seed), schedule.name,
                            {"via": via, "modes": int(modes)})
