"""Does spreading hinfstruct's random starts over magnitudes find the rare basins? (issue 24, quality)

The strong reference (``reference.py``) draws its starts as ``S * N(0, 1) * 10**u``,
``u ~ U(-2, 0.5)``: gains from a hundredth of the plant's scale to three times it.
:func:`synthesis.hinfstruct` draws ``N(0, 1)`` in the scaled units (``CompiledController.random_x``).
This script runs hinfstruct (5 starts) on COMPleib problems with three start designs, over
several seeds, and counts the problems within 1 % of the best known (the stored references and
every run of this script):

* ``base``: hinfstruct as it is;
* ``entry``: each unbounded linear parameter times ``10**(-2 + 2.5 u_k)``, with ``u_k`` the uniform
  draw that ``random_x`` makes for every parameter and uses only for bounded ones (the stream and
  the bounded parameters are unchanged: a VEGA design would not move);
* ``start``: the same factor for the whole start, from ``u_0`` (the reference's design).

The variants are applied by wrapping ``random_x`` in this process; the library is not changed.
Rows go to ``--out FILE`` (JSON lines) as each problem finishes; a re-run skips what is there.
Run (about 15 min on 2 cores for 3 variants x 3 seeds of the 89 problems)::

    python benchmarks/compleib/start_spread.py --out results/benchmarks/compleib_start_spread.jsonl \\
        --variants base entry start --seeds 0 1 2 --jobs 2
    python benchmarks/compleib/start_spread.py --out results/benchmarks/compleib_start_spread.jsonl --summary
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parents[1]))

VARIANTS = ("base", "entry", "start")


def _patch(variant: str) -> None:
    import numpy as np

    from synthesis.tunable import CompiledController

    orig = CompiledController.random_x
    if variant == "base" or getattr(CompiledController, "_spread", None) == variant:
        return

    def random_x(self, rng):
        st = rng.bit_generator.state
        x = orig(self, rng)  # the same draws as hinfstruct's, replayed below
        rng.bit_generator.state = st
        rng.standard_normal(self.nx)
        u = rng.uniform(size=self.nx)
        unb = ~(np.isfinite(self.lb) | np.isfinite(self.ub)) & ~np.asarray(self.is_log, bool)
        x[unb] = x[unb] * 10 ** (-2 + 2.5 * (u[unb] if variant == "entry" else u[0]))
        return x

    CompiledController.random_x = random_x
    CompiledController._spread = variant


def run(name: str, variant: str, seed: int) -> dict:
    import threadpoolctl

    threadpoolctl.threadpool_limits(1)
    import problems

    from synthesis import hinfstruct

    _patch(variant)
    pr = problems.load(name)
    t = time.perf_counter()
    r = hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=seed)
    return {"problem": name, "variant": variant, "seed": seed, "gamma": float(r.gamma),
            "time": time.perf_counter() - t, "success": bool(r.success)}


def _job(args):
    return run(*args)


def summary(out: pathlib.Path) -> None:
    import numpy as np

    rows = [json.loads(line) for line in out.read_text().splitlines() if line.strip()]
    runs: dict = {}
    for r in rows:
        runs.setdefault((r["variant"], r["seed"]), {})[r["problem"]] = r
    common = set.intersection(*(set(v) for v in runs.values()))
    best: dict = {}
    for f in ("issue10_values.json", "verified.json", "reference.json", "multiseed.json"):
        p = HERE / f
        if p.is_file():
            for k, v in json.loads(p.read_text())["values"].items():
                best[k] = min(v, best.get(k, np.inf))
    for r in rows:  # every certified run of this script is a best-known candidate
        if r["success"] and np.isfinite(r["gamma"]):
            best[r["problem"]] = min(r["gamma"], best.get(r["problem"], np.inf))
    import problems

    scale = {}
    from synthesis.hinfstruct import plant_scale

    for n in sorted(common):
        pr = problems.load(n)
        scale[n] = plant_scale([pr.P], pr.nmeas, pr.ncon)
    judged = [n for n in sorted(common) if np.isfinite(best.get(n, np.inf)) and best[n] > 1e-6 * scale[n]]
    print(f"{len(common)} problems in every run; {len(judged)} with a known finite nonzero optimum "
          f"(best known: the stored references and every certified run here)")
    by_variant: dict = {}
    for (v, s), r in sorted(runs.items()):
        ok = [n for n in judged if r[n]["gamma"] <= 1.01 * best[n]]
        ts = [r[n]["time"] for n in common]
        by_variant.setdefault(v, []).append(len(ok))
        print(f"  {v:6s} seed {s}: within 1 % on {len(ok):3d} of {len(judged)}; median time {np.median(ts):.2f} s, "
              f"total {sum(ts):.0f} s; above: {' '.join(n for n in judged if n not in ok)}")
    for v, ks in by_variant.items():
        print(f"{v:6s}: within 1 % on {np.mean(ks):.1f} of {len(judged)} on average over {len(ks)} seed(s) ({ks})")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=pathlib.Path, required=True)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--problems", nargs="*", default=None,
                    help="default: the problems of reference.json with a certified value")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--summary", action="store_true", help="only summarise --out")
    a = ap.parse_args(argv)
    if a.summary:
        summary(a.out)
        return
    names = a.problems or sorted(json.loads((HERE / "reference.json").read_text())["gains"])
    done = set()
    if a.out.is_file():
        done = {(r["problem"], r["variant"], r["seed"]) for r in map(json.loads, a.out.read_text().splitlines()) if r}
    todo = [(n, v, s) for v in a.variants for s in a.seeds for n in names if (n, v, s) not in done]
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # one process per task: the patched random_x stays with its variant
    with ProcessPoolExecutor(max_workers=a.jobs, max_tasks_per_child=1) as ex, a.out.open("a") as f:
        for fut in as_completed([ex.submit(_job, t) for t in todo]):
            f.write(json.dumps(fut.result()) + "\n")
            f.flush()
    summary(a.out)


if __name__ == "__main__":
    main()
