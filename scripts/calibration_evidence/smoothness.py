"""Is K(w) smooth at the stored optimum? tune at w*exp(s) for small s, 2 and 5 starts; per-start gammas."""
import sys

import numpy as np
from _common import Kb_all, W, m  # the mission, the CLI's target gains, the bundled weights

from vegasim import design as D
from vegasim.design._calibrate import _param_value

t = float(sys.argv[1]); Kb = Kb_all[t]; w = W[t]
for starts in (2, 5, 20):
    tp = D.tune_point(m, t, w, starts=starts, seed=0)
    g = sorted([round(float(s.gamma), 5) for s in tp.result.starts]) if hasattr(tp.result.starts[0], "gamma") else None
    print(f"starts {starts}: err % {np.array2string(100*(tp.K-Kb)/abs(Kb), precision=3)} gamma {tp.gamma:.6f} start gammas {g}")
for p in sys.argv[2:]:
    for s in (-0.05, -0.01, -0.002, 0.0, 0.002, 0.01, 0.05):
        v = _param_value(m, t, w, p) * np.exp(s)
        out = []
        for starts in (2, 5):
            tp = D.tune_point(m, t, w.replace(**{p: v}), starts=starts, seed=0)
            out.append(f"[{starts}] {np.array2string(100*(tp.K-Kb)/abs(Kb), precision=2)} g {tp.gamma:.5f}")
        print(f"{p} x e^{s:+.3f}: " + "  ".join(out))
