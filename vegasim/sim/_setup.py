"""A flight's inputs on its control grid (the set-up of :func:`vegasim.sim.simulate`).

The control grid and what no flag, wind or seed changes (:func:`_grid`, cached on the mission);
per flight (:func:`_setup`) the flags' values per sigma column, the dispersed Mach and ``v_ng``,
the wind along the flight, the sensor noise, the actuator and delay constants. The dispersed
parameters ``p = p0 + sigma delta`` and the law's rows are kept in their parts: the lane kernel
forms them period by period (:mod:`vegasim.sim._lanes`), and :class:`_Setup` materialises them
with the same operations for the scalar kernel and the peer.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..controller import GainSchedule
from ..mission import FLAGS, Mission
from ..plant import actuator_parameters, build_model, delay_value, dispersed_mach, schedule, state_names
from ._kernel import N_BUFFER
from ._lanes import LaneInput

#: 1-sigma sensor noise on psi_ins [rad], psi_dot_ins [rad/s], z_ins [m], z_dot_ins [m/s] (eq. 25 W_n)
NOISE_STD = np.array([math.radians(0.02), math.radians(0.1), 0.01, 0.001])


@dataclass(frozen=True, eq=False)
class _Setup:
    """A flight's inputs on its control grid. The dispersed parameters ``p = p0 + sigma delta``
    and the law's rows are kept in their parts (the grid's ``p0`` and ``sigma`` columns, shared by
    a campaign's flights, and the flight's ``dv``; the schedule's table): the lane kernel forms
    them period by period, and :attr:`p` and :attr:`law` materialise them, with the same
    operations, for the scalar kernel and the peer."""
    t: np.ndarray          # control instants t_k (n+1 incl. the final one)
    grid: dict             # the control grid (:func:`_grid`): p0, sigma columns, nominal Mach, h, ...
    dv: np.ndarray | None  # per sigma column its flag's value (None: no flag set, p = p0)
    v_w: np.ndarray        # (n+1,)
    noise: np.ndarray      # (n, 4)
    v_ng: np.ndarray       # (n+1,) the dispersed v_ng the law is scheduled on
    law_xp: np.ndarray     # (nk,) the schedule's v_ng breakpoints
    law_fp: np.ndarray     # (nk, 11) its rows (GAIN_COLUMNS + FILTER_COLUMNS)
    const: np.ndarray      # (5 + N_BUFFER,)
    mach: np.ndarray
    h: np.ndarray
    V: np.ndarray
    qmax: np.ndarray
    x0: np.ndarray
    tau: float

    def column(self, j: int) -> np.ndarray:
        """Column ``j`` of :attr:`p` (:func:`_p_column`)."""
        return _p_column(self.grid, self.dv, j)

    @functools.cached_property
    def p(self) -> np.ndarray:
        """``(n+1, n_p)`` physical parameters at ``t_k``."""
        g = self.grid
        p = g["p0"].copy()
        if self.dv is not None:  # elementwise (no BLAS call, whose threads only compete for a campaign's cores)
            contrib = g["sig"] * self.dv
            for ks, js in g["sig_rounds"]:
                p[:, js] += contrib[:, ks]
        return p

    @functools.cached_property
    def law(self) -> np.ndarray:
        """``(n, 11)`` the law's gain and filter parameters per period (discretised by the kernel)."""
        return _interp_rows(self.v_ng[:len(self.t) - 1], self.law_xp, self.law_fp)


