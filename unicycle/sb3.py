"""Stable-Baselines3 adapter: SB3's `VecEnv` interface over the native `UnicycleVectorEnv`.

SB3 does not take a gymnasium `VectorEnv`; its `VecEnv` resets a finished env in the same
step and reports the last observation as `info["terminal_observation"]`, with
`info["TimeLimit.truncated"]` telling a time-out from a fall. The adapter runs the native env
in gymnasium's SAME_STEP autoreset mode and translates. Needs `pip install unicycle[rl]`.

    from unicycle.sb3 import make_vec_env
    venv = make_vec_env("unicycle/Balance-v1", num_envs=16, seed=0)
    model = stable_baselines3.PPO("MlpPolicy", venv)
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv

from .envs.vector import UnicycleVectorEnv


class UnicycleVecEnv(VecEnv):
    """SB3 `VecEnv` over a `UnicycleVectorEnv` (constructed here with the given kwargs)."""

    def __init__(self, num_envs=16, task="balance", **kwargs):
        kwargs["autoreset_mode"] = AutoresetMode.SAME_STEP
        self.venv = UnicycleVectorEnv(num_envs=num_envs, task=task, **kwargs)
        self.render_mode = self.venv.render_mode
        super().__init__(num_envs, self.venv.single_observation_space,
                         self.venv.single_action_space)
        # the native env's render modes and frame rate (1 / control dt): VecVideoRecorder
        # writes its videos at metadata["render_fps"], 30 when missing
        self.metadata = {**getattr(self, "metadata", {}),
                         "render_modes": list(self.venv.metadata["render_modes"]),
                         "render_fps": self.venv.metadata["render_fps"]}
        self._actions = None

    def reset(self):
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions):
        self._actions = np.asarray(actions).reshape(self.num_envs, -1)

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos = [{"status": int(s)} for s in info["status"]]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), dones, infos

    def seed(self, seed=None):
        """Seeds the next reset: env i gets stream i of `SeedSequence(seed).spawn`."""
        self._seeds = [seed] * self.num_envs
        return self._seeds

    def close(self):
        self.venv.close()

    def get_images(self):
        """One (H, W, 3) frame per env of the native env's `render_envs` (default every env;
        `make_vec_env(..., render_envs=[0])` draws only the first, a few ms less per frame),
        which SB3's `render()` tiles and `VecVideoRecorder` records."""
        if self.venv.render_mode != "rgb_array":
            return [None] * self.num_envs
        return list(self.venv.render())

    # attribute access: the native env is one object for all envs
    def _targets(self, indices):
        return list(range(self.num_envs)) if indices is None else list(
            np.atleast_1d(np.arange(self.num_envs)[indices]))

    def get_attr(self, attr_name, indices=None):
        value = getattr(self.venv, attr_name)
        return [value for _ in self._targets(indices)]

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._targets(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._targets(indices)]


def make_vec_env(env_id="unicycle/Balance-v1", num_envs=16, seed=None, **kwargs):
    """An SB3 `VecEnv` of a registered unicycle id (its spec's kwargs and episode length)."""
    import gymnasium

    spec = gymnasium.spec(env_id)
    opts = dict(spec.kwargs)
    opts.setdefault("max_episode_steps", spec.max_episode_steps)
    opts.update(kwargs)
    venv = UnicycleVecEnv(num_envs=num_envs, **opts)
    if seed is not None:
        venv.seed(seed)
    return venv
