"""Monte Carlo campaigns of nonlinear flights (paper Sec. 4.2.4).

A campaign is a list of dispersed cases (every uncertainty flag drawn from a seeded
``numpy.random.Generator``, one wind spec, one seed per run) run by
:func:`vegasim.run_batch` into an append-only JSONL file, so a crash loses nothing
and a re-run resumes. :func:`summarise` gives the paper's indicators (infinity- and
2-norms of Qalpha, beta, psi_e, z, z_dot: mean and worst case) and the Table 2 pass
rates; :func:`compare` normalises the means of several campaigns by a reference
campaign (the paper's Fig. 20 reading: "-10 % Qalpha peaks" etc.).
"""
from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from .batch import read_records, run_batch
from .mission import FLAGS, Mission
from .uncertainty import ACTUATION_FLAGS

__all__ = ["dispersed_cases", "run_campaign", "summarise", "compare", "records_frame", "INDICATORS",
           "DISTRIBUTIONS"]

#: the paper's indicators (metric names of :func:`vegasim.simulate`)
INDICATORS = tuple(f"{s}_{n}" for s in ("Qalpha", "beta", "psi_e", "z", "z_dot") for n in ("inf", "rms"))
DISTRIBUTIONS = ("uniform", "normal3")


def dispersed_cases(n: int, seed: int = 0, wind=None, flags: Sequence[str] = FLAGS + ACTUATION_FLAGS,
                    distribution: str = "uniform") -> list[dict]:
    """``n`` cases with every flag in ``flags`` dispersed, reproducibly from ``seed``.

    ``distribution``: ``"uniform"`` on [-1, 1], or ``"normal3"`` (Gaussian with
    sigma = 1/3, i.e. ``|delta| <= 1`` is the 3-sigma range, clipped to [-1, 1]). Each
    case also gets its own turbulence/noise seed drawn from the same generator.
    """
    if distribution not in DISTRIBUTIONS:
        raise ValueError(f"distribution must be one of {DISTRIBUTIONS}, got {distribution!r}")
    unknown = set(flags) - set(FLAGS + ACTUATION_FLAGS)
    if unknown:
        raise ValueError(f"unknown flag(s) {sorted(unknown)} (known: {', '.join(FLAGS + ACTUATION_FLAGS)})")
    if int(n) < 1:
        raise ValueError("a campaign needs at least one run")
    rng = np.random.default_rng(seed)
    cases = []
    for _ in range(int(n)):
        if distribution == "uniform":
            d = rng.uniform(-1.0, 1.0, len(flags))
        else:
            d = np.clip(rng.normal(0.0, 1.0 / 3.0, len(flags)), -1.0, 1.0)
        cases.append({"delta": {f: float(v) for f, v in zip(flags, d)}, "wind": wind,
                      "seed": int(rng.integers(0, 2**31 - 1))})
    return cases


@dataclass(frozen=True)
class Campaign:
    """A finished (or resumed) campaign: its records and where they are stored."""

    path: pathlib.Path
    records: pd.DataFrame
    meta: dict

    def summary(self) -> pd.DataFrame:
        return summarise(self.records)


def records_frame(records: Sequence[Mapping]) -> pd.DataFrame:
    """JSONL records -> one row per run: index, status, t_end, the metrics and the flags."""
    rows = []
    for r in records:
        row = {"index": r.get("index"), "status": r.get("status"), "t_end": r.get("t_end"),
               "error": r.get("error")}
        row.update(r.get("metrics") or {})
        inp = r.get("inputs") or {}
        delta = inp.get("delta") or (inp.get("case") or {}).get("delta") or {}
        row.update({f"delta_{k}": v for k, v in delta.items()})
        row["seed"] = inp.get("seed", (inp.get("case") or {}).get("seed"))
        rows.append(row)
    df = pd.DataFrame(rows)
    if not df.empty:
        df = df.sort_values("index").drop_duplicates("index", keep="last").set_index("index")
    return df


def run_campaign(mission: Mission, out, n: int = 500, controller="baseline", wind=None, seed: int = 0,
                 distribution: str = "uniform", workers: int = 2, progress: bool = True, client=None) -> Campaign:
    """Run (or resume) a campaign into ``out`` (a folder: ``runs.jsonl`` + ``campaign.json``).

    The campaign definition (n, seed, wind, distribution, controller) is stored in
    ``campaign.json``; resuming with a different definition is refused (a one-line
    ``ValueError`` naming the file and the field), so records of two campaigns never mix.
    """
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cname = controller if isinstance(controller, str) else getattr(controller, "name", "schedule")
    meta = {"mission": mission.name, "n": int(n), "seed": int(seed), "wind": wind, "distribution": distribution,
            "controller": str(cname)}
    mfile = out / "campaign.json"
    if mfile.is_file():
        old = json.loads(mfile.read_text())
        for k, v in meta.items():
            if old.get(k) != v:
                raise ValueError(f"{mfile}: field '{k}' is {old.get(k)!r}, this run asks {v!r}; "
                                 "use another --out folder")
    else:
        mfile.write_text(json.dumps(meta, indent=2) + "\n")
    cases = dispersed_cases(n, seed=seed, wind=wind, distribution=distribution)
    run_batch(mission, cases, controller=controller, workers=workers, progress=progress, out=out, client=client)
    return Campaign(out, records_frame(read_records(out)), meta)


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    """Mean, standard deviation and worst case of the indicators over the runs that ended
    ``ok``, plus the run counts and the Table 2 pass rates (fractions)."""
    ok = df[df["status"] == "ok"] if not df.empty else df
    rows = {}
    for k in INDICATORS:
        if k in ok:
            rows[k] = {"mean": ok[k].mean(), "std": ok[k].std(ddof=1) if len(ok) > 1 else 0.0, "max": ok[k].max()}
    summ = pd.DataFrame(rows).T
    summ.attrs["runs"] = int(len(df))
    summ.attrs["ok"] = int((df["status"] == "ok").sum()) if not df.empty else 0
    summ.attrs["diverged"] = int((df["status"] == "diverged").sum()) if not df.empty else 0
    summ.attrs["errors"] = int((df["status"] == "error").sum()) if not df.empty else 0
    summ.attrs["pass_rates"] = {c: float(ok[f"{c}_ok"].mean()) for c in ("z", "z_dot", "beta", "qalpha")
                                if f"{c}_ok" in ok and len(ok)}
    summ.attrs["qalpha_margin_min"] = float(ok["qalpha_margin"].min()) if "qalpha_margin" in ok and len(ok) else np.nan
    return summ


def compare(campaigns: Mapping[str, pd.DataFrame], reference: str) -> pd.DataFrame:
    """Mean of each indicator of each campaign divided by the reference campaign's mean.

    Values below 1 are improvements (the paper reports e.g. 0.90 for the Qalpha peaks of
    its robust design). Only runs that ended ``ok`` count.
    """
    if reference not in campaigns:
        raise ValueError(f"reference campaign '{reference}' not among {list(campaigns)}")
    means = {k: summarise(v)["mean"] for k, v in campaigns.items()}
    ref = means[reference]
    return pd.DataFrame({k: v / ref for k, v in means.items()})
