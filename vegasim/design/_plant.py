"""The weighted design plant of the VEGA structured H-infinity design (paper Fig. 7-8, Sec. 3, 4.1).

Generalised plant at one design time ``t`` (rigid body and nozzle, no bending: ``modes=0``;
nominal TVC actuator and 2nd-order Pade delay; the baseline's fixed filters H1, H3 H4 of the
point, see *Fixed structure*)::

    d = [psi_c, psi_dot_c, z_c, z_dot_c, v_w, psi_n, psi_dot_n, z_n, z_dot_n]   (scaled by W_in)
    u = beta_c
    e = [psi_e, psi_ins, z_ins, z_dot_ins, Qalpha, beta_c]                      (weighted by W_out)
    y = [psi_e, psi_dot_e, z_e, z_dot_e] + noise

Sign convention (as :mod:`vegasim.controller`): errors are *measured minus commanded*,
``psi_e = psi_ins - psi_c`` etc., so ``beta_c = Kp psi_e + Kd psi_dot_e + Kz z_e + Kzd z_dot_e``
with ``Kp, Kd > 0`` and small negative drift gains. The performance output ``psi_e`` is the
*true* error (no noise); the measurements carry the noise ``n``.

:func:`unweighted_plant` is ``P(s)`` of Fig. 8; :func:`design_plant` weights it with ``W_in`` and
``W_out`` (the weights of eq. 24-33, :class:`vegasim.design.DesignWeights`). With a turbulence
level the Dryden filter of eq. 34 sits at the wind input, with ``V`` and ``h`` of the nominal
trajectory at ``t`` and the build-up envelope of eq. 35; ``W_w`` is then ``sigma_w``.

Fixed structure
---------------
The gains are tuned with the baseline's fixed filters of the point in the rigid design plant,
the law they are flown with (:mod:`vegasim.controller`,
``beta_c = H4 H3 [Kp H1 psi_e + Kd psi_dot_e + Kz z_e + Kzd z_dot_e]``):

* the lead-lag ``H1`` on the attitude measurement (:func:`baseline_h1`, :func:`with_h1`). H1 acts
  in the rigid band (its corners are fractions of the attitude bandwidth, ``h1_z w`` and
  ``h1_p w`` of the baseline rule): without it the rigid problem tunes a different law, and the
  legacy calibration stalls at several design points (figures: docs/results.md);
* the bending filters ``H3`` (notch) and ``H4`` (low-pass) in series at the TVC command (their
  modes are the mission's architecture, :func:`vegasim.controller.architecture`: on vv05-like the
  paper's, notch on mode 1 and low-pass on mode 2), between the tuned law's output ``beta_c`` and
  the delay and actuator (:func:`baseline_filters`, ``filters=`` of :func:`design_plant`;
  ``"baseline"`` by default in :func:`vegasim.design.tune_point` and
  :func:`vegasim.design.calibrate_point`). They sit at the bending frequencies, well above the
  attitude crossover, but their phase lag reaches down to it: on vv05-like an equivalent delay
  several times the 39 ms transport delay (figures: docs/results.md). The baseline rule designed
  its gains with them in the loop; without them the rigid problem tunes for a loop with less lag
  than the one flown, and the legacy calibration recovers the baseline gains at fewer points.
  The rigid-body and sensor models stay the paper's (``modes=0``: the bending modes themselves
  are not in the design plant; the Table 2 margins of the flexible loop are checked afterwards,
  or imposed as hard goals by :func:`vegasim.design.margin_goals`).

Both depart from the paper, whose design model (Fig. 7) leaves all H filters out: the paper's own
filters are its, not ours, and may cost less phase at its crossover. ``W_u`` weights the
controller output ``beta_c`` *before* H3 H4 (the error output ``beta_c`` is the tuned law's
``u``): that is the signal the paper's ``W_u`` shapes (``l_u`` on its LF level, ``h_u`` on the
high-frequency ``beta_c/psi_c``), and its structural HF level stays ``h_u = Kp H1(inf)``
(:func:`h1_hf_gain`; weighting the filtered command instead would make ``h_u`` depend on
``H4(inf) = 0`` and put the notch's dip into the actuation bound). ``filters=None`` restores the
paper's rigid design model (``vega tune --no-bending-filters``).
"""
from __future__ import annotations

import math

import control
import numpy as np

from synthesis.weights import diag

from ..mission import Mission
from ..plant import delay_value, linearise, operating_point, pade_delay, tvc_actuator
from ._weights import DISTURBANCES, ERRORS, MEASUREMENTS, WIND_LEVELS, DesignWeights

