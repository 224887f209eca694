"""Figures of the structured H-infinity designs (paper Fig. 9, 12, 13). Plotting only.

The responses come from the design plant of :mod:`vegasim.design` and the margins from
:func:`vegasim.analysis.point_margins`; :func:`design_figures` writes the figures of one
``vega tune`` design. Units on the axes.
"""

from __future__ import annotations

import pathlib

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from synthesis.weights import RAD2DEG

__all__ = ["fig9_bode", "fig12_gains", "fig13_kzd", "design_figures"]

# (output index, input index, label, output unit scale, unit)
_FIG9_CHANNELS = (
    (0, 0, r"$\psi_e/\psi_c$", RAD2DEG, "deg"),
    (1, 0, r"$\psi_{INS}/\psi_c$", RAD2DEG, "deg"),
    (2, 0, r"$z_{INS}/\psi_c$", 1.0, "m"),
    (5, 0, r"$\beta_c/\psi_c$", RAD2DEG, "deg"),
    (5, 1, r"$\beta_c/\dot\psi_c$", RAD2DEG, "deg"),
    (4, 4, r"$Q\alpha/v_w$", 1e-3 * RAD2DEG, "kPa deg"),
)


def _save(fig: Figure, path) -> pathlib.Path:
    from .._io import save_figure

    fig.tight_layout()
    return save_figure(fig, pathlib.Path(path), dpi=110)


def _mag(sys, omega):
    r = sys(1j * omega)
    return np.abs(np.asarray(r))


def fig9_bode(mission, t, weights, K_base, K_tuned, path, omega=None, bending_filters: bool = True):
    """Fig. 9: closed-loop magnitudes ``|e_i/d'_j|`` of baseline and tuned gains with the bounds ``|W_out,i^-1|``.

    Inputs scaled by ``W_in``; outputs in deg, m or kPa deg per unit scaled input, in the design
    plant the gains were tuned on.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    weights : vegasim.design.DesignWeights
        The weights of the design.
    K_base : array_like
        Baseline gains ``(Kp, Kd, Kz, Kzd)`` (rad/rad, rad/(rad/s), rad/m, rad/(m/s)).
    K_tuned : array_like
        Tuned gains (same units).
    path : path-like
        The PNG written.
    omega : numpy.ndarray, optional
        Frequencies [rad/s]; default 600 points over 1e-3..1e3 rad/s.
    bending_filters : bool
        The baseline's H3 H4 at the TVC command in the plant (``vega tune`` without
        ``--no-bending-filters``).

    Returns
    -------
    pathlib.Path
        The file written.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 9.
    """
    return _save(fig9_figure(mission, t, weights, K_base, K_tuned, omega, bending_filters), path)


