"""`UnicycleEnv`: one unicycle as a `gymnasium.Env` (the shared kernel `Sim` with n = 1)."""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import numpy as np

from .core import Env0Renderer, Sim
from .spaces import action_space, observation_space


class UnicycleEnv(gym.Env):
    """One unicycle on a task (`"balance"` or `"ride"`).

    Observation: float32 `Box`, the task's `obs_names` (angles in rad, rates in rad/s, speeds
    in m/s). Action: float32 `Box` of motor torques in N m, the pattern's `ACTUATORS` order,
    bounded by `torque_limit` (or [-1, 1] times the limits when `normalized_actions`); an
    action outside the Box is clipped to it, a wrong shape or a NaN/inf raises ValueError.
    A step is one control period `dt * frame_skip` and one call into C (`Sim.step1`: the
    batch step, observation, reward, fall and time-out together).
    Terminated on a fall (`Sim.fallen`); truncation after `max_episode_steps` if given (the
    registered ids leave it to gymnasium's `TimeLimit`). `info`: `status` (the batch's code,
    0 healthy, 4 fell past the tilt limit), `time` (s).
    Options: see `Sim` and docs/rl.md.
    """

    metadata: ClassVar[dict] = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(self, task="balance", render_mode=None, max_episode_steps=None, **options):
        self._kwargs = dict(task=task, render_mode=render_mode,
                            max_episode_steps=max_episode_steps, **options)
        self.sim = Sim(1, task=task, max_steps=max_episode_steps, **options)
        self.metadata = dict(self.metadata, render_fps=round(1.0 / self.sim.control_dt))
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: expected one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        self.render_mode = render_mode
        self.max_episode_steps = max_episode_steps
        self.observation_space = observation_space(self.sim)
        self.action_space = action_space(self.sim)
        self._render = Env0Renderer(self.sim, self.render_mode)

    def _info(self):
        return {"status": int(self.sim.batch.status[0]), "time": float(self.sim.batch.time[0])}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.sim.seed([self.np_random], self.np_random)
        self.sim.reset_all()
        if self.render_mode == "human":
            self.render()
        return self.sim.observe()[0], self._info()

    def step(self, action):
        out = self.sim.step1(action)
        if self.render_mode == "human":
            self.render()
        return out

    def render(self):
        return self._render.render()

    def close(self):
        self._render.close()

    # pickling: rebuild from the constructor's kwargs, then restore the state and generators
    def __getstate__(self):
        return {"kwargs": self._kwargs, "sim": self.sim.snapshot(),
                "np_random": None if self._np_random is None
                else self._np_random.bit_generator.state}

    def __setstate__(self, s):
        self.__init__(**s["kwargs"])
        if s["np_random"] is not None:
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = s["np_random"]
            self.sim.seed([self._np_random], self._np_random)
        self.sim.restore(s["sim"])
