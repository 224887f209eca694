#!/usr/bin/env python
"""Proof tool for behaviour-preserving refactors: snapshot the numbers, compare two snapshots.

What it proves
--------------
Before and after a change that must not alter behaviour (the reorganisation of ``vegasim`` and
``synthesis`` into subpackages), ``snapshot`` computes a fixed set of results with *the code
importable at the time* (whatever ``PYTHONPATH`` resolves ``vegasim``/``synthesis`` to) and
writes them as plain files; ``compare`` then shows, quantity by quantity, that two snapshots are
identical -- with ``--rtol 0`` (the default) *bitwise* identical floats (NaN equal to NaN),
identical integers, booleans, strings and statuses. The quantities cover the whole chain from
the mission files to the designs:

1. ``margins``: :func:`vegasim.loops.margins_table` of the baseline schedule at the 9 design points
   of the bundled mission ``vv05-like`` (every column: margins, crossover and peak frequencies,
   mode classification, stability and Table 2 checks).
2. ``linearise``: :func:`vegasim.linearise` (``modes=2``) at t = 20, 50, 80 s, its A, B, C, D and
   state/input/output labels, nominal and with two flag perturbations (:data:`DELTAS`); the
   :func:`vegasim.operating_point` at 50 s (every field) for the same three cases.
3. ``campaign``: a dispersed campaign (``--runs``, default 200, seed 0, wind
   ``kourou-strong-10.5km+moderate``) flown by :func:`vegasim.run_batch` into a fresh temporary
   folder; its ``runs.parquet`` with the case index, status, end time, flags, seed, wind and
   every metric. Columns naming code/file digests, paths, timings or versions are dropped (they
   legitimately change when files move); the manifest lists what was kept and dropped.
4. ``tune``: the legacy structured H-infinity tuning at t = 50 s exactly as ``vega tune --design
   legacy --weights <stored weights>`` runs one point (:func:`vegasim.design.tune_point` with the
   baseline's fixed H1 and bending filters, 5 starts, seed 0): gains, exact and gridded gamma,
   peak frequency, final grid, tuned controller, parameters and every start's record (minus its
   wall time). The stored weights are looked up in the mission folder first (where the
   reorganisation moves them, registered in ``derived.json``), then in
   ``results/tune/legacy/weights.json``; the manifest records which file was used, and the
   weights at 50 s are themselves a compared quantity.
5. ``mu``: what ``vega mu --controller baseline --t 60`` computes
   (:func:`vegasim.robust.robust_stability`, 100 frequencies, 1 % regularisation): frequency
   grid, upper and lower bounds, certificates, lower-bound methods, residuals, D-G scalings,
   the per-frequency worst-case perturbations and the worst case of the peak (flag values,
   boundary scale).

Files: ``*.parquet`` (tables, exact dtypes; a ``.csv`` text copy beside each for people),
``*.npz`` (numeric and text arrays only, written and read without pickles) and ``*.json``;
``manifest.json`` holds the git revision of the imported code, package versions, BLAS threading,
the flight kernel backend and the wall time of each part. It is informational: ``compare`` does
not compare it (only reports both revisions).

Usage
-----
::

    # before the change (code of the current checkout)
    PYTHONPATH=/path/to/checkout python scripts/check_equivalence.py snapshot /tmp/snap/before
    # after it
    PYTHONPATH=/path/to/checkout python scripts/check_equivalence.py snapshot /tmp/snap/after
    python scripts/check_equivalence.py compare /tmp/snap/before /tmp/snap/after            # bitwise
    python scripts/check_equivalence.py compare /tmp/snap/before /tmp/snap/after --rtol 1e-12

``snapshot DIR [--runs 200] [--workers 2] [--parts margins,linearise,campaign,tune,mu] [--force]``
(``--workers``: processes of the campaign and of the mu sweep; neither result depends on it).
A snapshot takes several minutes on 2 cores (the manifest has the timings). ``compare``
prints one line per quantity (name, shape, max abs difference, max relative difference, EQUAL /
DIFFERS), a missing file, column or array or a shape/dtype mismatch is a DIFFERS line (never a
traceback), and a final verdict; exit status 0 when everything is equal within the tolerance,
1 otherwise (2 for a usage error).

Only public import paths are used (``vegasim.load_mission``, ``vegasim.linearise``,
``vegasim.loops``, ``vegasim.design``, ``vegasim.robust``, ...), which the reorganisation keeps;
the few helpers that have no public home are imported in ``try`` blocks that also try their
obvious new location (marked ``# internal``).
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import pathlib
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

MISSION = "vv05-like"
PARTS = ("margins", "linearise", "campaign", "tune", "mu")
LIN_TIMES = (20.0, 50.0, 80.0)
OP_TIME = 50.0
#: flag perturbations of the linearisation (Table 1 flags; the first from the brief, the second
#: touches the thrust, the CP and the bending mode shapes)
DELTAS = {
    "nominal": None,
    "delta1": {"rho": 1.0, "disp_CN": -0.5, "omega_q": 0.7},
    "delta2": {"dTc": -1.0, "unc_xcp": 1.0, "psi_ins": -0.3, "dpsi_pvp": 0.4},
}
CAMPAIGN_SEED = 0
CAMPAIGN_WIND = "kourou-strong-10.5km+moderate"
TUNE_T = 50.0
TUNE_STARTS = 5  # vega tune defaults
TUNE_SEED = 0
MU_T = 60.0
MU_N_OMEGA = 100  # vega mu defaults
MU_REGULARISATION = 0.01
#: campaign columns that legitimately change when files move (digests of code/files, paths,
#: timings, versions): dropped from the snapshot
DROP_COLUMN = re.compile(r"digest|path|time|elapsed|duration|version|host|date", re.IGNORECASE)
#: where the stored legacy weights may live in the mission folder (after the reorganisation)
MISSION_WEIGHTS_NAMES = ("legacy_weights.json", "weights_legacy.json", "legacy/weights.json")
LEGACY_WEIGHTS_REL = pathlib.Path("results/tune/legacy/weights.json")


# ============================================================================================
# writing
# ============================================================================================


def _save_table(df, out: pathlib.Path, name: str) -> list[str]:
    """``name.parquet`` (compared) and ``name.csv`` (a text copy for people)."""
    df = df.reset_index(drop=True)
    df.to_parquet(out / f"{name}.parquet", engine="pyarrow", index=False)
    df.to_csv(out / f"{name}.csv", index=False)
    return [f"{name}.parquet", f"{name}.csv"]


def _save_arrays(arrays: dict, out: pathlib.Path, name: str) -> list[str]:
    """``name.npz`` of numeric / text arrays only (no object arrays, hence no pickles)."""
    clean = {}
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype.kind == "O":
            a = np.asarray([("" if x is None else str(x)) for x in a.ravel()], dtype=str).reshape(a.shape)
        if a.dtype.kind not in "biufcUS":
            raise TypeError(f"{name}.npz: {k} has dtype {a.dtype}, not storable without pickles")
        clean[k] = a
    np.savez_compressed(out / f"{name}.npz", **clean)
    return [f"{name}.npz"]


def _jsonable(x):
    """Plain JSON value (floats kept exact: json writes repr; NaN/inf as NaN/Infinity)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x)
    if isinstance(x, (complex, np.complexfloating)):
        return {"re": float(x.real), "im": float(x.imag)}
    if x is None or isinstance(x, str):
        return x
    if dataclasses.is_dataclass(x):
        return _jsonable(dataclasses.asdict(x))
    return str(x)


