"""Legacy recovery: weights calibrated so that the structured design gives back the baseline (paper Sec. 3.3).

The paper fine-tuned its weights by hand until the structured H-infinity tuning recovered the
legacy controller's gains. Here it is automatic: the weights the paper fixes
(:data:`PAPER_FIXED`, ``h_u = Kp H1(inf)`` among them) stay fixed; four of the weights it tunes
(:data:`CAL_CANDIDATES`) are calibrated per point, with no more free parameters than gains, so
that :func:`vegasim.design.tune_point` on the design plant with those weights returns the
baseline gains (:func:`calibrate_point`: elasticities, a best-conditioned selection, Newton steps
with Broyden updates). :func:`calibrate_schedule` runs it along the design times by continuation
from an anchor point; ``vega tune --design legacy`` calls it.

The design plant carries the baseline's fixed filters of the point, H1 and by default H3 H4
(:func:`vegasim.design.design_plant`): the baseline's gains were designed with them in the loop,
and without them the calibration recovers the baseline at fewer points (figures:
docs/results.md).

What a result is: the calibration is a local search on a map ``K(w)`` that is evaluated by
local optimisations (each tuning from random starts) and is not smooth where the active channel
of the weighted norm changes. The reported mismatch is that of the final tuning, whatever it is;
a point that stays above ``tol`` is a local minimum of the search, not a proof that no weights
of this structure recover the baseline (docs/results.md, "Why 5 and 90 s miss").
"""
from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd

from ..mission import Mission, load_mission
from ..plant import operating_point
from ._plant import _resolve_fixed, baseline_h1, h1_hf_gain
from ._progress import tick
from ._tune import tune_point
from ._weights import GAINS, DesignWeights, mission_bounds

__all__ = ["CAL_CANDIDATES", "CAL_RANGE", "CAL_TOL", "CalibrationResult", "ELASTICITY_PARAMS", "LEGACY_WEIGHTS_INPUTS", "calibration_base", "PAPER_FIXED", "S_MAX_FLOOR", "calibrate_point", "calibrate_schedule", "refine_gauss_newton", "select_parameters", "weight_elasticities"]


#: weights the paper fixes (Sec. 3.2), never calibrated: ``W_psic`` = 1 deg, ``W_w`` = 10 m/s,
#: the sensor noises ``W_n``, ``w_psi`` = 20 rad/s, ``h_psi`` = -60 dB, ``w_u`` = 30 rad/s,
#: ``l_u = beta_max``, ``h_u = Kp H1(inf)`` (fixed by the controller structure, Table 3) and
#: ``Qalpha_max`` from the mission's envelope
PAPER_FIXED = ("W_psic", "W_w", "W_n", "w_psi", "h_psi_db", "w_u", "beta_max_deg", "h_u", "qalpha_max")


#: weights the paper tunes (Sec. 3.2: "W_psidc is tuned to balance the attitude and attitude rate
#: channels", "W_zc is adjusted to balance the lateral feedback channels", ``||S_psi||_inf``, and the
#: maximum drift and drift rate ``z_max``, ``z_dot_max``) plus ``W_zdc``, the drift-rate command
#: amplitude the paper leaves unstated: the candidates of the calibration
CAL_CANDIDATES = ("W_psidc", "S_max", "z_max", "z_dot_max", "W_zc", "W_zdc")


#: every parameter :func:`weight_elasticities` measures by default
ELASTICITY_PARAMS = CAL_CANDIDATES + ("h_u", "W_psic", "W_w", "qalpha_max", "w_u", "w_psi")


#: the calibration keeps every weight within this factor of its starting value
CAL_RANGE = 30.0


#: the smallest ``S_max`` the calibration takes (a sensitivity peak must exceed 1)
S_MAX_FLOOR = 1.05


#: what the calibrated legacy weights are derived from: the fields the calibration reads, no others.
#: The nominal rigid design plant (geometry.diameter, geometry.x_pvp, ins.x_ins, the nozzle, the burn
#: time and the exit diameter, the trajectory, the actuator's bandwidth and damping, the Pade delay
#: tau; the tables thrust, mass properties, aero), the output weights' bounds (requirements.z_max,
#: z_dot_max, beta_max and the Qalpha envelope), and the calibration's targets, the baseline gains
#: and fixed filters (the rule and the bending frequencies). Not the uncertainty levels, the
#: actuator's dispersion nor the delay's sigma (the design plant is nominal: delta = 0), not the
#: Table 2 margin bounds (checked after the design, never used to calibrate), not the design points
#: (each point is calibrated at its own time; a missing one is refused by the wind designs). Found
#: by tracing the fields the calibration reads (docs/missions.md#derived-tables).
LEGACY_WEIGHTS_INPUTS = ("mission.toml[geometry.diameter,geometry.x_pvp,ins.x_ins,nozzle,propulsion.burn_time,"
                         "propulsion.nozzle_exit_diameter,trajectory,tvc.omega_n,tvc.zeta,delay.tau,"
                         "requirements.z_max,requirements.z_dot_max,requirements.beta_max]",
                         "thrust.csv", "mass_properties.csv", "aero.csv", "bending.csv", "qalpha_envelope.csv",
                         "baseline_rule.csv")