def _grid(m: Mission, modes: int, T: float, t0: float, t_end: float, freeze_t: float | None) -> dict:
    """What :func:`_setup` needs that no flag, wind or seed changes: the control grid, the nominal
    schedule interpolated on it (``p0``; ``sigma`` as its nonzero columns) and the nominal ``Mach,
    h, V, acc, v_ng``. Cached on the mission (a campaign's flights share one grid)."""
    key = ("flight_grid", int(modes), float(T), float(t0), float(t_end), freeze_t)
    if key in m._cache:
        return m._cache[key]
    sch = schedule(m, modes)
    n = int(round((t_end - t0) / T))
    if n < 1:
        raise ValueError(f"t_end = {t_end} must exceed t0 = {t0} by at least one control period")
    t = t0 + T * np.arange(n + 1)
    tp = np.full_like(t, freeze_t) if freeze_t is not None else t
    if tp[0] < sch.t[0] or tp[-1] > sch.t[-1] + 1e-9:
        raise ValueError(f"flight [{tp[0]:g}, {tp[-1]:g}] s outside the ascent [{sch.t[0]:g}, {sch.t[-1]:g}] s")
    i0 = np.clip(np.searchsorted(sch.t, tp, side="right") - 1, 0, len(sch.t) - 2)
    wgt = ((tp - sch.t[i0]) / (sch.t[i0 + 1] - sch.t[i0]))[:, None]

    def interp(arr):  # linear interpolation of the rows of a schedule table at tp
        return (1.0 - wgt) * arr[i0] + wgt * arr[i0 + 1]

    p0 = interp(sch.p0)
    # p = p0 + sigma delta (the model's ``params``; affine, so it commutes with the interpolation):
    # sigma is sparse (each flag moves a few parameters), kept as its nonzero (parameter, flag) columns
    nz = [(j, f) for j in range(sch.sigma.shape[1]) for f in range(sch.sigma.shape[2])
          if np.any(sch.sigma[:, j, f] != 0.0)]
    sig = np.stack([interp(sch.sigma[:, j, f][:, None])[:, 0] for j, f in nz], axis=1) if nz else np.zeros((n + 1, 0))
    iv, ia = sch.names.index("V"), sch.names.index("acc")
    mach, h, V, acc0, v_ng = interp(np.stack([sch.mach, sch.h, sch.p0[:, iv], sch.p0[:, ia], sch.v_ng], axis=1)).T
    # p += sig[:, k] * delta[flag_k] for every nonzero column k, in rounds: round r holds the r-th
    # column of each parameter (distinct parameters: one fancy-indexed update per round; per
    # parameter the flags still add in column order)
    occurrence = [sum(1 for q in nz[:k] if q[0] == j) for k, (j, _f) in enumerate(nz)]
    rounds = [[k for k in range(len(nz)) if occurrence[k] == r] for r in range(max(occurrence, default=-1) + 1)]
    out = {"t": t, "n": n, "p0": p0, "sig": sig, "sig_param": np.array([j for j, _ in nz], dtype=int),
           "sig_flag": np.array([f for _, f in nz], dtype=int),
           "sig_rounds": [(np.array(r), np.array([nz[k][0] for k in r])) for r in rounds],
           "sig_cols": [[k for k, (jj, _f) in enumerate(nz) if jj == j] for j in range(sch.sigma.shape[1])],
           "names": tuple(sch.names),
           "mach": mach, "h": h, "V": V, "acc": acc0, "v_ng": v_ng, "iv": iv, "ia": ia, "nx": build_model(modes).nx,
           "key": key}
    for v in out.values():  # shared by the flights (a flight's columns may be these very arrays)
        if isinstance(v, np.ndarray):
            v.flags.writeable = False
    m._cache[key] = out
    return out


def _interp_rows(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """``np.interp(x, xp, fp[:, j])`` for every column ``j`` at once (the same formula: the
    segment's slope times ``x - xp[i]`` plus ``fp[i]``, held at the end values outside ``xp``)."""
    if len(xp) == 1:
        return np.repeat(fp[:1], len(x), axis=0)
    i = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, len(xp) - 2)
    slope = _segment_slopes(xp, fp)
    rows = slope[i] * (x - xp[i])[:, None] + fp[i]
    rows[x <= xp[0]] = fp[0]
    rows[x >= xp[-1]] = fp[-1]
    return rows


def _p_column(g: dict, dv: np.ndarray | None, j: int) -> np.ndarray:
    """Column ``j`` of the dispersed parameters on the grid ``g``: ``p0`` plus its sigma columns
    times their flags (``dv``), in column order (the same bits as the column of
    :attr:`_Setup.p`); the grid's own array when no flag is set (do not write to it)."""
    c = g["p0"][:, j]
    if dv is None:
        return c
    c = c.copy()
    for k in g["sig_cols"][j]:
        c += g["sig"][:, k] * dv[k]
    return c


def _p_value(g: dict, dv: np.ndarray | None, j: int, k: int) -> float:
    """Element ``(k, j)`` of the dispersed parameters, as :func:`_p_column` forms it (the same bits)."""
    v = g["p0"][k, j]
    if dv is not None:
        for c in g["sig_cols"][j]:
            v = v + g["sig"][k, c] * dv[c]
    return float(v)


