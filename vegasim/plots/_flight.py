"""The figures of one nonlinear flight: Qalpha versus Mach against the envelope (paper Fig. 10)
and the TVC deflection versus time.

Plotting only: the flight comes from :func:`vegasim.sim.simulate` (its history, in SI units and
radians); the axes read in kPa deg, deg and s. :meth:`vegasim.sim.FlightResult.plot` forwards here.
"""
from __future__ import annotations

import math

import numpy as np

from typing import TYPE_CHECKING

from ..mission import Mission, load_mission

if TYPE_CHECKING:  # pragma: no cover
    from ..sim import FlightResult

__all__ = ["plot_flight"]


def plot_flight(result: FlightResult, mission: Mission | None = None):
    """The paper's Fig. 10 (Qalpha [kPa deg] versus Mach, with the envelope) and beta [deg] versus t.

    Parameters
    ----------
    result : vegasim.sim.FlightResult
        A flight with its history.
    mission : Mission, optional
        The mission (its Qalpha envelope and deflection limit); default the one named in
        ``result.options`` (``vv05-like`` if none).

    Returns
    -------
    fig_qalpha : matplotlib.figure.Figure
        Qalpha [kPa deg] versus Mach with the +-envelope.
    fig_beta : matplotlib.figure.Figure
        beta and beta_c [deg] versus t [s] with the deflection limit, and their difference.

    Raises
    ------
    ValueError
        The result kept no history.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 10.
    """
    from matplotlib.figure import Figure

    if result.history is None:
        raise ValueError("this result kept no history (run_batch(..., keep_history=True))")
    h = result.history
    m = mission if mission is not None else load_mission(result.options.get("mission", "vv05-like"))
    k = 180.0 / math.pi / 1e3  # Pa rad -> kPa deg
    f1 = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = f1.add_subplot()
    mach = np.linspace(0.0, max(float(h["mach"].max()), 1.0), 400)
    env = m.qalpha_max(mach) * k
    ax.plot(mach, env, "k--", lw=1.5, label="envelope")
    ax.plot(mach, -env, "k--", lw=1.5)
    ax.plot(h["mach"], h["Qalpha"] * k, lw=1.0, label=f"flight ({result.status})")
    ax.set_xlabel("Mach [-]")
    ax.set_ylabel(r"$Q\alpha$ [kPa deg]")
    ax.set_title(f"Qalpha versus Mach: controller {result.controller}, wind {result.wind}, seed {result.seed}",
                 fontsize="small")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    f2 = Figure(figsize=(6.4, 5.4), layout="constrained")
    ax, ae = f2.subplots(2, 1, sharex=True, height_ratios=[2.2, 1])
    bmax = math.degrees(m.value("tvc", "max_deflection"))
    t = h["t"].to_numpy()
    beta, beta_c = np.degrees(h["beta"].to_numpy()), np.degrees(h["beta_c"].to_numpy())
    # beta follows beta_c within a fraction of a degree: distinct colours and styles, and the
    # difference in its own panel, where it can be read
    ax.plot(t, beta, color="C0", lw=2.4, alpha=0.45, label=r"$\beta$ (actuator)")  # wide, pale, below
    ax.plot(t, beta_c, color="C3", ls="--", lw=0.8, label=r"$\beta_c$ (command)")  # thin, dashed, on top
    for s_ in (1, -1):
        ax.axhline(s_ * bmax, color="k", ls=":", lw=1.2, label=f"deflection limit +-{bmax:.2g} deg" if s_ > 0 else None)
    ax.set_ylim(-1.15 * bmax, 1.15 * bmax)
    ax.set_ylabel(r"$\beta$ [deg]")
    ax.grid(True, alpha=0.3)
    # the legend above the axes: it can hide neither the limits nor the signals
    ax.legend(fontsize="small", loc="lower left", bbox_to_anchor=(0.0, 1.02), ncol=3, frameon=False,
              borderaxespad=0.0)
    ax.set_title(f"TVC deflection: controller {result.controller}, wind {result.wind}", fontsize="small", pad=22)
    ae.plot(t, beta - beta_c, color="C2", lw=0.8)
    ae.axhline(0.0, color="k", lw=0.5)
    ae.set_xlabel("t [s]")
    ae.set_ylabel(r"$\beta - \beta_c$ [deg]")
    ae.grid(True, alpha=0.3)
    return f1, f2