#: default target of the calibration: largest relative gain mismatch (1 %)
CAL_TOL = 1e-2


@dataclass(frozen=True)
class CalibrationResult:
    """Calibrated weights at one point and the achieved relative gain mismatch.

    Parameters
    ----------
    t : float
        Design time [s].
    weights : DesignWeights
        The calibrated weights (every weight not in ``params`` keeps its starting value).
    K : numpy.ndarray
        Gains of the final tuning with ``weights`` (rad/rad, rad/(rad/s), rad/m, rad/(m/s)).
    K_baseline : numpy.ndarray
        The baseline gains aimed at (same units).
    gamma : float
        Exact H-infinity norm of the final tuning (a local optimum).
    rel_error : numpy.ndarray
        ``(K - K_baseline)/|K_baseline|`` per gain (a fraction, not %).
    n_tunings : int
        Tunings the calibration ran (the final one included).
    params : tuple of str
        The four weights the calibration moved (the last selection, see :func:`calibrate_point`).
    history : tuple of dict
        One entry per selection: ``params``, ``max_rel_error``, ``tunings`` (and
        ``second_start`` for the second start without and with H1).
    """

    t: float
    weights: DesignWeights
    K: np.ndarray
    K_baseline: np.ndarray
    gamma: float
    rel_error: np.ndarray  # (K - K_b)/|K_b| per gain
    n_tunings: int
    params: tuple = ()
    history: tuple = ()

    @property
    def max_rel_error(self) -> float:
        """The largest relative gain mismatch.

        Returns
        -------
        float
            ``max |rel_error|`` (a fraction).
        """
        return float(np.max(np.abs(self.rel_error)))


def select_parameters(J: pd.DataFrame, n: int = 4, exclude=()) -> tuple[str, ...]:
    """The ``n`` weights whose elasticity Jacobian is best conditioned.

    Parameters
    ----------
    J : pandas.DataFrame
        Elasticities, parameters x gains (:func:`weight_elasticities`).
    n : int
        Number of parameters to select (4: a square system for four gains).
    exclude : collection of frozenset
        Subsets (sets of names) that are skipped.

    Returns
    -------
    tuple of str
        The ``n`` row names with the largest smallest singular value (a parameter whose channel
        is inactive at the optimum has zero elasticities and is never chosen while better ones
        exist). Exhaustive over the subsets: the best selection, at the measured ``J``.
    """
    import itertools

    best, best_s = None, -1.0
    for combo in itertools.combinations(J.index, n):
        if frozenset(combo) in exclude:
            continue
        s = float(np.linalg.svd(J.loc[list(combo)].to_numpy(float), compute_uv=False)[-1])
        if s > best_s:
            best, best_s = combo, s
    return tuple(best)


