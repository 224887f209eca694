"""Legacy calibration with a fifth calibrated parameter (issue 25, deliverable 5): at the points
where four constant weights stall above 1 %, calibrate five weights, the four best-conditioned
candidates plus the corner or the low-frequency level of one of the paper's first-order weights
(``w_u``: corner of W_u; ``w_psi``, ``h_psi_db``: corner and LF level of W_S), by Newton steps with
the minimum-norm step ``dx = -J^+ r`` (5 unknowns, 4 gains), from the stored weights.
``W_psic`` = 1 deg and ``W_w`` = 10 m/s stay fixed.

usage: python scripts/calibration_evidence/five_parameters.py T EXTRA...   (EXTRA = w_u | w_psi | h_psi_db)
appends one JSON line per (T, EXTRA) to results/_scratch/five_parameters.jsonl
"""
import itertools
import json
import pathlib
import sys
import time

import numpy as np

from vegasim import design as D
from vegasim.design._calibrate import _cal_bounds, _param_value

pathlib.Path("results/_scratch").mkdir(parents=True, exist_ok=True)
from _common import Kb_all, W, m  # the mission, the CLI's target gains, the bundled weights

t = float(sys.argv[1])
for extra in sys.argv[2:]:
    t0 = time.perf_counter()
    w0 = W[t]
    cand = D.CAL_CANDIDATES + (extra,)
    J = D.weight_elasticities(m, t, w0, params=cand)
    best, best_s = None, -1.0
    for combo in itertools.combinations(D.CAL_CANDIDATES, 4):
        rows = list(combo) + [extra]
        s = float(np.linalg.svd(J.loc[rows].to_numpy(float), compute_uv=False)[-1])
        if s > best_s:
            best, best_s = tuple(rows), s
    lo, hi = _cal_bounds(m, t, w0, best)
    w, e, n = D.refine_gauss_newton(m, t, Kb_all[t], w0, params=best, J=J.loc[list(best)], bounds=(lo, hi),
                                    iters=16)
    tp = D.tune_point(m, t, w, starts=5, seed=0)  # the final tuning, as calibrate_point's
    err = (tp.K - Kb_all[t]) / np.abs(Kb_all[t])
    rec = dict(t=t, extra=extra, params=list(best), sigma_min=best_s, newton_max_rel_error_pct=100 * float(np.max(np.abs(e))),
               final_max_rel_error_pct=100 * float(np.max(np.abs(err))), rel_error_pct=[round(100 * x, 3) for x in err],
               extra_value=_param_value(m, t, w, extra), extra_start=_param_value(m, t, w0, extra), tunings=n + 2 * len(cand) + 1,
               wall_s=round(time.perf_counter() - t0, 1), weights=w.to_dict())
    print(json.dumps(rec), flush=True)
    with open("results/_scratch/five_parameters.jsonl", "a") as f:
        f.write(json.dumps(rec) + "\n")
