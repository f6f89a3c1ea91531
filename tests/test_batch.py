"""The batch engine against the single-env core: bit-identical results, thread-count
determinism, fault isolation, per-env parameters, resets, and KLU against dense."""

import numpy as np
import pytest

import unicycle
from unicycle import Batch, Model, Params

RNG = np.random.default_rng(1995)


def moving_states(model, n, rng, tilt=0.3, rate=1.5):
    """n assembled states with consistent, non-zero velocities."""
    out = np.empty((n, 22))
    for i in range(n):
        q = model.assemble(psi=rng.uniform(-np.pi, np.pi), beta=rng.uniform(-tilt, tilt),
                           alpha=rng.uniform(-np.pi, np.pi), gamma=rng.uniform(-tilt, tilt),
                           eta=rng.uniform(-np.pi, np.pi), x0=rng.normal(), y0=rng.normal())
        qd = model.consistent_velocity(q, *rng.normal(scale=rate, size=5))
        out[i, :11], out[i, 11:] = q, qd
    return out


def run(batch, actions, steps):
    for _ in range(steps):
        batch.step(actions)
    return batch.state.copy()


@pytest.fixture(scope="module")
def start():
    return moving_states(Model(), 40, np.random.default_rng(7))


@pytest.mark.parametrize("actuation", ["pattern1", "pattern2", "all"])
def test_batch_equals_single_env_bit_for_bit(start, actuation):
    m = Model()
    b = Batch(len(start), actuation=actuation, dt=2e-3, substeps=2)
    b.reset(state=start)
    u = RNG.normal(scale=2.0, size=(len(start), b.nu))
    steps = 15
    run(b, u, steps)
    assert (b.status == 0).all()
    for i in range(len(start)):
        q, qd = start[i, :11], start[i, 11:]
        Q = m.actuate(u[i], actuation)
        for _ in range(steps):
            q, qd = m.step(q, qd, Q, 2e-3, 2)
        assert np.array_equal(b.state[i], np.concatenate([q, qd])), i
    assert np.allclose(b.time, steps * 2e-3, rtol=0, atol=1e-15)
    assert np.array_equal(b.last_action, u)


@pytest.mark.parametrize("solver", ["dense", "klu"])
def test_thread_counts_give_identical_states(solver):
    n = 801  # three workers of >= 256 envs (32 groups of 8 lanes); a multiple of no chunking
    start = moving_states(Model(), n, np.random.default_rng(3))
    u = np.random.default_rng(4).normal(size=(n, 4))
    results = []
    for threads in (1, 2, 3):
        b = Batch(n, threads=3, solver=solver)
        b.threads = threads
        b.reset(state=start)
        results.append(run(b, u, 10))
        assert (b.status == 0).all()
    assert np.array_equal(results[0], results[1])
    assert np.array_equal(results[0], results[2])
    assert not np.array_equal(results[0], start)


def test_klu_and_dense_agree(start):
    u = np.random.default_rng(5).normal(scale=3.0, size=(len(start), 4))
    out = {}
    for solver in ("dense", "klu"):
        b = Batch(len(start), solver=solver)
        b.reset(state=start)
        out[solver] = run(b, u, 100)
        assert (b.status == 0).all()
        assert b.solver == solver
    scale = np.maximum(1.0, np.abs(out["dense"]))
    assert np.max(np.abs(out["klu"] - out["dense"]) / scale) < 1e-10
    # and they are two different computations, not one
    assert not np.array_equal(out["klu"], out["dense"])


def test_nan_in_one_env_leaves_the_others_bit_identical(start):
    n = len(start)
    u = np.random.default_rng(6).normal(size=(n, 4))
    clean, dirty = Batch(n, threads=2), Batch(n, threads=2)
    clean.reset(state=start)
    dirty.reset(state=start)
    poisoned = dirty.state[17].copy()
    poisoned[11 + 5] = np.nan
    dirty.state[17] = poisoned  # written through the view, behind the batch's back
    run(clean, u, 20)
    run(dirty, u, 20)
    others = np.arange(n) != 17
    assert np.array_equal(clean.state[others], dirty.state[others])
    assert np.array_equal(clean.time[others], dirty.time[others])
    assert dirty.status[17] == 1 and (dirty.status[others] == 0).all()
    # frozen: the poisoned state is untouched, its clock stopped
    assert np.array_equal(dirty.state[17], poisoned, equal_nan=True)
    assert dirty.time[17] == 0


def test_per_env_parameters_are_honoured(start):
    n = 6
    base = Params()
    doubled = base.scaled(m_w=2, m_b=2, m_1=2, m_2=2, m_t=2)
    masses = {name: np.full(n, getattr(base, name)) for name in ("m_w", "m_b", "m_1", "m_2",
                                                                 "m_t")}
    for values in masses.values():
        values[2] *= 2
    b = Batch(n, params=masses)
    assert b.params_array.shape == (n, 37)
    assert b.params_of(2) == doubled and b.params_of(0) == base
    b.reset(state=start[:n])
    u = np.random.default_rng(8).normal(size=(n, 4))
    run(b, u, 10)
    for i, p in ((2, doubled), (3, base)):
        m = Model(p)
        q, qd = start[i, :11], start[i, 11:]
        for _ in range(10):
            q, qd = m.step(q, qd, m.actuate(u[i]), 1e-3)
        assert np.array_equal(b.state[i], np.concatenate([q, qd]))
    # the heavier unicycle does move differently
    assert not np.allclose(b.state[2], Batch(1, params=base).state[0])


