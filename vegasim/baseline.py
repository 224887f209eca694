"""Classical baseline TVC controller: PD + drift gains from pole placement, bending filters.

Sign convention (as :mod:`vegasim.controller`): errors are measured minus reference and
``beta_c = Kp psi_e + Kd psi_dot_e + Kz z_e + Kzd z_dot_e``; with ``k1 < 0`` stabilising gains are
``Kp > 0, Kd > 0`` and the drift gains are small and negative.

Attitude (PD) rule
------------------
From the rigid attitude equation of eq. 16 without drift coupling,
``psi_ddot = a6 psi + a5 psi_dot + k1 beta``, and ``beta = Kp psi + Kd psi_dot`` (references zero),
the closed loop is ``s^2 - (a5 + k1 Kd) s - (a6 + k1 Kp) = s^2 + 2 zeta w s + w^2``. With
``mu_c = -k1 > 0`` (control efficiency ``T l_cg / I_yy``)::

    Kp = (a6 + w^2) / mu_c          Kd = (2 zeta w + a5) / mu_c,   a5 = -a4 l_cp = -l_cp mu_a / V

which are the public formulas ``kP = -(mu_a + w^2)/mu_c``, ``kD = (l_a mu_a/V - 2 zeta w)/mu_c``
(Simplicio et al. 2025, ``mu_a = a6``) with the opposite sign of the gains, because there the
deflection is counted the other way.

Drift rule
----------
With the attitude loop fast, its quasi-static balance ``a6 psi + k1 beta = 0`` and
``beta = Kp psi + Kz z + Kzd z_dot`` give ``psi = -(Kz z + Kzd z_dot) mu_c / w^2``; the lateral
equation ``z_ddot = a1 z_dot + (a3 + ap a6/mu_c) psi`` then reads
``z_ddot = a1 z_dot + b (Kz z + Kzd z_dot)`` with ``b = -(a3 + ap a6/mu_c) mu_c / w^2 > 0``. Placing
the drift pair at ``w_d`` (damping ``zeta_d``)::

    Kz = -w_d^2 / b                 Kzd = -(2 zeta_d w_d + a1) / b

``w_d = 0.1 rad/s``, ``zeta_d = 0.7``: a drift loop a decade and a half below the attitude loop,
which keeps the drift gains in the public VEGA-like range (Kz ~ -2e-4, Kzd ~ -3e-3) and costs
little LF gain margin.

Bending filters (why not "notch on mode 1")
-------------------------------------------
With the mission's bending data (damping 0.005) and a PD law the two modes peak at about +34 dB
(mode 1, ~17-22 rad/s) and +27 dB (mode 2, ~43-57 rad/s) above the rigid background. Mode 2 sits
close to -180 deg after the 39 ms delay and the actuator, so it must be *gain-stabilised*; the
~30 dB it needs cannot come from the second-order low-pass H4 without wrecking the rigid margins.
Hence the design that meets Table 2 here is:

* H3: notch centred on bending mode 2 (``notch_zn = 0.0114``, ``notch_zd = 0.54``): mode 2 is
  gain-stabilised (GMf);
* H4: low-pass at ``lp_ratio * omega_1`` (about 1.25 omega_1), damping ~0.5: its phase lag at
  ``omega_1`` rotates the mode-1 circle away from -180 deg, so mode 1 is *phase-stabilised* (DMf);
* H1: identity.

A deep notch on mode 1 (gain-stabilising both modes) also meets the nominal margins at some points,
but only with attitude bandwidths of 0.5-1 rad/s and a resonant H4 (found by the same search); it
is a pole-zero cancellation of a 0.5 %-damped mode, hence dropped.

Per-point parameters
--------------------
``w``, ``zeta``, ``lp_ratio``, ``lp_zeta`` are scheduled per design point (:data:`RULE_TABLE`). They
were found by :func:`search_rule` (Nelder-Mead on a margin-violation cost with slack: 7 dB LF-GM,
115 ms DM, -7 dB HF-GM, -4 dB GMf, 55 ms DMf) starting from one common set, and are frozen here so
that :func:`baseline_schedule` is deterministic and fast. Times outside the table use the common
set :data:`COMMON_RULE`. The margins actually achieved are checked by ``tests/test_baseline.py`` and
printed by ``vega margins``; see that output for the points (if any) that miss a requirement.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from .controller import ControllerPoint, GainSchedule
from .mission import Mission
from .operating_point import OperatingPoint, operating_point

__all__ = ["BaselineRule", "COMMON_RULE", "RULE_TABLE", "pd_gains", "drift_gains", "design_point",
           "baseline_schedule", "baseline_gains", "search_rule"]


@dataclass(frozen=True)
class BaselineRule:
    """Design-rule parameters of one point (SI: rad/s; ratios dimensionless)."""

    w: float = 1.8333           # attitude bandwidth target w_theta [rad/s]
    zeta: float = 0.6667        # attitude damping target
    w_drift: float = 0.1        # drift pole pair [rad/s]
    zeta_drift: float = 0.7
    notch_mode: int = 2         # bending mode the H3 notch sits on (1-based)
    notch_zn: float = 0.01142
    notch_zd: float = 0.54167
    lp_ratio: float = 1.25333   # H4 cut-off / omega_1
    lp_zeta: float = 0.5375


#: common rule (the single parameter set the per-point search started from)
COMMON_RULE = BaselineRule()

#: per-design-point ``(w, zeta, lp_ratio, lp_zeta)`` from :func:`search_rule`, mission vv05-like
RULE_TABLE: dict[float, tuple[float, float, float, float]] = {
    5.0: (1.59268, 0.60420, 1.08883, 0.63156),
    20.0: (1.69580, 0.56670, 1.15933, 0.59125),
    30.0: (1.69580, 0.56670, 1.15933, 0.59125),
    40.0: (1.83330, 0.66670, 1.25333, 0.64500),
    50.0: (1.83330, 0.66670, 1.25333, 0.64500),
    60.0: (1.83330, 0.66670, 1.06533, 0.53750),
    70.0: (1.83330, 0.66670, 1.06533, 0.53750),
    80.0: (1.55830, 0.66670, 1.25333, 0.53750),
    90.0: (1.83330, 0.66670, 1.25333, 0.53750),
}


def _coefficients(op: OperatingPoint) -> dict[str, float]:
    a1 = -op.N_alpha / (op.m * op.V)
    a4 = op.N_alpha * op.l_cp / (op.I_yy * op.V)
    return {"a1": a1, "a3": -op.acc + a1 * op.V, "a5": -a4 * op.l_cp, "a6": op.a6, "k1": op.k1,
            "ap": -op.T / op.m}


def pd_gains(op: OperatingPoint, w: float, zeta: float) -> tuple[float, float]:
    """``(Kp, Kd)`` placing the rigid attitude poles at ``w`` [rad/s], damping ``zeta``."""
    c = _coefficients(op)
    mu_c = -c["k1"]
    if mu_c <= 0:
        raise ValueError(f"t = {op.t} s: k1 = {c['k1']:.3g} must be negative (mu_c > 0)")
    return (c["a6"] + w**2) / mu_c, (2 * zeta * w + c["a5"]) / mu_c


def drift_gains(op: OperatingPoint, w: float, w_drift: float, zeta_drift: float) -> tuple[float, float]:
    """``(Kz, Kzd)`` placing the quasi-static drift pair at ``w_drift``, ``zeta_drift`` (module doc)."""
    c = _coefficients(op)
    mu_c = -c["k1"]
    b = -(c["a3"] + c["ap"] * c["a6"] / mu_c) * mu_c / w**2
    if b <= 0:
        raise ValueError(f"t = {op.t} s: drift control efficiency b = {b:.3g} is not positive")
    return -w_drift**2 / b, -(2 * zeta_drift * w_drift + c["a1"]) / b


def rule_at(t: float) -> BaselineRule:
    """Rule parameters at a design time (:data:`RULE_TABLE`, else :data:`COMMON_RULE`)."""
    for tt, (w, z, r, lz) in RULE_TABLE.items():
        if abs(tt - t) < 1e-9:
            return replace(COMMON_RULE, w=w, zeta=z, lp_ratio=r, lp_zeta=lz)
    return COMMON_RULE


def design_point(mission: Mission, t: float, rule: BaselineRule | None = None) -> ControllerPoint:
    """Baseline :class:`ControllerPoint` at ``t`` [s] (nominal operating point)."""
    rule = rule_at(t) if rule is None else rule
    op = operating_point(mission, t)
    Kp, Kd = pd_gains(op, rule.w, rule.zeta)
    Kz, Kzd = drift_gains(op, rule.w, rule.w_drift, rule.zeta_drift)
    wq = np.asarray(op.omega_q, dtype=float)
    return ControllerPoint(float(t), Kp, Kd, Kz, Kzd, v_ng=op.v_ng,
                           notch_w=float(wq[rule.notch_mode - 1]), notch_zn=rule.notch_zn,
                           notch_zd=rule.notch_zd, lp_w=rule.lp_ratio * float(wq[0]), lp_zeta=rule.lp_zeta)


def baseline_schedule(mission: Mission) -> GainSchedule:
    """Baseline schedule at the mission's design points, cached on the mission (< 1 s)."""
    key = "baseline_schedule"
    if key not in mission._cache:
        pts = tuple(design_point(mission, float(t)) for t in mission.design_points)
        mission._cache[key] = GainSchedule("baseline", pts, meta={"rule": "vegasim.baseline"})
    return mission._cache[key]


