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
    # without the final polish (a later pass that moves the starts on: its own test below)
    res = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0, polish=False)
    old = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0, boundary_margin=0.0, polish=False)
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
        r2 = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0, workers=2, polish=False)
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


def test_optimum_at_zero_is_driven_below_1e6_of_the_plant_scale():
    """UWV: the infimum of the norm is 0 (the strong reference, ``benchmarks/compleib/reference.py``,
    and this method both drive it to ~1e-9 of the plant's scale, certified). A start stops once its
    norm is below ``ZERO_STOP = 1e-8`` of :func:`plant_scale` (it used to stop at 1e-7 of its
    barely stable start's norm, 3.7e-4 here); the issue's goal is 1e-6 of the plant's scale."""
    from synthesis.hinfstruct import plant_scale

    pr = problems.load("UWV")
    res = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0)
    s = plant_scale([pr.P], pr.nmeas, pr.ncon)
    assert s > 0
    assert res.success
    assert res.gamma <= 1e-6 * s
    cl = lft_lower(pr.P, res.K, pr.nmeas, pr.ncon)
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    # the exact norm of the returned loop: a tiny norm is checked absolutely as well (1e-9 of s)
    assert res.gamma == pytest.approx(hinf_norm(cl).gamma, rel=1e-6, abs=1e-9 * s)
    # no boundary re-run once a start has reached the stop of an optimum at 0
    assert any(st.status.startswith("target reached") for st in res.starts)
    assert not any("re-run" in st.status for st in res.starts)


def test_hard_to_stabilise_problem_is_stabilised_from_every_start():
    """NN10: ``B1 = 0`` and ``D11 = D12 = D21 = 0``, so every stabilising gain gives the zero closed
    loop (gamma = 0 exactly: an identity); the only difficulty is stabilisation (the spectral
    abscissa has local minima at 0.2-0.6 that trapped the descent methods from every start). The
    pole placement of the stabilising phase stabilises all five starts."""
    pr = problems.load("NN10")
    res = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0)
    assert res.success
    assert all(np.isfinite(st.gamma) for st in res.starts), [st.status for st in res.starts]
    assert res.gamma == 0.0
    cl = lft_lower(pr.P, res.K, pr.nmeas, pr.ncon)
    assert np.max(np.linalg.eigvals(cl.A).real) < 0


#: the note the polish adds to its start's status (``_solve``) when the polished norm is lower by tol
POLISH_NOTE = re.compile(r"polish: [^;(]*? after \d+ iteration\(s\) \((\S+) -> (\S+), then [^:]*: (\S+?)"
                         r"(, not certified)?, (kept|not kept)\)")


def test_polish_keeps_a_start_only_when_certified_and_lower():
    """REA1, whose SQP starts end where the exact norm still decreases (0.902, 1.197, ...). What the
    polish promises, against the same starts without it (no boundary re-runs in either, so that the
    first passes are the same computation): a start whose polish is not kept ends on the gains
    without polish, bit for bit; a polish is kept exactly when the re-solved start is certified and
    lower than the start before it by more than ``tol`` (its note gives both to 6 digits: 1e-5 of
    slack); so no start is worse with the polish."""
    tol = 1e-3
    pr = problems.load("REA1")
    res = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0, boundary_margin=0.0)
    old = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0, boundary_margin=0.0, polish=False)
    assert res.success and old.success
    assert not any("polish" in st.status for st in old.starts)
    assert all("polish" in st.status for st in res.starts if st.certified)
    n_kept = 0
    for new, first in zip(res.starts, old.starts):
        note = POLISH_NOTE.search(new.status)
        kept = bool(note) and note[5] == "kept"
        if note:
            g0, g2, cert2 = float(note[1]), float(note[3]), not note[4]
            assert g0 == pytest.approx(first.gamma, rel=1e-5), new.status
            assert kept == (cert2 and g2 < g0 * (1 - tol)) or abs(g2 / g0 - (1 - tol)) < 1e-5, new.status
        if kept:
            n_kept += 1
            assert new.gamma == pytest.approx(g2, rel=tol + 1e-5) and new.certified, new.status
        else:
            assert np.array_equal(new.K, first.K), new.status
        assert new.gamma <= first.gamma * (1 + tol)
    assert res.gamma <= old.gamma * (1 + tol)
    # the polish is a third pass over the starts: the same result in two processes
    r2 = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0, boundary_margin=0.0, workers=2)
    assert r2.gamma == res.gamma and np.array_equal(r2.K, res.K)
    assert [s.status for s in r2.starts] == [s.status for s in res.starts]


