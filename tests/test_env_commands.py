"""RideCommands (`unicycle/RideCommands-v1`): the command schedule in the C task kernel, held
bit for bit to the NumPy way it was done before (env_reference.schedule, command_at: the
schedule drawn in Python after each reset, the command set in Python before each C step),
in the vector env (resets, SAME_STEP and NEXT_STEP autoreset) and the single env; its
pickling; the ids."""

import pickle
import warnings

import env_reference as ref
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import unicycle  # noqa: F401  (registers the ids)
from unicycle import _core
from unicycle.envs import EnvBatch, UnicycleEnv, UnicycleVectorEnv

FULL_CIRCLE = {"speed_range": (0.0, 1.0), "heading_range": (-np.pi, np.pi)}
#: short segments and ramps: many command changes, ramps and steps within a few hundred steps
SHORT = {"segment": (0.05, 0.4), "ramp": (0.0, 0.3), "ramp_probability": 0.6}


def pair(n, mode, task_kwargs=None, **kw):
    """The kernel's RideCommands vector env and the NumPy-scheduled Ride one, alike."""
    task_kwargs = task_kwargs or {}
    sched = {k: v for k, v in task_kwargs.items() if k in ("segment", "ramp",
                                                           "ramp_probability")}
    opts = dict(num_envs=n, autoreset_mode=mode, normalized_actions=True, **kw)
    env = UnicycleVectorEnv(task="ride_commands", task_kwargs=task_kwargs, **opts)
    other = UnicycleVectorEnv(task="ride", task_kwargs={**FULL_CIRCLE, **{
        k: v for k, v in task_kwargs.items() if k not in sched}}, **opts)
    ref.schedule_in_numpy(other.sim, **sched)
    return env, other


def same_bits(a, b):
    return np.array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("seed, task_kwargs", [(0, None), (3, SHORT), (11, SHORT)])
def test_vector_env_commands_equal_the_numpy_schedule_bit_for_bit(mode, seed, task_kwargs):
    n, steps = 11, 400   # 11: whole lane groups and a partial one
    env, other = pair(n, mode, task_kwargs, max_episode_steps=150)
    rng = np.random.default_rng(seed)
    o1, _ = env.reset(seed=seed)
    o2, _ = other.reset(seed=seed)
    assert same_bits(o1, o2) and same_bits(env.sim.command, other.sim.command)
    changes = resets = 0
    for k in range(steps):
        a = rng.uniform(-0.4, 0.4, size=(n, 4)).astype(np.float32)
        before = env.sim.command.copy()
        r1 = env.step(a)
        r2 = other.step(a)
        assert same_bits(env.sim.command, other.sim.command), k
        assert r1[0].dtype == np.float32 and same_bits(r1[0], r2[0]), k   # observations
        assert np.max(np.abs(r1[1] - r2[1])) <= 1e-12, k                    # rewards
        assert same_bits(r1[2], r2[2]) and same_bits(r1[3], r2[3]), k       # term, trunc
        changes += int(np.sum(env.sim.command != before))
        resets += int(np.sum(r1[2] | r1[3]))
    # the schedule was followed and episodes ended (falls and time-outs) and restarted
    assert changes > n and resets > n
    if task_kwargs is SHORT:  # ramps: speeds strictly between two segments' speeds
        assert changes > 20 * n


@pytest.mark.parametrize("seed", [1, 5])
def test_single_env_commands_equal_the_numpy_schedule_bit_for_bit(seed):
    env = gym.make("unicycle/RideCommands-v1", task_kwargs=SHORT).unwrapped
    other = UnicycleEnv(task="ride", normalized_actions=True, task_kwargs=FULL_CIRCLE)
    ref.schedule_in_numpy(other.sim, segment=SHORT["segment"], ramp=SHORT["ramp"],
                          ramp_probability=SHORT["ramp_probability"])
    other.__dict__.pop("step")   # through EnvBatch.step_single_env, the NumPy schedule's
    assert env.step == env.sim.task_kernel.step_single_env   # the C call itself
    rng = np.random.default_rng(seed)
    assert same_bits(env.reset(seed=seed)[0], other.reset(seed=seed)[0])
    episodes = 0
    for k in range(400):
        a = rng.uniform(-0.4, 0.4, size=4).astype(np.float32)
        r1, r2 = env.step(a), other.step(a)
        assert same_bits(env.sim.command, other.sim.command), k
        assert same_bits(r1[0], r2[0]) and abs(r1[1] - r2[1]) <= 1e-12, k
        assert r1[2:4] == r2[2:4], k
        if r1[2] or r1[3] or k % 120 == 119:
            episodes += 1
            assert same_bits(env.reset()[0], other.reset()[0])
    assert episodes >= 3


