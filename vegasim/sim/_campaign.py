"""Monte Carlo campaigns of nonlinear flights (paper Sec. 4.2.4).

A campaign is a list of dispersed cases (every uncertainty flag drawn from a seeded
``numpy.random.Generator``, one wind spec, one seed per run) run by
:func:`vegasim.sim.run_batch` into an append-only JSONL file, so a crash loses nothing
and a re-run resumes; ``runs.parquet`` holds the same records as a table (one row per
run, :func:`vegasim.sim.records_frame`), refreshed at the end of every run or resume.
:func:`summarise` gives the paper's indicators (infinity- and 2-norms of Qalpha, beta,
psi_e, z, z_dot: mean and worst case) and the Table 2 pass rates; :func:`compare`
normalises the means of several campaigns by a reference campaign (the paper's Fig. 20
reading: "-10 % Qalpha peaks" etc.) and :func:`campaign_differences` says how campaigns
differ in their definition (wind, seed, run count, ...).

``campaign.json`` records the campaign definition by content: digests of the mission (its
files and values), of the controller's numbers, of the wind (a CSV by its numbers) and of
the flight code, with the run count, seed, distribution and flags; names and relative paths
are kept for the reader, never an absolute path. A resume with any of these changed is
refused with a one-line message naming the field.

The indicators are Monte Carlo estimates over the runs drawn (means, standard deviations and the
worst run): they move with the seed and the run count, and the worst run is no bound on the
worst flight.
"""
from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass
from typing import Iterator, Mapping, Sequence

import numpy as np
import pandas as pd

from ..mission import FLAGS, Mission
from ..plant import ACTUATION_FLAGS
from ._batch import read_records, records_frame, run_batch

__all__ = ["dispersed_cases", "iter_dispersed_cases", "run_campaign", "summarise", "compare", "records_frame",
           "INDICATORS", "DISTRIBUTIONS", "load_meta", "campaign_differences", "CAMPAIGN_FORMAT", "Campaign"]

#: the paper's indicators (metric names of :func:`vegasim.simulate`)
INDICATORS = tuple(f"{s}_{n}" for s in ("Qalpha", "beta", "psi_e", "z", "z_dot") for n in ("inf", "rms"))
DISTRIBUTIONS = ("uniform", "normal3")
#: version of the campaign.json layout (1: name-keyed, before content digests)
CAMPAIGN_FORMAT = 2
#: fields of campaign.json that must agree for a resume, and what they mean
_KEYED = {"mission_digest": "the mission's files or values", "controller_digest": "the controller's gains",
          "wind_digest": "the wind (profile numbers, turbulence level)", "n": "the run count", "seed": "the seed",
          "distribution": "the flag distribution", "flags": "the dispersed flags",
          "code_digest": "the flight code (vegasim's model/simulator sources)"}


def _check_dispersion(n, flags, distribution) -> None:
    if distribution not in DISTRIBUTIONS:
        raise ValueError(f"distribution must be one of {DISTRIBUTIONS}, got {distribution!r}")
    unknown = set(flags) - set(FLAGS + ACTUATION_FLAGS)
    if unknown:
        raise ValueError(f"unknown flag(s) {sorted(unknown)} (known: {', '.join(FLAGS + ACTUATION_FLAGS)})")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or int(n) < 1:
        raise ValueError(f"a campaign needs at least one run (an integer n >= 1), got {n!r}")


