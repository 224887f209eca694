"""Benchmark: full dispersed closed-loop flights (2 bending modes, sensor noise, turbulence).

Measures, in the same run:

1. campaign throughput of :func:`vegasim.run_batch` on ``--workers`` processes (wall clock), and a
   whole campaign of ``--campaign`` runs (:func:`vegasim.sim.run_campaign`: records, parquet, digests
   included) with its wall clock and its workers' CPU time (what 2 idle cores would need), with the
   lane kernel, then the scalar kernel (``VEGASIM_SIMD=off``), then the lane kernel again (the
   machine's drift shows between the two),
2. serially in this process (CPU time per flight = one core): :func:`vegasim.sim.simulate_many`
   (the lane kernel, flights in lockstep), :func:`vegasim.simulate` one by one, and the scalar
   kernel (``backend="c"``), with the lane/scalar metric agreement,
3. the peer: the same flights with ``backend="scipy"`` (``scipy.integrate.solve_ivp`` RK45,
   rtol 1e-6 by default, calling the same CasADi ``dynamics`` Function from Python, with the same
   controller/ZOH/delay/actuator logic), CPU time per flight, and the agreement of the metrics,
4. step convergence: metric changes when the RK4 sub-step is halved (10 -> 5 ms, and 20 -> 10 ms).

Run as a script (a few minutes; the peer dominates)::

    python benchmarks/bench_simulation.py [--flights 400] [--peer 2] [--workers 2]

The controller is the baseline schedule (:func:`vegasim.baseline_schedule`).
CPU time (``time.process_time``) is reported next to wall time because the machine may be
shared; the per-core ratio uses CPU time.
"""
from __future__ import annotations

import argparse
import os
import resource
import time

import numpy as np

import vegasim
from vegasim import sim as S
from vegasim.environment.wind import DESIGN_PROFILES
from vegasim.mission import FLAGS

METRIC_KEYS = [f"{s}_{n}" for s in ("Qalpha", "beta", "psi_e", "z", "z_dot") for n in ("inf", "rms")]


def controller(m):
    from vegasim.controller import baseline_schedule

    return baseline_schedule(m), "baseline"


def dispersed_cases(n: int, seed: int = 2026) -> list[dict]:
    """All 13 flags uniform in [-1, 1], a design wind profile with moderate/severe turbulence."""
    rng = np.random.default_rng(seed)
    profiles = list(DESIGN_PROFILES)
    cases = []
    for i in range(n):
        delta = {f: float(rng.uniform(-1, 1)) for f in FLAGS + ("tau", "TVC")}
        wind = f"{profiles[i % len(profiles)]}+{('moderate', 'severe')[i % 2]}"
        cases.append({"delta": delta, "wind": wind, "seed": i})
    return cases


