"""`UnicycleEnv`: one unicycle as a `gymnasium.Env` (the shared kernel `EnvBatch` with n = 1)."""

from __future__ import annotations

import inspect
from typing import ClassVar

import gymnasium as gym
import numpy as np

from .env_batch import Env0Renderer, EnvBatch
from .spaces import action_space, observation_space


def check_reset_options(options):
    """gymnasium's reset options: None or a dict, refused by name before anything is reset"""
    if options is not None and not isinstance(options, dict):
        raise TypeError(f"options: expected a dict or None, got {type(options).__name__}")


def check_options(env, options, extra="task, render_mode, max_episode_steps"):
    """A TypeError for an unknown keyword, worded as Python words it ("UnicycleEnv.__init__()
    got an unexpected keyword argument 'foo'") and then listing the env's options. The wording
    matters beyond the reader: libraries probe constructors by it (torchrl's `GymEnv` passes
    `frameskip=` and drops it only on that message). Checked before `EnvBatch`, an internal
    class, would name itself."""
    known = [k for k in inspect.signature(EnvBatch).parameters
             if k not in ("n", "task", "max_steps")]
    unknown = [k for k in options if k not in known]  # in the caller's order, as Python does
    if unknown:
        more = (f" (and {', '.join(map(repr, unknown[1:]))})" if len(unknown) > 1 else "")
        raise TypeError(f"{env}.__init__() got an unexpected keyword argument {unknown[0]!r}"
                        f"{more}; the options are {extra}, {', '.join(known)} (docs/rl.md)")


