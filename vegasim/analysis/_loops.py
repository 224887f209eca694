"""The SISO TVC loop broken at the controller output, and its launcher margins (Table 2).

Signal chain (paper Fig. 6, Sec. 2.5; the loop is read as the paper reads it on Nichols charts)::

    beta_c --[delay]--> TVC actuator --(beta, beta_ddot)--> launcher (v_w = 0)
           --> [psi_ins, psi_dot_ins, z_ins, z_dot_ins] --> control law K --> beta_c'

With the references at zero the errors equal the measurements, so the control law closes
the chain as ``u = K P u`` -- *positive* feedback in the signal chain (errors are measured minus
reference, see :mod:`vegasim.controller`). In the negative-feedback convention ``1 + L`` of
:func:`synthesis.loop_margins` the open loop is therefore

    ``L(s) = -K(s) P(s)``,  ``P = G_ins(s) A(s) D(s)``

(``G_ins`` the launcher from ``[beta, beta_ddot]`` to the four INS outputs, ``A`` the actuator,
``D`` the delay). For the rigid body and a PD law, ``L(0) = -Kp |k1| / a6 < -1``: the loop starts
on the -180 deg line above 0 dB, which is the low-frequency gain margin of a launcher.

The delay is the 2nd-order Pade of eq. 21 (``delay="pade"``, a rational ``StateSpace``, used for
closed-loop eigenvalues) or the exact ``exp(-j w tau)`` (``delay="exact"``: a callable frequency
function, the reference for margins).

Flexible band
-------------
Rigid margins (DM, LF-GM, HF-GM) are read below ``flex_from`` and the bending margins (GMf, DMf)
above it. :func:`flex_band_edge` places ``flex_from`` at the geometric mean of the rigid
high-frequency -180 deg crossing (of the same controller on the rigid-body loop, ``modes=0``) and
the first bending frequency: half-way between the two on the log axis that a Nichols reading uses,
so that neither the rigid HF crossing nor the mode-1 peak (or the phase lag a notch adds just
below it) falls on the wrong side. The edge is clipped to ``[0.5, 0.85] omega_1``; if the rigid loop
has no HF crossing below ``omega_1`` the edge is ``0.7 omega_1``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import control
import numpy as np
import pandas as pd

from synthesis import LoopMargins, default_omega, loop_margins

from ..controller import ControllerPoint, GainSchedule, control_law
from ..mission import Mission
from ..plant import delay_value, linearise, operating_point, pade_delay, tvc_actuator

__all__ = ["ExactDelayLoop", "open_loop", "plant", "closed_loop_poles", "is_stable", "flex_band_edge",
           "point_margins", "LoopReading", "margins_table", "nominal_requirements", "loop_grid", "MARGIN_COLUMNS",
           "flex_edge", "mode_band_edges", "classify_modes"]

#: INS outputs fed back, in the order of the control-law inputs
_MEAS = ["psi_ins", "psi_dot_ins", "z_ins", "z_dot_ins"]
MARGIN_COLUMNS = ("lf_gm_db", "lf_gm_w", "dm_s", "wc", "hf_gm_db", "hf_gm_w", "gmf_db", "gmf_w",
                  "dmf_s", "dmf_w", "flex_from")


@dataclass(frozen=True)
class ExactDelayLoop:
    """Open loop with an exact transport delay: ``L(j w) = L_r(j w) exp(-j w tau)``.

    Callable on an array of frequencies [rad/s]; accepted by :func:`synthesis.loop_margins`
    and :func:`synthesis.plotting.nichols_chart`.

    Parameters
    ----------
    rational : control.StateSpace
        The delay-free SISO part ``L_r`` (negative-feedback convention of :func:`open_loop`).
    tau : float
        The transport delay [s].

    Notes
    -----
    The rational part is evaluated in modal form, ``sum_k r_k/(j w - lambda_k) + D`` with the
    residues ``r_k`` from one eigendecomposition (the margin reading calls the loop thousands of
    times, one frequency at a time, while root-finding); when the eigenvectors are too ill
    conditioned for that (``cond(V) > 1e8``) it falls back to one linear solve per frequency.
    """

    rational: control.StateSpace
    tau: float

    @functools.cached_property
    def _modal(self):
        A, B, C, D = (np.asarray(M, dtype=float) for M in (self.rational.A, self.rational.B,
                                                            self.rational.C, self.rational.D))
        if A.shape[0] == 0:
            return np.zeros(0), np.zeros(0), float(D[0, 0]), (A, B, C, D)
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) > 1e8:
            return None, None, float(D[0, 0]), (A, B, C, D)
        res = (C @ V)[0] * np.linalg.solve(V, B)[:, 0]
        return lam, res, float(D[0, 0]), (A, B, C, D)

    def __call__(self, omega) -> np.ndarray:
        """The response ``L(j w)`` at the frequencies ``omega``.

        Parameters
        ----------
        omega : float or array_like
            Frequencies [rad/s].

        Returns
        -------
        numpy.ndarray
            Complex response, of the shape of ``omega``.
        """
        w = np.asarray(omega, dtype=float)
        s = 1j * np.atleast_1d(w).ravel()
        lam, res, d, (A, B, C, _) = self._modal
        if lam is not None:
            h = (1.0 / (s[:, None] - lam[None, :])) @ res + d if lam.size else np.full(s.shape, d, dtype=complex)
        else:
            n = A.shape[0]
            x = np.linalg.solve(s[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (s.size, n, 1)))
            h = (C @ x)[:, 0, 0] + d
        return (h * np.exp(-s * self.tau)).reshape(np.shape(w))


def plant(mission: Mission, t: float, delta=None, modes: int = 2, delay: str | None = "pade"
          ) -> control.StateSpace:
    """The plant the control law sees: ``beta_c -> [psi_ins, psi_dot_ins, z_ins, z_dot_ins]``.

    Delay, TVC actuator and launcher in series, the wind input removed (``v_w = 0``).

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Time from liftoff [s].
    delta : dict, optional
        Uncertainty flags ``{flag: value}``, values in [-1, 1]: the Table 1 flags of the
        launcher, ``tau`` (delay) and ``TVC`` (actuator); missing flags and None are nominal.
    modes : int
        Number of bending modes in the launcher model.
    delay : {"pade", None}
        ``"pade"``: the 2nd-order Pade of eq. 21 in series; ``None``: no delay (the exact delay
        is then applied in the frequency domain by :func:`open_loop`).

    Returns
    -------
    control.StateSpace
        Input ``beta_c`` [rad]; outputs ``psi_ins`` [rad], ``psi_dot_ins`` [rad/s], ``z_ins``
        [m], ``z_dot_ins`` [m/s].

    Raises
    ------
    ValueError
        ``delay`` is neither ``"pade"`` nor None (and, from :func:`vegasim.linearise`, a time
        outside the ascent).

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 2.2-2.3, eq. 16-18 and 21.
    """
    G = linearise(mission, t, delta, modes)
    Gi = G[[G.output_labels.index(n) for n in _MEAS],
           [G.input_labels.index("beta"), G.input_labels.index("beta_ddot")]]
    P = control.series(tvc_actuator(mission, delta), Gi)
    if delay == "pade":
        P = control.series(pade_delay(delay_value(mission, delta)), P)
    elif delay is not None:
        raise ValueError(f"delay must be 'pade' or None, got {delay!r}")
    return P


def open_loop(mission: Mission, t: float, point: ControllerPoint, delta=None, modes: int = 2,
              delay: str = "pade") -> control.StateSpace | ExactDelayLoop:
    """Open loop broken at the controller output, negative-feedback convention: ``L = -K P``.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Time from liftoff [s].
    point : vegasim.controller.ControllerPoint
        The control law (gains and the filters H1, H3, H4).
    delta : dict, optional
        Uncertainty flags ``{flag: value}`` in [-1, 1] (Table 1, ``tau``, ``TVC``); None: nominal.
    modes : int
        Number of bending modes in the launcher model.
    delay : {"pade", "exact"}
        ``"pade"``: the 2nd-order Pade of eq. 21 in the loop; ``"exact"``: ``exp(-j w tau)``.

    Returns
    -------
    control.StateSpace or ExactDelayLoop
        ``"pade"``: a rational SISO ``StateSpace`` (input ``beta_c``, output ``-beta_c'``);
        ``"exact"``: an :class:`ExactDelayLoop`, a callable ``L(j w)``.

    Raises
    ------
    ValueError
        ``delay`` is neither ``"pade"`` nor ``"exact"``.

    Notes
    -----
    The closed loop of the launcher is stable iff ``1 + L`` satisfies the Nyquist criterion
    (equivalently, for ``delay="pade"``, iff :func:`closed_loop_poles` are in the left half-plane).

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 2.5 and Fig. 6 (the loop read on Nichols charts).
    """
    if delay not in ("pade", "exact"):
        raise ValueError(f"delay must be 'pade' or 'exact', got {delay!r}")
    P = plant(mission, t, delta, modes, delay="pade" if delay == "pade" else None)
    L = control.series(P, control_law(point))
    L = control.ss(L.A, L.B, -L.C, -L.D, inputs=["beta_c"], outputs=["-beta_c'"], name="L")
    if delay == "pade":
        return L
    return ExactDelayLoop(L, delay_value(mission, delta))


def closed_loop_poles(mission: Mission, t: float, point: ControllerPoint, delta=None,
                      modes: int = 2) -> np.ndarray:
    """Closed-loop eigenvalues with the Pade delay: the poles of ``L / (1 + L)``.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Time from liftoff [s].
    point : vegasim.controller.ControllerPoint
        The control law.
    delta : dict, optional
        Uncertainty flags ``{flag: value}`` in [-1, 1] (Table 1, ``tau``, ``TVC``); None: nominal.
    modes : int
        Number of bending modes in the launcher model.

    Returns
    -------
    numpy.ndarray
        Complex eigenvalues [1/s] of the closed loop (launcher, actuator, Pade delay, law).
    """
    L = open_loop(mission, t, point, delta, modes, delay="pade")
    return np.linalg.eigvals(L.A - L.B @ L.C / (1.0 + L.D[0, 0]))


def is_stable(mission: Mission, t: float, point: ControllerPoint, delta=None, modes: int = 2,
              tol: float = 1e-9) -> bool:
    """Whether the closed loop with the Pade delay is stable.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Time from liftoff [s].
    point : vegasim.controller.ControllerPoint
        The control law.
    delta : dict, optional
        Uncertainty flags ``{flag: value}`` in [-1, 1] (Table 1, ``tau``, ``TVC``); None: nominal.
    modes : int
        Number of bending modes in the launcher model.
    tol : float
        Stability threshold [1/s]: every eigenvalue must have ``Re < -tol``.

    Returns
    -------
    bool
        True when every eigenvalue of :func:`closed_loop_poles` has ``Re < -tol``.
    """
    return bool(np.all(closed_loop_poles(mission, t, point, delta, modes).real < -tol))


def loop_grid(L: control.StateSpace, points_per_decade: int = 400) -> np.ndarray:
    """Bracketing grid of a loop for the margin reading.

    Parameters
    ----------
    L : control.StateSpace
        The loop's rational part (for an :class:`ExactDelayLoop`, its ``rational``).
    points_per_decade : int
        Density of the log grid [points per decade].

    Returns
    -------
    numpy.ndarray
        Frequencies [rad/s]: :func:`synthesis.default_omega` of ``L`` (dense around the lightly
        damped bending poles and notch zeros), kept within 1e-3..1e3 rad/s.

    Notes
    -----
    The margins of :func:`synthesis.loop_margins` are crossings bracketed on this grid and then
    refined to solver tolerance: a crossing pair closer together than the grid spacing is missed.
    """
    w = default_omega(L, points_per_decade)
    return w[(w >= 1e-3) & (w <= 1e3)]


def flex_band_edge(mission: Mission, t: float, point: ControllerPoint, delta=None) -> float:
    """Lower edge of the flexible band (module docstring): ``sqrt(w_hf,rigid omega_1)``, clipped.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Time from liftoff [s].
    point : vegasim.controller.ControllerPoint
        The control law.
    delta : dict, optional
        Uncertainty flags ``{flag: value}`` in [-1, 1] (Table 1, ``tau``, ``TVC``); None: nominal.

    Returns
    -------
    float
        ``flex_from`` [rad/s]: :func:`flex_edge` of the HF -180 deg crossing of the same law on
        the rigid loop (``modes=0``, exact delay) and of the first bending frequency at ``t``.
    """
    op = operating_point(mission, t, delta)
    w1 = float(op.omega_q[0])
    rigid = open_loop(mission, t, point, delta, modes=0, delay="exact")
    m = loop_margins(rigid, omega=loop_grid(rigid.rational))
    return flex_edge(m.hf_gm_w, w1)


def flex_edge(w_hf: float, w1: float) -> float:
    """The rule of :func:`flex_band_edge` from the rigid HF crossing and the first bending frequency.

    Parameters
    ----------
    w_hf : float
        The rigid loop's high-frequency -180 deg crossing [rad/s] (NaN or inf when there is none).
    w1 : float
        The first bending frequency ``omega_1`` [rad/s].

    Returns
    -------
    float
        ``sqrt(w_hf w1)`` clipped to ``[0.5, 0.85] w1`` [rad/s]; ``0.7 w1`` when ``w_hf`` is not
        finite or not below ``w1``.
    """
    if not (math.isfinite(w_hf) and w_hf < w1):
        return 0.7 * w1
    return float(np.clip(math.sqrt(w_hf * w1), 0.5 * w1, 0.85 * w1))


def nominal_requirements(mission: Mission, kind: str = "nominal") -> dict[str, float]:
    """The Table 2 rigid and flexible margin bounds of the mission.

    Parameters
    ----------
    mission : Mission
        The mission (its ``mission.toml [requirements]``).
    kind : {"nominal", "dispersed"}
        Which column of Table 2.

    Returns
    -------
    dict
        ``lf_gm_db_min`` [dB], ``dm_s_min`` [s], ``hf_gm_db_max`` [dB], ``gmf_db_max`` [dB],
        ``dmf_s_min`` [s], keyed as :meth:`synthesis.LoopMargins.check` expects.

    Raises
    ------
    KeyError
        ``kind`` is not a column of the mission's requirements.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Table 2.
    """
    r = mission.values["requirements"]
    return {"lf_gm_db_min": r[f"lf_gm_{kind}"], "dm_s_min": r[f"dm_{kind}"],
            "hf_gm_db_max": r[f"hf_gm_{kind}"], "gmf_db_max": r[f"gmf_{kind}"],
            "dmf_s_min": r[f"dmf_{kind}"]}


@dataclass(frozen=True)
class LoopReading:
    """Margins of one loop with the bending modes classified one by one (SI: dB, s, rad/s).

    Each mode ``i`` is read in its own band ``[e_i, e_{i+1})`` (``e_0 = flex_from``,
    ``e_i = sqrt(omega_{i-1} omega_i)``, last band open): a mode whose band peak stays below
    0 dB is *gain-stabilised* and must meet GMf; one that reaches 0 dB is *phase-stabilised* and
    must meet DMf (Table 2).

    Parameters
    ----------
    rigid : synthesis.LoopMargins
        Margins over the whole loop (its ``gmf_db``/``dmf_s`` cover the whole flexible band).
    mode_peak_db : tuple of float
        Peak loop gain in each mode's band [dB].
    mode_dmf_s : tuple of float
        Delay margin of each mode's band [s] (``+inf`` when the band never reaches 0 dB).
    mode_phase_stabilised : tuple of bool
        Whether each mode's band peak exceeds 0 dB.
    gmf_db : float
        Largest band peak over the gain-stabilised modes [dB] (``-inf`` if none).
    gmf_w : float
        Frequency of that peak [rad/s] (NaN if none).
    dmf_s : float
        Smallest delay margin over the phase-stabilised modes [s] (``+inf`` if none).
    dmf_w : float
        Frequency of that crossing [rad/s] (NaN if none).
    flex_from : float
        Lower edge of the flexible band [rad/s].

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Table 2 (GMf, DMf).
    """

    rigid: LoopMargins
    mode_peak_db: tuple[float, ...]
    mode_dmf_s: tuple[float, ...]
    mode_phase_stabilised: tuple[bool, ...]
    gmf_db: float
    gmf_w: float
    dmf_s: float
    dmf_w: float
    flex_from: float

    def row(self) -> dict:
        """The reading as one table row.

        Returns
        -------
        dict
            :data:`MARGIN_COLUMNS` (rigid margins from ``rigid``, GMf/DMf from the mode
            classification) and per mode ``mode<i>_peak_db`` [dB], ``mode<i>_dmf_s`` [s],
            ``mode<i>_stab`` (``"gain"`` or ``"phase"``).
        """
        r = self.rigid
        out = {"lf_gm_db": r.lf_gm_db, "lf_gm_w": r.lf_gm_w, "dm_s": r.dm_s, "wc": r.wc,
               "hf_gm_db": r.hf_gm_db, "hf_gm_w": r.hf_gm_w, "gmf_db": self.gmf_db, "gmf_w": self.gmf_w,
               "dmf_s": self.dmf_s, "dmf_w": self.dmf_w, "flex_from": self.flex_from}
        for i, (pk, d, ph) in enumerate(zip(self.mode_peak_db, self.mode_dmf_s,
                                            self.mode_phase_stabilised), start=1):
            out[f"mode{i}_peak_db"] = pk
            out[f"mode{i}_dmf_s"] = d
            out[f"mode{i}_stab"] = "phase" if ph else "gain"
        return out

    def check(self, req: dict) -> dict[str, bool]:
        """Pass/fail per Table 2 bound.

        Parameters
        ----------
        req : dict
            Bounds keyed as :meth:`synthesis.LoopMargins.check` (``lf_gm_db_min`` [dB],
            ``dm_s_min`` [s], ``hf_gm_db_max`` [dB], ``gmf_db_max`` [dB], ``dmf_s_min`` [s]);
            e.g. :func:`nominal_requirements`. Keys may be left out.

        Returns
        -------
        dict
            ``{key: bool}`` for each bound given; GMf and DMf judged on the mode classification.
        """
        out = self.rigid.check({k: v for k, v in req.items() if k in ("lf_gm_db_min", "dm_s_min",
                                                                      "hf_gm_db_max")})
        if "gmf_db_max" in req:
            out["gmf_db_max"] = bool(self.gmf_db <= req["gmf_db_max"])
        if "dmf_s_min" in req:
            out["dmf_s_min"] = bool(self.dmf_s >= req["dmf_s_min"])
        return out


def point_margins(mission: Mission, t: float, point: ControllerPoint, delta=None, modes: int = 2,
                  delay: str = "exact", flex_from: float | None = None) -> LoopReading:
    """Table 2 margins of the loop at ``t``, the bending modes read one by one.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Time from liftoff [s].
    point : vegasim.controller.ControllerPoint
        The control law.
    delta : dict, optional
        Uncertainty flags ``{flag: value}`` in [-1, 1] (Table 1, ``tau``, ``TVC``); None: nominal.
    modes : int
        Number of bending modes in the launcher model.
    delay : {"exact", "pade"}
        The delay in the loop (:func:`open_loop`); the exact delay is the reference for margins.
    flex_from : float, optional
        Lower edge of the flexible band [rad/s]; default :func:`flex_band_edge`.

    Returns
    -------
    LoopReading
        Rigid margins and the per-mode readings (SI: dB, s, rad/s).

    Notes
    -----
    The margins are crossings bracketed on :func:`loop_grid` and refined to solver tolerance
    (:func:`synthesis.loop_margins`): readings of the frequency response, not bounds.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Table 2, Sec. 2.5.
    """
    L = open_loop(mission, t, point, delta, modes, delay)
    rational = L.rational if isinstance(L, ExactDelayLoop) else L
    if flex_from is None:
        flex_from = flex_band_edge(mission, t, point, delta)
    grid = loop_grid(rational)
    rigid = loop_margins(L, flex_from=flex_from, omega=grid)
    wq = np.asarray(operating_point(mission, t, delta).omega_q[:modes], dtype=float)
    edges = mode_band_edges(flex_from, wq)
    bands = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        mi = loop_margins(L, flex_from=lo, omega=grid[grid < hi])
        bands.append((mi.gmf_db, mi.gmf_w, mi.dmf_s, mi.dmf_w))
    return classify_modes(rigid, bands, flex_from)


def mode_band_edges(flex_from: float, omega_q) -> list[float]:
    """Band edges of the bending modes (:class:`LoopReading`).

    Parameters
    ----------
    flex_from : float
        Lower edge of the flexible band [rad/s].
    omega_q : array_like
        Bending frequencies [rad/s], in increasing order.

    Returns
    -------
    list of float
        ``[flex_from, sqrt(w_1 w_2), ..., inf]`` [rad/s]: one more edge than modes.
    """
    wq = np.asarray(omega_q, dtype=float)
    return [float(flex_from)] + [math.sqrt(a * b) for a, b in zip(wq[:-1], wq[1:])] + [math.inf]


def classify_modes(rigid: LoopMargins, bands, flex_from: float) -> LoopReading:
    """Classify the bending modes from their band readings.

    A band peaking above 0 dB is phase-stabilised (held to DMf), else gain-stabilised (GMf).

    Parameters
    ----------
    rigid : synthesis.LoopMargins
        Margins of the whole loop.
    bands : iterable of tuple
        One ``(peak_db [dB], peak_w [rad/s], dmf_s [s], dmf_w [rad/s])`` per mode band.
    flex_from : float
        Lower edge of the flexible band [rad/s].

    Returns
    -------
    LoopReading
        The reading with GMf the largest gain-stabilised peak and DMf the smallest
        phase-stabilised delay margin.
    """
    peaks, dmfs, phase = [], [], []
    gmf = (-math.inf, math.nan)
    dmf = (math.inf, math.nan)
    for pk_db, pk_w, d_s, d_w in bands:
        peaks.append(float(pk_db))
        dmfs.append(float(d_s))
        ph = bool(pk_db > 0.0)
        phase.append(ph)
        if ph and d_s < dmf[0]:
            dmf = (float(d_s), float(d_w))
        if not ph and pk_db > gmf[0]:
            gmf = (float(pk_db), float(pk_w))
    return LoopReading(rigid, tuple(peaks), tuple(dmfs), tuple(phase), gmf[0], gmf[1], dmf[0], dmf[1],
                       float(flex_from))


def margins_table(mission: Mission, schedule: GainSchedule, delta=None, delay: str = "exact",
                  modes: int = 2, times=None, requirements: dict | None = None) -> pd.DataFrame:
    """Margins of a schedule at the design points, one row per point (SI: dB, s, rad/s).

    The controller at ``t`` is ``schedule.at(v_ng(t))`` (the design point itself when the schedule
    was designed there).

    Parameters
    ----------
    mission : Mission
        The mission.
    schedule : vegasim.controller.GainSchedule
        The gain schedule.
    delta : dict, optional
        Uncertainty flags ``{flag: value}`` in [-1, 1] (Table 1, ``tau``, ``TVC``); None: nominal.
    delay : {"exact", "pade"}
        The delay in the loop for the margins (stability is always judged with the Pade delay).
    modes : int
        Number of bending modes in the launcher model.
    times : float or array_like, optional
        Times from liftoff [s]; default the mission's design points.
    requirements : dict, optional
        Bounds keyed as :meth:`synthesis.LoopMargins.check`; default the mission's nominal
        Table 2 bounds (:func:`nominal_requirements`).

    Returns
    -------
    pandas.DataFrame
        Columns ``t`` [s], :data:`MARGIN_COLUMNS` (GMf over the gain-stabilised modes, DMf over
        the phase-stabilised ones, see :class:`LoopReading`), per mode ``mode<i>_peak_db`` (peak
        over the mode's band, which may be the tail of the mode below), ``mode<i>_dmf_s`` and
        ``mode<i>_stab`` (``"gain"``/``"phase"``), ``stable`` (closed-loop eigenvalues with the
        Pade delay), one boolean ``pass_<requirement>`` per bound and ``pass_all`` (all bounds
        and stability).

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Table 2, Fig. 16a and 17 (nominal).
    """
    req = nominal_requirements(mission) if requirements is None else dict(requirements)
    times = mission.design_points if times is None else np.atleast_1d(times)
    rows = []
    for t in times:
        op = operating_point(mission, float(t), delta)
        pt = schedule.at(op.v_ng)
        m = point_margins(mission, float(t), pt, delta, modes, delay)
        checks = m.check(req)
        row = {"t": float(t), **m.row(), "stable": is_stable(mission, float(t), pt, delta, modes)}
        row.update({f"pass_{k}": v for k, v in checks.items()})
        row["pass_all"] = bool(row["stable"] and all(checks.values()))
        rows.append(row)
    return pd.DataFrame(rows)


