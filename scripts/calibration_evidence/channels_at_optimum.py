"""Channel analysis and full elasticity table at the stored legacy optimum (t = 5, 90; 50 for reference)."""
import json
import pathlib
import sys
import time

import numpy as np

from vegasim import design as D
from vegasim.design._calibrate import _param_value
from vegasim.design._plant import _resolve_fixed

pathlib.Path("results/_scratch").mkdir(parents=True, exist_ok=True)

from _common import Kb_all, W, m  # the mission, the CLI's target gains, the bundled weights

meta = json.load(open("missions/vv05-like/legacy_weights.json"))["meta"]
times = [float(x) for x in sys.argv[1:]] or [5.0, 90.0]
om = np.logspace(-3, 3, 4000)

def closed(P, K):
    from synthesis.hinfstruct import lft_lower
    return lft_lower(P, np.atleast_2d(K), 4, 1)

def peaks(T, om, rel=0.98):
    H = T(1j * om)  # (no, ni, nw)
    s = np.array([np.linalg.svd(H[:, :, k], compute_uv=False)[0] for k in range(len(om))])
    g = s.max()
    idx = [k for k in range(1, len(om) - 1) if s[k] >= s[k - 1] and s[k] >= s[k + 1] and s[k] > rel * g]
    if s[0] > rel * g: idx = [0] + idx
    return s, g, idx, H

def report(P, K, label):
    T = closed(P, K)
    s, g, idx, H = peaks(T, om)
    print(f"  [{label}] K = {np.array2string(K, precision=6)}  gamma(grid 4000) = {g:.5f}")
    for k in idx:
        U, S, Vh = np.linalg.svd(H[:, :, k])
        u, v = np.abs(U[:, 0]) ** 2, np.abs(Vh[0]) ** 2
        eo = ", ".join(f"{n}:{x:.2f}" for n, x in zip(D.ERRORS, u) if x > 0.01)
        di = ", ".join(f"{n}:{x:.2f}" for n, x in zip(D.DISTURBANCES, v) if x > 0.01)
        print(f"    peak w = {om[k]:.4g} rad/s sigma1 = {S[0]:.5f} (sigma2 {S[1]:.4f})  out-dir |u|^2 {{{eo}}}  in-dir |v|^2 {{{di}}}")
    # row/column H-inf norms on the grid
    rows = {n: np.abs(H[i]).max() if False else max(np.linalg.norm(H[i, :, k]) for k in range(0, len(om), 4)) for i, n in enumerate(D.ERRORS)}
    cols = {n: max(np.linalg.norm(H[:, j, k]) for k in range(0, len(om), 4)) for j, n in enumerate(D.DISTURBANCES)}
    print("    row norms: " + ", ".join(f"{n} {x:.3f}" for n, x in rows.items()))
    print("    col norms: " + ", ".join(f"{n} {x:.3f}" for n, x in cols.items()))
    return T

for t in times:
    t0 = time.perf_counter()
    Kb = Kb_all[t]
    assert np.allclose(Kb, meta["K_baseline"][f"{t:g}"], rtol=1e-12), "bundled target differs from today's baseline"
    w = W[t]
    h1, filt = _resolve_fixed(m, t, "baseline", "baseline")
    print(f"t = {t:g} s  stored weights: " + ", ".join(f"{p}={_param_value(m, t, w, p):.4g}" for p in D.ELASTICITY_PARAMS + ("h_psi_db",)))
    tp = D.tune_point(m, t, w, starts=5, seed=0)
    e = (tp.K - Kb) / np.abs(Kb)
    print(f"  tuned (5 starts): rel err % {np.array2string(100*e, precision=3)}  gamma {tp.gamma:.5f}  omega_peak {tp.result.omega_peak:.4g}  ({time.perf_counter()-t0:.1f} s)")
    P = D.design_plant(m, t, w, h1=h1, filters=filt)
    report(P, tp.K, "K* tuned")
    report(P, Kb, "K_b baseline")
    t1 = time.perf_counter()
    params = D.ELASTICITY_PARAMS + ("h_psi_db", "beta_max_deg")
    J = D.weight_elasticities(m, t, w, params=params, step=0.05, starts=2, seed=0)
    print(f"  elasticities d log|K| / d log w ({time.perf_counter()-t1:.0f} s):")
    print(J.to_string(float_format=lambda x: f"{x:+.4f}"))
    J.to_csv(f"results/_scratch/J_{t:g}.csv")
    r = np.log(np.abs(tp.K)) - np.log(np.abs(Kb))
    np.save(f"results/_scratch/r_{t:g}.npy", r)
    for sub_name, sub in (("CAL_CANDIDATES", list(D.CAL_CANDIDATES)), ("all", list(params))):
        Jm = J.loc[sub].to_numpy().T
        sv = np.linalg.svd(Jm, compute_uv=False)
        dx = -np.linalg.pinv(Jm, rcond=1e-3) @ r
        print(f"  {sub_name}: singular values {np.array2string(sv, precision=4)}; linear LSQ residual max|log err| {np.abs(r + Jm@dx).max()*100:.2f} % (from {np.abs(r).max()*100:.2f} %), |dx|max {np.abs(dx).max():.2f}")
    for extra in ("W_psic", "W_w", "w_psi", "h_psi_db", "w_u", "h_u", "qalpha_max", "beta_max_deg"):
        sub = list(D.CAL_CANDIDATES) + [extra]
        Jm = J.loc[sub].to_numpy().T
        sv = np.linalg.svd(Jm, compute_uv=False)
        dx = -np.linalg.pinv(Jm, rcond=1e-3) @ r
        print(f"  + {extra:12s}: s_min {sv[-1]:.4f}; linear residual {np.abs(r + Jm@dx).max()*100:.2f} %; step on it {dx[-1]:+.2f} (x{np.exp(dx[-1]):.3g}), |dx|max {np.abs(dx).max():.2f}")
    print(f"  t = {t:g} done in {time.perf_counter()-t0:.0f} s", flush=True)
