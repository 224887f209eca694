"""A handful of COMPleib problems (Leibfritz 2004, transcribed in ``benchmarks/compleib/data``) as a
regular test of :func:`synthesis.hinfstruct`: 5 starts, seed 0, as ``benchmarks/bench_compleib.py``.

Oracles (external, each with its source): published static-output-feedback values (HIFOO 3.501 and
MATLAB hinfstruct, ``benchmarks/compleib/published.json``) and the best of the HIFOO-style peer
(``benchmarks/compleib/peer.py``, the same 5 starts) in the logged benchmark run. The whole library
is the benchmark, not a test.
"""
import pathlib
import re
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks" / "compleib"))

import problems  # noqa: E402

from synthesis import hinfstruct, lft_lower  # noqa: E402
from synthesis.norms import hinf_norm  # noqa: E402

#: best known values: published (AC15: MATLAB hinfstruct 15.2, HIFOO 15.2919) or the peer's best
#: of 5 starts (AC4 0.935467, AC7 0.0650922, AC17 6.61246, NN2 2.22158; the issue measured 2.2216
#: for NN2 with the grid moved off the pole)
BEST_KNOWN = {"AC4": 0.935467, "AC7": 0.0650922, "AC15": 15.2, "AC17": 6.61246, "NN2": 2.22158}


@pytest.mark.parametrize("name", sorted(BEST_KNOWN))
def test_compleib_problem_within_one_percent_of_the_best_known(name):
    pr = problems.load(name)
    res = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0)
    assert res.success
    # the goal: within 1 % of the best value known
    assert res.gamma <= 1.01 * BEST_KNOWN[name]
    # gamma is the exact norm of the returned gain's loop, and the gridded value a lower bound
    cl = lft_lower(pr.P, res.K, pr.nmeas, pr.ncon)
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    assert res.gamma == pytest.approx(hinf_norm(cl).gamma, rel=1e-9)
    assert res.gamma_grid <= res.gamma * (1 + 1e-6)


#: problems whose best start used to stop on a poorer local minimum because its SQP iterates came
#: to (ROC2: crawled along) the stability boundary, or had steps limited by the linearised
#: stability constraint (HF2D15), with the plain margin 1e-6: 77.5745 and 177197.05 from the same
#: 5 starts (logged run of 2026-12-15). Where the re-runs then end is not a property of the method
#: but of the path, which rounding moves: ROC2's best is 13.27 where this was written, 70.77 under
#: OpenBLAS Haswell, 42.44 Sandybridge, 74.52 Nehalem, 5.62 Prescott (certified, and below the
#: value of ``benchmarks/compleib/verified.json``); HF2D15's 175266-175760 over those kernels,
#: with or without the re-run. So the test asserts what the re-run promises, not a value.
BOUNDARY = ("HF2D15", "ROC2")


def _verified():
    import json

    return json.loads((ROOT / "benchmarks" / "compleib" / "verified.json").read_text())


@pytest.mark.parametrize("name", sorted(_verified()["values"]))
def test_verified_best_known_values_hold_their_independent_certificate(name):
    import verify

    store = _verified()
    g, K = store["values"][name], np.array(store["gains"][name])
    c = verify.certificate(name, K, g)
    # an independent check of the stored value (closed loop from the raw data, bounded-real
    # Hamiltonian bracket +-1e-3, dense sweep: a sweep can only miss a peak, so it is a lower
    # bound, within 1e-3 of the value at 40001 points on these well-damped peaks)
    assert verify.certified(c), c
    assert g * (1 - 1e-3) <= c["sweep_peak_1e-8_1e8_40001"] <= g * (1 + 1e-9)
    # and the stored value is hinf_norm's of the stored gain (the table is self-consistent)
    assert hinf_norm(lft_lower(problems.load(name).P, K, problems.load(name).nmeas,
                               problems.load(name).ncon)).gamma == pytest.approx(g, rel=1e-6)


#: the note a re-run adds to its start's status (``_boundary_rerun``): its result against the first pass's
RERUN_NOTE = re.compile(r"re-run with SQP margin \S+ \(gamma (\S+?)(, not certified)?, against (\S+?)(, not certified)?\): "
                        r"(kept|not kept)")