def baseline_gains(mission: Mission) -> pd.DataFrame:
    """Baseline gains at the design points: columns ``t, Kp, Kd, Kz, Kzd`` (rad/rad, rad/(rad/s),
    rad/m, rad/(m/s))."""
    df = baseline_schedule(mission).to_pandas()
    return df[["t", "Kp", "Kd", "Kz", "Kzd"]].copy()


def _cost(mission: Mission, t: float, rule: BaselineRule) -> float:
    from .loops import is_stable, point_margins

    try:
        pt = design_point(mission, t, rule)
        r = point_margins(mission, t, pt)
    except ValueError:
        return 1e3
    rr = r.rigid
    c = max(0.0, 7.0 - rr.lf_gm_db) if math.isfinite(rr.lf_gm_db) else 0.0
    c += max(0.0, 0.115 - rr.dm_s) / 0.01 if math.isfinite(rr.dm_s) else 10.0
    c += max(0.0, rr.hf_gm_db + 7.0)
    c += max(0.0, r.gmf_db + 4.0)
    c += max(0.0, 0.055 - r.dmf_s) / 0.005
    return c + (0.0 if is_stable(mission, t, pt) else 5.0)


def search_rule(mission: Mission, t: float, start: BaselineRule | None = None, maxfev: int = 70
               ) -> tuple[BaselineRule, float]:
    """Search ``(w, zeta, lp_ratio, lp_zeta)`` at ``t`` (Nelder-Mead on the margin-violation cost of
    the module docstring, from ``start``); returns the rule and its cost (0 = all slacked bounds met).
    A local search: a zero cost is a certificate, a positive one is not a proof of infeasibility."""
    from scipy.optimize import minimize

    start = rule_at(t) if start is None else start
    y0 = np.array([start.w, start.zeta, start.lp_ratio, start.lp_zeta])

    def make(y):
        return replace(start, w=y[0], zeta=y[1], lp_ratio=y[2], lp_zeta=y[3])

    def f(y):
        if not (0.3 < y[0] < 5 and 0.2 < y[1] < 1.5 and 0.3 < y[2] < 5 and 0.1 < y[3] < 1.5):
            return 1e3
        return _cost(mission, t, make(y))

    c0 = f(y0)
    if c0 == 0.0:
        return start, 0.0
    simplex = np.array([y0, y0 * [0.85, 1, 1, 1], y0 * [1, 1.15, 1, 1], y0 * [1, 1, 0.85, 1],
                        y0 * [1, 1, 1, 1.2]])
    res = minimize(f, y0, method="Nelder-Mead",
                   options={"maxfev": maxfev, "xatol": 1e-3, "fatol": 1e-6, "initial_simplex": simplex})
    return make(res.x), float(res.fun)
