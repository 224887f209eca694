"""One closed-loop nonlinear flight: liftoff (t0 = 1 s) to burnout (the mission's burn time).

:func:`simulate` flies the symbolic yaw-plane model of :mod:`vegasim.plant` with a gain schedule,
a wind and uncertainty flags, and returns a :class:`FlightResult` (history, metrics, status). It
prepares the inputs of every control period (parameters, wind, sensor noise, the control law's
coefficients) and runs them through the compiled kernel of :func:`vegasim.sim.flight_kernel`
(the loop of one period, the delay, the actuator limits and the discrete law are documented
there); ``backend="scipy"`` runs the same loop in Python with ``solve_ivp`` instead, a peer for
checks.

Modelling choices (see also :func:`simulate`):

* **Start.** The model is singular at ``V = 0``; the flight starts at ``t0 = 1 s`` (on the
  bundled vv05-like a few m/s and about a metre up: docs/results.md) from the trim (zero state),
  with the controller running.
* **Scheduling.** Gains and filter *parameters* (``Kp, Kd, Kz, Kzd``, H1 corner frequencies,
  notch, low-pass) are interpolated linearly in ``v_ng`` at every period, then discretised by
  the kernel. ``v_ng`` is the dispersed non-gravitational velocity
  ``v_ng,nom + int (acc - acc_nom) dt``.
* **Mach** (for the Qalpha envelope) is the nominal Mach scaled by the dispersed speed
  ``V/V_nom`` (sound speed of the nominal altitude at that time); wind is sampled along the
  nominal ``h(t)`` and the dispersed ``V(t)``.
* **Parameters** ``p(t) = p0(t) + sigma(t) delta`` on the control grid (the affine map of
  the model's ``params`` Function, on numbers: formed period by period by the lane kernel's
  driver, or in numpy for the scalar kernel, with the same operations and bits; the tests check
  both against the Function), held inside
  each period at the mean of its two end values by the kernel (:mod:`vegasim.sim._kernel`); the
  wind ``v_w`` (sampled at the control instants) varies linearly inside the period.
* **Sensor noise**: 1-sigma white noise ``0.02 deg, 0.1 deg/s, 0.01 m, 0.001 m/s``
  (:data:`vegasim.sim.NOISE_STD`, the ``W_n`` levels of eq. 25) on ``psi_ins, psi_dot_ins, z_ins,
  z_dot_ins``, one sample per control period, seeded.
* **Divergence and numerics.** A run leaving :data:`DIVERGENCE_LIMITS` is ``"diverged"``; a
  run whose RK4 sub-step lies outside the stability region of a stiff part
  (:func:`integration_check`) or that overflows is ``"numerical"``: a blow-up of the
  integration, not of the flight.

History rows are the control instants ``t_k``; norms are taken on these samples
(``_inf`` = max |.|, ``_rms`` = root mean square over the samples, i.e. the 2-norm divided
by sqrt(number of samples)).
"""
from __future__ import annotations

import dataclasses
import inspect
import math
import os
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import pandas as pd

from ..controller import resolve_controller
from ..mission import FLAGS, Mission, load_mission
from ..plant import T_START, actuator_parameters, build_model, check_delta, state_names
from ._kernel import CHUNK, N_BUFFER, N_SUB, controller_coefficients, flight_kernel
from ._lanes import lane_kernel
from ._setup import _grid, _interp_rows, _lane_input, _p_column, _p_value, _Setup, _setup  # noqa: F401 (tests)

__all__ = ["DIVERGENCE_LIMITS", "FlightResult", "integration_check", "portable_wind", "simulate",
           "simulate_many"]



#: a run is "diverged" when |psi| [rad], |z| [m] or |q_i| exceed these, or a value is not finite
DIVERGENCE_LIMITS = {"psi": math.radians(30.0), "z": 1.0e4, "q": 1.0e3}