def iter_dispersed_cases(n: int, seed: int = 0, wind=None, flags: Sequence[str] = FLAGS + ACTUATION_FLAGS,
                         distribution: str = "uniform") -> Iterator[dict]:
    """The cases of :func:`dispersed_cases`, made one at a time (memory does not grow with ``n``).

    Parameters
    ----------
    n : int
        Number of cases, at least 1.
    seed : int
        Seed of the ``numpy.random.Generator`` that draws the flags and each case's seed.
    wind : object
        The wind spec of every case (:func:`vegasim.environment.make_wind`).
    flags : sequence of str
        The flags dispersed (Table 1, ``tau``, ``TVC``); default all 13.
    distribution : {"uniform", "normal3"}
        ``"uniform"`` on [-1, 1], or ``"normal3"`` (Gaussian with sigma = 1/3, i.e.
        ``|delta| <= 1`` is the 3-sigma range, clipped to [-1, 1]).

    Returns
    -------
    iterator of dict
        ``{"delta": {flag: value}, "wind": wind, "seed": int}``, the same cases in the same
        order as :func:`dispersed_cases` (one generator, drawn in sequence).

    Raises
    ------
    ValueError
        An unknown distribution or flag, or ``n`` not an integer >= 1 (when called, before
        the first case).
    """
    _check_dispersion(n, flags, distribution)
    return _draw(int(n), seed, wind, tuple(flags), distribution)


def _draw(n, seed, wind, flags, distribution):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        if distribution == "uniform":
            d = rng.uniform(-1.0, 1.0, len(flags))
        else:
            d = np.clip(rng.normal(0.0, 1.0 / 3.0, len(flags)), -1.0, 1.0)
        yield {"delta": {f: float(v) for f, v in zip(flags, d)}, "wind": wind,
               "seed": int(rng.integers(0, 2**31 - 1))}


def dispersed_cases(n: int, seed: int = 0, wind=None, flags: Sequence[str] = FLAGS + ACTUATION_FLAGS,
                    distribution: str = "uniform") -> list[dict]:
    """``n`` cases with every flag in ``flags`` dispersed, reproducibly from ``seed``.

    Parameters
    ----------
    n : int
        Number of cases, at least 1.
    seed : int
        Seed of the ``numpy.random.Generator`` that draws the flags and each case's seed.
    wind : object
        The wind spec of every case (:func:`vegasim.environment.make_wind`).
    flags : sequence of str
        The flags dispersed (Table 1, ``tau``, ``TVC``); default all 13.
    distribution : {"uniform", "normal3"}
        ``"uniform"`` on [-1, 1], or ``"normal3"`` (Gaussian with sigma = 1/3, i.e.
        ``|delta| <= 1`` is the 3-sigma range, clipped to [-1, 1]).

    Returns
    -------
    list of dict
        Cases for :func:`vegasim.sim.run_batch`: ``delta`` (flag values), ``wind`` and ``seed``
        (the run's own turbulence/noise seed, drawn from the same generator);
        :func:`iter_dispersed_cases` makes the same cases one at a time (what a campaign runs).

    Raises
    ------
    ValueError
        An unknown distribution or flag, or ``n`` not an integer >= 1.
    """
    return list(iter_dispersed_cases(n, seed, wind, flags, distribution))


@dataclass(frozen=True)
class Campaign:
    """A finished (or resumed) campaign: its records and where they are stored (:func:`run_campaign`).

    Parameters
    ----------
    path : pathlib.Path
        The campaign folder (``runs.jsonl``, ``runs.parquet``, ``campaign.json``).
    records : pandas.DataFrame
        One row per run (:func:`vegasim.sim.records_frame`).
    meta : dict
        The campaign definition as ``campaign.json`` stores it.
    """

    path: pathlib.Path
    records: pd.DataFrame
    meta: dict

    def summary(self) -> pd.DataFrame:
        """The indicators of the runs that ended ``ok`` (:func:`summarise`).

        Returns
        -------
        pandas.DataFrame
            Mean, standard deviation and worst run per indicator, with counts in ``attrs``.
        """
        return summarise(self.records)


def load_meta(folder) -> dict | None:
    """The definition (``campaign.json``) of a campaign folder.

    Parameters
    ----------
    folder : path-like
        The campaign folder.

    Returns
    -------
    dict or None
        The definition, or None when the folder has no ``campaign.json``.

    Raises
    ------
    ValueError
        The file cannot be read or is not a JSON object (one line naming it).
    """
    mfile = pathlib.Path(folder) / "campaign.json"
    if not mfile.is_file():
        return None
    try:
        meta = json.loads(mfile.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{mfile}: cannot read the campaign definition ({type(exc).__name__}); "
                         "the file was left unchanged") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{mfile}: not a campaign definition (expected a JSON object)")
    return meta


