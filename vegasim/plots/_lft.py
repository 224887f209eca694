"""The paper's LFT and Monte Carlo figures: Fig. 5 (LFT coverage), Fig. 16b (Nichols cloud),
Fig. 17 (margins versus time, nominal and MC-based worst case).

Plotting only: the responses come from the LFTs of :mod:`vegasim.plant` and
:func:`vegasim.analysis.uncertain_loop` evaluated for many samples at once
(:class:`synthesis.margins_batch.LoopBatch`), checked on a few samples against the direct models
(:func:`vegasim.linearise`, :func:`vegasim.plant.pade_delay`, :func:`vegasim.plant.tvc_actuator`,
drawn as markers on the same axes); the mu figures (Fig. 18) plot the results of
:func:`vegasim.analysis.robust_stability`. Units on the axes.
"""
from __future__ import annotations

import math

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from synthesis.margins_batch import LoopBatch
from synthesis.plotting import exclusion_zone, nichols_chart

from ..mission import Mission
from ..plant import actuator_lft, delay_lft, delay_value, linearise, pade_delay, tvc_actuator, uncertain_plant

__all__ = ["siso_responses", "fig5_lft_coverage", "fig16b_nichols_cloud", "fig17_margins_vs_time",
           "dispersed_nichols_figure", "fig18a_mu_bounds", "fig18b_mu_upper"]


def siso_responses(sys, deltas: np.ndarray, omega: np.ndarray, output: str, input: str, tau=None) -> np.ndarray:
    """Frequency responses of one channel of an uncertain system at many flag samples.

    Parameters
    ----------
    sys : synthesis.lft.UncertainStateSpace
        The uncertain system.
    deltas : numpy.ndarray
        ``(N, n_blocks)`` flag values, columns in the block order of ``sys``.
    omega : numpy.ndarray
        Frequencies [rad/s].
    output : str
        The output label of the channel.
    input : str
        The input label of the channel.
    tau : array_like, optional
        A delay per sample [s]: the responses are multiplied by ``exp(-j w tau)``.

    Returns
    -------
    numpy.ndarray
        Complex ``(N, n_omega)``, in the channel's SI units.
    """
    A, B, C, D = sys.evaluate_matrices(deltas)
    i, j = sys.output_labels.index(output), sys.input_labels.index(input)
    batch = LoopBatch(A, B[:, :, [j]], C[:, [i], :], D[:, [i]][:, :, [j]], tau)
    return batch.response(np.arange(batch.N), np.broadcast_to(omega, (batch.N, omega.size)))


def _bode_cloud(am, ap, omega, H, nominal, direct=None, label=""):
    mag = 20.0 * np.log10(np.abs(H))
    ph = np.degrees(np.unwrap(np.angle(H), axis=1))
    nph = np.degrees(np.unwrap(np.angle(nominal)))
    ph -= 360.0 * np.round((ph[:, :1] - nph[0]) / 360.0)  # same branch as the nominal at the first point
    lw = 0.3 if H.shape[0] > 100 else 0.6
    for ax, y, ny in ((am, mag, 20.0 * np.log10(np.abs(nominal))), (ap, ph, nph)):
        ax.set_xscale("log")
        ax.add_collection(LineCollection([np.c_[omega, row] for row in y], colors="0.55", linewidths=lw,
                                         alpha=0.5, label=f"{H.shape[0]} LFT samples"))
        ax.plot(omega, ny, color="tab:red", lw=1.6, label="nominal")
        ax.grid(True, which="both", alpha=0.4)
        ax.autoscale_view()
    if np.ptp(mag) < 1e-6:  # an all-pass (the Pade delay): round-off only
        am.set_ylim(-1.0, 1.0)
    if direct is not None:
        wd, Hd = direct
        ph_d = np.degrees(np.angle(Hd))
        # the direct model on the LFT's phase branch at the same frequencies
        ref = np.array([np.interp(np.log(wd), np.log(omega), row) for row in ph[:Hd.shape[0]]])
        ph_d = ph_d + 360.0 * np.round((ref - ph_d) / 360.0)
        am.plot(wd, 20 * np.log10(np.abs(Hd)).T, "k.", ms=3)
        ap.plot(wd, ph_d.T, "k.", ms=3)
        am.plot([], [], "k.", label=f"direct model, first {Hd.shape[0]} samples")
    am.set_title(label, fontsize=10)
    am.set_ylabel("gain [dB]")
    ap.set_ylabel("phase [deg]")
    ap.set_xlabel("frequency [rad/s]")
    am.legend(fontsize=7, loc="lower left")


