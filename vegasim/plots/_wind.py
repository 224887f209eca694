"""Wind models for the yaw-plane ascent: MIL-F-8785C turbulence, Dryden filter, wind profiles.

Reproduces Sec. 4.1.2 of the reference paper (eq. 34-35, see ``paper/model-notes.md`` section 7):

* :func:`turbulence_sigma`, :func:`turbulence_scale_length` -- MIL-F-8785C (MIL-HDBK-1797)
  turbulence intensity and scale length versus altitude;
* :func:`dryden_filter` -- the first-order Dryden shaping filter of eq. 34;
* :func:`buildup_profile` -- the build-up wind envelope of eq. 35;
* :class:`WindProfile` -- a tabulated steady wind speed versus altitude (CSV loadable);
* :data:`DESIGN_PROFILES` -- named design profiles (NASA synthetic-profile method on a VEGA
  launch-site envelope, public sources; built in :mod:`vegasim.design_wind`);
* :class:`Wind`, :func:`make_wind` -- steady profile plus Dryden turbulence sampled along a flight.

Units
-----
SI everywhere in the API: altitude ``h`` in m, speeds in m/s, time in s. The MIL-F-8785C tables
and formulas are stated in ft and ft/s (and W20 in kt); they are converted on load, the constants
below named ``*_FT`` / ``*_FTPS`` / ``*_KT`` are the only non-SI numbers in this module.
``h`` is the height above ground (the launch pad is taken at ground level); the MIL low-altitude
model is defined in height above ground level.

Turbulence component
--------------------
The yaw-plane wind input ``v_w`` is a lateral (cross-track) component, so the *lateral* MIL
component ``v`` is modelled: ``sigma_v``, ``L_v``. Above 2000 ft MIL-F-8785C takes the turbulence
isotropic (``sigma_u = sigma_v = sigma_w``, ``L = 1750 ft``), so the choice only matters below.
Note that MIL-F-8785C's Dryden *lateral* spectrum is second order; the paper (eq. 34) uses the
first-order form for the lateral channel and this module follows the paper.

Public typos
------------
A public Python port of the MIL-F-8785C low-altitude model writes ``0.00823`` instead of
``0.000823`` in ``(0.177 + 0.000823 h)`` and an exponent ``0.2`` instead of ``0.4`` in
``sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``; both are wrong (reference/public-data.md). The
correct forms are used here; a quick check is that both denominators equal 1 at h = 1000 ft, so the
low-altitude model joins ``sigma_v = sigma_w`` and ``L_v = 1000 ft`` there.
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

    Draws each profile of :data:`DESIGN_PROFILES` on its own grid, the eq. 35 build-up envelope
    (dashed), the launch-site background ``max(eq. 35, QBO)`` (dotted) and the strong and
    moderate percentile envelopes the profiles are built on (thin grey), see
    :mod:`vegasim.design_wind`.

    Parameters
    ----------
    ax : matplotlib.axes.Axes, optional
        Axes to draw in; a new ``matplotlib.figure.Figure`` (no pyplot) is made if None.
    h_max : float
        Top of the plotted altitude range [m].

    Returns
    -------
    matplotlib.axes.Axes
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