def _save_json(obj, out: pathlib.Path, name: str) -> list[str]:
    (out / f"{name}.json").write_text(json.dumps(_jsonable(obj), indent=1, sort_keys=True) + "\n")
    return [f"{name}.json"]


def _ss_arrays(prefix: str, sys_) -> dict:
    d = {f"{prefix}.{k}": np.asarray(getattr(sys_, k), dtype=float) for k in ("A", "B", "C", "D")}
    for lab in ("state_labels", "input_labels", "output_labels"):
        if hasattr(sys_, lab):
            d[f"{prefix}.{lab}"] = np.asarray(list(getattr(sys_, lab)), dtype=str)
    return d


def _dataclass_arrays(prefix: str, obj) -> dict:
    """Every numeric (or bool/str) field of a dataclass instance as an array."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        a = np.asarray(v)
        if a.dtype.kind in "biufcU":
            out[f"{prefix}.{f.name}"] = a
    return out


# ============================================================================================
# the parts of a snapshot
# ============================================================================================


def part_margins(m, out: pathlib.Path, args) -> dict:
    import vegasim.baseline
    import vegasim.loops

    df = vegasim.loops.margins_table(m, vegasim.baseline.baseline_schedule(m))
    files = _save_table(df, out, "margins")
    return {"files": files, "rows": len(df), "columns": list(map(str, df.columns))}


def part_linearise(m, out: pathlib.Path, args) -> dict:
    import vegasim

    arrays = {}
    for t in LIN_TIMES:
        for name, delta in DELTAS.items():
            G = vegasim.linearise(m, t, delta, modes=2)
            arrays.update(_ss_arrays(f"t{t:g}.{name}", G))
    files = _save_arrays(arrays, out, "linearise")
    ops = {}
    for name, delta in DELTAS.items():
        op = vegasim.operating_point(m, OP_TIME, delta)
        ops.update(_dataclass_arrays(f"t{OP_TIME:g}.{name}", op))
    files += _save_arrays(ops, out, "operating_point")
    files += _save_json({"times": LIN_TIMES, "op_time": OP_TIME, "modes": 2, "deltas": DELTAS},
                        out, "linearise_inputs")
    return {"files": files, "deltas": DELTAS}


def part_campaign(m, out: pathlib.Path, args) -> dict:
    import pandas as pd

    import vegasim
    import vegasim.campaign

    cases = vegasim.campaign.dispersed_cases(args.runs, seed=CAMPAIGN_SEED, wind=CAMPAIGN_WIND)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="equiv_campaign_"))
    try:
        vegasim.run_batch(m, cases, workers=args.workers, out=tmp, progress=False)
        df = pd.read_parquet(tmp / "runs.parquet")
        backends = sorted(_backends(tmp / "runs.jsonl"))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    dropped = [c for c in df.columns if DROP_COLUMN.search(str(c))]
    df = df.drop(columns=dropped)
    if "index" in df.columns:
        df = df.sort_values("index", kind="stable")
    files = _save_table(df, out, "campaign")
    status = df["status"].value_counts().to_dict() if "status" in df.columns else {}
    return {"files": files, "runs": args.runs, "seed": CAMPAIGN_SEED, "wind": CAMPAIGN_WIND,
            "workers": args.workers, "kept_columns": list(map(str, df.columns)), "dropped_columns": dropped,
            "status_counts": {str(k): int(v) for k, v in status.items()}, "flight_backends": backends}


def _backends(jsonl: pathlib.Path) -> set:
    """The flight kernel backends of the records (``inputs.options.backend``): informational."""
    used = set()
    try:
        for line in jsonl.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            b = ((rec.get("inputs") or {}).get("options") or {}).get("backend")
            if b is not None:
                used.add(str(b))
    except OSError:
        pass
    return used


def find_weights(m) -> tuple[pathlib.Path, str]:
    """The stored legacy weights: the mission folder first (after the reorganisation:
    ``legacy_weights.json`` or a ``*weights*.json`` registered in ``derived.json``), then
    ``results/tune/legacy/weights.json`` beside the missions, then under the current folder."""
    folder = pathlib.Path(m.path)
    folder = folder if folder.is_dir() else folder.parent
    cands = [folder / n for n in MISSION_WEIGHTS_NAMES]
    try:
        reg = json.loads((folder / "derived.json").read_text())
        cands += [folder / k for k in reg if "weight" in k.lower() and k.lower().endswith(".json")]
    except (OSError, json.JSONDecodeError, AttributeError):
        pass
    for c in cands:
        if c.is_file():
            return c, "mission folder"
    # the repository of the code under test first (missions/<name> -> its root), then the current
    # folder (as vega tune does): a snapshot must not take another checkout's file by its cwd
    for base in (folder.parent.parent, pathlib.Path.cwd()):
        c = base / LEGACY_WEIGHTS_REL
        if c.is_file():
            return c, "results/tune/legacy (fallback)"
    raise FileNotFoundError("no stored legacy weights: looked for " + ", ".join(map(str, cands))
                            + f" and {LEGACY_WEIGHTS_REL}")


def part_tune(m, out: pathlib.Path, args) -> dict:
    import hashlib

    from vegasim import design

    wfile, where = find_weights(m)
    weights = design.load_weights(wfile)
    if TUNE_T not in weights:
        raise ValueError(f"{wfile}: no weights at t = {TUNE_T:g} s")
    # as vega tune: stored weights are refused when made for another design plant
    check = None
    try:  # internal: vegasim.tune_cli today; the reorganisation may move it under vegasim.cli
        from vegasim.tune_cli import check_weights_design_plant
    except ImportError:
        try:
            from vegasim.design import check_weights_design_plant
        except ImportError:
            check_weights_design_plant = None
    if check_weights_design_plant is not None:
        check_weights_design_plant(wfile, True, m, [TUNE_T])
        check = "passed"
    w = weights[TUNE_T]
    # vega tune --design legacy with --weights (no calibration), bending filters on: tune_cli._job
    # calls tune_point(m, t, w, wind=None, starts, seed, filters="baseline") (h1 default "baseline")
    tp = design.tune_point(m, TUNE_T, w, wind=None, starts=TUNE_STARTS, seed=TUNE_SEED, filters="baseline")
    res = tp.result
    arrays = {"t": np.float64(tp.t), "K": np.asarray(tp.K, float), "gamma": np.float64(tp.gamma),
              "gamma_grid": np.float64(tp.gamma_grid),
              "result.K": np.asarray(res.K, float), "result.gamma": np.float64(res.gamma),
              "result.gamma_grid": np.float64(res.gamma_grid), "result.omega_peak": np.float64(res.omega_peak),
              "result.success": np.bool_(res.success), "result.norm_certified": np.bool_(res.norm_certified),
              "result.omega": np.asarray(res.omega, float), "result.message": np.asarray(str(res.message))}
    if res.controller is not None:
        arrays.update(_ss_arrays("result.controller", res.controller))
    for k, v in (res.params or {}).items():
        arrays[f"result.params.{k}"] = np.asarray(v, dtype=float)
    for j, g in enumerate(res.goals or []):
        arrays.update(_dataclass_arrays(f"result.goals.{j}", g))
    for s in res.starts:
        for f in dataclasses.fields(s):
            if f.name == "time":  # wall time: not behaviour
                continue
            v = getattr(s, f.name)
            if v is None:
                continue
            arrays[f"start{s.index}.{f.name}"] = np.asarray(v)
    files = _save_arrays(arrays, out, "tune")
    h1 = design.baseline_h1(m, TUNE_T)
    files += _save_json({"weights": w.to_dict(), "h1": h1, "filters": design.baseline_filters(m, TUNE_T),
                         "t": TUNE_T, "starts": TUNE_STARTS, "seed": TUNE_SEED, "gains": tp.gains()},
                        out, "tune_inputs")
    return {"files": files, "weights_file": str(wfile), "weights_from": where,
            "weights_sha256": hashlib.sha256(wfile.read_bytes()).hexdigest(), "design_plant_check": check,
            "gamma": float(tp.gamma), "K": [float(k) for k in tp.K]}


def part_mu(m, out: pathlib.Path, args) -> dict:
    import vegasim
    import vegasim.robust

    # vega mu --controller baseline: margins_cli.load_schedule -> simulation.resolve_controller,
    # which for "baseline" is vegasim.baseline_schedule(m)
    sched = vegasim.baseline_schedule(m)
    pt = sched.at(vegasim.operating_point(m, MU_T).v_ng)
    r = vegasim.robust.robust_stability(m, MU_T, pt, omega=MU_N_OMEGA, regularisation=MU_REGULARISATION,
                                        controller="baseline", workers=args.workers)
    arrays = {"omega": r.omega, "upper": r.upper, "lower": r.lower,
              "certificate": np.asarray([str(c) for c in r.certificate], dtype=str)}
    mu = r.mu
    if mu is not None:
        for k in ("lower_method", "residual", "D_out", "D_in", "G"):
            if hasattr(mu, k):
                v = np.asarray(getattr(mu, k))
                arrays[k] = v.astype(str) if v.dtype.kind == "O" else v
        deltas = list(getattr(mu, "deltas", ()) or ())
        shapes = {np.shape(d) for d in deltas if d is not None}
        arrays["has_delta"] = np.array([d is not None for d in deltas], dtype=bool)
        if len(shapes) == 1:
            shp = shapes.pop()
            stack = np.full((len(deltas),) + shp, np.nan + 1j * np.nan, dtype=complex)
            for i, d in enumerate(deltas):
                if d is not None:
                    stack[i] = d
            arrays["deltas"] = stack
        if getattr(mu, "delta", None) is not None:
            arrays["peak_delta"] = np.asarray(mu.delta)
    files = _save_arrays(arrays, out, "mu")
    summary = {"t": r.t, "controller": r.controller, "nominally_stable": r.nominally_stable,
               "robustly_stable": r.robustly_stable, "peak_omega": r.peak_omega, "peak_lower": r.peak_lower,
               "peak_upper": r.peak_upper, "worst_case": r.worst_case, "case": r.case(),
               "point": dataclasses.asdict(pt), "n_omega": MU_N_OMEGA, "regularisation": MU_REGULARISATION}
    files += _save_json(summary, out, "mu_summary")
    return {"files": files, "n_frequencies": int(r.omega.size), "peak_upper": float(np.max(r.upper)),
            "peak_lower": float(r.peak_lower), "workers": args.workers}


PART_FUNCS = {"margins": part_margins, "linearise": part_linearise, "campaign": part_campaign,
              "tune": part_tune, "mu": part_mu}


# ============================================================================================
# manifest
# ============================================================================================


def _git(cwd: pathlib.Path, *cmd) -> str | None:
    try:
        r = subprocess.run(["git", *cmd], check=False, cwd=cwd, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def _environment() -> dict:
    import importlib.metadata as md

    import synthesis
    import vegasim

    src = pathlib.Path(vegasim.__file__).resolve().parent
    versions = {}
    for p in ("numpy", "scipy", "pandas", "pyarrow", "casadi", "control", "slycot", "threadpoolctl", "tqdm"):
        try:
            versions[p] = md.version(p)
        except md.PackageNotFoundError:
            versions[p] = None
    versions["vegasim.__version__"] = getattr(vegasim, "__version__", None)
    env = {"python": sys.version, "platform": platform.platform(), "machine": platform.machine(),
           "cpu_count": os.cpu_count(), "packages": versions,
           "vegasim_file": str(pathlib.Path(vegasim.__file__).resolve()),
           "synthesis_file": str(pathlib.Path(synthesis.__file__).resolve()),
           "git": {"revision": _git(src, "rev-parse", "HEAD"), "describe": _git(src, "describe", "--always", "--dirty"),
                   "branch": _git(src, "rev-parse", "--abbrev-ref", "HEAD"),
                   "status": (_git(src, "status", "--porcelain") or "").splitlines()},
           "env": {k: os.environ.get(k) for k in ("PYTHONPATH", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                                  "MKL_NUM_THREADS", "VEGASIM_CACHE", "VEGASIM_CFLAGS", "CC")}}
    try:
        from threadpoolctl import threadpool_info

        env["threadpools"] = [{k: v for k, v in d.items() if k in ("internal_api", "version", "num_threads",
                                                                      "threading_layer", "architecture")}
                              for d in threadpool_info()]
    except Exception:  # informational only
        pass
    return env


def cmd_snapshot(args) -> int:
    out = pathlib.Path(args.dir)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    bad = [p for p in parts if p not in PARTS]
    if bad:
        print(f"snapshot: unknown part(s) {bad}; known: {', '.join(PARTS)}", file=sys.stderr)
        return 2
    if (out / "manifest.json").exists() and not args.force:
        print(f"snapshot: {out} already holds a snapshot (manifest.json); use --force to overwrite",
              file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    (out / "manifest.json").unlink(missing_ok=True)  # written last: its absence marks an incomplete snapshot
    if args.force:  # no stale file of an earlier snapshot (e.g. of other parts) may stay behind
        for f in out.iterdir():
            if f.is_file() and f.suffix in (".parquet", ".csv", ".npz", ".json"):
                f.unlink()

    import vegasim

    t_all = time.perf_counter()
    t0 = time.perf_counter()
    m = vegasim.load_mission(MISSION)
    import hashlib

    manifest = {"tool": "scripts/check_equivalence.py",
                "tool_sha256": hashlib.sha256(pathlib.Path(__file__).read_bytes()).hexdigest(),
                "argv": sys.argv, "mission": MISSION, "mission_path": str(m.path),
                "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
                "parts": parts, "runs": args.runs, "workers": args.workers, "environment": _environment(),
                "timings_s": {"load_mission": round(time.perf_counter() - t0, 3)}, "details": {}}
    for p in parts:
        t0 = time.perf_counter()
        print(f"[snapshot] {p} ...", flush=True)
        manifest["details"][p] = PART_FUNCS[p](m, out, args)
        dt = time.perf_counter() - t0
        manifest["timings_s"][p] = round(dt, 3)
        print(f"[snapshot] {p}: {dt:.1f} s", flush=True)
    manifest["timings_s"]["total"] = round(time.perf_counter() - t_all, 3)
    manifest["finished"] = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    (out / "manifest.json").write_text(json.dumps(_jsonable(manifest), indent=1) + "\n")
    print(f"[snapshot] wrote {out} in {manifest['timings_s']['total']:.1f} s "
          f"(revision {manifest['environment']['git']['describe']})")
    return 0


# ============================================================================================
# compare
# ============================================================================================


@dataclasses.dataclass
class Line:
    name: str
    shape: str
    max_abs: float | None
    max_rel: float | None
    equal: bool
    note: str = ""


def _is_missing(x) -> bool:
    if x is None:
        return True
    try:
        import pandas as pd

        if x is pd.NA or x is pd.NaT:
            return True
    except ImportError:  # pragma: no cover
        pass
    return isinstance(x, (float, np.floating)) and math.isnan(x)


def _same_object(x, y) -> bool:
    if _is_missing(x) and _is_missing(y):
        return True
    if _is_missing(x) or _is_missing(y):
        return False
    if type(x) is not type(y) and not (isinstance(x, str) and isinstance(y, str)):
        return False
    return bool(x == y)


def _float_diff(a: np.ndarray, b: np.ndarray, rtol: float, atol: float):
    """(max_abs, max_rel, equal) for two float arrays of one shape; NaN equals NaN."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    na, nb = np.isnan(a), np.isnan(b)
    with np.errstate(invalid="ignore", over="ignore"):
        same_inf = np.isinf(a) & np.isinf(b) & (np.sign(a) == np.sign(b))
        d = np.abs(a - b)
        d = np.where(na & nb, 0.0, d)
        d = np.where(na ^ nb, np.inf, d)
        d = np.where(same_inf, 0.0, d)
        scale = np.maximum(np.abs(np.where(na, 0.0, a)), np.abs(np.where(nb, 0.0, b)))
        rel = np.where(d == 0, 0.0, d / np.where(scale > 0, scale, np.inf))
        rel = np.where((d > 0) & ~(scale > 0), np.inf, rel)
        rel = np.where(np.isinf(d), np.inf, rel)
    if rtol == 0 and atol == 0:  # bitwise (NaN equal to NaN)
        eq = (a.view(np.uint64) == b.view(np.uint64)) | (na & nb)
    else:
        with np.errstate(invalid="ignore"):
            eq = (d <= atol + rtol * scale) | (na & nb) | same_inf
    mx = float(np.max(d)) if d.size else 0.0
    mr = float(np.max(rel)) if rel.size else 0.0
    return mx, mr, bool(np.all(eq))


