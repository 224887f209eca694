"""Dual of stationarity.py (b): which element peaks' gradients combine to 0 at K_b (min |G^T lam|, lam >= 0, sum 1)?"""
import numpy as np
from scipy.optimize import nnls

src = open("scripts/calibration_evidence/stationarity.py").read().split("for t in [float(x)")[0]
ns = {}; exec(compile(src, "q3", "exec"), ns)
D, m, W, Kb_all, om = ns["D"], ns["m"], ns["W"], ns["Kb_all"], ns["om"]
_resolve_fixed = ns["_resolve_fixed"]
h = 1e-6
for t in (5.0, 90.0):
    Kb = Kb_all[t]; w = W[t]
    h1, filt = _resolve_fixed(m, t, "baseline", "baseline")
    P = D.design_plant(m, t, w, h1=h1, filters=filt)
    H0 = ns["resp"](P, Kb); Hs = []
    for j in range(4):
        K = Kb.copy(); K[j] *= np.exp(h); Hs.append(ns["resp"](P, K))
    A = np.abs(H0); As = [np.abs(H) for H in Hs]; smax = np.linalg.svd(H0, compute_uv=False)[:, 0].max()
    rows, names, lev = [], [], []
    for r_ in range(A.shape[1]):
        for c_ in range(A.shape[2]):
            a = A[:, r_, c_]
            for k in ns["locmax"](a):
                if a[k] < 1e-3 * smax: continue
                rows.append([(As[j][k, r_, c_] - a[k]) / h / a[k] for j in range(4)])
                names.append(f"{D.ERRORS[r_]}/{D.DISTURBANCES[c_]}@{om[k]:.3g}"); lev.append(a[k] / smax)
    G = np.array(rows); M = 100.0
    lam, res = nnls(np.vstack([G.T, M * np.ones(len(G))]), np.r_[np.zeros(4), M])
    idx = np.argsort(lam)[::-1]; idx = [i for i in idx if lam[i] > 1e-3]
    print(f"t = {t:g}: |sum lam g| = {np.linalg.norm(G.T @ lam):.2e} with {len(idx)} element peaks: " +
          "; ".join(f"{names[i]} lam {lam[i]:.2f} (level {lev[i]:.3f} of sigma_max, g {np.array2string(G[i], precision=2)})" for i in idx))
