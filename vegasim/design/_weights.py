"""Weights of the VEGA structured H-infinity design (paper Fig. 7, eq. 24-33, Table 3).

:class:`DesignWeights` holds the parameters of the input weights ``W_in`` (on the disturbances
:data:`DISTURBANCES`) and of the output weights ``W_out`` (on the errors :data:`ERRORS`) of the
generalised plant of :func:`vegasim.design.design_plant`; :data:`MEASUREMENTS` are its measured
signals and :data:`GAINS` the four tuned gains, whose scaling and search box for the tuner are
:data:`K_SCALE` and :data:`K_BOUNDS`. :func:`save_weights` and :func:`load_weights` keep weights
per design point in a JSON file.

Weights (eq. 24-33, all angles scaled to deg by 180/pi so the bounds read in deg):

* ``W_c = diag(pi/180 W_psic, pi/180 W_psidc, W_zc, W_zdc)``: command amplitudes in deg, deg/s,
  m, m/s. Guidelines (Table 3): ``W_psidc ~ Kp/Kd`` and ``W_zc ~ (Kzd/Kz) W_zdc`` balance the
  channels ``beta_c/d`` of the four gains (the paper writes ``W_zc ~ Kzd/Kz`` with ``W_zdc`` left
  implicit; here ``W_zdc`` is a parameter, 1 m/s by default).
* ``W_w``: 10 m/s (legacy); with a Dryden filter at the wind input it is ``sigma_w = 3`` scaling
  unit white noise (Sec. 4.1.2).
* ``W_n = diag(pi/180 0.02, pi/180 0.1, 0.01, 0.001)``.
* ``W_psie = (180/pi)/S_max`` (constant), ``W_psi_ins(s) = (180/pi) ((h s + w)/(s + w/l))^-1``
  with ``w = 20 rad/s``, ``h = -60 dB``, ``l = S_max`` (paper: ``l_psi = ||S_psi||_inf``).
* ``W_z_ins = 1/z_max``, ``W_z_dot_ins = 1/z_dot_max``, ``W_Qalpha = 1/Qalpha_max`` with
  ``Qalpha_max`` in Pa rad from the mission envelope at the point's Mach (this is the paper's
  ``(180/pi)/Qalpha_max`` with the envelope in Pa deg).
* ``W_u(s) = (180/pi) ((h_u s + w_u)/(s + w_u/l_u))^-1`` with ``w_u = 30 rad/s``,
  ``l_u = beta_max`` [deg] and ``h_u = Kp H1(inf)`` [deg/deg] (fixed by the controller structure: at
  high frequency ``beta_c/psi_c = Kp H1(inf)``, Table 3; ``H1(inf) = 1`` without H1).

``W_u`` weights the tuned law's output ``beta_c``, before the fixed bending filters H3 H4 of the
design plant (why: :func:`vegasim.design.design_plant`). Which weights the paper fixes and which
the legacy recovery calibrates: :data:`vegasim.design.PAPER_FIXED`,
:data:`vegasim.design.CAL_CANDIDATES`.
"""
from __future__ import annotations

import dataclasses
import json
import math
import pathlib
from dataclasses import dataclass

import numpy as np

from synthesis.weights import DEG, RAD2DEG, ConstantWeight, ShapingWeight, db2mag

from ..mission import Mission

__all__ = ["DISTURBANCES", "DesignWeights", "ERRORS", "GAINS", "K_BOUNDS", "K_SCALE", "MEASUREMENTS", "WIND_LEVELS", "load_weights", "mission_bounds", "save_weights"]


#: the disturbance inputs ``d`` of the generalised plant (commands, wind, sensor noise; SI)
DISTURBANCES = ("psi_c", "psi_dot_c", "z_c", "z_dot_c", "v_w", "psi_n", "psi_dot_n", "z_n", "z_dot_n")


#: the weighted error outputs ``e`` of the generalised plant
ERRORS = ("psi_e", "psi_ins", "z_ins", "z_dot_ins", "Qalpha", "beta_c")