@dataclass(frozen=True, eq=False)
class FlightResult:
    """One closed-loop flight (:func:`simulate`).

    Parameters
    ----------
    history : pandas.DataFrame or None
        None for :func:`~vegasim.sim.run_batch` results without ``keep_history``. One row per
        control instant (SI units, radians): ``t, mach, h, Q, V, v_ng, alpha,
        Qalpha, qalpha_max, beta, beta_dot, beta_c, beta_u`` (delayed command at the actuator),
        ``psi, psi_dot, z, z_dot, q1.., q1_dot..``, ``psi_e, psi_dot_e, z_e, z_dot_e``
        (true INS errors, measured minus reference), ``psi_e_meas`` .. (with noise, what the
        controller sees) and ``v_w``.
    metrics : dict
        ``<sig>_inf`` (max |.|) and ``<sig>_rms`` (RMS over the samples) for ``Qalpha, beta,
        psi_e, z, z_dot``; ``qalpha_margin`` = min over the flight of
        ``(envelope(Mach) - |Qalpha|)/envelope``; Table 2 checks ``z_ok, z_dot_ok, beta_ok,
        qalpha_ok`` (booleans, False for a diverged run).
    status : str
        ``"ok"``, ``"diverged"`` (the flight left the divergence bounds :data:`DIVERGENCE_LIMITS`)
        or ``"numerical"`` (the integration blew up, not the flight: a stiff actuator or bending
        mode outside the stability region of the RK4 sub-step, or a non-finite state; ``note``
        says which); metrics and checks of a ``"numerical"`` run are those of a diverged one.
    t_end : float
        Last simulated time [s] (the first sample out of bounds for a diverged run).
    delta : dict
        The flags ``{flag: value}`` flown.
    wind : object
        The wind spec as a record stores it (:func:`portable_wind`).
    seed : int or None
        Seed of the turbulence and the sensor noise.
    controller : str
        Controller name or path.
    options : dict
        The other simulation options (``dt`` [s], ``n_sub``, ``t0`` [s], ``t_end`` [s],
        ``modes``, ``backend``, ``noise``, ``freeze_t``, ``tau`` [s], ``mission``, ``x0``,
        ``limits``).
    note : str
        Why a run is ``"numerical"`` (empty otherwise).
    """

    history: pd.DataFrame
    metrics: dict
    status: str
    t_end: float
    delta: dict
    wind: Any
    seed: Any
    controller: str
    options: dict = dataclasses.field(default_factory=dict)
    note: str = ""

    def to_pandas(self) -> pd.DataFrame:
        """The history table.

        Returns
        -------
        pandas.DataFrame or None
            :attr:`history` (SI units, radians; None when it was not kept).
        """
        return self.history

    def inputs(self) -> dict:
        """The inputs that reproduce this run.

        Returns
        -------
        dict
            ``delta``, ``wind``, ``seed``, ``controller``, ``options`` (JSON-serialisable).
        """
        return {"delta": self.delta, "wind": self.wind, "seed": self.seed, "controller": self.controller,
                "options": self.options}

    def plot(self, mission: Mission | None = None):
        """Fig. 10-style plots: Qalpha [kPa deg] versus Mach with the envelope, beta [deg] versus t.

        A convenience that forwards to :func:`vegasim.plots.plot_flight` (the plots layer,
        imported on use).

        Parameters
        ----------
        mission : Mission, optional
            The mission (for the envelope and the deflection limit); default the one named in
            :attr:`options`.

        Returns
        -------
        tuple of matplotlib.figure.Figure
            ``(fig_qalpha, fig_beta)`` (no pyplot).

        Raises
        ------
        ValueError
            The result kept no history.
        """
        from ..plots import plot_flight  # the one upward import, declared in pyproject.toml

        return plot_flight(self, mission)