def fig5_lft_coverage(mission: Mission, t: float = 50.0, n: int = 1000, seed: int = 0, n_direct: int = 10
                      ) -> Figure:
    """Fig. 5: the LFT models and their coverage.

    (a) attitude channel ``psi_ins/beta`` of the launcher LFT at ``t`` (nominal and ``n`` uniform
    samples of the 11 flags), (b) the delay LFT (eq. 21, ``tau`` flag), (c) the TVC actuator LFT
    (``TVC`` flag); black dots: the direct models at the first ``n_direct`` samples.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Time from liftoff [s].
    n : int
        Samples of the flags (uniform on [-1, 1]).
    seed : int
        Seed of the samples.
    n_direct : int
        Samples also evaluated with the direct models (the markers).

    Returns
    -------
    matplotlib.figure.Figure
        Gain [dB] and phase [deg] versus frequency [rad/s] of the three LFTs.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 5.
    """
    rng = np.random.default_rng(seed)
    fig = Figure(figsize=(15, 6.5), layout="constrained")
    axes = fig.subplots(2, 3, sharex="col")
    w = np.logspace(-1, 2.5, 700)
    wd = np.logspace(-1, 2.5, 15)

    P = uncertain_plant(mission, t)
    d = P.sample(n, rng)
    H = siso_responses(P, d, w, "psi_ins", "beta")
    nom = siso_responses(P, np.zeros((1, len(P.blocks))), w, "psi_ins", "beta")[0]
    direct = []
    for row in d[:n_direct]:
        G = linearise(mission, t, dict(zip(P.params, row)))
        direct.append(G[G.output_labels.index("psi_ins"), G.input_labels.index("beta")](1j * wd))
    _bode_cloud(axes[0, 0], axes[1, 0], w, H, nom, (wd, np.array(direct)),
                f"(a) launcher LFT, psi_ins/beta at t = {t:g} s ({P.nw} repetitions of 11 flags)")

    wt = np.logspace(0, 3, 400)
    wtd = np.logspace(0, 3, 15)
    for col, (sysf, direct_f, out, inp, title) in enumerate((
            (delay_lft(mission), lambda v: pade_delay(delay_value(mission, {"tau": v})), "y", "u",
             f"(b) delay LFT: 2nd-order Pade, tau = {1e3 * mission.value('delay', 'tau'):.0f} +- "
             f"{1e3 * mission.value('delay', 'sigma'):.0f} ms"),
            (actuator_lft(mission), lambda v: tvc_actuator(mission, {"TVC": v})[0, 0], "beta", "beta_c",
             f"(c) TVC actuator LFT: omega_n = {mission.value('tvc', 'omega_n'):.0f} rad/s +- 10 %")), start=1):
        dd = sysf.sample(n, rng)
        Hs = siso_responses(sysf, dd, wt, out, inp)
        nomr = siso_responses(sysf, np.zeros((1, 1)), wt, out, inp)[0]
        Hd = np.array([direct_f(v)(1j * wtd) for v in dd[:n_direct, 0]])
        _bode_cloud(axes[0, col], axes[1, col], wt, Hs, nomr, (wtd, Hd), title)
    fig.suptitle(f"Mission {mission.name}: LFT models and their coverage (Fig. 5); grey: LFT samples, "
                 "flags uniform on [-1, 1], seed " + str(seed))
    return fig