#: the measurements ``y`` the tuned law reads (measured minus commanded, with noise)
MEASUREMENTS = ("psi_e", "psi_dot_e", "z_e", "z_dot_e")


#: the tuned gains, in the order of ``K``
GAINS = ("Kp", "Kd", "Kz", "Kzd")


#: the Dryden turbulence levels of the wind designs (``wind=`` of the design plant)
WIND_LEVELS = ("moderate", "severe")


#: typical gain magnitudes (rad/rad, rad/(rad/s), rad/m, rad/(m/s)): the NLP variables are K/K_SCALE
K_SCALE = np.array([[1.0, 0.5, 1e-3, 5e-3]])


#: search box for the random starts and the NLP (drift gains of either sign allowed)
K_BOUNDS = (np.array([[0.05, 0.01, -0.02, -0.1]]), np.array([[6.0, 4.0, 0.005, 0.02]]))


@dataclass(frozen=True)
class DesignWeights:
    """Parameters of the weights of Fig. 7 (paper eq. 24-33), checked on construction.

    Parameters
    ----------
    W_psic : float
        Attitude command amplitude [deg] (paper: 1).
    W_psidc : float
        Attitude-rate command amplitude [deg/s] (guideline ``Kp/Kd`` for ``W_psic`` = 1 deg).
    W_zc : float
        Drift command amplitude [m] (guideline ``(Kzd/Kz) W_zdc``).
    W_zdc : float
        Drift-rate command amplitude [m/s].
    W_w : float
        Wind amplitude [m/s] (10, legacy), or ``sigma_w`` (3, the scale of unit white noise)
        with a Dryden filter at the wind input.
    W_n : tuple of float
        Sensor-noise amplitudes ``(psi [deg], psi_dot [deg/s], z [m], z_dot [m/s])``.
    S_max : float
        Bound on the attitude sensitivity peak ``||S_psi||_inf`` (also ``l_psi``), above 1.
    w_psi : float
        Bandwidth of ``W_psi_ins^-1`` [rad/s].
    h_psi_db : float
        High-frequency level of ``W_psi_ins^-1`` [dB], negative.
    z_max : float
        Drift bound [m].
    z_dot_max : float
        Drift-rate bound [m/s].
    qalpha_max : float or None
        Qalpha bound [Pa rad]; None takes the mission envelope at the point's Mach.
    w_u : float
        Actuation bandwidth [rad/s].
    beta_max_deg : float
        ``l_u``, the low-frequency level of ``W_u^-1`` [deg].
    h_u : float
        High-frequency level of ``W_u^-1`` [deg/deg] (``Kp H1(inf)`` of the structure).

    Raises
    ------
    ValueError
        A field that is not positive and finite (``h_psi_db``: not negative), a ``W_n`` that is
        not four positive numbers, or ``S_max <= 1``.

    Notes
    -----
    The class defaults are the paper's values where it gives them (eq. 24-33, Table 2 bounds of
    500 m, 15 m/s, 6.5 deg); ``W_psidc``, ``W_zc``, ``S_max`` and ``h_u`` are starting values that
    :meth:`from_guidelines` or the legacy calibration replace.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 3.2, Fig. 7, eq. 24-33, Table 3.
    """

    W_psic: float = 1.0
    W_psidc: float = 2.0
    W_zc: float = 3.0
    W_zdc: float = 1.0
    W_w: float = 10.0
    W_n: tuple = (0.02, 0.1, 0.01, 0.001)
    S_max: float = 2.0
    w_psi: float = 20.0
    h_psi_db: float = -60.0
    z_max: float = 500.0
    z_dot_max: float = 15.0
    qalpha_max: float | None = None
    w_u: float = 30.0
    beta_max_deg: float = 6.5
    h_u: float = 1.5

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "W_n":
                if len(v) != 4 or any(not (math.isfinite(float(x)) and float(x) > 0) for x in v):
                    raise ValueError(f"DesignWeights.W_n must be 4 positive numbers, got {v!r}")
                object.__setattr__(self, "W_n", tuple(float(x) for x in v))
            elif f.name == "h_psi_db":
                if not math.isfinite(float(v)) or v >= 0:
                    raise ValueError(f"DesignWeights.h_psi_db must be negative [dB], got {v!r}")
            elif f.name == "qalpha_max" and v is None:
                continue
            elif not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"DesignWeights.{f.name} must be positive and finite, got {v!r}")
        if self.S_max <= 1.0:
            raise ValueError(f"DesignWeights.S_max must exceed 1 (a sensitivity peak), got {self.S_max}")

    @classmethod
    def for_mission(cls, mission: Mission, **kw) -> "DesignWeights":
        """The default weights with the mission's own Table 2 bounds.

        Parameters
        ----------
        mission : Mission
            The mission (:func:`mission_bounds`: ``z_max``, ``z_dot_max`` and ``l_u = beta_max``).
        **kw
            Fields to override (units as in the class).

        Returns
        -------
        DesignWeights
        """
        return cls(**{**mission_bounds(mission), **kw})

    @classmethod
    def from_guidelines(cls, Kp: float, Kd: float, Kz: float, Kzd: float, **kw) -> "DesignWeights":
        """Starting weights from the Table 3 guidelines: ``W_psidc = Kp/Kd``, ``W_zc = Kzd/Kz W_zdc``, ``h_u = Kp``.

        Parameters
        ----------
        Kp : float
            Attitude gain [rad/rad].
        Kd : float
            Attitude-rate gain [rad/(rad/s)].
        Kz : float
            Drift gain [rad/m].
        Kzd : float
            Drift-rate gain [rad/(m/s)].
        **kw
            Other fields (units as in the class); ``W_zdc`` defaults to 1 m/s.

        Returns
        -------
        DesignWeights
            With ``|Kp/Kd|``, ``|Kzd/Kz| W_zdc`` and ``h_u = |Kp|`` (the structural level
            without H1; :func:`vegasim.design.calibrate_point` sets ``Kp H1(inf)``).

        References
        ----------
        Navarro-Tapia et al. (the reference paper): Table 3.
        """
        W_zdc = kw.pop("W_zdc", 1.0)
        return cls(W_psidc=abs(Kp / Kd), W_zc=abs(Kzd / Kz) * W_zdc, W_zdc=W_zdc, h_u=abs(Kp), **kw)

    def replace(self, **kw) -> "DesignWeights":
        """A copy with some fields changed.

        Parameters
        ----------
        **kw
            Fields and their new values (checked as on construction).

        Returns
        -------
        DesignWeights
        """
        return dataclasses.replace(self, **kw)

    def to_dict(self) -> dict:
        """The fields as a JSON-ready dict (``W_n`` as a list).

        Returns
        -------
        dict
        """
        d = dataclasses.asdict(self)
        d["W_n"] = list(d["W_n"])
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = "weights") -> "DesignWeights":
        """Weights from a dict of fields (inverse of :meth:`to_dict`).

        Parameters
        ----------
        d : dict
            Field names and values (units as in the class); missing fields take the defaults.
        where : str
            What the dict is, for the error message (a file and point).

        Returns
        -------
        DesignWeights

        Raises
        ------
        ValueError
            An unknown field or a bad value, in one line starting with ``where``.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        bad = set(d) - names
        if bad:
            raise ValueError(f"{where}: unknown weight parameter(s) {sorted(bad)} (known: {sorted(names)})")
        try:
            return cls(**d)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None

    # ---- weight objects ----------------------------------------------------------------
    def input_weights(self) -> list:
        """The input weights ``W_c`` (4), ``W_w``, ``W_n`` (4).

        Returns
        -------
        list of synthesis.weights.ConstantWeight
            Nine constant weights in the order of :data:`DISTURBANCES`, in SI units per unit
            input (angles in rad).
        """
        c = [self.W_psic * DEG, self.W_psidc * DEG, self.W_zc, self.W_zdc]
        n = [self.W_n[0] * DEG, self.W_n[1] * DEG, self.W_n[2], self.W_n[3]]
        return [ConstantWeight(x) for x in c + [self.W_w] + n]

    def output_weights(self, qalpha_max: float) -> list:
        """The output weights ``W_psie, W_psi_ins(s), W_z_ins, W_z_dot_ins, W_Qalpha, W_u(s)``.

        Parameters
        ----------
        qalpha_max : float
            Qalpha bound [Pa rad] used when the field ``qalpha_max`` is None (the mission
            envelope at the point's Mach).

        Returns
        -------
        list
            Six weights (:class:`synthesis.weights.ConstantWeight` or
            :class:`synthesis.weights.ShapingWeight`) in the order of :data:`ERRORS`; angles
            read in deg (eq. 24-33).
        """
        qa = self.qalpha_max if self.qalpha_max is not None else qalpha_max
        return [
            ConstantWeight(RAD2DEG / self.S_max),
            ShapingWeight(w=self.w_psi, l=self.S_max, h=db2mag(self.h_psi_db)),
            ConstantWeight(1.0 / self.z_max),
            ConstantWeight(1.0 / self.z_dot_max),
            ConstantWeight(1.0 / qa),
            ShapingWeight(w=self.w_u, l=self.beta_max_deg, h=self.h_u),
        ]


def mission_bounds(mission: Mission) -> dict:
    """The weight parameters that are the mission's Table 2 bounds (``mission.toml [requirements]``).

    Parameters
    ----------
    mission : Mission
        The mission.

    Returns
    -------
    dict
        ``z_max`` [m], ``z_dot_max`` [m/s] and ``beta_max_deg`` [deg] (``l_u``). The class
        defaults of :class:`DesignWeights` are the paper's values (500 m, 15 m/s, 6.5 deg).
    """
    r = mission.values["requirements"]
    # 12 significant digits: the deg -> rad -> deg round trip gives 6.5 back exactly
    return {"z_max": float(r["z_max"]), "z_dot_max": float(r["z_dot_max"]),
            "beta_max_deg": float(f"{math.degrees(r['beta_max']):.12g}")}


def save_weights(path, weights: dict[float, DesignWeights], meta: dict | None = None) -> None:
    """Write weights per design point as JSON ``{"meta": ..., "points": [{"t": t, "weights": {...}}, ...]}``.

    Parameters
    ----------
    path : path-like
        The file (its folder is created).
    weights : dict
        ``{t [s]: DesignWeights}``; written in increasing ``t``.
    meta : dict, optional
        What the file records about its making (design, seed, filters, ...).
    """
    doc = {"meta": meta or {}, "points": [{"t": float(t), "weights": w.to_dict()} for t, w in sorted(weights.items())]}
    p = pathlib.Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(doc, indent=2) + "\n")


def load_weights(path) -> dict[float, DesignWeights]:
    """Read the weights of :func:`save_weights`.

    Parameters
    ----------
    path : path-like
        The JSON file.

    Returns
    -------
    dict
        ``{t [s]: DesignWeights}``.

    Raises
    ------
    ValueError
        An unreadable file or a malformed point, naming the file and the point.
    """
    p = pathlib.Path(path)
    try:
        doc = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{p}: cannot read weights JSON: {exc}") from None
    if not isinstance(doc, dict) or "points" not in doc:
        raise ValueError(f"{p}: expected an object with a 'points' list")
    out = {}
    for i, item in enumerate(doc["points"]):
        try:
            out[float(item["t"])] = DesignWeights.from_dict(item["weights"], where=f"{p}: point {i}")
        except (KeyError, TypeError):
            raise ValueError(f"{p}: point {i} needs 't' and 'weights'") from None
    return out

