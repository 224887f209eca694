"""A handful of COMPleib problems (Leibfritz 2004, transcribed in ``benchmarks/compleib/data``) as a
regular test of :func:`synthesis.hinfstruct`: 5 starts, seed 0, as ``benchmarks/bench_compleib.py``.

Oracles (external, each with its source): published static-output-feedback values (HIFOO 3.501 and
MATLAB hinfstruct, ``benchmarks/compleib/published.json``) and the best of the HIFOO-style peer
(``benchmarks/compleib/peer.py``, the same 5 starts) in the logged benchmark run. The whole library
is the benchmark, not a test.
"""
import pathlib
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
