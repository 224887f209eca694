"""The paper's claims side by side with ours: each claim, where the paper makes it, its number, how
ours is read from the output folder, the verdict and, where it is not reproduced, the reason.

Verdicts: **reproduced** (ours meets the claim as the paper states it, with the tolerance the
check names), **partly**, **not reproduced** (with our number and the reason), **not in this
version** (the project does not compute it yet), **not checkable** (the paper's evidence is not
public), **not in this run** (the stage that computes it did not finish). A quick run's verdicts
rest on small samples.

The reasons state what the outputs show (a number, a comparison) or point at the page of docs/
that holds the evidence; they do not guess.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from ._html import Heading, Para, Table

__all__ = ["Claim", "CLAIMS", "claims_section"]

_RAD2DEG = 180.0 / math.pi


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim of the paper and how ours is read.

    Parameters
    ----------
    where : str
        Section and figure of the paper.
    text : str
        The claim, as the paper states it (shortened).
    paper : str
        The paper's number.
    needs : tuple of str
        The stages whose outputs the check reads.
    check : callable
        ``check(results) -> (ours, verdict, why)``.
    """

    where: str
    text: str
    paper: str
    needs: tuple
    check: Callable


def _verdict(ok: bool, partly: bool = False) -> str:
    return "reproduced" if ok else ("partly" if partly else "not reproduced")


def _ascent(R):
    ev = R.json("trajectory/events.json")
    mach, h = ev["mach_burnout"], ev["h_burnout"] / 1e3
    ok = mach >= 4.5 and abs(h - 50.0) <= 0.15 * 50.0
    why = "" if ok else ("the ascent is built from public numbers (thrust curve, masses, pitch programme; "
                         "docs/missions.md), not from the confidential VV05 data")
    return f"Mach {mach:.2f} at {h:.1f} km at burnout ({ev['t_burnout']:.0f} s)", _verdict(ok, mach >= 4.5), why


def _poles(R):
    p = R.csv("figures/rigid_poles.csv")
    two = int((p["unstable"] == 2).sum())
    ratio = p["largest_unstable"] / np.sqrt(np.maximum(p["a6"], 1e-12))
    ok = two == len(p)
    return (f"2 unstable poles at {two} of {len(p)} design points; largest / sqrt(a6) = {ratio.min():.2f}-{ratio.max():.2f}",
            _verdict(ok, two > 0), "" if ok else f"the unstable pole count differs at {len(p) - two} points "
                                                  "(figures/rigid_poles.csv)")


def _a6(R):
    p = R.csv("figures/rigid_poles.csv")
    t = float(p.loc[p["a6"].idxmax(), "t"])
    ok = 50.0 <= t <= 60.0
    return (f"largest a6 of the design points at {t:g} s", _verdict(ok, 40.0 <= t <= 70.0),
            "" if ok else "our ascent's max Q comes earlier (see the ascent table)")


def _lft_dim(R):
    s = R.json("lft/lft_summary.json")
    ok = s["repetitions"] <= 41 and s["exactness"] < 1e-6
    return (f"{s['walked']} walked -> {s['repetitions']} after the exact reduction; error against linearise "
            f"{s['exactness']:.0e}", _verdict(ok),
            "" if ok else "our LFT is larger than the paper's reduced one (docs/robustness.md, repetitions)")


def _legacy_errors(R):
    c = R.csv("tune/legacy/comparison.csv")
    e = c[[f"err_{g}_%" for g in ("Kp", "Kd", "Kz", "Kzd")]].abs().max(axis=1)
    return c["t"].to_numpy(float), e.to_numpy(float)


