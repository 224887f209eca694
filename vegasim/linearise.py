"""Linearisation of the symbolic model at the trim, by CasADi Jacobians.

The yaw-plane trim of the reference trajectory is ``x = 0, u = 0`` (no drift, no
attitude error, no deflection, no wind): :func:`trim` evaluates the model there
and checks that ``x_dot = 0``. :func:`linearise` returns the Jacobians of the same
``casadi.Function`` the simulator integrates; they reproduce eq. 16-18 exactly.
"""
from __future__ import annotations

import numpy as np
import control

from .mission import Mission
from .model import INPUTS, OUTPUTS, build_model, state_names
from .operating_point import OperatingPoint, operating_point

__all__ = ["linearise", "trim", "LINEAR_INPUTS"]

#: inputs of the linear model (``beta_dot`` drops out at the trim, see :mod:`vegasim.model`)
LINEAR_INPUTS = ("beta", "beta_ddot", "v_w")
_UCOLS = [INPUTS.index(n) for n in LINEAR_INPUTS]


def trim(op: OperatingPoint, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Trim state and input at an operating point: zeros, verified (``|x_dot| < tol``)."""
    mdl = build_model(len(op.omega_q))
    x0, u0 = np.zeros(mdl.nx), np.zeros(len(INPUTS))
    res = np.asarray(mdl.dynamics(x0, u0, op.p0, op.sigma, op.delta)).ravel()
    if np.max(np.abs(res)) > tol:  # pragma: no cover - would be a modelling bug
        raise RuntimeError(f"trim residual {np.max(np.abs(res)):.3g} at t = {op.t} s")
    return x0, u0


def linearise(mission: Mission, t: float, delta=None, modes: int = 2) -> control.StateSpace:
    """Linear yaw-plane model at time ``t`` [s] (eq. 16-18).

    Returns
    -------
    control.StateSpace with states ``z, z_dot, psi, psi_dot, q1..qk, q1_dot..qk_dot``,
    inputs ``beta, beta_ddot, v_w`` and outputs ``Qalpha, psi_ins, psi_dot_ins,
    z_ins, z_dot_ins`` (SI: m, rad, Pa rad). ``delta`` as in
    :func:`vegasim.operating_point`.
    """
    op = operating_point(mission, t, delta, modes)
    mdl = build_model(modes)
    x0, u0 = trim(op)
    A, B, C, D = (np.asarray(M) for M in mdl.jacobians(x0, u0, op.p0, op.sigma, op.delta))
    if np.any(B[:, INPUTS.index("beta_dot")]) or np.any(D[:, INPUTS.index("beta_dot")]):
        raise RuntimeError("beta_dot enters the linear model")  # pragma: no cover
    return control.ss(A, B[:, _UCOLS], C, D[:, _UCOLS], states=state_names(modes),
                      inputs=list(LINEAR_INPUTS), outputs=list(OUTPUTS),
                      name=f"launcher_t{t:g}".replace(".", "_"))