def fig9_figure(mission, t, weights, K_base, K_tuned, omega=None, bending_filters: bool = True) -> Figure:
    """The Figure of :func:`fig9_bode` (not saved); arguments as :func:`fig9_bode` without ``path``.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    weights : vegasim.design.DesignWeights
        The weights of the design.
    K_base : array_like
        Baseline gains ``(Kp, Kd, Kz, Kzd)``.
    K_tuned : array_like
        Tuned gains.
    omega : numpy.ndarray, optional
        Frequencies [rad/s].
    bending_filters : bool
        The baseline's H3 H4 in the plant.

    Returns
    -------
    matplotlib.figure.Figure
    """

    from synthesis import lft_lower
    from synthesis.weights import diag

    from ..design import baseline_filters, baseline_h1, unweighted_plant, with_h1
    from ..plant import operating_point

    om = np.logspace(-3, 3, 600) if omega is None else omega
    # the design plant of the tuning (tune_point's filters): with the baseline's H3 H4 at the TVC command
    P = unweighted_plant(mission, t, filters=baseline_filters(mission, t) if bending_filters else None)
    Win = diag(*weights.input_weights(), np.eye(1))
    import control

    # the gains act through the baseline's fixed H1 (as tune_point)
    Pin = with_h1(control.series(Win, P), baseline_h1(mission, t))
    qa = float(mission.qalpha_max(operating_point(mission, t).mach))
    Wout = weights.output_weights(qa)
    fig = Figure(figsize=(12, 6.5))
    axes = fig.subplots(2, 3, sharex=True)
    for ax, (i, j, lab, sc, unit) in zip(axes.ravel(), _FIG9_CHANNELS):
        for K, style, name in ((K_base, "k-", "baseline"), (K_tuned, "m--", "structured H-inf")):
            cl = lft_lower(Pin, np.asarray(K, float).reshape(1, 4), 4, 1)
            H = cl[i, j]
            ax.semilogx(om, 20 * np.log10(sc * _mag(H, om) + 1e-300), style, label=name)
        wi = Wout[i]
        inv = 1.0 / _mag(wi.ss(), om)
        ax.semilogx(om, 20 * np.log10(sc * inv), "r-.", label=r"$|W^{-1}|$")
        ax.set_title(lab)
        ax.set_ylabel(f"magnitude [dB]\n(output in {unit} per unit input)", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel(r"$\omega$ [rad/s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Fig. 9: closed-loop channels at t = {t:g} s (inputs scaled by $W_{{in}}$)")
    return fig


def fig12_gains(schedules: dict, path):
    """Fig. 12: the gains of several schedules versus time.

    Parameters
    ----------
    schedules : dict
        ``{label: DataFrame with t [s], Kp, Kd, Kz, Kzd}`` (at most four are styled).
    path : path-like
        The PNG written.

    Returns
    -------
    pathlib.Path
        The file written.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 12.
    """

    units = {"Kp": "rad/rad", "Kd": "rad/(rad/s)", "Kz": "rad/m", "Kzd": "rad/(m/s)"}
    styles = ["k-", "m--o", "g-x", "b:"]
    fig = Figure(figsize=(10, 6.5))
    axes = fig.subplots(2, 2, sharex=True)
    for ax, g in zip(axes.ravel(), ("Kp", "Kd", "Kz", "Kzd")):
        for (lab, df), st in zip(schedules.items(), styles):
            ax.plot(df["t"], df[g], st, label=lab, ms=4)
        ax.set_title(g)
        ax.set_ylabel(f"{g} [{units[g]}]")
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Fig. 12: rigid-body gains versus time")
    return _save(fig, path)


def fig13_kzd(mission, t, point, path, multiples=(1.0, 1.5, 2.0, 3.0, 4.0), omega=None, label=None):
    """Fig. 13: Qalpha/v_w magnitude and the LF/HF gain margins versus ``Kzd`` multiples at ``t``.

    The Qalpha response is that of the rigid design plant (no bending filters in the plant)
    closed by the whole law of ``point`` (H1, H3, H4 included); the margins are those of
    :func:`vegasim.analysis.point_margins` (both bending modes, exact delay), the same numbers as
    ``vega margins``.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    point : vegasim.controller.ControllerPoint
        The design's law (gains and the filters it is flown with).
    path : path-like
        The PNG written.
    multiples : sequence of float
        Factors applied to ``Kzd``.
    omega : numpy.ndarray, optional
        Frequencies [rad/s]; default 500 points over 1e-3..1e2 rad/s.
    label : str, optional
        The design's name, for the title.

    Returns
    -------
    pandas.DataFrame
        ``multiple, Kzd`` [rad/(m/s)], ``lf_gm_db`` [dB], ``hf_gm_db`` [dB], ``dm_s`` [s].

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 13 (there 3x Kzd costs 2.5 dB of LF-GM at
    t = 50 s).
    """
    import dataclasses

    import pandas as pd

    from synthesis import lft_lower

    from ..analysis import point_margins
    from ..controller import control_law
    from ..design import unweighted_plant

    om = np.logspace(-3, 2, 500) if omega is None else omega
    P = unweighted_plant(mission, t)
    rows = []
    fig = Figure(figsize=(11, 4.2))
    a1, a2 = fig.subplots(1, 2)
    cmap = matplotlib.colormaps["viridis"]
    for n, mlt in enumerate(multiples):
        pm = dataclasses.replace(point, Kzd=point.Kzd * mlt)
        cl = lft_lower(P, control_law(pm), 4, 1)
        H = cl[4, 4]  # Qalpha / v_w [Pa rad per m/s]
        a1.semilogx(om, 20 * np.log10(_mag(H, om) * RAD2DEG * 1e-3), color=cmap(n / max(1, len(multiples) - 1)),
                    label=f"{mlt:g} x Kzd")
        mg = point_margins(mission, t, pm).rigid
        rows.append({"multiple": mlt, "Kzd": pm.Kzd, "lf_gm_db": mg.lf_gm_db, "hf_gm_db": mg.hf_gm_db,
                     "dm_s": mg.dm_s})
    tab = pd.DataFrame(rows)
    a1.set_xlabel(r"$\omega$ [rad/s]")
    a1.set_ylabel("$|Q\\alpha/v_w|$ [dB]\n(kPa deg per m/s of wind)")
    a1.set_title(rf"$Q\alpha$ wind response, t = {t:g} s")
    a1.grid(True, which="both", alpha=0.3)
    a1.legend(fontsize=8)
    a2.plot(tab["multiple"], np.abs(tab["lf_gm_db"]), "b-o", label="LF-GM (gain reduction to instability)")
    a2.plot(tab["multiple"], np.abs(tab["hf_gm_db"]), "r-s", label="|HF-GM| (gain increase to instability)")
    a2.set_xlabel(f"Kzd / Kzd(design), Kzd(design) = {point.Kzd:.3g} rad/(m/s)")
    a2.set_ylabel("gain margin [dB] (flexible loop, exact delay)")
    a2.set_title("gain margins versus Kzd")
    a2.grid(True, alpha=0.3)
    a2.legend(fontsize=8)
    fig.suptitle("Fig. 13: effect of Kzd" + (f" ({label} design)" if label else ""))
    _save(fig, path)
    return tab


def design_figures(result, out, siblings=None) -> tuple[list[pathlib.Path], pd.DataFrame | None]:
    """The figures of a schedule design (:func:`vegasim.design.tune_design`) in the folder ``out``.

    Legacy: Fig. 9 (``fig9_bode.png``) at the anchor point. Wind designs: Fig. 12
    (``fig12_gains.png``: the gains of the baseline, of this design and of the other designs whose
    ``gains.csv`` lie in ``siblings/<design>/``) and Fig. 13 (``fig13_kzd.png`` and its table
    ``fig13_margins.csv``).

    Parameters
    ----------
    result : vegasim.design.DesignResult
        The design (:func:`vegasim.design.tune_design`).
    out : path-like
        Output folder (exists).
    siblings : path-like, optional
        The folder holding the other designs' folders (default ``out``'s parent).

    Returns
    -------
    paths : list of pathlib.Path
        The files written.
    table : pandas.DataFrame or None
        Fig. 13's margins table (wind designs), else None.
    """
    from .._io import atomic_path

    d = result.inputs
    out = pathlib.Path(out)
    siblings = out.parent if siblings is None else pathlib.Path(siblings)
    tf = d.anchor
    df = result.table
    Kt = df.loc[df["t"] == tf, ["Kp", "Kd", "Kz", "Kzd"]].to_numpy().ravel()
    if d.wind is None:
        return [fig9_bode(d.mission, tf, result.weights[tf], d.K_baseline[tf], Kt, out / "fig9_bode.png",
                          bending_filters=d.bending_filters)], None
    scheds = {"baseline": d.baseline}
    leg = siblings / "legacy" / "gains.csv"
    if leg.is_file():
        scheds["legacy H-inf"] = pd.read_csv(leg, comment="#")
    for other in ("wind-moderate", "wind-severe"):
        f = siblings / other / "gains.csv"
        if other != d.design and f.is_file():
            scheds[other] = pd.read_csv(f, comment="#")
    scheds[d.design] = df
    paths = [fig12_gains(scheds, out / "fig12_gains.png")]
    pt = [p for p in result.schedule.points if p.t == tf][0]
    tab = fig13_kzd(d.mission, tf, pt, out / "fig13_kzd.png", label=d.design)
    paths.append(out / "fig13_kzd.png")
    with atomic_path(out / "fig13_margins.csv") as tmp:
        tab.to_csv(tmp, index=False, float_format="%.6g")
    paths.append(out / "fig13_margins.csv")
    return paths, tab