def run_campaign(mission: Mission, out, n: int = 500, controller="baseline", wind=None, seed: int = 0,
                 distribution: str = "uniform", workers: int = 2, progress: bool = True, client=None,
                 flags: Sequence[str] = FLAGS + ACTUATION_FLAGS) -> Campaign:
    """Run (or resume) a campaign into a folder (``runs.jsonl``, ``runs.parquet``, ``campaign.json``).

    Parameters
    ----------
    mission : Mission
        The mission.
    out : path-like
        The campaign folder (created; a folder holding another campaign is refused).
    n : int
        Number of runs (the paper: 500).
    controller : str or GainSchedule
        ``"baseline"``, a gain-schedule CSV or a :class:`~vegasim.controller.GainSchedule`.
    wind : object
        The wind spec of every run (:func:`vegasim.environment.make_wind`).
    seed : int
        Seed of the dispersions and of each run's seed (non-negative).
    distribution : {"uniform", "normal3"}
        The flag distribution (:func:`dispersed_cases`).
    workers : int
        Processes, at least 1 (the results do not depend on it).
    progress : bool
        A tqdm bar.
    client : dask.distributed.Client, optional
        Runs the chunks on a dask cluster instead.
    flags : sequence of str
        The flags dispersed; default all 13.

    Returns
    -------
    Campaign
        The records of every run and the definition.

    Raises
    ------
    ValueError
        A bad input (run count, flags, distribution, wind, controller, ``workers``, ``seed``,
        output folder), a resume onto a campaign of another definition, another process
        writing the folder (:class:`vegasim._io.FolderBusy`) or a full disk
        (:class:`vegasim._io.WriteFailed`); a damaged ``runs.jsonl`` raises
        :class:`vegasim.sim.RecordsError` (a ValueError).
    vegasim._io.Interrupted
        On Ctrl-C: how many runs are recorded (the same call resumes).

    Notes
    -----
    Every input is checked before anything is written: the run count, the flags and
    distribution, the wind (a bad spec or CSV raises :class:`vegasim.environment.WindError`), the
    controller, ``workers`` and the output folder. The campaign definition, by content, is
    stored in ``campaign.json``; resuming with a different definition (another mission
    content, gains, wind, run count, seed, distribution, flags or flight code) is refused with
    a one-line ``ValueError`` naming the file and the field, so records of two campaigns never
    mix. Lines of ``runs.jsonl`` that are not records raise
    :class:`vegasim.sim.RecordsError` (line numbers; the file is left unchanged).

    The folder has one writer at a time: its lock (:func:`vegasim._io.folder_lock`) is taken
    before anything is written and released by the kernel when the process ends; a second
    writer gets :class:`vegasim._io.FolderBusy`. The cases are made as the runs need them
    (:func:`iter_dispersed_cases`): memory does not grow with ``n``. Ctrl-C raises
    :class:`vegasim._io.Interrupted` saying how many runs are recorded; a full disk a one-line
    :class:`vegasim._io.WriteFailed`; re-running the same call resumes.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 4.2.4 (4 campaigns x 500 runs, all parameters dispersed).
    """
    from .._io import check_out_dir, folder_lock, write_json
    from ..controller import resolve_controller
    from ._batch import CaseStream
    from ._flight import portable_wind
    from ._provenance import code_digest, mission_digest, portable_path, schedule_digest, wind_digest

    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    _check_dispersion(n, flags, distribution)
    flags = tuple(flags)
    # made on demand: a campaign of 10^7 runs must not build 10^7 cases before its first flight
    cases = CaseStream(int(n), lambda: _draw(int(n), seed, wind, flags, distribution))
    wdig = wind_digest(wind)
    sched, cname = resolve_controller(mission, controller)
    meta = {"format": CAMPAIGN_FORMAT, "mission": mission.name, "mission_path": portable_path(mission.path),
            "mission_digest": mission_digest(mission), "controller": cname,
            "controller_digest": schedule_digest(sched), "wind": portable_wind(wind), "wind_digest": wdig,
            "n": int(n), "seed": int(seed), "distribution": distribution, "flags": list(flags),
            "code_digest": code_digest()}
    # one writer per folder: the lock is taken before anything is written there
    with folder_lock(out, "campaign folder", flag="out"):
        out = check_out_dir(out, flag="out", files=("runs.jsonl", "runs.parquet", "campaign.json"))
        mfile = out / "campaign.json"
        old = load_meta(out)
        if old is not None:
            if old.get("format") != CAMPAIGN_FORMAT:
                raise ValueError(f"{mfile}: written by an older vegasim, without the content digests of its inputs, "
                                 "so its records cannot be checked against this run; use another --out folder")
            for k, what in _KEYED.items():
                if old.get(k) != meta[k]:
                    def show(v):
                        return f"{v[:12]}..." if isinstance(v, str) and k.endswith("_digest") else repr(v)
                    raise ValueError(f"{mfile}: field '{k}' is {show(old.get(k))}, this run asks {show(meta[k])} "
                                     f"({what} changed since these records were written); resuming would mix "
                                     "results: use another --out folder")
        elif (out / "runs.jsonl").is_file() and read_records(out):
            raise ValueError(f"{out / 'runs.jsonl'}: records without a campaign.json (not written by run_campaign); "
                             "use another --out folder")
        # records are checked against this campaign's inputs (content keys) before campaign.json is written
        run_batch(mission, cases, controller=sched, workers=workers, progress=progress, out=out, client=client,
                  _check_only=True, _collect=False)
        if old is None:
            write_json(mfile, meta)
        table: list = []
        run_batch(mission, cases, controller=sched, workers=workers, progress=progress, out=out, client=client,
                  _collect=False, _table=table)
        return Campaign(out, table[0] if table else records_frame(read_records(out)), meta)


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    """Mean, standard deviation and worst run of the indicators over the runs that ended ``ok``.

    Parameters
    ----------
    df : pandas.DataFrame
        Runs as :func:`vegasim.sim.records_frame` gives them (``status`` and the metrics).

    Returns
    -------
    pandas.DataFrame
        Rows :data:`INDICATORS`, columns ``mean, std, max`` in SI units (Pa rad, rad, m, m/s;
        NaN without an ``ok`` run); ``attrs``: ``runs, ok, diverged, numerical, errors``
        (counts), ``pass_rates`` (Table 2 checks, fractions of the ``ok`` runs) and
        ``qalpha_margin_min``. Monte Carlo estimates over the runs.
    """
    status = df["status"] if "status" in df else pd.Series([], dtype=object)
    ok = df[status == "ok"] if not df.empty else df
    rows = {}
    for k in INDICATORS:
        if k in ok and len(ok):
            v = pd.to_numeric(ok[k], errors="coerce")
            with np.errstate(over="ignore", invalid="ignore"):  # e.g. a diverging value: inf, not a warning
                rows[k] = {"mean": v.mean(), "std": v.std(ddof=1) if len(v) > 1 else 0.0, "max": v.max()}
        else:
            rows[k] = {"mean": np.nan, "std": np.nan, "max": np.nan}
    summ = pd.DataFrame.from_dict(rows, orient="index", columns=["mean", "std", "max"]).astype(float)
    summ.attrs["runs"] = int(len(df))
    for st, key in (("ok", "ok"), ("diverged", "diverged"), ("numerical", "numerical"), ("error", "errors")):
        summ.attrs[key] = int((status == st).sum())
    summ.attrs["pass_rates"] = {c: float(ok[f"{c}_ok"].astype(float).mean()) for c in ("z", "z_dot", "beta", "qalpha")
                                if f"{c}_ok" in ok and len(ok)}
    summ.attrs["qalpha_margin_min"] = (float(pd.to_numeric(ok["qalpha_margin"], errors="coerce").min())
                                       if "qalpha_margin" in ok and len(ok) else np.nan)
    return summ


