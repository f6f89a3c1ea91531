"""`UnicycleVectorEnv`: num_envs unicycles as a natively vectorized `gymnasium.vector.VectorEnv`.

A step is one call into the C batch for all envs. Autoreset (`metadata["autoreset_mode"]`):
- NEXT_STEP (default): an env that terminated or truncated is put back to a fresh initial
  state by the C step *after* the one that ended it (the batch's `reset_mask`); that step
  returns the reset observation, reward 0, terminated = truncated = False, and the final
  observation is the one returned with terminated/truncated = True (gymnasium 1.x semantics).
- SAME_STEP: a done env is reset in the same step; its final observation and info are in
  `info["final_obs"]` / `info["final_info"]` with masks `_final_obs` / `_final_info`.
- DISABLED: no autoreset; reset envs with `reset(options={"reset_mask": mask})`.
`info` follows gymnasium's vector convention: `status` (n,) int32 and `time` (n,) float64, each
with its `_`-mask (all True: every env reports them).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .env_batch import Env0Renderer, EnvBatch
from .single import check_options, check_reset_options
from .spaces import action_space, observation_space

#: what `set_attr` refuses: set after construction they would change nothing the C batch
#: and task kernel step with (make a new env instead)
FIXED = frozenset({"num_envs", "single_observation_space", "single_action_space",
                   "observation_space", "action_space", "sim", "metadata", "autoreset_mode",
                   "render_envs", "render_mode"})


class UnicycleVectorEnv(VectorEnv):
    """`num_envs` unicycles on one task, stepped by one call into C (the module docstring
    says how autoreset works).

    Options: those of the single env (`EnvBatch`, docs/rl.md: actuation, dt, frame_skip,
    torque_limit, init_noise, randomize, obs_noise, normalized_actions, ...), plus
    `autoreset_mode` (an `AutoresetMode`) and `render_envs`: the envs `render()` draws,
    None (default) for every env, or a sequence of env indices.

    `render()` follows `gymnasium.vector.VectorEnv`: with `render_mode="rgb_array"` a tuple
    of (H, W, 3) uint8 frames, one per rendered env (num_envs of them by default; each is a
    matplotlib drawing, a few ms, so pass `render_envs=[0]` for a large batch); with
    `"human"` the first rendered env is shown in a window (or the Jupyter output) after every
    step and `render()` returns None.

    `call`, `get_attr`, `set_attr` follow `SyncVectorEnv`'s signatures. There are no
    sub-env objects: they act on this one env and return `num_envs` copies of the result,
    so code written for a `SyncVectorEnv` gets its tuple of one value per env.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array", "human"], "render_fps": 100,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs=1, task="balance", max_episode_steps=1000,
                 autoreset_mode=AutoresetMode.NEXT_STEP, render_mode=None, render_envs=None,
                 **options):
        check_options(type(self).__name__, options, "num_envs, task, max_episode_steps, "
                      "autoreset_mode, render_mode, render_envs")
        self._kwargs = dict(num_envs=num_envs, task=task, max_episode_steps=max_episode_steps,
                            autoreset_mode=autoreset_mode, render_mode=render_mode,
                            render_envs=render_envs, **options)
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs: expected an int >= 1, got {num_envs!r}")
        if int(num_envs) < 1:
            raise ValueError(f"num_envs: expected an int >= 1, got {num_envs}")
        self._num_envs = int(num_envs)
        # as gymnasium's TimeLimit refuses it for the single env (None: no truncation)
        if max_episode_steps is not None and (
                isinstance(max_episode_steps, bool)
                or not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps: expected None or an int >= 1, got "
                             f"{max_episode_steps!r}")
        self._stepped_ready = False  # reset() called: gymnasium refuses a step before it
        self.sim = EnvBatch(self.num_envs, task=task, max_steps=max_episode_steps, **options)
        mode = AutoresetMode(autoreset_mode)
        self.metadata = dict(self.metadata, autoreset_mode=mode,
                             render_fps=round(1.0 / self.sim.control_dt))
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: expected one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        self.render_mode = render_mode
        self._max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.single_observation_space = observation_space(self.sim)
        self.single_action_space = action_space(self.sim)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._done = np.zeros(self.num_envs, dtype=bool)
        self._ones = np.ones(self.num_envs, dtype=bool)  # the info masks' template (copied)
        self._seeded = False
        if render_envs is None:
            self.render_envs = tuple(range(self.num_envs))
        else:
            self.render_envs = tuple(int(i) for i in np.atleast_1d(render_envs))
            if not self.render_envs or not all(0 <= i < self.num_envs for i in self.render_envs):
                raise ValueError(f"render_envs: expected None or env indices in "
                                 f"[0, {self.num_envs}), got {render_envs!r}")
        self._render = Env0Renderer(self.sim, self.render_mode)

    @property
    def spec(self):
        """The `EnvSpec` `gym.make_vec` set, with an `AutoresetMode` argument stored as its
        string value (which the constructor takes too), so `spec.to_json()` works and
        `gym.make_vec(spec)` builds the same env."""
        return self.__dict__.get("_spec")

    @spec.setter
    def spec(self, spec):
        mode = None if spec is None else spec.kwargs.get("autoreset_mode")
        if isinstance(mode, AutoresetMode):
            spec = dataclasses.replace(spec, kwargs={**spec.kwargs, "autoreset_mode": mode.value})
        self.__dict__["_spec"] = spec

    @property
    def autoreset_mode(self):
        return self.metadata["autoreset_mode"]

    @property
    def num_envs(self) -> int:
        """The number of envs, fixed at construction (the C batch is allocated for it)."""
        return self._num_envs

    @num_envs.setter
    def num_envs(self, value):
        raise AttributeError(f"num_envs: fixed at construction ({self._num_envs}); make a new "
                             f"env with num_envs={value!r}")

    @property
    def max_episode_steps(self):
        """Truncation after this many steps since an env's reset (None: never); settable
        (`set_attr` too), applied by the C task kernel from the next step on."""
        return self._max_episode_steps

    @max_episode_steps.setter
    def max_episode_steps(self, value):
        count = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
        if value is not None and not (count and value >= 0):
            raise ValueError(f"max_episode_steps: expected None or an int >= 0, got {value!r}")
        self.sim.set_max_steps(0 if value is None else int(value))
        self._max_episode_steps = None if value is None else int(value)

    def _info(self):
        b, ones = self.sim.batch, self._ones
        return {"status": b.status.copy(), "_status": ones.copy(), "time": b.time.copy(),
                "_time": ones.copy()}

    def _seed(self, seed):
        n = self.num_envs
        if isinstance(seed, (list, tuple, np.ndarray)):
            # per-env seeds: env i's stream is exactly a single env's `reset(seed=seed[i])`
            if len(seed) != n:
                raise ValueError(f"seed: expected an int, None or {n} ints, got {len(seed)}")
            for s in seed:
                if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
                    raise ValueError(f"seed: expected an int, None or {n} ints >= 0, got "
                                     f"{s!r} in the sequence")
            rngs = [np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(s))))
                    for s in seed]
            noise = np.random.Generator(np.random.PCG64(
                np.random.SeedSequence([int(s) for s in seed])))
        else:
            children = np.random.SeedSequence(seed).spawn(n + 1)
            rngs = [np.random.Generator(np.random.PCG64(c)) for c in children[:n]]
            noise = np.random.Generator(np.random.PCG64(children[n]))
        self.sim.seed(rngs, noise)
        self._seeded = True

    def reset(self, *, seed=None, options=None):
        check_reset_options(options)
        if isinstance(seed, np.integer):
            seed = int(seed)  # gymnasium's seeding takes Python ints only
        super().reset(seed=seed if isinstance(seed, int) else None)
        if seed is not None or not self._seeded:
            self._seed(seed)
        mask = None if options is None else options.get("reset_mask")
        if mask is None:
            self.sim.reset_all()
            self._done[:] = False
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask']: expected a bool array of shape "
                                 f"({self.num_envs},), got {mask.dtype} {mask.shape}")
            self.sim.reset_now(mask)
            self._done[mask] = False
        self._stepped_ready = True
        return self.sim.observe(), self._info()

    def step(self, actions):
        if not self._stepped_ready:
            from gymnasium.error import ResetNeeded

            raise ResetNeeded("step: call reset() before the first step (gymnasium's order)")
        sim, mode, reset = self.sim, self.metadata["autoreset_mode"], self._done
        if mode is AutoresetMode.NEXT_STEP and reset.any():
            sim.check_actions(actions)  # checked and loaded before the resets draw
            sim.prepare_autoreset(reset)
            obs, reward, terminated, truncated = sim.step_loaded(reset.copy())
        else:
            obs, reward, terminated, truncated = sim.step(actions)
        info = self._info()
        done = terminated | truncated
        if mode is AutoresetMode.SAME_STEP and done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = obs[i]
            final_info = {k: v.copy() for k, v in info.items()}
            for k in ("_status", "_time"):
                final_info[k] = done.copy()
            sim.reset_now(done)
            obs = sim.observe()
            info = self._info()
            info.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info,
                        _final_info=done.copy())
        self._done = done
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def render(self):
        """rgb_array: a tuple of (H, W, 3) uint8 frames, one per env of `render_envs`
        (default every env); human: shows the first of them, returns None."""
        if self.render_mode == "human":
            return self._render.render(self.render_envs[0])
        if self.render_mode is None:
            return self._render.render()  # gymnasium's warning, None
        return tuple(self._render.render(i) for i in self.render_envs)

    def call(self, name, *args, **kwargs):
        """`getattr(self, name)(*args, **kwargs)` (or the attribute when it is not callable),
        as a tuple of `num_envs` copies; `call("render")` is `render()`."""
        if name == "render":
            return self.render()
        value = getattr(self, name)
        if callable(value):
            value = value(*args, **kwargs)
        return (value,) * self.num_envs

    def get_attr(self, name):
        """The attribute `name` of this env, as a tuple of `num_envs` copies."""
        return (getattr(self, name),) * self.num_envs

    def set_attr(self, name, values):
        """Sets attribute `name`. `values`: one value, or a list/tuple of `num_envs` values
        that must all be equal (one env object holds every env: a per-env value does not
        exist; per-env parameters are `EnvBatch` options such as `randomize`)."""
        if isinstance(values, (list, tuple)):
            if len(values) != self.num_envs:
                raise ValueError(f"values: expected one value or {self.num_envs} values, got "
                                 f"{len(values)}")
            if any(v is not values[0] and v != values[0] for v in values[1:]):
                raise ValueError(f"values: the native vector env holds one {name!r} for all "
                                 f"its envs; got different values per env")
            values = values[0]
        if name in FIXED:
            raise AttributeError(f"set_attr: {name!r} is fixed at construction (the C batch and "
                                 f"task are made for it): make a new env with {name}={values!r}")
        setattr(self, name, values)

    def close_extras(self, **kwargs):
        self._render.close()

    def __getstate__(self):
        return {"kwargs": self._kwargs, "sim": self.sim.snapshot(), "done": self._done.copy(),
                "seeded": self._seeded, "ready": self._stepped_ready,
                "max_episode_steps": self._max_episode_steps}

    def __setstate__(self, s):
        self.__init__(**s["kwargs"])
        if s["seeded"]:
            self._seed(0)  # generators of the right type; their states are restored next
        self.sim.restore(s["sim"])
        self._done[:] = s["done"]
        self._stepped_ready = s.get("ready", True)
        if "max_episode_steps" in s:
            self.max_episode_steps = s["max_episode_steps"]