def _run_kernel(su: _Setup, modes: int, T: float, n_sub: int, backend: str, limits):
    kern, used = flight_kernel(modes, T, n_sub, backend)
    nx = 4 + 2 * modes
    n = len(su.t) - 1
    nchunk = -(-n // CHUNK)
    npad = nchunk * CHUNK
    npar = su.p.shape[1]
    # the per-period inputs, column k for period k (Fortran order: one chunk is one contiguous block)
    W = np.empty((2 * npar + 2 + 4 + su.law.shape[1], npad), order="F")
    W[:npar, :n] = su.p[:n].T
    W[npar:2 * npar, :n] = su.p[1:n + 1].T
    W[2 * npar, :n] = su.v_w[:n]
    W[2 * npar + 1, :n] = su.v_w[1:n + 1]
    W[2 * npar + 2:2 * npar + 6, :n] = su.noise.T
    W[2 * npar + 6:, :n] = su.law.T
    if npad > n:  # padding periods after the flight: the last period repeated, no noise
        W[:, n:] = W[:, n - 1:n]
        W[2 * npar + 2:2 * npar + 6, n:] = 0.0
    nX = nx + 7 + N_BUFFER
    Xs = np.zeros((nX, npad + 1), order="F")  # column k = state at t_k
    O = np.full((12, npad), np.nan, order="F")
    Xs[:nx, 0] = su.x0
    c = np.ascontiguousarray(su.const)
    X0 = np.empty(nX)
    done = 0
    for i in range(nchunk):
        X0[:] = Xs[:, i * CHUNK]
        # the kernel writes X_{k+1}: shift the output block by one column
        kern.run(X0, W, c, Xs[:, 1:], O, i)
        done = min((i + 1) * CHUNK, n)
        xe = Xs[:, done]
        if not (np.all(np.isfinite(xe)) and abs(xe[2]) < limits["psi"] and abs(xe[0]) < limits["z"]):
            break
    return Xs[:, :done].T, O[:, :done].T, used


def _diverged_index(x: np.ndarray, modes: int, limits) -> int | None:
    # most flights stay inside: four reductions say so (each bound as the row test's "not bad")
    if (math.isfinite(x.sum()) and np.abs(x[:, 2]).max(initial=0.0) <= limits["psi"]
            and np.abs(x[:, 0]).max(initial=0.0) <= limits["z"]
            and (not modes or np.abs(x[:, 4:4 + modes]).max(initial=0.0) <= limits["q"])):
        return None
    bad = ~np.all(np.isfinite(x), axis=1)
    bad |= np.abs(x[:, 2]) > limits["psi"]
    bad |= np.abs(x[:, 0]) > limits["z"]
    if modes:
        bad |= np.any(np.abs(x[:, 4:4 + modes]) > limits["q"], axis=1)
    i = np.flatnonzero(bad)
    return int(i[0]) if i.size else None


def _run_scipy(su: _Setup, modes: int, T: float, rtol: float, atol: float, limits):
    """The peer: the same loop in Python, each period integrated by ``scipy.integrate.solve_ivp``
    (RK45) calling the model's ``dynamics`` Function; split at the delay switch."""
    from scipy.integrate import solve_ivp

    mdl = build_model(modes)
    nx = mdl.nx
    zs, zd = np.zeros((mdl.np, len(FLAGS))), np.zeros(len(FLAGS))
    tau_f, wn, zeta, bmax, rmax = su.const[:5]
    nd = int(np.argmax(su.const[5:]))
    n = len(su.t) - 1
    x = np.concatenate([su.x0, [0.0, 0.0]])
    xc = np.zeros(5)
    buf = np.zeros(N_BUFFER + 1)
    Xs, Os = [], []
    dyn, outf, auxf = mdl.dynamics, mdl.outputs, mdl.aux
    coef = controller_coefficients(su.law, T)  # the kernel's discretisation, on numbers
    for k_ in range(n):
        pa, pb, vwa, vwb = su.p[k_], su.p[k_ + 1], su.v_w[k_], su.v_w[k_ + 1]
        u0 = np.array([x[nx], x[nx + 1], 0.0, vwa])
        y = np.asarray(outf(x[:nx], u0, pa, zs, zd)).ravel()
        al = float(auxf(x[:nx], u0, pa, zs, zd)[0])
        e = y[1:5] + su.noise[k_]
        c = coef[k_]
        p1 = c[4] * e[0] + xc[0]
        s = c[0] * p1 + c[1] * e[1] + c[2] * e[2] + c[3] * e[3]
        n3 = c[7] * s + xc[1]
        bc = c[12] * n3 + xc[3]
        xc = np.array([c[5] * e[0] - c[6] * p1, c[8] * s - c[10] * n3 + xc[2], c[9] * s - c[11] * n3,
                       c[13] * n3 - c[15] * bc + xc[4], c[14] * n3 - c[16] * bc])
        buf = np.concatenate([[bc], buf[:-1]])
        cmd_new, cmd_old = buf[nd], buf[nd + 1]
        Xs.append(np.concatenate([x, xc, buf[1:]]))
        Os.append(np.concatenate([y, [al, bc, cmd_old], e]))

        def rhs(tr, xa, cmd):
            s_ = tr / T
            p = pa + s_ * (pb - pa)
            vw = vwa + s_ * (vwb - vwa)
            b, bd = xa[nx], xa[nx + 1]
            raw = wn**2 * (min(max(cmd, -bmax), bmax) - b) - 2 * zeta * wn * bd
            bdd = 0.0 if ((bd >= rmax and raw > 0) or (bd <= -rmax and raw < 0)) else raw
            xd = np.asarray(dyn(xa[:nx], np.array([b, bd, bdd, vw]), p, zs, zd)).ravel()
            return np.concatenate([xd, [bd, bdd]])

        for ta, tb, cmd in ((0.0, tau_f, cmd_old), (tau_f, T, cmd_new)):
            if tb - ta <= 1e-12:
                continue
            sol = solve_ivp(rhs, (ta, tb), x, method="RK45", rtol=rtol, atol=atol, args=(cmd,))
            x = sol.y[:, -1].copy()
            x[nx] = min(max(x[nx], -bmax), bmax)
            x[nx + 1] = min(max(x[nx + 1], -rmax), rmax)
        if not np.all(np.isfinite(x)) or _diverged_index(x[None, :nx], modes, limits) is not None:
            break
    return np.array(Xs), np.array(Os), "scipy"


def _metrics(hist: Mapping[str, np.ndarray], m: Mission, diverged: bool) -> dict:
    """Metrics from history columns (arrays); see :class:`FlightResult`."""
    out = {}
    cols = ("Qalpha", "beta", "psi_e", "z", "z_dot")
    A = np.stack([np.asarray(hist[c], dtype=float) for c in cols])  # C-contiguous rows: each row's
    if A.shape[1]:  # mean is the pairwise sum of a 1-D array's (the same bits)
        inf, rms = np.abs(A).max(axis=1), np.sqrt(np.mean(A**2, axis=1))
    else:
        inf = rms = np.full(len(cols), math.nan)
    for c, a, b in zip(cols, inf, rms):
        out[f"{c}_inf"], out[f"{c}_rms"] = float(a), float(b)
    env = np.asarray(hist["qalpha_max"])
    qa = np.abs(np.asarray(hist["Qalpha"]))
    out["qalpha_margin"] = float(np.min((env - qa) / env)) if env.size else math.nan
    ok = not diverged
    out["z_ok"] = bool(ok and out["z_inf"] < m.value("requirements", "z_max"))
    out["z_dot_ok"] = bool(ok and out["z_dot_inf"] < m.value("requirements", "z_dot_max"))
    out["beta_ok"] = bool(ok and out["beta_inf"] < m.value("requirements", "beta_max"))
    out["qalpha_ok"] = bool(ok and out["qalpha_margin"] > 0)
    return out


def _portable_profile(spec):
    """A profile spec with a CSV path made portable (:func:`vegasim.sim.portable_path`)."""
    from ._provenance import portable_path

    if isinstance(spec, os.PathLike):
        return portable_path(spec)
    if isinstance(spec, str):
        s = spec.strip()
        if s.lower().startswith("csv:"):
            return "csv:" + portable_path(s[4:].strip())
        if s.lower().endswith(".csv"):
            return portable_path(s)
    return spec


def portable_wind(wind):
    """The wind spec as a record stores it.

    Parameters
    ----------
    wind : object
        A wind spec as :func:`vegasim.environment.make_wind` accepts it (None, a number, a name,
        ``"<profile>+<level>"``, a CSV path, a mapping, ...).

    Returns
    -------
    object
        JSON-serialisable: a CSV file by a relative path (never a machine's absolute path; the
        file's content is in the record's wind digest), other objects by their ``repr``.
    """
    if wind is None or isinstance(wind, (int, float)):
        return wind
    if isinstance(wind, os.PathLike):
        return _portable_profile(wind)
    if isinstance(wind, str):
        base, plus, level = wind.rpartition("+")
        if plus and base:
            return f"{_portable_profile(base)}+{level}"
        return _portable_profile(wind)
    if isinstance(wind, Mapping):
        out = {}
        for k, v in wind.items():
            v = _portable_profile(v) if k == "profile" else v
            out[k] = v if isinstance(v, (str, int, float, type(None))) else repr(v)
        return out
    return repr(wind)


def _rk4_gain(z: np.ndarray) -> np.ndarray:
    """|R(z)| of classical RK4, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 (z = h lambda)."""
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def integration_check(m: Mission, delta: Mapping[str, float], modes: int, h: float, p: np.ndarray | None = None,
                      names: tuple[str, ...] | None = None) -> str:
    """Why RK4 sub-steps of ``h`` cannot integrate this flight stably, or ``""``.

    The stiff linear parts of the model, the TVC actuator (``wn, zeta`` with the ``TVC``
    flag) and the bending modes (``omega_i, zeta_i`` along the flight), must have
    ``|R(h lambda)| <= 1`` for every pole ``lambda``; a pole outside the RK4 stability region
    grows by ``|R|`` per sub-step, a numerical blow-up that says nothing about the flight.

    Parameters
    ----------
    m : Mission
        The mission.
    delta : mapping
        The flags ``{flag: value}`` (``TVC`` moves the actuator's ``wn, zeta``).
    modes : int
        Number of bending modes flown.
    h : float
        The RK4 sub-step [s].
    p : numpy.ndarray, optional
        Parameter rows along the flight ``(n, n_p)``; without it (or ``names``) only the
        actuator is checked.
    names : tuple of str, optional
        The parameter names of the columns of ``p``.

    Returns
    -------
    str
        A one-line reason naming the part, its pole [1/s] and ``|R|``; ``""`` when every part is
        inside the region (a check of the linear parts at their stiffest, not a proof for the
        nonlinear flight).
    """
    parts = []
    if p is not None and names is not None:
        parts = _stiffest_modes(modes, names, lambda j: p[:, j], lambda j, k: p[k, j])
    return _integration_note(m, delta, h, parts)


def _stiffest_modes(modes: int, names, column, element) -> list:
    """Each bending mode at its stiffest along the flight, ``[(what, omega, zeta)]``: ``omega_i``
    at its largest and ``zeta_i`` there, read with ``column(j)`` and ``element(j, k)`` of the
    parameters (``names`` their order)."""
    parts = []
    for i in range(1, modes + 1):
        w = column(names.index(f"omega_{i}"))
        k = int(np.argmax(w))
        parts.append((f"bending mode {i}", float(w[k]), float(element(names.index(f"zeta_{i}"), k))))
    return parts


def _integration_note(m: Mission, delta: Mapping[str, float], h: float, parts: list) -> str:
    """:func:`integration_check` of the actuator and the given ``(what, omega, zeta)`` parts."""
    wn, zeta = actuator_parameters(m, delta)
    for what, w, z in [("TVC actuator", wn, zeta)] + list(parts):
        disc = complex(z * z - 1.0) ** 0.5  # the poles of s^2 + 2 z w s + w^2 in closed form
        lam = np.array([w * (-z + disc), w * (-z - disc)], dtype=complex)
        g = _rk4_gain(h * lam)
        if np.any(g > 1.0 + 1e-9):
            j = int(np.argmax(g))
            return (f"RK4 sub-step {h * 1e3:.3g} ms is outside the stability region of the {what} "
                    f"(pole {lam[j].real:.4g}{lam[j].imag:+.4g}j 1/s, |R(h lambda)| = {g[j]:.3g} > 1): "
                    "a numerical blow-up, not a flight divergence; reduce dt or check the mission data")
    return ""


def simulate(mission: Mission | str, controller="baseline", wind=None, delta: Mapping[str, float] | None = None,
             seed: int | None = 0, modes: int = 2, dt: float | None = None, t_end: float | None = None, *,
             t0: float = T_START, backend: str = "auto", noise: float = 1.0, freeze_t: float | None = None,
             x0=None, rtol: float = 1e-7, atol: float = 1e-10,
             limits: Mapping[str, float] | None = None, _history: bool = True) -> FlightResult:
    """One closed-loop flight of the nonlinear yaw-plane model.

    Parameters
    ----------
    mission : Mission or str
        The mission, or a bundled mission name or folder.
    controller : str or GainSchedule
        ``"baseline"`` (:func:`vegasim.controller.baseline_schedule`), a
        :class:`~vegasim.controller.GainSchedule` or a path to a gain-schedule CSV.
    wind : object
        Anything :func:`vegasim.environment.make_wind` accepts (None: no wind).
    delta : mapping, optional
        Flags of Table 1 plus ``tau`` and ``TVC`` (values in [-1, 1]; missing = 0).
    seed : int or None
        Seeds the turbulence and the sensor noise (independent streams of one
        ``numpy.random.SeedSequence``); the same seed gives the same flight.
    modes : int
        Bending modes in the model (0..mission.n_modes).
    dt : float, optional
        Integration sub-step target [s]; ``n_sub = ceil(T/dt)`` RK4 steps per control
        period ``T`` (plus one at the delay switch). Default ``T/4`` (10 ms at 25 Hz).
    t_end : float, optional
        Final time [s], default burnout (``mission.burn_time``).
    t0 : float
        Start time [s] (default 1 s: the model is singular at V = 0).
    backend : {"auto", "simd", "c", "vm", "scipy"}
        ``"auto"``: the lane kernel (``"simd"``, :mod:`vegasim.sim._lanes`: the code-generated C
        step on SIMD lanes, several flights per call in :func:`simulate_many` and campaigns) where
        the machine has one, else ``"c"`` (the code-generated C of one flight), else ``"vm"``
        (the CasADi VM); ``"scipy"`` is the solve_ivp peer (RK45 with ``rtol``/``atol``; slow, for
        checks). ``"simd"`` and ``"c"`` differ at round-off (vector math against libm).
    noise : float
        Multiplies the sensor noise levels (0 = no noise).
    freeze_t : float, optional
        Hold the operating point (parameters, gains, Mach) at this time [s].
    x0 : array_like, optional
        Initial launcher state (SI; default: trim, zeros).
    rtol : float
        Relative tolerance of the ``"scipy"`` peer.
    atol : float
        Absolute tolerance of the ``"scipy"`` peer (state units, SI).
    limits : mapping, optional
        Divergence bounds ``psi`` [rad], ``z`` [m], ``q`` (modal amplitude), merged over
        :data:`DIVERGENCE_LIMITS`.
    _history : bool
        Internal (:func:`vegasim.sim.run_batch`): keep the history DataFrame (False saves
        memory; ``history`` is then None).

    Returns
    -------
    FlightResult
        History, metrics, status and the inputs of the flight.

    Raises
    ------
    ValueError
        Bad flags, a flight outside the ascent, a delay the buffer cannot hold, a bad ``x0``,
        a bad wind spec or controller file (a controller of another type: TypeError).

    Notes
    -----
    RK4 with a fixed sub-step: the history is an approximation whose step convergence is
    measured by ``benchmarks/bench_simulation.py`` (docs/benchmarks.md); ``status`` says when the
    sub-step is outside the stability region of a stiff part.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 2.2-2.4 (model, actuation, control),
    Sec. 4.2.4 (nonlinear validation).
    """
    m = load_mission(mission) if isinstance(mission, (str, os.PathLike)) else mission
    if backend not in _BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(_BACKENDS)}, not {backend!r}")
    pr = _prepare(m, controller, wind, delta, seed, modes, dt, t_end, t0, noise, freeze_t, x0, limits)
    Xs, Os, used = _integrate(pr, backend, rtol, atol)
    return _finish(m, pr, Xs, Os, used, _history)


