"""The uncertain TVC open loop as one LFT: delay, actuator, launcher and control law.

:func:`uncertain_loop` connects :func:`vegasim.plant.delay_lft`, :func:`vegasim.plant.actuator_lft`
and :func:`vegasim.plant.uncertain_plant` with the control law into the uncertain open loop of
:func:`vegasim.analysis.open_loop`, ``Delta = diag(Delta_LV, delta_tau I, delta_TVC I)``.
"""
from __future__ import annotations

from synthesis.lft import UncertainStateSpace, reorder, select, series

from ..controller import ControllerPoint, control_law
from ..mission import FLAGS, Mission
from ..plant import actuator_lft, delay_lft, uncertain_plant

__all__ = ["uncertain_loop", "LOOP_BLOCKS"]

#: Delta blocks of the uncertain loop, in order: Table 1 flags, then the delay and the actuator
LOOP_BLOCKS = FLAGS + ("tau", "TVC")
_MEAS = ["psi_ins", "psi_dot_ins", "z_ins", "z_dot_ins"]


def uncertain_loop(mission: Mission, t: float, point: ControllerPoint, modes: int = 2,
                   delay: str | None = "pade") -> UncertainStateSpace:
    """The uncertain TVC open loop ``L = -K P`` of :func:`vegasim.analysis.open_loop` as one LFT.

    ``P`` = delay (``"pade"``: :func:`vegasim.plant.delay_lft`; ``None``: none, for an exact
    delay applied in the frequency domain), :func:`vegasim.plant.actuator_lft`,
    :func:`vegasim.plant.uncertain_plant` (``beta, beta_ddot`` to the four INS outputs,
    ``v_w = 0``); ``K`` the control law.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Time from liftoff [s].
    point : vegasim.controller.ControllerPoint
        The control law (gains and filters H1, H3, H4).
    modes : int
        Number of bending modes in the launcher model.
    delay : {"pade", None}
        ``"pade"``: the delay LFT (2nd-order Pade, flag ``tau``) in the loop; ``None``: no delay.

    Returns
    -------
    synthesis.lft.UncertainStateSpace
        Input ``beta_c`` [rad], output ``-beta_c'`` [rad]; ``Delta`` blocks in
        :data:`LOOP_BLOCKS` order (those with channels). Exact, not a fit: ``Fu(M, Delta)`` at
        a flag vector is :func:`vegasim.analysis.open_loop` with the Pade delay at those flags
        (to round-off; ``tests/test_lft.py``).

    Raises
    ------
    ValueError
        ``delay`` is neither ``"pade"`` nor None.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 4.2 (LFT models of launcher, delay and TVC), eq. 20.
    """
    G = select(uncertain_plant(mission, t, modes), outputs=_MEAS, inputs=["beta", "beta_ddot"])
    parts = ([delay_lft(mission)] if delay == "pade" else []) + [actuator_lft(mission), G]
    if delay not in ("pade", None):
        raise ValueError(f"delay must be 'pade' or None, got {delay!r}")
    K = control_law(point)
    L = series(*parts, K, inputs=["beta_c"], outputs=["-beta_c'"])
    L = select(L, sign=-1.0)
    return reorder(L, LOOP_BLOCKS)
