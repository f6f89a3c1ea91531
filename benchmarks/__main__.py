"""Benchmarks of the batch engine against its peers: python -m benchmarks [--quick] [--json F].

Env-steps per second are medians of repeats; every timing names its thread count. Speed
lives here, never in the tests (tests/test_batch_peers.py checks the peers agree)."""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

import unicycle

from . import flops
from .numpy_peer import NumpyBatch

FULL_SIZES = [1, 4, 16, 64, 256, 1024, 4096, 16384, 65536, 262144, 1048576]
QUICK_SIZES = [1, 64, 4096, 65536]
SOLVER_SIZES = [1, 64, 1024, 16384]


def machine():
    info = {"cpu": platform.processor() or "?", "cores": os.cpu_count(), "mhz": None,
            "flags": ""}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                key, value = key.strip(), value.strip()
                if key == "model name":
                    info["cpu"] = value
                elif key == "cpu MHz" and info["mhz"] is None:
                    info["mhz"] = float(value)
                elif key in ("flags", "Features") and not info["flags"]:  # x86, aarch64
                    info["flags"] = value
    except OSError:
        pass
    flags = info.pop("flags").split()
    info["simd"] = ("avx512f" if "avx512f" in flags else "avx2" if "avx2" in flags
                    else "neon" if "asimd" in flags else "sse2")
    info["lanes"] = unicycle.build_info()  # the batch's SIMD path (UNICYCLE_ISA forces one)
    info["python"] = sys.version.split()[0]
    info["numpy"] = np.__version__
    return info


def peak_gflops(info, threads):
    """Double-precision peak: 2 FMA ports x vector width x 2 flops x clock, per core."""
    width = {"avx512f": 8, "avx2": 4, "neon": 2, "sse2": 2}[info["simd"]]
    return 2 * width * 2 * (info["mhz"] or 2000) / 1e3 * threads


def median_rate(fn, envs, repeats, min_time):
    """Median env-steps/s of `fn` (one call = `envs` env-steps), each repeat >= min_time."""
    fn()
    t = time.perf_counter()
    fn()
    one = max(time.perf_counter() - t, 1e-7)
    calls = max(1, int(min_time / one))
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(calls):
            fn()
        rates.append(envs * calls / (time.perf_counter() - t))
    return statistics.median(rates)


#: the hanging unicycle (g reversed): its motion stays bounded however long the benchmark
#: runs, so no env falls and freezes (a frozen env would be skipped, not timed)
HANGING = unicycle.Params(g=-9.81)


def start_states(n):
    m = unicycle.Model(HANGING)
    x = np.zeros(22)
    x[:11] = m.assemble(alpha=0.01, beta=0.01, gamma=0.01)
    return np.tile(x, (n, 1))


def batch_rate(n, threads, solver, repeats, min_time):
    b = unicycle.Batch(n, params=HANGING, threads=threads, solver=solver)
    b.threads = threads
    b.reset(state=start_states(n)[0])
    u = np.random.default_rng(0).normal(scale=0.2, size=(n, b.nu))
    rate = median_rate(lambda: b.step(u), n, repeats, min_time)
    assert (b.status == 0).all(), "a benchmark env failed"
    return rate


def model_step_us(repeats):
    m = unicycle.Model()
    q = m.assemble(alpha=0.01, beta=0.01, gamma=0.01)
    qd, Q = np.zeros(11), np.zeros(11)
    best = []
    for _ in range(repeats):
        k = 20000
        t = time.perf_counter()
        for _ in range(k):
            m.step(q, qd, Q, 1e-3)
        best.append((time.perf_counter() - t) / k * 1e6)
    return statistics.median(best)


def numpy_rate(n, repeats, min_time):
    peer = NumpyBatch(HANGING.to_array(), n)
    x = start_states(n)
    Q = np.zeros((n, 11))
    state = {"x": x}

    def step():
        state["x"] = peer.step(state["x"], Q, 1e-3)
    return median_rate(step, n, repeats, min_time)