def test_ipopt_epigraph_reaches_the_sqp_optimum_with_the_same_result():
    """``solver="ipopt"`` (the epigraph NLP, IPOPT): the same result object, certified alike, and on
    AC4 (every start of both methods and the peer's best, 0.935467, agree) the same optimum within
    the certification tolerance."""
    from synthesis import HinfstructResult

    pr = problems.load("AC4")
    a = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=2, seed=0)
    b = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=2, seed=0, solver="ipopt")
    assert isinstance(b, HinfstructResult) and b.success
    assert b.gamma == pytest.approx(a.gamma, rel=1e-3)
    assert b.gamma_grid <= b.gamma * (1 + 1e-6)
    assert all(st.status.startswith("ipopt") for st in b.starts if st.iterations)
    assert [np.array_equal(x.K0, y.K0) for x, y in zip(a.starts, b.starts)] == [True, True]
    with pytest.raises(ValueError, match="solver"):
        hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=1, solver="bfgs")


def test_peer_ends_cleanly_where_the_rightmost_eigenvalue_is_defective():
    """COMPleib FS at the zero gain: the open loop's rightmost eigenvalue is defective (``w' v = 0``),
    its abscissa gradient not finite. The peer's stabilisation phase used to carry the NaN into
    its next trial point and raise inside ``scipy.linalg.eig`` (the strong reference stopped on
    it); a non-finite point is now refused like an unstable one and the start ends with a status."""
    import peer

    from synthesis.hinfstruct import auto_gain_scale

    pr = problems.load("FS")
    sc = auto_gain_scale(pr.P, pr.nmeas, pr.ncon)
    loop = peer._Loop(pr.P, pr.nmeas, pr.ncon)
    a, G = loop.abscissa(np.zeros(sc.shape))
    assert a == np.inf and G is None  # refused, not NaN
    r = peer.hifoo_bfgs(pr.P, pr.nmeas, pr.ncon, np.zeros(sc.shape), sc, cpumax=10.0)
    assert r.status == "stabilisation failed" and r.gamma == np.inf


def test_reference_combine_keeps_the_problems_of_an_earlier_combined_file(tmp_path):
    """``reference.py --combine FILE`` into an existing file: problems whose per-problem file is gone
    keep their entries (values, gains, certificates, start statistics); the new ones are added;
    a file made with other settings is refused."""
    import json

    import reference

    def row(name, value, certified=True):
        return {"problem": name, "nx": 2, "starts": 100, "seed": 2027, "polish": 5,
                "scale_exp": list(reference.SCALE_EXP), "cpumax_per_start": 60.0, "gammas": [value, 2 * value],
                "status": ["converged"] * 2, "time_limited": 0, "gain": [[value]], "value": value,
                "certificate": {"value": value, "certified": certified}, "within_1pct": 1, "time": 1.5}

    out, dest = tmp_path / "rows", tmp_path / "reference.json"
    out.mkdir()
    for n, v in (("A", 1.0), ("B", 2.0)):
        (out / f"{n}.json").write_text(json.dumps(row(n, v, certified=(n == "A"))))
    reference.combine(out, dest, ["A", "B", "C"])
    first = json.loads(dest.read_text())
    assert first["values"] == {"A": 1.0} and first["uncertified"] == {"B": 2.0} and first["unfinished"] == ["C"]
    for n in ("A", "B"):
        (out / f"{n}.json").unlink()
    (out / "C.json").write_text(json.dumps(row("C", 3.0)))
    reference.combine(out, dest, ["A", "B", "C"])
    both = json.loads(dest.read_text())
    assert both["values"] == {"A": 1.0, "C": 3.0} and both["uncertified"] == {"B": 2.0}
    assert both["unfinished"] == [] and both["what"] == first["what"]
    for key in ("gains", "certificates", "starts_within_1pct", "start_values", "time"):
        assert both[key]["A"] == first[key]["A"] and set(both[key]) == {"A", "B", "C"}
    other = row("D", 4.0)
    other["starts"] = 20
    (out / "D.json").write_text(json.dumps(other))
    with pytest.raises(SystemExit, match="other settings"):
        reference.combine(out, dest, ["A", "B", "C", "D"])
    assert json.loads(dest.read_text()) == both  # refused before writing