def _integrate(pr: "_Prepared", backend: str, rtol: float, atol: float):
    """One prepared flight through ``backend``: ``(Xs, Os, backend used)``."""
    if backend == "scipy":
        return _run_scipy(pr.su, pr.modes, pr.T, rtol, atol, pr.lim)
    lanes = lane_kernel(pr.modes, pr.T, pr.n_sub) if backend in ("auto", "simd") else None
    if lanes is not None:
        (Xs, Os), = _run_lanes(lanes, [pr.su], [pr.lim])
        return Xs, Os, "simd"
    if backend == "simd":
        raise RuntimeError("backend 'simd': no lane kernel on this machine (needs x86-64 Linux, glibc >= 2.35 "
                           "with libmvec, AVX2 or SSE4.2 and a C compiler; $VEGASIM_SIMD not 'off')")
    return _run_kernel(pr.su, pr.modes, pr.T, pr.n_sub, backend, pr.lim)


#: the backends of :func:`simulate`
_BACKENDS = ("auto", "simd", "c", "vm", "scipy")


@dataclass(frozen=True)
class _Prepared:
    """One flight's checked inputs and set-up (:func:`_prepare`), before its integration."""

    su: _Setup
    d: dict
    cname: str
    T: float
    n_sub: int
    modes: int
    t0: float
    t_end: float
    lim: dict
    wind: Any
    seed: Any
    noise: float
    freeze_t: float | None
    x0: Any


