"""The figure of the named design wind profiles and the envelopes they are built on.

Plotting only: the profiles and envelopes come from :mod:`vegasim.environment.wind` (the eq. 35
build-up envelope of paper Sec. 4.1.2, the launch-site envelope ``max(eq. 35, QBO)``, the
named design profiles of :data:`vegasim.environment.DESIGN_PROFILES`); altitude in km, speed in
m/s on the axes.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

from ..environment.wind import buildup_profile
from ..environment.wind._spec import _design_profiles

__all__ = ["plot_wind_profiles"]


def plot_wind_profiles(ax: "Axes | None" = None, h_max: float = 30000.0) -> "Axes":
    """Plot altitude [km] versus speed [m/s] of the named design profiles and their envelopes.

    Draws each profile of :data:`vegasim.environment.DESIGN_PROFILES` on its own grid, the eq. 35
    build-up envelope (dashed) and the launch-site envelope ``max(eq. 35, QBO)`` the profiles
    reach at their named altitudes (dotted; not a percentile), see :mod:`vegasim.environment.wind`.

    Parameters
    ----------
    ax : matplotlib.axes.Axes, optional
        Axes to draw in; a new ``matplotlib.figure.Figure`` (no pyplot) is made if None.
    h_max : float
        Top of the plotted altitude range [m].

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn in.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 4.1.2, eq. 35.
    """
    from ..environment.wind import kourou_envelope

    if ax is None:
        from matplotlib.figure import Figure

        ax = Figure(figsize=(6.0, 7.0), layout="constrained").add_subplot()
    h = np.linspace(0.0, h_max, 1201)
    for prof in _design_profiles().values():
        keep = prof.altitude <= h_max
        ax.plot(prof.speed[keep], prof.altitude[keep] / 1e3, lw=1.8, label=prof.name)
    # the envelope the profiles reach at their named altitudes (eq. 35 with the QBO above)
    ax.plot(buildup_profile(h), h / 1e3, "k--", lw=1.0, label="paper eq. 35 (A = 14 m/s)")
    ax.plot(kourou_envelope(h), h / 1e3, "k:", lw=1.5, label="envelope max(eq. 35, QBO): not a percentile")
    ax.set_xlabel("wind speed [m/s]")
    ax.set_ylabel("altitude [km]")
    ax.set_ylim(0.0, h_max / 1e3)
    ax.set_xlim(left=0.0)
    ax.set_title("Design wind profiles (public method and data, not measured)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="x-small", loc="upper right")
    return ax

