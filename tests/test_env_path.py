"""Path-v1 in the C task kernel (csrc/task_path.c), held to the Python task it was before
(path_task_reference.PathFollowReference: the path drawn after each reset, the closest point,
the second observation and the penalty in Python over Ride's kernel), driven beside it on the
same actions: the vector env (SAME_STEP and NEXT_STEP autoreset) and the single env, with and
without observation noise; its draws, its paths as `unicycle.paths` objects, snapshots and
pickling, and its refusals."""

import pickle

import gymnasium as gym
import numpy as np
import path_task_reference as ref
import pytest
from gymnasium.vector import AutoresetMode

import unicycle  # noqa: F401  (registers the ids)
from unicycle import _core
from unicycle.envs import EnvBatch, UnicycleEnv, UnicycleVectorEnv
from unicycle.envs.tasks import TASKS


@pytest.fixture(autouse=True)
def reference_task(monkeypatch):
    monkeypatch.setitem(TASKS, "path_reference", ref.PathFollowReference)


def same_bits(a, b):
    return np.array_equal(np.asarray(a), np.asarray(b))


def same_path(kernel_path, reference_path):
    """the same class and constructor arguments: the same C geometry"""
    a, b = kernel_path._args, reference_path._args
    return type(kernel_path) is type(reference_path) and all(
        same_bits(x, y) for x, y in zip(a, b))


def check_same_state(env, other):
    t, r = env.sim.task_config, other.sim.task_config
    assert same_bits(t.arc, r.arc) and same_bits(t.lateral, r.lateral)
    assert same_bits(env.sim.command, other.sim.command)
    assert same_bits(env.sim.batch.state, other.sim.batch.state)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("seed, obs_noise", [(0, 0.0), (3, 0.02), (7, 0.0)])
def test_vector_env_equals_the_python_task(mode, seed, obs_noise):
    n, steps = 11, 300   # 11: whole lane groups and a partial one
    opts = dict(num_envs=n, autoreset_mode=mode, normalized_actions=True, obs_noise=obs_noise,
                max_episode_steps=120)
    env = UnicycleVectorEnv(task="path", **opts)
    other = UnicycleVectorEnv(task="path_reference", **opts)
    o1, _ = env.reset(seed=seed)
    o2, _ = other.reset(seed=seed)
    assert o1.shape == (n, 17) and same_bits(o1, o2)
    rng = np.random.default_rng(seed + 100)
    ends, kinds = 0, set()
    for k in range(steps):
        a = rng.uniform(-0.4, 0.4, size=(n, 4)).astype(np.float32)
        r1, r2 = env.step(a), other.step(a)
        assert r1[0].dtype == np.float32 and same_bits(r1[0], r2[0]), k   # observations
        assert np.max(np.abs(r1[1] - r2[1])) <= 1e-9, k                     # rewards
        assert same_bits(r1[2], r2[2]) and same_bits(r1[3], r2[3]), k       # term, trunc
        check_same_state(env, other)
        for i in range(n):
            assert same_path(env.sim.task_config.paths[i], other.sim.task_config.paths[i])
            kinds.add(type(other.sim.task_config.paths[i]).__name__)
        ends += int(np.sum(r1[2] | r1[3]))
        if mode is AutoresetMode.SAME_STEP:
            assert set(r1[4]) == set(r2[4])
            if "final_obs" in r1[4]:
                for f1, f2 in zip(r1[4]["final_obs"], r2[4]["final_obs"]):
                    assert (f1 is None and f2 is None) or same_bits(f1, f2)
    # episodes ended (falls, off the path, time-outs) and restarted on all three kinds
    assert ends > n and kinds == {"Circle", "FigureEight", "Waypoints"}
    assert same_bits(env.sim.noise_rng.bit_generator.state["state"]["state"],
                     other.sim.noise_rng.bit_generator.state["state"]["state"])


