"""The compilations of a training run side by side, before its first iteration.

A run of `python -m unicycle.learn train` compiles three kinds of XLA programs: the first
state (`_init`: the resets and the networks' draws), one iteration per window length, and
the held-out evaluation. Compiled one after another as the loop first calls them, they are
most of a short run's wall time (Balance-v1 from a cold cache: about 7 of its 11 s); XLA
compiles without Python's lock, so on a machine of two cores or more they compile at the
same time here. What runs is what `jax.jit` would have compiled (the same lowered programs,
the same persistent compilation cache), so a run's bits do not change."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import jax

__all__ = ["precompile"]


def precompile(learner, seed, windows, eval_key=None, eval_n=100):
    """Compiles `learner`'s first state of `seed`, its iterations of the window lengths
    `windows` and (with `eval_key`) its evaluation of `eval_n` episodes, at the same time
    on up to as many threads as there are CPUs, and puts them where `init`,
    `iteration_for` and `evaluate` look for them (`learner` is a `JaxSHAC` or `JaxPPO`)."""
    key = jax.random.PRNGKey(seed)
    # lowering traces Python: one after the other, with the lock
    init = jax.jit(learner._init).lower(key)
    state = init.out_info
    lowered = {("init",): init}
    for h in sorted({int(h) for h in windows}):
        lowered["iteration", h] = learner.iteration_for(h).lower(state)
    if eval_key is not None:
        lowered[("evaluation",)] = learner.evaluation_for(eval_n).lower(state, eval_key)
    workers = max(1, min(len(lowered), os.cpu_count() or 1))
    with ThreadPoolExecutor(workers) as pool:
        futures = {k: pool.submit(lo.compile) for k, lo in lowered.items()}
        compiled = {k: f.result() for k, f in futures.items()}
    learner._init_jit = compiled["init",]
    for k, c in compiled.items():
        if k[0] != "iteration":
            continue
        if hasattr(learner, "_jitted"):  # JaxSHAC's iterations per window length
            learner._jitted[k[1]] = c
        if k[1] == learner.cfg.horizon:
            learner.iteration = c
    if eval_key is not None:
        T = int(learner.env.episode_length)
        learner._evals[eval_n, T] = compiled["evaluation",]
    return learner