def test_multiseed_reference_keeps_the_lowest_certified_seed_with_its_certificate(tmp_path):
    """``multiseed.py``: the lowest certified result over the seeds, re-checked independently
    (``verify.certificate`` on the raw matrices), combined into the file ``bench_compleib`` reads."""
    import json

    import multiseed
    import verify

    row = multiseed._job(("AC4", str(tmp_path), [1, 2]))
    pr = problems.load("AC4")
    gammas = {s: hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=s).gamma for s in (1, 2)}
    assert {int(s): v["gamma"] for s, v in row["per_seed"].items()} == gammas  # the library's own results
    assert row["value"] == min(gammas.values()) and row["best_seed"] == min(gammas, key=gammas.get)
    assert row["certified"] and verify.certified(row["certificate"])
    # the certificate's sweep, a lower bound from 40001 points, within the Hamiltonian bracket of it
    assert row["certificate"]["sweep_peak_1e-8_1e8_40001"] <= row["value"] * (1 + verify.BRACKET)
    multiseed.combine(tmp_path, tmp_path / "multiseed.json", ["AC4", "AC5"])
    store = json.loads((tmp_path / "multiseed.json").read_text())
    assert store["values"] == {"AC4": row["value"]} and store["unfinished"] == ["AC5"]


def test_start_spread_variants_scale_only_the_unbounded_starts_by_the_recorded_draws(monkeypatch):
    """``start_spread.py`` wraps ``random_x``: the ``entry`` variant multiplies each start entry by
    ``10**(-2 + 2.5 u)``, ``u`` the uniform draw ``random_x`` makes anyway, so that the starts differ
    from hinfstruct's by exactly that factor (the normal draws, the stream and the other starts
    unchanged); the test restores the class afterwards."""
    import start_spread

    from synthesis.tunable import CompiledController

    monkeypatch.setattr(CompiledController, "random_x", CompiledController.random_x)
    monkeypatch.setattr(CompiledController, "_spread", None, raising=False)
    pr = problems.load("AC4")
    base = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=3, seed=0)
    start_spread._patch("entry")
    spread = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=3, seed=0)
    rng = np.random.default_rng(0)
    for b, s in zip(base.starts, spread.starts):
        rng.standard_normal(b.K0.size)
        u = rng.uniform(size=b.K0.size)
        np.testing.assert_allclose(s.K0.ravel(), b.K0.ravel() * 10 ** (-2 + 2.5 * u), rtol=1e-12)


def test_phases_script_records_every_pass_without_changing_the_result(tmp_path, monkeypatch):
    """``phases.py`` wraps hinfstruct's three passes: every start's SQP pass is recorded, the
    passes' times add up to no more than the whole, and the result is the library's own."""
    import importlib
    import json

    import phases

    api = importlib.import_module("synthesis.hinfstruct._api")
    for f in ("_run_start", "_boundary_rerun", "_polish_start"):
        monkeypatch.setattr(api, f, getattr(api, f))  # restored after the test
    pr = problems.load("AC15")
    gamma = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0).gamma
    out = tmp_path / "phases.jsonl"
    phases.run(out, ["AC15"])
    row = json.loads(out.read_text())
    assert row["gamma"] == gamma
    assert sorted(p["i"] for p in row["phases"] if p["phase"] == "sqp") == [0, 1, 2, 3, 4]
    assert {p["phase"] for p in row["phases"]} <= {"sqp", "rerun", "polish"}
    assert 0 < sum(p["t"] for p in row["phases"]) <= row["time"]
    # the polish never worsens the start it was given (its result is kept only when lower); a
    # re-run may (a certified result is preferred to a lower uncertified one)
    assert all(p["gout"] <= p["gin"] for p in row["phases"] if p["phase"] == "polish")