def test_params_forms_agree():
    n = 3
    per_env_I = np.array([[0.014, 0.029, 0.014]] * n)
    per_env_I[1] *= 1.5
    a = Batch(n, params={"I_w": per_env_I, "g": 5.0}).params_array
    table = np.tile(Params(g=5.0).to_array(), (n, 1))
    table[1, 13:16] *= 1.5
    assert np.array_equal(a, table)
    assert np.array_equal(Batch(n, params=table).params_array, table)
    assert np.array_equal(Batch(n, params=Params(g=5.0)).params_array, table[0])
    assert not Batch(n).params_array.flags.writeable
    with pytest.raises(ValueError, match="env 1"):
        bad = table.copy()
        bad[1, 0] = -1.0
        Batch(n, params=bad)
    with pytest.raises(ValueError, match="m_b"):
        Batch(n, params={"m_b": np.ones(n + 1)})
    with pytest.raises(ValueError, match="unknown field"):
        Batch(n, params={"mass": 1.0})


def test_state_views_share_the_c_memory():
    b = Batch(5)
    assert np.shares_memory(b.state, b.state)
    assert b.state.dtype == np.float64 and b.state.flags.c_contiguous
    s = b.state
    s[3, 0] = 1.25
    assert b.state[3, 0] == 1.25
    del b  # the views keep the batch alive
    assert s[3, 0] == 1.25


def test_reset_mask_puts_envs_back_without_stepping(start):
    n = 8
    b = Batch(n)
    b.reset(state=start[:n])
    b.reset_state[:] = start[n:2 * n]
    u = np.zeros((n, 4))
    b.step(u)
    b.status[5] = 4  # as if it fell
    before = b.state.copy()
    mask = np.zeros(n, dtype=bool)
    mask[[1, 5]] = True
    b.step(u, reset_mask=mask)
    assert np.array_equal(b.state[mask], start[n:2 * n][mask])
    assert (b.time[mask] == 0).all() and (b.status == 0).all()
    assert (b.time[~mask] == 2e-3).all()
    assert not np.array_equal(b.state[~mask], before[~mask])


def test_reset_by_mask_indices_and_state(start):
    n = 6
    m = Model()
    rest = np.concatenate([m.assemble(), np.zeros(11)])
    b = Batch(n)
    b.reset(state=start[:n])
    b.step(np.ones((n, 4)))
    b.status[0] = 2
    b.reset(index=np.array([0, 4]))
    assert np.array_equal(b.state[0], rest) and np.array_equal(b.state[4], rest)
    assert b.status[0] == 0 and b.time[0] == 0 and b.time[1] == 1e-3
    mask = np.zeros(n, dtype=bool)
    mask[2] = True
    b.reset(index=mask, state=start[10])
    assert np.array_equal(b.state[2], start[10])
    b.reset(index=[1, 3], state=start[20:22])
    assert np.array_equal(b.state[[1, 3]], start[20:22])
    b.reset()
    assert np.array_equal(b.state, np.tile(rest, (n, 1)))
    with pytest.raises(IndexError, match="index"):
        b.reset(index=[n])
    with pytest.raises(ValueError, match="state"):
        b.reset(index=[1, 2], state=np.zeros((3, 22)))
    with pytest.raises(ValueError, match="state"):
        b.reset(index=[1], state=[np.nan] * 22)


def test_a_fall_past_the_tilt_limit_freezes_the_env():
    n = 3
    m = Model()
    b = Batch(n, tilt_limit=(0.2, 1.0))
    x = np.concatenate([m.assemble(gamma=0.19), np.zeros(11)])
    x[11:] = m.consistent_velocity(x[:11], gammad=3.0)
    b.reset(index=[1], state=x)
    u = np.zeros((n, 4))
    for _ in range(20):
        b.step(u)
    assert list(b.status) == [0, 4, 0]
    assert abs(b.state[1, 4]) > 0.2
    frozen = b.state[1].copy()
    b.step(u)
    assert np.array_equal(b.state[1], frozen)
    assert b.tilt_limit == (0.2, 1.0)


def test_bad_arguments_are_named():
    b = Batch(4)
    with pytest.raises(ValueError, match="actions"):
        b.step(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="actions"):
        b.step(np.full((4, 4), np.nan))
    with pytest.raises(TypeError, match="actions"):
        b.step(np.zeros((4, 4), dtype=complex))
    with pytest.raises(TypeError, match="actions"):
        b.step()
    with pytest.raises(TypeError, match="reset_mask"):
        b.step(np.zeros((4, 4)), reset_mask=np.zeros(4))
    with pytest.raises(ValueError, match="reset_mask"):
        b.step(np.zeros((4, 4)), reset_mask=np.zeros(5, dtype=bool))
    with pytest.raises(ValueError, match="solver"):
        Batch(4, solver="cholmod")
    with pytest.raises(ValueError, match="actuation"):
        Batch(4, actuation="pattern3")
    with pytest.raises(ValueError, match="dt"):
        Batch(4, dt=0.0)
    with pytest.raises(ValueError, match="n"):
        Batch(0)
    with pytest.raises(ValueError, match="threads"):
        b.threads = 0
    assert b.n == 4 and b.nu == 4 and b.dt == 1e-3 and b.substeps == 1
    assert b.actuation == "pattern2" and unicycle.Batch is Batch


@pytest.mark.parametrize("kw, exc, text", [
    ({"dt": -1e-3}, ValueError, r"dt: expected a finite time step > 0, got -0.001"),
    ({"dt": "x"}, TypeError, "dt: expected a number"),
    ({"substeps": float("inf")}, TypeError, "substeps: expected an int"),
    ({"substeps": 0}, ValueError, "substeps"),
])
def test_constructor_messages_name_the_argument(kw, exc, text):
    with pytest.raises(exc, match=text):
        unicycle.Batch(4, **kw)