def compare_arrays(name: str, a, b, rtol: float, atol: float) -> Line:
    """One line for a quantity present in both snapshots (``None``: missing on that side)."""
    if a is None or b is None:
        return Line(name, "-", None, None, False, f"missing in {'A' if a is None else 'B'}")
    a, b = np.asarray(a), np.asarray(b)
    shape = "x".join(map(str, a.shape)) or "()"
    if a.shape != b.shape:
        return Line(name, f"{shape}|{'x'.join(map(str, b.shape)) or '()'}", None, None, False, "shape differs")
    notes = []
    ka, kb = a.dtype.kind, b.dtype.kind
    numeric = "biufc"
    if ka in numeric and kb in numeric:
        same_dtype = a.dtype == b.dtype
        if not same_dtype:
            notes.append(f"dtype {a.dtype} vs {b.dtype}")
        if ka == "c" or kb == "c":
            ac, bc = a.astype(complex), b.astype(complex)
            r1 = _float_diff(ac.real, bc.real, rtol, atol)
            r2 = _float_diff(ac.imag, bc.imag, rtol, atol)
            mx, mr, eq = max(r1[0], r2[0]), max(r1[1], r2[1]), r1[2] and r2[2]
        elif ka == "f" or kb == "f":
            mx, mr, eq = _float_diff(a, b, rtol, atol)
        else:  # integers and booleans: exact
            ai, bi = a.astype(np.int64), b.astype(np.int64)
            d = np.abs(ai - bi).astype(float)
            scale = np.maximum(np.abs(ai), np.abs(bi)).astype(float)
            with np.errstate(invalid="ignore", divide="ignore"):
                rel = np.where(d == 0, 0.0, d / scale)
            mx = float(d.max()) if d.size else 0.0
            mr = float(rel.max()) if rel.size else 0.0
            eq = bool(np.array_equal(ai, bi))
        if ka in "fc" and kb in "fc":
            nan_a, nan_b = np.isnan(a), np.isnan(b)
            if np.any(nan_a != nan_b):
                notes.append(f"NaN at {int(np.sum(nan_a != nan_b))} element(s) on one side only")
        return Line(name, shape, mx, mr, bool(eq and same_dtype), "; ".join(notes))
    # text / objects / mixed: exact, element by element
    fa, fb = a.ravel().tolist(), b.ravel().tolist()
    if (ka in numeric) != (kb in numeric):
        notes.append(f"dtype {a.dtype} vs {b.dtype}")
    bad = sum(not _same_object(x, y) for x, y in zip(fa, fb))
    if bad:
        notes.append(f"{bad} of {len(fa)} differ")
    return Line(name, shape, None, None, bad == 0 and not notes, "; ".join(notes))


