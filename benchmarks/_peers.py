"""The Python peer of the tuning benchmarks: scipy Nelder-Mead on the exact H-infinity norm.

Shared by ``bench_hinfstruct.py`` and ``bench_tune.py`` so that both time the same peer.
"""
from __future__ import annotations

import time
import warnings

import control
import numpy as np
from scipy.optimize import minimize

from synthesis import lft_lower


def nelder_mead_exact_norm(P, K0s, K_scale, nmeas: int, ncon: int):
    """Nelder-Mead from each start in ``K0s`` on ``control.linfnorm(Fl(P, K))`` (``+inf`` when the
    closed loop is unstable), in the variables ``K / K_scale``. Returns ``[(K, gamma, nfev), ...]``."""
    scale = np.asarray(K_scale, float)
    shape = scale.shape

    def f(x):
        K = x.reshape(shape) * scale
        cl = lft_lower(P, K, nmeas, ncon)
        if np.max(np.linalg.eigvals(cl.A).real) >= 0:
            return np.inf
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return float(control.linfnorm(cl)[0])

    out = []
    for K0 in K0s:
        with np.errstate(invalid="ignore"):  # inf - inf in the simplex test from unstable starts
            res = minimize(f, (np.reshape(K0, shape) / scale).ravel(), method="Nelder-Mead",
                           options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 4000, "maxfev": 8000})
        out.append((res.x.reshape(shape) * scale, float(res.fun), int(res.nfev)))
    return out


def interleaved_rounds(rounds: int, run, peer):
    """Time ``res = run()`` (a :class:`synthesis.HinfstructResult`) and ``peer(K0s)`` from its
    random and its stabilised starts, in ``rounds`` interleaved rounds (this machine's speed
    drifts by up to 1.6x within minutes; the minimum over the rounds is what is reported).

    Returns ``(res, peers, times)``: the last result, ``{label: last peer output}`` and
    ``{label: [seconds per round]}`` for ``'hinfstruct'``, ``'random starts'`` and
    ``'stabilised starts'``."""
    times = {"hinfstruct": [], "random starts": [], "stabilised starts": []}
    peers = {}
    for _ in range(rounds):
        t0 = time.perf_counter()
        res = run()
        times["hinfstruct"].append(time.perf_counter() - t0)
        for label, K0s in (("random starts", [r.K0 for r in res.starts]),
                           ("stabilised starts", [r.K_stab for r in res.starts])):
            t0 = time.perf_counter()
            peers[label] = peer(K0s)
            times[label].append(time.perf_counter() - t0)
    return res, peers, times