def fig16b_nichols_cloud(omega: np.ndarray, H: np.ndarray, wc: np.ndarray, nominal, requirements: dict,
                         dispersed: dict, t: float, title: str = "") -> Figure:
    """Fig. 16b: Nichols chart of the nominal loop and of sampled loops, with the Table 2 zones.

    Each sample's phase is unwrapped and shifted so that its phase at its own rigid crossover
    ``wc`` lies in (-360, 0] deg, as :func:`synthesis.plotting.nichols_chart` does.

    Parameters
    ----------
    omega : numpy.ndarray
        Frequencies [rad/s] of ``H`` (and of the nominal loop's curve).
    H : numpy.ndarray
        Complex ``(N, n_omega)`` responses of the sampled loops (grey).
    wc : numpy.ndarray
        Each sample's rigid crossover [rad/s] (NaN: none).
    nominal : ExactDelayLoop or control.StateSpace
        The nominal loop (red), with the nominal zone.
    requirements : dict
        The nominal Table 2 bounds (keys as :meth:`synthesis.LoopMargins.check`; dB, s).
    dispersed : dict
        The dispersed Table 2 bounds (hatched zone, GMf line).
    t : float
        Time from liftoff [s] (for the title).
    title : str
        Title; default a generic one.

    Returns
    -------
    matplotlib.figure.Figure
        Gain [dB] versus phase [deg].

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 16b, Table 2.
    """
    fig = Figure(figsize=(9, 7), layout="constrained")
    ax = fig.add_subplot()
    gain = 20.0 * np.log10(np.abs(H))
    ph = np.degrees(np.unwrap(np.angle(H), axis=1))
    segs = []
    for g, p, c in zip(gain, ph, wc):
        ref = float(np.interp(c, omega, p)) if math.isfinite(c) else p[0]
        segs.append(np.c_[p - 360.0 * math.ceil(ref / 360.0), g])
    ax.add_collection(LineCollection(segs, colors="0.55", linewidths=0.3, alpha=0.45,
                                     label=f"{H.shape[0]} LFT samples"))
    nichols_chart(nominal, ax=ax, labels=["nominal"], requirements=requirements, omega=omega,
                  phase_range=(-540.0, 0.0), zone_label="exclusion zone (Table 2)")
    ax.get_lines()[0].set_color("tab:red")
    ax.get_lines()[0].set_linewidth(1.6)
    wcn = float(np.nanmedian(wc))
    zone = exclusion_zone(dispersed, wcn)
    ax.add_patch(Polygon(zone, closed=True, facecolor="none", edgecolor="tab:orange", lw=1.5, hatch="//",
                         label="dispersed zone (Table 2)"))
    ax.axhline(dispersed["gmf_db_max"], color="tab:orange", ls=":", lw=1,
               label=f"GMf bound {dispersed['gmf_db_max']:g} dB (gain-stabilised modes)")
    ax.set_ylim(-40.0, 40.0)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or f"Open loop at t = {t:g} s: nominal and dispersed LFT samples (Fig. 16b)", fontsize=10)
    return fig


_FIG17 = (("lf_gm_db", "LF-GM [dB]", 1.0, "min"), ("dm_s", "DM [ms]", 1e3, "min"),
          ("hf_gm_db", "HF-GM [dB]", 1.0, "max"), ("gmf_db", "GMf [dB]", 1.0, "max"),
          ("dmf_s", "DMf [ms]", 1e3, "min"))


