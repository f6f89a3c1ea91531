"""Divergence handling: torques that blow the state up, a KKT solve that fails, a step that
cannot restore the constraints. Each is reported with its reason (a FloatingPointError naming
it for one Model, a per-env status code in a Batch, `info` in the envs) and never shows up as
a NaN in a state or an observation."""

import numpy as np
import pytest

import unicycle
from unicycle import Batch, _core
from unicycle.batch import STATUS
from unicycle.params import FIELDS

OK, NONFINITE, SOLVE, PROJECTION, FALL = 0, 1, 2, 3, 4


def blowup_torque(model):
    """Rest, upright, a turntable torque that overflows the accelerations."""
    q = model.assemble()
    Q = np.zeros(11)
    Q[10] = 1e300
    return q, np.zeros(11), Q, 1e-3


def singular_roll(model):
    """The wheel flat on the ground: M is singular, the KKT solve must refuse it."""
    return model.assemble(gamma=np.pi / 2), np.zeros(11), np.zeros(11), 1e-3


def unclosable_step(model):
    """Crank and pitch at 1e4 rad/s over 10 ms: the knees pass straight within the step,
    Newton on the loops cannot bring them back."""
    q = model.assemble(beta=0.1)
    return q, model.consistent_velocity(q, 1e4, 0, 0, 1e4, 0), np.zeros(11), 1e-2


