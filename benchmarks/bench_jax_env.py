"""Benchmark of the functional JAX env (not a test): a jitted `lax.scan` rollout of n envs of
`unicycle.jax.make(id)` under `jax.vmap` against `Batch(n, threads).step` and the gymnasium
kernel's `EnvBatch.step` (the C task step), per env-step, interleaved rounds (the machine's
load hits every row alike), medians, ratios to `Batch.step` of the same run.

    python -m benchmarks.bench_jax_env [--id unicycle/Ride-v1 [unicycle/Path-v1 ...]]
                                       [--n 4096] [--threads 2] [--steps 100] [--rounds 9]
                                       [--json F]

Rows (us per env-step; the same control step: dt = 0.01, one substep, PATTERN 2):
- Batch.step: the batch step alone, zero torques, healthy envs (the engine's forward);
- EnvBatch.step: the gymnasium vector env's kernel (torques, step, obs, reward, flags);
- jax env scan: `steps` steps of `jax.vmap(env.step)` in one jitted `lax.scan`, actions from
  a fixed small linear feedback on the observation, one call (an env that falls is stepped
  on: the differentiable step has no tilt limit, so every env costs a whole step);
- jax env scan + auto-reset: the same through `unicycle.jax.AutoReset`;
- jax env scan grad: `jax.grad` of the rollout's return with respect to the feedback gain
  (every step's C VJP, the task's reverse mode), one call.
With several ids, each id's rows (Batch.step once, the ids' rows "ID: row"), all in the same
interleaved rounds, so the ids compare within one run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--id", nargs="+", default=["unicycle/Ride-v1"])
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--no-grad", action="store_true", help="skip the gradient row")
    ap.add_argument("--json")
    a = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    import unicycle
    import unicycle.jax as uj
    from unicycle.envs.env_batch import EnvBatch

    n, T = a.n, a.steps
    first = uj.make(a.id[0])
    b = unicycle.Batch(n, dt=first.dt, substeps=first.substeps, actuation=first.actuation,
                       threads=a.threads)
    u0 = np.zeros((n, b.nu))

    def per_step(fn, steps):
        def once():
            t = time.perf_counter()
            fn()
            return (time.perf_counter() - t) / (steps * n) * 1e6
        return once

    def batch_steps():
        for _ in range(10):
            b.step(u0)
        b.reset()

    rows, scans = {"Batch.step": per_step(batch_steps, 10)}, {}
    for env_id in a.id:
        env = uj.make(env_id, threads=a.threads)
        auto = uj.AutoReset(env)
        eb = EnvBatch(n, task=env.task, normalized_actions=True, threads=a.threads)
        eb.reset_all()
        act0 = np.zeros((n, env.action_size))
        # a fixed feedback on the observation, small
        gain = 0.05 * np.random.default_rng(0).standard_normal((env.action_size, env.nobs))

        def rollout(e, T=T):
            def run(state, K):
                def body(s, _):
                    a_ = jnp.tanh(s.obs.astype(jnp.float64) @ K.T)
                    s = jax.vmap(e.step)(s, a_)
                    return s, s.reward
                s, r = jax.lax.scan(body, state, None, length=T)
                return s, jnp.sum(r)
            return run

        keys = jax.random.split(jax.random.PRNGKey(0), n)
        s0 = jax.jit(jax.vmap(env.reset))(keys)
        sa = jax.jit(jax.vmap(auto.reset))(keys)
        Kj = jnp.asarray(gain)
        scan = jax.jit(rollout(env))
        scan_auto = jax.jit(rollout(auto))
        grad = jax.jit(jax.grad(lambda K, s0=s0, env=env: rollout(env)(s0, K)[1]))
        jax.block_until_ready(scan(s0, Kj))
        jax.block_until_ready(scan_auto(sa, Kj))
        if not a.no_grad:
            jax.block_until_ready(grad(Kj))

        def env_steps(eb=eb, act0=act0):
            for _ in range(10):
                eb.step(act0)
            eb.reset_all()

        pre = f"{env_id}: " if len(a.id) > 1 else ""
        rows[pre + "EnvBatch.step"] = per_step(env_steps, 10)
        rows[pre + "jax env scan"] = per_step(
            lambda scan=scan, s0=s0, Kj=Kj: jax.block_until_ready(scan(s0, Kj)), T)
        rows[pre + "jax env scan + auto-reset"] = per_step(
            lambda f=scan_auto, sa=sa, Kj=Kj: jax.block_until_ready(f(sa, Kj)), T)
        if not a.no_grad:
            rows[pre + "jax env scan grad"] = per_step(
                lambda g=grad, Kj=Kj: jax.block_until_ready(g(Kj)), T)
        scans[env_id] = (scan, s0, Kj)
    times = {k: [] for k in rows}
    for _ in range(a.rounds):
        for k, fn in rows.items():
            times[k].append(fn())
    med = {k: statistics.median(v) for k, v in times.items()}
    ref = med["Batch.step"]
    print(f"{', '.join(a.id)}, n = {n}, threads = {a.threads}, {T}-step scans, {a.rounds} "
          f"rounds (medians, us per env-step; ratio to Batch.step)")
    for k, v in med.items():
        print(f"  {k:48s} {v:8.3f} us  {v / ref:6.2f}x")
    for env_id, (scan, s0, Kj) in scans.items():
        s, _ = scan(s0, Kj)
        print(f"  ({env_id}: the scan's envs not done at its end: "
              f"{int((np.asarray(s.done) == 0).sum())}/{n})")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"id": a.id, "n": n, "threads": a.threads, "steps": T,
                       "median_us": med, "ratio": {k: v / ref for k, v in med.items()}}, f,
                      indent=1)


if __name__ == "__main__":
    main()