def fig17_margins_vs_time(summary, title: str = "") -> Figure:
    """Fig. 17: each Table 2 margin versus time, nominal and "MC-based WC", with the dispersed bound.

    Parameters
    ----------
    summary : pandas.DataFrame
        :meth:`vegasim.analysis.DispersedMargins.summary`.
    title : str
        Title; default a generic one.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per margin (LF-GM, HF-GM, GMf in dB; DM, DMf in ms) versus t [s]; crosses
        mark points where some sample fails. The worst sample is a Monte Carlo estimate, not
        a bound.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 17.
    """
    fig = Figure(figsize=(15, 3.8), layout="constrained")
    axes = fig.subplots(1, len(_FIG17))
    for ax, (col, label, sc, kind) in zip(axes, _FIG17):
        s = summary[summary["margin"] == col].sort_values("t")
        ax.plot(s["t"], sc * s["nominal"], "o-", color="tab:blue", label="nominal")
        ax.plot(s["t"], sc * s["worst"], "s--", color="tab:red", label="MC-based WC")
        ax.axhline(sc * float(s["requirement"].iloc[0]), color="k", ls=":",
                   label=f"dispersed bound ({'>=' if kind == 'min' else '<='})")
        bad = s["pass_rate"] < 1.0
        if bad.any():
            ax.plot(s["t"][bad], sc * s["worst"][bad], "x", color="k", ms=9, mew=2, label="some sample fails")
        ax.set_xlabel("time [s]")
        ax.set_title(label, fontsize=10)
        ax.grid(True, alpha=0.4)
    axes[0].legend(fontsize=7)
    fig.suptitle(title or "Stability margins versus time: nominal and MC-based worst case (Fig. 17)")
    return fig


def dispersed_nichols_figure(mission: Mission, schedule, result, t: float = 60.0) -> Figure:
    """Fig. 16b for a dispersed-margins result: its samples at one design point, through the LFT.

    Parameters
    ----------
    mission : Mission
        The mission.
    schedule : vegasim.controller.GainSchedule
        The schedule of the result.
    result : vegasim.analysis.DispersedMargins
        The samples to draw.
    t : float
        Time [s]; the design point of the result nearest to it is drawn.

    Returns
    -------
    matplotlib.figure.Figure
        :func:`fig16b_nichols_cloud` of the samples (exact delay, both modes, actuator) and of
        the nominal loop, over 0.01-200 rad/s.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 16b.
    """
    from ..analysis import lft_loop_batches, loop_grid, nominal_requirements, open_loop
    from ..plant import operating_point

    ts = np.array(sorted(result.samples["t"].unique()))
    t = float(ts[np.argmin(np.abs(ts - t))])
    rows = result.samples[result.samples["t"] == t]
    cases = [{f: float(r[f]) for f in result.flags} for _, r in rows.iterrows()]
    pt = schedule.at(operating_point(mission, t).v_ng)
    nominal = open_loop(mission, t, pt, delay="exact")
    w = loop_grid(nominal.rational)
    w = np.unique(np.r_[w, np.logspace(-2, np.log10(200.0), 3000)])
    w = w[(w >= 0.01) & (w <= 200.0)]
    full = lft_loop_batches(mission, schedule, t, cases)[0]
    H = full.response(np.arange(full.N), np.broadcast_to(w, (full.N, w.size)))
    return fig16b_nichols_cloud(w, H, rows["wc"].to_numpy(float), nominal, nominal_requirements(mission),
                                result.requirements, t,
                                f"Open loop broken at the TVC command, schedule '{schedule.name}', t = {t:g} s: "
                                f"nominal and {len(cases)} dispersed LFT samples (Fig. 16b)\n(exact delay, "
                                "actuator, 2 bending modes; red zone nominal, hatched dispersed bounds)")


