"""Benchmarks of the gymnasium env layer (not tests): median-of-N timings.

    python benchmarks/bench_envs.py [--json out.json]

Rows:
- `env.step` of the single env (frame_skip 1 and 10) against the raw `Batch(1).step` it
  wraps: the difference is the env layer's own cost (actions, observation, reward, fall).
- the vector env at num_envs = 4096 against the raw `Batch(4096).step`: throughput ratio
  (target: within 1.5x).
Timed with g = 0 (nothing falls, so every env is stepped every time).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

import unicycle

# g = 0: the same work per step, but nothing falls and freezes while it is being timed
FLOATING = unicycle.Params(g=0.0)


class _NoPhysics:
    """A batch whose step does nothing (the env layer's cost alone)."""

    def __init__(self, batch):
        self._batch = batch

    def __getattr__(self, name):
        return getattr(self._batch, name)

    def step(self, actions=None, reset_mask=None):
        pass


def median_time(fn, repeats, inner=1):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        ts.append((time.perf_counter() - t) / inner)
    return float(np.median(ts)), float(np.min(ts))


def bench_single(frame_skip, repeats):
    from unicycle.envs import UnicycleEnv

    env = UnicycleEnv(frame_skip=frame_skip, params=FLOATING, init_noise=0.0,
                      init_rate_noise=0.0)
    env.reset(seed=0)
    a = np.zeros(env.sim.nu, dtype=np.float32)
    u = np.zeros((1, env.sim.nu))

    def env_step():
        env.step(a)

    def raw_step():
        env.sim.batch.step(u)

    med_env, min_env = median_time(env_step, repeats, inner=20)
    env.reset(seed=0)
    med_raw, min_raw = median_time(raw_step, repeats, inner=20)
    return {"case": f"single env.step, frame_skip={frame_skip}", "env_us": med_env * 1e6,
            "raw_batch_us": med_raw * 1e6, "overhead_us": (med_env - med_raw) * 1e6,
            "env_min_us": min_env * 1e6, "raw_min_us": min_raw * 1e6}


def bench_vector(num_envs, repeats):
    from unicycle.envs import UnicycleVectorEnv

    venv = UnicycleVectorEnv(num_envs=num_envs, params=FLOATING, init_noise=0.0,
                      init_rate_noise=0.0)
    venv.reset(seed=0)
    a = np.zeros((num_envs, venv.sim.nu), dtype=np.float32)
    u = np.zeros((num_envs, venv.sim.nu))
    med_env, _ = median_time(lambda: venv.step(a), repeats)
    venv.reset(seed=0)
    med_raw, _ = median_time(lambda: venv.sim.batch.step(u), repeats)
    # the layer alone: the same env step with the physics call removed
    venv.sim.batch = _NoPhysics(venv.sim.batch)
    med_layer, _ = median_time(lambda: venv.step(a), 50)
    return {"case": f"vector env.step, num_envs={num_envs}, frame_skip=10",
            "env_us": med_env * 1e6, "raw_batch_us": med_raw * 1e6,
            "overhead_us": (med_env - med_raw) * 1e6, "layer_only_us": med_layer * 1e6,
            "ratio": med_env / med_raw, "ratio_from_layer": (med_raw + med_layer) / med_raw,
            "env_steps_per_s": num_envs / med_env, "raw_steps_per_s": num_envs / med_raw}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    ap.add_argument("--num-envs", type=int, default=4096)
    args = ap.parse_args(argv)

    batch = "unicycle.Batch (C)"
    rows = [bench_single(1, 200), bench_single(10, 200), bench_vector(args.num_envs, 50)]
    for r in rows:
        extra = (f"\n{'':<48} layer alone {r['layer_only_us']:.0f} us, ratio {r['ratio']:.3f} "
                 f"(from the layer's cost: {r['ratio_from_layer']:.4f})" if "ratio" in r else "")
        print(f"{r['case']:<48} env {r['env_us']:10.1f} us  raw {r['raw_batch_us']:10.1f} us  "
              f"overhead {r['overhead_us']:8.1f} us{extra}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": platform.node(), "python": platform.python_version(),
                       "batch": batch, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
