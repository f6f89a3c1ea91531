"""The Ctrl-C cases of tests/test_interrupt.py, each run there in its own interpreter: a
SIGINT that arrived after its call had ended (a loaded or a fast machine) would otherwise
raise KeyboardInterrupt in the test process and stop the whole pytest run (pytest-xdist
stops every worker). `python tests/interrupt_cases.py case_name` runs one; it prints the
latency and exits 0, or raises."""


import functools
import gc
import os
import signal
import threading
import time

import numpy as np

import unicycle
from unicycle import _core
from unicycle.planning import MAX_STEPS, SOLVERS, Planner

# the documented bound (docs/reliability.md), measured on a quiet machine. With more runnable
# processes than cores the scheduler's wait is timed too, so the bound grows with the load
# (to 1 s at most: still far below the seconds an uninterruptible call takes)
LATENCY = 0.2 * min(5.0, max(1.0, os.getloadavg()[0] / (os.cpu_count() or 1)))


def interrupted(call, after=0.3):
    """seconds from the SIGINT to the KeyboardInterrupt (fails if the call ends first)"""
    sent = []

    def fire():
        sent.append(time.perf_counter())
        signal.raise_signal(signal.SIGINT)

    timer = threading.Timer(after, fire)
    timer.start()
    try:
        call()
    except KeyboardInterrupt:
        latency = time.perf_counter() - sent[0]
        print(f"Ctrl-C latency {latency * 1e3:.1f} ms")
        return latency
    finally:
        timer.join()
    raise AssertionError("the call ended before the interrupt: make it longer")