def compare(campaigns: Mapping[str, pd.DataFrame], reference: str) -> pd.DataFrame:
    """Mean of each indicator of each campaign divided by the reference campaign's mean.

    Parameters
    ----------
    campaigns : mapping
        ``{name: runs DataFrame}`` (:func:`vegasim.sim.load_runs`).
    reference : str
        The name of the reference campaign.

    Returns
    -------
    pandas.DataFrame
        Rows :data:`INDICATORS`, one column per campaign (dimensionless ratios). Values below 1
        are improvements. Only runs that ended ``ok`` count; a campaign without any ``ok`` run
        gives NaN (and so does every campaign if the reference has none).

    Raises
    ------
    ValueError
        ``reference`` is not one of the campaigns.

    Notes
    -----
    Ratios of Monte Carlo means: differences of a few % between campaigns of other seeds or
    wind profiles may be sampling; :func:`campaign_differences` says how the definitions differ.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 4.2.4, Fig. 20 (e.g. 0.90 for the Qalpha
    peaks of its robust design).
    """
    if reference not in campaigns:
        raise ValueError(f"reference campaign '{reference}' not among {list(campaigns)}")
    means = {k: summarise(v)["mean"] for k, v in campaigns.items()}
    ref = means[reference]
    return pd.DataFrame({k: v / ref for k, v in means.items()})


