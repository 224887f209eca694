"""The robust design's problem (paper Sec. 4.2.1-4.2.2): one design point's plants, goals and
settings.

A :class:`RobustProblem` is the weighted design plant of :func:`vegasim.design.design_plant` with
the launcher's bending modes, the delay, the actuator, the Dryden wind input and the baseline's
fixed filters of the point, at a list of *models* (flag cases; the nominal plant first). The
objective is the worst norm over the models (plus, where load relief is wanted, a load channel
``v_w -> Qalpha``, :class:`LoadGoal`); the hard goals are the nominal Table 2 margins of the
flexible loop on the nominal plant and the dispersed ones on every other model
(:func:`vegasim.design.margin_goals`), and, between design points, the nominal margins of the
scheduled law (:class:`BetweenGoal`, :func:`between_constraints`: the neighbour's gains folded in,
:func:`fold_gain`). :class:`RobustSettings` is the method's side (:mod:`vegasim.design._robust_loop`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Sequence

import control
import numpy as np

from ..controller import ControllerPoint, GainSchedule
from ..mission import Mission
from ..plant import operating_point
from ._tune import channel_plant, margin_goals, tune_point
from ._weights import GAINS, DesignWeights

__all__ = ["LOAD_WINDOW", "LoadGoal", "BetweenGoal", "RobustSettings", "RobustProblem", "between_constraints",
           "fold_gain"]

#: the design times [s] where the robust design asks for load relief. The paper (Sec. 4.2.2) asks
#: for it "about the maximum dynamic pressure region (t = 40-60 s)"; here the window starts at 30 s
#: because the campaigns' Qalpha peaks fall there too (issue 25: design for the load where they
#: fall). Over 60 dispersed baseline flights per profile with moderate turbulence the peaks fall at
#: 48 s (kourou-strong-10.5km, all), 56 s (kourou-moderate-14km, all), 30 s or 64 s
#: (kourou-strong-18.5km: 38 % before 35 s, 55 % after 60 s) and 27 s (kourou-moderate-22km: 87 %
#: before 35 s, in the transonic turbulence). Over 4 x 500 dispersed flights (seed 1, not the
#: bundled campaigns' seed 0; scripts/compare_schedules.py, results/robust_choices/compare.csv) the
#: design with its 30 s point under the load goal cuts the mean Qalpha peak by 1.4 % and its 2-norm
#: by 3.5 % against the baseline, and raises the attitude-error peak by 2.1 %, where the former
#: design (30 s without the load goal: Kp -9 %, Kd -18 %; 20 s its stalled design) gave -0.5 %,
#: -1.5 % and +7.1 %. At 20 s the loop stalls and keeps the baseline (RobustPoint.note).
LOAD_WINDOW = (30.0, 60.0)


@dataclass(frozen=True)
class LoadGoal:
    """The load channel of the robust objective: the raw wind ``v_w`` [m/s] (not the Dryden
    input) to ``Qalpha`` [Pa rad], weighted.

    ``||.||_inf <= 1`` reads: a gust of ``amplitude`` m/s loads the vehicle by less than
    ``Qalpha_max / gain`` below ``w_c`` (the wind shear of the design profiles passes the vehicle
    in a few seconds: its energy lies below about 1 rad/s).

    Attributes
    ----------
    amplitude : float
        Wind amplitude scaling the input [m/s].
    w_c : float
        Corner of the first-order low-pass of the weight [rad/s].
    gain : float
        ``Qalpha_max`` over the allowed load [-]. Default 64, from the load front
        (``scripts/load_front.py``, ``results/load_front/front.csv``): up to 8 the goal is
        inactive (no load relief), 64 is the strongest level tried whose scheduled law meets every
        nominal Table 2 margin over 5-90 s (128 misses HF-GM between the points).
    """

    amplitude: float = 10.0
    w_c: float = 1.0
    gain: float = 64.0

    def weight(self, qalpha_max: float) -> control.StateSpace:
        """The output weight ``gain amplitude / Qalpha_max * w_c / (s + w_c)``.

        Parameters
        ----------
        qalpha_max : float
            The Qalpha bound at the point [Pa rad].

        Returns
        -------
        control.StateSpace
            SISO, on ``Qalpha`` [Pa rad] per unit input.
        """
        k = self.gain * self.amplitude / float(qalpha_max)
        return control.ss(control.tf([k * self.w_c], [1.0, self.w_c]))


@dataclass(frozen=True)
class BetweenGoal:
    """The nominal Table 2 margins of the scheduled law at a time between the tuned point and a
    neighbour whose gains are fixed: the law there is ``w K + (1 - w) K_neighbour``.

    Attributes
    ----------
    t : float
        The check time [s].
    w : float
        The tuned point's interpolation weight in ``v_ng`` at ``t`` [-].
    K_neighbour : tuple of float
        The neighbour's gains ``(Kp, Kd, Kz, Kzd)``.
    point : vegasim.controller.ControllerPoint
        The interpolated law at ``t`` (:meth:`vegasim.controller.GainSchedule.at`): its filters.
    """

    t: float
    w: float
    K_neighbour: tuple
    point: ControllerPoint


@dataclass(frozen=True)
class RobustSettings:
    """The method of :func:`robust_point` (what it searches, how far, how long).

    Attributes
    ----------
    samples : int
        Dispersed models of the first design (seeded samples of the 13 flags, besides the nominal).
    starts : int
        hinfstruct starts of the first design (the first one the start gains); later re-tunes
        start from the current gains alone.
    max_iter : int
        Worst-case iterations after the first design (each adds cases and re-tunes).
    add : int
        Cases added per iteration at most (the worst per violated margin first).
    n_mc : int
        LFT Monte Carlo samples of the search (and of the final check).
    mu_omega : int
        Frequencies of the search's mu sweep (:func:`vegasim.analysis.mu_grid`).
    corners : bool
        Search the box's corners.
    time_budget : float
        Wall-clock seconds per point: no new iteration starts after it (the current design is
        kept and its status says so). Default ``inf``: a finite budget makes the design depend
        on the machine's speed, not only on its seed.
    sqp_iter : int
        hinfstruct ``max_iter`` of each tuning (an infeasible goal set ends there, not later).
    seed : int
        Seed of the models, the starts and the Monte Carlo.
    keep_met_start : bool
        A point without a load goal whose start gains (the baseline's) already meet every
        requirement of the worst-case search and every nominal check is kept at them (status
        ``"kept"``): the robust augmentation changes the law only where a requirement or the load
        asks it. Default True. In the bundled design that is 90 s, where designing anyway
        (``vega tune --redesign-met``) changes no campaign mean by more than 0.1 %
        (``results/robust_choices/compare.csv``) and costs 40 s instead of 15 s.
    """

    samples: int = 6
    starts: int = 3
    max_iter: int = 3
    add: int = 3
    n_mc: int = 1000
    mu_omega: int = 40
    corners: bool = True
    time_budget: float = math.inf
    sqp_iter: int = 120
    seed: int = 0
    keep_met_start: bool = True


@dataclass(frozen=True)
class RobustProblem:
    """One point's robust design problem (module docstring).

    Attributes
    ----------
    mission : Mission
    t : float
        Design time [s].
    weights : DesignWeights
        The weights (the legacy weights with ``W_w = sigma_w`` for the Dryden input).
    wind : str
        Dryden level of the design plant (``"moderate"``, ``"severe"``).
    point : ControllerPoint
        The fixed filters of the point (and the start gains: the baseline's).
    modes : int
        Bending modes of the design plants.
    load : LoadGoal or None
        The load channel (None: none).
    between : tuple of BetweenGoal
        Scheduled-law goals between this point and its neighbours.
    """

    mission: Mission
    t: float
    weights: DesignWeights
    wind: str
    point: ControllerPoint
    modes: int = 2
    load: LoadGoal | None = None
    between: tuple = ()

    def with_gains(self, K) -> ControllerPoint:
        """The point's law with other gains.

        Parameters
        ----------
        K : array_like
            ``[Kp, Kd, Kz, Kzd]``.

        Returns
        -------
        vegasim.controller.ControllerPoint
        """
        return dataclasses.replace(self.point, **dict(zip(GAINS, (float(k) for k in np.ravel(K)))))

    def objectives(self) -> list:
        """Extra objective plants: the load channel on the nominal plant.

        Returns
        -------
        list of control.StateSpace
            :func:`vegasim.design.channel_plant` of :attr:`load`, padded like the design plant
            (empty without a load goal).
        """
        if self.load is None:
            return []
        from ._plant import design_plant

        m, t = self.mission, self.t
        h1 = None if self.point.h1_wz == self.point.h1_wp else (self.point.h1_wz, self.point.h1_wp)
        filt = _filters(self.point)
        like = design_plant(m, t, self.weights, self.wind, h1=h1, filters=filt, modes=self.modes)
        qa = float(m.qalpha_max(operating_point(m, t).mach))
        return [channel_plant(m, t, ["v_w"], ["Qalpha"], self.load.weight(qa), weights=self.weights.replace(W_w=1.0),
                              wind=None, h1=h1, filters=filt, modes=self.modes, like=like)]

    def goals(self, models: Sequence[dict]) -> dict:
        """The hard goals of a tuning over ``models``.

        Parameters
        ----------
        models : sequence of dict
            Flag cases (``{}``: the nominal plant).

        Returns
        -------
        dict
            ``{name: constraint plant}``: the nominal margins on the nominal model, the dispersed
            ones on the others (:func:`vegasim.design.margin_goals`), the scheduled law's nominal
            margins at the :attr:`between` times (:func:`between_constraints`).
        """
        m, t = self.mission, self.t
        out = {}
        for i, d in enumerate(models):
            kind = "dispersed" if d else "nominal"
            for k, v in margin_goals(m, t, self.point, kind=kind, delta=d or None).items():
                out[f"{k} (model {i})" if d else k] = v
        out.update(between_constraints(m, self.between))
        return out

    def tune(self, models: Sequence[dict], K0, starts: int, seed: int, max_iter: int):
        """One multi-model tuning (:func:`vegasim.design.tune_point`).

        Parameters
        ----------
        models : sequence of dict
            Flag cases of the objective plants and the hard goals (:meth:`goals`).
        K0 : array_like
            The first start's gains.
        starts : int
            hinfstruct starts (the others random).
        seed : int
            Seed of the starts.
        max_iter : int
            hinfstruct's SQP iteration limit.

        Returns
        -------
        vegasim.design.TunePoint
        """
        h1 = None if self.point.h1_wz == self.point.h1_wp else (self.point.h1_wz, self.point.h1_wp)
        return tune_point(self.mission, self.t, self.weights, wind=self.wind, starts=starts, seed=seed, h1=h1,
                          filters=_filters(self.point), delta=[d or None for d in models], modes=self.modes, K0=K0,
                          objectives=self.objectives(), constraints=self.goals(models), max_iter=max_iter)

    def nominal_failures(self, point: ControllerPoint) -> list[str]:
        """The nominal Table 2 checks a law misses at this time and at the :attr:`between` times.

        Parameters
        ----------
        point : vegasim.controller.ControllerPoint
            The law at this time (its gains also make the laws between the points).

        Returns
        -------
        list of str
            ``"t=50 s dm_s_min"``-like entries (:func:`vegasim.analysis.failing_times`).
        """
        from ..analysis import margins_table, nominal_requirements

        req = nominal_requirements(self.mission)
        out = []
        for tt, pt in [(self.t, point)] + [(b.t, _between_law(b, point)) for b in self.between]:
            df = margins_table(self.mission, GainSchedule("p", (_with_vng(self.mission, tt, pt),)), times=[tt],
                               requirements=req)
            from ..analysis import failing_times

            out += [f"t={tt:g} s {c}" for _, cs in failing_times(df) for c in cs]
        return out


def between_constraints(mission: Mission, between: Sequence[BetweenGoal]) -> dict:
    """Hard goals (:func:`synthesis.hinfstruct` ``constraints``) of the scheduled law between points.

    Parameters
    ----------
    mission : Mission
        The mission.
    between : sequence of BetweenGoal
        The check times and their fixed neighbours.

    Returns
    -------
    dict
        ``{name: constraint plant}``: the nominal margin goals of
        :func:`vegasim.design.margin_goals` of each interpolated law, with the neighbour's part of
        the gains folded in (:func:`fold_gain`), so that the tuned gains close them.
    """
    out = {}
    for b in between:
        Kf = (1.0 - b.w) * np.asarray(b.K_neighbour, float).reshape(1, 4)
        for k, v in margin_goals(mission, b.t, b.point).items():
            out[f"{k} at {b.t:g} s"] = fold_gain(v, Kf, b.w, nmeas=4, ncon=1)
    return out


def _filters(point: ControllerPoint) -> dict:
    from ._plant import BENDING_FILTER_KEYS

    return {k: float(getattr(point, k)) for k in BENDING_FILTER_KEYS}


def _with_vng(mission: Mission, t: float, pt: ControllerPoint) -> ControllerPoint:
    return dataclasses.replace(pt, v_ng=float(operating_point(mission, t).v_ng))


def _between_law(b: BetweenGoal, point: ControllerPoint) -> ControllerPoint:
    K = b.w * point.gains + (1.0 - b.w) * np.asarray(b.K_neighbour, float)
    return dataclasses.replace(b.point, **dict(zip(GAINS, map(float, K))))


def fold_gain(H: control.StateSpace, K_fixed, w: float, nmeas: int, ncon: int) -> control.StateSpace:
    """``H'`` with ``Fl(H', K) = Fl(H, K_fixed + w K)``.

    The static part ``K_fixed`` is closed inside the plant (``u = K_fixed y + u'``) and the
    measurements scaled by ``w`` (``y' = w y``): a hard goal on a law that is affine in the tuned
    gains, the scheduled law between two design points ``K(t) = w K_a + (1 - w) K_b`` with ``K_b``
    fixed.

    Parameters
    ----------
    H : control.StateSpace
        Plant with the last ``nmeas`` outputs the measurements and the last ``ncon`` inputs the
        controls.
    K_fixed : array_like
        The fixed gain, shape ``(ncon, nmeas)``.
    w : float
        Factor of the tuned gain.
    nmeas, ncon : int
        Measurements and controls.

    Returns
    -------
    control.StateSpace
        The same inputs and outputs as ``H``.

    Raises
    ------
    ValueError
        If ``I - D22 K_fixed`` is singular (an ill-posed partial loop).
    """
    A, B, C, D = (np.asarray(x, float) for x in (H.A, H.B, H.C, H.D))
    n = A.shape[0]
    B, C, D = B.reshape(n, -1), C.reshape(-1, n), D.reshape(H.noutputs, H.ninputs)
    nd, nz = H.ninputs - ncon, H.noutputs - nmeas
    Kf = np.atleast_2d(np.asarray(K_fixed, float)).reshape(ncon, nmeas)
    B1, B2 = B[:, :nd], B[:, nd:]
    C1, C2 = C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nd], D[:nz, nd:], D[nz:, :nd], D[nz:, nd:]
    F = np.eye(nmeas) - D22 @ Kf
    if np.linalg.cond(F) > 1e12:
        raise ValueError("fold_gain: I - D22 K_fixed is singular")
    Fi = np.linalg.inv(F)  # y = Fi (C2 x + D21 d + D22 u')
    Yx, Yd, Yu = Fi @ C2, Fi @ D21, Fi @ D22
    Ux, Ud, Uu = Kf @ Yx, Kf @ Yd, Kf @ Yu + np.eye(ncon)  # u = K_fixed y + u'
    A2 = A + B2 @ Ux
    Bn = np.hstack([B1 + B2 @ Ud, B2 @ Uu])
    Cn = np.vstack([C1 + D12 @ Ux, w * Yx])
    Dn = np.block([[D11 + D12 @ Ud, D12 @ Uu], [w * Yd, w * Yu]])
    return control.ss(A2, Bn, Cn, Dn)
