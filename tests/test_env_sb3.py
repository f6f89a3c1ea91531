"""The Stable-Baselines3 adapter against SB3's own expectations (optional: `.[rl]`)."""

import pickle

import gymnasium as gym
import numpy as np
import pytest

import unicycle

# without torch's CPU build (see the Makefile's TORCH_CPU) `make test` installs neither torch
# nor SB3, and these tests are skipped by this name
pytest.importorskip("torch", reason="SB3 tests: torch (CPU build) is not installed")
sb3 = pytest.importorskip("stable_baselines3", reason="SB3 tests: stable-baselines3 is not "
                          "installed (pip install '.[rl]')")
from stable_baselines3.common.env_checker import check_env as sb3_check_env  # noqa: E402
from stable_baselines3.common.vec_env import (  # noqa: E402
    SubprocVecEnv,
    VecCheckNan,
    VecEnv,
    VecMonitor,
)

from unicycle.sb3 import UnicycleVecEnv, make_vec_env  # noqa: E402

N = 4


def test_sb3_check_env_on_the_single_env():
    for env_id in ("unicycle/Balance-v0", "unicycle/Ride-v0"):
        sb3_check_env(gym.make(env_id, normalized_actions=True).unwrapped, warn=False)


def test_vecenv_same_step_reset_terminal_observation_and_timelimit():
    venv = make_vec_env("unicycle/Balance-v0", num_envs=N, seed=3, max_episode_steps=20)
    assert isinstance(venv, VecEnv) and venv.num_envs == N
    ref = gym.make_vec("unicycle/Balance-v0", num_envs=N, max_episode_steps=20)
    obs = venv.reset()
    robs, _ = ref.reset(seed=3)
    assert np.array_equal(obs, robs) and obs.dtype == np.float32
    venv.venv.sim.batch.state[1, 11 + unicycle.IDX["beta"]] += 0.8  # env 1 falls
    ref.sim.batch.state[1, 11 + unicycle.IDX["beta"]] += 0.8
    zero = np.zeros((N, 4), dtype=np.float32)
    falls = timeouts = 0
    for _ in range(45):
        obs, rew, dones, infos = venv.step(zero)
        robs, _rr, rte, rtr, _ = ref.step(zero)
        assert rew.dtype == np.float32 and dones.dtype == np.bool_ and len(infos) == N
        for i in range(N):
            if dones[i]:
                assert np.array_equal(infos[i]["terminal_observation"], robs[i])
                assert infos[i]["TimeLimit.truncated"] == bool(rtr[i] and not rte[i])
                assert abs(obs[i, 1]) < 0.2  # already the next episode's first observation
                falls += rte[i]
                timeouts += infos[i]["TimeLimit.truncated"]
                robs, *_ = ref.step(zero)  # the NEXT_STEP reference catches up
                break
            assert "terminal_observation" not in infos[i]
            assert np.array_equal(obs[i], robs[i])
        else:
            continue
        break
    assert falls + timeouts >= 1


def test_vec_check_nan_monitor_and_ppo_learn():
    venv = VecCheckNan(VecMonitor(UnicycleVecEnv(num_envs=N, normalized_actions=True,
                                                 max_episode_steps=30)), raise_exception=True)
    venv.seed(0)
    model = sb3.PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0,
                    device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    assert venv.get_attr("max_episode_steps") == [30] * N
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * N


def test_subproc_vec_env_builds_envs_by_id():
    """A distributed engine only needs the id and kwargs: the env functions pickle."""
    fns = [lambda: gym.make("unicycle/Balance-v0", actuation="pattern1") for _ in range(2)]
    pickle.dumps(gym.make("unicycle/Balance-v0", actuation="pattern1"))
    venv = SubprocVecEnv(fns, start_method="fork")  # fork: children inherit the batch engine
    try:
        venv.seed(5)
        obs = venv.reset()
        assert obs.shape == (2, 10)
        obs, rew, _dones, infos = venv.step(np.zeros((2, 3)))
        assert rew.shape == (2,) and "status" in infos[0]
    finally:
        venv.close()


def test_render_tiles_the_frames_and_vec_video_recorder_records(tmp_path):
    pytest.importorskip("moviepy")
    from stable_baselines3.common.vec_env import VecVideoRecorder

    venv = make_vec_env("unicycle/Ride-v1", num_envs=3, seed=0, render_mode="rgb_array")
    venv.reset()
    frames = venv.get_images()
    assert len(frames) == 3 and all(f.shape == (400, 400, 3) and f.dtype == np.uint8
                                    for f in frames)
    big = venv.render()  # SB3 tiles the 3 frames into a 2 x 2 grid
    assert big.shape == (800, 800, 3) and big.dtype == np.uint8
    assert (big[:400, :400] == frames[0]).all() and (big[400:, :400] == frames[2]).all()
    assert (big[400:, 400:] == 0).all()  # the empty fourth tile
    assert frames[0].std() > 5  # a drawing, not a blank canvas
    venv.close()

    venv = make_vec_env("unicycle/Ride-v1", num_envs=2, seed=0, render_mode="rgb_array",
                        render_envs=[0])
    rec = VecVideoRecorder(venv, str(tmp_path), record_video_trigger=lambda step: step == 0,
                           video_length=20, name_prefix="ride")
    rec.reset()
    for _ in range(25):
        rec.step(np.zeros((2, 4), np.float32))
    rec.close()
    (video,) = tmp_path.glob("ride*.mp4")
    assert video.stat().st_size > 1000
    import imageio.v3 as iio

    assert iio.improps(video).shape[0] >= 20  # the frames it was asked to record
