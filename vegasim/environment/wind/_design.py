"""Design wind profiles: the synthetic-profile method, an equatorial background, named profiles.

A *synthetic design wind profile* in the sense of the NASA terrestrial-environment criteria
(NASA/TM-2008-215633 section 5, "Terrestrial Environment (Climatic) Criteria Guidelines for Use in
Aerospace Vehicle Development", and its predecessors NASA-HDBK-1001 section 2.3 and TM-4511) is a
wind-speed-versus-altitude curve built from three parts:

1. a **percentile scalar wind-speed envelope** ``U_p(h)``: the speed that is not exceeded with
   probability ``p`` at each altitude. The profile reaches it at one *reference altitude* ``H_r``
   (usually the altitude of maximum dynamic pressure, or any altitude to be checked);
2. a **wind-shear build-up envelope**: away from ``H_r`` the speed falls by the percentile
   wind-speed change across a layer of thickness ``dH = |h - H_r|``;
3. an **embedded discrete gust** of 1-cosine shape on top of the build-up.

This module implements that construction as a function of its parameters
(:func:`design_profile`), so a user can build profiles for another launch site or mission from
their own percentile tables, and an equatorial background for the VEGA launch site
(:func:`kourou_background`, :func:`kourou_envelope`) from which the named profiles of
:data:`DESIGN_PROFILES` are built (:data:`DESIGN_PROFILE_SPECS`).

Sources of every number
-----------------------
*Shear build-up law.* The percentile wind-speed change over a layer grows like the layer thickness
to the power 0.7 (G. H. Fichtl, "Small-scale wind shear definition for aerospace vehicle design",
J. Spacecraft Rockets 9, February 1972: "the wind shear for any percentile asymptotically behave[s]
like the vertical interval to the 0.7 power", in agreement with the Cape Kennedy shear data). The
build-up is ``du(dH) = excess (dH/H_b)^0.7``: it spans the speed excess of the profile over its
floor in a thickness ``H_b``; or, given a percentile shear ``du_1km`` for a 1 km layer (the form
the NASA tables give), ``du(dH) = du_1km (dH/1 km)^0.7``.

*Gust shape.* 1-cosine, as the MIL-F-8785C discrete gust (the MathWorks *Discrete Wind Gust
Model* documents the same ramp ``v_m/2 (1 - cos(pi x/d_m))`` over the build-up length ``d_m``);
here the full 1-cosine bump (rise over ``d_m = lambda/2`` and fall back over the next ``d_m``) as
embedded in the NASA synthetic profile.

*Gust amplitude*: **a parameter**, not a checked statistic: 9 m/s for the ``strong`` profiles,
half of it for the ``moderate`` ones (:data:`PROFILE_LEVELS`). 9 m/s is the embedded-gust amplitude
quoted for the NASA synthetic design profile (NASA/TM-2008-215633 section 5.3; NASA-HDBK-1001
section 2.3), but the handbook's own pages could not be retrieved, so the number is not verified
against it; a user checks it against the PDF or sets their own.

*Gust wavelength*: swept. MIL-F-8785C asks for the discrete gust to be tuned to the vehicle's
frequencies; a gust of altitude wavelength ``lambda`` crossed at vertical speed ``V_z`` excites
``omega = 2 pi V_z / lambda``, so 100-1100 m spans the rigid attitude loop (2-3 rad/s) and both
bending modes (20-60 rad/s) of the bundled ascent. Each named profile keeps the wavelength that
gave the largest Qalpha peak of the nominal baseline flight in the sweep of
:func:`vegasim.sim.gust_wavelength_sweep` (run by ``missions/winds/make_profiles.py --sweep``;
the numbers are in ``docs/winds.md``). The former default ``2 L = 1066.8 m`` (twice the MIL-F-8785C
scale length 1750 ft) is :data:`GUST_WAVELENGTH`.

*Equatorial background* (:func:`kourou_background`). No public percentile climatology of the
upper winds over Kourou was found (CNES describes its radiosonde and Jimsphere measurements,
I. Donet, AMS 13th Conf. on Applied Climatology / 10th ARAM, 2002, without statistics). What is
public and specific to the VEGA launch site is the reference paper's wind model (Sec. 4.1.2): the
eq. 35 build-up envelope (A = 14 m/s, H_l = 2000 m, H_u = 2500 m, H_f = 20 km) plus Dryden
turbulence weighted by ``sigma_w = 3`` ("99.7 % of the wind levels"), which the authors fitted so
that 1000 samples cover four measured VEGA launch-site winds. The eq. 35 envelope stops at 20 km
("the altitude range where the wind disturbance plays the most significant role"); above it the
equatorial stratosphere carries the quasi-biennial oscillation (QBO), whose amplitude is "about
20 m s^-1 near 30 hPa" (R. Swinbank, A. O'Neill, "Quasi-biennial and semi-annual oscillations
in equatorial wind fields constructed by data assimilation", Geophys. Res. Lett. 21 (1994),
doi:10.1029/94GL01743). That amplitude is reached here at the US76 altitude of 30 hPa (23.9 km)
and held above (the tropical QBO amplitude "has a maximum at a height of 25 to 30 km": "A note on
the variation with height of the quasi-biennial oscillation", rocketsonde study); below 20 km
the QBO "becomes less evident" (B. G. Williams, climate notes, "Quasi-Biennial Oscillation", a
web page: the weakest source here), so it tapers (1-cosine) from its full amplitude at 30 hPa to
zero at 20 km. The background is the larger of the two, ``max(eq. 35, QBO)``, taken in one
direction (a worst-case alignment in the yaw plane, as for a scalar design profile).

*Envelope* (:func:`kourou_envelope`): the background itself, labelled as what it is: the paper's
eq. 35 envelope (fitted by its authors to four measured VEGA launch-site winds, **not** a
percentile of a climatology) with the QBO above 20 km. No public percentile statistic of the
Kourou upper winds was found; the former "percentile envelope" (the background plus 3 sigma of
the MIL-F-8785C turbulence RMS, an aircraft statistic, with 3 the paper's noise weight, not a
percentile) is gone, and the turbulence enters once, as the ``+LEVEL`` of a wind specification.

*Build-up* (:class:`DesignWindSpec`): the profile rises from calm to the envelope at its named
altitude ``H_r`` over ``H_b`` = 2500 m (the paper's eq. 35 trailing-edge thickness ``H_u``) by
the 0.7 law, falls back to calm over the same thickness above, and carries the gust at ``H_r``.
Outside ``H_r +- H_b`` the profile is calm, so its Qalpha peak falls at its named altitude
(checked by ``tests/test_design_wind.py`` on the bundled ascent): eq. 35's own low-altitude ramp,
which loads the vehicle at 2-3 km whatever comes above, is the profile ``envelope-eq35``.

Units: SI (m, m/s) everywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Union

import numpy as np
from numpy.typing import ArrayLike

from .._atmosphere import us76
from ._profile import FT, WindError, WindProfile, buildup_profile
from ._turbulence import L_HIGH_FT

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = [
    "SHEAR_EXPONENT",
    "GUST_AMPLITUDE",
    "GUST_WAVELENGTH",
    "BUILDUP_THICKNESS",
    "QBO_AMPLITUDE",
    "QBO_PRESSURE",
    "QBO_BASE",
    "PROFILE_LEVELS",
    "shear_buildup",
    "one_minus_cosine_gust",
    "design_profile",
    "qbo_wind",
    "kourou_background",
    "kourou_envelope",
    "GUST_SWEEP",
    "DesignWindSpec",
    "DESIGN_PROFILE_SPECS",
    "DESIGN_PROFILES",
    "design_profiles_table",
]

#: Exponent of the shear build-up law ``du ~ dH^0.7`` (Fichtl 1972).
SHEAR_EXPONENT = 0.7
#: Embedded-gust amplitude [m/s] of the ``strong`` profiles: a parameter (the NASA synthetic-profile
#: value as quoted, not verified: see the module notes).
GUST_AMPLITUDE = 9.0
#: Former default gust wavelength [m]: build-up length = MIL-F-8785C scale length 1750 ft; the
#: named profiles keep their swept worst case instead.
GUST_WAVELENGTH = 2.0 * L_HIGH_FT * FT
#: Gust wavelengths [m] of the sweep (V_z/omega across the rigid loop and both bending modes).
GUST_SWEEP = (100.0, 140.0, 200.0, 280.0, 400.0, 560.0, 800.0, 1100.0)
#: Default build-up thickness [m]: the paper's eq. 35 trailing-edge thickness H_u (fitted to
#: measured VEGA launch-site winds).
BUILDUP_THICKNESS = 2500.0
#: QBO amplitude [m/s] near 30 hPa (Swinbank and O'Neill 1994).
QBO_AMPLITUDE = 20.0
#: Pressure [Pa] of the QBO amplitude maximum quoted above (30 hPa).
QBO_PRESSURE = 3000.0
#: Altitude [m] below which the QBO "becomes less evident": the foot of the taper.
QBO_BASE = 20000.0
#: Profile level -> its gust amplitude [m/s] (parameters: see the module notes).
PROFILE_LEVELS: dict[str, float] = {"strong": GUST_AMPLITUDE, "moderate": 0.5 * GUST_AMPLITUDE}

#: Altitude grid [m] of the bundled profiles: 0-30 km in 25 m steps (a 1 km gust spans 43 points).
DEFAULT_GRID = np.linspace(0.0, 30000.0, 1201)

Curve = Union[float, Callable[[np.ndarray], ArrayLike], WindProfile]


def _finite(name: str, value: float, *, lo: float | None = None, strict: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise WindError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise WindError(f"{name} must be finite, got {value!r}")
    if lo is not None and (x <= lo if strict else x < lo):
        raise WindError(f"{name} must be {'>' if strict else '>='} {lo:g}, got {value!r}")
    return x


def _curve(name: str, c: Curve) -> Callable[[np.ndarray], np.ndarray]:
    if isinstance(c, (int, float)):
        v = _finite(name, c)
        return lambda h: np.full_like(np.asarray(h, dtype=float), v)
    if callable(c):
        return lambda h: np.asarray(c(np.asarray(h, dtype=float)), dtype=float)
    raise WindError(f"{name} must be a number, a WindProfile or a callable h -> speed, got {c!r}")


# --------------------------------------------------------------------------------------------
# The three parts of a synthetic profile
# --------------------------------------------------------------------------------------------


def shear_buildup(
    dh: ArrayLike,
    *,
    excess: float | None = None,
    thickness: float | None = None,
    shear_1km: float | None = None,
    exponent: float = SHEAR_EXPONENT,
) -> np.ndarray:
    """Percentile wind-speed change across a layer of thickness ``dh`` [m/s].

    Give either ``excess`` and ``thickness`` (``du = excess (|dh|/thickness)^exponent``: the
    build-up spans ``excess`` in ``thickness``) or ``shear_1km``
    (``du = shear_1km (|dh|/1000 m)^exponent``, the percentile change over a 1 km layer).

    Parameters
    ----------
    dh : array_like
        Layer thickness [m] (the sign is ignored).
    excess : float, optional
        Speed change [m/s] across ``thickness``.
    thickness : float, optional
        Build-up thickness [m], > 0.
    shear_1km : float, optional
        Speed change [m/s] across a 1 km layer, >= 0.
    exponent : float, optional
        Power of the law, in (0, 1]; 0.7 after Fichtl (1972).

    Returns
    -------
    numpy.ndarray
        ``du`` [m/s], shape of ``dh``.

    Raises
    ------
    WindError
        If both forms or neither is given, or a parameter is out of its range (the message
        names it).

    References
    ----------
    G. H. Fichtl, "Small-scale wind shear definition for aerospace vehicle design",
    J. Spacecraft Rockets 9, 1972.
    """
    p = _finite("exponent", exponent, lo=0.0, strict=True)
    if p > 1.0:
        raise WindError(f"exponent must be in (0, 1], got {exponent!r}")
    x = np.abs(np.asarray(dh, dtype=float))
    if shear_1km is not None:
        if excess is not None or thickness is not None:
            raise WindError("give either shear_1km or excess and thickness, not both")
        return _finite("shear_1km", shear_1km, lo=0.0) * (x / 1000.0) ** p
    if excess is None or thickness is None:
        raise WindError("shear_buildup needs excess and thickness, or shear_1km")
    e = _finite("excess", excess, lo=0.0)
    hb = _finite("thickness", thickness, lo=0.0, strict=True)
    return e * (x / hb) ** p


def one_minus_cosine_gust(
    h: ArrayLike, amplitude: float, wavelength: float, altitude: float
) -> np.ndarray:
    """Discrete 1-cosine gust of peak ``amplitude`` centred at ``altitude`` [m/s].

    ``g(h) = amplitude/2 [1 - cos(2 pi x/wavelength)]`` with ``x = h - altitude + wavelength/2``
    for ``0 <= x <= wavelength``, zero outside: it rises over ``d_m = wavelength/2`` (the
    MIL-F-8785C ramp ``v_m/2 (1 - cos(pi x/d_m))``), peaks at ``altitude`` and falls back to 0.

    Parameters
    ----------
    h : array_like
        Altitude [m].
    amplitude : float
        Peak gust speed [m/s], >= 0.
    wavelength : float
        Full length of the gust [m], > 0.
    altitude : float
        Altitude of the gust peak [m].

    Returns
    -------
    numpy.ndarray
        Gust speed [m/s], shape of ``h``.

    Raises
    ------
    WindError
        If a parameter is not finite or out of its range (the message names it).
    """
    a = _finite("gust_amplitude", amplitude, lo=0.0)
    lam = _finite("gust_wavelength", wavelength, lo=0.0, strict=True)
    h0 = _finite("gust_altitude", altitude)
    x = np.asarray(h, dtype=float) - h0 + 0.5 * lam
    inside = (x >= 0.0) & (x <= lam)
    return np.where(inside, 0.5 * a * (1.0 - np.cos(2.0 * np.pi * x / lam)), 0.0)


def design_profile(
    name: str,
    envelope: Curve,
    peak_altitude: float,
    *,
    floor: Curve = 0.0,
    buildup: float | tuple[float, float] = BUILDUP_THICKNESS,
    shear_1km: float | None = None,
    shear_exponent: float = SHEAR_EXPONENT,
    gust_amplitude: float = GUST_AMPLITUDE,
    gust_wavelength: float = GUST_WAVELENGTH,
    gust_altitude: float | None = None,
    altitude: ArrayLike | None = None,
    source: str = "",
) -> WindProfile:
    """Build a synthetic design wind profile (percentile envelope, shear build-up, 1-cos gust).

    ::

        U_r  = envelope(H_r)
        b(h) = floor(h) + (U_r - floor(H_r)) (1 - min(1, (|h - H_r|/H_b)^p))   (buildup H_b)
             = U_r - shear_1km (|h - H_r|/1000 m)^p                           (shear_1km)
        v(h) = min(envelope(h), max(floor(h), b(h))) + gust(h)

    with ``p`` the shear exponent (:func:`shear_buildup`) and ``gust`` the 1-cosine gust
    (:func:`one_minus_cosine_gust`). With a build-up thickness, the excess of the profile over
    its floor decays by the build-up law and vanishes at ``H_r -/+ H_b``, where the profile joins
    the floor continuously (on a constant floor the speed change across ``dH`` is exactly
    ``shear_buildup(dH, excess=U_r - floor, thickness=H_b)``). Without the gust the profile
    touches the envelope at ``H_r``, never exceeds it, and (for ``envelope >= floor``) never
    falls below the floor.

    Parameters
    ----------
    name : str
        Profile name.
    envelope : float, WindProfile or callable
        Percentile scalar wind-speed envelope ``U_p(h)`` [m/s] (the percentile is chosen by the
        envelope given, e.g. :func:`kourou_envelope` with its ``level``, or a handbook table
        loaded as a :class:`~vegasim.environment.WindProfile`).
    peak_altitude : float
        Reference altitude ``H_r`` [m], where the profile reaches the envelope (top of the shear
        build-up). Typically the altitude of maximum dynamic pressure of the mission, or any
        altitude to be checked: it is a parameter, never derived here.
    floor : float, WindProfile or callable, optional
        Lower bound of the build-up [m/s] (a background or lower-percentile profile); default 0.
    buildup : float or (float, float), optional
        Build-up thickness [m] below and above ``H_r`` (one value for both): the build-up falls
        from ``U_r`` to ``floor(H_r)`` across it. Ignored if ``shear_1km`` is given.
    shear_1km : float, optional
        Percentile wind-speed change across a 1 km layer [m/s] (the handbooks' tabulated
        form); overrides ``buildup``.
    shear_exponent : float, optional
        Exponent of the build-up law (0.7, Fichtl 1972).
    gust_amplitude : float, optional
        Embedded-gust peak [m/s] (default 9 m/s: see module notes).
    gust_wavelength : float, optional
        Embedded-gust full length [m] (default 1066.8 m: see module notes).
    gust_altitude : float, optional
        Altitude of the gust peak [m]; default ``peak_altitude`` (the gust sits on top of the
        build-up). A gust amplitude of 0 gives no gust.
    altitude : array_like, optional
        Output grid [m], 1-D strictly increasing; default 0-30 km in 25 m steps.
    source : str, optional
        Provenance text stored with the profile (the parameters are appended).

    Returns
    -------
    vegasim.environment.WindProfile
        The profile on the grid (speeds rounded to 1 mm/s for the CSV round trip).

    Raises
    ------
    WindError
        A bad parameter (the message names it), or ``envelope < floor`` at ``H_r``.
    """
    env = _curve("envelope", envelope)
    flo = _curve("floor", floor)
    h_r = _finite("peak_altitude", peak_altitude)
    h = DEFAULT_GRID if altitude is None else np.asarray(altitude, dtype=float)
    if h.ndim != 1 or h.size < 2 or not np.all(np.isfinite(h)) or np.any(np.diff(h) <= 0.0):
        raise WindError("altitude grid must be 1-D, finite and strictly increasing")
    if not h[0] <= h_r <= h[-1]:
        raise WindError(f"peak_altitude {h_r:g} m outside the altitude grid [{h[0]:g}, {h[-1]:g}] m")
    h_g = h_r if gust_altitude is None else _finite("gust_altitude", gust_altitude)
    u_r = float(env(np.array(h_r)))
    f_r = float(flo(np.array(h_r)))
    if u_r < f_r:
        raise WindError(
            f"profile {name!r}: envelope {u_r:.3g} m/s below the floor {f_r:.3g} m/s at "
            f"peak_altitude {h_r:g} m"
        )
    below = h < h_r
    if shear_1km is not None:
        s1 = _finite("shear_1km", shear_1km, lo=0.0, strict=True)
        curve = u_r - shear_buildup(h - h_r, shear_1km=s1, exponent=shear_exponent)
        shear_txt = f"shear {s1:g} m/s per km"
    else:
        try:
            hb_lo, hb_hi = (buildup, buildup) if np.isscalar(buildup) else tuple(buildup)
        except TypeError:
            raise WindError(f"buildup must be a number or a pair (below, above), got {buildup!r}") from None
        hb_lo = _finite("buildup (below)", hb_lo, lo=0.0, strict=True)
        hb_hi = _finite("buildup (above)", hb_hi, lo=0.0, strict=True)
        # the excess over the local floor decays by the build-up law and is gone at H_r -/+ H_b,
        # so the profile joins the floor continuously there
        frac = np.minimum(
            np.where(
                below,
                shear_buildup(h - h_r, excess=1.0, thickness=hb_lo, exponent=shear_exponent),
                shear_buildup(h - h_r, excess=1.0, thickness=hb_hi, exponent=shear_exponent),
            ),
            1.0,
        )
        curve = flo(h) + (u_r - f_r) * (1.0 - frac)
        shear_txt = f"build-up {hb_lo:g}/{hb_hi:g} m below/above"
    steady = np.minimum(env(h), np.maximum(flo(h), curve))
    v = steady + one_minus_cosine_gust(h, gust_amplitude, gust_wavelength, h_g)
    desc = (
        f"synthetic design profile: envelope {u_r:.2f} m/s at H_r = {h_r:g} m, {shear_txt} "
        f"(exponent {float(shear_exponent):g}), 1-cos gust {float(gust_amplitude):g} m/s, "
        f"wavelength {float(gust_wavelength):g} m at {h_g:g} m"
    )
    return WindProfile(name, h, np.round(v, 3), f"{source}; {desc}" if source else desc)


# --------------------------------------------------------------------------------------------
# Equatorial background and envelope for the VEGA launch site
# --------------------------------------------------------------------------------------------


def _pressure_altitude(p: float) -> float:
    """US76 geometric altitude [m] of pressure ``p`` [Pa] (bisection; p decreases with z)."""
    lo, hi = 0.0, 80000.0
    for _ in range(60):  # 80 km / 2^60: far below a millimetre
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(us76(mid).p) > p else (lo, mid)
    return 0.5 * (lo + hi)


#: US76 altitude [m] of 30 hPa, where the QBO reaches its quoted amplitude (about 23.9 km).
QBO_TOP = _pressure_altitude(QBO_PRESSURE)


def qbo_wind(h: ArrayLike) -> np.ndarray:
    """Equatorial stratospheric QBO wind speed used as background above 20 km [m/s].

    0 below :data:`QBO_BASE` (20 km), a 1-cosine rise to :data:`QBO_AMPLITUDE` (20 m/s) at the
    US76 altitude of 30 hPa (:data:`QBO_TOP`, 23.9 km), held above. See the module notes for the
    sources.

    Parameters
    ----------
    h : array_like
        Altitude [m].

    Returns
    -------
    numpy.ndarray
        QBO wind speed [m/s], shape of ``h``.

    References
    ----------
    R. Swinbank, A. O'Neill, "Quasi-biennial and semi-annual oscillations in equatorial wind
    fields constructed by data assimilation", Geophys. Res. Lett. 21 (1994),
    doi:10.1029/94GL01743.
    """
    h = np.asarray(h, dtype=float)
    x = np.clip((h - QBO_BASE) / (QBO_TOP - QBO_BASE), 0.0, 1.0)
    return 0.5 * QBO_AMPLITUDE * (1.0 - np.cos(np.pi * x))


def kourou_background(h: ArrayLike) -> np.ndarray:
    """Steady background wind of the VEGA launch site: ``max(eq. 35 envelope, QBO)`` [m/s].

    Parameters
    ----------
    h : array_like
        Altitude [m].

    Returns
    -------
    numpy.ndarray
        ``max(buildup_profile(h), qbo_wind(h))`` [m/s], shape of ``h``.
    """
    return np.maximum(buildup_profile(h), qbo_wind(h))


def _check_profile_level(level: str) -> str:
    if not isinstance(level, str) or level.lower() not in PROFILE_LEVELS:
        raise WindError(f"unknown profile level {level!r}; valid levels: {', '.join(PROFILE_LEVELS)}")
    return level.lower()


def kourou_envelope(h: ArrayLike) -> np.ndarray:
    """Wind-speed envelope of the VEGA launch site [m/s]: the paper's eq. 35 with the QBO above.

    The same curve as :func:`kourou_background`: eq. 35 (A = 14 m/s, fitted by the paper's authors
    to four measured launch-site winds: not a percentile statistic) below 20 km, the equatorial
    QBO above. The named profiles reach it at their altitude.

    Parameters
    ----------
    h : array_like
        Altitude [m].

    Returns
    -------
    numpy.ndarray
        Envelope speed [m/s], shape of ``h``.
    """
    return kourou_background(h)


# --------------------------------------------------------------------------------------------
# Named profiles
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DesignWindSpec:
    """Parameters of one named design profile on the VEGA launch-site envelope.

    Parameters
    ----------
    name : str
        Profile name (used in wind specs, e.g. ``"kourou-strong-10.5km+moderate"``).
    level : {"strong", "moderate"}
        Gust level (:data:`PROFILE_LEVELS`: 9 or 4.5 m/s).
    peak_altitude : float
        Named altitude [m]: envelope reached and gust centred there.
    gust_wavelength : float
        Gust full length [m]: the worst case of the sweep (module notes).
    note : str, optional
        Why this altitude (e.g. a Mach number of the bundled ascent).
    gust_amplitude : float, optional
        Gust peak [m/s] (default: the level's, :data:`PROFILE_LEVELS`).
    buildup : float, optional
        Build-up thickness [m] below and above the peak (default :data:`BUILDUP_THICKNESS`).

    Raises
    ------
    WindError
        If the level is unknown or ``peak_altitude`` is negative or not finite.
    """

    name: str
    level: str
    peak_altitude: float
    gust_wavelength: float = GUST_WAVELENGTH
    note: str = ""
    gust_amplitude: float | None = None
    buildup: float = BUILDUP_THICKNESS

    def __post_init__(self) -> None:
        object.__setattr__(self, "level", _check_profile_level(self.level))
        _finite(f"{self.name}: peak_altitude", self.peak_altitude, lo=0.0)
        if self.gust_amplitude is None:
            object.__setattr__(self, "gust_amplitude", PROFILE_LEVELS[self.level])

    def replace(self, **changes) -> "DesignWindSpec":
        """A copy with some fields changed (e.g. ``gust_wavelength`` for a sweep).

        Parameters
        ----------
        **changes
            Field values, by name.

        Returns
        -------
        DesignWindSpec
            The copy (validated again).
        """
        import dataclasses

        return dataclasses.replace(self, **changes)

    def build(self, altitude: ArrayLike | None = None) -> WindProfile:
        """The profile (:func:`design_profile` on :func:`kourou_envelope`, calm floor).

        Parameters
        ----------
        altitude : array_like, optional
            Output grid [m]; default 0-30 km in 25 m steps.

        Returns
        -------
        vegasim.environment.WindProfile
            The named profile, its source text stating the method and the sources.
        """
        src = "\n".join(
            [
                "DESIGN wind from public methods and data (not a measured wind). " + self.note,
                "method: NASA synthetic design profile (NASA/TM-2008-215633 sec. 5.3): envelope reached at "
                "the named altitude, shear build-up from calm, embedded 1-cosine gust",
                "envelope = max(paper eq. 35: A = 14 m/s, H_l = 2000 m, H_u = 2500 m, H_f = 20 km, fitted by "
                "the paper's authors to four measured VEGA launch-site winds, not a percentile; "
                "QBO: 20 m/s at 30 hPa (Swinbank and O'Neill 1994, GRL 21, doi:10.1029/94GL01743), "
                "1-cosine taper to 0 at 20 km)",
                f"build-up: from calm to the envelope as (dH/{self.buildup:g} m)^0.7 below and above "
                "(Fichtl 1972, J. Spacecraft Rockets 9; thickness = paper eq. 35 H_u); calm outside",
                f"gust: {self.gust_amplitude:g} m/s (a parameter; level {self.level}: the NASA synthetic-profile "
                f"amplitude 9 m/s as quoted, not verified), wavelength {self.gust_wavelength:g} m (the worst "
                "case of the 100-1100 m sweep, vegasim.sim.gust_wavelength_sweep; MIL-F-8785C tunes the "
                "discrete gust to the vehicle)",
                "turbulence: none in the profile (add it once with PROFILE+LEVEL)",
                "generator: vegasim.environment.design_profile; file written by "
                "missions/winds/make_profiles.py",
            ]
        )
        return design_profile(
            self.name,
            kourou_envelope,
            self.peak_altitude,
            floor=0.0,
            buildup=self.buildup,
            gust_amplitude=self.gust_amplitude,
            gust_wavelength=self.gust_wavelength,
            altitude=altitude,
            source=src,
        )


# Named altitudes on the bundled vv05-like ascent (`vega trajectory`); the wavelengths are the worst
# cases of `python missions/winds/make_profiles.py --sweep` (docs/winds.md). Another mission picks
# its own altitudes.
_SPECS = [
    DesignWindSpec("kourou-strong-10.5km", "strong", 10500.0, 1100.0, "Build-up and gust at 10.5 km (Mach 1.5)."),
    DesignWindSpec("kourou-moderate-14km", "moderate", 14000.0, 1100.0, "Build-up and gust at 14 km (Mach 2.0)."),
    DesignWindSpec("kourou-strong-18.5km", "strong", 18500.0, 1100.0, "Build-up and gust at 18.5 km (Mach 2.6)."),
    DesignWindSpec("kourou-moderate-22km", "moderate", 22000.0, 1100.0, "Build-up and gust at 22 km (Mach 3.0)."),
]

#: The named design profiles' parameters, by name.
DESIGN_PROFILE_SPECS: dict[str, DesignWindSpec] = {s.name: s for s in _SPECS}

#: The named design profiles (0-30 km, 25 m grid), by name.
DESIGN_PROFILES: dict[str, WindProfile] = {n: s.build() for n, s in DESIGN_PROFILE_SPECS.items()}


def design_profiles_table() -> "pd.DataFrame":
    """One row per named design profile: level, gust, peak speeds, envelope and shear.

    Columns (SI): ``level``, ``gust_altitude_m``, ``gust_amplitude_mps``, ``gust_wavelength_m``,
    ``gust_peak_speed_mps`` (the profile at the gust altitude), ``max_speed_mps`` and
    ``max_speed_altitude_m`` (the largest tabulated speed), ``envelope_at_gust_mps``,
    ``background_at_gust_mps`` (0: calm outside the build-up), ``shear_1km_mps`` (the build-up's
    speed change over the 1 km below the gust),
    indexed by ``name``.

    Returns
    -------
    pandas.DataFrame
        The table above, one row per entry of :data:`DESIGN_PROFILE_SPECS`.
    """
    import pandas as pd

    rows = []
    for name, spec in DESIGN_PROFILE_SPECS.items():
        prof = DESIGN_PROFILES[name]
        env = float(kourou_envelope(spec.peak_altitude))
        bg = 0.0  # calm outside the build-up
        rows.append(
            {
                "name": name,
                "level": spec.level,
                "gust_altitude_m": spec.peak_altitude,
                "gust_amplitude_mps": spec.gust_amplitude,
                "gust_wavelength_m": spec.gust_wavelength,
                "gust_peak_speed_mps": float(prof(spec.peak_altitude)),
                "max_speed_mps": float(prof.speed.max()),
                "max_speed_altitude_m": prof.peak_altitude,
                "envelope_at_gust_mps": env,
                "background_at_gust_mps": bg,
                "shear_1km_mps": float(
                    shear_buildup(1000.0, excess=env - bg, thickness=spec.buildup)
                ),
            }
        )
    return pd.DataFrame(rows).set_index("name")