def fig18a_mu_bounds(results, title: str = "") -> Figure:
    """Fig. 18a: mu upper and lower bounds versus frequency at one point, one colour per controller.

    Parameters
    ----------
    results : sequence of vegasim.analysis.RobustStabilityResult
        One per controller, at the same design point.
    title : str
        Title; default a generic one.

    Returns
    -------
    matplotlib.figure.Figure
        mu versus frequency [rad/s]: the line joins the D-G certified upper bounds, crosses mark
        looser fallback bounds (clipped), dashes the lower bounds.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 18a.
    """
    fig = Figure(figsize=(9, 5), layout="constrained")
    ax = fig.add_subplot()
    top = 1.5
    for r in results:
        dg = _dg(r)
        top = max(top, 1.15 * float(np.max(r.lower)), 1.15 * float(np.max(r.upper[dg], initial=0.0)))
    for i, r in enumerate(results):
        c = f"C{i}"
        fb = ~_dg(r) & (r.omega > 0)
        if fb.any():  # fallback upper bounds (D-G check failed): valid but loose, drawn as markers
            ax.semilogx(r.omega[fb], np.minimum(r.upper[fb], top * 0.98), "x", color=c, ms=7, mew=1.5,
                        label=f"{r.controller}: fallback upper bound (D-G check failed; clipped)")
        pos = r.omega > 0  # omega = 0 (in the CSV) has no place on a log axis: drawn as a marker at the left
        up = np.where(_dg(r), r.upper, np.nan)  # the line joins D-G certified bounds only
        ax.semilogx(r.omega[pos], up[pos], "-", color=c, lw=1.6, label=f"{r.controller}: upper bound")
        ax.semilogx(r.omega[pos], r.lower[pos], "--", color=c, lw=1.2, label=f"{r.controller}: lower bound")
        if r.peak_omega > 0:
            ax.plot([r.peak_omega], [r.peak_lower], "o", color=c, ms=5)
        if (~pos).any():
            ax.plot([r.omega[pos][0]], [r.upper[~pos][0]], "<", color=c, ms=6,
                    label=f"{r.controller}: upper bound at omega = 0")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_ylim(0.0, top)
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("mu [-]")
    ax.grid(True, which="both", alpha=0.4)
    ax.legend(fontsize=7)
    t = results[0].t if results else math.nan
    ax.set_title(title or f"Robust stability at t = {t:g} s: mu bounds (Fig. 18a); mu < 1 at every frequency "
                 "= robustly stable", fontsize=10)
    return fig


def _dg(r) -> np.ndarray:
    """Frequencies whose upper bound holds with the optimised D-G scalings (all if unknown)."""
    cert = np.asarray(r.certificate, dtype=object)
    return cert == "DG" if cert.size == r.omega.size else np.ones(r.omega.size, dtype=bool)


def fig18b_mu_upper(results, title: str = "") -> Figure:
    """Fig. 18b: mu upper bounds versus frequency at every design point (one controller).

    Parameters
    ----------
    results : sequence of vegasim.analysis.RobustStabilityResult
        One per design point, one controller.
    title : str
        Title; default a generic one.

    Returns
    -------
    matplotlib.figure.Figure
        mu upper bound versus frequency [rad/s]: the line joins the D-G certified bounds,
        crosses mark looser fallback bounds (clipped).

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 18b.
    """
    fig = Figure(figsize=(9, 5), layout="constrained")
    ax = fig.add_subplot()
    cmap = __import__("matplotlib").colormaps["viridis"]
    dg_max = max((float(np.max(r.upper[_dg(r)], initial=0.0)) for r in results), default=0.0)
    top = max(1.5, min(3.0, 1.15 * dg_max))
    fallback = False
    for i, r in enumerate(results):
        pos = r.omega > 0
        c = cmap(i / max(len(results) - 1, 1))
        up = np.where(_dg(r), r.upper, np.nan)
        ax.semilogx(r.omega[pos], up[pos], color=c, lw=1.3, label=f"t = {r.t:g} s")
        fb = ~_dg(r) & pos
        if fb.any():
            fallback = True
            ax.semilogx(r.omega[fb], np.minimum(r.upper[fb], 0.98 * top), "x", color=c, ms=6)
    if fallback:
        ax.plot([], [], "kx", label="fallback upper bound (D-G check failed; clipped)")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_ylim(0.0, top)
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("mu upper bound [-]")
    ax.grid(True, which="both", alpha=0.4)
    ax.legend(fontsize=8, ncol=3)
    name = results[0].controller if results else ""
    ax.set_title(title or f"Robust stability of '{name}' at the design points: mu upper bounds (Fig. 18b)",
                 fontsize=10)
    return fig