@pytest.mark.parametrize("seed, obs_noise", [(1, 0.0), (5, 0.02)])
def test_single_env_equals_the_python_task(seed, obs_noise):
    env = gym.make("unicycle/Path-v1", obs_noise=obs_noise).unwrapped
    other = UnicycleEnv(task="path_reference", normalized_actions=True, obs_noise=obs_noise)
    if obs_noise == 0:
        assert env.step == env.sim.task_kernel.step_single_env   # the C call itself
    rng = np.random.default_rng(seed)
    assert same_bits(env.reset(seed=seed)[0], other.reset(seed=seed)[0])
    episodes = 0
    for k in range(400):
        a = rng.uniform(-0.4, 0.4, size=4).astype(np.float32)
        r1, r2 = env.step(a), other.step(a)
        assert r1[0].shape == (17,) and same_bits(r1[0], r2[0]), k
        assert abs(r1[1] - r2[1]) <= 1e-9 and r1[2:4] == r2[2:4], k
        check_same_state(env, other)
        if r1[2] or r1[3] or k % 100 == 99:
            episodes += 1
            assert same_bits(env.reset()[0], other.reset()[0])
            assert same_path(env.sim.task_config.paths[0], other.sim.task_config.paths[0])
    assert episodes >= 4


def test_the_kernel_draws_numpys_bits():
    """integers(3) (Lemire's on 32-bit draws, which PCG64 halves from 64), the radius, the
    side, the lane change's shift and length, the speed: the stream ends where NumPy's
    does, over many resets (so the buffered half of a 64-bit draw is carried, too)"""
    seeds = range(40)
    sim = EnvBatch(len(seeds), task="path", task_kwargs={"lane_shift": (0.0, 10.0)})
    sim.seed([np.random.default_rng(s) for s in seeds], np.random.default_rng(0))
    rngs = [np.random.default_rng(s) for s in seeds]
    seen = set()
    for _ in range(5):
        sim.reset_all()
        for i, rng in enumerate(rngs):
            rng.uniform(size=3 + 5 + 1 + 2)   # angles, rates, crank, Ride's command
            want = ref.draw_path(rng, lane_shift=(0.0, 10.0))
            speed = rng.uniform(0.3, 0.8)
            assert same_path(sim.task_config.paths[i], want)
            assert sim.command[i, 0] == speed and sim.command[i, 1] == 0.0
            assert rng.bit_generator.state == sim.rngs[i].bit_generator.state
            seen.add(type(want).__name__)
    assert seen == {"Circle", "FigureEight", "Waypoints"}
    assert np.all(sim.task_config.arc == 0.0) and np.all(sim.task_config.lateral == 0.0)


def test_a_circles_errors_in_the_kernel_are_analytic():
    """a robot put 0.2 m inside a left circle of radius R: after the step, the closest arc
    length R atan2(x, R - y), the lateral error R - |p - c| (left), the command's heading
    the tangent's angle, the curvature 1/R here and ahead (float32 of them)"""
    sim = EnvBatch(1, task="path", task_kwargs={"radius_range": (2.0, 2.0)})
    for s in range(20):   # a seed that draws a circle turning left
        sim.seed([np.random.default_rng(s)], np.random.default_rng(0))
        sim.reset_all()
        if sim.task_kernel.path_params[0, 0] == 0 and sim.task_kernel.path_params[0, 2] == 1:
            break
    theta, R = 0.3, 2.0
    x = sim.batch.state.copy()
    x[0, :2] = (R - 0.2) * np.sin(theta), R - (R - 0.2) * np.cos(theta)
    sim.batch.reset(state=x)
    sim.task_kernel.arc[0] = R * theta - 0.5   # within the window of the last closest point
    obs = sim.step(np.zeros((1, 4)))[0]
    px, py = sim.batch.state[0, :2]
    angle = np.arctan2(px, R - py)
    assert abs(sim.task_config.arc[0] - R * angle) < 1e-9
    assert abs(sim.task_config.lateral[0] - (R - np.hypot(px, py - R))) < 1e-9
    assert abs(sim.task_config.lateral[0] - 0.2) < 0.01   # the step moved it a little
    assert abs(sim.command[0, 1] - angle) < 1e-9
    assert same_bits(obs[0, 13:], np.float32([sim.task_config.lateral[0], 0.5, 0.5, 0.5]))


