"""The -v1 ids (actions in [-1, 1], scaled by the torque limits) next to the unchanged -v0."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import unicycle  # noqa: F401  (registers the ids)
from unicycle.envs import TORQUE_LIMITS

TASKS = ("Balance", "Ride")


def _action_box_warnings(check):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check()
    return [str(w.message) for w in caught
            if "action" in str(w.message).lower() and "[-1, 1]" in str(w.message)]


@pytest.mark.parametrize("task", TASKS)
def test_v0_is_as_it_was_and_v1_normalizes(task):
    v0, v1 = gym.spec(f"unicycle/{task}-v0"), gym.spec(f"unicycle/{task}-v1")
    assert v0.kwargs == {"task": task.lower()}
    assert v1.kwargs == {"task": task.lower(), "normalized_actions": True}
    assert v0.max_episode_steps == v1.max_episode_steps == 1000
    assert v0.vector_entry_point == v1.vector_entry_point
    lim = np.array([TORQUE_LIMITS[a] for a in unicycle.ACTUATORS["pattern2"]], dtype=np.float32)
    a0, a1 = gym.make(v0.id).action_space, gym.make(v1.id).action_space
    np.testing.assert_array_equal(a0.high, lim)
    np.testing.assert_array_equal(a1.low, -np.ones(4, np.float32))
    np.testing.assert_array_equal(a1.high, np.ones(4, np.float32))
    vec = gym.make_vec(v1.id, num_envs=3)
    assert vec.single_action_space == a1 and vec.action_space.shape == (3, 4)
    # the raw N m Box stays one keyword away
    assert gym.make(v1.id, normalized_actions=False).action_space == a0


@pytest.mark.parametrize("task", TASKS)
def test_v1_step_is_v0_step_with_scaled_actions(task):
    e0, e1 = gym.make(f"unicycle/{task}-v0"), gym.make(f"unicycle/{task}-v1")
    o0, _ = e0.reset(seed=5)
    o1, _ = e1.reset(seed=5)
    np.testing.assert_array_equal(o0, o1)
    lim = e0.unwrapped.sim.torque_limit
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform(-0.3, 0.3, 4).astype(np.float32)
        s0 = e0.step(a.astype(np.float64) * lim)
        s1 = e1.step(a)
        np.testing.assert_allclose(s0[0], s1[0], rtol=0, atol=1e-6)
        assert s0[1] == pytest.approx(s1[1], abs=1e-9) and s0[2:4] == s1[2:4]
        if s0[2]:
            break  # terminated: a further step raises ResetNeeded (gymnasium's rule)


@pytest.mark.parametrize("task", TASKS)
def test_gymnasium_check_env_warns_about_the_box_on_v0_only(task):
    def check(version):
        return _action_box_warnings(
            lambda: check_env(gym.make(f"unicycle/{task}-{version}").unwrapped,
                              skip_render_check=True))

    assert check("v0"), "gymnasium's checker no longer warns about an N m Box: test is stale"
    assert check("v1") == []


@pytest.mark.parametrize("task", TASKS)
def test_sb3_check_env_warns_about_the_box_on_v0_only(task):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    def check(version):
        return _action_box_warnings(
            lambda: sb3_check_env(gym.make(f"unicycle/{task}-{version}").unwrapped, warn=True))

    assert check("v0"), "SB3's checker no longer warns about an N m Box: test is stale"
    assert check("v1") == []


def test_sb3_adapter_takes_the_ids_defaults():
    pytest.importorskip("stable_baselines3")
    from unicycle.sb3 import make_vec_env

    venv = make_vec_env("unicycle/Ride-v1", num_envs=2, seed=0)
    assert venv.action_space.high.tolist() == [1.0] * 4
    assert venv.venv.sim.normalized_actions
    assert not make_vec_env("unicycle/Ride-v0", num_envs=2).venv.sim.normalized_actions