@pytest.mark.parametrize("name", BOUNDARY)
def test_boundary_rerun_keeps_the_better_certified_result(name):
    """What :func:`hinfstruct` promises of the boundary re-run (its docstring and
    ``_boundary_rerun``), against the same 5 starts without it (``boundary_margin=0``): the
    starts and their stabilised points are the same (the re-run draws no random numbers); a
    start not re-run, or whose re-run is not kept, ends on the first pass's gains, bit for bit (the
    same computation in one process); a re-run is kept exactly when it is certified and the first pass
    is not, or both are and it is lower by more than ``tol`` (its status note gives both gammas to
    6 digits: compared with 1e-5 of slack); so, with a certified first pass, the result is never
    worse than without the re-run (within ``tol``: the final check by ``hinf_norm`` may raise the
    best start's gamma by up to ``tol`` without taking its certificate). The result is certified
    and its gamma is the exact norm of the returned gain's loop (two evaluations of one norm, to
    1e-9 as in ``test_compleib_problem_within_one_percent_of_the_best_known``)."""
    tol = 1e-3  # hinfstruct's default
    pr = problems.load(name)
    res = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0)
    old = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0, boundary_margin=0.0)
    assert res.success
    cl = lft_lower(pr.P, res.K, pr.nmeas, pr.ncon)
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    assert res.gamma == pytest.approx(hinf_norm(cl).gamma, rel=1e-9)
    if old.success:
        assert res.gamma <= old.gamma * (1 + tol)
    assert not any("re-run" in s.status for s in old.starts)
    for new, first in zip(res.starts, old.starts):
        assert new.index == first.index
        assert np.array_equal(new.K0, first.K0) and np.array_equal(new.K_stab, first.K_stab)
        note = RERUN_NOTE.search(new.status)
        kept = bool(note) and note[5] == "kept"
        if note:  # (the final hinf_norm check may have raised the best start's gamma by up to tol)
            g2, cert2, g1, cert1 = float(note[1]), not note[2], float(note[3]), not note[4]
            assert g1 == pytest.approx(first.gamma, rel=tol + 1e-5), new.status
            assert kept == (cert2 and (not cert1 or g2 < g1 * (1 - tol))) or abs(g2 / g1 - (1 - tol)) < 1e-5, new.status
        if kept:
            assert new.gamma == pytest.approx(g2, rel=tol + 1e-5), new.status
        else:
            assert np.array_equal(new.K, first.K), new.status
    if name == "ROC2":
        # every start's SQP comes to abscissae -1e-4..-1.1e-3, 3x-30x inside the boundary margin
        # 0.003 (the same under the four kernels tried), and no two agree on the best: all re-run
        assert all(RERUN_NOTE.search(s.status) for s in res.starts)
        # the re-runs are a second pass over the starts: the same result in two processes
        r2 = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0, workers=2)
        assert r2.gamma == res.gamma and np.array_equal(r2.K, res.K)
        assert [s.status for s in r2.starts] == [s.status for s in res.starts]


def test_boundary_reruns_are_skipped_when_two_starts_agree():
    # EB5: every start reaches 2.05638 with the plain margin (lightly damped structural modes at
    # abscissa -4e-5, inside the boundary margin 0.04, which feedback cannot move): a confirmed
    # optimum, no re-run (they would all end at 6.1-39 and not be kept)
    pr = problems.load("EB5")
    res = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0)
    assert res.success and not any("re-run" in s.status for s in res.starts)
    g = sorted(s.gamma for s in res.starts)
    assert g[1] <= g[0] * (1 + 1e-3)


def test_cost_model_splits_the_time_without_changing_the_result():
    """``benchmarks/compleib/cost_model.py`` (the evidence for the speed goal's reach): its timers
    leave hinfstruct's result bit-identical and are removed afterwards; the parts it times lie
    outside the evaluations, so that they add up to no more than the time without them."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import cost_model

    from synthesis.hinfstruct import _evaluation

    evaluate = _evaluation.Evaluator.evaluate
    pr = problems.load("AC4")
    row = cost_model.run("AC4", 5, 0)
    assert _evaluation.Evaluator.evaluate is evaluate  # wrappers removed
    assert row["gamma"] == hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0).gamma  # bit-identical
    # every SQP iteration evaluates its trial point at least once; the peer evaluates its norm
    assert row["n_eval"] >= row["iterations"] > 0 and row["n_hinf"] >= row["peer_iterations"] > 0
    assert 0 < row["t_eval"] < row["t"] and 0 < row["t_hinf"] < row["t_peer"]
    parts = sum(row[f"t_{k}"] for k in ("qp", "bfgs", "stabilise", "certify", "hinf_norm"))
    assert 0 < parts <= row["t"] - row["t_eval"]
    # the logged peer's best (BEST_KNOWN, 6 digits: 1e-7 from today's value); the peer's own value
    # moves with the BLAS kernel by 2e-8 (measured under four OpenBLAS kernels): 1e-5
    assert row["gamma_peer"] == pytest.approx(0.935467, rel=1e-5)
