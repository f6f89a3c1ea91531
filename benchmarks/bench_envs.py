"""Benchmarks of the gymnasium env layer (not tests): median-of-N timings.

    python -m benchmarks.bench_envs [--json out.json]

Rows:
- `env.step` of the single env at the default control step (dt = 10 ms, frame_skip 1: one
  RKG step), called directly and through `gymnasium.make` (its TimeLimit, OrderEnforcing and
  PassiveEnvChecker wrappers), against the raw `Batch(1).step` it wraps: the difference is
  the env layer's cost (action checks and clipping, observation, reward, fall, info), which
  is one call into C (`_core.Task.step_single_env`, which is the env's `step` itself). Target:
  env.step <= 2 us through `gymnasium.make`.
- `reset()` of the single env (no seed: a new episode's reset, drawn and assembled in C by
  `_core.Task.reset`), directly and through `gymnasium.make`, and `reset(seed=...)`, which
  adds gymnasium's seeding (a new `SeedSequence` and `PCG64`). Target: reset <= 5 us.
- the same at dt = 1 ms, frame_skip 10 (ten RKG steps per env step).
- the vector env at num_envs = 4096 against the raw `Batch(4096).step`: throughput ratio
  (target: within 1.1x), and the layer alone (the same env step with every env frozen, so
  the batch skips the physics and only the layer runs).
- the vector env while envs keep falling and autoresetting, against the raw batch.
Timed with g = 0 (nothing falls, so every env is stepped every time), except the last row.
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
QUIET = dict(params=FLOATING, init_noise=0.0, init_rate_noise=0.0)


def median_time(fn, repeats, inner=1):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        ts.append((time.perf_counter() - t) / inner)
    return float(np.median(ts)), float(np.min(ts))


def bench_single(frame_skip, repeats, dt=None):
    import gymnasium as gym

    from unicycle.envs import UnicycleEnv

    dt = 0.01 / frame_skip if dt is None else dt
    env = UnicycleEnv(frame_skip=frame_skip, dt=dt, **QUIET)
    made = gym.make("unicycle/Balance-v0", frame_skip=frame_skip, dt=dt,
                    max_episode_steps=10**9, **QUIET)
    env.reset(seed=0)
    made.reset(seed=0)
    a = np.zeros(env.sim.nu, dtype=np.float32)
    u = np.zeros((1, env.sim.nu))
    batch = env.sim.batch
    med_env, min_env = median_time(lambda: env.step(a), repeats, inner=50)
    med_made, min_made = median_time(lambda: made.step(a), repeats, inner=50)
    med_raw, min_raw = median_time(lambda: batch.step(u), repeats, inner=50)
    return {"case": f"single env.step, dt={dt:g}, frame_skip={frame_skip}",
            "env_us": med_env * 1e6, "made_us": med_made * 1e6, "raw_batch_us": med_raw * 1e6,
            "overhead_us": (med_env - med_raw) * 1e6, "env_min_us": min_env * 1e6,
            "raw_min_us": min_raw * 1e6, "made_min_us": min_made * 1e6}


def bench_reset(repeats):
    import gymnasium as gym

    from unicycle.envs import UnicycleEnv

    env = UnicycleEnv()
    made = gym.make("unicycle/Balance-v0")
    env.reset(seed=0)
    made.reset(seed=0)
    med_env, min_env = median_time(env.reset, repeats, inner=50)
    med_made, min_made = median_time(made.reset, repeats, inner=50)
    seeds = iter(range(10**9))
    med_seed, _ = median_time(lambda: env.reset(seed=next(seeds)), repeats, inner=50)
    med_kernel, _ = median_time(lambda: env.sim.task_kernel.reset(env.sim.rngs), repeats,
                                inner=50)
    return {"case": "single reset()", "env_us": med_env * 1e6, "made_us": med_made * 1e6,
            "seeded_us": med_seed * 1e6, "kernel_us": med_kernel * 1e6,
            "env_min_us": min_env * 1e6, "made_min_us": min_made * 1e6}


def bench_vector(num_envs, repeats):
    from gymnasium.vector import AutoresetMode

    from unicycle.envs import UnicycleVectorEnv

    venv = UnicycleVectorEnv(num_envs=num_envs, **QUIET)
    venv.reset(seed=0)
    a = np.zeros((num_envs, venv.sim.nu), dtype=np.float32)
    u = np.zeros((num_envs, venv.sim.nu))
    med_env, _ = median_time(lambda: venv.step(a), repeats)
    venv.reset(seed=0)
    med_raw, _ = median_time(lambda: venv.sim.batch.step(u), repeats)
    # the same, alternating: a round of env steps, then a round of raw steps, and the median
    # of the rounds' ratios (a drift of the machine between the two loops above cancels)
    ratios = []
    for _ in range(repeats):
        t_env, _ = median_time(lambda: venv.step(a), 1, inner=4)
        t_raw, _ = median_time(lambda: venv.sim.batch.step(u), 1, inner=4)
        ratios.append(t_env / t_raw)
    # the layer alone: every env frozen (status != 0), so the batch skips their physics
    frozen = UnicycleVectorEnv(num_envs=num_envs, autoreset_mode=AutoresetMode.DISABLED,
                               **QUIET)
    frozen.reset(seed=0)
    frozen.sim.batch.status[:] = 1
    med_layer, _ = median_time(lambda: frozen.step(a), max(repeats, 50))
    fs = venv.sim.frame_skip
    return {"case": f"vector env.step, num_envs={num_envs}, frame_skip={fs}",
            "env_us": med_env * 1e6, "raw_batch_us": med_raw * 1e6,
            "overhead_us": (med_env - med_raw) * 1e6, "layer_only_us": med_layer * 1e6,
            "ratio": med_env / med_raw, "ratio_from_layer": (med_raw + med_layer) / med_raw,
            "ratio_same_round": float(np.median(ratios)),
            "env_steps_per_s": num_envs / med_env, "raw_steps_per_s": num_envs / med_raw}


def bench_vector_falling(num_envs, repeats):
    """The vector env while envs keep falling and autoresetting (gravity on, random torques
    at 30 % of the limits: about 2 % of the envs end every step), against the raw batch."""
    from unicycle.envs import UnicycleVectorEnv

    venv = UnicycleVectorEnv(num_envs=num_envs)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [(0.3 * rng.uniform(-1, 1, (num_envs, venv.sim.nu)) * venv.sim.torque_limit)
            .astype(np.float32) for _ in range(8)]
    for k in range(60):  # past the first wave of falls: a steady rate of resets
        venv.step(acts[k % 8])
    done = [0]
    k = [0]

    def step():
        _, _, term, trunc, _ = venv.step(acts[k[0] % 8])
        k[0] += 1
        done[0] += int((term | trunc).sum())

    med_env, _ = median_time(step, repeats)
    raw = unicycle.Batch(num_envs, dt=venv.sim.control_dt, substeps=venv.sim.frame_skip)
    u = np.zeros((num_envs, venv.sim.nu))
    med_raw, _ = median_time(lambda: raw.step(u), repeats)
    return {"case": f"vector env.step, num_envs={num_envs}, falling", "env_us": med_env * 1e6,
            "raw_batch_us": med_raw * 1e6, "overhead_us": (med_env - med_raw) * 1e6,
            "ratio": med_env / med_raw, "ends_per_step": done[0] / k[0],
            "env_steps_per_s": num_envs / med_env, "raw_steps_per_s": num_envs / med_raw}


def rows(quick=False):
    r = 50 if quick else 200
    return [bench_single(1, r), bench_single(10, r), bench_reset(r),
            bench_vector(1024 if quick else 4096, 10 if quick else 50),
            bench_vector_falling(1024 if quick else 4096, 10 if quick else 50)]


def describe(r):
    if "seeded_us" in r:
        return (f"{r['case']:<46} reset {r['env_us']:6.2f} us (through gymnasium.make "
                f"{r['made_us']:.2f} us; with a seed {r['seeded_us']:.2f} us), of which the C "
                f"draws and assembly {r['kernel_us']:.2f} us")
    if "ends_per_step" in r:
        return (f"{r['case']:<46} env.step {r['env_us']:9.1f} us, raw batch step "
                f"{r['raw_batch_us']:9.1f} us, ratio {r['ratio']:.3f} "
                f"({r['ends_per_step']:.0f} episodes end per step)")
    if "ratio" in r:
        return (f"{r['case']:<46} env.step {r['env_us']:9.1f} us, raw batch step "
                f"{r['raw_batch_us']:9.1f} us, ratio {r['ratio']:.3f} "
                f"({r['env_steps_per_s']:,.0f} env-steps/s); same-round ratio "
                f"{r['ratio_same_round']:.3f}; layer alone {r['layer_only_us']:.0f} us")
    return (f"{r['case']:<46} env.step {r['env_us']:6.2f} us (through gymnasium.make "
            f"{r['made_us']:.2f} us), raw batch step {r['raw_batch_us']:6.2f} us: layer "
            f"{r['overhead_us']:.2f} us; fastest rounds {r['env_min_us']:.2f} / "
            f"{r['made_min_us']:.2f} / {r['raw_min_us']:.2f} us")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    res = rows(args.quick)
    for r in res:
        print(describe(r))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": platform.node(), "python": platform.python_version(),
                       "rows": res}, f, indent=1)


if __name__ == "__main__":
    main()