def _segment_slopes(xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """The slopes of the segments of ``fp`` over ``xp`` (rows ``len(xp) - 1``): what
    :func:`_interp_rows` and the lane kernel's interpolation of the law use."""
    return (fp[1:] - fp[:-1]) / (xp[1:] - xp[:-1])[:, None]


def _wind_sampler(m: Mission, wind, g: dict):
    """The wind spec along the nominal altitude of the grid ``g`` (:meth:`Wind.sampler`), cached on
    the mission for a spec given by name or number (a campaign's flights share it); a spec naming a
    file or an object is sampled afresh (the file may change)."""
    from ..environment.wind import make_wind

    cacheable = wind is None or isinstance(wind, (int, float)) or (
        isinstance(wind, str) and not wind.strip().lower().startswith("csv:") and ".csv" not in wind.lower())
    if not cacheable:
        return make_wind(wind).sampler(g["t"], g["h"])
    key = ("wind_sampler", g["key"], wind)
    smp = m._cache.get(key)
    if smp is None:
        smp = m._cache[key] = make_wind(wind).sampler(g["t"], g["h"])
    return smp


def _setup(m: Mission, sched, wind, delta: dict, seed, modes: int, T: float,
           t0: float, t_end: float, freeze_t: float | None, noise: float, x0) -> _Setup:
    """The flight's inputs; ``sched``: a :class:`GainSchedule`, or its ``(v_ng, table())`` arrays."""
    g = _grid(m, modes, T, t0, t_end, freeze_t)
    n, t, h = g["n"], g["t"], g["h"]
    dvec = np.array([delta.get(f, 0.0) for f in FLAGS])
    dv = dvec[g["sig_flag"]] if np.any(dvec) else None  # each sigma column's flag value
    iv, ia = g["iv"], g["ia"]
    V = _p_column(g, dv, iv)
    mach = dispersed_mach(g["mach"], V, g["V"])
    v_ng = g["v_ng"]
    if freeze_t is None:  # dispersed v_ng: the nominal plus the integral of the acceleration change
        dacc = _p_column(g, dv, ia) - g["acc"]
        v_ng = v_ng + np.concatenate([[0.0], np.cumsum(0.5 * (dacc[1:] + dacc[:-1]) * T)])
    ss, ww = np.random.SeedSequence(seed).spawn(2)
    vw = _wind_sampler(m, wind, g).sample(V, np.random.default_rng(ww))
    nz = noise * NOISE_STD * np.random.default_rng(ss).standard_normal((n, 4))
    if isinstance(sched, GainSchedule):
        law_xp, law_fp = np.ascontiguousarray(sched.v_ng, dtype=float), np.ascontiguousarray(sched.table(), dtype=float)
    else:
        law_xp, law_fp = sched
    tau = delay_value(m, delta)
    nd = int(math.floor(tau / T + 1e-12))
    if not 0 <= nd < N_BUFFER:
        raise ValueError(f"delay {tau} s outside [0, {N_BUFFER * T}) s supported by the buffer")
    tau_f = tau - nd * T
    wn, zeta = actuator_parameters(m, delta)
    sel = np.zeros(N_BUFFER)
    sel[nd] = 1.0
    const = np.concatenate([[tau_f, wn, zeta, m.value("tvc", "max_deflection"), m.value("tvc", "max_rate")], sel])
    X0 = np.zeros(g["nx"]) if x0 is None else np.asarray(x0, dtype=float).ravel()
    if X0.shape != (g["nx"],):
        raise ValueError(f"x0 must have {g['nx']} elements ({', '.join(state_names(modes))})")
    return _Setup(t, g, dv, vw, nz, v_ng, law_xp, law_fp, const, mach, h, V, m.qalpha_max(mach), X0, tau)


def _lane_input(su: _Setup) -> LaneInput:
    """A flight's inputs as the lane kernel takes them: the parameters and the law in their parts
    (the kernel forms them per period with :class:`_Setup`'s operations)."""
    g = su.grid
    lin = g.get("lane_arrays")
    if lin is None:  # the grid's arrays in the kernel's dtypes, once per grid
        lin = g["lane_arrays"] = (np.ascontiguousarray(g["p0"], dtype=float), np.ascontiguousarray(g["sig"], dtype=float),
                                  np.ascontiguousarray(g["sig_param"], dtype=np.intc))
    f64 = np.ascontiguousarray
    slope = f64(_segment_slopes(su.law_xp, su.law_fp)) if len(su.law_xp) > 1 else su.law_fp[:0]
    return LaneInput(*lin, None if su.dv is None else f64(su.dv, dtype=float), f64(su.v_w, dtype=float),
                     f64(su.noise, dtype=float), f64(su.v_ng, dtype=float), su.law_xp, su.law_fp, slope)
