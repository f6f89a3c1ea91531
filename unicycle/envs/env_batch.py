"""The one kernel behind both envs: a `unicycle.Batch` and the C task kernel over it
(`_core.Task`: actions to torques, the batch step, observations, rewards, falls and
time-outs in one call; the resets' draws and assembly in another, continuing each env's
NumPy generator), plus the seeding and parameter randomization, which stay in NumPy.
`UnicycleEnv` is this with n = 1 and `UnicycleVectorEnv` with n = num_envs, so the two cannot
drift apart.
"""

from __future__ import annotations

import numpy as np

from .. import _core
from .. import model as _model
from ..model import NQ, TORQUE_LIMITS, torque_limits  # noqa: F401  (TORQUE_LIMITS re-exported)
from ..params import Params, columns
from .tasks import TASKS

NX = 2 * NQ

#: the Params fields a float `randomize` scales (each env, one factor per field)
RANDOMIZED = ("m_w", "m_b", "m_1", "m_2", "m_t", "e5", "e6", "r_w", "I_w", "I_b", "I_1", "I_2",
              "I_t", "f_psi", "f_alpha", "f_beta", "f_th1", "f_th2", "f_th3", "f_th4", "f_eta")


def _columns(name):
    try:
        return columns(name)
    except KeyError:
        raise ValueError(f"randomize: unknown Params field {name!r}") from None


