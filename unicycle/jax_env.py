"""The functional JAX env of `unicycle/Balance-v1`, `unicycle/Ride-v1`,
`unicycle/RideCommands-v1` and `unicycle/Path-v1` (docs/rl.md, "The functional JAX env"), in
Brax's convention: ``env.reset(key) -> State`` and ``env.step(state, action) -> State``, pure
functions of one env that `jax.jit`, `jax.vmap`, `jax.grad` and `lax.scan` take; under `vmap`
the physics is one C call for the whole batch.

The numbers are the gymnasium env's: the actions' mapping to torques, the step (the C
batch step's bits, `unicycle.jax.step`), the observation, reward and fall come from the C
task kernel through XLA's FFI (unicycle/jax.py), and their gradients from its reverse mode
(csrc/task_grad.c), so no formula is restated here. The resets draw the gymnasium env's
distribution (`EnvBatch.reset_all`) from a JAX key; RideCommands' schedule is the C draw
(csrc/task_schedule.c) of uniforms drawn from the key, and each step's command the C
schedule's at the step's end, as the gymnasium env's. The physical parameters are per env,
in the state (`State.pipeline_state.params`, settable at `reset(key, params)`), an operand
of the compiled step: domain randomization compiles nothing again.

Path-v1 carries its path in the state (`Physics.path`: the path's parameters and the arc
length of the last closest point), so the C calls stay functions of their operands: the
reset's path and speed are the C draw's (`uc_task_path_start`) of uniforms drawn here from
the key, and each step's closest point, observation, reward and off-path end, and their
reverse mode through the closest point, are the C path task's (`uc_task_path_states`,
csrc/task_path_grad.c); the extension keeps the lane-change splines it builds.
"""

from __future__ import annotations

import dataclasses

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

from . import jax as uj
from .envs.env_batch import EnvBatch
from .envs.single import check_options

__all__ = ["AutoReset", "Cast", "Env", "Physics", "State"]

#: the tasks whose formulas are in C (csrc/lanes/task.inl, csrc/task_path.c) and so in this env
TASKS = ("balance", "ride", "ride_commands", "path")