def calibrate_point(mission: Mission, t: float, K_baseline: Sequence[float], weights0: DesignWeights | None = None,
                    starts: int = 5, seed: int = 0, cal_starts: int = 2, tol: float = CAL_TOL,
                    wind: str | None = None, hinf_tol: float = 1e-4,
                    candidates: Sequence[str] = CAL_CANDIDATES, iters: int = 12,
                    reselect: int = 3, filters="baseline") -> CalibrationResult:
    """Calibrate four weights so that tuning recovers ``K_baseline`` (legacy recovery, Sec. 3.3).

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    K_baseline : sequence of float
        The gains to recover ``(Kp [rad/rad], Kd [rad/(rad/s)], Kz [rad/m], Kzd [rad/(m/s)])``.
    weights0 : DesignWeights, optional
        Starting weights; default the Table 3 guidelines with ``h_u = Kp H1(inf)``.
    starts : int
        Random starts of the final tuning.
    seed : int
        Seed of every tuning.
    cal_starts : int
        Random starts of each inner tuning.
    tol : float
        Target of the largest relative gain mismatch (a fraction; the search stops below
        ``tol/2``).
    wind : {None, "moderate", "severe"}
        Dryden filter at the wind input of the design plant (legacy: None).
    hinf_tol : float
        Certification tolerance of the inner tunings.
    candidates : sequence of str
        The weights step 1 may select from (at least four distinct scalar fields of
        :class:`DesignWeights`; default :data:`CAL_CANDIDATES`).
    iters : int
        Newton steps per selection.
    reselect : int
        How many times a stalled search measures again and re-selects.
    filters : "baseline", None or dict
        The fixed bending filters H3 H4 of the design plant (as :func:`vegasim.design.tune_point`).

    Returns
    -------
    CalibrationResult
        The best weights found and the mismatch of the final tuning with them.

    Raises
    ------
    ValueError
        Bad ``candidates`` (unknown, not scalar, fewer than four, repeated) or ``filters``.

    Notes
    -----
    The paper fine-tuned its weights by hand, with the weights of :data:`PAPER_FIXED` fixed;
    this automates it with no more free parameters than gains. From ``weights0`` (default: the
    Table 3 guideline weights, :meth:`DesignWeights.from_guidelines`, which also fix
    ``h_u = Kp H1(inf)``):

    1. measure the elasticities ``d log|K| / d log w`` of the :data:`CAL_CANDIDATES`
       (:func:`weight_elasticities`, central differences);
    2. keep the four whose 4 x 4 Jacobian is best conditioned (:func:`select_parameters`): a
       square system, four weights for four gains;
    3. Newton steps on ``log|K(w)| - log|K_b|`` in those log weights with Broyden updates
       (:func:`refine_gauss_newton`), each weight within a factor :data:`CAL_RANGE` of its start;
    4. if that stalls above ``tol/2`` (a channel became inactive), measure again at the best
       weights and re-select (at most ``reselect`` times); a selection that made no progress is
       not chosen again from the same point, and the differences are then taken closer (a kink of
       ``K(w)``, where the active channel changes, spoils wide central differences).

    Inner tunings: :func:`tune_point` from ``cal_starts`` random starts, fixed ``seed``, certified
    to ``hinf_tol`` (so that ``K(w)`` is smooth enough for differences). The best weights are then
    tuned from ``starts`` random starts (the baseline enters the weights only, never the starting
    gains) and ``rel_error`` is the mismatch of *that* tuning, reported whatever it is.

    When the mismatch stays at or above ``tol/2`` with H1 in the plant, a second start
    calibrates without H1 (``h_u = Kp``) and then with H1 from those weights; the closer of the
    two is kept. A local search: see the module docstring for what a remaining mismatch means.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 3.2-3.3, Table 3.
    """
    Kb = np.asarray(K_baseline, float).ravel()
    candidates = _check_candidates(candidates)
    h1, filters = _resolve_fixed(mission, t, "baseline", filters)
    h_u = abs(float(Kb[0])) * h1_hf_gain(h1)  # HF gain of beta_c/psi_c: Kp H1(inf)
    w_start = (weights0 if weights0 is not None
               else DesignWeights.from_guidelines(*Kb, **mission_bounds(mission)).replace(h_u=h_u))
    kw = dict(cal_starts=cal_starts, seed=seed, tol=tol, wind=wind, hinf_tol=hinf_tol, candidates=candidates,
              iters=iters, reselect=reselect, filters=filters)
    w, err, n_tot, params, hist = _calibrate_from(mission, t, Kb, w_start, h1, **kw)
    if h1 is not None and np.max(np.abs(err)) >= tol / 2:
        # a second start: calibrate without H1 (h_u = Kp), then with H1 from those weights; kept
        # if it ends closer (it did at a vv05-like point: docs/results.md)
        wh = w_start
        for h1s, stage in ((None, "without H1"), (h1, "with H1")):
            wh = wh.replace(h_u=abs(float(Kb[0])) * h1_hf_gain(h1s))
            wh, eh, n1, ph, h_ = _calibrate_from(mission, t, Kb, wh, h1s, **kw)
            n_tot += n1
            hist = hist + [{**x, "second_start": stage} for x in h_]
        if np.max(np.abs(eh)) < np.max(np.abs(err)):
            w, err, params = wh, eh, ph
    tp = tune_point(mission, t, w, wind=wind, starts=starts, seed=seed, h1=h1, filters=filters)
    tick()
    return CalibrationResult(float(t), w, tp.K, Kb, tp.gamma, (tp.K - Kb) / np.abs(Kb), n_tot + 1,
                             tuple(params), tuple(hist))