class UnicycleEnv(gym.Env):
    """One unicycle on a task (`"balance"` or `"ride"`).

    Observation: float32 `Box`, the task's `obs_names` (angles in rad, rates in rad/s, speeds
    in m/s). Action: float32 `Box` of motor torques in N m, the pattern's `ACTUATORS` order,
    bounded by `torque_limit` (or [-1, 1] times the limits when `normalized_actions`); an
    action outside the Box is clipped to it, a wrong shape or a NaN/inf raises ValueError.
    A step is one control period `dt * frame_skip` and one call into C
    (`EnvBatch.step_single_env`: the batch step, observation, reward, fall and time-out
    together).
    Terminated on a fall (`EnvBatch.fallen`); truncation after `max_episode_steps` if given (the
    registered ids leave it to gymnasium's `TimeLimit`). `info`: `status` (the batch's code,
    0 healthy, 4 fell past the tilt limit), `time` (s).
    Options (keyword arguments of `gym.make(id, ...)`; docs/rl.md "Construction options"):
        actuation: "pattern1" | "pattern2" (default) | "all": the motors the action drives
        dt: physics step (s), default 0.01; frame_skip: physics steps per control step (1)
        torque_limit: N m, a number, one per actuator, or {actuator: limit}
            (default `unicycle.envs.TORQUE_LIMITS`)
        normalized_actions: actions in [-1, 1] times the limits (default False: N m)
        max_episode_steps: truncation (the registered ids: 1000 through gymnasium's TimeLimit)
        init_noise (0.05 rad), init_rate_noise (0.1 rad/s), random_crank (True): the initial
            state's uniform noise on beta, gamma, alpha / on the five free rates / crank angle
        randomize: None, a float f (masses, inertias, e5, e6, r_w, frictions scaled by
            U(1-f, 1+f)) or {Params field: f}
        obs_noise: std of Gaussian noise on the observation (0)
        fall_roll, fall_pitch: |gamma|, |beta| (rad) that end an episode (0.5, 0.5)
        params: a `unicycle.Params` (default Table 1); threads: batch threads
        task_kwargs: the task's own options (`unicycle.envs.tasks`)
        render_mode: None, "rgb_array" or "human"
    (`gym.make` wraps the env: `help(env.unwrapped)` shows this text.)
    """

    metadata: ClassVar[dict] = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(self, task="balance", render_mode=None, max_episode_steps=None, **options):
        check_options(type(self).__name__, options)
        self._kwargs = dict(task=task, render_mode=render_mode,
                            max_episode_steps=max_episode_steps, **options)
        self.sim = EnvBatch(1, task=task, max_steps=max_episode_steps, **options)
        self.metadata = dict(self.metadata, render_fps=round(1.0 / self.sim.control_dt))
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: expected one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        self.render_mode = render_mode
        self._max_episode_steps = max_episode_steps
        self.observation_space = observation_space(self.sim)
        self.action_space = action_space(self.sim)
        self._render = Env0Renderer(self.sim, self.render_mode)
        self._bind_step()

    @property
    def max_episode_steps(self):
        """The episode length: the constructor's `max_episode_steps` (this env truncates),
        else the registered one of the id `gym.make` built it from (1000, what gymnasium's
        `TimeLimit` truncates at), else None; so `env.get_wrapper_attr("max_episode_steps")`
        is 1000 on a registered id, as on the vector env. gymnasium does not tell the env a
        `gym.make(id, max_episode_steps=n)` override, which only `env.spec.max_episode_steps`
        (the outer wrapper's spec) shows."""
        if self._max_episode_steps is not None or self.spec is None:
            return self._max_episode_steps
        registered = gym.registry.get(self.spec.id)
        return None if registered is None else registered.max_episode_steps

    def _bind_step(self):
        """`step` as the C call itself (`_core.Task.step_single_env`, no Python frame around it)
        when nothing is to be done around it (no observation noise, no human rendering, no
        subclass's own `step`); called again whenever the kernel is rebuilt."""
        self.__dict__.pop("step", None)
        if (type(self).step is UnicycleEnv.step and self.sim.obs_noise == 0
                and self.render_mode != "human" and self.sim.task_config.kernel_only):
            self.step = self.sim.task_kernel.step_single_env

    def _info(self):
        return {"status": int(self.sim.batch.status[0]), "time": float(self.sim.batch.time[0])}

    def reset(self, *, seed=None, options=None):
        """gymnasium's reset; `options={"state": x}` starts from the 22-state x = (q, qd)
        instead of a random one (e.g. the paper's, `unicycle.simulation.paper_initial_state`):
        its loops must be closed within `unicycle.model.LOOP_TOLERANCE`; it is projected."""
        check_reset_options(options)
        super().reset(seed=seed)
        sim = self.sim
        sim.seed([self.np_random], self.np_random)
        sim.reset_all()
        if sim.randomize:  # new parameters made a new kernel: bind its step
            self._bind_step()
        if options and options.get("state") is not None:
            self._set_state(options["state"])
        if self.render_mode == "human":
            self.render()
        return sim.observe()[0], self._info()

    def _set_state(self, x):
        from ..model import LOOP_TOLERANCE, NQ, loop_gap

        x = np.asarray(x, dtype=np.float64)
        if x.shape != (2 * NQ,) or not np.all(np.isfinite(x)):
            raise ValueError(f"options['state']: expected 22 finite values (q, qd), got shape "
                             f"{x.shape}")
        model = self.sim.model(0)
        gap = loop_gap(model, x[:NQ])
        if gap > LOOP_TOLERANCE:
            raise ValueError(f"options['state']: its leg loops are open by {gap:.3g} m (> "
                             f"LOOP_TOLERANCE = {LOOP_TOLERANCE:g} m): build q with "
                             f"Model.assemble()")
        q, qd = model.project(x[:NQ], x[NQ:])
        self.sim.batch.reset(index=[0], state=np.concatenate([q, qd]))

    def step(self, action):
        """gymnasium's step (one call into C: `EnvBatch.step_single_env`)."""
        out = self.sim.step_single_env(action)
        if self.render_mode == "human":
            self.render()
        return out

    def render(self):
        return self._render.render()

    def close(self):
        self._render.close()

    # pickling: rebuild from the constructor's kwargs, then restore the state and generators
    def __getstate__(self):
        return {"kwargs": self._kwargs, "sim": self.sim.snapshot(), "spec": self.spec,
                "np_random": None if self._np_random is None
                else self._np_random.bit_generator.state}

    def __setstate__(self, s):
        self.__init__(**s["kwargs"])
        self.spec = s.get("spec")
        if s["np_random"] is not None:
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = s["np_random"]
            self.sim.seed([self._np_random], self._np_random)
        self.sim.restore(s["sim"])
        self._bind_step()