def _column_values(s):
    """A pandas column as a numpy array: float/int/bool kept, nullable and text as objects."""
    dt = s.dtype
    if isinstance(dt, np.dtype) and dt.kind in "biufc":
        return s.to_numpy()
    return np.array([None if _is_missing(v) else v for v in s.to_numpy(dtype=object)], dtype=object)


def compare_tables(fname: str, pa: pathlib.Path, pb: pathlib.Path, rtol, atol) -> list[Line]:
    import pandas as pd

    try:
        da, db = pd.read_parquet(pa), pd.read_parquet(pb)
    except Exception as exc:  # unreadable file: a DIFFERS line, not a traceback
        return [Line(fname, "-", None, None, False, f"unreadable: {type(exc).__name__}: {exc}")]
    lines = []
    if da.shape != db.shape:
        lines.append(Line(f"{fname} [table]", f"{da.shape[0]}x{da.shape[1]}|{db.shape[0]}x{db.shape[1]}",
                          None, None, False, "table shape differs"))
    if list(da.columns) != list(db.columns) and set(da.columns) == set(db.columns):
        lines.append(Line(f"{fname} [column order]", str(da.shape[1]), None, None, False, "column order differs"))
    cols = list(da.columns) + [c for c in db.columns if c not in da.columns]
    for c in cols:
        va = _column_values(da[c]) if c in da.columns else None
        vb = _column_values(db[c]) if c in db.columns else None
        ln = compare_arrays(f"{fname}:{c}", va, vb, rtol, atol)
        if va is not None and vb is not None and str(da[c].dtype) != str(db[c].dtype):
            ln.equal = False
            ln.note = "; ".join(x for x in (ln.note, f"column dtype {da[c].dtype} vs {db[c].dtype}") if x)
        lines.append(ln)
    return lines