__all__ = ["BENDING_FILTER_KEYS", "baseline_filters", "baseline_h1", "bending_filter_ss", "design_plant", "h1_hf_gain", "unweighted_plant", "with_h1"]


def _actuation(mission: Mission) -> control.StateSpace:
    """``beta_c -> [beta, beta_ddot]``: Pade delay then the nominal TVC actuator."""
    return control.series(pade_delay(delay_value(mission)), tvc_actuator(mission))


def unweighted_plant(mission: Mission, t: float, wind: str | None = None,
                     filters: dict | None = None) -> control.StateSpace:
    """Generalised plant ``P(s)`` of Fig. 8 without ``W_in``/``W_out`` (wind filter included).

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    wind : {None, "moderate", "severe"}
        None: the fifth input is the wind speed ``v_w`` [m/s]; a level: it is the unit white
        noise ``n_w`` into the Dryden filter of eq. 34 at ``t``.
    filters : dict, optional
        The fixed bending filters ``H3 H4`` (:func:`baseline_filters`, keys
        :data:`BENDING_FILTER_KEYS`) in series between the controller output ``beta_c`` and the
        delay and actuator; the error output ``beta_c`` stays the controller output (before the
        filters). None: no filters.

    Returns
    -------
    control.StateSpace
        Inputs ``DISTURBANCES + (beta_c,)``, outputs ``ERRORS + MEASUREMENTS`` (SI: rad, rad/s,
        m, m/s, Pa rad); no H1 (:func:`with_h1` adds it).

    Raises
    ------
    ValueError
        An unknown ``wind`` level, or bad ``filters`` (:func:`bending_filter_ss`).

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Fig. 8, eq. 34-35.
    """
    G = linearise(mission, t, modes=0)  # inputs beta, beta_ddot, v_w; outputs Qa, psi, psid, z, zd
    act = _actuation(mission)
    if filters is not None:
        act = control.series(bending_filter_ss(filters), act)
    M = diag(act, np.eye(1))  # [beta_c, v_w] -> [beta, beta_ddot, v_w]
    core = control.series(M, G)  # inputs [beta_c, v_w]
    A, Bc, Cc, Dc = (np.asarray(x, float) for x in (core.A, core.B, core.C, core.D))
    n = A.shape[0]
    nd = len(DISTURBANCES)
    B = np.zeros((n, nd + 1))
    B[:, 4] = Bc[:, 1]
    B[:, nd] = Bc[:, 0]
    Dcore = np.zeros((5, nd + 1))  # core outputs as functions of [d, u]
    Dcore[:, 4] = Dc[:, 1]
    Dcore[:, nd] = Dc[:, 0]
    iQ, ipsi, ipsid, iz, izd = range(5)
    rows_C, rows_D = [], []

    def out(core_row, extra=None):
        c = Cc[core_row].copy() if core_row is not None else np.zeros(n)
        d = Dcore[core_row].copy() if core_row is not None else np.zeros(nd + 1)
        for j, v in (extra or {}).items():
            d[j] += v
        rows_C.append(c)
        rows_D.append(d)

    # e
    out(ipsi, {0: -1.0})  # psi_e = psi_ins - psi_c
    out(ipsi)
    out(iz)
    out(izd)
    out(iQ)
    out(None, {nd: 1.0})  # beta_c = u
    # y = measured - commanded + noise
    for k, r in enumerate((ipsi, ipsid, iz, izd)):
        out(r, {k: -1.0, 5 + k: 1.0})
    P = control.ss(A, B, np.array(rows_C), np.array(rows_D))
    if wind is not None:
        Gw = _dryden(mission, t, wind)
        Win = diag(np.eye(4), Gw, np.eye(5))
        P = control.series(Win, P)
    return P


def _dryden(mission: Mission, t: float, level: str) -> control.StateSpace:
    from ..environment.wind import buildup_profile, dryden_filter

    if level not in WIND_LEVELS:
        raise ValueError(f"wind must be None or one of {WIND_LEVELS}, got {level!r}")
    op = operating_point(mission, t)
    v_wp = float(buildup_profile(op.h))
    return control.ss(dryden_filter(op.V, op.h, level, v_wp))