@pytest.mark.parametrize("vector", [False, True])
def test_pickling_and_snapshots_keep_the_paths(vector):
    if vector:
        env = gym.make_vec("unicycle/Path-v1", num_envs=3, vectorization_mode="vector_entry_point")
        a = np.zeros((3, 4), np.float32)
    else:
        env = gym.make("unicycle/Path-v1")
        a = np.zeros(4, np.float32)
    env.reset(seed=4)
    for _ in range(15):   # 0.15 s: upright still
        env.step(a)
    sim = env.unwrapped.sim
    copy = pickle.loads(pickle.dumps(env))
    csim = copy.unwrapped.sim
    assert same_bits(csim.task_kernel.path_params, sim.task_kernel.path_params)
    assert same_bits(csim.task_config.arc, sim.task_config.arc)
    for _ in range(15):   # the copy follows the same paths on
        r1, r2 = env.step(a), copy.step(a)
        assert same_bits(r1[0], r2[0]) and same_bits(csim.task_config.lateral,
                                                     sim.task_config.lateral)
    snap = sim.snapshot()
    before = [sim.task_config.paths[i]._args for i in range(sim.n)]
    sim.reset_all()
    sim.restore(snap)
    assert same_bits(sim.task_kernel.path_params, snap["task"]["path_params"])
    assert all(same_path(sim.task_config.paths[i], type(sim.task_config.paths[i])(*b))
               for i, b in enumerate(before))


def test_a_rebuilt_kernel_keeps_the_paths():
    sim = EnvBatch(3, task="path", randomize=0.1)
    sim.seed([np.random.default_rng(s) for s in (1, 2, 3)], np.random.default_rng(0))
    sim.reset_all()
    sim.step(np.zeros((3, 4)))
    kept = (sim.task_kernel.path_params.copy(), sim.task_config.arc.copy())
    out = sim.step(np.zeros((3, 4)))
    sim._build(sim.params_rows)
    assert same_bits(sim.task_kernel.path_params, kept[0])
    sim2 = EnvBatch(3, task="path", randomize=0.1)
    sim2.restore(sim.snapshot())
    assert same_bits(sim2.step(np.zeros((3, 4)))[0], sim.step(np.zeros((3, 4)))[0])
    assert out[0].shape == (3, 17)


def test_refusals():
    sim = EnvBatch(2, task="path")
    k = sim.task_kernel
    assert k.nobs == 17 and k.nnoise == 13
    assert np.all(k.path_params[:, 0] == -1.0)   # a line until the first reset
    good = [0, 2.0, 1, 0, 0]
    for bad in ([0, 2.0, 0.5, 0, 0], [5, 2.0, 1, 0, 0], [0, -1.0, 1, 0, 0],
                [2, 2.0, 1, np.nan, 3.0], [1, 1e7, 1, 0, 0]):
        with pytest.raises(ValueError, match=r"params\[1\]"):
            k.set_paths([good, bad])
        assert k.path_params[1, 0] == -1.0   # left as it was
    with pytest.raises(ValueError, match="params"):
        k.set_paths(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="read-only"):
        k.path_params[0, 1] = 1.0
    for bad in ({"radius_range": (0.0, 1.0)}, {"lane_shift": (0.0, 11.0)}, {"off_path": 0.0},
                {"preview": (-1.0, 1.0)}, {"cross_track_weight": np.inf}):
        with pytest.raises((TypeError, ValueError), match=next(iter(bad))):
            EnvBatch(1, task="path", task_kwargs=bad)
    with pytest.raises(ValueError, match="not a path task"):
        EnvBatch(1, task="ride").task_kernel.set_paths(np.zeros((1, 5)))
    with pytest.raises(ValueError, match="noise"):
        sim.task_kernel.observe(np.zeros((2, 17)))
    assert _core.TASK_PATH == 3
