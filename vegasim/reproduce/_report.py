"""``REPORT.md`` and ``report.html``: what a reproduction found, read back from its output folder.

Sections: the paper's claims side by side with ours (:mod:`vegasim.reproduce._claims`), the
Table 2 compliance matrix of every design (nominal and dispersed margins, nonlinear Monte Carlo),
the mission and ascent, the LFT, the legacy recovery, the wind designs, the margins, mu and the
worst cases, the campaigns (Fig. 20 as a table too), every figure with its paper counterpart, the
stages with their run times, the inputs' digests and the package versions.

Everything but the stage table (status, reason, times) and the date line is a function of the
output folder's files: an interrupted run resumed to the end writes the same report as an
uninterrupted one, apart from those.
"""
from __future__ import annotations

import json
import math
import os
import pathlib
import time
from typing import Any

import numpy as np
import pandas as pd

from ._html import Figure, Heading, Para, Table, render_html, render_markdown, slug

__all__ = ["write_report", "Results", "FIGURES"]

_RAD2DEG = 180.0 / math.pi

#: the paper's figures: number -> what it shows, and what the project draws for it (``None``: a
#: diagram, not drawn)
PAPER_FIGURES = {
    1: ("VEGA yaw-axis diagram", None),
    2: ("VEGA VV05 mission parameters", "figures/fig2_mission.png"),
    3: ("launcher model: frequency responses and poles", "figures/fig3_launcher.png"),
    4: ("VEGA LFT model (diagram)", None),
    5: ("LFT coverage: launcher, delay, actuator", "lft/fig5_lft_coverage_{lft}.png"),
    6: ("VEGA TVC control architecture (diagram)", None),
    7: ("closed-loop diagram for design", None),
    8: ("H-infinity interconnection (diagram)", None),
    9: ("Bode plots at 50 s: baseline vs legacy recovery", "tune/legacy/fig9_bode.png"),
    10: ("legacy recovery nonlinear validation (Q alpha vs Mach)", "flights/fig10_qalpha_mach.png"),
    11: ("design wind speed profile envelope", "winds/design_profiles.png"),
    12: ("time evolution of the rigid-body gains", "tune/fig12_gains.png"),
    13: ("effect of Kzd on the severe-wind design", "tune/wind-severe/fig13_kzd.png"),
    14: ("wind designs against the baseline: Q alpha and drift rate", "flights/fig14_drift.png"),
    15: ("robust standard H-infinity interconnection (diagram)", None),
    16: ("classical stability analysis: Nichols charts, nominal and 1000 LFT samples", "margins/nichols.png"),
    17: ("worst-case stability margins versus time", "margins/dispersed_margins.png"),
    18: ("mu bounds at 60 s and at every design point", "mu/fig18a_mu_{mu}.png"),
    19: ("2000 Monte Carlo runs: Q alpha and TVC deflection", "campaigns/fig19_campaigns.png"),
    20: ("Monte Carlo indicators normalised by the baseline", "campaigns/fig20_means.png"),
}
FIGURES = PAPER_FIGURES
_DIAGRAMS = {1, 4, 6, 7, 8, 15}


def _f(x, fmt: str = ".3g", scale: float = 1.0) -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if math.isnan(v):
        return "n/a"
    if math.isinf(v):
        return "+inf" if v > 0 else "-inf"
    return format(v * scale, fmt)


