"""Nominal flights of several controllers under the design wind profiles (paper Fig. 10, 11, 14).

:func:`nominal_flights` flies every controller through every wind profile with all flags at
their nominal value (no dispersion), the sensor noise of the seed and no turbulence unless a
level is given, and returns one :class:`FlightSet` holding the flights and a table of their
metrics. Its plots are the paper's readings: Qalpha versus Mach against the envelope (Fig. 10),
the TVC deflection (Fig. 11) and the drift and drift rate (Fig. 14), one column per profile, one
line per controller. ``vega flights`` is the command.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from ..mission import Mission

__all__ = ["FlightSet", "nominal_flights", "gust_wavelength_sweep"]

_RAD2DEG = 180.0 / math.pi


@dataclass(frozen=True)
class FlightSet:
    """Nominal flights of several controllers under several wind profiles (:func:`nominal_flights`).

    Parameters
    ----------
    mission : Mission
        The mission flown.
    flights : mapping
        ``{(controller label, profile): FlightResult}``.
    controllers : tuple of str
        The controller labels, in order (the first is the reference of ``Qalpha_peak_change``).
    profiles : tuple of str
        The wind profiles, in order.
    turbulence : str or None
        The Dryden level added to each profile (None: none).
    seed : int
        Seed of the sensor noise.
    """

    mission: Mission
    flights: Mapping[tuple[str, str], object]
    controllers: tuple[str, ...]
    profiles: tuple[str, ...]
    turbulence: str | None
    seed: int

    def to_pandas(self) -> pd.DataFrame:
        """The metrics table, one row per flight.

        Returns
        -------
        pandas.DataFrame
            ``controller``, ``profile``, ``status``, the flight's SI metrics
            (:class:`FlightResult`, ``qalpha_margin`` the relative margin to the envelope),
            ``mach_at_Qalpha_peak``, ``h_at_Qalpha_peak`` [m] and ``Qalpha_peak_change``, each
            flight's peak Qalpha relative to the first controller's under the same profile (a
            fraction).
        """
        rows = []
        for (c, p), r in self.flights.items():
            h = r.history
            i = int(np.argmax(np.abs(h["Qalpha"].to_numpy())))
            rows.append({"controller": c, "profile": p, "status": r.status, **r.metrics,
                         "mach_at_Qalpha_peak": float(h["mach"].iloc[i]), "h_at_Qalpha_peak": float(h["h"].iloc[i])})
        df = pd.DataFrame(rows)
        ref = df[df["controller"] == self.controllers[0]].set_index("profile")["Qalpha_inf"]
        df["Qalpha_peak_change"] = df["Qalpha_inf"] / df["profile"].map(ref) - 1.0
        return df

    def _grid(self, nrows: int, title: str, height: float = 2.6):
        from matplotlib.figure import Figure

        ncol = len(self.profiles)
        fig = Figure(figsize=(3.4 * ncol + 0.6, height * nrows + 0.9), layout="constrained")
        axes = np.atleast_2d(fig.subplots(nrows, ncol, squeeze=False, sharex="col"))
        fig.suptitle(title + f"\nmission {self.mission.name}, nominal flags, "
                     + (f"{self.turbulence} turbulence" if self.turbulence else "no turbulence")
                     + f", sensor noise seed {self.seed}", fontsize="medium")
        return fig, axes

    def plot_qalpha(self):
        """Fig. 10 style: |Qalpha| [kPa deg] versus Mach with the mission's envelope.

        Returns
        -------
        matplotlib.figure.Figure
            One column per profile, one line per controller (no pyplot).
        """
        fig, axes = self._grid(1, "Qalpha versus Mach under the design wind profiles (paper Fig. 10)", 3.2)
        k = _RAD2DEG / 1e3
        for j, p in enumerate(self.profiles):
            ax = axes[0, j]
            mmax = max(float(self.flights[(c, p)].history["mach"].max()) for c in self.controllers)
            mach = np.linspace(0.0, mmax, 300)
            ax.plot(mach, self.mission.qalpha_max(mach) * k, "k--", lw=1.4, label="envelope")
            for i, c in enumerate(self.controllers):
                h = self.flights[(c, p)].history
                ax.plot(h["mach"], np.abs(h["Qalpha"]) * k, color=f"C{i}", lw=1.0, label=c)
            ax.set_title(p, fontsize="small")
            ax.set_xlabel("Mach [-]")
            ax.grid(True, alpha=0.3)
        axes[0, 0].set_ylabel(r"$|Q\alpha|$ [kPa deg]")
        axes[0, 0].legend(fontsize="x-small")
        return fig

    def plot_beta(self):
        """Fig. 11 style: TVC deflection beta [deg] versus t [s], with the deflection limit.

        Returns
        -------
        matplotlib.figure.Figure
            One column per profile, one line per controller (no pyplot).
        """
        fig, axes = self._grid(1, "TVC deflection under the design wind profiles (paper Fig. 11)", 3.0)
        bmax = math.degrees(self.mission.value("tvc", "max_deflection"))
        for j, p in enumerate(self.profiles):
            ax = axes[0, j]
            for i, c in enumerate(self.controllers):
                h = self.flights[(c, p)].history
                ax.plot(h["t"], h["beta"] * _RAD2DEG, color=f"C{i}", lw=0.9, label=c)
            for s in (1, -1):
                ax.axhline(s * bmax, color="k", ls=":", lw=1.0)
            ax.set_title(p, fontsize="small")
            ax.set_xlabel("t [s]")
            ax.grid(True, alpha=0.3)
        axes[0, 0].set_ylabel(r"$\beta$ [deg] (dotted: limit)")
        axes[0, 0].legend(fontsize="x-small")
        return fig

    def plot_drift(self):
        """Fig. 14 style: drift z [m] and drift rate z_dot [m/s] versus t [s].

        Returns
        -------
        matplotlib.figure.Figure
            Two rows, one column per profile, one line per controller (no pyplot).
        """
        fig, axes = self._grid(2, "Drift and drift rate under the design wind profiles (paper Fig. 14)")
        for j, p in enumerate(self.profiles):
            for i, c in enumerate(self.controllers):
                h = self.flights[(c, p)].history
                axes[0, j].plot(h["t"], h["z"], color=f"C{i}", lw=0.9, label=c)
                axes[1, j].plot(h["t"], h["z_dot"], color=f"C{i}", lw=0.9, label=c)
            axes[0, j].set_title(p, fontsize="small")
            axes[1, j].set_xlabel("t [s]")
            for a in axes[:, j]:
                a.grid(True, alpha=0.3)
        axes[0, 0].set_ylabel("z [m]")
        axes[1, 0].set_ylabel(r"$\dot z$ [m/s]")
        axes[0, 0].legend(fontsize="x-small")
        return fig


def nominal_flights(mission: Mission, controllers: Mapping[str, object], profiles: Sequence[str],
                    turbulence: str | None = None, seed: int = 0, progress: bool = True) -> FlightSet:
    """Fly every controller through every profile (nominal flags; module docstring).

    Parameters
    ----------
    mission : Mission
        The mission.
    controllers : mapping
        ``{label: "baseline" | gains CSV path | GainSchedule}``.
    profiles : sequence of str
        Wind profile names or CSV files.
    turbulence : str, optional
        A Dryden level added to each profile (``"light"``, ``"moderate"``, ``"severe"``); None:
        no turbulence.
    seed : int
        Seed of the sensor noise (and the turbulence), the same for every flight.
    progress : bool
        A tqdm bar.

    Returns
    -------
    FlightSet
        The flights and their table and figures.

    Raises
    ------
    ValueError
        A bad profile or turbulence level (before any flight), or a bad controller.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 10, 11 and 14.
    """
    from tqdm.auto import tqdm

    from ..environment.wind import make_wind
    from ._flight import simulate

    specs = {p: (p if turbulence is None else f"{p}+{turbulence}") for p in profiles}
    for s in specs.values():
        make_wind(s)  # a bad profile fails before any flight
    flights = {}
    with tqdm(total=len(controllers) * len(profiles), desc="nominal flights", disable=not progress) as bar:
        for c, ctrl in controllers.items():
            for p, spec in specs.items():
                flights[(c, p)] = simulate(mission, controller=ctrl, wind=spec, seed=seed)
                bar.update()
    return FlightSet(mission, flights, tuple(controllers), tuple(profiles), turbulence, int(seed))


def gust_wavelength_sweep(mission: Mission, spec, wavelengths: Sequence[float] | None = None,
                          controller: object = "baseline", seed: int = 0, progress: bool = True) -> pd.DataFrame:
    """Fly one design profile with each gust wavelength; the worst case is the largest Qalpha peak.

    The nominal flight (all flags nominal, no turbulence, the sensor noise of ``seed``) through
    ``spec`` rebuilt with each wavelength (:meth:`vegasim.environment.DesignWindSpec.replace`).

    Parameters
    ----------
    mission : Mission
        The mission flown.
    spec : vegasim.environment.DesignWindSpec
        The profile's parameters.
    wavelengths : sequence of float, optional
        Gust wavelengths [m] (default :data:`vegasim.environment.GUST_SWEEP`, 100-1100 m).
    controller : str, path or GainSchedule, optional
        The controller flown (default ``"baseline"``).
    seed : int, optional
        Sensor-noise seed (default 0).
    progress : bool, optional
        Show a progress bar (default True).

    Returns
    -------
    pandas.DataFrame
        One row per wavelength: ``wavelength_m``, ``Qalpha_peak`` [Pa rad] (the largest
        ``|Qalpha|``), ``h_at_Qalpha_peak`` [m], ``mach_at_Qalpha_peak``, ``status``, and ``worst``
        (True on the row with the largest peak); ``attrs`` hold the profile, controller and seed.
    """
    from tqdm.auto import tqdm

    from ..environment.wind import GUST_SWEEP
    from ._flight import simulate

    lams = list(GUST_SWEEP if wavelengths is None else wavelengths)
    rows = []
    for lam in tqdm(lams, desc=f"gust sweep {spec.name}", disable=not progress):
        prof = spec.replace(gust_wavelength=float(lam)).build()
        r = simulate(mission, controller=controller, wind=prof, seed=seed)
        h = r.history
        i = int(np.argmax(np.abs(h["Qalpha"].to_numpy())))
        rows.append({"wavelength_m": float(lam), "Qalpha_peak": float(abs(h["Qalpha"].iloc[i])),
                     "h_at_Qalpha_peak": float(h["h"].iloc[i]), "mach_at_Qalpha_peak": float(h["mach"].iloc[i]),
                     "status": r.status})
    df = pd.DataFrame(rows)
    df["worst"] = df["Qalpha_peak"] == df["Qalpha_peak"].max()
    df.attrs.update(profile=spec.name, controller=str(controller), seed=int(seed))
    return df