class EnvBatch:
    """`n` unicycles on one task. Construction options are documented in `docs/rl.md`.

    What it holds: `batch` (the `unicycle.Batch`), `task_kernel` (the C task kernel over it,
    a `unicycle._core.Task`: one call per step, the resets' draws in another; it sets the
    batch's tilt limits to `fall_roll`, `fall_pitch`), `task_config` (the task's Python
    configuration, a `tasks.Task`: observation names and bounds, weights, command ranges,
    and the hooks this calls around the kernel, which hold any per-env state the task keeps
    in Python)."""

    def __init__(self, n, task="balance", actuation="pattern2", dt=0.01, frame_skip=1,
                 torque_limit=None, init_noise=0.05, init_rate_noise=0.1, random_crank=True,
                 randomize=None, obs_noise=0.0, fall_roll=0.5, fall_pitch=0.5, params=None,
                 normalized_actions=False, threads=None, task_kwargs=None, max_steps=None):
        from .. import Batch  # resolved at construction: the C batch engine

        self._Batch = Batch
        if task not in TASKS:
            raise ValueError(f"task: expected one of {sorted(TASKS)}, got {task!r}")
        _model.actuation_code(actuation)
        self.n, self.actuation = int(n), actuation
        self.task_config = TASKS[task](**(task_kwargs or {}))
        self.dt, self.frame_skip = float(dt), int(frame_skip)
        if not (self.dt > 0 and np.isfinite(self.dt)):
            raise ValueError(f"dt: expected a finite time step > 0, got {dt}")
        if self.frame_skip < 1:
            raise ValueError(f"frame_skip: expected an int >= 1, got {frame_skip}")
        self.control_dt = self.dt * self.frame_skip
        self.torque_limit = torque_limits(torque_limit, actuation)
        self.nu = len(self.torque_limit)
        self.init_noise, self.init_rate_noise = float(init_noise), float(init_rate_noise)
        self.random_crank = bool(random_crank)
        self.obs_noise = float(obs_noise)
        self.fall_roll, self.fall_pitch = float(fall_roll), float(fall_pitch)
        if not (0 < self.fall_roll < np.pi / 2 and 0 < self.fall_pitch < np.pi / 2):
            raise ValueError("fall_roll, fall_pitch: expected limits in (0, pi/2) rad (the "
                             f"coordinates are singular at pi/2), got {fall_roll}, {fall_pitch}")
        if not 0 <= self.obs_noise < np.inf:
            raise ValueError(f"obs_noise: expected a finite standard deviation >= 0, got "
                             f"{obs_noise!r}")
        if not 0 <= self.init_noise < min(self.fall_roll, self.fall_pitch):
            raise ValueError(f"init_noise: expected 0 <= init_noise < min(fall_roll, fall_pitch) "
                             f"= {min(self.fall_roll, self.fall_pitch):g} rad (wider, episodes "
                             f"would start fallen), got {init_noise!r}")
        if not 0 <= self.init_rate_noise < np.inf:
            raise ValueError(f"init_rate_noise: expected a finite rate >= 0 (rad/s), got "
                             f"{init_rate_noise!r}")
        self.params = Params() if params is None else params
        if not isinstance(self.params, Params):
            raise TypeError("params: expected unicycle.Params or None, got "
                            f"{type(params).__name__}")
        if randomize is None or randomize == 0:
            self.randomize = {}
        elif isinstance(randomize, dict):
            self.randomize = {k: float(v) for k, v in randomize.items()}
        else:
            self.randomize = {k: float(randomize) for k in RANDOMIZED}
        for k, v in self.randomize.items():
            _columns(k)
            if not 0 <= v < 1:
                raise ValueError(f"randomize[{k!r}]: expected a relative spread in [0, 1), got {v}")
        self.normalized_actions = bool(normalized_actions)
        self.threads = threads
        self.max_steps = 0 if max_steps is None else int(max_steps)
        if self.max_steps < 0:
            raise ValueError(f"max_episode_steps: expected None or an int >= 0, got {max_steps}")
        self.obs_high = self.task_config.obs_high().astype(np.float32)
        self.task_config.attach(self.n)  # the task's own per-env state, if any
        self.task_kernel = None
        self._build(np.tile(self.params.to_array(), (self.n, 1)))
        self.seed([np.random.default_rng(0) for _ in range(self.n)], np.random.default_rng(0))

    # ---- construction and seeding
    def set_max_steps(self, max_steps):
        """Truncation after `max_steps` (0: never) from the next step on, in the C kernel."""
        self.max_steps = int(max_steps)
        self.task_kernel.max_steps = self.max_steps

    def _build(self, rows):
        self.params_rows = rows
        self.batch = self._Batch(self.n, params=rows, dt=self.control_dt, substeps=self.frame_skip,
                                 actuation=self.actuation, threads=self.threads)
        t = self.task_config
        # the kernel clips to the float32 bounds of the observation space
        high = np.asarray(t.kernel_obs_high(), dtype=np.float32).astype(np.float64)
        old, self.task_kernel = self.task_kernel, _core.Task(
            self.batch, t.code, self.torque_limit, high, self.fall_roll, self.fall_pitch,
            normalized=self.normalized_actions, max_steps=self.max_steps,
            init_noise=self.init_noise, init_rate_noise=self.init_rate_noise,
            random_crank=self.random_crank, **t.kernel_options())
        if old is not None:  # commands, schedules and step counts outlive a rebuild
            self.task_kernel.command[:], self.task_kernel.steps[:] = old.command, old.steps
            if old.schedule is not None:
                self.task_kernel.schedule[:] = old.schedule
        t.bind_kernel(self.task_kernel, old)
        self._models = {}

    @property
    def command(self):
        """(n, 2) view: Ride's command per env (v_cmd m/s, alpha_cmd rad); zeros for Balance."""
        return self.task_kernel.command

    @property
    def steps(self):
        """(n,) view: control steps since each env's reset."""
        return self.task_kernel.steps

    def seed(self, rngs, noise_rng):
        """Per-env generators (initial states, commands, parameters) and the observation-noise
        generator."""
        self.rngs, self.noise_rng = list(rngs), noise_rng

    def model(self, i):
        """The `Model` of env i (for assembling its initial states)."""
        if not self.randomize:
            i = 0
        if i not in self._models:
            self._models[i] = _model.Model(Params.from_array(self.params_rows[i]))
        return self._models[i]

    # ---- resets
    def _draw_params(self):
        rows = np.tile(self.params.to_array(), (self.n, 1))
        names = sorted(self.randomize)
        spread = np.array([self.randomize[k] for k in names])
        for i, rng in enumerate(self.rngs):
            f = rng.uniform(1 - spread, 1 + spread)
            for name, fk in zip(names, f):
                rows[i, _columns(name)] *= fk
        return rows

    def reset_all(self):
        """Every env to a fresh initial state (`_core.Task.reset`), each drawn from the env's
        own generator in this order: `init_noise * rng.uniform(-1, 1, 3)` (beta, gamma,
        alpha), `init_rate_noise * rng.uniform(-1, 1, 5)` (the five free rates),
        `rng.uniform(0, 2 pi)` (psi, with `random_crank`), then the task's command (Ride:
        `rng.uniform(*speed_range)`, `rng.uniform(*heading_range)`; RideCommands: its schedule
        next, `tasks.RideCommands`), the same numbers to the bit; the loops closed in C. Then
        the task's `after_reset` hook (Path's path is the kernel's, drawn after the
        command: `tasks.PathFollow`). With `randomize`, each env's
        parameters are drawn first."""
        if self.randomize:
            self._build(self._draw_params())
        self.task_kernel.reset(self.rngs)
        self.task_config.after_reset(self, range(self.n))

    def prepare_autoreset(self, mask):
        """Draw fresh initial states of the envs in `mask` into the batch's `reset_state`,
        which the next C step puts them back to (NEXT_STEP autoreset)."""
        idx = np.flatnonzero(mask)
        self.task_kernel.reset([self.rngs[i] for i in idx], idx, True)
        self.task_config.after_reset(self, idx)

    def reset_now(self, mask):
        """Reset the envs in `mask` immediately (SAME_STEP autoreset)."""
        idx = np.flatnonzero(mask)
        self.task_kernel.reset([self.rngs[i] for i in idx], idx)
        self.task_config.after_reset(self, idx)

    @property
    def schedule(self):
        """(n, 4, SEGMENTS) view of RideCommands' schedules in the kernel (segment start
        times s, speeds m/s, headings rad, ramp durations s), None for the other tasks."""
        return self.task_kernel.schedule

    # ---- stepping: one call into C for the batch step and all the agent sees
    def noise(self, shape):
        """Observation noise of `shape`, or None without it."""
        if self.obs_noise > 0:
            return self.obs_noise * self.noise_rng.standard_normal(shape)
        return None

    def check_actions(self, actions):
        """The actions as the step reads them ((n, nu) float64), or the ValueError it would
        raise (shape, dtype, NaN/inf), without stepping; accepted ones are loaded (clipped
        into the batch's torques, the one copy), so that `step_loaded` then steps them: for
        callers that must validate before drawing resets."""
        return self.task_kernel.load(actions)

    def _step_noise(self, shape):
        """A step's observation noise, after the task's discarded draws (Path-v1's stream)."""
        for _ in range(self.task_config.discarded_noise):
            self.noise_rng.standard_normal(shape)
        return self.noise(shape)

    def _noisy(self, call, shape):
        """call(noise); a refused action leaves the noise stream where it was, too."""
        state = self.noise_rng.bit_generator.state
        try:
            return call(self._step_noise(shape))
        except ValueError:
            self.noise_rng.bit_generator.state = state
            raise

    def step(self, actions, reset_mask=None):
        """One control period of every env (`frame_skip` substeps of `dt`): actions clipped to
        the action Box (ValueError for a wrong shape or dtype or a NaN/inf, and nothing moves);
        envs in `reset_mask` are put back to their `reset_state` instead (reward 0, not done).
        Returns (obs, reward, terminated, truncated)."""
        if self.obs_noise > 0:
            out = self._noisy(lambda z: self.task_kernel.step(actions, reset_mask, z),
                              (self.n, self.task_kernel.nnoise))
        else:
            out = self.task_kernel.step(actions, reset_mask)
        return self.task_config.after_step(self, out, reset_mask)

    def step_loaded(self, reset_mask=None):
        """`step` with the actions `check_actions` loaded."""
        if self.obs_noise > 0:
            out = self._noisy(lambda z: self.task_kernel.step(reset_mask=reset_mask, noise=z),
                              (self.n, self.task_kernel.nnoise))
        else:
            out = self.task_kernel.step(reset_mask=reset_mask)
        return self.task_config.after_step(self, out, reset_mask)

    def step_single_env(self, action):
        """`step` of a batch of one, as `gymnasium.Env.step` returns it."""
        if self.obs_noise > 0:
            out = self._noisy(lambda z: self.task_kernel.step_single_env(action, z),
                              self.task_kernel.nnoise)
        else:
            out = self.task_kernel.step_single_env(action)
        return self.task_config.after_step_single(self, out)

    # ---- what the agent sees (the same C functions the step uses)
    def observe(self):
        obs = self.task_kernel.observe(self.noise((self.n, self.task_kernel.nnoise)))
        return self.task_config.observe(self, obs)

    def reward(self, u):
        """The reward of the current states under torques u (n, nu), N m."""
        return self.task_kernel.reward(u)

    def fallen(self):
        """A fall: |gamma| > fall_roll or |beta| > fall_pitch, or the batch flagged the env
        (status != 0: non-finite state, failed solve or projection, or past its tilt limit,
        which is set to the same fall limits)."""
        return self.task_kernel.fallen()

    # ---- pickling support
    def snapshot(self):
        b = self.batch
        return {"params_rows": self.params_rows.copy(), "state": b.state.copy(),
                "time": b.time.copy(), "status": b.status.copy(),
                "reset_state": b.reset_state.copy(), "steps": self.steps.copy(),
                "command": self.command.copy(),
                "rngs": [r.bit_generator.state for r in self.rngs],
                "noise_rng": self.noise_rng.bit_generator.state,
                "schedule": None if self.schedule is None else self.schedule.copy(),
                "task": self.task_config.snapshot()}

    def restore(self, s):
        if not np.array_equal(s["params_rows"], self.params_rows):
            self._build(s["params_rows"])
        b = self.batch
        b.reset(state=s["state"])
        b.reset_state[:] = s["reset_state"]
        b.time[:], b.status[:] = s["time"], s["status"]
        self.steps[:], self.command[:] = s["steps"], s["command"]
        for r, st in zip(self.rngs, s["rngs"]):
            r.bit_generator.state = st
        self.noise_rng.bit_generator.state = s["noise_rng"]
        if s["schedule"] is not None:
            self.schedule[:] = s["schedule"]
        self.task_config.restore(s["task"])


class Env0Renderer:
    """What the single and the vector env share for rendering: one env of their `EnvBatch` (the
    renderer's parameters are env 0's)."""

    def __init__(self, sim, render_mode):
        self.sim, self.render_mode, self._renderer = sim, render_mode, None

    def render(self, env=0):
        if self.render_mode is None:
            import gymnasium as gym

            gym.logger.warn("render() without a render_mode: pass render_mode='rgb_array' or "
                            "'human' to the constructor")
            return None
        if self._renderer is None:
            from ..render import Renderer

            self._renderer = Renderer(self.sim.model(0).params, human=self.render_mode == "human")
        self._renderer.params = self.sim.model(env).params  # its own geometry (randomize)
        command = self.sim.command[env] if self.sim.task_config.ncommand else ()
        frame = self._renderer.draw(self.sim.batch.state[env], command)
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
