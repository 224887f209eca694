"""Certificates of best-known COMPleib values found by :func:`synthesis.hinfstruct` itself.

When hinfstruct beats every published value and the HIFOO-style peer on a problem, its value
becomes the best known of ``bench_compleib.py``; this script stores the gain with an independent
certificate in ``verified.json`` (read by ``bench_compleib.py`` as a reference), so that the table
says where the value comes from and anyone can re-check it without running the optimiser::

    python benchmarks/compleib/verify.py ROC2 ROC10 HE3 HF2D15 [--write]

Certificate of ``gamma = ||Fl(P, K)||_inf`` (independent of hinfstruct's evaluator and of
:func:`synthesis.norms.hinf_norm`): the closed loop ``Fl(P, K)`` is built here from the COMPleib
matrices, its spectral abscissa is negative, and the Hamiltonian matrix of the bounded real lemma
has an eigenvalue on the imaginary axis at ``(1 - 1e-3) gamma`` (``gamma`` is reached) and none at
``(1 + 1e-3) gamma`` (not exceeded); a dense frequency sweep gives its peak as a third value.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

#: relative bracket of the Hamiltonian test
BRACKET = 1e-3


def closed_loop(name: str, K: np.ndarray):
    """``(A, B, C, D)`` of ``Fl(P, K)``, ``u = K y`` (COMPleib's ``D22 = 0``), from the transcribed
    matrices of ``data/<name>.json`` (not through ``problems.load`` or python-control)."""
    d = json.loads((HERE / "data" / f"{name}.json").read_text())
    shape = {"A": ("nx", "nx"), "B1": ("nx", "nw"), "B": ("nx", "nu"), "C1": ("nz", "nx"), "C": ("ny", "nx"),
             "D11": ("nz", "nw"), "D12": ("nz", "nu"), "D21": ("ny", "nw")}
    A, B1, B2, C1, C2, D11, D12, D21 = (np.array(d[k], float).reshape(d[r], d[c]) for k, (r, c) in shape.items())
    K = np.asarray(K, float).reshape(d["nu"], d["ny"])
    return A + B2 @ K @ C2, B1 + B2 @ K @ D21, C1 + D12 @ K @ C2, D11 + D12 @ K @ D21


def imaginary_axis_eigenvalue(A, B, C, D, gamma: float, rtol: float = 1e-8) -> bool:
    """Whether the Hamiltonian of ``||C (sI - A)^-1 B + D||_inf < gamma`` has an eigenvalue on the
    imaginary axis (``|Re| <= rtol |lambda|``): True iff ``gamma`` is at most the norm (``A``
    stable, ``gamma > sigma_max(D)``)."""
    nw, nz = B.shape[1], C.shape[0]
    R = gamma**2 * np.eye(nw) - D.T @ D
    Ri = np.linalg.inv(R)
    S = np.eye(nz) + D @ Ri @ D.T
    Ah = A + B @ Ri @ D.T @ C
    H = np.block([[Ah, B @ Ri @ B.T], [-C.T @ S @ C, -Ah.T]])
    lam = np.linalg.eigvals(H)
    return bool(np.any(np.abs(lam.real) <= rtol * np.maximum(1.0, np.abs(lam))))


def certificate(name: str, K: np.ndarray, gamma: float) -> dict:
    """The independent checks of ``gamma`` for gain ``K`` on problem ``name`` (see the module
    docstring)."""
    A, B, C, D = closed_loop(name, K)
    alpha = float(np.max(np.linalg.eigvals(A).real))
    w = np.logspace(-8, 8, 40001)
    n = A.shape[0]
    peak = max(float(np.linalg.svd(C @ np.linalg.solve(1j * wi * np.eye(n) - A, B) + D, compute_uv=False)[0])
               for wi in w)
    return {"abscissa": alpha,
            "hamiltonian_reached_at_(1-1e-3)gamma": imaginary_axis_eigenvalue(A, B, C, D, (1 - BRACKET) * gamma),
            "hamiltonian_clear_at_(1+1e-3)gamma": not imaginary_axis_eigenvalue(A, B, C, D, (1 + BRACKET) * gamma),
            "sweep_peak_1e-8_1e8_40001": peak}


def certified(c: dict, gamma: float | None = None) -> bool:
    """Whether the checks of :func:`certificate` hold: a stable loop, the norm not exceeded at
    ``(1 + 1e-3) gamma`` and reached at ``(1 - 1e-3) gamma``. With ``gamma`` given, "reached" may
    also come from the sweep's peak (a lower bound of the norm: ``sigma_max`` at one frequency) at
    or above ``(1 - 1e-3) gamma``: at a flat peak the Hamiltonian's eigenvalues just below the norm
    sit on the imaginary axis only to within more than its ``1e-8`` relative test (COMPleib CM1,
    NN1, ROC6: the sweep peak equal to gamma to 1e-9)."""
    if not (c.get("abscissa", np.inf) < 0 and c.get("hamiltonian_clear_at_(1+1e-3)gamma", False)):
        return False
    reached = bool(c.get("hamiltonian_reached_at_(1-1e-3)gamma", False))
    if gamma is not None and not reached:
        reached = c.get("sweep_peak_1e-8_1e8_40001", -np.inf) >= (1 - BRACKET) * gamma
    return bool(reached)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problems", nargs="+")
    ap.add_argument("--write", action="store_true", help=f"add the certified ones to {HERE / 'verified.json'}")
    a = ap.parse_args(argv)
    import threadpoolctl

    threadpoolctl.threadpool_limits(1)
    import problems

    from synthesis import hinfstruct

    path = HERE / "verified.json"
    store = json.loads(path.read_text()) if path.exists() else {
        "what": "best-known values found by synthesis.hinfstruct (5 starts, seed 0) below every published and "
                "peer value, each with its gain and an independent certificate (benchmarks/compleib/verify.py)",
        "values": {}, "gains": {}, "certificates": {}}
    for name in a.problems:
        pr = problems.load(name)
        r = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0)
        K = np.asarray(r.K, float)
        c = certificate(name, K, float(r.gamma))
        ok = certified(c)
        print(f"{name}: gamma {r.gamma:.8g} (success {r.success}), abscissa {c['abscissa']:.3g}, sweep peak "
              f"{c['sweep_peak_1e-8_1e8_40001']:.8g}, Hamiltonian bracket +-{BRACKET:g}: {'certified' if ok else 'NOT certified'}")
        if ok and a.write:
            store["values"][name] = float(r.gamma)
            store["gains"][name] = K.tolist()
            store["certificates"][name] = c
    if a.write:
        path.write_text(json.dumps(store, indent=1) + "\n")
        print(f"written {path}")


if __name__ == "__main__":
    main()