def test_the_kernel_schedule_is_the_numpy_draw():
    sim = EnvBatch(3, task="ride_commands", task_kwargs=SHORT)
    sim.seed([np.random.default_rng(s) for s in (4, 5, 6)], np.random.default_rng(0))
    sim.reset_all()
    for i, s in enumerate((4, 5, 6)):
        rng = np.random.default_rng(s)
        rng.uniform(size=3 + 5 + 1 + 2)   # the reset's draws: angles, rates, crank, command
        want = ref.schedule(rng, sim.command[i], SHORT["segment"], (0.0, 1.0),
                            (-np.pi, np.pi), SHORT["ramp"], SHORT["ramp_probability"])
        assert same_bits(sim.schedule[i], np.array(want))
        assert same_bits(rng.bit_generator.state["state"]["state"],
                         sim.rngs[i].bit_generator.state["state"]["state"])
    # the kernel's command after a step from steps k: the schedule's at (k + 1) dt, for a
    # time in the first segment, one within SHORT's segments and one past the last start
    sim.steps[:] = [0, 36, 100_000]
    sim.step(np.zeros((3, 4)))
    want = ref.command_at(tuple(sim.schedule[:, j] for j in range(4)),
                          np.array([1, 37, 100_001]) * sim.control_dt)
    assert same_bits(sim.command, want)
    assert sim.command[2, 1] == sim.schedule[2, 2, -1]    # the last segment's heading


@pytest.mark.parametrize("vector", [False, True])
def test_pickling_keeps_the_schedule(vector):
    if vector:
        env = gym.make_vec("unicycle/RideCommands-v1", num_envs=3,
                           vectorization_mode="vector_entry_point", task_kwargs=SHORT)
        a = np.zeros((3, 4), np.float32)
    else:
        env = gym.make("unicycle/RideCommands-v1", task_kwargs=SHORT)
        a = np.zeros(4, np.float32)
    env.reset(seed=2)
    for _ in range(20):   # 0.2 s: upright still, past a few of SHORT's segments
        env.step(a)
    sim = env.unwrapped.sim
    copy = pickle.loads(pickle.dumps(env))
    csim = copy.unwrapped.sim
    assert same_bits(csim.schedule, sim.schedule) and same_bits(csim.command, sim.command)
    for _ in range(20):   # the copy follows the same schedule on
        r1, r2 = env.step(a), copy.step(a)
        assert same_bits(r1[0], r2[0]) and same_bits(csim.command, sim.command)
    snap = sim.snapshot()
    sim.reset_all()
    assert not same_bits(sim.schedule, snap["schedule"])
    sim.restore(snap)
    assert same_bits(sim.schedule, snap["schedule"])


def test_rebuilt_kernel_keeps_the_schedule():
    sim = EnvBatch(2, task="ride_commands", randomize=0.1)
    sim.reset_all()
    kept = sim.schedule.copy()
    sim._build(sim.params_rows)
    assert same_bits(sim.schedule, kept)


def test_ids_ride_v1_is_current_and_ride_v2_is_gone():
    assert "unicycle/Ride-v2" not in gym.registry
    spec = gym.spec("unicycle/RideCommands-v1")
    assert spec.kwargs == {"task": "ride_commands", "normalized_actions": True}
    assert spec.vector_entry_point and spec.max_episode_steps == 1000
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # gymnasium's "is out of date" note included
        gym.make("unicycle/Ride-v1").close()
        gym.make("unicycle/RideCommands-v1").close()
    with pytest.warns(DeprecationWarning, match="out of date"):   # what it would have been
        gym.make("unicycle/Ride-v0").close()
    assert _core.TASK_SEGMENTS == ref.SEGMENTS


def test_other_kinds_have_no_schedule():
    for task in ("balance", "ride", "path"):
        assert EnvBatch(1, task=task).schedule is None