def _load_npz(p: pathlib.Path) -> dict:
    with np.load(p, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def compare_npz(fname, pa, pb, rtol, atol) -> list[Line]:
    try:
        za, zb = _load_npz(pa), _load_npz(pb)
    except Exception as exc:
        return [Line(fname, "-", None, None, False, f"unreadable: {type(exc).__name__}: {exc}")]
    keys = list(za) + [k for k in zb if k not in za]
    return [compare_arrays(f"{fname}:{k}", za.get(k), zb.get(k), rtol, atol) for k in keys]


def _flatten_json(x, prefix="") -> dict:
    """Leaves of a JSON document by key path; numeric lists as arrays."""
    out = {}
    if isinstance(x, dict):
        if set(x) == {"re", "im"}:
            return {prefix: np.asarray(complex(x["re"], x["im"]))}
        for k in x:
            out.update(_flatten_json(x[k], f"{prefix}.{k}" if prefix else str(k)))
        if not x:
            out[prefix] = np.asarray("{}")
        return out
    if isinstance(x, list):
        flat = _leaves(x)
        if flat is not None and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in flat):
            try:
                arr = np.asarray(x, dtype=float if any(isinstance(v, float) for v in flat) else np.int64)
                if arr.dtype != object:
                    return {prefix: arr}
            except (ValueError, TypeError):
                pass
        if not x:
            return {prefix: np.asarray("[]")}
        for i, v in enumerate(x):
            out.update(_flatten_json(v, f"{prefix}[{i}]"))
        return out
    if x is None:
        return {prefix: np.asarray([None], dtype=object).reshape(())}
    return {prefix: np.asarray(x)}


