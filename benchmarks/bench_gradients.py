"""Benchmark of the differentiable step (not a test): reverse mode against the forward step,
all in one run, interleaved rounds (the machine's load hits every row alike), medians.

    python -m benchmarks.bench_gradients [--n 4096] [--threads 2] [--rounds 15] [--json F]
                                         [--forward] [--torch-threads K]

Rows, per env (us = call time / n; CPU: the process's CPU time, all its threads, which a
loaded machine's preemption does not inflate), PATTERN 2, dt = 0.01, 1 substep, n envs at random
moderate states:
- step: `Batch.step` (the forward batch step, the reference of every ratio);
- vjp: `Batch.step_vjp` (the C reverse mode: gs, gu of one cotangent per env);
- jacobians: `Batch.step_jacobians` (forward mode, the 10 + nu tangents; for comparison);
- torch forward: `unicycle.torch.step` (the 12-state in, the 12-state out: the assembly, the
  batch step, the selection), on inputs that need no gradient (no graph recorded); torch
  forward, graph: the same with x requiring a gradient (the autograd node recorded, no
  backward); torch forward + backward: the same and `.backward` (C VJP);
- jax forward, jax grad: `unicycle.jax.step` jitted, and `jax.grad` of sum(step) jitted
  (skipped without jax);
  --forward times only the forward rows (step, the two torch forwards, jax forward);
  --torch-threads K sets torch.set_num_threads(K) (default 1, see docs/gradients.md; 0 leaves
  torch's own default, one intra-op thread per core);
- rollout: a 100-step open-loop rollout and its gradient on (n_roll envs): jax jitted
  lax.scan against the same loop step by step from Python with torch.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import unicycle


def timer(fn, setup=None):
    """a function timing one call of fn: (wall, CPU time of the process's threads)"""
    def once():
        if setup is not None:
            setup()
        t, c = time.perf_counter(), time.process_time()
        fn()
        return time.perf_counter() - t, time.process_time() - c
    return once


def rollouts(a, rng, x0, jax, jnp, uj):
    """{row: timer}: a 100-step open-loop rollout and its gradient on a few envs, jitted
    lax.scan against the same loop stepped from Python with torch"""
    nr, T = a.rollout_envs, 100
    s_r = unicycle.linearize.diff_state(x0[:nr])
    us = rng.normal(0, 0.3, (T, nr, 4))

    def cost(s, us):
        def body(x, u):
            x = uj.step(x, u)
            return x, jnp.sum(x[:, 4] ** 2)
        xT, c = jax.lax.scan(body, s, us)
        return jnp.sum(c) + jnp.sum(xT[:, 3] ** 2)
    vg = jax.jit(jax.value_and_grad(cost, argnums=1))
    jax.block_until_ready(vg(s_r, us))
    rollout_rows = {"rollout+grad jax (jit, scan)": timer(
        lambda: jax.block_until_ready(vg(s_r, us)))}
    try:
        import torch

        import unicycle.torch as ut

        def torch_rollout():
            u_t = torch.tensor(us, requires_grad=True)
            x = torch.from_numpy(s_r)
            c = 0
            for k in range(T):
                x = ut.step(x, u_t[k])
                c = c + (x[:, 4] ** 2).sum()
            (c + (x[:, 3] ** 2).sum()).backward()
        rollout_rows["rollout+grad torch (Python loop)"] = timer(torch_rollout)
    except ImportError:
        pass
    return rollout_rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--rollout-envs", type=int, default=64)
    ap.add_argument("--json")
    ap.add_argument("--forward", action="store_true", help="only the forward rows")
    ap.add_argument("--torch-threads", type=int, default=1)
    a = ap.parse_args(argv)
    n = a.n
    rng = np.random.default_rng(0)
    b = unicycle.Batch(n, dt=0.01, threads=a.threads, tilt_limit=(np.inf, np.inf))
    f = rng.normal(0, 1, (n, 10)) * [1, 0.3, 0.05, 0.05, 1, 2, 0.5, 0.5, 0.5, 1]
    x0 = b.assemble(None, f)
    u = rng.normal(0, 1, (n, 4))
    g = rng.normal(0, 1, (n, 12))
    b.reset(None, x0)

    def reset():
        b.reset(None, x0)

    rows = {"step": timer(lambda: b.step(u), reset)}
    rollout_rows = {}
    if not a.forward:
        rows["vjp"] = timer(lambda: b.step_vjp(u, g), reset)
        rows["jacobians"] = timer(lambda: b.step_jacobians(u), reset)
    try:
        import torch

        import unicycle.torch as ut
        from unicycle import _diffstep
        # torch's intra-op threads spin after each op and take the cores from the
        # simulator's workers (docs/gradients.md): the simulator's work is in its threads
        if a.torch_threads > 0:
            torch.set_num_threads(a.torch_threads)
        _diffstep.batch_for(n, 0.01, "pattern2", 1).threads = a.threads
        s = torch.from_numpy(unicycle.linearize.diff_state(x0))
        ut_ = torch.from_numpy(u)
        gt = torch.from_numpy(g)
        rows["torch forward"] = timer(lambda: ut.step(s, ut_))
        s_grad = s.clone().requires_grad_(True)
        rows["torch forward, graph"] = timer(lambda: ut.step(s_grad, ut_))

        def fb():
            st = s.clone().requires_grad_(True)
            ut.step(st, ut_).backward(gt)
        if not a.forward:
            rows["torch forward+backward"] = timer(fb)
    except ImportError:
        pass
    try:
        import jax
        import jax.numpy as jnp

        import unicycle.jax as uj
        jax.config.update("jax_enable_x64", True)
        sj, uj_ = jnp.asarray(unicycle.linearize.diff_state(x0)), jnp.asarray(u)
        fwd = jax.jit(lambda s, u: uj.step(s, u, threads=a.threads))
        gj = jnp.asarray(g)
        grd = jax.jit(jax.grad(lambda s, u: jnp.sum(uj.step(s, u, threads=a.threads) * gj),
                               argnums=(0, 1)))
        fwd(sj, uj_).block_until_ready()
        rows["jax forward"] = timer(lambda: fwd(sj, uj_).block_until_ready())
        if not a.forward:
            jax.block_until_ready(grd(sj, uj_))
            rows["jax forward+backward"] = timer(lambda: jax.block_until_ready(grd(sj, uj_)))
            rollout_rows = rollouts(a, rng, x0, jax, jnp, uj)
    except ImportError:
        pass
    rows.update(rollout_rows)
    times = {k: [] for k in rows}
    for _ in range(a.rounds):
        for k, fn in rows.items():
            times[k].append(fn())
    med = {k: statistics.median(w for w, _ in v) for k, v in times.items()}
    cpu = {k: statistics.median(c for _, c in v) for k, v in times.items()}
    out = {"n": n, "threads": a.threads, "rounds": a.rounds, "isa": unicycle.build_info()["isa"],
           "torch_threads": a.torch_threads,
           "us_per_env": {k: 1e6 * v / n for k, v in med.items()},
           "ratio_to_step": {k: v / med["step"] for k, v in med.items()},
           "cpu_us_per_env": {k: 1e6 * v / n for k, v in cpu.items()},
           "cpu_ratio_to_step": {k: v / cpu["step"] for k, v in cpu.items()}}
    print(f"n = {n}, {a.threads} threads, {out['isa']} lanes, torch threads "
          f"{a.torch_threads or 'default'}, medians of {a.rounds} interleaved rounds")
    for k in rows:
        if k in rollout_rows:
            continue
        print(f"  {k:24s} {out['us_per_env'][k]:8.3f} us/env   "
              f"{out['ratio_to_step'][k]:6.2f} x step    CPU {out['cpu_us_per_env'][k]:7.3f}"
              f" us/env {out['cpu_ratio_to_step'][k]:6.2f} x step")
    if rollout_rows:
        out["rollout_ms"] = {k: 1e3 * med[k] for k in rollout_rows}
        print(f"100-step rollout + gradient, {a.rollout_envs} envs:")
        for k in rollout_rows:
            print(f"  {k:34s} {out['rollout_ms'][k]:8.2f} ms")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return out


if __name__ == "__main__":
    main()