def design_plant(mission: Mission, t: float, weights: DesignWeights | None = None,
                 wind: str | None = None, h1: tuple[float, float] | None = None,
                 filters: dict | None = None) -> control.StateSpace:
    """Weighted generalised plant ``P~ = diag(W_out, I) P diag(W_in, I)`` (Fig. 8).

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    weights : DesignWeights, optional
        Weight parameters (default :meth:`DesignWeights.for_mission`).
    wind : {None, "moderate", "severe"}
        ``None`` (legacy: ``W_w`` scales ``v_w`` directly) or ``"moderate"``/``"severe"``:
        the Dryden filter of eq. 34 at the wind input, with ``V`` and ``h`` of the nominal
        trajectory at ``t`` and ``v_wp`` from the build-up envelope eq. 35. Then ``W_w`` is
        ``sigma_w`` (pass ``weights.replace(W_w=3)``).
    h1 : tuple of float, optional
        ``(w_z, w_p)`` [rad/s]: the fixed lead-lag ``H1 = (s/w_z + 1)/(s/w_p + 1)`` of the control law on the attitude
        measurement (the tuned law is then ``beta_c = Kp H1 psi_e + Kd psi_dot_e + ...``, the
        structure the gains are flown with, :mod:`vegasim.controller`); ``None``: no H1.
        :func:`baseline_h1` gives the baseline's.
    filters : dict, optional
        The fixed bending filters ``H3`` (notch) and ``H4`` (low-pass) of the control law at the
        TVC command (:func:`baseline_filters` gives the baseline's: keys
        :data:`BENDING_FILTER_KEYS`), in series between the tuned law's output ``beta_c`` and
        the delay and actuator; ``W_u`` still weights ``beta_c`` before the filters. ``None``:
        no filters (the paper's rigid design model).

    Returns
    -------
    control.StateSpace
        Inputs ``DISTURBANCES + ("beta_c",)`` (weighted, unit-size) and outputs
        ``ERRORS + ("y_psi_e", "y_psi_dot_e", "y_z_e", "y_z_dot_e")``; the last 4 outputs and
        the last input are ``y`` and ``u`` (``u`` in rad, ``y`` in SI).

    Raises
    ------
    ValueError
        An unknown ``wind`` level, bad ``h1`` or bad ``filters``.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 3.1-3.2, Fig. 7-8, eq. 24-34.
    """
    w = weights if weights is not None else DesignWeights.for_mission(mission)
    P = unweighted_plant(mission, t, wind, filters=filters)
    qa = float(mission.qalpha_max(operating_point(mission, t).mach))
    Win = diag(*w.input_weights(), np.eye(1))
    Wout = diag(*w.output_weights(qa), np.eye(4))
    Pw = with_h1(control.series(Win, P, Wout), h1)
    return control.ss(Pw.A, Pw.B, Pw.C, Pw.D, inputs=list(DISTURBANCES) + ["beta_c"],
                      outputs=list(ERRORS) + [f"y_{m}" for m in MEASUREMENTS],
                      name=f"design_t{t:g}".replace(".", "_"))


def with_h1(P: control.StateSpace, h1: tuple[float, float] | None) -> control.StateSpace:
    """A plant with the lead-lag ``H1 = (s/w_z + 1)/(s/w_p + 1)`` on its attitude measurement.

    Parameters
    ----------
    P : control.StateSpace
        A plant with outputs ``ERRORS + MEASUREMENTS`` (the attitude measurement ``y_psi_e``
        is the first of the last four).
    h1 : tuple of float or None
        ``(w_z, w_p)`` [rad/s]; None or ``w_z == w_p``: no H1.

    Returns
    -------
    control.StateSpace
        ``P`` with H1 in series on ``y_psi_e`` (``P`` itself without H1).

    Raises
    ------
    ValueError
        ``h1`` is not two positive finite frequencies.
    """
    if h1 is None or h1[0] == h1[1]:
        return P
    wz, wp = (float(x) for x in h1)
    if not (wz > 0 and wp > 0 and math.isfinite(wz) and math.isfinite(wp)):
        raise ValueError(f"h1 must be two positive frequencies (w_z, w_p) [rad/s], got {h1!r}")
    H1 = control.ss(control.tf([1.0 / wz, 1.0], [1.0 / wp, 1.0]))
    return control.series(P, diag(np.eye(len(ERRORS)), H1, np.eye(len(MEASUREMENTS) - 1)))


def baseline_h1(mission: Mission, t: float) -> tuple[float, float] | None:
    """The corner frequencies of the baseline's H1 at a design time.

    Parameters
    ----------
    mission : Mission
        The mission (its baseline rule, :func:`vegasim.controller.baseline_schedule`).
    t : float
        Design time [s].

    Returns
    -------
    tuple of float or None
        ``(w_z, w_p)`` [rad/s]; None when the mission has no baseline rule, ``t`` is not one of
        its points, or its H1 is the identity.
    """
    p = _baseline_point(mission, t)
    if p is None or p.h1_wz == p.h1_wp:
        return None
    return float(p.h1_wz), float(p.h1_wp)