def _calibrate_from(mission, t, Kb, w_start, h1, cal_starts, seed, tol, wind, hinf_tol, candidates, iters,
                    reselect, filters=None):
    """Steps 1-4 of :func:`calibrate_point` from ``w_start`` with the fixed ``h1``:
    ``(weights, rel_error, tunings, params, history)``."""
    lo, hi = _cal_bounds(mission, t, w_start, candidates)
    w, n_tot, hist = w_start, 0, []
    err = np.full(4, np.inf)
    params: tuple = ()
    tried: set = set()
    step = 0.05
    for _ in range(reselect + 1):
        J = weight_elasticities(mission, t, w, params=candidates, step=step, starts=cal_starts, seed=seed,
                                hinf_tol=hinf_tol, wind=wind, h1=h1, filters=filters)
        n_tot += 2 * len(candidates)
        params = select_parameters(J, exclude=tried)
        w1, e1, n1 = refine_gauss_newton(mission, t, Kb, w, params=params, iters=iters, tol=tol,
                                         starts=cal_starts, seed=seed, hinf_tol=hinf_tol, wind=wind,
                                         J=J.loc[list(params)], bounds=(lo, hi), h1=h1, filters=filters)
        n_tot += n1
        hist.append({"params": list(params), "max_rel_error": float(np.max(np.abs(e1))), "tunings": n1})
        if np.max(np.abs(e1)) < np.max(np.abs(err)):
            w, err, tried = w1, e1, set()
        else:
            # no progress from this point with this selection: a kink of K(w) (the active channel
            # changed) spoils the central differences; measure closer and try another selection
            tried.add(frozenset(params))
            step /= 2
        if np.max(np.abs(err)) < tol / 2:
            break
    return w, err, n_tot, params, hist


def _cal_bounds(mission: Mission, t: float, w: DesignWeights, candidates: Sequence[str]) -> tuple[dict, dict]:
    """``(lower, upper)`` of each calibrated parameter: within a factor :data:`CAL_RANGE` of its
    value in ``w``, of either sign (``h_psi_db`` is a negative level in dB: ``v/30 > 30 v`` there, and
    unsorted bounds pinned it at 30 times its start), ``S_max`` not below :data:`S_MAX_FLOOR`."""
    lo, hi = {}, {}
    for p in candidates:
        v = _param_value(mission, t, w, p)
        lo[p], hi[p] = sorted((v / CAL_RANGE, v * CAL_RANGE))
    if "S_max" in lo:
        lo["S_max"] = max(lo["S_max"], S_MAX_FLOOR)
    return lo, hi


def _check_candidates(candidates) -> tuple[str, ...]:
    """``candidates`` of :func:`calibrate_point` as a tuple: at least four distinct scalar fields of
    :class:`DesignWeights` (``W_n`` is a 4-vector); a one-line ValueError otherwise."""
    scalar = [f.name for f in dataclasses.fields(DesignWeights) if f.name != "W_n"]
    cand = tuple(candidates)
    bad = [p for p in cand if p not in scalar]
    if bad:
        raise ValueError(f"candidates: {bad[0]!r} is not a scalar weight of DesignWeights (one of {', '.join(scalar)})")
    if len(set(cand)) < 4:
        raise ValueError(f"candidates: need at least four distinct weights for the four gains, got {list(cand)}")
    twice = [p for i, p in enumerate(cand) if p in cand[:i]]
    if twice:
        raise ValueError(f"candidates: {twice[0]!r} is given twice")
    return cand


def _result_record(c: CalibrationResult) -> dict:
    """A calibrated point as JSON (a saved step of :func:`calibrate_schedule`)."""
    return {"t": c.t, "weights": c.weights.to_dict(), "K": [float(k) for k in c.K],
            "K_baseline": [float(k) for k in c.K_baseline], "gamma": float(c.gamma),
            "rel_error": [float(e) for e in c.rel_error], "n_tunings": int(c.n_tunings), "params": list(c.params),
            "history": list(c.history)}


def _result_from(rec: dict) -> CalibrationResult:
    return CalibrationResult(float(rec["t"]), DesignWeights.from_dict(rec["weights"]), np.asarray(rec["K"], float),
                             np.asarray(rec["K_baseline"], float), float(rec["gamma"]),
                             np.asarray(rec["rel_error"], float), int(rec["n_tunings"]), tuple(rec["params"]),
                             tuple(rec["history"]))


#: the code that decides a calibration's result (a point saved by other code is not reused): these
#: modules and every module of the folders (the whole of hinfstruct)
_CAL_CODE = ("vegasim/design/_calibrate", "vegasim/design/_tune", "vegasim/design/_plant", "vegasim/design/_weights",
             "vegasim/plant/_linearise", "vegasim/plant/_model", "vegasim/plant/_operating_point",
             "vegasim/plant/_trajectory", "vegasim/plant/_actuation", "synthesis/hinfstruct/", "synthesis/norms",
             "synthesis/tunable", "synthesis/goals")


