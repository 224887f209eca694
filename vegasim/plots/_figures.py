"""The paper's mission figures for a mission: Fig. 2 (mission parameters) and Fig. 3
(attitude-channel Bode at the design points and pole migration).

Plotting only: the numbers come from :func:`vegasim.plant.nominal_trajectory`,
:func:`vegasim.plant.operating_point` and :func:`vegasim.plant.linearise`. Units on the axes.
"""
from __future__ import annotations

import pathlib

import numpy as np
from matplotlib.figure import Figure

from ..mission import Mission
from ..plant import linearise, nominal_trajectory, operating_point

__all__ = ["fig2_mission", "fig3_launcher", "write_all"]


def fig2_mission(mission: Mission) -> Figure:
    """Fig. 2: (a) Mach and altitude versus time, (b) Q versus Mach, (c) a6 and k1 versus time.

    Parameters
    ----------
    mission : Mission
        The mission (its nominal ascent and design points).

    Returns
    -------
    matplotlib.figure.Figure
        Three panels: Mach and altitude [km] versus t [s]; Q [kPa] versus Mach with max Q and
        the design points; ``a6`` and ``k1`` [1/s^2] versus t.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 2.
    """
    tr = nominal_trajectory(mission)
    t = tr.index.to_numpy()
    fig = Figure(figsize=(15, 4.4), layout="constrained")
    ax = fig.subplots(1, 3)
    a = ax[0]
    a.plot(t, tr["mach"], color="C0", label="Mach")
    a.set_xlabel("time [s]")
    a.set_ylabel("Mach [-]", color="C0")
    b = a.twinx()
    b.plot(t, tr["h"] / 1e3, color="C3", label="altitude")
    b.set_ylabel("altitude [km]", color="C3")
    a.set_title("(a) Mach and altitude versus time")
    a.grid(True, alpha=0.4)
    lines = a.get_lines() + b.get_lines()
    a.legend(lines, [ln.get_label() for ln in lines], loc="upper left")

    ax[1].plot(tr["mach"], tr["Q"] / 1e3, color="C0")
    iq = int(tr["Q"].to_numpy().argmax())
    ax[1].plot(tr["mach"].iloc[iq], tr["Q"].iloc[iq] / 1e3, "o", color="C3",
               label=f"max Q {tr['Q'].iloc[iq] / 1e3:.1f} kPa at {t[iq]:.0f} s")
    dp = mission.design_points
    ax[1].plot(np.interp(dp, t, tr["mach"]), np.interp(dp, t, tr["Q"]) / 1e3, "k.", ms=8, label="design points")
    ax[1].set_xlabel("Mach [-]")
    ax[1].set_ylabel("dynamic pressure Q [kPa]")
    ax[1].set_title("(b) dynamic pressure versus Mach")
    ax[1].grid(True, alpha=0.4)
    ax[1].legend()

    ts = np.arange(1.0, t[-1], 1.0)
    ops = [operating_point(mission, x, modes=0) for x in ts]
    ax[2].plot(ts, [o.a6 for o in ops], color="C0", label="a6 = N_alpha l_cp / I_yy")
    ax[2].plot(ts, [o.k1 for o in ops], color="C2", label="k1 = -T l_cg / I_yy")
    ax[2].axhline(0, color="k", lw=0.6)
    for x in dp:
        ax[2].axvline(x, color="0.8", lw=0.6, zorder=0)
    ax[2].set_xlabel("time [s]")
    ax[2].set_ylabel("a6, k1 [1/s$^2$]")
    ax[2].set_title("(c) rigid-body rotational parameters")
    ax[2].grid(True, alpha=0.4)
    ax[2].legend()
    fig.suptitle(f"Mission {mission.name}: nominal ascent (Fig. 2)")
    return fig


def fig3_launcher(mission: Mission, modes: int = 2) -> Figure:
    """Fig. 3: (a) Bode of the attitude channel psi_ins/beta at the design points, (b) pole migration.

    Parameters
    ----------
    mission : Mission
        The mission.
    modes : int
        Number of bending modes in the linear model.

    Returns
    -------
    matplotlib.figure.Figure
        Magnitude [dB] and phase [deg] of ``psi_ins/beta`` over 0.1-200 rad/s at each design
        point, the poles [1/s, rad/s] with ``modes`` bending modes, and the rigid-body poles near
        the origin.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 3.
    """
    dp = mission.design_points
    w = np.logspace(-1, 2.3, 2000)
    fig = Figure(figsize=(14, 6.0), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=[1.25, 1])
    am, ap = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[1, 0])
    apz = fig.add_subplot(gs[0, 1])
    ins = fig.add_subplot(gs[1, 1])  # the rigid-body poles near the origin, in axes of their own
    cmap = __import__("matplotlib").colormaps["viridis"]
    for i, t in enumerate(dp):
        G = linearise(mission, t, modes=modes)
        H = G[G.output_labels.index("psi_ins"), G.input_labels.index("beta")]
        resp = H(1j * w)
        c = cmap(i / max(len(dp) - 1, 1))
        am.semilogx(w, 20 * np.log10(np.abs(resp)), color=c, label=f"t = {t:g} s")
        ap.semilogx(w, np.degrees(np.unwrap(np.angle(resp))), color=c)
        poles = np.linalg.eigvals(G.A)
        apz.plot(poles.real, poles.imag, "x", color=c, ms=7, mew=1.5)
    am.set_ylabel("|psi_ins / beta| [dB]")
    am.set_title(f"(a) attitude channel, {modes} bending modes")
    am.grid(True, which="both", alpha=0.4)
    am.legend(ncol=3, fontsize=8)
    ap.set_xlabel("frequency [rad/s]")
    ap.set_ylabel("phase [deg]")
    ap.grid(True, which="both", alpha=0.4)
    apz.axvline(0, color="k", lw=0.6)
    apz.set_xlabel("real part [1/s]")
    apz.set_ylabel("imaginary part [rad/s]")
    apz.set_title(f"(b) pole migration, {modes} bending modes (colour: time, as in (a))")
    apz.grid(True, alpha=0.4)
    for i, t in enumerate(dp):
        p = np.linalg.eigvals(linearise(mission, t, modes=0).A)
        ins.plot(p.real, p.imag, "x", color=cmap(i / max(len(dp) - 1, 1)), ms=7, mew=1.5)
    ins.axvline(0, color="k", lw=0.6)
    ins.axhline(0, color="k", lw=0.4)
    ins.set_ylim(-0.5, 0.5)
    ins.set_xlabel("real part [1/s]")
    ins.set_ylabel("imaginary part [rad/s]")
    ins.set_title("(c) rigid-body poles (no bending), zoom on the origin")
    ins.grid(True, alpha=0.4)
    fig.suptitle(f"Mission {mission.name}: launcher model at the design points (Fig. 3)")
    return fig


def write_all(mission: Mission, out: pathlib.Path) -> list[pathlib.Path]:
    """Write Fig. 2 and Fig. 3 as PNGs, atomically.

    Parameters
    ----------
    mission : Mission
        The mission.
    out : path-like
        The output folder.

    Returns
    -------
    list of pathlib.Path
        ``fig2_mission.png`` and ``fig3_launcher.png`` in ``out``.
    """
    from .._io import save_figure

    out = pathlib.Path(out)
    paths = []
    for name, fig in (("fig2_mission.png", fig2_mission(mission)), ("fig3_launcher.png", fig3_launcher(mission))):
        paths.append(save_figure(fig, out / name, dpi=130))
    return paths