def campaign_differences(metas: Mapping[str, dict | None], frames: Mapping[str, pd.DataFrame],
                         reference: str) -> list[str]:
    """What a reader of :func:`compare` must know: how the campaigns' definitions differ.

    Parameters
    ----------
    metas : mapping
        ``{name: campaign.json dict or None}`` (:func:`load_meta`).
    frames : mapping
        ``{name: runs DataFrame}``, the same names.
    reference : str
        The name of the reference campaign.

    Returns
    -------
    list of str
        One line per finding: a definition that differs from the reference's (wind, seed, run
        count, distribution, mission, flags, flight code), a campaign without ``campaign.json``,
        one with fewer runs recorded than defined, one with runs that did not end ``ok``.
    """
    fields = (("wind", "wind"), ("wind_digest", "wind content"), ("seed", "seed"), ("n", "run count"),
              ("distribution", "distribution"), ("flags", "dispersed flags"), ("mission_digest", "mission content"),
              ("mission", "mission"), ("code_digest", "flight code"))
    ref = metas.get(reference) or {}
    notes = []
    for name, meta in metas.items():
        df = frames[name]
        if meta is None:
            notes.append(f"campaign '{name}' has no campaign.json: its definition (wind, seed, run count) is unknown")
        elif name != reference:
            diff = []
            for k, label in fields:
                if k in meta and k in ref and meta[k] != ref[k]:
                    if k == "wind_digest" and meta.get("wind") != ref.get("wind"):
                        continue  # already said by the wind spec
                    if k.endswith("_digest"):
                        diff.append(f"{label} differs")
                    else:
                        diff.append(f"{label} {meta[k]!r} (reference {ref[k]!r})")
            if diff:
                notes.append(f"campaign '{name}' differs from the reference '{reference}': " + "; ".join(diff))
        n = (meta or {}).get("n")
        if isinstance(n, int) and len(df) != n:
            notes.append(f"campaign '{name}' has {len(df)} of its {n} runs recorded (unfinished?)")
        n_ok = int((df["status"] == "ok").sum()) if "status" in df else 0
        if n_ok == 0:
            notes.append(f"campaign '{name}' has no run that ended ok: its indicators are NaN")
        elif n_ok < len(df):
            notes.append(f"campaign '{name}': {len(df) - n_ok} of {len(df)} runs did not end ok and are left out")
    return notes
