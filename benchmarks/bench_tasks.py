"""Env steps per second of each task against Ride-v1 in the same run (not a test).

    python -m benchmarks.bench_tasks [--quick] [--json out.json]

RideCommands-v1 (the command schedule in the C task kernel) and Path-v1 (the path task in
the C task kernel: closest point, path observations and penalty after each step) against
Ride-v1, in the single env (its `step`, the C call itself) and in a 256-env vector env,
interleaved round by round so a drift of the machine cancels in the ratio: the median over
rounds of (Ride-v1's time / the task's time), the throughput of the task as a fraction of
Ride-v1's. Gravity is off (g = 0): the same work every step, nothing falls while being timed
(Path-v1's robots stay at their paths' start: the closest-point search is its usual +-1 m
window; seed 0's single env follows a lane change, the 256 envs all three kinds). Targets:
>= 0.5x Ride-v1 in the single env, >= 0.3x in the 256-env vector env, for each task.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

import unicycle

FLOATING = unicycle.Params(g=0.0)
QUIET = dict(params=FLOATING, init_noise=0.0, init_rate_noise=0.0, max_episode_steps=None)
IDS = ("unicycle/Ride-v1", "unicycle/RideCommands-v1", "unicycle/Path-v1")
TARGETS = {("single", "unicycle/RideCommands-v1"): 0.5,
           ("vector", "unicycle/RideCommands-v1"): 0.3,
           ("single", "unicycle/Path-v1"): 0.5, ("vector", "unicycle/Path-v1"): 0.3}


def timed(fn, inner):
    t = time.perf_counter()
    for _ in range(inner):
        fn()
    return (time.perf_counter() - t) / inner


def make(env_id, num_envs):
    import gymnasium as gym

    if num_envs is None:
        env = gym.make(env_id, **QUIET).unwrapped
        a = np.zeros(env.action_space.shape, np.float32)
    else:
        env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                           **QUIET)
        a = np.zeros((num_envs,) + env.single_action_space.shape, np.float32)
    env.reset(seed=0)
    return env, a


def measure(kind, num_envs, rounds, inner):
    envs = {i: make(i, num_envs) for i in IDS}
    times = {i: [] for i in IDS}
    for _ in range(rounds):
        for i, (env, a) in envs.items():
            times[i].append(timed(lambda env=env, a=a: env.step(a), inner))
    n = 1 if num_envs is None else num_envs
    base = np.array(times[IDS[0]])
    out = []
    for i in IDS:
        t = np.array(times[i])
        out.append({"kind": kind, "env": i, "num_envs": n, "us_per_step": 1e6 * float(
            np.median(t)), "env_steps_per_s": n / float(np.median(t)),
            "ratio_to_ride_v1": float(np.median(base / t)),
            "target": TARGETS.get((kind, i))})
    return out


def machine():
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith(
                "model name"))
    except (OSError, StopIteration):
        pass
    info = unicycle.build_info()
    return {"node": platform.node(), "cpu": cpu, "cores": os.cpu_count(),
            "isa": info["isa"], "python": platform.python_version(),
            "load": os.getloadavg()[0]}


def rows(quick=False):
    rounds = 5 if quick else 21
    return (measure("single", None, rounds, 200 if quick else 2000)
            + measure("vector", 256, rounds, 5 if quick else 40))


def describe(r):
    target = "" if r["target"] is None else f" (target >= {r['target']:g}x)"
    return (f"{r['kind']:6s} {r['env']:26s} n={r['num_envs']:4d}  {r['us_per_step']:9.2f} us "
            f"{r['env_steps_per_s']:12.0f} env-steps/s  {r['ratio_to_ride_v1']:.3f}x Ride-v1"
            f"{target}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    m = machine()
    print(f"machine {m['node']}: {m['cpu']}, {m['cores']} cores, ISA {m['isa']}, "
          f"load {m['load']:.1f}")
    res = rows(args.quick)
    for r in res:
        print(describe(r))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": m, "rows": res}, f, indent=1)


if __name__ == "__main__":
    main()
