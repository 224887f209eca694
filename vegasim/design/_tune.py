"""One design point of the VEGA structured H-infinity design: the tuning and its hard goals.

:func:`tune_point` tunes the four gains ``K = [Kp, Kd, Kz, Kzd]`` of the control law on the
weighted design plant of :func:`vegasim.design.design_plant` (paper Fig. 7-8; by default with the
baseline's fixed filters H1, H3 H4 of the point) with :func:`synthesis.hinfstruct`: random starts
in the box :data:`vegasim.design.K_BOUNDS`, never the baseline gains (paper Sec. 3.2), scaled by
:data:`vegasim.design.K_SCALE`, on an explicit frequency grid, the result certified against the
exact norm to :data:`TUNE_TOL`. Its ``gamma`` is the exact H-infinity norm of the weighted closed
loop at the gains found: a local optimum of a non-convex problem, not the global one.

:func:`margin_goals` turns the Table 2 margins of the flexible loop (:func:`flexible_design_loop`:
both bending modes, actuator, Pade delay, the fixed filters of the point) into hard goals of the
same tuner (``constraints``), which the wind designs of ``vega tune`` use; the exact margins are
read after the tuning (:func:`vegasim.analysis.point_margins`), never assumed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np

from synthesis import HinfstructResult, hinfstruct
from synthesis.weights import diag

from ..mission import Mission
from ..plant import operating_point
from ._plant import _resolve_fixed, design_plant
from ._weights import GAINS, K_BOUNDS, K_SCALE, DesignWeights

__all__ = ["S_BOUND", "TUNE_TOL", "TunePoint", "flexible_design_loop", "margin_goals", "tune_point"]


@dataclass(frozen=True)
class TunePoint:
    """Result of :func:`tune_point` at one design time.

    Parameters
    ----------
    t : float
        Design time [s].
    K : numpy.ndarray
        The tuned gains ``(Kp [rad/rad], Kd [rad/(rad/s)], Kz [rad/m], Kzd [rad/(m/s)])``.
    gamma : float
        Exact H-infinity norm of the weighted closed loop at ``K`` (a local optimum).
    gamma_grid : float
        The norm on the tuning's frequency grid (a lower bound on ``gamma``).
    weights : DesignWeights
        The weights of the design plant.
    wind : str or None
        The Dryden turbulence level at the wind input (None: legacy).
    result : synthesis.HinfstructResult
        The tuner's full result (starts, goals, certificate).
    """

    t: float
    K: np.ndarray  # (Kp, Kd, Kz, Kzd)
    gamma: float  # exact norm of the returned closed loop
    gamma_grid: float
    weights: DesignWeights
    wind: str | None
    result: HinfstructResult = field(repr=False, compare=False)

    def gains(self) -> dict:
        """The tuned gains by name.

        Returns
        -------
        dict
            ``{"Kp": ..., "Kd": ..., "Kz": ..., "Kzd": ...}`` (rad/rad, rad/(rad/s), rad/m,
            rad/(m/s)).
        """
        return dict(zip(GAINS, (float(k) for k in self.K)))


def _grid(P: control.StateSpace) -> np.ndarray:
    # fixed, explicit grid (rad/s): the rigid/TVC/delay dynamics lie in 1e-3..1e3
    return np.logspace(-3, 3, 100)


#: certification tolerance of :func:`tune_point` (gridded vs exact norm): the calibration is done
#: at this tolerance, and a looser one moves the tuned gains measurably (figures: docs/results.md)
TUNE_TOL = 1e-4


def tune_point(mission: Mission, t: float, weights: DesignWeights | None = None, wind: str | None = None,
               starts: int = 5, seed: int = 0, omega: np.ndarray | None = None, h1="baseline",
               filters="baseline", **kw) -> TunePoint:
    """Structured H-infinity tuning of ``K = [Kp, Kd, Kz, Kzd]`` at one design time.

    Random starts in the box :data:`K_BOUNDS` (never the baseline gains), scaled by
    :data:`K_SCALE`.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    weights : DesignWeights, optional
        Weight parameters (default :meth:`DesignWeights.for_mission`).
    wind : {None, "moderate", "severe"}
        Dryden filter at the wind input (:func:`vegasim.design.design_plant`); None: legacy.
    starts : int
        Number of random starts.
    seed : int
        Seed of the random starts.
    omega : numpy.ndarray, optional
        Frequency grid of the tuning [rad/s]; default 100 log-spaced points over 1e-3..1e3 rad/s.
    h1 : "baseline", None or tuple of float
        The fixed H1 ``(w_z, w_p)`` [rad/s] on the attitude measurement; ``"baseline"``: the
        baseline's at ``t`` (:func:`vegasim.design.baseline_h1`); None: no H1.
    filters : "baseline", None or dict
        The fixed bending filters H3 H4 (:data:`vegasim.design.BENDING_FILTER_KEYS`);
        ``"baseline"``: the baseline's at ``t``; None: none (the paper's rigid model).
    **kw
        Passed to :func:`synthesis.hinfstruct` (e.g. ``constraints`` from :func:`margin_goals`);
        ``tol`` defaults to :data:`TUNE_TOL`, ``K_scale`` and ``K_bounds`` to :data:`K_SCALE`
        and :data:`K_BOUNDS`.

    Returns
    -------
    TunePoint
        The gains, the exact and gridded norms and the tuner's result.

    Raises
    ------
    ValueError
        ``h1`` or ``filters`` is a string other than ``"baseline"``, or an invalid value.

    Notes
    -----
    ``gamma`` is the exact H-infinity norm of the weighted closed loop at the gains found: a
    local optimum over the random starts, certified (its value, not its optimality).

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 3.2 (5 random starts, never the baseline gains).
    """
    w = weights if weights is not None else DesignWeights.for_mission(mission)
    h1, filters = _resolve_fixed(mission, t, h1, filters)
    P = design_plant(mission, t, w, wind, h1=h1, filters=filters)
    om = _grid(P) if omega is None else omega
    kw.setdefault("tol", TUNE_TOL)
    kw.setdefault("K_scale", K_SCALE)
    kw.setdefault("K_bounds", K_BOUNDS)
    res = hinfstruct(P, 4, 1, starts=starts, seed=seed, omega=om, **kw)
    return TunePoint(float(t), np.asarray(res.K, float).ravel(), float(res.gamma), float(res.gamma_grid),
                     w, wind, res)


#: bound on the sensitivity of each perturbed loop of :func:`margin_goals`: the loop with the
#: gain scaled to the margin (or the extra delay) must be stable *and* keep ``|1 + L|`` above
#: ``1/S_BOUND`` = 0.02, i.e. the margin is met with about 0.17 dB to spare (what the baseline's
#: own perturbed loop reads: docs/results.md)
S_BOUND = 50.0


def flexible_design_loop(mission: Mission, t: float, point) -> control.StateSpace:
    """``beta_c -> y`` of the flexible loop seen by the four gains.

    The fixed filters of ``point`` (H3 H4 at the TVC command, H1 on the attitude measurement)
    around :func:`vegasim.analysis.plant` (both bending modes, TVC actuator, Pade delay), so that
    ``u = K y`` with ``K = [Kp, Kd, Kz, Kzd]`` is the law of ``point`` with new gains (the same
    signals as the design plant's ``u`` and ``y``).

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    point : vegasim.controller.ControllerPoint
        The control law whose filters are kept (its gains are not used).

    Returns
    -------
    control.StateSpace
        Input ``beta_c`` [rad], outputs ``psi_e`` (through H1) [rad], ``psi_dot_e`` [rad/s],
        ``z_e`` [m], ``z_dot_e`` [m/s] (references zero).
    """
    from ..analysis import plant
    from ..controller import filter_tfs

    f = filter_tfs(point)
    Gf = plant(mission, t, modes=2, delay="pade")
    Fu = control.ss(f["H3"] * f["H4"])
    Fy = diag(control.ss(f["H1"]), np.eye(3))
    return control.series(Fu, Gf, Fy)


def margin_goals(mission: Mission, t: float, point, kind: str = "nominal",
                 s_bound: float = S_BOUND, mode_goals: bool = False) -> dict[str, control.StateSpace]:
    """Hard goals (:func:`synthesis.hinfstruct` ``constraints``) for the Table 2 margins of the flexible loop.

    The loop has the fixed filters of ``point`` and the tuned gains.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    point : vegasim.controller.ControllerPoint
        The control law whose filters are kept (and whose reading decides which modes are
        gain-stabilised, for ``mode_goals``).
    kind : {"nominal", "dispersed"}
        Which Table 2 bounds (:func:`vegasim.analysis.nominal_requirements`).
    s_bound : float
        Bound on ``|S_i|`` of each perturbed loop (dimensionless).
    mode_goals : bool
        Also a goal per gain-stabilised bending mode (see below).

    Returns
    -------
    dict
        ``{goal name: control.StateSpace}``: the plants of :func:`synthesis.goals.sensitivity_plant`
        to be closed by the tuned gains, one per margin (and mode).

    Notes
    -----
    Each goal is a perturbed copy of the loop :func:`flexible_design_loop` that must stay stable
    with ``|S_i| <= s_bound`` (:func:`synthesis.goals.sensitivity_plant`; the tuner also keeps
    every constraint loop stable):

    * ``LF gain margin``: the loop gain scaled by ``10^(-LF/20)`` (the gain may drop by LF dB);
    * ``HF gain margin``: scaled by ``10^(-HF/20)`` (``HF`` is negative: the gain may rise by
      ``|HF|`` dB);
    * ``delay margin``: an extra delay ``DM`` (6th-order Pade) in the loop;
    * with ``mode_goals``, ``mode i gain-stabilised``: for each mode the reading of ``point``
      gain-stabilises, ``|T_i| <= g/(1 + g)`` at its frequency (``g = 10^(GMf/20)``, a band-pass
      weight of damping 0.15 on ``T_i``): ``|L| <= |T|/(1 - |T|) = g`` there. Sufficient, not
      necessary, and conservative near -180 deg: the vv05-like baseline, whose GMf meets its
      bound with margin, violates it (figures: docs/results.md), so it is off by default and GMf
      is read by the exact check.

    Stability at the scaled gains and delay is necessary for the margins and sufficient for a
    loop whose stable gain set is one interval; the exact margins (:func:`vegasim.analysis.point_margins`,
    exact delay) are read after the tuning and reported, never assumed.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Table 2 (the bounds; imposing them as hard goals
    is this project's choice, not the paper's).
    """
    from synthesis.goals import sensitivity_plant

    from ..analysis import nominal_requirements, point_margins

    req = nominal_requirements(mission, kind)
    G = flexible_design_loop(mission, t, point)
    inv = 1.0 / float(s_bound)
    g_lo = 10 ** (-req["lf_gm_db_min"] / 20)
    g_hi = 10 ** (-req["hf_gm_db_max"] / 20)
    tau = float(req["dm_s_min"])
    d = control.ss(control.tf(*control.pade(tau, 6)))
    goals = {
        f"LF gain margin {req['lf_gm_db_min']:g} dB": sensitivity_plant(g_lo * G, inv),
        f"HF gain margin {req['hf_gm_db_max']:g} dB": sensitivity_plant(g_hi * G, inv),
        f"delay margin {1e3 * tau:g} ms": sensitivity_plant(control.series(d, G), inv),
    }
    if not mode_goals:
        return goals
    g = 10 ** (req["gmf_db_max"] / 20)
    t_max = g / (1 + g)
    wq = np.asarray(operating_point(mission, t).omega_q, float)
    reading = point_margins(mission, t, point)
    for i, phase in enumerate(reading.mode_phase_stabilised):
        if phase:  # the delay-margin goal (DM >= DMf) covers a phase-stabilised mode's crossing
            continue
        w, zb = float(wq[i]), 0.15
        Wb = control.tf([2 * zb * w / t_max, 0.0], [1.0, 2 * zb * w, w**2])
        goals[f"mode {i + 1} gain-stabilised (GMf {req['gmf_db_max']:g} dB)"] = sensitivity_plant(G, Wb, kind="T")
    return goals

