"""rgb_array rendering feeds gymnasium's RecordVideo (needs moviepy)."""

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("moviepy")

import unicycle  # noqa: E402,F401  (registers the ids)


def test_record_video_writes_an_mp4(tmp_path):
    env = gym.make("unicycle/Balance-v0", render_mode="rgb_array", max_episode_steps=30)
    env = gym.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda e: True,
                                   disable_logger=True)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 5  # something is drawn, not a blank canvas
    for _ in range(30):
        _, _, te, tr, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        if te or tr:
            break
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
