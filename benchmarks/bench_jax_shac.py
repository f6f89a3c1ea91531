"""Benchmark of the JAX SHAC learner's throughput (not a test): env-steps per second of one
jitted iteration (`unicycle.learn.jax_shac.JaxSHAC.iteration`: the window's rollout, its
gradient through every C step, the actor's and the critic's updates) and of its parts,
against `Batch(4096, threads).step`'s forward env-steps per second in the same run
(interleaved rounds, medians).

    python -m benchmarks.bench_jax_shac [--id unicycle/Balance-v1] [--n 256 2048]
                                        [--threads 2] [--rounds 5]

Rows per n: the rollout alone (forward), the rollout and its actor gradient, the whole
iteration; each as env-steps/s (n x the window's 32 steps per call) and as a fraction of the
engine's forward.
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
    a = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import unicycle
    from unicycle.learn.jax_shac import JaxSHAC
    from unicycle.learn.shac import SHACConfig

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
        L = JaxSHAC(a.id, n=n, config=SHACConfig(seed=0), total_iters=100, threads=a.threads)
        ts = L.init()
        parts = {"rollout": jax.jit(lambda ts, L=L: L._rollout(ts.actor, ts)[0]),
                 "rollout+grad": jax.jit(lambda ts, L=L: jax.grad(
                     L._rollout, has_aux=True)(ts.actor, ts)[0]),
                 "iteration": lambda ts, L=L: L.iteration(ts)[0]}
        for name, f in parts.items():
            jax.block_until_ready(f(ts))

            def rate(f=f, ts=ts, k=n * L.cfg.horizon):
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
          "of the engine's forward)")
    for k, v in med.items():
        print(f"  {k:28s} {v:12,.0f}  {v / ref:6.1%}")


if __name__ == "__main__":
    main()