def _leaves(x):
    if isinstance(x, list):
        out = []
        for v in x:
            sub = _leaves(v)
            if sub is None:
                return None
            out += sub
        return out
    if isinstance(x, (dict, str)) or x is None:
        return None
    return [x]


def compare_json(fname, pa, pb, rtol, atol) -> list[Line]:
    try:
        ja, jb = json.loads(pa.read_text()), json.loads(pb.read_text())
    except Exception as exc:
        return [Line(fname, "-", None, None, False, f"unreadable: {type(exc).__name__}: {exc}")]
    fa, fb = _flatten_json(ja), _flatten_json(jb)
    keys = list(fa) + [k for k in fb if k not in fa]
    return [compare_arrays(f"{fname}:{k}", fa.get(k), fb.get(k), rtol, atol) for k in keys]


def _fmt(x) -> str:
    if x is None:
        return "-"
    return f"{x:.3e}"


def cmd_compare(args) -> int:
    a, b = pathlib.Path(args.dir_a), pathlib.Path(args.dir_b)
    rtol, atol = float(args.rtol), float(args.atol)
    if rtol < 0 or atol < 0 or math.isnan(rtol) or math.isnan(atol):
        print("compare: --rtol and --atol must be >= 0", file=sys.stderr)
        return 2
    lines: list[Line] = []
    for d, tag in ((a, "A"), (b, "B")):
        if not d.is_dir():
            lines.append(Line(f"{d} [snapshot {tag}]", "-", None, None, False, "not a folder"))
    mode = "bitwise" if rtol == 0 and atol == 0 else f"rtol={rtol:g} atol={atol:g}"
    print(f"compare A={a} B={b} ({mode}; NaN equals NaN)")
    for d, tag in ((a, "A"), (b, "B")):
        mf = d / "manifest.json"
        try:
            man = json.loads(mf.read_text())
            git = man.get("environment", {}).get("git", {})
            print(f"  {tag}: revision {git.get('describe')} ({git.get('branch')}), parts {','.join(man.get('parts', []))}, "
                  f"total {man.get('timings_s', {}).get('total')} s, code from {man.get('environment', {}).get('vegasim_file')}")
        except Exception as exc:
            if d.is_dir():
                lines.append(Line(f"manifest.json [{tag}]", "-", None, None, False,
                                  f"missing or unreadable ({type(exc).__name__}): incomplete snapshot"))
    files_a = {p.name for p in a.iterdir() if p.is_file()} if a.is_dir() else set()
    files_b = {p.name for p in b.iterdir() if p.is_file()} if b.is_dir() else set()
    names = sorted((files_a | files_b) - {"manifest.json"})
    for fn in names:
        pa, pb = a / fn, b / fn
        if fn not in files_a or fn not in files_b:
            lines.append(Line(fn, "-", None, None, False, f"file missing in {'A' if fn not in files_a else 'B'}"))
            continue
        suffix = pathlib.Path(fn).suffix
        try:
            if suffix == ".parquet":
                lines += compare_tables(fn, pa, pb, rtol, atol)
            elif suffix == ".npz":
                lines += compare_npz(fn, pa, pb, rtol, atol)
            elif suffix == ".json":
                lines += compare_json(fn, pa, pb, rtol, atol)
            elif suffix == ".csv" and pathlib.Path(fn).with_suffix(".parquet").name in (files_a & files_b):
                continue  # a text copy of the parquet table (compared there); presence checked above
            else:  # anything else: bytes
                same = pa.read_bytes() == pb.read_bytes()
                lines.append(Line(f"{fn} [bytes]", str(pa.stat().st_size), None, None, same,
                                  "" if same else "contents differ"))
        except Exception as exc:  # never a traceback: the file is reported as differing
            lines.append(Line(fn, "-", None, None, False, f"comparison failed: {type(exc).__name__}: {exc}"))
    if not names:
        lines.append(Line("(no files)", "-", None, None, False, "nothing to compare"))
    w = max([len(ln.name) for ln in lines] + [20])
    w = min(w, 90)
    print(f"{'quantity':<{w}} {'shape':>12} {'max_abs':>10} {'max_rel':>10}  verdict")
    for ln in lines:
        print(f"{ln.name:<{w}} {ln.shape:>12} {_fmt(ln.max_abs):>10} {_fmt(ln.max_rel):>10}  "
              f"{'EQUAL' if ln.equal else 'DIFFERS'}{('  (' + ln.note + ')') if ln.note else ''}")
    n_bad = sum(not ln.equal for ln in lines)
    if n_bad == 0:
        print(f"VERDICT: EQUAL -- all {len(lines)} quantities identical ({mode})")
        return 0
    print(f"VERDICT: DIFFERS -- {n_bad} of {len(lines)} quantities differ ({mode})")
    return 1


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="check_equivalence.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("snapshot", help="compute the quantities with the importable code and write them to DIR")
    s.add_argument("dir", metavar="DIR")
    s.add_argument("--runs", type=int, default=200, help="dispersed campaign size (default 200)")
    s.add_argument("--workers", type=int, default=2,
                   help="processes for the campaign and the mu sweep (default 2; results do not depend on it)")
    s.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated subset of {','.join(PARTS)}")
    s.add_argument("--force", action="store_true", help="overwrite an existing snapshot in DIR (its data files are removed first)")
    s.set_defaults(func=cmd_snapshot)
    c = sub.add_parser("compare", help="compare two snapshots quantity by quantity (exit 0 iff all equal)")
    c.add_argument("dir_a", metavar="DIR_A")
    c.add_argument("dir_b", metavar="DIR_B")
    c.add_argument("--rtol", type=float, default=0.0,
                   help="relative tolerance (default 0: bitwise equality of floats, NaN equal to NaN)")
    c.add_argument("--atol", type=float, default=0.0, help="absolute tolerance (default 0)")
    c.set_defaults(func=cmd_compare)
    return p


def main(argv=None) -> int:
    import signal

    if hasattr(signal, "SIGPIPE"):  # `compare ... | head`: stop quietly
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    args = build_parser().parse_args(argv)
    if args.cmd == "snapshot" and (args.runs < 1 or args.workers < 1):
        print("snapshot: --runs and --workers must be >= 1", file=sys.stderr)
        return 2
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