def _law_of(m: Mission, controller) -> tuple:
    """``(schedule, name, v_ng breakpoints, table)`` of a controller (what :func:`_setup` reads of it)."""
    sched, cname = resolve_controller(m, controller)
    xp, fp = np.array(sched.v_ng, dtype=float), np.array(sched.table(), dtype=float)
    xp.flags.writeable = fp.flags.writeable = False  # shared by the flights
    return sched, cname, xp, fp


def _prepare(m: Mission, controller, wind, delta, seed, modes: int, dt, t_end, t0, noise, freeze_t, x0,
             limits, law: tuple | None = None) -> _Prepared:
    """A flight's set-up; ``law``: :func:`_law_of` the controller, when the caller has it."""
    d = check_delta(delta)
    _sched, cname, law_xp, law_fp = _law_of(m, controller) if law is None else law
    T = 1.0 / m.value("controller", "rate")
    n_sub = N_SUB if dt is None else max(1, int(math.ceil(T / dt - 1e-9)))
    t_end = m.burn_time if t_end is None else float(t_end)
    lim = dict(DIVERGENCE_LIMITS, **(limits or {}))
    su = _setup(m, (law_xp, law_fp), wind, d, seed, modes, T, float(t0), t_end, freeze_t, float(noise), x0)
    return _Prepared(su, d, cname, T, n_sub, int(modes), float(t0), t_end, lim, wind, seed, float(noise), freeze_t, x0)


