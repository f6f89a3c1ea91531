"""Soak test: many env-steps with periodic resets; memory sampled all along.

    python scripts/soak.py --steps 100000000 [--envs 1024] [--target vec|batch|model]

`vec` (default) steps ``gymnasium.make_vec("unicycle/Balance-v0", num_envs=envs)`` with
random actions (autoreset on termination, plus a forced reset every --reset-every steps);
`batch` steps `unicycle.Batch` directly with random torques and a random reset mask;
`model` loops `Model.step` in Python (slow: for the single-env path, use fewer steps).

Samples, every --sample-every seconds: RSS (/proc/self/statm), Python-heap bytes traced by
`tracemalloc`, allocated blocks (`sys.getallocatedblocks`) and live objects (`gc`). Growth
is measured from the end of the warm-up (--warmup fraction of the run) to the end; the run
fails (exit 1) when RSS grows by more than --max-growth-mib (default 1 MiB) or any state
or observation is non-finite. Prints a table of samples and a one-line verdict.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time
import tracemalloc

import numpy as np

# run from a checkout without installing: the package next to this folder
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE


def sample(t0, steps):
    gc.collect()
    traced, _ = tracemalloc.get_traced_memory()
    return {"t": round(time.perf_counter() - t0, 1), "steps": steps, "rss": rss_bytes(),
            "traced": traced, "blocks": sys.getallocatedblocks(), "objects": len(gc.get_objects())}


def vec_runner(n, reset_every, rng):
    import gymnasium as gym

    import unicycle.envs  # noqa: F401 - registers the ids

    env = gym.make_vec("unicycle/Balance-v0", num_envs=n)
    env.reset(seed=int(rng.integers(1 << 31)))
    space = env.action_space
    low, high = np.broadcast_to(space.low, space.shape), np.broadcast_to(space.high, space.shape)
    k = [0]

    def chunk(calls):
        for _ in range(calls):
            act = rng.uniform(low, high).astype(space.dtype)
            obs, reward, _, _, _ = env.step(act)
            k[0] += 1
            if k[0] % reset_every == 0:
                obs, _ = env.reset()
        if not (np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))):
            raise FloatingPointError("non-finite observation or reward")
        return calls * n

    return chunk, env.close


def batch_runner(n, reset_every, rng):
    import unicycle

    b = unicycle.Batch(n, dt=1e-3, threads=None)
    u = np.zeros((n, b.nu))
    k = [0]

    def chunk(calls):
        for _ in range(calls):
            u[:] = rng.normal(scale=2.0, size=u.shape)
            k[0] += 1
            mask = (b.status != 0) | (rng.random(n) < 1.0 / reset_every)
            b.step(u, reset_mask=mask)
        if not np.all(np.isfinite(b.state)):
            raise FloatingPointError("non-finite state in the batch")
        return calls * n

    return chunk, lambda: None


def model_runner(n, reset_every, rng):
    import unicycle

    m = unicycle.Model()
    q0 = m.assemble(alpha=0.01, beta=0.01, gamma=0.01)
    state = [q0, np.zeros(11)]
    k = [0]

    def chunk(calls):
        q, qd = state
        for _ in range(calls):
            Q = m.actuate(rng.normal(scale=1.0, size=4), "pattern2")
            try:
                q, qd = m.step(q, qd, Q, 1e-3)
            except FloatingPointError:
                q, qd = q0, np.zeros(11)
            k[0] += 1
            if k[0] % reset_every == 0 or abs(q[4]) > 1.0 or abs(q[5]) > 1.0:
                q, qd = q0, np.zeros(11)
        state[:] = [q, qd]
        return calls

    return chunk, lambda: None


RUNNERS = {"vec": vec_runner, "batch": batch_runner, "model": model_runner}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=float, default=1e8, help="env-steps in total")
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--target", choices=sorted(RUNNERS), default="vec")
    ap.add_argument("--reset-every", type=int, default=2000, help="calls between resets")
    ap.add_argument("--sample-every", type=float, default=10.0, help="seconds")
    ap.add_argument("--warmup", type=float, default=0.1, help="fraction of the run")
    ap.add_argument("--max-growth-mib", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="write the samples and verdict here")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    n = 1 if args.target == "model" else args.envs
    chunk, close = RUNNERS[args.target](n, args.reset_every, rng)
    total = int(args.steps)
    calls_per_chunk = max(1, min(1000, 200_000 // n))
    tracemalloc.start()
    t0 = time.perf_counter()
    samples, steps, warm = [sample(t0, 0)], 0, None
    last = time.perf_counter()
    print(f"soak: {total:.3g} env-steps, target {args.target}, {n} envs", flush=True)
    print(f"{'t s':>8} {'env-steps':>12} {'RSS MiB':>9} {'traced KiB':>11} {'blocks':>9} "
          f"{'objects':>9}", flush=True)
    try:
        while steps < total:
            steps += chunk(calls_per_chunk)
            if warm is None and steps >= args.warmup * total:
                warm = sample(t0, steps)
                samples.append(warm)
            if time.perf_counter() - last >= args.sample_every or steps >= total:
                last = time.perf_counter()
                s = sample(t0, steps)
                samples.append(s)
                print(f"{s['t']:8.1f} {s['steps']:12d} {s['rss'] / 2**20:9.2f} "
                      f"{s['traced'] / 1024:11.1f} {s['blocks']:9d} {s['objects']:9d}",
                      flush=True)
    finally:
        close()
    end = samples[-1]
    warm = warm or samples[0]
    growth = {"rss_mib": (end["rss"] - warm["rss"]) / 2**20,
              "traced_kib": (end["traced"] - warm["traced"]) / 1024,
              "blocks": end["blocks"] - warm["blocks"], "objects": end["objects"] - warm["objects"]}
    elapsed = end["t"]
    ok = growth["rss_mib"] <= args.max_growth_mib
    verdict = (f"soak: {'PASS' if ok else 'FAIL'}: {steps:.4g} env-steps in {elapsed:.0f} s "
               f"({steps / max(elapsed, 1e-9):.3g}/s); after warm-up RSS "
               f"{growth['rss_mib']:+.3f} MiB, traced {growth['traced_kib']:+.1f} KiB, "
               f"blocks {growth['blocks']:+d}, objects {growth['objects']:+d}")
    print(verdict)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "samples": samples, "growth": growth, "ok": ok,
                       "verdict": verdict}, f, indent=1)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