def _pytree(cls):
    """a frozen dataclass as a JAX pytree, with Brax's `replace`"""
    cls = dataclasses.dataclass(frozen=True)(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    jax.tree_util.register_pytree_node(
        cls, lambda o: ([getattr(o, k) for k in names], None),
        lambda _, leaves: cls(*leaves))
    cls.replace = lambda self, **kw: dataclasses.replace(self, **kw)
    return cls


@_pytree
class Physics:
    """One env's physical state: `x` the 12-state (x0, y0, psi, alpha, gamma, beta, eta and
    the five rates, `unicycle.linearize.DIFF_STATES`), `command` (v_cmd m/s, alpha_cmd rad;
    zeros for Balance), `params` the (37,) parameters (`unicycle.Params` order), `time` (s),
    `status` the last step's code (0, or the `unicycle.batch.STATUS` of a failed step),
    `schedule` RideCommands' (120,) command schedule drawn at the reset (segment start
    times, speeds, headings, ramp durations, 30 each; `EnvBatch.schedule`'s rows flattened),
    None for the other tasks; `path` (Path only, else None) the (6,) path state: the path's
    parameters (kind 0 circle, 1 figure-eight, 2 lane change; radius, side, lane shift, lane
    change length: the gymnasium env's `path_params`) and the arc length (m) of the last
    closest point. The command's heading is the path's there."""

    x: jax.Array
    command: jax.Array
    params: jax.Array
    time: jax.Array
    status: jax.Array
    schedule: jax.Array | None = None
    path: jax.Array | None = None


@_pytree
class State:
    """Brax's `State`: `pipeline_state` (a `Physics`), `obs` (float32), `reward`, `done`
    (1.0 on a fall, as the gymnasium env's `terminated`), `metrics` and `info` dicts."""

    pipeline_state: Physics
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    metrics: dict = dataclasses.field(default_factory=dict)
    info: dict = dataclasses.field(default_factory=dict)


class Env:
    """The functional env of a gymnasium id, built with the id's registered defaults and
    `options` (the gymnasium env's, docs/rl.md) as `gymnasium.make` takes them; not
    `obs_noise` (the observation is the kernel's noiseless one) or `randomize` (the
    parameters are an input instead: `reset(key, params)`). `threads`: the C step's worker
    threads (None: the CPU count). Brax's `Env` interface: `observation_size`,
    `action_size`, `backend`, `unwrapped`."""

    def __init__(self, env_id, **options):
        if not jax.config.jax_enable_x64:
            raise RuntimeError("unicycle.jax.make: the env is float64: "
                               "jax.config.update('jax_enable_x64', True) first")
        try:
            spec = gymnasium.spec(env_id)
        except gymnasium.error.Error as e:
            raise ValueError(f"env_id: expected a registered unicycle id, got {env_id!r}") from e
        kwargs = {**spec.kwargs, **options}
        if kwargs.get("task") not in TASKS:
            raise ValueError(f"env_id: expected an id of the tasks {TASKS} (unicycle/Balance-v1, "
                             f"unicycle/Ride-v1, their -v0, unicycle/RideCommands-v1, "
                             f"unicycle/Path-v1), got {env_id!r}")
        for name in ("obs_noise", "randomize"):
            if kwargs.get(name):
                raise ValueError(f"{name}: not an option of the functional env (the "
                                 "observation is noiseless; the parameters are an input: "
                                 "reset(key, params))")
        check_options(type(self).__name__, {k: v for k, v in kwargs.items() if k != "task"})
        self.env_id, self.episode_length = env_id, spec.max_episode_steps
        self.threads = kwargs.pop("threads", None)
        # the gymnasium env's own checks and configuration (one env, never stepped)
        sim = EnvBatch(1, **kwargs)
        self.task, self.task_config = kwargs["task"], sim.task_config
        self.actuation, self.dt, self.substeps = sim.actuation, sim.control_dt, sim.frame_skip
        self.nu, self.nobs = sim.nu, len(sim.task_config.obs_high())
        self.init_noise, self.init_rate_noise = sim.init_noise, sim.init_rate_noise
        self.random_crank = sim.random_crank
        t = sim.task_config
        k = t.kernel_options()   # Balance has no command and no tracking scales (unread)
        self.command_range = tuple(k.get("command_range", (0.0, 0.0, 0.0, 0.0)))
        #: RideCommands: its schedule's options as the C draw takes them (command_range,
        #: segment, ramp, ramp_probability); None for the other tasks
        self.schedule_options = None if self.task != "ride_commands" else tuple(
            float(v) for v in (*self.command_range, *k["segment"], *k["ramp"],
                               k["ramp_probability"]))
        self.params = jnp.asarray(sim.params.to_array())
        limit = np.zeros(6)
        limit[:self.nu] = sim.torque_limit
        high = np.zeros(13)
        high[:min(self.nobs, 13)] = sim.obs_high[:13]
        #: the C kernel's task (csrc/python/jax_ffi.c's "task" attribute)
        self.task_attr = tuple(float(v) for v in np.concatenate([
            [t.code, float(sim.normalized_actions)], limit, high,
            [sim.fall_roll, sim.fall_pitch, t.effort_weight, k.get("speed_scale", 1.0),
             k.get("heading_scale", 1.0)]]))
        #: Path: the C path task's options (uc_task_path_options: the bounds of the four path
        #: observations, the speed range, radius_range, lane_shift, off_path,
        #: cross_track_weight, preview); None for the other tasks
        self.path_attr = None
        if self.task == "path":
            self.path_attr = tuple(float(v) for v in np.concatenate([
                sim.obs_high[13:], k["command_range"][:2], k["radius_range"], k["lane_shift"],
                [k["off_path"], k["cross_track_weight"]], k["preview"]]))
        self._step_opts, _ = uj._step_options(self.dt, self.actuation, self.substeps,
                                              self.threads)

    # ---- Brax's Env interface
    @property
    def observation_size(self):
        return self.nobs

    @property
    def action_size(self):
        return self.nu

    @property
    def backend(self):
        return "unicycle"

    @property
    def unwrapped(self):
        return self

    # ---- the functions
    def reset(self, key, params=None):
        """A fresh episode from `key`: the gymnasium env's initial distribution (beta,
        gamma, alpha uniform in +-init_noise, the five free rates in +-init_rate_noise, psi
        uniform in [0, 2 pi) with random_crank; Ride's command uniform in its ranges;
        RideCommands' schedule after it, the C draw of uniforms from the key; Path's path and
        speed as its C draw makes them of uniforms drawn here), with `params`
        ((37,), default the env's) for this env."""
        p = self.params if params is None else jnp.asarray(params, jnp.float64)
        if p.shape != self.params.shape:
            raise ValueError(f"params: expected shape {self.params.shape}, got {p.shape}")
        # Path's fifth key beside the four the other tasks had before it, whose draws (and so
        # the committed training commands' runs) stay as they were
        keys = jax.random.split(key, 5 if self.task == "path" else 4)
        k_tilt, k_rate, k_psi, k_cmd = keys[:4]
        k_path = keys[4] if self.task == "path" else None
        tilt = self.init_noise * jax.random.uniform(k_tilt, (3,), jnp.float64, -1.0, 1.0)
        rates = self.init_rate_noise * jax.random.uniform(k_rate, (5,), jnp.float64, -1.0, 1.0)
        psi = (jax.random.uniform(k_psi, (), jnp.float64, 0.0, 2 * np.pi) if self.random_crank
               else jnp.zeros((), jnp.float64))
        lo = jnp.asarray(self.command_range[0::2])
        hi = jnp.asarray(self.command_range[1::2])
        command = lo + (hi - lo) * jax.random.uniform(k_cmd, (2,), jnp.float64)
        # (x0, y0, psi, alpha, gamma, beta, eta), rates: tilt is (beta, gamma, alpha)
        x = jnp.concatenate([jnp.zeros(2), psi[None], tilt[::-1], jnp.zeros(1), rates])
        status = jnp.zeros((), jnp.int32)
        schedule = path = None
        if self.schedule_options is not None:  # its own key: Ride's draws stay as they were
            draws = jax.random.uniform(jax.random.fold_in(k_cmd, 1), (uj.SCHEDULE_DRAWS,),
                                       jnp.float64)
            schedule = uj.schedules(command, draws, self.schedule_options)
        if self.task == "path":
            ku, kb = jax.random.split(k_path)
            obs, command, path = uj.path_start(
                x, jax.lax.stop_gradient(p), jax.random.uniform(ku, (5,), jnp.float64),
                jax.random.bits(kb, (2,), jnp.uint32), self.task_attr, self.path_attr)
        else:
            obs, _, _ = self._task(x, jnp.zeros(self.nu), command, p, status)
        phys = Physics(x, command, p, jnp.zeros(()), status, schedule, path)
        return State(phys, obs, jnp.zeros(()), jnp.zeros(()), {}, {})

    def step(self, state, action):
        """One control step: the action (nu,) mapped to torques as the gymnasium env maps it,
        the C step, then the C task kernel's observation, reward and fall (`done` 1.0; Path:
        also past `off_path` from the path, after the closest point, the command's heading
        and the path state are updated); RideCommands' under the command of its schedule at
        the step's end, which the state keeps (the gymnasium env's, `uc_task_step`)."""
        a = jnp.asarray(action, jnp.float64)
        if a.shape != (self.nu,):
            raise ValueError(f"action: expected shape ({self.nu},), got {a.shape}")
        ph = state.pipeline_state
        u = uj.torques(a, self.task_attr)
        x, status = uj._step(ph.x[None], u[None], jax.lax.stop_gradient(ph.params)[None],
                             self._step_opts)
        x, status = x[0], status[0]
        command, path = ph.command, ph.path
        if ph.schedule is not None:
            # at (steps + 1) dt, as the C kernel's step computes it: the step count of the
            # summed time, so the product's bits are the kernel's
            end = (jnp.round(ph.time / self.dt) + 1.0) * self.dt
            command = uj.commands_at(jax.lax.stop_gradient(ph.schedule),
                                     jax.lax.stop_gradient(end))
        if self.task == "path":
            obs, reward, fallen, command, path = uj.path_outputs(
                x, u, ph.command, jax.lax.stop_gradient(ph.params), status, ph.path,
                self.task_attr, self.path_attr)
        else:
            obs, reward, fallen = self._task(x, u, command, ph.params, status)
        phys = Physics(x, command, ph.params, ph.time + self.dt, status, ph.schedule, path)
        return state.replace(pipeline_state=phys, obs=obs, reward=reward,
                             done=fallen.astype(reward.dtype))

    def _task(self, x, u, command, params, status):
        obs, reward, fallen = uj.task_outputs(x, u, command, jax.lax.stop_gradient(params),
                                              status, self.task_attr, self.nobs)
        return obs, reward, fallen


class AutoReset:
    """`env` with episodes that end and start again inside `step`: a fall (`done`) or
    `episode_length` steps (default the id's 1000: `info["truncation"]` 1.0) gives that
    step's reward and `done` 1.0, and the state of a fresh `reset` drawn from the env's own
    key in `info["key"]` (the parameters kept). `info["steps"]` counts the episode's steps.
    Pure like the env; `jax.vmap` batches it."""

    def __init__(self, env, episode_length=None):
        self.env = env
        self.episode_length = int(episode_length or env.episode_length)
        if self.episode_length < 1:
            raise ValueError(f"episode_length: expected an int >= 1, got {episode_length!r}")

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, key, params=None):
        key, first = jax.random.split(key)
        s = self.env.reset(first, params)
        info = dict(s.info, key=key, steps=jnp.zeros((), jnp.int32),
                    truncation=jnp.zeros(()))
        return s.replace(info=info)

    def step(self, state, action):
        s = self.env.step(state, action)
        steps = state.info["steps"] + 1
        truncation = jnp.where((steps >= self.episode_length) & (s.done == 0), 1.0, 0.0)
        done = jnp.maximum(s.done, truncation)
        key, k = jax.random.split(state.info["key"])
        fresh = self.env.reset(k, s.pipeline_state.params)
        end = done > 0
        pick = lambda a, b: jnp.where(end, a, b)  # noqa: E731
        info = dict(s.info, key=key, steps=jnp.where(end, 0, steps), truncation=truncation)
        return s.replace(pipeline_state=jax.tree.map(pick, fresh.pipeline_state,
                                                     s.pipeline_state),
                         obs=pick(fresh.obs, s.obs), done=done, info=info)


class Cast:
    """`env` with its observation, reward and `done` in one `dtype`. Brax's trainers
    (`brax.training.agents.ppo`, `apg`) need it: with x64 on (which the env needs) their
    wrappers make float64 counters and their networks compute in the observation's dtype,
    so `Cast(env, jnp.float64)` keeps every `lax.scan` carry one dtype (the observation
    stays the kernel's float32 values, exactly). Gradients pass the cast."""

    def __init__(self, env, dtype):
        self.env, self.dtype = env, jnp.dtype(dtype)

    def __getattr__(self, name):
        return getattr(self.env, name)

    @property
    def unwrapped(self):
        return self.env.unwrapped

    def _cast(self, s):
        return s.replace(obs=s.obs.astype(self.dtype), reward=s.reward.astype(self.dtype),
                         done=s.done.astype(self.dtype))

    def reset(self, key, params=None):
        return self._cast(self.env.reset(key, params))

    def step(self, state, action):
        return self._cast(self.env.step(state, action))
