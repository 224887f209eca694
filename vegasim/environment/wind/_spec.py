"""The wind of a flight: a steady profile plus Dryden turbulence, sampled along the trajectory.

* :class:`Wind` -- a steady profile (:class:`~vegasim.environment.WindProfile`) plus optional
  MIL-F-8785C turbulence through the first-order Dryden filter of eq. 34, scaled by a gain;
  :meth:`Wind.sample` draws the wind ``v_w(t)`` along a flight (seeded),
  :meth:`Wind.sample_components` its steady and turbulent parts (:class:`WindSample`);
* :func:`make_wind` -- a :class:`Wind` from a compact specification (``"none"``, a turbulence
  level, a profile name, ``"csv:PATH"``, ``"PROFILE+LEVEL"``, a dict), the form the commands'
  ``--wind`` option takes;
* :func:`get_profile` -- a profile by name (the named design profiles, ``"envelope-eq35"``) or
  from a CSV file.

Units: SI everywhere (altitude ``h`` in m above ground, speeds in m/s, time in s).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping, Union

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:  # pragma: no cover
    pass

from ._profile import ENVELOPE_PROFILE, WindError, WindProfile, _as_out
from ._turbulence import TURBULENCE_LEVELS, _ar1_dryden, _check_level, turbulence_scale_length, turbulence_sigma

__all__ = ["Wind", "WindSample", "WindSampler", "get_profile", "make_wind"]


def _design_profiles() -> dict[str, "WindProfile"]:
    from ._design import DESIGN_PROFILES

    return DESIGN_PROFILES


def _profile_names() -> list[str]:
    return [*_design_profiles(), ENVELOPE_PROFILE.name]


def get_profile(name_or_path: Union[str, os.PathLike, WindProfile]) -> WindProfile:
    """Look up a wind profile by name, or load it from CSV.

    Parameters
    ----------
    name_or_path : str, path-like or WindProfile
        A name in :data:`~vegasim.environment.DESIGN_PROFILES`, ``"envelope-eq35"``,
        ``"csv:PATH"``, or a path ending in ``.csv``. A :class:`WindProfile` is returned
        unchanged.

    Returns
    -------
    WindProfile
        The profile.

    Raises
    ------
    WindError
        Unknown name (the message lists the valid ones) or bad CSV file.
    """
    if isinstance(name_or_path, WindProfile):
        return name_or_path
    if isinstance(name_or_path, os.PathLike):
        return WindProfile.from_csv(name_or_path)
    if not isinstance(name_or_path, str):
        raise WindError(f"wind profile must be a name or a path, got {type(name_or_path).__name__}")
    spec = name_or_path.strip()
    if spec in _design_profiles():
        return _design_profiles()[spec]
    if spec == ENVELOPE_PROFILE.name:
        return ENVELOPE_PROFILE
    if spec.lower().startswith("csv:"):
        return WindProfile.from_csv(spec[4:].strip())
    if spec.lower().endswith(".csv"):
        return WindProfile.from_csv(spec)
    raise WindError(
        f"unknown wind profile {spec!r}; valid names: {', '.join(_profile_names())}, "
        "'csv:PATH' or a path ending in .csv"
    )


@dataclass(frozen=True, eq=False)
class WindSample:
    """Wind time series along a flight (all arrays on the grid ``t``).

    Parameters
    ----------
    t : numpy.ndarray
        Time [s].
    h : numpy.ndarray
        Altitude [m].
    V : numpy.ndarray
        Vehicle speed [m/s].
    steady : numpy.ndarray
        Steady profile contribution, gain included [m/s].
    turbulence : numpy.ndarray
        Dryden turbulence contribution, gain included [m/s].
    sigma : numpy.ndarray
        Turbulence RMS ``sigma(h)`` before the gain [m/s] (zeros without turbulence).
    seed : object, optional
        What was passed as ``seed_or_rng`` (for the record).
    """

    t: np.ndarray
    h: np.ndarray
    V: np.ndarray
    steady: np.ndarray
    turbulence: np.ndarray
    sigma: np.ndarray
    seed: Any = None

    @property
    def total(self) -> np.ndarray:
        """``v_w = steady + turbulence`` [m/s]."""
        return self.steady + self.turbulence

    def to_pandas(self):
        """The series as a ``pandas.DataFrame`` indexed by time.

        Returns
        -------
        pandas.DataFrame
            Columns ``h_m``, ``V_mps``, ``steady_mps``, ``turbulence_mps``, ``v_w_mps`` (SI, the
            unit in the name), index ``t_s`` [s].
        """
        import pandas as pd

        return pd.DataFrame(
            {
                "h_m": self.h,
                "V_mps": self.V,
                "steady_mps": self.steady,
                "turbulence_mps": self.turbulence,
                "v_w_mps": self.total,
            },
            index=pd.Index(self.t, name="t_s"),
        )


@dataclass(frozen=True)
class Wind:
    """Steady wind profile plus optional Dryden turbulence, scaled by ``gain``.

    Parameters
    ----------
    profile : WindProfile or None, optional
        Steady lateral wind versus altitude; None for no steady wind.
    turbulence : {None, "light", "moderate", "severe"}, optional
        MIL-F-8785C turbulence level; None (or "none") for no turbulence.
    gain : float, optional
        Multiplies the whole wind (steady and turbulent). E.g. 3 reproduces the design weight
        ``W_w = 3`` applied to the turbulence of a profile-free wind. The Dryden pole uses the
        scaled steady wind, so with a profile the turbulence is not exactly linear in ``gain``.
    v_min : float, optional
        Lower bound [m/s] on the convection speed ``V - v_wp`` in the Dryden pole
        ``a = (V - v_wp)/L(h)``; near lift-off ``V`` is small (or below the wind speed) and the
        first-order model would otherwise freeze or go unstable.

    Raises
    ------
    WindError
        If ``profile`` is not a :class:`WindProfile`, the level is unknown, ``gain`` is not
        finite or ``v_min`` is not positive.
    """

    profile: WindProfile | None = None
    turbulence: str | None = None
    gain: float = 1.0
    v_min: float = 1.0

    def __post_init__(self) -> None:
        if self.profile is not None and not isinstance(self.profile, WindProfile):
            raise WindError(f"Wind.profile must be a WindProfile or None, got {self.profile!r}")
        turb = self.turbulence
        if isinstance(turb, str) and turb.strip().lower() in ("", "none"):
            turb = None
        if turb is not None:
            turb = _check_level(turb)
        object.__setattr__(self, "turbulence", turb)
        if not math.isfinite(float(self.gain)):
            raise WindError(f"Wind.gain must be finite, got {self.gain!r}")
        if not (math.isfinite(float(self.v_min)) and self.v_min > 0):
            raise WindError(f"Wind.v_min must be > 0, got {self.v_min!r}")
        object.__setattr__(self, "gain", float(self.gain))
        object.__setattr__(self, "v_min", float(self.v_min))

    def steady(self, h: ArrayLike) -> np.ndarray:
        """Steady wind at an altitude, gain included.

        Parameters
        ----------
        h : array_like
            Altitude [m].

        Returns
        -------
        numpy.ndarray
            ``gain * profile(h)`` [m/s], shape of ``h`` (zeros without a profile).
        """
        h = np.asarray(h, dtype=float)
        if self.profile is None:
            return _as_out(np.zeros_like(h))
        return _as_out(self.gain * np.asarray(self.profile(h)))

    def sample_components(
        self, t: ArrayLike, h: ArrayLike, V: ArrayLike, seed_or_rng=None
    ) -> WindSample:
        """Like :meth:`sample` but returns the steady and turbulent parts separately.

        Parameters
        ----------
        t : array_like
            Time [s], 1-D, strictly increasing (uniform or not).
        h : array_like
            Altitude [m] on the grid ``t`` (or a scalar).
        V : array_like
            Vehicle speed [m/s] on the grid ``t`` (or a scalar).
        seed_or_rng : int, numpy.random.Generator or None, optional
            Passed to :func:`numpy.random.default_rng`; the same seed gives the same series.

        Returns
        -------
        WindSample
            The steady and turbulent parts (gain included), ``sigma(h)`` and the seed, on ``t``.

        Raises
        ------
        WindError
            If ``t`` is not a finite, strictly increasing 1-D array, or ``h`` and ``V`` are not
            finite scalars or arrays of the shape of ``t``.
        """
        return self.sampler(t, h).components(V, seed_or_rng)

    def sampler(self, t: ArrayLike, h: ArrayLike) -> "WindSampler":
        """The wind along one altitude history, ready to sample for many speeds and seeds.

        What depends only on ``t`` and ``h`` (the steady wind, ``sigma(h)``, ``L(h)``) is
        evaluated once; :meth:`WindSampler.components` then gives exactly what
        :meth:`sample_components` gives (which calls it). A campaign's flights share the nominal
        altitude history, so they share one sampler.

        Parameters
        ----------
        t : array_like
            Time [s], 1-D, strictly increasing.
        h : array_like
            Altitude [m] on ``t`` (or a scalar).

        Returns
        -------
        WindSampler

        Raises
        ------
        WindError
            As :meth:`sample_components` for ``t`` and ``h``.
        """
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or t.size < 1:
            raise WindError(f"t must be a non-empty 1-D array, got shape {t.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise WindError("t must be finite and strictly increasing")
        try:
            h = np.broadcast_to(np.asarray(h, dtype=float), t.shape).copy()
        except ValueError:
            raise WindError(f"h and V must be scalars or have the shape of t {t.shape}") from None
        if not np.all(np.isfinite(h)):
            raise WindError("h and V must be finite")
        steady = np.asarray(self.steady(h), dtype=float).reshape(t.shape)
        if self.turbulence is None:
            return WindSampler(self, t, h, steady, None, None)
        sigma = np.asarray(turbulence_sigma(h, self.turbulence), dtype=float).reshape(t.shape)
        L = np.asarray(turbulence_scale_length(h), dtype=float).reshape(t.shape)
        return WindSampler(self, t, h, steady, sigma, L)

    def sample(self, t: ArrayLike, h: ArrayLike, V: ArrayLike, seed_or_rng=None) -> np.ndarray:
        """Wind speed time series ``v_w(t)`` [m/s] along a flight.

        Parameters
        ----------
        t : array_like
            Time [s], 1-D, strictly increasing (uniform or not).
        h : array_like
            Altitude [m] on the grid ``t`` (or a scalar).
        V : array_like
            Vehicle speed [m/s] on the grid ``t`` (or a scalar).
        seed_or_rng : int, numpy.random.Generator or None, optional
            Passed to :func:`numpy.random.default_rng`; the same seed gives the same series.

        Returns
        -------
        numpy.ndarray
            ``v_w = gain * (profile(h) + x)`` [m/s], shape of ``t``.

        Raises
        ------
        WindError
            As :meth:`sample_components`.

        Notes
        -----
        The turbulence ``x`` is the exact discretisation of the first-order Dryden filter
        (eq. 34) with its parameters held over each step, ``a_k = max(V_k - v_wp,k, v_min)/L(h_k)``
        (``v_wp`` the steady wind, gain included), ``dt_k = t_{k+1} - t_k``::

            x_0     = sigma_0 n_0
            x_{k+1} = exp(-a_k dt_k) x_k + sigma_k sqrt(1 - exp(-2 a_k dt_k)) n_{k+1}

        with ``n_k`` iid N(0, 1). For constant ``a`` and ``sigma`` this is stationary with std
        ``sigma`` and lag-one correlation ``exp(-a dt)``; with time-varying ``sigma(h)`` the
        variance relaxes towards ``sigma(h)^2`` at rate ``2a``.
        """
        return self.sample_components(t, h, V, seed_or_rng).total


@dataclass(frozen=True, eq=False)
class WindSampler:
    """A wind along one altitude history (:meth:`Wind.sampler`): sample it for a speed and a seed.

    Parameters
    ----------
    wind : Wind
        The wind.
    t, h : numpy.ndarray
        The time [s] and altitude [m] grid.
    steady : numpy.ndarray
        The steady wind on it, gain included [m/s].
    sigma, L : numpy.ndarray or None
        ``sigma(h)`` [m/s] and the scale length ``L(h)`` [m] (None without turbulence).
    """

    wind: Wind
    t: np.ndarray
    h: np.ndarray
    steady: np.ndarray
    sigma: np.ndarray | None
    L: np.ndarray | None

    def components(self, V: ArrayLike, seed_or_rng=None) -> WindSample:
        """The steady and turbulent parts for the speed ``V`` (as :meth:`Wind.sample_components`).

        Parameters
        ----------
        V : array_like
            Vehicle speed [m/s] on the grid (or a scalar).
        seed_or_rng : int, numpy.random.Generator or None, optional
            Passed to :func:`numpy.random.default_rng`.

        Returns
        -------
        WindSample

        Raises
        ------
        WindError
            ``V`` not finite or not of the grid's shape.
        """
        t = self.t
        try:
            V = np.broadcast_to(np.asarray(V, dtype=float), t.shape).copy()
        except ValueError:
            raise WindError(f"h and V must be scalars or have the shape of t {t.shape}") from None
        if not np.all(np.isfinite(V)):
            raise WindError("h and V must be finite")
        x = np.zeros_like(t)
        sigma = np.zeros_like(t) if self.sigma is None else self.sigma
        if self.sigma is not None:
            rng = np.random.default_rng(seed_or_rng)
            a = np.maximum(V - self.steady, self.wind.v_min) / self.L
            x = _ar1_dryden(t, a, self.sigma, rng.standard_normal(t.size))
        return WindSample(t, self.h, V, self.steady, self.wind.gain * x, sigma, seed_or_rng)

    def sample(self, V: ArrayLike, seed_or_rng=None) -> np.ndarray:
        """The wind ``v_w`` [m/s] for the speed ``V`` (as :meth:`Wind.sample`).

        Parameters
        ----------
        V : array_like
            Vehicle speed [m/s] on the grid (or a scalar).
        seed_or_rng : int, numpy.random.Generator or None, optional
            Passed to :func:`numpy.random.default_rng`.

        Returns
        -------
        numpy.ndarray
            ``v_w`` on the grid, gain included.
        """
        return self.components(V, seed_or_rng).total


def make_wind(spec: Union[None, str, os.PathLike, Mapping[str, Any], Wind, WindProfile]) -> Wind:
    """Build a :class:`Wind` from a compact specification.

    Accepted forms: ``None`` or ``"none"`` (no wind); a level ``"light"``, ``"moderate"``,
    ``"severe"`` (turbulence only); a profile name (see :func:`get_profile`); ``"csv:PATH"`` or a
    path ending in ``.csv``; ``"PROFILE+LEVEL"`` (e.g. ``"kourou-strong-10.5km+moderate"``); a dict
    ``{"profile": ..., "turbulence": ..., "gain": ..., "v_min": ...}`` (all keys optional); a
    :class:`Wind` (returned unchanged) or a :class:`WindProfile`.

    Parameters
    ----------
    spec : None, str, path-like, mapping, Wind or WindProfile
        The specification, in one of the forms above.

    Returns
    -------
    Wind
        The wind (no steady wind and no turbulence for ``None``).

    Raises
    ------
    WindError
        Unknown specification or key; the message lists the valid names.
    """
    if spec is None or isinstance(spec, Wind):
        return spec if isinstance(spec, Wind) else Wind()
    if isinstance(spec, WindProfile):
        return Wind(profile=spec)
    if isinstance(spec, os.PathLike):
        return Wind(profile=get_profile(spec))
    if isinstance(spec, Mapping):
        allowed = {"profile", "turbulence", "gain", "v_min"}
        unknown = set(spec) - allowed
        if unknown:
            raise WindError(
                f"unknown wind key(s) {sorted(map(str, unknown))}; valid keys: {sorted(allowed)}"
            )
        prof = spec.get("profile")
        kwargs = {k: spec[k] for k in ("gain", "v_min") if k in spec}
        return Wind(
            profile=None if prof in (None, "none", "") else get_profile(prof),
            turbulence=spec.get("turbulence"),
            **kwargs,
        )
    if not isinstance(spec, str):
        raise WindError(f"wind specification must be str, dict or None, got {type(spec).__name__}")
    s = spec.strip()
    if s.lower() in ("", "none"):
        return Wind()
    if s.lower() in TURBULENCE_LEVELS:
        return Wind(turbulence=s.lower())
    base, plus, level = s.rpartition("+")
    if plus and level.strip().lower() in (*TURBULENCE_LEVELS, "none"):
        return Wind(profile=get_profile(base.strip()), turbulence=level.strip().lower())
    try:
        return Wind(profile=get_profile(s))
    except WindError as exc:
        if s.lower().startswith("csv:") or s.lower().endswith(".csv"):
            raise
        raise WindError(
            f"unknown wind specification {s!r}; valid: none, {', '.join(TURBULENCE_LEVELS)}, "
            f"profile names {', '.join(_profile_names())}, 'csv:PATH', a .csv path, "
            "or 'PROFILE+LEVEL'"
        ) from exc