def _legacy_point(R):
    t, e = _legacy_errors(R)
    tf = 50.0 if 50.0 in t else float(t[len(t) // 2])
    err = float(e[t == tf][0])
    ok = err < 1.0
    return f"{err:.2f} % at {tf:g} s", _verdict(ok), "" if ok else "see the legacy-recovery table"


def _legacy_all(R):
    t, e = _legacy_errors(R)
    n = int((e < 1.0).sum())
    miss = ", ".join(f"{ti:g} s ({ei:.1f} %)" for ti, ei in zip(t, e) if ei >= 1.0)
    ok = n == len(t)
    return (f"< 1 % at {n} of {len(t)} points" + (f"; misses {miss}" if miss else ""), _verdict(ok, n > len(t) // 2),
            "" if ok else "four constant weights calibrated per point cannot reach the baseline there: the evidence "
                          "points at the paper's weight structure, not at the search (docs/results.md, legacy "
                          "recovery)")


def _peak_change(R, label):
    f = R.csv("flights/flights.csv")
    g = f[f["controller"] == label]
    return g, g["Qalpha_peak_change"].to_numpy(float)


def _legacy_flight(R):
    g, ch = _peak_change(R, "legacy")
    mx = float(np.max(np.abs(ch)))
    ok = mx < 0.02
    return (f"Q alpha peak within {100 * mx:.1f} % of the baseline's under the {len(ch)} design profiles", _verdict(ok),
            "" if ok else "the legacy gains differ from the baseline's at the points that miss 1 % (above)")


def _kzd(R):
    f = R.csv("tune/wind-severe/fig13_margins.csv")
    base = f.iloc[(f["multiple"] - 1.0).abs().argmin()]
    three = f.iloc[(f["multiple"] - 3.0).abs().argmin()]
    dlf = float(base["lf_gm_db"] - three["lf_gm_db"])
    dhf = float(three["hf_gm_db"] - base["hf_gm_db"])
    ok = abs(dlf - 2.5) <= 0.5 * 2.5
    return (f"{three['multiple']:g} x Kzd: LF-GM -{dlf:.2f} dB, HF-GM {dhf:+.2f} dB", _verdict(ok),
            "" if ok else "not established; our severe design's LF-GM is nearly insensitive to Kzd "
                          "(docs/results.md, wind-augmented designs)")


def _moderate(R):
    g, ch = _peak_change(R, "wind-moderate")
    mx = float(np.max(np.abs(ch)))
    ok = mx < 0.02
    return (f"Q alpha peak {100 * ch.min():+.1f} to {100 * ch.max():+.1f} % against the baseline's", _verdict(ok, mx < 0.05),
            "" if ok else "our moderate design moves the gains at the early points (see the wind-design tables)")


def _severe_load(R):
    from ._stages import DESIGN_WIND

    g, ch = _peak_change(R, "wind-severe")
    at = g[g["profile"] == DESIGN_WIND]["Qalpha_peak_change"]
    v = float(at.iloc[0]) if len(at) else float("nan")
    ok = v <= -0.10
    c = R.csv("tune/wind-severe/comparison.csv")
    late = c[c["t"] >= 50.0]
    dev = max(float(np.max(np.abs(late[g_] / late[f"{g_}_base"] - 1.0))) for g_ in ("Kp", "Kd")) if len(late) else math.nan
    return (f"{100 * v:+.1f} % under {DESIGN_WIND} ({100 * ch.min():+.1f} to {100 * ch.max():+.1f} % over the profiles)",
            _verdict(ok, v < 0), "" if ok else f"our severe design keeps Kp and Kd within {100 * dev:.1f} % of the "
                                               "baseline's from 50 s on, where the peak falls (wind-design tables); "
                                               "docs/results.md discusses it")


def _severe_gains(R):
    c = R.csv("tune/wind-severe/comparison.csv")
    m = R.csv("tune/wind-moderate/comparison.csv") if R.done("tune-wind-moderate") else None
    hi = (c["Kz"].abs() > c["Kz_base"].abs()) & (c["Kzd"].abs() > c["Kzd_base"].abs())
    if m is not None:
        mm = m.set_index("t")
        hi &= np.array([(abs(r.Kz) >= abs(mm.loc[r.t, "Kz"])) and (abs(r.Kzd) >= abs(mm.loc[r.t, "Kzd"]))
                        for r in c.itertuples()])
    n = int(hi.sum())
    ok = n == len(c)
    return (f"|Kz| and |Kzd| above the baseline's{' and the moderate design' + chr(39) + 's' if m is not None else ''} "
            f"at {n} of {len(c)} points", _verdict(ok, n > 0), "" if ok else "at the other points the hard margin "
                                                                              "goals or the objective keep them")


def _severe_drift(R):
    f = R.csv("flights/flights.csv")
    b = f[f["controller"] == "baseline"].set_index("profile")
    s = f[f["controller"] == "wind-severe"].set_index("profile")
    ch = (s["z_dot_inf"] / b["z_dot_inf"] - 1.0).to_numpy(float)
    ok = bool(np.all(ch < 0))
    return (f"drift-rate peak {100 * ch.min():+.1f} to {100 * ch.max():+.1f} % against the baseline's", _verdict(ok),
            "" if ok else "under some profiles the severe design's drift-rate peak is higher")


def _mu_baseline(R):
    p = R.csv("mu/mu_peaks.csv")
    r = p[p["t"] == R.mu_t].iloc[0]
    ok = r["peak_upper"] > 1.0
    return (f"peak upper bound {r['peak_upper']:.3f} at {r['omega_upper']:.3g} rad/s (lower {r['peak_lower']:.3f}): "
            f"{'' if bool(r['robustly_stable']) else 'not '}robustly stable on the grid", _verdict(ok),
            "" if ok else "our baseline is a public stand-in that meets every Table 2 margin with bending, actuator and "
                          "delay in the loop (docs/results.md, baseline); the paper's VV05 baseline and its uncertainty "
                          "levels are confidential")


def _mu_design(R):
    labs = [s[3:] for s in R.order if s.startswith("mu-") and s not in ("mu-compare", "mu-baseline")]
    for lab in ("robust",) + tuple(labs):
        if R.done(f"mu-{lab}"):
            p = R.csv(f"mu/mu_peaks{R.sfx(lab)}.csv")
            ok = bool(p["robustly_stable"].all())
            verdict = _verdict(ok) if lab == "robust" else "not in this version"
            return (f"{lab}: peak upper bound {p['peak_upper'].max():.3f}, robustly stable at "
                    f"{int(p['robustly_stable'].sum())} of {len(p)} points", verdict,
                    "" if lab == "robust" and ok else
                    ("the robust design (Sec. 4.2) is not in this version; the closest design shown" if lab != "robust"
                     else "see the mu table"))
    return "no design's mu", "not in this version", "the robust design (Sec. 4.2) is not in this version"


def _fig20(R, key, target):
    f = R.csv("campaigns/fig20_means.csv").set_index("Unnamed: 0")
    lab = "robust" if "robust" in f.columns else ("wind-severe" if "wind-severe" in f.columns else None)
    if lab is None:
        return "no design to compare", "not in this version", "the robust design (Sec. 4.2) is not in this version"
    vals = [float(f.loc[k, lab]) - 1.0 for k in key]
    txt = f"{lab}: " + ", ".join(f"{k} {100 * v:+.1f} %" for k, v in zip(key, vals))
    if lab != "robust":
        return txt, "not in this version", "the robust design (Sec. 4.2) is not in this version; the wind-severe design shown"
    ok = all(v <= target + 0.02 for v in vals)
    return txt, _verdict(ok, all(v < 0 for v in vals)), "" if ok else "see the campaign tables"


def _fig19(R):
    rec = R.summary.records["fig19"].summary or {}
    peaks = rec.get("peaks_pa_rad", {})
    labs = list(peaks)
    if len(labs) != 2:
        return "no pair of designs", "not in this version", "Fig. 19 compares the baseline with the robust design"
    base, lab = labs
    qa = 180.0 / math.pi / 1e3  # Pa rad -> kPa deg
    rows = [(M, peaks[base][M], peaks[lab][M]) for M in peaks[base]]
    txt = f"{lab} against {base}, highest peak within Mach +-{rec.get('half_width', 0.15):g}: " + ", ".join(
        f"Mach {M}: {qa * b:.0f} -> {qa * r:.0f} kPa deg" for M, b, r in rows)
    lower = sum(r < b for _, b, r in rows)
    if lab != "robust":
        return txt, "not in this version", "the robust design (Sec. 4.2) is not in this version; the wind-severe design shown"
    return txt, _verdict(lower == len(rows), lower > 0), "" if lower == len(rows) else "see Fig. 19"


def _fig20_all(R):
    f = R.csv("campaigns/fig20_means.csv").set_index("Unnamed: 0")
    lab = "robust" if "robust" in f.columns else ("wind-severe" if "wind-severe" in f.columns else None)
    if lab is None:
        return "no design to compare", "not in this version", "the robust design (Sec. 4.2) is not in this version"
    better = int((f[lab] < 1.0).sum())
    txt = f"{lab}: {better} of {len(f)} indicator/norm means below the baseline's"
    if lab != "robust":
        return txt, "not in this version", "the robust design (Sec. 4.2) is not in this version; the wind-severe design shown"
    return txt, _verdict(better == len(f), better > len(f) // 2), "" if better == len(f) else "see Fig. 20"


def _worst_nonlinear(R):
    from ._stages import DESIGN_WIND, _campaign_dir

    import pandas as pd

    from ..sim import load_runs

    f = R.json("simulate/baseline_mu-worst-case/flight.json")
    margin = f["metrics"].get("qalpha_margin", math.nan)

    folder = R.out / _campaign_dir("baseline", DESIGN_WIND)
    df = load_runs(folder)
    if df.empty:
        raise FileNotFoundError(f"no campaign records in {folder}")
    ok_runs = pd.to_numeric(df[df["status"] == "ok"]["qalpha_margin"], errors="coerce").dropna()
    frac = float((ok_runs < margin).mean()) if len(ok_runs) else math.nan
    ok = frac <= 0.1
    return (f"the baseline's mu worst case flies with a {100 * margin:.1f} % Q alpha margin; {100 * frac:.0f} % of the "
            f"{len(ok_runs)} campaign runs under the same profile come closer to the envelope",
            _verdict(ok, frac <= 0.5), "" if ok else "the linear worst case (a stability boundary of the mu point) is "
                                                     "not the load's worst case of the flight")


#: the claims, in the paper's order
CLAIMS = (
    Claim("Sec. 2.2, Fig. 2a", "the first stage reaches Mach 5 and about 50 km", "Mach 5, ~50 km", ("trajectory",), _ascent),
    Claim("Sec. 2.2, Fig. 3b", "two open-loop rigid-body poles are unstable, the larger near sqrt(a6)", "2; ~sqrt(a6)",
          ("figures",), _poles),
    Claim("Sec. 2.2, Fig. 2c", "a6 peaks around the max-Q region", "t = 50-60 s", ("figures",), _a6),
    Claim("Sec. 2.3, eq. 20", "the launcher LFT, reduced before design and analysis", "95 -> 41 repetitions", ("lft",),
          _lft_dim),
    Claim("Sec. 3.3, Fig. 9", "the legacy recovery at 50 s: gains within 1 % of the baseline's", "< 1 %",
          ("tune-legacy",), _legacy_point),
    Claim("Sec. 3.3", "the legacy recovery at all 9 design points within 1 %", "9 of 9", ("tune-legacy",), _legacy_all),
    Claim("Sec. 3.4, Fig. 10", "the scheduled legacy design flies like the baseline (no discernible difference)",
          "no difference", ("flights",), _legacy_flight),
    Claim("Sec. 4.1.3, Fig. 12c-d", "the severe-wind design has higher lateral gains (Kz, Kzd) than the others",
          "higher", ("tune-wind-severe",), _severe_gains),
    Claim("Sec. 4.1.3, Fig. 13b", "three times Kzd on the severe design at 50 s costs LF-GM and HF-GM",
          "-2.5 dB LF-GM, -0.6 dB HF-GM", ("tune-wind-severe",), _kzd),
    Claim("Sec. 4.1.3, Fig. 14", "the moderate-wind design almost perfectly matches the baseline", "matches",
          ("flights",), _moderate),
    Claim("Sec. 4.1.3, Fig. 14a", "the severe-wind design cuts the maximum Q alpha peak (around Mach 3)", "-13 %",
          ("flights", "tune-wind-severe"), _severe_load),
    Claim("Sec. 4.1.3, Fig. 14b", "the severe-wind design improves the drift-rate responses", "lower", ("flights",),
          _severe_drift),
    Claim("Sec. 4.2.3, Fig. 18a", "the baseline is not robustly stable at 60 s: mu > 1 near 10 rad/s", "mu > 1",
          ("mu-baseline",), _mu_baseline),
    Claim("Sec. 4.2.3, Fig. 18", "the robust design is robustly stable at every design point", "mu < 1 at 9 of 9",
          (), _mu_design),
    Claim("Sec. 4.2.3", "mu worst cases generally represent critical nonlinear scenarios", "critical",
          ("worst-case-baseline", "campaign-baseline-kourou-strong-10.5km", "campaigns-compare"), _worst_nonlinear),
    Claim("Sec. 4.2.4, Fig. 20", "the robust design cuts the mean Q alpha peak", "-10 %", ("campaigns-compare",),
          lambda R: _fig20(R, ("Qalpha_inf",), -0.10)),
    Claim("Sec. 4.2.4, Fig. 20", "... the attitude-error energy", "-10 %", ("campaigns-compare",),
          lambda R: _fig20(R, ("psi_e_rms",), -0.10)),
    Claim("Sec. 4.2.4, Fig. 20", "... the drift rate, both norms", "-20 %", ("campaigns-compare",),
          lambda R: _fig20(R, ("z_dot_inf", "z_dot_rms"), -0.20)),
    Claim("Sec. 4.2.4, Fig. 20", "... the mean TVC deflection peak", "-5 %", ("campaigns-compare",),
          lambda R: _fig20(R, ("beta_inf",), -0.05)),
    Claim("Sec. 4.2.4, Fig. 20", "the robust design improves every indicator/norm pair", "10 of 10",
          ("campaigns-compare",), _fig20_all),
    Claim("Sec. 4.2.4, Fig. 19", "the higher Q alpha peaks (Mach 1.5, 2.5, 2.9) of the 2000 runs are lower", "lower",
          ("fig19",), _fig19),
    Claim("Sec. 4.1.2, Fig. 11b", "1000 samples of the wind model cover four measured VEGA launch-site winds",
          "covered", (), lambda R: ("", "not checkable", "the measured winds are not public; our design profiles are "
                                                         "built from public methods (docs/winds.md)")),
)


def claims_section(R) -> list:
    """The report's section of claims.

    Parameters
    ----------
    R : vegasim.reproduce._report.Results
        The output folder.

    Returns
    -------
    list
        Report blocks.
    """
    rows = []
    counts: dict[str, int] = {}
    for i, c in enumerate(CLAIMS, 1):
        missing = [s for s in c.needs if s in R.stages and not R.done(s)]
        absent = [s for s in c.needs if s not in R.stages]
        if absent:
            ours, verdict, why = "", "not in this run", f"stage {', '.join(absent)} not in this reproduction"
        elif missing:
            ours, verdict, why = "", "not in this run", R.why_not(missing[0])
        else:
            try:
                ours, verdict, why = c.check(R)
            except (KeyError, IndexError, ValueError, FileNotFoundError) as exc:
                ours, verdict, why = "", "not in this run", f"could not read: {type(exc).__name__}: {exc}"
        counts[verdict] = counts.get(verdict, 0) + 1
        rows.append([str(i), c.where, c.text, c.paper, ours, f"**{verdict}**" if verdict != "reproduced" else verdict,
                     why])
    summary = ", ".join(f"{n} {v}" for v, n in counts.items())
    return [Heading(2, "The paper's claims and ours"),
            Para(f"{len(CLAIMS)} claims: {summary}." + (" Quick run: small samples, verdicts indicative only."
                                                        if R.settings.quick else "")),
            Table(["#", "where", "the paper's claim", "paper", "ours", "verdict", "why not (the evidence)"], rows)]