def mujoco_results(quick):
    try:
        from . import mujoco_peer
    except ImportError:
        return None
    try:
        us, gap = mujoco_peer.run(1.0)
    except ImportError:
        return None
    out = {"mj_step_us": us, "knee_gap_after_1s_m": gap}
    try:
        out["rollout_us"] = mujoco_peer.rollout_us(16 if quick else 64, 100 if quick else 500)
    except Exception as e:  # noqa: BLE001 -- rollout's API moves between MuJoCo versions
        out["rollout_error"] = repr(e)
    import mujoco
    out["version"] = mujoco.__version__
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    ap.add_argument("--quick", action="store_true", help="few sizes, short repeats")
    ap.add_argument("--json", help="also write the results to this file")
    ap.add_argument("--only", choices=["plan"], help="run just this part (plan: the trajectory "
                    "optimizer's cost per iteration, benchmarks/bench_plan.py)")
    args = ap.parse_args(argv)
    if args.only == "plan":
        from . import bench_plan
        return bench_plan.main(["--quick"] * args.quick + (["--json", args.json] if args.json
                                                             else []))
    quick = args.quick
    repeats, min_time = (3, 0.05) if quick else (5, 0.3)
    info = machine()
    res = {"machine": info, "quick": quick, "batch": [], "solvers": []}
    print(f"machine: {info['cpu']}, {info['cores']} cores, {info['mhz']} MHz, {info['simd']}; "
          f"Python {info['python']}, NumPy {info['numpy']}")
    lanes = info["lanes"]
    print(f"batch path: {lanes['isa']} ({lanes['lanes']} lanes; this CPU has "
          f"{', '.join(lanes['available'])}; UNICYCLE_ISA forces one)")
    print("batch step (RKG, dt = 1e-3, dense, pattern2), env-steps/s, median of "
          f"{repeats}:")
    print(f"{'n':>9} {'1 thread':>12} {'2 threads':>12} {'speed-up':>9}")
    for n in QUICK_SIZES if quick else FULL_SIZES:
        reps = repeats if n < 262144 else max(2, repeats - 2)
        r1 = batch_rate(n, 1, "dense", reps, min_time)
        r2 = batch_rate(n, 2, "dense", reps, min_time)
        res["batch"].append({"n": n, "threads1": r1, "threads2": r2})
        print(f"{n:>9} {r1:>12,.0f} {r2:>12,.0f} {r2 / r1:>8.2f}x")
    print("KKT solver (2 threads), env-steps/s:")
    print(f"{'n':>9} {'dense':>12} {'klu':>12} {'dense/klu':>10}")
    for n in SOLVER_SIZES:
        d = batch_rate(n, 2, "dense", repeats, min_time)
        k = batch_rate(n, 2, "klu", repeats, min_time)
        res["solvers"].append({"n": n, "dense": d, "klu": k})
        print(f"{n:>9} {d:>12,.0f} {k:>12,.0f} {d / k:>9.2f}x")
    us = model_step_us(repeats)
    res["model_step_us"] = us
    print(f"single-env Model.step from Python: {us:.2f} us per call")
    try:
        from . import bench_envs
    except ImportError:  # gymnasium is optional
        bench_envs = None
    if bench_envs is not None:
        rows = bench_envs.rows(quick)
        res["envs"] = rows
        print("gymnasium env layer (medians):")
        for r in rows:
            print("  " + bench_envs.describe(r))
        from . import bench_tasks  # alone: python -m benchmarks.bench_tasks

        res["tasks"] = bench_tasks.rows(quick)
        print("tasks against Ride-v1 (medians of per-round ratios):")
        for r in res["tasks"]:
            print("  " + bench_tasks.describe(r))
    from . import bench_jacobians  # alone: python -m benchmarks.bench_jacobians
    res["jacobians"] = bench_jacobians.rows(quick)
    print(bench_jacobians.describe(res["jacobians"]))
    n_np = 1024 if quick else 4096
    r_np = numpy_rate(n_np, repeats, min_time)
    r_c1 = batch_rate(n_np, 1, "dense", repeats, min_time)
    r_c2 = batch_rate(n_np, 2, "dense", repeats, min_time)
    res["numpy"] = {"n": n_np, "rate": r_np, "c1": r_c1, "c2": r_c2}
    print(f"NumPy peer (batched np.linalg.solve), n = {n_np}: {r_np:,.0f} env-steps/s; "
          f"C batch is {r_c1 / r_np:.1f}x (1 thread), {r_c2 / r_np:.1f}x (2 threads)")
    mj = mujoco_results(quick)
    res["mujoco"] = mj
    if mj is None:
        print("MuJoCo peer: not installed (pip install mujoco)")
    else:
        c_us = 1e6 / r_c1
        line = (f"MuJoCo {mj['version']} peer (RK4, dt = 1e-3, 1 core): mj_step "
                f"{mj['mj_step_us']:.1f} us")
        if "rollout_us" in mj:
            line += f", rollout {mj['rollout_us']:.1f} us per env-step"
        print(line)
        best = min(mj["mj_step_us"], mj.get("rollout_us", np.inf))
        print(f"  C batch (1 thread, n = {n_np}) {c_us:.2f} us per env-step: {best / c_us:.1f}x "
              f"MuJoCo's best; its knee (connect) violation after 1 s: "
              f"{mj['knee_gap_after_1s_m']:.2e} m (ours: projected to 1e-13 m)")
    f, trig = flops.per_env_step()
    best2 = max(r["threads2"] for r in res["batch"])
    gf = f * best2 / 1e9
    peak = peak_gflops(info, 2)
    res["flops"] = {"per_env_step": f, "trig_calls": trig, "gflops": gf, "peak_gflops": peak}
    print(f"FLOPs per env-step (counted from the code): {f:,} plus {trig} sin/cos calls; at the "
          f"best 2-thread rate {gf:.1f} GFLOP/s = {100 * gf / peak:.1f}% of the "
          f"{peak:.0f} GFLOP/s {info['simd']} FMA peak of 2 cores")
    from . import bench_plan
    res["plan"] = bench_plan.main(["--quick"] * quick)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return res


if __name__ == "__main__":
    main()