def calibration_base(mission: Mission, K_baseline: dict, kw: dict) -> str:
    """What every saved point of a calibration depends on: the legacy weights' inputs (the fields
    and tables of ``LEGACY_WEIGHTS_INPUTS``, by content), the baseline gains, the options and the
    code of the calibration and of ``hinfstruct``.

    Parameters
    ----------
    mission : Mission
        The mission.
    K_baseline : dict
        ``{t: gains}`` the calibration recovers.
    kw : dict
        The options of :func:`calibrate_point`.

    Returns
    -------
    str
        The hex digest.
    """
    import pathlib

    from .._io import source_digest
    from ..mission import fingerprint
    from ._progress import digest

    root = pathlib.Path(__file__).resolve().parent.parent.parent
    files = [f for m in _CAL_CODE for f in (sorted((root / m).glob("*.py")) if m.endswith("/") else [root / f"{m}.py"])]
    code = {f.relative_to(root).as_posix(): source_digest(f) for f in files if f.is_file()}
    kb = {f"{t:g}": [float(k) for k in np.ravel(v)] for t, v in K_baseline.items()}
    return digest(fingerprint(mission.path, LEGACY_WEIGHTS_INPUTS), kb, {k: kw[k] for k in sorted(kw)}, code)


def _calibrate_chain(args):
    mission_name, times, Kb, w0, kw, progress = args[:6]
    ck_path, base = args[6:8] if len(args) > 6 else (None, None)
    restart = args[8] if len(args) > 8 else True
    import time

    from ._progress import Checkpoint, digest

    m = load_mission(mission_name)
    saved = Checkpoint(ck_path)
    out = []
    w = None if w0 is None else DesignWeights.from_dict(w0)
    for t in times:
        t0 = time.perf_counter()
        # continuation: the neighbour's calibrated weights, with this point's structural
        # h_u = Kp H1(inf) (the HF gain of beta_c/psi_c with the baseline's fixed H1)
        start = None if w is None else w.replace(h_u=abs(float(Kb[t][0])) * h1_hf_gain(baseline_h1(m, t)))
        key = digest(base, t, None if start is None else start.to_dict(), *(() if restart else ("repair",)))
        rec = saved.get(key) if base is not None else None
        if rec is not None:  # calibrated by an earlier, interrupted run with the same inputs
            c = _result_from(rec["result"])
            if progress:
                print(f"  calibrated t = {t:g} s: max rel. gain error {100 * c.max_rel_error:.2f} % (saved, "
                      f"{saved.path})", flush=True)
            out.append(c)
            w = c.weights
            continue
        c = calibrate_point(m, t, Kb[t], weights0=start, **kw)
        restarted = False
        if restart and start is not None and c.max_rel_error > kw.get("tol", CAL_TOL):
            # the neighbour's weights can sit in another basin of K(w) than this point's
            # baseline (its filters or bandwidth differ): calibrate again from this point's own
            # Table 3 guidelines and keep the better of the two
            c2 = calibrate_point(m, t, Kb[t], weights0=None, **kw)
            n = c.n_tunings + c2.n_tunings
            c = dataclasses.replace(c2 if c2.max_rel_error < c.max_rel_error else c, n_tunings=n)
            restarted = True
        if base is not None:
            saved.save(key, {"t": t, "result": _result_record(c)})
        if progress:
            print(f"  calibrated t = {t:g} s: max rel. gain error {100 * c.max_rel_error:.2f} %, "
                  f"weights {', '.join(c.params)}, {c.n_tunings} tunings"
                  f"{' (warm start and Table 3 guidelines, the better kept)' if restarted else ''}, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)
        out.append(c)
        w = c.weights
    return out


def calibrate_schedule(mission_name: str, times: Sequence[float], K_baseline: dict, anchor: float | None = None,
                       workers: int = 2, weights0: DesignWeights | None = None, progress: bool = True,
                       checkpoint=None, anchor_fallback: int = 2, **kw) -> dict:
    """Calibrate every design time by continuation outwards from an anchor.

    ``anchor`` is calibrated first (from ``weights0`` or the Table 3 guidelines), then the points
    outwards, each warm-started from its neighbour's calibrated weights (with its own
    ``h_u = Kp H1(inf)``); a point whose warm-started calibration misses ``tol`` is calibrated
    again from its own Table 3 guidelines and the better of the two is kept (its ``n_tunings``
    counts both). The two branches (``t > anchor`` and ``t < anchor``) run in parallel when
    ``workers >= 2``. An anchor whose calibration misses ``tol`` gives way to the nearest other
    design time (up to ``anchor_fallback`` of them, nearest first, the earlier on a tie) whose
    calibration from the same start comes closer, and the chains start from that one (on vv05-like
    with issue 23's data the 50 s calibration from the Table 3 guidelines ends at 50 %, 40 s's at
    0.3 %). Then two repair sweeps (:func:`_repair_sweeps`): a point still above
    ``tol`` is calibrated again from the weights of its neighbour when that one came closer, so
    an anchor that misses ``tol`` does not carry its miss to the points beyond it.

    Parameters
    ----------
    mission_name : str or path-like
        Bundled mission name or folder (each worker loads the mission).
    times : sequence of float
        Design times [s].
    K_baseline : dict
        ``{t [s]: (Kp, Kd, Kz, Kzd)}`` of the baseline (rad/rad, rad/(rad/s), rad/m, rad/(m/s)).
    anchor : float, optional
        The time calibrated first [s]; default, and when not one of ``times``, the middle
        design time (50 s for the bundled missions' 5-90 s).
    workers : int
        Processes (at most two branches run in parallel).
    weights0 : DesignWeights, optional
        Starting weights of the anchor; default its Table 3 guidelines.
    progress : bool
        Print one line per calibrated point and show a tqdm bar counting the tunings (a point
        takes tens to hundreds).
    checkpoint : path-like, optional
        A JSONL file where each calibrated point is saved at once, keyed on its inputs
        (:func:`calibration_base`) and its start weights: the same call after a Ctrl-C or a
        crash takes the saved points from it and gives the same result as an uninterrupted
        calibration.
    anchor_fallback : int
        Other design times tried as the anchor when the anchor misses ``tol`` (0: none).
    **kw
        Passed to :func:`calibrate_point` (``starts``, ``seed``, ``tol``, ``filters``, ...).

    Returns
    -------
    dict
        ``{t [s]: CalibrationResult}`` in increasing ``t``.
    """
    from tqdm.auto import tqdm

    from ._progress import bar_thread, counting, init_counter

    times = sorted(float(t) for t in times)
    Kb = {float(t): np.asarray(K_baseline[float(t)], float) for t in times}
    if anchor is None or anchor not in times:
        anchor = times[len(times) // 2]
    base = None
    if checkpoint is not None:
        base = calibration_base(load_mission(mission_name), Kb, kw)
    ck = (checkpoint, base)
    bar = tqdm(desc="legacy calibration", unit="tuning", disable=not progress, file=sys.stderr)
    with counting() as counter, bar_thread(bar, counter):
        w0 = None if weights0 is None else weights0.to_dict()
        c0 = _calibrate_chain((mission_name, [anchor], Kb, w0, kw, progress, *ck))[0]
        tried = {anchor: c0}
        # an anchor that misses tol: the nearest other times, from the same start, until one meets it
        for t in sorted((t for t in times if t != anchor), key=lambda t: (abs(t - anchor), t))[:int(anchor_fallback)]:
            if c0.max_rel_error <= kw.get("tol", CAL_TOL):
                break
            if progress:
                print(f"  the anchor t = {anchor:g} s misses {100 * kw.get('tol', CAL_TOL):g} % "
                      f"({100 * c0.max_rel_error:.2f} %): t = {t:g} s tried as the anchor", flush=True)
            tried[t] = c = _calibrate_chain((mission_name, [t], Kb, w0, kw, progress, *ck))[0]
            if c.max_rel_error < c0.max_rel_error:
                anchor, c0 = t, c
        res = {anchor: c0}
        up = [t for t in times if t > anchor]
        down = [t for t in reversed(times) if t < anchor]
        jobs = [(mission_name, br, Kb, c0.weights.to_dict(), kw, progress, *ck) for br in (up, down) if br]
        if workers > 1 and len(jobs) > 1:
            from synthesis._parallel import process_pool

            with process_pool(min(workers, len(jobs)), initializer=init_counter, initargs=(counter,)) as ex:
                outs = list(ex.map(_calibrate_chain, jobs))
        else:
            outs = [_calibrate_chain(j) for j in jobs]
        for o in outs:
            for c in o:
                res[c.t] = c
        changed = set()  # points whose result is not the one their chain successor started from
        for t, c in tried.items():  # an anchor tried and given up: the better of its two calibrations
            if res[t] is not c:
                keep = c if c.max_rel_error < res[t].max_rel_error else res[t]
                if keep is c:
                    changed.add(t)
                res[t] = dataclasses.replace(keep, n_tunings=c.n_tunings + res[t].n_tunings)
        res = _repair_sweeps(mission_name, times, Kb, res, kw, progress, ck, anchor, changed)
    bar.close()
    return dict(sorted(res.items()))


def _repair_sweeps(mission_name, times, Kb, res: dict, kw: dict, progress: bool, ck, anchor: float,
                   changed: set) -> dict:
    """Continuation from the points that met ``tol`` into those that did not.

    The outward chains of :func:`calibrate_schedule` start every point from its neighbour nearer
    the anchor; when the anchor itself misses ``tol`` its weights carry that miss outwards
    (first seen on vv05-like with issue 23's data: the anchor 50 s at 50 % and 60-90 s at
    2.6-16.5 %; from 40 s's weights 50 s reaches 0.50 %, 60-90 s still miss). Two sweeps, upwards then
    downwards: a point still above ``tol`` whose predecessor in the sweep is closer to its
    baseline is calibrated again from that predecessor's weights (its own ``h_u``), and the better
    result is kept (``n_tunings`` counts both). Sequential (each repair feeds the next); a point
    already within ``tol`` is never touched, so a schedule that met ``tol`` everywhere is
    returned as it was; nor is a point whose chain already started it from that predecessor's
    present weights (the same start gives the same result: ``anchor`` is the chains' start,
    ``changed`` the points whose result moved after the chains).
    """
    tol = kw.get("tol", CAL_TOL)
    changed = set(changed)
    for order in (times, list(reversed(times))):
        for prev, t in zip(order, order[1:]):
            c, p = res[t], res[prev]
            if c.max_rel_error <= tol or p.max_rel_error >= c.max_rel_error:
                continue
            chained = (t > anchor and prev < t) or (t < anchor and prev > t)  # the chain came from prev
            if chained and prev not in changed:
                continue
            if progress:
                print(f"  t = {t:g} s misses {100 * tol:g} % ({100 * c.max_rel_error:.2f} %): again from the "
                      f"weights of t = {prev:g} s ({100 * p.max_rel_error:.2f} %)", flush=True)
            c2 = _calibrate_chain((mission_name, [t], Kb, p.weights.to_dict(), kw, progress, *ck, False))[0]
            n = c.n_tunings + c2.n_tunings
            if c2.max_rel_error < c.max_rel_error:
                changed.add(t)
            res[t] = dataclasses.replace(c2 if c2.max_rel_error < c.max_rel_error else c, n_tunings=n)
    return res


def _param_value(mission: Mission, t: float, w: DesignWeights, name: str) -> float:
    v = getattr(w, name)
    if v is None:  # qalpha_max: the mission envelope at the point's Mach
        v = float(mission.qalpha_max(operating_point(mission, t).mach))
    return float(v)


def weight_elasticities(mission: Mission, t: float, weights: DesignWeights,
                        params: Sequence[str] | None = None, step: float = 0.05, starts: int = 2,
                        seed: int = 0, hinf_tol: float = 1e-4, wind: str | None = None,
                        h1="baseline", filters="baseline") -> pd.DataFrame:
    """Measured elasticities ``d log|K_j| / d log w_i`` of the tuned gains at ``t``.

    Central differences in log weight (``w exp(+-step)``), each side tuned by
    :func:`vegasim.design.tune_point` from ``starts`` random starts with a fixed ``seed``,
    certified to ``hinf_tol``.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    weights : DesignWeights
        The weights at which the elasticities are taken.
    params : sequence of str, optional
        The weights to vary; default :data:`ELASTICITY_PARAMS`.
    step : float
        Half-width of the central difference in log weight.
    starts : int
        Random starts of each tuning.
    seed : int
        Seed of each tuning.
    hinf_tol : float
        Certification tolerance of each tuning.
    wind : {None, "moderate", "severe"}
        Dryden filter at the wind input of the design plant.
    h1 : "baseline", None or tuple of float
        The fixed H1 of the design plant (as :func:`vegasim.design.tune_point`).
    filters : "baseline", None or dict
        The fixed bending filters H3 H4 (as :func:`vegasim.design.tune_point`).

    Returns
    -------
    pandas.DataFrame
        Indexed by parameter, columns :data:`GAINS` (dimensionless; 0 = the weight does not
        move the gain at the optimum). Differences of local optima: where ``K(w)`` has a kink
        within the step they are not derivatives.
    """
    params = tuple(ELASTICITY_PARAMS if params is None else params)
    rows = {}
    for p in params:
        v = _param_value(mission, t, weights, p)
        vals = [v * math.exp(step), v * math.exp(-step)]
        if p == "S_max" and vals[1] <= 1.0:
            # a sensitivity peak must exceed 1: near the calibration's floor (1.05) the lower side
            # stays at min(S_max, floor) and the difference is one-sided (1.05 e^-0.05 < 1 was an
            # error that stopped the calibration)
            vals[1] = min(v, S_MAX_FLOOR)
        lk = []
        for x in vals:
            tp = tune_point(mission, t, weights.replace(**{p: x}), wind=wind, h1=h1, filters=filters,
                            starts=starts, seed=seed, tol=hinf_tol)
            tick()  # one tuning, for the progress bar of calibrate_schedule
            lk.append(np.log(np.abs(tp.K)))
        rows[p] = (lk[0] - lk[1]) / math.log(vals[0] / vals[1])
    return pd.DataFrame.from_dict(rows, orient="index", columns=list(GAINS))


def refine_gauss_newton(mission: Mission, t: float, K_baseline: Sequence[float], weights: DesignWeights,
                        params: Sequence[str], iters: int = 12, tol: float = 1e-2,
                        starts: int = 2, seed: int = 0, hinf_tol: float = 1e-4, max_step: float = 0.5,
                        wind: str | None = None, J: pd.DataFrame | None = None,
                        bounds: tuple[dict, dict] | None = None, h1="baseline", filters="baseline"
                        ) -> tuple[DesignWeights, np.ndarray, int]:
    """Newton steps on the log weights ``params`` with the Jacobian of the measured elasticities.

    ``J`` is updated by Broyden's rule after each step. Steps ``dx = -J^+ r`` on
    ``r = log|K(w)| - log|K_b|`` (at most ``max_step`` in log weight, halved until the max
    relative error decreases, clipped to ``bounds`` per parameter). Stops below ``tol/2`` or when
    a step cannot decrease the error.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    K_baseline : sequence of float
        The gains to recover (rad/rad, rad/(rad/s), rad/m, rad/(m/s)).
    weights : DesignWeights
        Starting weights.
    params : sequence of str
        The weights moved (usually four, :func:`select_parameters`).
    iters : int
        Largest number of steps.
    tol : float
        Target of the largest relative gain mismatch (a fraction; stops below ``tol/2``).
    starts : int
        Random starts of each tuning.
    seed : int
        Seed of each tuning.
    hinf_tol : float
        Certification tolerance of each tuning.
    max_step : float
        Largest step in log weight.
    wind : {None, "moderate", "severe"}
        Dryden filter at the wind input of the design plant.
    J : pandas.DataFrame, optional
        Elasticities, parameters x gains (:func:`weight_elasticities`); measured here if None.
    bounds : tuple of dict, optional
        ``(lower, upper)`` per parameter (units of the parameter).
    h1 : "baseline", None or tuple of float
        The fixed H1 of the design plant (as :func:`vegasim.design.tune_point`).
    filters : "baseline", None or dict
        The fixed bending filters H3 H4 (as :func:`vegasim.design.tune_point`).

    Returns
    -------
    weights : DesignWeights
        The best weights found.
    rel_error : numpy.ndarray
        Their relative gain mismatch per gain (a fraction).
    tunings : int
        Tunings run.
    """
    Kb = np.asarray(K_baseline, float).ravel()
    params = tuple(params)
    n = [0]

    def ev(w):
        n[0] += 1
        tp = tune_point(mission, t, w, wind=wind, starts=starts, seed=seed, tol=hinf_tol, h1=h1, filters=filters)
        tick()
        return np.log(np.abs(tp.K)) - np.log(np.abs(Kb)), (tp.K - Kb) / np.abs(Kb)

    def move(w, dx):
        new = {}
        for p, d in zip(params, dx):
            v = _param_value(mission, t, w, p) * math.exp(d)
            if bounds is not None:
                v = min(max(v, bounds[0][p]), bounds[1][p])
            new[p] = max(v, S_MAX_FLOOR) if p == "S_max" else v
        return w.replace(**new)

    if J is None:
        J = weight_elasticities(mission, t, weights, params=params, starts=starts, seed=seed,
                                hinf_tol=hinf_tol, wind=wind, h1=h1, filters=filters)
        n[0] += 2 * len(params)
    Jm = J.loc[list(params)].to_numpy(float).T  # gains x params
    w = weights
    r, e = ev(w)
    for _ in range(iters):
        if np.max(np.abs(e)) < tol / 2:
            break
        dx = -np.linalg.pinv(Jm, rcond=1e-3) @ r
        if np.max(np.abs(dx)) > max_step:
            dx *= max_step / np.max(np.abs(dx))
        for _half in range(3):
            w1 = move(w, dx)
            r1, e1 = ev(w1)
            if np.max(np.abs(e1)) < np.max(np.abs(e)):
                break
            dx = dx / 2
        else:
            break
        dx_eff = np.log([_param_value(mission, t, w1, p) / _param_value(mission, t, w, p) for p in params])
        if np.any(dx_eff):
            Jm = Jm + np.outer(r1 - r - Jm @ dx_eff, dx_eff) / float(dx_eff @ dx_eff)  # Broyden
        w, r, e = w1, r1, e1
    return w, e, n[0]