def _pct(x, fmt: str = "+.1f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else format(100.0 * float(x), fmt) + " %"


class Results:
    """Read access to an output folder: the stages' files and this run's statuses.

    Parameters
    ----------
    out : pathlib.Path
        The output folder.
    summary : vegasim.reproduce.RunSummary
        This run's statuses.
    stages : sequence of Stage
        The stages.
    context : vegasim.reproduce.Context
        The mission and settings.
    """

    def __init__(self, out, summary, stages, context):
        self.out = pathlib.Path(out)
        self.summary = summary
        self.stages = {s.name: s for s in stages}
        self.order = [s.name for s in stages]
        self.context = context
        self.mission = context.mission
        self.settings = context.settings
        from ._stages import design_list, mu_point

        self.designs = design_list(stages)
        self.mu_t = mu_point(self.mission, self.settings)
        from ..environment.wind import DESIGN_PROFILES

        self.profiles = list(DESIGN_PROFILES)

    def done(self, stage: str) -> bool:
        """Whether a stage's outputs are in the folder (it finished in this run or an earlier one).

        Parameters
        ----------
        stage : str

        Returns
        -------
        bool
        """
        return self.summary.status.get(stage) in ("ran", "resumed", "skipped") and stage in self.summary.records

    def why_not(self, stage: str) -> str:
        """Why a stage's outputs are missing, for the report.

        Parameters
        ----------
        stage : str

        Returns
        -------
        str
        """
        st = self.summary.status.get(stage, "not in this run")
        why = self.summary.why.get(stage, "")
        return f"stage `{stage}` {st}" + (f" ({why})" if why else "")

    def csv(self, rel: str) -> pd.DataFrame:
        """A CSV of the folder (``#`` comment lines skipped).

        Parameters
        ----------
        rel : str

        Returns
        -------
        pandas.DataFrame
        """
        return pd.read_csv(self.out / rel, comment="#")

    def json(self, rel: str) -> Any:
        """A JSON file of the folder.

        Parameters
        ----------
        rel : str

        Returns
        -------
        object
        """
        return json.loads((self.out / rel).read_text())

    def margins_dir(self, label: str) -> str:
        """The margins folder of a design.

        Parameters
        ----------
        label : str

        Returns
        -------
        str
        """
        return "margins" if label == "baseline" else f"margins/{label}"

    def sfx(self, label: str) -> str:
        """The file-name suffix of a design's mu files.

        Parameters
        ----------
        label : str

        Returns
        -------
        str
        """
        return "" if label == "baseline" else f"_{label}"

    def tag(self, t: float) -> str:
        """The file-name tag of a time (``t50``).

        Parameters
        ----------
        t : float

        Returns
        -------
        str
        """
        return f"t{t:g}".replace(".", "_")


# ----------------------------------------------------------------------------------------- sections

def _compliance(R: Results) -> list:
    """The Table 2 compliance matrix of every design."""
    m = R.mission
    req = m.values["requirements"]
    rows_lin = [("LF-GM", "lf_gm_db", "lf_gm", ">=", "dB", 1.0), ("DM", "dm_s", "dm", ">=", "ms", 1e3),
                ("HF-GM", "hf_gm_db", "hf_gm", "<=", "dB", 1.0), ("GMf", "gmf_db", "gmf", "<=", "dB", 1.0),
                ("DMf", "dmf_s", "dmf", ">=", "ms", 1e3)]
    out = [Heading(2, "Table 2 compliance of every design"),
           Para(f"Nominal: the worst of the {len(m.design_points)} design points (exact delay, actuator, both bending "
                f"modes), and how many points meet the bound. Dispersed: the worst of {R.settings.dispersed} samples per "
                "point (all 13 flags uniform on [-1, 1], loops through the exact LFT, a Monte Carlo estimate, not a "
                "bound) and the fraction of samples that are stable and meet the bound. **ok** = met everywhere.")]
    cols = ["requirement (nominal / dispersed bound)"] + R.designs
    table = []
    nom, disp = {}, {}
    for lab in R.designs:
        st = f"margins-{lab}"
        if R.done(st):
            nom[lab] = R.csv(f"{R.margins_dir(lab)}/margins.csv")
            disp[lab] = R.csv(f"{R.margins_dir(lab)}/dispersed.csv")
    for name, col, key, op, unit, sc in rows_lin:
        rn, rd = req[f"{key}_nominal"], req[f"{key}_dispersed"]
        cells = [f"{name} {op} {_f(rn, 'g', sc)} / {_f(rd, 'g', sc)} {unit}"]
        for lab in R.designs:
            if lab not in nom:
                cells.append("not run")
                continue
            df = nom[lab]
            vals = df[col].to_numpy(float)
            finite = vals[np.isfinite(vals)]
            worst = (finite.min() if op == ">=" else finite.max()) if finite.size else math.nan
            pcol = f"pass_{col}_{'min' if op == '>=' else 'max'}"
            npass = int(df[pcol].astype(bool).sum()) if pcol in df else 0
            n = len(df)
            d = disp[lab]
            drow = d[d["margin"] == col]
            dworst = drow["worst"].to_numpy(float)
            dworst = dworst[np.isfinite(dworst)]
            dw = (dworst.min() if op == ">=" else dworst.max()) if dworst.size else math.nan
            rate = float(drow["pass_rate"].min()) if len(drow) else math.nan
            nomtxt = (f"+inf (no {'phase' if key == 'dmf' else 'gain'}-stabilised mode)" if not finite.size
                      else f"{_f(worst, '.1f' if sc == 1 else '.0f', sc)}")
            dtxt = "+inf" if not dworst.size else _f(dw, ".1f" if sc == 1 else ".0f", sc)
            cells.append(f"{nomtxt} ({npass}/{n}{' ok' if npass == n else ''}) / {dtxt} "
                         f"({100 * rate:.0f} %{' ok' if rate == 1.0 else ''})")
        table.append(cells)
    stab = ["closed loop stable (nominal / dispersed)"]
    for lab in R.designs:
        if lab not in nom:
            stab.append("not run")
            continue
        ns = int(nom[lab]["stable"].astype(bool).sum())
        d = disp[lab]
        rate = float(d[d["margin"] == "stable"]["pass_rate"].min())
        stab.append(f"{ns}/{len(nom[lab])} / {100 * rate:.0f} %")
    table.append(stab)
    every = ["nominal margins of the scheduled law every 2.5 s, 5-90 s (times met)"]
    for lab in R.designs:
        f = f"{R.margins_dir(lab)}/margins_every.csv"
        if lab not in nom or not (R.out / f).is_file():
            every.append("not run")
            continue
        ev = R.csv(f)
        ok = int(ev["pass_all"].astype(bool).sum())
        bad = ev.loc[~ev["pass_all"].astype(bool), "t"].to_numpy(float)
        every.append(f"{ok}/{len(ev)}" + (" ok" if ok == len(ev) else
                                          " (fails at " + ", ".join(f"{t:g}" for t in bad[:6])
                                          + (" ..." if len(bad) > 6 else "") + " s)"))
    table.append(every)
    out.append(Table(cols, table, "Linear margins (Table 2): worst value (points met) / dispersed worst sample "
                                  "(pass rate); +-inf: no mode of that kind (DMf over phase-stabilised modes)"))
    # nonlinear
    if R.done("campaigns-compare"):
        comp = R.csv("campaigns/compliance.csv")
        k = _RAD2DEG
        bounds = [("drift z", "z", "z_inf", f"< {req['z_max']:g} m", 1.0, "m"),
                  ("drift rate", "z_dot", "z_dot_inf", f"< {req['z_dot_max']:g} m/s", 1.0, "m/s"),
                  ("TVC deflection", "beta", "beta_inf", f"< {req['beta_max'] * k:.1f} deg", k, "deg"),
                  ("Q alpha envelope", "qalpha", None, "margin > 0", 1.0, "")]
        rows = []
        for name, key, worst, text, sc, unit in bounds:
            cells = [f"{name} {text}"]
            for lab in R.designs:
                g = comp[comp["design"] == lab]
                if g.empty:
                    cells.append("not run")
                    continue
                ok = g["ok"].to_numpy(float)
                rate = float(np.sum(g[f"pass_{key}"].to_numpy(float) * ok) / max(ok.sum(), 1))
                if worst:
                    w = f"worst {_f(g[f'{worst}_max'].max(), '.3g', sc)} {unit}"
                else:
                    w = f"smallest margin {_pct(g['qalpha_margin_min'].min(), '.1f')}"
                cells.append(f"{100 * rate:.1f} % ({w}){' ok' if rate == 1.0 else ''}")
            rows.append(cells)
        runs = ["runs ended ok"] + [f"{int(comp[comp['design'] == lab]['ok'].sum())}/"
                                    f"{int(comp[comp['design'] == lab]['runs'].sum())}" for lab in R.designs]
        rows.append(runs)
        out.append(Table(["Table 2 flight bound"] + R.designs, rows,
                         f"Nonlinear Monte Carlo: {R.settings.runs} dispersed flights per design and profile "
                         f"({len(R.profiles)} profiles + moderate Dryden turbulence, all 13 flags uniform, seed "
                         f"{R.settings.seed}): pass rate over the runs that ended ok (the worst run)"))
    else:
        out.append(Para(f"Nonlinear Monte Carlo: not in this run ({R.why_not('campaigns-compare')})."))
    return out


def _mission(R: Results) -> list:
    out = [Heading(2, "Mission and ascent")]
    if R.done("mission"):
        out.append(Para("Mission summary ([`mission/summary.txt`](mission/summary.txt)):"))
        text = (R.out / "mission/summary.txt").read_text().strip().splitlines()
        out.append(Table(["mission summary"], [[f"`{ln.strip()}`"] for ln in text if ln.strip()]))
    if R.done("trajectory"):
        ev = R.json("trajectory/events.json")
        out.append(Table(["event", "ours"], [
            ["liftoff mass", f"{ev['liftoff_mass'] / 1e3:.1f} t"], ["Mach 1", f"{ev['t_mach1']:.1f} s"],
            ["max Q", f"{ev['max_q'] / 1e3:.1f} kPa at {ev['t_maxq']:.1f} s, Mach {ev['mach_maxq']:.2f}, "
                      f"{ev['h_maxq'] / 1e3:.1f} km"],
            ["burnout", f"{ev['t_burnout']:.1f} s, Mach {ev['mach_burnout']:.2f}, {ev['h_burnout'] / 1e3:.1f} km, "
                        f"V {ev['v_burnout']:.0f} m/s"]],
            "Nominal ascent ([`trajectory/trajectory.csv`](trajectory/trajectory.csv); Table 1 levels of the rigid "
            "flags: [`trajectory/rigid_sigma_levels.csv`](trajectory/rigid_sigma_levels.csv))"))
    else:
        out.append(Para(f"Ascent: not in this run ({R.why_not('trajectory')})."))
    if R.done("figures"):
        if (R.out / "figures/rigid_poles.csv").is_file():
            p = R.csv("figures/rigid_poles.csv")
            out.append(Table(["t [s]", "a6 [1/s^2]", "sqrt(a6) [1/s]", "unstable poles", "largest unstable pole [1/s]"],
                             [[f"{r.t:g}", _f(r.a6, ".3f"), _f(math.sqrt(max(r.a6, 0)), ".3f"), f"{int(r.unstable)}",
                               _f(r.largest_unstable, ".3f")] for r in p.itertuples()],
                             "Open-loop poles of the launcher at the design points (rigid and 2 bending modes; "
                             "[`figures/rigid_poles.csv`](figures/rigid_poles.csv))"))
        out.append(Figure("figures/fig2_mission.png", "Fig. 2: Mach and altitude, Q versus Mach, a6 and k1 versus time",
                          "fig-2"))
        out.append(Figure("figures/fig3_launcher.png", "Fig. 3: launcher frequency responses and pole migration",
                          "fig-3"))
    if R.done("winds"):
        out.append(Figure("winds/design_profiles.png", "Fig. 11: the design wind profiles, the eq. 35 envelope and the "
                          "percentile envelopes they are built on (public method, not measured winds)", "fig-11"))
    return out


def _lft(R: Results) -> list:
    out = [Heading(2, "The exact LFT")]
    if not R.done("lft"):
        return out + [Para(f"Not in this run ({R.why_not('lft')}).")]
    s = R.json("lft/lft_summary.json")
    tag = R.tag(s["t"])
    df = R.csv(f"lft/lft_blocks_{tag}.csv")
    out.append(Para(f"At t = {s['t']:g} s the launcher's LFT has **{s['repetitions']}** repetitions after the exact "
                    f"reduction ({s['walked']} as the model's graph was walked; {s['entries_walked']} -> "
                    f"{s['entries_reduced']} walking the Jacobian's entries one by one; the paper: 95 -> 41). "
                    f"Fu(M, Delta) against `linearise` at 5 random samples: largest relative frequency-response "
                    f"error {s['exactness']:.1e} (0.01-1000 rad/s)."))
    def cell(v):
        if isinstance(v, float):
            return "" if math.isnan(v) else f"{v:g}"
        return str(v)

    out.append(Table(list(df.columns), [[cell(v) for v in r] for r in df.itertuples(index=False)],
                     f"Repetitions per block ([`lft/lft_blocks_{tag}.csv`](lft/lft_blocks_{tag}.csv))"))
    out.append(Figure(f"lft/fig5_lft_coverage_{tag}.png", f"Fig. 5: {s['samples']} LFT samples of the launcher, "
                      "delay and actuator, checked against the direct models", "fig-5"))
    return out


def _legacy(R: Results) -> list:
    out = [Heading(2, "Legacy recovery")]
    if not R.done("tune-legacy"):
        return out + [Para(f"Not in this run ({R.why_not('tune-legacy')}).")]
    c = R.csv("tune/legacy/comparison.csv")
    rows = []
    for d in c.to_dict("records"):
        errs = [float(d[f"err_{g}_%"]) for g in ("Kp", "Kd", "Kz", "Kzd")]
        mx = max(abs(e) for e in errs)
        rows.append([f"{d['t']:g}"] + [f"{e:+.2f}" for e in errs] + [f"**{mx:.2f}**" if mx >= 1 else f"{mx:.2f}",
                                                                     "yes" if mx < 1 else "no"])
    n_ok = sum(r[-1] == "yes" for r in rows)
    rec = R.summary.records.get("tune-legacy")
    calibrated = bool(rec.summary.get("calibrated", True)) if rec else True
    how = ("weights calibrated in this reproduction" if calibrated else
           "the mission's stored calibration (`legacy_weights.json`), not calibrated again; `--calibrate` does")
    out.append(Para(f"The structured H-infinity design with the calibrated weights ({how}) recovers the baseline's gains "
                    f"within 1 % at **{n_ok} of {len(rows)}** design points ({R.settings.starts} random starts per "
                    "point; the paper: all 9)."))
    out.append(Table(["t [s]", "Kp error [%]", "Kd error [%]", "Kz error [%]", "Kzd error [%]", "largest |error| [%]",
                      "< 1 %"], rows, "Legacy recovery: tuned minus baseline gains, relative to the baseline "
                     "([`tune/legacy/comparison.csv`](tune/legacy/comparison.csv))"))
    out.append(Figure("tune/legacy/fig9_bode.png", "Fig. 9: weighted closed-loop responses of the baseline and the "
                      "legacy recovery at the anchor point, with the inverse weights", "fig-9"))
    if R.done("flights"):
        out.append(Figure("flights/fig10_qalpha_mach.png", "Fig. 10 (and Fig. 14a): Q alpha versus Mach of the nominal "
                          "flights of every design under the design profiles, against the envelope", "fig-10"))
    return out


def _flights_table(R: Results) -> list:
    if not R.done("flights"):
        return [Para(f"Nominal flights: not in this run ({R.why_not('flights')}).")]
    df = R.csv("flights/flights.csv")
    k = _RAD2DEG
    rows = [[r.controller, r.profile, r.status, f"{r.Qalpha_inf * k / 1e3:.1f}", _pct(r.Qalpha_peak_change),
             f"{r.mach_at_Qalpha_peak:.2f}", f"{r.beta_inf * k:.2f}", f"{r.z_inf:.1f}", f"{r.z_dot_inf:.2f}",
             _pct(r.qalpha_margin, ".1f")] for r in df.itertuples()]
    return [Table(["design", "profile", "status", "Q alpha peak [kPa deg]", "vs baseline", "at Mach", "beta max [deg]",
                   "z max [m]", "z_dot max [m/s]", "margin to envelope"], rows,
                  "Nominal flights (flags nominal, no turbulence; [`flights/flights.csv`](flights/flights.csv))")]


def _wind(R: Results) -> list:
    out = [Heading(2, "Wind designs")]
    for lab in ("wind-moderate", "wind-severe"):
        st = f"tune-{lab}"
        if not R.done(st):
            out.append(Para(f"{lab}: not in this run ({R.why_not(st)})."))
            continue
        c = R.csv(f"tune/{lab}/comparison.csv")
        rows = [[f"{r.t:g}"] + [f"{getattr(r, g) / getattr(r, g + '_base'):.3f}" for g in ("Kp", "Kd", "Kz", "Kzd")]
                for r in c.itertuples()]
        out.append(Table(["t [s]", "Kp / baseline", "Kd / baseline", "Kz / baseline", "Kzd / baseline"], rows,
                         f"{lab}: gains relative to the baseline ([`tune/{lab}/comparison.csv`](tune/{lab}/comparison.csv))"))
    if R.done("designs-figure"):
        out.append(Figure("tune/fig12_gains.png", "Fig. 12: the rigid-body gains of every design versus time", "fig-12"))
    if R.done("tune-wind-severe"):
        f13 = R.csv("tune/wind-severe/fig13_margins.csv")
        out.append(Table(["Kzd multiple", "LF-GM [dB]", "HF-GM [dB]", "DM [ms]"],
                         [[f"{r.multiple:g}", f"{r.lf_gm_db:.2f}", f"{r.hf_gm_db:.2f}", f"{1e3 * r.dm_s:.0f}"]
                          for r in f13.itertuples()],
                         "Fig. 13b: the severe design's margins with Kzd scaled, the rest of the law kept "
                         "([`tune/wind-severe/fig13_margins.csv`](tune/wind-severe/fig13_margins.csv))"))
        out.append(Figure("tune/wind-severe/fig13_kzd.png", "Fig. 13: Q alpha / wind response and margins of the severe "
                          "design with Kzd scaled", "fig-13"))
    out += _flights_table(R)
    if R.done("flights"):
        out.append(Figure("flights/fig14_drift.png", "Fig. 14b: drift and drift rate of the nominal flights", "fig-14"))
        out.append(Figure("flights/fig11_beta.png", "TVC deflection of the nominal flights (no counterpart: the paper's "
                          "Fig. 11 is the wind envelope above; its Fig. 19 bottom shows campaign deflections)",
                          "fig-flights-beta"))
    return out


def _margins(R: Results) -> list:
    out = [Heading(2, "Stability margins"),
           Para(f"Nominal Nichols charts at the design points (Fig. 16a), {R.settings.dispersed} dispersed LFT samples "
                f"at {R.mu_t:g} s (Fig. 16b; the paper: 1000) and the margins versus time with the MC-based worst case "
                "(Fig. 17), for every design.")]
    for lab in R.designs:
        st = f"margins-{lab}"
        if not R.done(st):
            out.append(Para(f"{lab}: not in this run ({R.why_not(st)})."))
            continue
        d = R.margins_dir(lab)
        out.append(Heading(3, f"Margins of {lab}"))
        out.append(Figure(f"{d}/nichols.png", f"Fig. 16a ({lab}): nominal Nichols chart of the design points",
                          f"fig-16a-{lab}"))
        out.append(Figure(f"{d}/nichols_dispersed.png", f"Fig. 16b ({lab}): nominal and dispersed loops at the "
                          "design point nearest to 60 s", f"fig-16b-{lab}"))
        out.append(Figure(f"{d}/dispersed_margins.png", f"Fig. 17 ({lab}): margins versus time, nominal and MC-based "
                          "worst case", f"fig-17-{lab}"))
    return out


def _mu(R: Results) -> list:
    out = [Heading(2, "Robust stability and the worst cases")]
    labels = [s.name[3:] for s in R.stages.values() if s.name.startswith("mu-") and s.name != "mu-compare"]
    rows = []
    for lab in labels:
        if not R.done(f"mu-{lab}"):
            out.append(Para(f"mu of {lab}: not in this run ({R.why_not('mu-' + lab)})."))
            continue
        p = R.csv(f"mu/mu_peaks{R.sfx(lab)}.csv")
        for r in p.itertuples():
            gap = r.peak_upper / r.peak_lower - 1 if r.peak_lower > 0 else math.nan
            rows.append([lab, f"{r.t:g}", f"{r.peak_upper:.4f}", f"{r.omega_upper:.3g}", f"{r.peak_lower:.4f}",
                         f"{r.omega_lower:.3g}", _pct(gap, ".1f"), "yes" if r.robustly_stable else "**no**"])
    if rows:
        out.append(Table(["design", "t [s]", "peak upper bound", "at [rad/s]", "peak lower bound", "at [rad/s]",
                          "gap at the peaks", "robustly stable on the grid"], rows,
                         f"mu peaks ({R.settings.mu_frequencies} log-spaced frequencies over 0.1-300 rad/s plus the "
                         "lightly damped poles; upper bounds certified by their D-G scalings; lower bounds achieved by "
                         "a perturbation; [`mu/mu_peaks.csv`](mu/mu_peaks.csv) and siblings)"))
    if R.done("mu-compare"):
        out.append(Figure(f"mu/fig18a_mu_{R.tag(R.mu_t)}.png", f"Fig. 18a: mu bounds at {R.mu_t:g} s", "fig-18a"))
    for lab in labels:
        if R.done(f"mu-{lab}"):
            out.append(Figure(f"mu/fig18b_mu_upper{R.sfx(lab)}.png", f"Fig. 18b ({lab}): mu upper bounds at every design "
                              "point", f"fig-18b-{lab}"))
    wrows = []
    for lab in labels:
        st = f"worst-case-{lab}"
        if not R.done(st):
            continue
        f = R.json(f"simulate/{lab}_mu-worst-case/flight.json")
        mt = f["metrics"]
        case = R.json(f"mu/worst_case{R.sfx(lab)}.json")
        scale = case.get("boundary_scale")
        wrows.append([lab, f"{case.get('t', math.nan):g}", _f(scale, ".3g"), f["status"],
                      f"{mt.get('z_inf', math.nan):.1f}", f"{mt.get('z_dot_inf', math.nan):.2f}",
                      f"{mt.get('beta_inf', math.nan) * _RAD2DEG:.2f}", _pct(mt.get("qalpha_margin"), ".1f"),
                      "yes" if all(mt.get(f"{c}_ok") for c in ("z", "z_dot", "beta", "qalpha")) else "**no**"])
    if wrows:
        out.append(Table(["design", "mu point [s]", "boundary / unit box", "flight", "z max [m]", "z_dot max [m/s]",
                          "beta max [deg]", "Q alpha margin", "within Table 2"], wrows,
                         "The mu worst cases flown nonlinearly (the peak lower bound's perturbation mapped onto the unit "
                         "box, kourou-strong-10.5km + moderate turbulence; [`simulate/`](simulate/))"))
    return out


def _campaigns(R: Results) -> list:
    out = [Heading(2, "Monte Carlo campaigns")]
    if not R.done("campaigns-compare"):
        return out + [Para(f"Not in this run ({R.why_not('campaigns-compare')}).")]
    comp = R.csv("campaigns/compliance.csv")
    k = _RAD2DEG
    rows = []
    for d in comp.to_dict("records"):
        rows.append([d["design"], d["profile"], f"{int(d['ok'])}/{int(d['runs'])}",
                     *(f"{100 * d.get(f'pass_{c}', math.nan):.0f} %" for c in ("z", "z_dot", "beta", "qalpha")),
                     _pct(d["qalpha_margin_min"], ".1f"), f"{d['Qalpha_inf_mean'] * k / 1e3:.1f}",
                     f"{d['Qalpha_inf_max'] * k / 1e3:.1f}"])
    out.append(Table(["design", "profile", "ok runs", "z", "z_dot", "beta", "Q alpha", "smallest Q alpha margin",
                      "mean Q alpha peak [kPa deg]", "worst [kPa deg]"], rows,
                     "Table 2 pass rates per design and profile ([`campaigns/compliance.csv`](campaigns/compliance.csv), "
                     "[`campaigns/comparison.txt`](campaigns/comparison.txt))"))
    f20 = R.csv("campaigns/fig20_means.csv").set_index("Unnamed: 0")
    names = {"Qalpha": "Q alpha", "beta": "TVC deflection", "psi_e": "attitude error", "z": "drift", "z_dot": "drift rate"}
    rows = [[f"{names[i.rsplit('_', 1)[0]]}, {'inf-norm' if i.endswith('inf') else '2-norm'}"]
            + [f"{f20.loc[i, c]:.3f}" for c in f20.columns] for i in f20.index]
    out.append(Table(["indicator, norm"] + list(f20.columns), rows,
                     f"Fig. 20 as a table: mean over every run of the {len(R.profiles)} profiles, normalised by the "
                     "baseline's (below 1: better; [`campaigns/fig20_means.csv`](campaigns/fig20_means.csv))"))
    out.append(Figure("campaigns/fig20_means.png", "Fig. 20: indicator means normalised by the baseline", "fig-20"))
    if R.done("fig19"):
        out.append(Figure("campaigns/fig19_campaigns.png", "Fig. 19: Q alpha versus Mach and TVC deflection versus time "
                          "of every campaign run (flown again with its history), side by side", "fig-19"))
    else:
        out.append(Para(f"Fig. 19: {R.why_not('fig19')}."))
    return out


def _figure_index(R: Results) -> list:
    rows = []
    fmt = {"lft": R.tag(R.settings.lft_t), "mu": R.tag(R.mu_t)}
    for n, (what, path) in PAPER_FIGURES.items():
        if path is None:
            ours = "a diagram, not drawn" if n in _DIAGRAMS else "not in this version"
        else:
            p = path.format(**fmt)
            ours = f"[`{p}`]({p})" if (R.out / p).is_file() else f"missing (`{p}`)"
        rows.append([f"Fig. {n}", what, ours])
    return [Heading(2, "Figures and their paper counterparts"),
            Table(["paper", "shows", "ours (the first of each kind; every design's are in the sections above)"], rows)]


def _stage_table(R: Results) -> list:
    rows = []
    for name in R.order:
        st = R.stages[name]
        status = R.summary.status.get(name, "")
        rec = R.summary.records.get(name)
        wall = R.summary.wall_s.get(name)
        cpu = R.summary.cpu_s.get(name)
        if status == "skipped" and rec is not None:
            times = f"({rec.wall_s:.1f} s, CPU {rec.cpu_s:.1f} s, on {rec.finished[:10]})"
        elif wall is not None:
            times = f"{wall:.1f} s" + (f", CPU {cpu:.1f} s" if cpu is not None else "")
        else:
            times = ""
        rows.append([f"`{name}`", st.paper, st.title, status, R.summary.why.get(name, ""), times])
    ran = [n for n, s in R.summary.status.items() if s in ("ran", "resumed")]
    total_wall = sum(R.summary.wall_s.values())
    total_cpu = sum(R.summary.cpu_s.values())
    listed = ("every stage" if len(ran) == len(R.order) else
              f"{len(ran)} stages ({', '.join(f'`{n}`' for n in ran) or 'none'})")
    load = R.summary.meta.get("load_average")
    skipped = [n for n, s in R.summary.status.items() if s == "skipped"]
    unselected = sum(R.summary.why.get(n, "").startswith("not selected") for n in skipped)
    others = [f"{sum(s == k for s in R.summary.status.values())} {k}" for k in ("not run", "failed", "interrupted")
              if k in R.summary.status.values()]
    return [Heading(2, "Stages"),
            Para(f"This run: {listed} ran, {len(skipped) - unselected} skipped with their inputs unchanged"
                 + (f", {unselected} not selected (--only) with their earlier outputs kept" if unselected else "")
                 + "".join(f", {o}" for o in others) + f"; {total_wall:.0f} s wall clock, {total_cpu:.0f} s CPU (this process and its "
                 "workers)" + (f"; load average {load:.1f} on {os.cpu_count()} cores at the start (above the core "
                               "count the machine was shared and the wall clock is longer than on an idle one)"
                               if load is not None else "") + "."),
            Table(["stage", "paper", "what", "this run", "why", "time (skipped: when it ran)"], rows)]


def _inputs(R: Results, meta: dict) -> list:
    out = [Heading(2, "Inputs")]
    if R.done("mission"):
        inp = R.json("mission/inputs.json")
        rows = [[f"`{k}`", f"`{v[:16]}`"] for k, v in inp["files"].items()]
        out.append(Table(["mission file", "SHA-256 (first 16)"], rows,
                         f"Mission {inp['mission']} (digest of its files but the legacy weights "
                         f"`{(inp['digests']['mission'] or '')[:16]}`; legacy weights "
                         f"`{(inp['digests']['legacy_weights'] or 'none')[:16]}`)"))
    s = R.settings
    out.append(Table(["setting", "value"], [[k, str(v)] for k, v in s.to_json().items()],
                     "Settings (" + ("`--quick`: fewer samples, runs and frequencies than the paper; the numbers are "
                                     "indicative only" if s.quick else "the full reproduction") + ")"))
    rec = next(iter(R.summary.records.values()), None)
    code = rec.inputs.get("code", "") if rec else ""
    out.append(Para(f"Code: source digest `{code.split(' ')[0][:16]}` (the syntax trees of `vegasim` and `synthesis`, "
                    "docstrings and comments left out, the command line and this report left out); it and the numerical "
                    "packages' versions are inputs of every stage."))
    return out


def _versions(meta: dict) -> list:
    v = meta.get("versions", {})
    return [Heading(2, "Package versions"), Table(["package", "version"], [[k, str(x)] for k, x in v.items()])]


def write_report(out, summary, stages, context, meta: dict) -> tuple[pathlib.Path, pathlib.Path]:
    """Write ``REPORT.md`` and ``report.html`` into the output folder (atomically).

    Parameters
    ----------
    out : path-like
        The output folder.
    summary : vegasim.reproduce.RunSummary
        This run's statuses and times.
    stages : sequence of Stage
        The stages.
    context : vegasim.reproduce.Context
        The mission and settings.
    meta : dict
        The command, the package versions, ...

    Returns
    -------
    tuple of pathlib.Path
        ``(REPORT.md, report.html)``.
    """
    from .._io import write_text
    from ._claims import claims_section

    R = Results(out, summary, stages, context)
    m = R.mission
    title = f"Reproduction of Navarro-Tapia et al. with vegasim: mission {m.name}"
    n_done = sum(R.done(n) for n in R.order)
    na = sum(summary.status.get(n) == "n/a" for n in R.order)
    state = ("every stage finished" if n_done + na == len(R.order) else
             f"{n_done + na} of {len(R.order)} stages finished or do not apply"
             + (f"; interrupted in `{summary.interrupted}`: the same command resumes there" if summary.interrupted else ""))
    head = [Heading(1, title),
            Para(f"The paper: D. Navarro-Tapia, A. Marcos, P. Simplicio, S. Bennani, C. Roux, *Legacy Recovery and "
                 f"Robust Augmentation Structured Design for the VEGA Launcher*. Mission {m.name}: a public stand-in "
                 "built from public numbers and physics (the VV05 data is confidential), so the paper's numbers are a "
                 "reference, not a target. " + ("**Quick run** (`--quick`): the same stages with fewer samples, runs and "
                                               "frequencies; its numbers are indicative only. " if R.settings.quick else "")
                 + f"Status: {state}."),
            Para(f"Written {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by `{meta.get('command') or 'vega reproduce'}`; "
                 "[REPORT.md](REPORT.md) and [report.html](report.html) say the same."),
            ]
    body = (claims_section(R) + _compliance(R) + _mission(R) + _lft(R) + _legacy(R) + _wind(R) + _margins(R) + _mu(R)
            + _campaigns(R) + _figure_index(R) + _stage_table(R) + _inputs(R, meta) + _versions(meta))
    toc = [Para("Contents: " + " · ".join(f"[{b.text}](#{slug(b.text)})" for b in body
                                          if isinstance(b, Heading) and b.level == 2))]
    blocks = head + toc + body
    out = pathlib.Path(out)
    md = write_text(out / "REPORT.md", render_markdown(blocks))
    page = write_text(out / "report.html", render_html(blocks, out, title))
    return md, page
