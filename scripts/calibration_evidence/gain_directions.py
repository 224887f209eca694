"""Which gain directions can the weights move at the stored legacy optimum? (issue 25, deliverable 5)

At each T: the elasticities ``d log|K| / d log w`` of every scalar weight of the design (the six
calibration candidates, the first-order weights' corners and levels ``w_u, w_psi, h_psi_db``, and
the paper-fixed ``W_psic, W_w, h_u``), their singular values in gain space, and the share of the
remaining mismatch ``r = log|K(w)| - log|K_b|`` along the gain directions that no weight moves at
first order (singular values below 5 % of the largest): what a Newton step on any choice of
weights, four or five, cannot reduce.

usage: python scripts/calibration_evidence/gain_directions.py T...   (prints; one JSON line per T
appended to results/_scratch/gain_directions.jsonl)
"""
import json
import pathlib
import sys

import numpy as np

from vegasim import design as D

pathlib.Path("results/_scratch").mkdir(parents=True, exist_ok=True)
from _common import Kb_all, W, m  # the mission, the CLI's target gains, the bundled weights

PARAMS = D.CAL_CANDIDATES + ("w_u", "w_psi", "h_psi_db", "W_psic", "W_w", "h_u")
for t in map(float, sys.argv[1:]):
    w = W[t]
    J = D.weight_elasticities(m, t, w, params=PARAMS)
    tp = D.tune_point(m, t, w, starts=5, seed=0)
    r = np.log(np.abs(tp.K)) - np.log(np.abs(Kb_all[t]))
    U, s, Vt = np.linalg.svd(J.to_numpy(float).T)  # gains x params: U spans gain space
    weak = s < 0.05 * s[0]
    r_weak = float(np.linalg.norm(U[:, weak].T @ r)) if weak.any() else 0.0
    rec = dict(t=t, singular_values=[float(x) for x in s], gain_directions=[[round(float(x), 3) for x in U[:, k]] for k in range(4)],
               mismatch_log=[float(x) for x in r], mismatch_norm=float(np.linalg.norm(r)), mismatch_along_weak=r_weak,
               elasticities={p: [round(float(x), 4) for x in J.loc[p]] for p in PARAMS})
    print(f"t = {t:g} s: singular values {np.array2string(s, precision=3)}; mismatch |r| = {np.linalg.norm(r):.4f} "
          f"(log gains {np.array2string(r, precision=4)}), along the weak directions {r_weak:.4f}")
    for k in range(4):
        print(f"   direction {k} (sigma {s[k]:.3g}) in (log Kp, log Kd, log Kz, log Kzd): {np.array2string(U[:, k], precision=3)}")
    with open("results/_scratch/gain_directions.jsonl", "a") as f:
        f.write(json.dumps(rec) + "\n")