def _run_lanes(kern, sus: list, limits: list) -> list:
    """Flights in lockstep on the lane kernel, ``kern.lanes`` at a time; ``[(Xs, Os)]`` as
    :func:`_run_kernel` gives them, one per flight, in order."""
    out = []
    for g in range(0, len(sus), kern.lanes):
        out += _run_lane_group(kern, sus[g:g + kern.lanes], limits[g:g + kern.lanes])
    return out


def _run_lane_group(kern, grp: list, limits: list) -> list:
    L, nreal = kern.lanes, len(grp)
    ns = [len(su.t) - 1 for su in grp]
    nchunk = -(-max(ns) // CHUNK)
    npad = nchunk * CHUNK
    inputs = [_lane_input(su) for su in grp]
    C = np.stack([su.const for su in grp], axis=1)
    # row k = state at t_k (row 0 the initial state, the rest written by the kernel); outputs
    # row k of period k: only the rows the kernel wrote are returned
    Xs = [np.empty((npad + 1, kern.nX)) for _ in grp]
    O = [np.empty((npad, kern.nout)) for _ in grp]
    for x, su in zip(Xs, grp):
        x[0] = 0.0
        x[0, :len(su.x0)] = su.x0
    # a group that is not full: its first flight again in the free lanes (the same arrays, read and
    # written with the same values, so the flight's bits do not depend on the lane count)
    pad = L - nreal
    C = np.ascontiguousarray(np.concatenate([C, np.repeat(C[:, :1], pad, axis=1)], axis=1))
    run = kern.bind(Xs + Xs[:1] * pad, inputs + inputs[:1] * pad, C, O + O[:1] * pad)
    done, active = [0] * nreal, [True] * nreal
    for i in range(nchunk):
        run(i * CHUNK, CHUNK)
        for j in range(nreal):  # the scalar kernel's check after each chunk, lane by lane
            if not active[j]:
                continue
            done[j] = min((i + 1) * CHUNK, ns[j])
            xe, lim = Xs[j][done[j]], limits[j]
            if (done[j] == ns[j] or not (np.all(np.isfinite(xe)) and abs(xe[2]) < lim["psi"]
                                         and abs(xe[0]) < lim["z"])):
                active[j] = False
        if not any(active):
            break
    return [(Xs[j][:done[j]], O[j][:done[j]]) for j in range(nreal)]


def _finish(m: Mission, pr: _Prepared, Xs: np.ndarray, Os: np.ndarray, used: str, _history: bool) -> FlightResult:
    """The result of a flight from its integrated states and outputs."""
    su, modes, lim, T, n_sub = pr.su, pr.modes, pr.lim, pr.T, pr.n_sub
    nx = 4 + 2 * modes
    nrow = len(Xs)
    names = su.grid["names"]
    j = _diverged_index(Xs[:, :nx], modes, lim)
    status, keep, t_fin, note = "ok", nrow, float(su.t[-1]), ""
    # a sub-step outside the RK4 stability region of a stiff part invalidates the flight even when
    # the actuator limits keep the states bounded: "numerical", diverged or not
    if used != "scipy":
        parts = _stiffest_modes(modes, names, su.column, lambda j, k: _p_value(su.grid, su.dv, j, k))
        note = _integration_note(m, pr.d, T / n_sub, parts)
    if j is not None or nrow < len(su.t) - 1:
        status = "diverged"
        j = nrow - 1 if j is None else j
        keep, t_fin = j + 1, float(su.t[j])
        # a numerical blow-up (stiff part outside the RK4 region, or overflow) is not a flight divergence
        if not note and not np.all(np.isfinite(Xs[:min(j + 2, nrow)])):
            note = (f"non-finite state at t = {t_fin:.3g} s: the integration overflowed (a numerical "
                    "blow-up, not a flight divergence); reduce dt or check the mission data")
    if note:
        status = "numerical"
    n_m = keep if status == "ok" else max(keep - 1, 1)  # metrics without the first bad sample
    metrics = _metrics({"Qalpha": Os[:n_m, 0], "beta": Xs[:n_m, nx], "psi_e": Os[:n_m, 1], "z": Xs[:n_m, 0],
                        "z_dot": Xs[:n_m, 1], "qalpha_max": su.qmax[:n_m]}, m, status != "ok")
    df = None
    if _history:
        hist = {"t": su.t, "mach": su.mach, "h": su.h, "V": su.V, "v_ng": su.v_ng, "Q": su.column(names.index("Q")),
                "alpha": Os[:, 5], "Qalpha": Os[:, 0], "qalpha_max": su.qmax,
                "beta": Xs[:, nx], "beta_dot": Xs[:, nx + 1], "beta_c": Os[:, 6], "beta_u": Os[:, 7]}
        for i, name in enumerate(state_names(modes)):
            hist[name] = Xs[:, i]
        for i, name in enumerate(("psi_e", "psi_dot_e", "z_e", "z_dot_e")):
            hist[name] = Os[:, 1 + i]
            hist[name + "_meas"] = Os[:, 8 + i]
        hist["v_w"] = su.v_w
        df = pd.DataFrame({k: v[:keep] for k, v in hist.items()})
    opts = {"modes": modes, "dt": T / n_sub, "n_sub": n_sub, "t0": pr.t0, "t_end": pr.t_end, "backend": used,
            "noise": pr.noise, "freeze_t": pr.freeze_t, "tau": su.tau, "mission": m.name,
            "x0": None if pr.x0 is None else [float(v) for v in np.ravel(pr.x0)], "limits": lim}
    return FlightResult(history=df, metrics=metrics, status=status, t_end=t_fin, delta=pr.d,
                        wind=portable_wind(pr.wind), seed=pr.seed, controller=pr.cname, options=opts, note=note)


def simulate_many(mission: Mission | str, controller, cases, _history: bool = False) -> list:
    """Several flights of one controller, the lane kernel's flights in lockstep.

    The same flights as ``[simulate(mission, controller, **case) for case in cases]``, bit for bit
    (a flight's lane does not change its result, :mod:`vegasim.sim._lanes`), with the flights that
    can share the lane kernel (backend ``"auto"`` or ``"simd"``, the same bending modes and
    sub-step) integrated ``lanes`` at a time; an error in one case is its entry, not the batch's.

    Parameters
    ----------
    mission : Mission or str
        The mission, or a bundled mission name or folder.
    controller : str or GainSchedule
        As :func:`simulate`.
    cases : sequence of mapping
        Keyword arguments of :func:`simulate` per flight (``delta``, ``wind``, ``seed``, ...).
    _history : bool
        Keep the history tables.

    Returns
    -------
    list
        Per case a :class:`FlightResult`, or the exception its inputs raised.
    """
    mission = load_mission(mission) if isinstance(mission, (str, os.PathLike)) else mission
    out: list = [None] * len(cases)
    groups: dict = {}
    sig = inspect.signature(simulate)
    try:  # the controller's law once for all cases (an error: each case's, from _prepare)
        law = _law_of(mission, controller)
    except Exception:  # noqa: BLE001
        law = None
    for i, case in enumerate(cases):
        try:
            a = sig.bind(mission, controller, **case)  # simulate's own defaults and argument errors
            a.apply_defaults()
            a = a.arguments
            if a["backend"] not in _BACKENDS:
                raise ValueError(f"backend must be one of {', '.join(_BACKENDS)}, not {a['backend']!r}")
            pr = _prepare(mission, controller, *(a[k] for k in ("wind", "delta", "seed", "modes", "dt", "t_end",
                                                                   "t0", "noise", "freeze_t", "x0", "limits")),
                          law=law)
            kern = lane_kernel(pr.modes, pr.T, pr.n_sub) if a["backend"] in ("auto", "simd") else None
            if kern is None:  # one by one (the scalar kernel, the VM or the peer; "simd" says why it cannot)
                out[i] = _finish(mission, pr, *_integrate(pr, a["backend"], a["rtol"], a["atol"]), _history)
                continue
            groups.setdefault((pr.modes, pr.T, pr.n_sub), []).append((i, pr, kern))
        except Exception as exc:  # noqa: BLE001 - recorded per case
            out[i] = exc
    for members in groups.values():
        kern = members[0][2]
        try:
            runs = _run_lanes(kern, [pr.su for _, pr, _ in members], [pr.lim for _, pr, _ in members])
        except Exception as exc:  # noqa: BLE001
            for i, _, _ in members:
                out[i] = exc
            continue
        for (i, pr, _), (Xs, Os) in zip(members, runs):
            try:
                out[i] = _finish(mission, pr, Xs, Os, "simd", _history)
            except Exception as exc:  # noqa: BLE001
                out[i] = exc
    return out