CASES = {
    "nonfinite": (blowup_torque, NONFINITE, "non-finite"),
    "solve": (singular_roll, SOLVE, "positive definite"),
    "projection": (unclosable_step, PROJECTION, "loop closure"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_model_step_raises_with_reason_and_leaves_inputs(case):
    make, _, text = CASES[case]
    m = unicycle.Model()
    q, qd, Q, dt = make(m)
    q0, qd0 = q.copy(), qd.copy()
    with pytest.raises(FloatingPointError, match=text):
        m.step(q, qd, Q, dt)
    assert np.array_equal(q, q0) and np.array_equal(qd, qd0)


def test_core_errors_carry_their_status():
    """Each exception raised from a C status carries the status's name as `e.status` (the
    core's table, `unicycle.batch.STATUS`): the three step failures, and the parameter and
    assembly refusals of a core Model built from a bad parameter array."""
    m = unicycle.Model()
    for case, (make, code, _) in CASES.items():
        with pytest.raises(FloatingPointError) as e:
            m.step(*make(m))
        assert e.value.status == case == STATUS[code]
    for field, value, status in [("m_w", -1.0, "param"), ("e3", 0.45, "assembly")]:
        p = unicycle.Params().to_array()
        p[FIELDS.index(field)] = value
        with pytest.raises(ValueError) as e:
            _core.Model(p)
        assert e.value.status == status


class _Raises(_core.Model):
    """A core Model whose step raises a FloatingPointError of a chosen text and status."""

    def step(self, *args, **kwargs):
        e = FloatingPointError(self.text)
        if self.status is not None:
            e.status = self.status
        raise e


class _Probe(unicycle.Model, _Raises):
    """unicycle.Model over _Raises: its step's super().step is _Raises.step."""


@pytest.mark.parametrize("status, text, explained", [
    ("projection", "step: words that name nothing", True),
    ("solve", "step: loop closure could not be restored after a step", False),
    (None, "step: loop closure could not be restored after a step", False),
])
def test_model_step_explains_by_status_not_text(status, text, explained):
    """Model.step adds its why (open loops or too large a dt) to the projection failure
    chosen by the status alone: a projection status with unrelated text is explained, the
    projection's text under another status (or none) passes through untouched."""
    m = _Probe()
    m.status, m.text = status, text
    q = m.assemble()
    with pytest.raises(FloatingPointError) as e:
        m.step(q, np.zeros(11), np.zeros(11), 1e-2)
    assert str(e.value).startswith(text) and getattr(e.value, "status", None) == status
    assert ("use a smaller dt" in str(e.value)) == explained
    assert explained or str(e.value) == text


def batch_with_failures(n=8, **kw):
    """A batch where env 1 gets a blow-up torque, env 3 the singular roll, env 5 the
    unclosable step; the others are healthy and moving."""
    m = unicycle.Model()
    b = Batch(n, dt=1e-2, substeps=1, actuation="pattern2", threads=kw.pop("threads", 1),
              tilt_limit=(1.6, 1.6), **kw)
    rng = np.random.default_rng(5)
    x = np.empty((n, 22))
    for i in range(n):
        q = m.assemble(psi=rng.uniform(-3, 3), beta=rng.uniform(-0.2, 0.2),
                       gamma=rng.uniform(-0.2, 0.2))
        x[i] = np.concatenate([q, m.consistent_velocity(q, *rng.normal(scale=0.5, size=5))])
    q, qd, _, _ = singular_roll(m)
    x[3] = np.concatenate([q, qd])
    q, qd, _, _ = unclosable_step(m)
    x[5] = np.concatenate([q, qd])
    b.reset(state=x)
    u = np.zeros((n, 4))
    u[1, 3] = 1e300
    return b, x, u


@pytest.mark.parametrize("threads", [1, 2])
def test_batch_flags_each_env_with_its_reason(threads):
    b, x0, u = batch_with_failures(threads=threads)
    b.step(u)
    want = np.zeros(b.n, dtype=np.int32)
    want[[1, 3, 5]] = [NONFINITE, SOLVE, PROJECTION]
    np.testing.assert_array_equal(b.status, want)
    # failed envs keep their last good state: no NaN anywhere
    assert np.all(np.isfinite(b.state))
    for i in (1, 3, 5):
        assert np.array_equal(b.state[i], x0[i])
    # the healthy envs are exactly what they are without the failing neighbours
    healthy = [i for i in range(b.n) if i not in (1, 3, 5)]
    ref = Batch(len(healthy), dt=1e-2, threads=1, tilt_limit=(1.6, 1.6))
    ref.reset(state=x0[healthy])
    ref.step(u[healthy])
    assert b.state[healthy].tobytes() == ref.state.tobytes()


def test_failed_envs_stay_frozen_until_reset():
    b, _, u = batch_with_failures()
    b.step(u)
    frozen = b.state[[1, 3, 5]].copy()
    t = b.time.copy()
    u[1, 3] = 0
    for _ in range(5):
        b.step(u)
    assert np.array_equal(b.state[[1, 3, 5]], frozen)
    assert np.array_equal(b.time[[1, 3, 5]], t[[1, 3, 5]])
    assert np.all(b.time[[0, 2]] > t[[0, 2]])
    mask = np.zeros(b.n, dtype=bool)
    mask[[1, 3, 5]] = True
    b.step(u, reset_mask=mask)
    assert (b.status == 0).all()
    assert np.array_equal(b.time[[1, 3, 5]], [0.0, 0.0, 0.0])
    b.step(u)
    assert (b.status == 0).all() and np.all(np.isfinite(b.state))


def test_fall_is_flagged_with_the_state_kept():
    m = unicycle.Model()
    b = Batch(2, dt=1e-3, threads=1, tilt_limit=(0.2, 1.0))
    q = m.assemble(gamma=0.199)
    qd = m.consistent_velocity(q, 0, 0, 2.0, 0, 0)
    b.reset(state=np.tile(np.concatenate([q, qd]), (2, 1)))
    for _ in range(10):
        b.step(np.zeros((2, 4)))
    assert (b.status == FALL).all()
    assert np.all(np.abs(b.state[:, 4]) > 0.2) and np.all(np.isfinite(b.state))


def _vector_env(num_envs):
    gym = pytest.importorskip("gymnasium")
    import unicycle.envs  # noqa: F401 - registers the ids
    return gym.make_vec("unicycle/Balance-v1", num_envs=num_envs)


def _flagged(info, i):
    """The status of env i in this step's info, or in final_info when it was autoreset."""
    codes = [np.asarray(info["status"])[i]]
    final = info.get("final_info")
    if final is not None and "status" in final:
        codes.append(np.asarray(final["status"])[i])
    return max(int(c) for c in codes)


def test_vector_env_refuses_nan_and_flags_each_fall_in_info():
    """A NaN action is refused by name before anything steps; saturating torques tip env 1
    over, and every env flagged in info (status != 0) ends its episode there, with the
    observations and rewards finite throughout."""
    env = _vector_env(4)
    try:
        obs, info = env.reset(seed=0)
        assert "status" in info, f"info has no per-env status: {sorted(info)}"
        act = np.zeros(env.action_space.shape, dtype=np.float64)
        act[2] = np.nan
        with pytest.raises(ValueError, match="env 2"):
            env.step(act)
        act[2] = 0
        falls = 0
        for _ in range(200):
            act[1] = env.single_action_space.high  # saturating torques on env 1
            obs, reward, terminated, truncated, info = env.step(act)
            assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
            for i in range(4):
                if _flagged(info, i):
                    assert terminated[i] or truncated[i]
            falls += _flagged(info, 1) == FALL
        assert falls > 0, "saturating torques never tipped env 1 over"
    finally:
        env.close()


def test_a_diverged_step_is_the_same_status_on_every_path():
    """dt = 1 s from rest: a thigh or shank turns by more than pi, the projection closes the
    loops on a far branch. The core's step returns UC_ERR_PROJECTION for it on every path
    (lanes/step.inl's turn check), so Model.step raises where the batch, dense and KLU, flags
    the env with the same status and keeps its last state."""
    m = unicycle.Model()
    q = m.assemble()
    with pytest.raises(FloatingPointError, match="diverged") as e:
        m.step(q, np.zeros(11), np.zeros(11), 1.0)
    assert e.value.status == "projection"
    for solver in ("dense", "klu"):
        b = Batch(3, dt=1.0, threads=1, solver=solver, tilt_limit=(1.6, 1.6))
        x0 = b.state.copy()
        b.step(np.zeros((3, 4)))
        np.testing.assert_array_equal(b.status, [PROJECTION] * 3)
        assert np.array_equal(b.state, x0)