def stop_block(substeps):
    """envs in a block of Batch.step's interrupt: at most UC_BATCH_STOP_WORK = 256
    env-substeps of work (unicycle.h), rounded up to a whole lane group (docs/reliability.md)"""
    lanes = _core.build_info()["lanes"]
    envs = max(1, 256 // substeps)
    return -(-envs // lanes) * lanes


def case_batch_step_is_interrupted_at_a_block_boundary():
    n, substeps = 65536, 200
    b = unicycle.Batch(n, dt=0.01, substeps=substeps, threads=2)
    block = stop_block(substeps)
    # the bound, sized here: a block's work timed on this machine under its load now (the
    # median of 5 steps of one block's envs on one thread), a few of them on top of the
    # poll period and the scheduler's wait (LATENCY): the call polls between blocks, so its
    # latency is a poll period and about a block, whatever the substeps
    one = unicycle.Batch(block, dt=0.01, substeps=substeps, threads=1)
    u1 = np.zeros((block, one.nu))
    times = []
    for _ in range(5):
        one.reset()
        t = time.perf_counter()
        one.step(u1)
        times.append(time.perf_counter() - t)
    t_block = float(np.median(times))
    bound = LATENCY + 4 * t_block
    print(f"a block: {block} envs x {substeps} substeps, {t_block * 1e3:.2f} ms; "
          f"bound {bound * 1e3:.0f} ms")
    x0 = b.state.copy()
    u = np.zeros((n, b.nu))
    latency = interrupted(lambda: b.step(u))
    assert latency < bound
    stepped = b.time == b.dt
    assert np.all(stepped | (b.time == 0))              # every env stepped once or not at all
    assert 0 < stepped.sum() < n                       # stopped partway
    assert np.array_equal(b.state[~stepped], x0[~stepped])
    # whole blocks within each worker's half of the batch
    for half in (stepped[:n // 2], stepped[n // 2:]):
        assert np.all(half.reshape(-1, block).all(1) | ~half.reshape(-1, block).any(1))
    one = unicycle.Batch(1, dt=0.01, substeps=substeps)
    one.step(np.zeros((1, b.nu)))
    i = np.flatnonzero(stepped)[0]
    assert np.array_equal(b.state[i], one.state[0])    # a stepped env is a whole, right step


def gradient_bound(call):
    """the latency bound of a gradient call(batch, u, g): the gradients poll between lane
    groups, so a poll period and the scheduler's wait (LATENCY) and a few groups' work, that
    work timed here (the median of 3 calls on one group's envs, one thread) under this
    machine's load and build (a sanitized one's is several times slower)"""
    lanes = _core.build_info()["lanes"]
    one = unicycle.Batch(lanes, dt=0.01, substeps=200, threads=1)
    u, g = np.zeros((lanes, one.nu)), np.ones((lanes, 12))
    times = []
    for _ in range(3):
        t = time.perf_counter()
        call(one, u, g)
        times.append(time.perf_counter() - t)
    t_group = float(np.median(times))
    print(f"a group: {lanes} envs x 200 substeps, {t_group * 1e3:.2f} ms")
    return LATENCY + 4 * t_group


def case_step_jacobians_is_interrupted():
    b = unicycle.Batch(8192, dt=0.01, substeps=200, threads=2)
    x0 = b.state.copy()
    bound = gradient_bound(lambda one, u, g: one.step_jacobians(u))
    latency = interrupted(lambda: b.step_jacobians(np.zeros((b.n, b.nu))))
    assert latency < bound
    assert np.array_equal(b.state, x0) and np.all(b.time == 0)


def case_param_gradients_are_interrupted():
    """the parameters' reverse and forward modes poll as the state's do (the same driver)"""
    b = unicycle.Batch(8192, dt=0.01, substeps=200, threads=2)
    x0 = b.state.copy()
    u, g = np.zeros((b.n, b.nu)), np.ones((b.n, 12))
    for call in (lambda bb, u, g: bb.step_vjp(u, g, wrt_params=True),
                 lambda bb, u, g: bb.step_jacobians(u, wrt_params=True)):
        bound = gradient_bound(call)
        latency = interrupted(lambda call=call: call(b, u, g))
        assert latency < bound, (latency, bound)
    assert np.array_equal(b.state, x0) and np.all(b.time == 0)


def case_planner_solve_is_interrupted_and_keeps_its_iterate():
    p = Planner(0.5, 0.0, horizon=20.0)
    q0, qd0 = unicycle.simulate.__globals__["paper_initial_state"](p.model)
    latency = interrupted(lambda: p.solve(q0, qd0, iterations=1000))
    assert latency < LATENCY
    assert all(np.all(np.isfinite(a)) for a in p.arrays().values())


def _large_solve(solver):
    """Planner.solve at the step cap (MAX_STEPS = 20,000 steps of 1 ms), the SIGINT aimed at
    the first Newton step (one SuiteSparse factorization of ~0.5-2 s on the 2-core test
    machine, which the call must not hold Ctrl-C over till it ends); then the same Planner,
    reset, solves as a fresh one to the bit, and it can be deleted right after an interrupt
    (its factorization still running on the helper thread is joined first)."""
    p = Planner(0.5, 0.0, horizon=MAX_STEPS * 1e-3, dt=1e-3, solver=solver)
    assert p.steps == MAX_STEPS
    q0, qd0 = unicycle.simulate.__globals__["paper_initial_state"](p.model)
    # a fresh Planner's first iteration (no line search: one trial evaluation)
    u_fresh = p.solve(q0, qd0, iterations=1, line_search=False)
    fresh = p.arrays()
    # where the first Newton step falls in a solve, on this machine's load now
    t = time.perf_counter()
    _core.plan_newton(p._cap, SOLVERS[solver], True)    # linearization + Newton step
    t_newton = time.perf_counter() - t
    p.reset()
    t = time.perf_counter()
    p.solve(q0, qd0, iterations=0)                      # the evaluation of the start
    t_eval = time.perf_counter() - t
    print(f"{solver}: evaluation {t_eval:.3f} s, linearization + Newton step {t_newton:.3f} s")
    p.reset()
    latency = interrupted(functools.partial(p.solve, q0, qd0, iterations=1000),
                          after=t_eval + 0.5 * t_newton)
    assert latency < LATENCY
    a = p.arrays()
    assert all(np.all(np.isfinite(v)) for v in a.values())
    # stopped within the first iteration: the iterate is still the cold start
    assert np.all(a["u"] == 0) and np.all(a["z"] == a["z"][0]), "the signal missed iteration 1"
    # the same Planner again (joins the helper thread first): a fresh Planner's bits
    p.reset()
    assert np.array_equal(p.solve(q0, qd0, iterations=1, line_search=False), u_fresh)
    for k, v in p.arrays().items():
        assert np.array_equal(v, fresh[k]), k
    # deleted right after an interrupt
    p.reset()
    interrupted(functools.partial(p.solve, q0, qd0, iterations=1000),
                after=t_eval + 0.5 * t_newton)
    del p
    gc.collect()


def case_planner_solve_large_ldl():
    _large_solve("ldl")


def case_planner_solve_large_klu():
    _large_solve("klu")


def case_planner_solve_large_riccati():
    _large_solve("riccati")


def case_simulate_mpc_large():
    """simulate with an MPC at the step cap: each control step is a 20,000-step solve"""
    mpc = unicycle.MPC(0.5, horizon=MAX_STEPS * 1e-3, dt=1e-3)
    latency = interrupted(lambda: unicycle.simulate(mpc, t_final=1.0, progress=False),
                          after=1.0)
    assert latency < LATENCY


def case_simulate_is_interrupted():
    latency = interrupted(lambda: unicycle.simulate(unicycle.Pattern2(), t_final=400.0,
                                                    dt=1e-3, progress=False))
    assert latency < LATENCY


if __name__ == "__main__":
    import sys

    # Python's own handler (raises KeyboardInterrupt), whatever the parent installed
    signal.signal(signal.SIGINT, signal.default_int_handler)
    globals()[sys.argv[1]]()
