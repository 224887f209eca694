"""Where hinfstruct's time goes by pass, and which pass gave each problem's best (issue 24, speed).

:func:`synthesis.hinfstruct` runs three passes over its starts: the SQP with its certification
(``_run_start``), the boundary re-runs (``_boundary_rerun``) and the final polish
(``_polish_start``). This script wraps the three (in this process only; the result is unchanged)
and records, per problem and start, each pass's time and gamma in and out, then summarises: the
time share of each pass, and what gating the re-runs and the polish to the starts within 10 % of
the best would save and which problems' best would be lost (a far start's re-run or polish that
ended best). Run (one core, about 3 min for the 89 problems of the former reference)::

    python benchmarks/compleib/phases.py --out results/benchmarks/compleib_phases.jsonl AC1 AC2 ...
    python benchmarks/compleib/phases.py --out results/benchmarks/compleib_phases.jsonl --summary
"""
from __future__ import annotations

import argparse
import importlib
import json
import pathlib
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parents[1]))

#: a start is "far" when its gamma entering the pass is above this factor times the best
FAR = 1.1


def run(out: pathlib.Path, names: list[str]) -> None:
    import threadpoolctl

    threadpoolctl.threadpool_limits(1)
    import problems

    api = importlib.import_module("synthesis.hinfstruct._api")  # the package's name is the function's
    cur: list = []

    def wrap(phase, f, rec_in):
        def g(*a, **k):
            t = time.perf_counter()
            res = f(*a, **k)
            rin = a[rec_in] if rec_in is not None else None
            cur.append({"phase": phase, "i": int(res[0].index), "gin": None if rin is None else float(rin.gamma),
                        "gout": float(res[0].gamma), "cert": bool(res[0].certified), "t": time.perf_counter() - t,
                        "it": int(res[0].iterations)})
            return res
        return g

    api._run_start = wrap("sqp", api._run_start, None)
    api._boundary_rerun = wrap("rerun", api._boundary_rerun, 3)
    api._polish_start = wrap("polish", api._polish_start, 3)
    with out.open("a") as f:
        for name in names:
            pr = problems.load(name)
            cur.clear()
            t = time.perf_counter()
            r = api.hinfstruct(pr.P, pr.nmeas, pr.ncon, starts=5, seed=0)
            f.write(json.dumps({"problem": name, "gamma": float(r.gamma), "time": time.perf_counter() - t,
                                "phases": list(cur)}) + "\n")
            f.flush()


def summary(out: pathlib.Path) -> None:
    rows = [json.loads(x) for x in out.read_text().splitlines() if x.strip()]
    tot = sum(r["time"] for r in rows)
    by = {"sqp": 0.0, "rerun": 0.0, "polish": 0.0}
    far = {"rerun": 0.0, "polish": 0.0}
    lost = {"rerun": [], "polish": []}
    for r in rows:
        ph = r["phases"]
        sq = {p["i"]: p for p in ph if p["phase"] == "sqp"}
        rr = {p["i"]: p for p in ph if p["phase"] == "rerun"}
        best = {"rerun": min(p["gout"] for p in sq.values()),
                "polish": min((rr[i] if i in rr else sq[i])["gout"] for i in sq)}
        for p in ph:
            by[p["phase"]] += p["t"]
            if p["phase"] in far and p["gin"] > FAR * best[p["phase"]]:
                far[p["phase"]] += p["t"]
                if p["gout"] <= r["gamma"] * (1 + 1e-9):
                    lost[p["phase"]].append(f"{r['problem']} (start {p['i']}, {p['gin'] / best[p['phase']]:.3g}x "
                                            f"the best in, {p['gout'] / best[p['phase']]:.3g}x out)")
    print(f"{len(rows)} problems, {tot:.1f} s in all: " + ", ".join(f"{k} {v:.1f} s ({100 * v / tot:.1f} %)"
                                                                  for k, v in by.items()))
    for k, t in far.items():
        print(f"{k} of starts more than {100 * (FAR - 1):.0f} % above the best entering it: {t:.1f} s "
              f"({100 * t / tot:.1f} % of all); the problems whose best it gave: {', '.join(lost[k]) or 'none'}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problems", nargs="*")
    ap.add_argument("--out", type=pathlib.Path, required=True)
    ap.add_argument("--summary", action="store_true")
    a = ap.parse_args(argv)
    if not a.summary:
        run(a.out, a.problems)
    summary(a.out)


if __name__ == "__main__":
    main()
