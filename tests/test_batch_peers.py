"""The benchmark peers compute what the C core computes (their timings are only meaningful
if they do): the NumPy peer to round-off, the MuJoCo model to its soft-constraint accuracy."""

import numpy as np
import pytest

import unicycle
from benchmarks.numpy_peer import NumpyBatch
from tests.test_batch import moving_states


def test_numpy_peer_agrees_with_the_c_core():
    n = 24
    rng = np.random.default_rng(11)
    per_env = {"m_b": rng.uniform(2.0, 5.0, n), "g": rng.uniform(-9.81, 9.81, n)}
    b = unicycle.Batch(n, params=per_env)
    start = moving_states(unicycle.Model(), n, rng)
    b.reset(state=start)
    u = rng.normal(size=(n, 4))
    models = [unicycle.Model(b.params_of(i)) for i in range(n)]
    Q = np.array([m.actuate(ui) for m, ui in zip(models, u)])
    peer = NumpyBatch(b.params_array, n)
    qdd = peer.accelerations(start[:, :11], start[:, 11:], Q)
    ref = np.array([m.accelerations(x[:11], x[11:], Qi)[0] for m, x, Qi in zip(models, start, Q)])
    assert np.max(np.abs(qdd - ref)) < 1e-10 * np.max(np.abs(ref))
    x = start.copy()
    for _ in range(20):
        x = peer.step(x, Q, 1e-3)
        b.step(u)
    assert np.max(np.abs(x - b.state)) < 1e-10
    assert not np.allclose(x, start)


def test_mujoco_peer_closes_its_loops_and_rolls():
    mujoco = pytest.importorskip("mujoco")
    from benchmarks import mujoco_peer
    model, data = mujoco_peer.make()
    assert mujoco_peer.constraint_violation(model, data) < 1e-9  # assembled at qpos0
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    data.ctrl[:] = (0.5, 0.0, 0.0, 0.0)
    for _ in range(300):
        mujoco.mj_step(model, data)
    assert mujoco_peer.constraint_violation(model, data) < 1e-2
    assert abs(data.qpos[2] - 0.2) < 1e-2  # the wheel stays on the floor
