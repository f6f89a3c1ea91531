"""Benchmark of the JAX SHAC learner's throughput (not a test): env-steps per second of one
jitted iteration (`unicycle.learn.jax_shac.JaxSHAC.iteration`: the window's rollout, its
gradient through every C step, the actor's and the critic's updates) and of its parts,
against `Batch(4096, threads).step`'s forward env-steps per second in the same run
(interleaved rounds, medians).

    python -m benchmarks.bench_jax_shac [--id unicycle/Balance-v1] [--n 256 2048]
                                        [--threads 2] [--rounds 5] [--critic-epochs 4]
                                        [--critic-batch 2048] [--float64] [--ppo]

Rows per n: the C step and its VJP alone through the window (`lax.scan` of
`unicycle.jax._step` and its reverse mode: the floor of any learner that differentiates
every step), the rollout alone (forward), the rollout and its actor gradient, the whole
iteration (the critic's fit `--critic-epochs` x 4 minibatches of `--critic-batch` samples;
`--critic-batch 0`: the window's samples in 4, SHACConfig's 8 x 4 unless --critic-epochs);
with `--ppo` PPO's whole iteration (`unicycle.learn.jax_ppo`, PPOConfig's defaults); each as
env-steps/s (n x the window's 32 steps per call) and as a fraction of the engine's forward.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--id", default="unicycle/Balance-v1")
    ap.add_argument("--n", type=int, nargs="+", default=[256, 2048])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--critic-epochs", type=int, default=4)
    ap.add_argument("--critic-batch", type=int, default=2048)
    ap.add_argument("--float64", action="store_true", help="float64 networks")
    ap.add_argument("--ppo", action="store_true")
    a = ap.parse_args(argv)

    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    import unicycle
    from unicycle import jax as uj
    from unicycle.learn.jax_ppo import JaxPPO
    from unicycle.learn.jax_shac import JaxSHAC, SHACConfig

    b = unicycle.Batch(4096, dt=0.01, threads=a.threads)
    u0 = np.zeros((4096, b.nu))

    def engine():
        t = time.perf_counter()
        for _ in range(10):
            b.step(u0)
        b.reset()
        return 10 * 4096 / (time.perf_counter() - t)

    rows = {"Batch(4096).step": engine}
    for n in a.n:
        cfg = SHACConfig(seed=0, critic_epochs=a.critic_epochs or 8)
        L = JaxSHAC(a.id, n=n, config=cfg, total_iters=100, threads=a.threads,
                    critic_batch=a.critic_batch or None,
                    dtype=jnp.float64 if a.float64 else jnp.float32)
        ts = L.init()
        opts, h = L.env._step_opts, L.cfg.horizon

        def physics(ts, opts=opts, h=h, nu=L.env.nu):
            x, p = ts.env.pipeline_state.x, ts.env.pipeline_state.params

            def window(x, u):
                def body(x, _):
                    return uj._step(x, u, p, opts)[0], None
                return jax.lax.scan(body, x, None, length=h)[0].sum()
            return jax.grad(window, argnums=(0, 1))(x, jnp.zeros((x.shape[0], nu)))
        parts = {"step+VJP alone": (jax.jit(physics), ts),
                 "rollout": (jax.jit(lambda ts, L=L: L._rollout(ts.actor, ts)[0]), ts),
                 "rollout+grad": (jax.jit(lambda ts, L=L: jax.grad(
                     L._rollout, has_aux=True)(ts.actor, ts)[0]), ts),
                 "iteration": (lambda ts, L=L: L.iteration(ts)[0], ts)}
        if a.ppo:
            P = JaxPPO(a.id, n=n, total_iters=100, threads=a.threads)
            parts["PPO iteration"] = (lambda ts, P=P: P.iteration(ts)[0], P.init())
        for name, (f, ts) in parts.items():
            jax.block_until_ready(f(ts))

            def rate(f=f, ts=ts, k=n * h):
                t = time.perf_counter()
                jax.block_until_ready(f(ts))
                return k / (time.perf_counter() - t)
            rows[f"n = {n} {name}"] = rate
    got = {k: [] for k in rows}
    for _ in range(a.rounds):
        for k, fn in rows.items():
            got[k].append(fn())
    med = {k: statistics.median(v) for k, v in got.items()}
    ref = med["Batch(4096).step"]
    print(f"{a.id}, threads = {a.threads}, {a.rounds} rounds (medians, env-steps/s; fraction "
          f"of the engine's forward); networks {'float64' if a.float64 else 'float32'}, "
          f"critic {a.critic_epochs or 8} epochs x 4 minibatches of "
          f"{a.critic_batch or 'n h / 4'}")
    for k, v in med.items():
        print(f"  {k:28s} {v:12,.0f}  {v / ref:6.1%}")


if __name__ == "__main__":
    main()
