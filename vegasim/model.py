"""The symbolic yaw-plane launcher model (CasADi), built once and exported as named Functions.

One set of expressions serves the trim, the linearisation (:mod:`vegasim.linearise`),
the nonlinear simulator and the LFT: everything downstream calls the
``casadi.Function`` objects of :func:`build_model`.

Frames and sign conventions (they reproduce eq. 16-18 of the paper exactly):

* Reference frame: ``x_r`` along the nominal velocity, ``z`` lateral in the yaw plane
  (non-rotating: the yaw plane carries no gravity). ``z`` is the drift of the CG from
  the nominal trajectory.
* Body stations ``x`` are measured from the nose, aft positive (mission files); lever
  arms are positive distances: ``l_cp = x_cg - x_cp`` (CP ahead of the CG: unstable),
  ``l_cg = x_pvp - x_cg`` (CG to nozzle pivot), ``l_ins = x_cg - x_ins`` (CG to INS).
* Positive yaw ``psi`` turns the nose towards ``-z``: a point a distance ``l`` ahead of
  the CG sits at ``z - l sin(psi)`` (eq. 13); a lateral force ``F_z`` at that point
  gives the moment ``-l F_z`` in the ``psi`` sense. Nozzle deflection ``beta`` is
  measured in the same sense, relative to the body axis.
* Bending: ``Psi`` are mass-normalised modal translations (along ``+z``) and ``dPsi``
  modal slopes ``dPsi/dx`` with ``x`` positive towards the nose, so the local rotation
  (``psi`` sense) is ``-dPsi q``: eq. 9, 11 and 18 (``apsiq``) in one convention. Eq. 10
  has the opposite sign of ``apsiq`` in the paper's text; eq. 18 is followed.
* Nozzle: ``l_n`` is the distance from the pivot to the nozzle CG, positive towards the
  nose (eq. 17's convention; a real nozzle CG lies aft, ``l_n < 0``). The rigid
  tail-wag-dog force and moment follow eq. 17 (``k2 = m_n l_n/m``,
  ``k3 = (m_n l_n l_cg - I_n)/I_yy``). The modal nozzle-inertia term follows eq. 18 as
  written (``aqbdd = I_n dPsi_pvp - m_n l_n Psi_pvp``), which is eq. 8 in eq. 6's
  opposite ``l_n`` convention: kept for fidelity to the authority, flagged here.

Nonlinear terms kept: full trigonometry of attitude and thrust deflection, the angle
of attack from the airspeed at the CP including wind and the rotation-induced
velocity ``-l_cp psi_dot``, the local dynamic pressure, the nozzle centripetal term
``beta_dot^2``. Left out, as in eq. 16: aerodynamic forces on the modes and the
follower-force stiffness ``T Psi_pvp dPsi_pvp``.

Parameters: ``p0`` (nominal operating point, :data:`PARAMS` order), ``sigma``
(``len(PARAMS) x len(FLAGS)`` uncertainty levels) and ``delta`` (the 11 flags of
Table 1); the physical parameters are ``p = p0 + sigma @ delta`` (affine in the
flags, as eq. 20 needs for the LFT).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca

from .mission import FLAGS

__all__ = ["Model", "build_model", "param_names", "RIGID_PARAMS", "FIXED_PARAMS", "MODE_PARAMS",
           "state_names", "input_names", "output_names", "INPUTS", "OUTPUTS"]

#: rigid-body operating-point parameters (dispersed by the rigid flags)
RIGID_PARAMS = ("m", "x_cg", "I_yy", "T", "V", "Q", "acc", "CN_alpha", "x_cp")
#: constant geometry and nozzle data
FIXED_PARAMS = ("S_ref", "x_pvp", "x_ins", "m_n", "l_n", "I_o")
#: per-mode parameters (suffix _1.._k)
MODE_PARAMS = ("omega", "zeta", "psi_pvp", "dpsi_pvp", "psi_ins", "dpsi_ins")

#: model inputs (beta_dot enters only the nonlinear centripetal nozzle term)
INPUTS = ("beta", "beta_dot", "beta_ddot", "v_w")
OUTPUTS = ("Qalpha", "psi_ins", "psi_dot_ins", "z_ins", "z_dot_ins")


def param_names(modes: int) -> list[str]:
    """Names of the parameter vector ``p0``/``p`` for ``modes`` bending modes."""
    return list(RIGID_PARAMS) + list(FIXED_PARAMS) + [f"{c}_{i}" for c in MODE_PARAMS
                                                      for i in range(1, modes + 1)]


def state_names(modes: int) -> list[str]:
    """State labels: ``z, z_dot, psi, psi_dot, q1..qk, q1_dot..qk_dot``."""
    return (["z", "z_dot", "psi", "psi_dot"] + [f"q{i}" for i in range(1, modes + 1)]
            + [f"q{i}_dot" for i in range(1, modes + 1)])


def input_names() -> list[str]:
    return list(INPUTS)


def output_names() -> list[str]:
    return list(OUTPUTS)


@dataclass(frozen=True)
class Model:
    """The exported CasADi Functions of the yaw-plane model with ``modes`` bending modes.

    All take ``(x, u, p0, sigma, delta)`` except ``params``/``coefficients``
    (``(p0, sigma, delta)``):

    ``params``        -> ``p`` physical parameters (``p0 + sigma @ delta``)
    ``coefficients``  -> derived quantities ``l_cp, l_cg, l_ins, N_alpha, D, I_n``
    ``dynamics``      -> ``x_dot``
    ``outputs``       -> ``y = [Qalpha, psi_ins, psi_dot_ins, z_ins, z_dot_ins]``
    ``aux``           -> ``[alpha_cg, alpha_cp, N_f]`` (nonlinear diagnostics)
    ``jacobians``     -> ``A, B, C, D`` (d x_dot/dx, d x_dot/du, dy/dx, dy/du)
    """

    modes: int
    params: ca.Function
    coefficients: ca.Function
    dynamics: ca.Function
    outputs: ca.Function
    aux: ca.Function
    jacobians: ca.Function

    @property
    def nx(self) -> int:
        return 4 + 2 * self.modes

    @property
    def np(self) -> int:
        return len(param_names(self.modes))


@functools.lru_cache(maxsize=None)
def build_model(modes: int = 2) -> Model:
    """Build the symbolic model once per number of bending modes (cached)."""
    if modes < 0:
        raise ValueError("modes must be >= 0")
    k = modes
    names = param_names(k)
    nx, nu, nflag = 4 + 2 * k, len(INPUTS), len(FLAGS)
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    p0 = ca.SX.sym("p0", len(names))
    sigma = ca.SX.sym("sigma", len(names), nflag)
    delta = ca.SX.sym("delta", nflag)
    p = p0 + ca.mtimes(sigma, delta)
    P = {n: p[i] for i, n in enumerate(names)}

    def modal(c):
        return ca.vertcat(*[P[f"{c}_{i}"] for i in range(1, k + 1)]) if k else ca.SX(0, 1)

    omega, zeta = modal("omega"), modal("zeta")
    psi_pvp, dpsi_pvp, psi_ins, dpsi_ins = (modal(c) for c in ("psi_pvp", "dpsi_pvp", "psi_ins", "dpsi_ins"))

    m, I, T, V, Q, acc = P["m"], P["I_yy"], P["T"], P["V"], P["Q"], P["acc"]
    l_cp = P["x_cg"] - P["x_cp"]
    l_cg = P["x_pvp"] - P["x_cg"]
    l_ins = P["x_cg"] - P["x_ins"]
    N_alpha = Q * P["S_ref"] * P["CN_alpha"]
    D = T - m * acc
    m_n, l_n = P["m_n"], P["l_n"]
    I_n = P["I_o"] + m_n * l_n**2

    z, z_dot, psi, psi_dot = x[0], x[1], x[2], x[3]
    q, q_dot = x[4:4 + k], x[4 + k:4 + 2 * k]
    beta, beta_dot, beta_ddot, v_w = u[0], u[1], u[2], u[3]

    def msum(a, b):
        return ca.dot(a, b) if k else 0.0

    # airspeed at the CP (ground speed of the CP minus wind), reference-frame components
    v_ax = V - l_cp * ca.sin(psi) * psi_dot
    v_az = z_dot - v_w - l_cp * ca.cos(psi) * psi_dot
    alpha_cp = psi + ca.atan2(v_az, v_ax)
    n_f = N_alpha * (v_ax**2 + v_az**2) / V**2 * ca.sin(alpha_cp)  # normal force, local dynamic pressure

    theta_t = beta - msum(dpsi_pvp, q)  # thrust angle to the body axis (flexible rotation at the PVP)
    f_noz = m_n * l_n * (ca.cos(beta) * beta_ddot - ca.sin(beta) * beta_dot**2)  # tail-wag-dog (eq. 17)
    f_z = -T * ca.sin(psi + theta_t) + D * ca.sin(psi) - n_f * ca.cos(psi) + f_noz * ca.cos(psi)
    m_psi = (n_f * l_cp - T * l_cg * ca.sin(theta_t) + T * msum(psi_pvp, q) * ca.cos(theta_t)
             + l_cg * f_noz - I_n * beta_ddot)
    q_ddot = (-(omega**2) * q - 2 * zeta * omega * q_dot - T * psi_pvp * ca.sin(beta)
              + (I_n * dpsi_pvp - m_n * l_n * psi_pvp) * beta_ddot)
    x_dot = ca.vertcat(z_dot, f_z / m, psi_dot, m_psi / I, q_dot, q_ddot)

    # outputs: Qalpha at the CG (eq. 5, local dynamic pressure), INS (eq. 11-14)
    v_cz = z_dot - v_w
    alpha_cg = psi + ca.atan2(v_cz, V)
    qalpha = Q * (V**2 + v_cz**2) / V**2 * alpha_cg
    y = ca.vertcat(
        qalpha,
        psi - msum(dpsi_ins, q),
        psi_dot - msum(dpsi_ins, q_dot),
        z - l_ins * ca.sin(psi) + msum(psi_ins, q),
        z_dot - l_ins * ca.cos(psi) * psi_dot + msum(psi_ins, q_dot),
    )

    args, argn = [x, u, p0, sigma, delta], ["x", "u", "p0", "sigma", "delta"]
    pargs, pargn = [p0, sigma, delta], ["p0", "sigma", "delta"]
    return Model(
        modes=k,
        params=ca.Function("params", pargs, [p], pargn, ["p"]),
        coefficients=ca.Function("coefficients", pargs, [ca.vertcat(l_cp, l_cg, l_ins, N_alpha, D, I_n)],
                                 pargn, ["c"]),
        dynamics=ca.Function("dynamics", args, [x_dot], argn, ["x_dot"]),
        outputs=ca.Function("outputs", args, [y], argn, ["y"]),
        aux=ca.Function("aux", args, [ca.vertcat(alpha_cg, alpha_cp, n_f)], argn, ["aux"]),
        jacobians=ca.Function("jacobians", args,
                              [ca.jacobian(x_dot, x), ca.jacobian(x_dot, u), ca.jacobian(y, x), ca.jacobian(y, u)],
                              argn, ["A", "B", "C", "D"]),
    )
