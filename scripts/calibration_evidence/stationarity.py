"""Can the baseline gain vector K_b be a (first-order) H-infinity stationary point of the weighted design
problem at all?  At K_b (closed loop with given weights), take candidate 'peaks' and their gradients
g_i = d sigma_i / d log|K| (fixed frequency, envelope theorem).  Gordan: either there is a direction dK with
g_i . dK < 0 for every i (a common descent direction: K_b is NOT stationary for any positive rescaling of
those peaks, i.e. for any relative levels the weights could give them), or 0 lies in conv{g_i}.
Peak sets:  (a) local maxima of sigma_max(omega) of the weighted loop;
            (b) local maxima of every SISO element |T_rc(omega)| of the weighted loop: constant diagonal weights can
                bring any single element to dominate, so this is the permissive set for the paper's structure.
"""
import sys

import numpy as np
from _common import Kb_all, W, m  # the mission, the CLI's target gains, the bundled weights
from scipy.optimize import linprog

from synthesis.hinfstruct import lft_lower
from vegasim import design as D
from vegasim.design._plant import _resolve_fixed

om = np.concatenate([[0.0], np.logspace(-3, 3, 3000)])

def resp(P, K):
    T = lft_lower(P, np.atleast_2d(K), 4, 1)
    A, B, C, Dm = (np.asarray(x, float) for x in (T.A, T.B, T.C, T.D))
    lam, V = np.linalg.eig(A)
    Bm, Cm = np.linalg.solve(V, B), C @ V
    return Dm[None] + np.einsum("ik,wk,kj->wij", Cm, 1.0 / (1j * om[:, None] - lam[None]), Bm)  # (nw, no, ni)

def locmax(s):
    idx = [k for k in range(1, len(s) - 1) if s[k] >= s[k - 1] and s[k] > s[k + 1]]
    if s[0] > s[1]: idx = [0] + idx
    if s[-1] > s[-2]: idx.append(len(s) - 1)
    return idx

def gordan(G):
    """min s s.t. G dx <= s, |dx| <= 1: s < 0 <=> a common descent direction exists."""
    n = G.shape[1]
    c = np.r_[np.zeros(n), 1.0]
    A = np.c_[G, -np.ones(len(G))]
    r = linprog(c, A_ub=A, b_ub=np.zeros(len(G)), bounds=[(-1, 1)] * n + [(None, None)])
    return r.fun, r.x[:n]

def analyse(t, w, label, h=1e-6):
    Kb = Kb_all[t]
    h1, filt = _resolve_fixed(m, t, "baseline", "baseline")
    P = D.design_plant(m, t, w, h1=h1, filters=filt)
    H0 = resp(P, Kb)
    Hs = []
    for j in range(4):
        K = Kb.copy(); K[j] *= np.exp(h); Hs.append(resp(P, K))
    s0 = np.linalg.svd(H0, compute_uv=False)[:, 0]
    ss = [np.linalg.svd(H, compute_uv=False)[:, 0] for H in Hs]
    ia = locmax(s0)
    Ga = np.array([[(ss[j][k] - s0[k]) / h for j in range(4)] for k in ia]) / s0[ia][:, None]  # d log sigma / d log K
    print(f"t = {t:g} s [{label}]: sigma_max at K_b = {s0.max():.4f}; local peaks: " +
          ", ".join(f"w={om[k]:.3g} s={s0[k]:.3f}" for k in ia))
    for k, g in zip(ia, Ga):
        print(f"    peak w={om[k]:.3g}: d log sigma / d log K = {np.array2string(g, precision=3)}")
    sa, dxa = gordan(Ga)
    print(f"  (a) sigma_max peaks: Gordan s* = {sa:+.4f} -> " + ("common descent direction dlogK = " + np.array2string(dxa, precision=3) if sa < -1e-9 else "0 in conv: stationary for some peak levels"))
    # (b) per element
    A = np.abs(H0); As = [np.abs(H) for H in Hs]
    rows = []; names = []
    for r_ in range(A.shape[1]):
        for c_ in range(A.shape[2]):
            a = A[:, r_, c_]
            if a.max() < 1e-3 * s0.max():
                continue
            for k in locmax(a):
                if a[k] < 1e-3 * s0.max(): continue
                rows.append([(As[j][k, r_, c_] - a[k]) / h / a[k] for j in range(4)])
                names.append(f"{D.ERRORS[r_]}/{D.DISTURBANCES[c_]}@{om[k]:.3g}")
    Gb = np.array(rows)
    sb, dxb = gordan(Gb)
    print(f"  (b) {len(rows)} element peaks: Gordan s* = {sb:+.4f} -> " + ("common descent direction dlogK = " + np.array2string(dxb, precision=3) if sb < -1e-9 else "0 in conv"))
    if sb < -1e-9:
        marg = Gb @ dxb
        order = np.argsort(marg)[::-1][:6]
        print("      least-decreased element peaks along it: " + ", ".join(f"{names[i]} ({marg[i]:+.3f})" for i in order))
    return sa, sb

for t in [float(x) for x in sys.argv[1:]] or [5.0, 90.0]:
    analyse(t, W[t], "stored calibrated weights")
    Kb = Kb_all[t]
    wg = D.DesignWeights.from_guidelines(*Kb, **D.mission_bounds(m)).replace(h_u=abs(Kb[0]) * D.h1_hf_gain(D.baseline_h1(m, t)))
    analyse(t, wg, "Table 3 guideline weights")