def _baseline_point(mission: Mission, t: float):
    """The baseline's :class:`vegasim.controller.ControllerPoint` at the design time ``t``
    (``None`` when the mission has no baseline rule or ``t`` is not one of its points)."""
    from ..controller import baseline_schedule

    try:
        sched = baseline_schedule(mission)
    except (ValueError, FileNotFoundError):
        return None
    return next((p for p in sched.points if abs(p.t - t) < 1e-9), None)


#: the parameters of the fixed bending filters of :func:`design_plant` (``filters``): the fields of
#: :class:`vegasim.controller.ControllerPoint` that define ``H3`` and ``H4`` (rad/s, dampings)
BENDING_FILTER_KEYS = ("notch_w", "notch_zn", "notch_zd", "lp_w", "lp_zeta")


def baseline_filters(mission: Mission, t: float) -> dict | None:
    """The baseline's bending filters H3 H4 at a design time.

    Parameters
    ----------
    mission : Mission
        The mission (its baseline rule, :func:`vegasim.controller.baseline_schedule`).
    t : float
        Design time [s].

    Returns
    -------
    dict or None
        ``{notch_w [rad/s], notch_zn, notch_zd, lp_w [rad/s], lp_zeta}``
        (:data:`BENDING_FILTER_KEYS`); None when the mission has no baseline rule or ``t`` is
        not one of its points.
    """
    p = _baseline_point(mission, t)
    return None if p is None else {k: float(getattr(p, k)) for k in BENDING_FILTER_KEYS}


def bending_filter_ss(filters: dict) -> control.StateSpace:
    """The bending filters ``H4 H3`` of the control law as a SISO state space.

    The filters of :func:`vegasim.controller.filter_tfs`, the law the gains are flown with.

    Parameters
    ----------
    filters : dict
        Exactly the keys :data:`BENDING_FILTER_KEYS`: ``notch_w`` [rad/s], ``notch_zn``,
        ``notch_zd``, ``lp_w`` [rad/s], ``lp_zeta``; ``notch_w = 0`` or ``lp_w = 0`` disables
        that filter.

    Returns
    -------
    control.StateSpace
        ``H4 H3``, input and output in rad.

    Raises
    ------
    ValueError
        Other keys, or a value that is negative or not finite (a pole damping of 0).
    """
    from ..controller import ControllerPoint, filter_tfs

    if not isinstance(filters, dict) or set(filters) != set(BENDING_FILTER_KEYS):
        raise ValueError(f"filters must be a dict with the keys {BENDING_FILTER_KEYS}, got {filters!r}")
    vals = {k: float(filters[k]) for k in BENDING_FILTER_KEYS}
    bad = [k for k, v in vals.items() if not math.isfinite(v) or v < 0 or (k in ("notch_zd", "lp_zeta") and v == 0)]
    if bad:
        raise ValueError(f"filters: {bad[0]} must be finite and non-negative (dampings of poles positive), "
                         f"got {vals[bad[0]]!r}")
    f = filter_tfs(ControllerPoint(0.0, 0.0, 0.0, 0.0, 0.0, **vals))
    return control.ss(f["H4"] * f["H3"])


def _resolve_fixed(mission: Mission, t: float, h1, filters):
    """``h1`` and ``filters`` with ``"baseline"`` replaced by the baseline's at ``t``."""
    if isinstance(h1, str):
        if h1 != "baseline":
            raise ValueError(f"h1 must be 'baseline', None or (w_z, w_p), got {h1!r}")
        h1 = baseline_h1(mission, t)
    if isinstance(filters, str):
        if filters != "baseline":
            raise ValueError(f"filters must be 'baseline', None or a dict of {BENDING_FILTER_KEYS}, got {filters!r}")
        filters = baseline_filters(mission, t)
    return h1, filters


def h1_hf_gain(h1: tuple[float, float] | None) -> float:
    """High-frequency gain of H1: ``beta_c/psi_c -> Kp H1(inf)``, the structural ``h_u`` of ``W_u``.

    Parameters
    ----------
    h1 : tuple of float or None
        ``(w_z, w_p)`` [rad/s], or None (no H1).

    Returns
    -------
    float
        ``w_p / w_z`` (1 without H1), dimensionless.
    """
    return 1.0 if h1 is None else float(h1[1]) / float(h1[0])

