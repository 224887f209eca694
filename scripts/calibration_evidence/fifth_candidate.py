"""calibrate_point at t with CAL_CANDIDATES + (one paper-fixed scalar weight), target = the CLI's baseline gains.
usage: python scripts/calibration_evidence/fifth_candidate.py START T EXTRA...   START = stored (the bundled weights.json point, the CLI's stall) | guidelines
EXTRA = none | W_psic | W_w | w_psi | h_psi_db | w_u"""
import json
import pathlib
import sys
import time

from vegasim import design as D
from vegasim.design._calibrate import _param_value

pathlib.Path("results/_scratch").mkdir(parents=True, exist_ok=True)
from _common import Kb_all, W, m  # the mission, the CLI's target gains, the bundled weights

start, t = sys.argv[1], float(sys.argv[2])
paper = D.DesignWeights.for_mission(m)
for extra in sys.argv[3:]:
    cand = D.CAL_CANDIDATES + (() if extra == "none" else (extra,))
    w0 = W[t] if start == "stored" else None
    t0 = time.perf_counter()
    c = D.calibrate_point(m, t, Kb_all[t], weights0=w0, candidates=cand)   # CLI defaults: starts=5, seed=0, filters baseline
    dt = time.perf_counter() - t0
    val = _param_value(m, t, c.weights, extra) if extra != "none" else float("nan")
    ref = _param_value(m, t, paper, extra) if extra != "none" else float("nan")
    rec = dict(t=t, start=start, extra=extra, max_rel_error_pct=100 * c.max_rel_error,
               rel_error_pct=[round(100 * x, 3) for x in c.rel_error], extra_value=val, paper_value=ref,
               params=list(c.params), tunings=c.n_tunings, wall_s=round(dt, 1), gamma=c.gamma,
               weights=c.weights.to_dict(), history=[{k: v for k, v in h.items()} for h in c.history])
    print(json.dumps(rec), flush=True)
    with open("results/_scratch/fifth_candidate.jsonl", "a") as f:
        f.write(json.dumps(rec) + "\n")
