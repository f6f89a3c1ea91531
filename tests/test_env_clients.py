"""The ids as RL clients use them, unmodified: torchrl (GymEnv on every id, its frameskip
fallback, check_env_specs, a collector, its num_envs / SerialEnv / native vector env paths) and
the gymnasium conventions they read (reward_threshold, max_episode_steps, a JSON spec, the
render() warning). torchrl is skipped by name where it is not installed (`.[rl-clients]`)."""

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import unicycle  # noqa: F401  (registers the ids)
from unicycle.envs import MAX_EPISODE_STEPS, REWARD_THRESHOLDS, UnicycleEnv

IDS = ["unicycle/Balance-v1", "unicycle/Ride-v1", "unicycle/Balance-v0", "unicycle/Ride-v0"]


@pytest.mark.parametrize("env_id", IDS)
def test_spec_reward_threshold_and_max_episode_steps(env_id):
    env = gym.make(env_id)
    task = env_id.split("/")[1].split("-")[0]
    assert env.spec.reward_threshold == REWARD_THRESHOLDS[task]
    # below the best return of an episode (1 per step) and above what a fall at mid-episode gets
    assert MAX_EPISODE_STEPS / 2 < env.spec.reward_threshold < MAX_EPISODE_STEPS
    assert env.get_wrapper_attr("max_episode_steps") == MAX_EPISODE_STEPS
    assert env.spec.max_episode_steps == MAX_EPISODE_STEPS
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    assert vec.get_attr("max_episode_steps") == (MAX_EPISODE_STEPS,) * 2
    assert UnicycleEnv(max_episode_steps=7).max_episode_steps == 7
    assert UnicycleEnv().max_episode_steps is None  # built by hand: no time limit anywhere


def test_vector_spec_to_json_with_an_autoreset_mode_and_back():
    vec = gym.make_vec("unicycle/Ride-v1", num_envs=3, vectorization_mode="vector_entry_point",
                       autoreset_mode=AutoresetMode.SAME_STEP)
    text = vec.spec.to_json()
    assert json.loads(text)["kwargs"]["autoreset_mode"] == "SameStep"
    again = gym.make_vec(gym.envs.registration.EnvSpec.from_json(text))
    assert again.autoreset_mode is AutoresetMode.SAME_STEP and again.num_envs == 3
    assert again.spec.to_json() == text


def test_render_without_a_render_mode_warns_like_gymnasium():
    for env in (gym.make("unicycle/Balance-v1"),
                gym.make_vec("unicycle/Balance-v1", num_envs=2,
                             vectorization_mode="vector_entry_point")):
        env.reset(seed=0)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert env.render() is None
        assert any("render_mode" in str(w.message) for w in caught), caught


def test_unknown_keyword_is_pythons_type_error():
    with pytest.raises(TypeError) as e:
        gym.make("unicycle/Ride-v1", frameskip=1)
    assert "got an unexpected keyword argument 'frameskip'" in str(e.value)


# ---- torchrl -------------------------------------------------------------------------------

def _torchrl():
    pytest.importorskip("torch", reason="torchrl tests: torch (CPU build) is not installed")
    return pytest.importorskip("torchrl", reason="torchrl tests: torchrl is not installed")


@pytest.mark.parametrize("env_id", IDS)
def test_torchrl_gym_env_on_every_id(env_id):
    _torchrl()
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(env_id)  # passes frameskip=1 and drops it on our TypeError
    check_env_specs(env)
    n_obs = 13 if "Ride" in env_id else 10
    assert env.observation_spec["observation"].shape == (n_obs,)
    assert env.action_spec.shape == (4,)
    if env_id.endswith("-v1"):
        assert float(env.action_spec.space.high.max()) == 1.0
    td = env.rollout(50)
    assert td["next", "reward"].shape == (50, 1) or bool(td["next", "done"].any())
    env.close()


def test_torchrl_frame_skip_collector_serial_env_and_native_vector_env():
    _torchrl()
    import torch
    from torchrl.collectors import Collector
    from torchrl.envs import GymEnv, GymWrapper, SerialEnv
    from torchrl.envs.utils import check_env_specs

    # frame_skip: torchrl repeats the action itself (the env's own option is `frame_skip`)
    env = GymEnv("unicycle/Balance-v1", frame_skip=2)
    assert env.wrapper_frame_skip == 2
    td = env.reset()
    td = env.rand_step(td)
    assert abs(env._env.unwrapped.sim.batch.time[0] - 0.02) < 1e-12  # two 10 ms control steps

    # a collector with torchrl's random policy: frames as asked, finite rewards
    col = Collector(GymEnv("unicycle/Ride-v1"), policy=None, frames_per_batch=300,
                    total_frames=600)
    batches = list(col)
    col.shutdown()
    assert [b.numel() for b in batches] == [300, 300]
    assert all(torch.isfinite(b["next", "reward"]).all() for b in batches)

    # from_pixels: torchrl makes the env with render_mode="rgb_array" and reads render()
    px = GymEnv("unicycle/Balance-v1", from_pixels=True, pixels_only=False)
    td = px.rollout(3)
    assert td["pixels"].shape == (3, 400, 400, 3) and td["pixels"].dtype == torch.uint8
    assert td["pixels"][0].float().std() > 5  # a drawing, not a blank canvas
    px.close()

    s = SerialEnv(2, lambda: GymEnv("unicycle/Balance-v1"))
    check_env_specs(s)
    s.close()

    # the native vector env: torchrl takes gymnasium >= 1.1 vector envs in SAME_STEP/DISABLED
    for mode in (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
        vec = gym.make_vec("unicycle/Ride-v1", num_envs=4, vectorization_mode="vector_entry_point",
                           autoreset_mode=mode)
        w = GymWrapper(vec)
        check_env_specs(w)
        td = w.rollout(1100, break_when_any_done=False)  # past the 1000-step time limit
        assert td.shape == (4, 1100)
        done = td["next", "done"].squeeze(-1)
        assert done.any(dim=1).all()  # every env ended an episode (fall or time-out) and went on
        assert torch.isfinite(td["next", "observation"]).all()
        w.close()


def test_torchrl_num_envs_runs_async_workers_that_import_unicycle():
    """GymEnv(id, num_envs=n) builds a gymnasium AsyncVectorEnv (spawned workers): the
    "unicycle:" prefix makes each worker import unicycle (docs/rl.md)."""
    _torchrl()
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv("unicycle:unicycle/Balance-v1", num_envs=2)
    assert tuple(env.batch_size) == (2,)
    check_env_specs(env)
    td = env.rollout(20)
    assert np.isfinite(td["next", "reward"].numpy()).all()
    env.close()