def rel_change(a: dict, b: dict) -> float:
    return max(abs(a[k] - b[k]) / max(abs(b[k]), 1e-300) for k in METRIC_KEYS)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=400)
    ap.add_argument("--serial", type=int, default=60, help="flights timed serially in this process")
    ap.add_argument("--peer", type=int, default=2, help="flights run with the solve_ivp peer")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--peer-rtol", type=float, default=1e-6, help="solve_ivp rtol (atol = 1e-3 rtol)")
    ap.add_argument("--converge", type=int, default=6, help="flights for the step-convergence check")
    ap.add_argument("--campaign", type=int, default=2000, help="runs of the whole-campaign timing (0: skip)")
    args = ap.parse_args(argv)

    m = vegasim.load_mission("vv05-like")
    sched, cname = controller(m)
    cases = dispersed_cases(args.flights)
    t = time.perf_counter()
    S.simulate(m, sched, **cases[0])  # compile (or load) the kernel, build the schedules
    lk = S.lane_kernel(2, 1 / m.value("controller", "rate"), S.N_SUB)
    print(f"controller: {cname}; kernel ready in {time.perf_counter() - t:.1f} s "
          f"(backend {f'simd: {lk.isa}, {lk.lanes} lanes' if lk else S.flight_kernel(2, 1 / m.value('controller', 'rate'))[1]}, "
          f"sub-step {1e3 / m.value('controller', 'rate') / S.N_SUB:.0f} ms + delay node, {os.cpu_count()} CPUs)")

    # 1. campaign on the workers
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = vegasim.run_batch(m, cases, controller=sched, workers=args.workers, progress=False)
    wall = time.perf_counter() - t
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_w = (ru1.ru_utime + ru1.ru_stime - ru0.ru_utime - ru0.ru_stime) / len(cases)
    n_ok = sum(r.status == "ok" for r in res)
    n_err = sum(r.status == "error" for r in res)
    rate = len(cases) / wall
    print(f"[batch]  {len(cases)} flights on {args.workers} workers: {wall:.2f} s wall -> {rate:.1f} flights/s "
          f"({n_ok} ok, {len(cases) - n_ok - n_err} diverged, {n_err} errors)")
    print(f"         worker CPU {1e3 * cpu_w:.1f} ms/flight -> {args.workers / cpu_w:.0f} flights/s on "
          f"{args.workers} dedicated cores (load average now {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")

    # 1b. a whole campaign (resumable records, parquet, digests) into a scratch folder: the lane
    # kernel (the default where the machine has one) and the scalar kernel ($VEGASIM_SIMD=off), in turn
    if args.campaign:
        import tempfile

        from vegasim.sim import run_campaign

        walls = {}
        for label, simd in (("lanes", None), ("scalar", "off"), ("lanes", None)):
            old = os.environ.get("VEGASIM_SIMD")
            if simd is None:
                os.environ.pop("VEGASIM_SIMD", None)
            else:
                os.environ["VEGASIM_SIMD"] = simd
            try:
                with tempfile.TemporaryDirectory() as tmp:
                    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                    c0, t = time.process_time(), time.perf_counter()
                    run_campaign(m, tmp + "/c", n=args.campaign, controller=sched,
                                 wind="kourou-strong-10.5km+moderate", workers=args.workers, progress=False)
                    wall_c = time.perf_counter() - t
                    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                    cpu_c = (ru1.ru_utime + ru1.ru_stime - ru0.ru_utime - ru0.ru_stime) + (time.process_time() - c0)
            finally:
                if old is None:
                    os.environ.pop("VEGASIM_SIMD", None)
                else:
                    os.environ["VEGASIM_SIMD"] = old
            walls.setdefault(label, []).append(wall_c)
            print(f"[campaign] {label:6s} {args.campaign} runs on {args.workers} workers: {wall_c:.2f} s wall "
                  f"({args.campaign / wall_c:.0f} flights/s); CPU {cpu_c:.2f} s in all -> {cpu_c / args.workers:.2f} s "
                  f"on {args.workers} idle cores ({args.campaign * args.workers / cpu_c:.0f} flights/s; goal 5 s)")
        print(f"[campaign] scalar / lanes wall: {walls['scalar'][0] / min(walls['lanes']):.2f}x "
              f"(lanes {', '.join(f'{w:.2f}' for w in walls['lanes'])} s, before and after the scalar run)")

    # 2. serial, this process: the lane kernel (flights in lockstep) and the scalar kernel
    c0, t0 = time.process_time(), time.perf_counter()
    ser = [S.simulate(m, sched, **c) for c in cases[:args.serial]]
    cpu_1 = (time.process_time() - c0) / args.serial
    c0 = time.process_time()
    many = S.simulate_many(m, sched, cases[:args.serial])
    cpu_k = (time.process_time() - c0) / args.serial
    c0 = time.process_time()
    scal = [S.simulate(m, sched, backend="c", **c) for c in cases[:args.serial]]
    cpu_s = (time.process_time() - c0) / args.serial
    lanes = S.lane_kernel(2, 1 / m.value("controller", "rate"), S.N_SUB)
    print(f"[kernel] serial: simulate_many {1e3 * cpu_k:.1f} ms CPU/flight ({1 / cpu_k:.1f} flights/s per core; "
          f"lane kernel {lanes.isa + ', ' + str(lanes.lanes) + ' lanes' if lanes else 'none'}), simulate one by one "
          f"{1e3 * cpu_1:.1f} ms, scalar kernel (backend c) {1e3 * cpu_s:.1f} ms: {cpu_s / cpu_k:.2f}x")
    agree_s = max(rel_change(a.metrics, b.metrics) for a, b in zip(many, scal))
    print(f"         lane against scalar kernel: max relative metric difference {agree_s:.1e}")
    assert all(a.metrics == b.metrics for a, b in zip(ser, res)), "batch and serial runs differ"
    assert all(a.metrics == b.metrics for a, b in zip(ser, many)), "simulate and simulate_many differ"

    # 3. the solve_ivp peer
    c0, t0 = time.process_time(), time.perf_counter()
    peer = [S.simulate(m, sched, backend="scipy", rtol=args.peer_rtol, atol=1e-3 * args.peer_rtol, **c)
            for c in cases[:args.peer]]
    cpu_p = (time.process_time() - c0) / args.peer
    wall_p = (time.perf_counter() - t0) / args.peer
    agree = max(rel_change(a.metrics, b.metrics) for a, b in zip(ser, peer))
    print(f"[peer]   solve_ivp RK45 rtol {args.peer_rtol:g}: {cpu_p:.2f} s CPU/flight ({1 / cpu_p:.3f} flights/s per core), "
          f"{wall_p:.2f} s wall; max relative metric difference to the kernel {agree:.2e}")
    print(f"[ratio]  per core (CPU): {cpu_p / cpu_k:.0f}x; campaign on {args.workers} workers vs one peer core: "
          f"{rate * cpu_p:.0f}x")

    # 4. step convergence
    ch1, ch2 = [], []
    for c in cases[:args.converge]:
        a = S.simulate(m, sched, dt=0.04 / 2, **c).metrics
        b = S.simulate(m, sched, **c).metrics
        d = S.simulate(m, sched, dt=0.04 / (2 * S.N_SUB), **c).metrics
        ch1.append(rel_change(b, d))
        ch2.append(rel_change(a, b))
    print(f"[steps]  max relative metric change over {args.converge} dispersed flights: "
          f"10 ms -> 5 ms {max(ch1):.2e} (default step; requirement < 5e-3), 20 ms -> 10 ms {max(ch2):.2e}")


if __name__ == "__main__":
    main()
