"""Thread safety: objects stepped from several Python threads at once give the states they
give alone, and the GIL is released during C work (another Python thread makes progress)."""

import functools
import math
import sys
import threading
import time

import numpy as np
import pytest

import unicycle
from unicycle import Batch


def moving_states(model, n, seed, tilt=0.3, rate=1.5):
    rng = np.random.default_rng(seed)
    out = np.empty((n, 22))
    for i in range(n):
        q = model.assemble(psi=rng.uniform(-3, 3), beta=rng.uniform(-tilt, tilt),
                           alpha=rng.uniform(-3, 3), gamma=rng.uniform(-tilt, tilt),
                           eta=rng.uniform(-3, 3))
        out[i, :11] = q
        out[i, 11:] = model.consistent_velocity(q, *rng.normal(scale=rate, size=5))
    return out


def in_threads(*jobs):
    """Runs the callables at the same time (released together by a barrier); re-raises."""
    barrier = threading.Barrier(len(jobs))
    errors, results = [], [None] * len(jobs)

    def wrap(i, job):
        try:
            barrier.wait()
            results[i] = job()
        except BaseException as e:  # noqa: BLE001 - reported in the main thread
            errors.append(e)

    threads = [threading.Thread(target=wrap, args=(i, j)) for i, j in enumerate(jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return results


#: The C call lasts about this many of the interpreter's switch intervals (5 ms by default:
#: 0.6 s), at least 100. A call that held the GIL lets the spinning thread run only around its
#: start and end, a fixed 10-60 ms here: 2.8-7.8 % of the reference for 0.6-1.4 s of
#: `sum(range(n))`, against 43-85 % for `Model.step` releasing it (loaded 2-core machine, load
#: average 6.5). The bound, 20 % of the reference, is 2 times from both.
SWITCHES = 120
RELEASED = 0.2


def progress_during(work):
    """How many times a pure-Python loop in another thread ran while `work()` ran in C, how
    many times it ran in an equally long `time.sleep` right after (the GIL released: the
    reference, under the same load), and how long `work()` took. A held GIL lets the loop
    run only between C calls."""
    count = [0]
    stop = threading.Event()
    started = threading.Event()

    def spin():
        started.set()
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    started.wait()
    time.sleep(0.02)
    c0 = count[0]
    t0 = time.perf_counter()
    work()
    elapsed = time.perf_counter() - t0
    c1 = count[0]
    time.sleep(elapsed)
    c2 = count[0]
    stop.set()
    t.join()
    return c1 - c0, c2 - c1, elapsed


def assert_released(work, size, what):
    """`work(size)`, with `size` scaled by its own timings (on this machine, as loaded as it
    is now) until one call lasts at least 100 switch intervals, released the GIL."""
    shortest = 100 * sys.getswitchinterval()
    for _ in range(4):
        n, ref, elapsed = progress_during(functools.partial(work, size))
        if elapsed >= shortest:
            break
        size = math.ceil(size * SWITCHES * sys.getswitchinterval() / max(elapsed, 1e-6))
    else:
        raise AssertionError(f"{what} could not be made to last {shortest} s")
    bound = RELEASED * ref
    assert n > bound, (f"only {n} iterations ran during {what} ({ref} in a sleep as long, "
                       f"{elapsed:.3f} s; the bound {bound:.0f})")


def test_model_step_releases_the_gil():
    m = unicycle.Model()
    q = m.assemble(beta=0.05)
    qd = m.consistent_velocity(q, 1.0, 0.0, 0.1, 0.2, 0.0)
    # one call of many substeps: long C work inside a single Python call
    assert_released(lambda n: m.step(q, qd, np.zeros(11), 0.2, substeps=n), 20_000, "the C call")


def test_rollout_releases_the_gil():
    ctrl = unicycle.Pattern2()
    p = unicycle.Params().to_array()
    m = unicycle.Model()
    q = m.assemble(alpha=0.01, beta=0.01, gamma=0.01)
    assert_released(lambda n: unicycle._core.rollout(p, ctrl.actuation_code, ctrl, q,
                                                     np.zeros(11), 1e-3, n, 1, 0, 1.0, None),
                    12_000, "the rollout")


def test_models_in_threads_match_alone():
    """One shared Model (const in C) and a private one, stepped concurrently (hanging
    unicycle, g = -9.81, so the motion stays bounded)."""
    hanging = unicycle.Params(g=-9.81)
    shared = unicycle.Model(hanging)
    starts = moving_states(shared, 3, seed=11)
    Q = np.linspace(-0.5, 0.5, 11)

    def trajectory(model, x, steps=300):
        q, qd = x[:11], x[11:]
        for _ in range(steps):
            q, qd = model.step(q, qd, Q, 2e-3, 2)
        return np.concatenate([q, qd])

    alone = [trajectory(shared, x) for x in starts]
    together = in_threads(lambda: trajectory(shared, starts[0]),
                          lambda: trajectory(shared, starts[1]),
                          lambda: trajectory(unicycle.Model(hanging), starts[2]))
    for a, b in zip(alone, together):
        assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("workers", [1, 2])
def test_two_batches_in_two_threads_match_alone(workers):
    model = unicycle.Model()
    n, steps = 600, 40  # two workers of at least 256 envs (32 groups of 8 lanes)
    starts = [moving_states(model, n, seed=s) for s in (1, 2)]
    actions = [np.random.default_rng(s).normal(scale=2.0, size=(n, 4)) for s in (3, 4)]
    resets = np.zeros(n, dtype=bool)
    resets[::17] = True

    def make(i):
        b = Batch(n, dt=2e-3, substeps=2, threads=workers)
        b.reset(state=starts[i])
        return b

    def run(b, i):
        for k in range(steps):
            b.step(actions[i], reset_mask=resets if k == steps // 2 else None)
        return b.state.copy(), b.status.copy(), b.time.copy()

    alone = [run(make(i), i) for i in (0, 1)]
    b0, b1 = make(0), make(1)
    together = in_threads(lambda: run(b0, 0), lambda: run(b1, 1))
    for (xa, sa, ta), (xb, sb, tb) in zip(alone, together):
        assert xa.tobytes() == xb.tobytes()
        assert np.array_equal(sa, sb) and np.array_equal(ta, tb)
    assert (alone[0][1] == 0).all()


def test_batch_step_releases_the_gil():
    # one long call (sized on the fastest lanes too): between calls the spinner runs anyway
    batches = []

    def work(substeps):
        batches.append(Batch(400, dt=5e-2, substeps=substeps, threads=1))
        batches[-1].step(np.zeros((400, 4)))

    assert_released(work, 200, "Batch.step")
    assert all((b.status == 0).all() for b in batches)


def test_one_batch_from_two_threads_is_refused_not_corrupted():
    """A Batch is one mutable state: a second thread stepping it while the first does gets
    RuntimeError; whatever interleaving happens, every env ends finite and healthy, at a
    time that is the number of steps that were taken."""
    b = Batch(256, dt=1e-3, substeps=4, threads=1)
    u = np.zeros((256, 4))
    taken, refused = [0, 0], [0, 0]

    def job(i):
        for _ in range(100):
            try:
                b.step(u)
                taken[i] += 1
            except RuntimeError as e:
                assert "another thread" in str(e)
                refused[i] += 1

    in_threads(lambda: job(0), lambda: job(1))
    assert (b.status == 0).all()
    assert np.all(np.isfinite(b.state))
    np.testing.assert_allclose(b.time, sum(taken) * 1e-3, rtol=1e-12)
    assert sum(taken) + sum(refused) == 200


def test_env_kernel_and_batch_from_two_threads_are_refused_not_corrupted():
    """The task kernel steps its batch: a Task.step racing a Batch.step of the same batch is
    refused the same way, and the steps that were taken all count."""
    from unicycle import _core

    b = Batch(256, dt=1e-3, substeps=4, threads=1)
    task = _core.Task(b, _core.TASK_BALANCE, np.full(4, 20.0), np.full(10, 50.0), 0.5, 0.5)
    u = np.zeros((256, 4))
    taken, refused = [0, 0], [0, 0]

    def job(i, step):
        for _ in range(100):
            try:
                step()
                taken[i] += 1
            except RuntimeError as e:
                assert "another thread" in str(e)
                refused[i] += 1

    in_threads(lambda: job(0, lambda: b.step(u)), lambda: job(1, lambda: task.step(u)))
    assert (b.status == 0).all() and np.all(np.isfinite(b.state))
    np.testing.assert_allclose(b.time, sum(taken) * 1e-3, rtol=1e-12)
    assert (task.steps == taken[1]).all() and sum(taken) + sum(refused) == 200


def test_batch_steps_in_a_forked_child():
    """A forked child has none of the parent's worker threads: its threaded step must make its
    own instead of waiting forever on the parent's, and give the parent's result."""
    import multiprocessing as mp
    import queue

    b = unicycle.Batch(600, threads=2, params=unicycle.Params(g=-9.81))  # two workers
    a = np.full((600, b.nu), 0.1)
    b.step(a)  # the pool now exists in this process
    ctx = mp.get_context("fork")
    q = ctx.Queue()

    def child():
        b.step(a)
        q.put(b.state.copy())

    p = ctx.Process(target=child)
    p.start()
    # read before joining: the child cannot exit while its 106 kB state is still in the pipe
    try:
        state = q.get(timeout=60)
    except queue.Empty:
        p.kill()
        raise AssertionError("the forked child hung or died stepping the batch") from None
    p.join(60)
    assert p.exitcode == 0, "the forked child died after stepping the batch"
    b.step(a)
    np.testing.assert_array_equal(state, b.state)
