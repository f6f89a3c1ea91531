"""The tasks' formulas in NumPy, as docs/rl.md states them: an independent restatement of
`csrc/task.c` (observations, rewards, falls, action clipping) that the tests hold the C
kernel to. Nothing here is imported by the package."""

import numpy as np

import unicycle

NQ = len(unicycle.COORDS)
_G, _B, _A, _P, _E = (unicycle.IDX[k] for k in ("gamma", "beta", "alpha", "psi", "eta"))
_BASE_COLS = np.array([_G, _B, NQ + _G, NQ + _B, NQ + _A, NQ + _P, _E, NQ + _E, _P, _P])


def wrap(a):
    """Angles to [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def torques(a, limit, normalized):
    a = np.asarray(a, dtype=np.float64)
    if normalized:
        return np.minimum(np.maximum(a, -1.0), 1.0) * limit
    return np.minimum(np.maximum(a, -limit), limit)


def observe(task, x, command, r_w, obs_high, noise=None):
    obs = x[:, _BASE_COLS]
    obs[:, 6] = wrap(obs[:, 6])
    obs[:, 8] = np.sin(obs[:, 8])
    obs[:, 9] = np.cos(obs[:, 9])
    if task == "ride":
        v_err = command[:, 0] - r_w * x[:, NQ + _P]
        h_err = wrap(command[:, 1] - x[:, _A])
        obs = np.concatenate([obs, command[:, :1], v_err[:, None], h_err[:, None]], 1)
    if noise is not None:
        obs = obs + noise
    return np.minimum(np.maximum(obs, -obs_high), obs_high).astype(np.float32)


def tilt_cost(x, fall_roll, fall_pitch):
    g, b = x[:, _G] / fall_roll, x[:, _B] / fall_pitch
    return 0.5 * (g * g) + 0.5 * (b * b)


def effort_cost(u, limit):
    un = u / limit
    return (un * un).sum(axis=1) / u.shape[1]


def reward(task, x, u, command, r_w, limit, fall_roll, fall_pitch, effort_weight=0.05,
           speed_scale=2.0, heading_scale=1.0):
    if task == "balance":
        return (1.0 - tilt_cost(x, fall_roll, fall_pitch)
                - effort_weight * effort_cost(u, limit))
    v_err = command[:, 0] - r_w * x[:, NQ + _P]
    h_err = wrap(command[:, 1] - x[:, _A])
    return (1.0 - 0.5 * tilt_cost(x, fall_roll, fall_pitch)
            - 0.25 * np.minimum(1.0, np.abs(v_err) / speed_scale)
            - 0.25 * np.minimum(1.0, np.abs(h_err) / heading_scale)
            - effort_weight * effort_cost(u, limit))


def fallen(x, status, fall_roll, fall_pitch):
    return (status != 0) | (np.abs(x[:, _G]) > fall_roll) | (np.abs(x[:, _B]) > fall_pitch)


def initial_state(model, rng, init_noise, init_rate_noise, random_crank, task=None):
    """One env's initial state (22) and command (2) drawn the plain way: NumPy's `uniform`
    calls one at a time, `Model.assemble` and `Model.consistent_velocity`."""
    a = init_noise * rng.uniform(-1.0, 1.0, size=3)
    rates = init_rate_noise * rng.uniform(-1.0, 1.0, size=5)
    psi = rng.uniform(0.0, 2 * np.pi) if random_crank else 0.0
    q = model.assemble(psi=psi, beta=a[0], gamma=a[1], alpha=a[2])
    qd = model.consistent_velocity(q, *rates)
    cmd = np.zeros(2)
    if task is not None and task.ncommand:
        cmd = np.array([rng.uniform(*task.speed_range), rng.uniform(*task.heading_range)])
    return np.concatenate([q, qd]), cmd


# ---- RideCommands: the schedule and the command it gives, as the env layer drew and applied
# them in NumPy before the kernel did (the kernel must give the same bits)
SEGMENTS = 30


def schedule(rng, first, segment, speed_range, heading_range, ramp, ramp_probability):
    """(times, speeds, headings, ramps), each (SEGMENTS,): segment j starts at times[j] (s)
    with the speed ramped from the previous one over ramps[j] s (0: a step); the first
    segment is `first` (the reset's command), the others drawn from rng in this order."""
    k = SEGMENTS
    dur = rng.uniform(*segment, size=k - 1)
    times = np.concatenate([[0.0], np.cumsum(dur)])
    speeds = np.concatenate([[first[0]], rng.uniform(*speed_range, size=k - 1)])
    headings = np.concatenate([[first[1]], rng.uniform(*heading_range, size=k - 1)])
    ramped = rng.uniform(size=k - 1) < ramp_probability
    ramps = np.concatenate([[0.0], np.where(ramped, rng.uniform(*ramp, size=k - 1), 0.0)])
    return times, speeds, headings, ramps


def command_at(sched, t):
    """The commands (n, 2) of schedules (times, speeds, headings, ramps), each (n, K), at
    times t (n,)."""
    times, speeds, headings, ramps = sched
    j = np.maximum(np.sum(times <= t[:, None], axis=1) - 1, 0)
    r = np.arange(len(t))
    prev = speeds[r, np.maximum(j - 1, 0)]
    frac = np.where(ramps[r, j] > 0, np.clip((t - times[r, j]) / np.where(
        ramps[r, j] > 0, ramps[r, j], 1.0), 0.0, 1.0), 1.0)
    return np.column_stack([prev + (speeds[r, j] - prev) * frac, headings[r, j]])


def schedule_in_numpy(sim, segment=(2.0, 4.0), ramp=(1.0, 3.0), ramp_probability=0.5):
    """Turn `sim`, an `EnvBatch` of the plain Ride task, into RideCommands done the NumPy
    way: a schedule drawn after each reset's draws from the env's generator, and before
    each step the commands at the step's end (envs being reset keep their draw)."""
    t = sim.task_config
    sim.__class__ = type("NumPyScheduled", (_NumPyScheduled, type(sim)), {})
    sim.ref_config = (segment, t.speed_range, t.heading_range, ramp, ramp_probability)
    sim.ref_sched = tuple(np.zeros((sim.n, SEGMENTS)) for _ in range(4))
    return sim


class _NumPyScheduled:
    def _ref_draw(self, idx):
        for i in idx:
            for a, v in zip(self.ref_sched, schedule(self.rngs[i], self.command[i].copy(),
                                                     *self.ref_config)):
                a[i] = v

    def _ref_commands(self, reset_mask=None):
        cmd = command_at(self.ref_sched, (self.steps + 1) * self.control_dt)
        if reset_mask is not None:
            keep = np.asarray(reset_mask, dtype=bool)
            cmd[keep] = self.command[keep]
        self.command[:] = cmd

    def reset_all(self):
        super().reset_all()
        self._ref_draw(range(self.n))

    def prepare_autoreset(self, mask):
        super().prepare_autoreset(mask)
        self._ref_draw(np.flatnonzero(mask))

    def reset_now(self, mask):
        super().reset_now(mask)
        self._ref_draw(np.flatnonzero(mask))

    def step(self, actions, reset_mask=None):
        self._ref_commands(reset_mask)
        return super().step(actions, reset_mask)

    def step_loaded(self, reset_mask=None):
        self._ref_commands(reset_mask)
        return super().step_loaded(reset_mask)

    def step_single_env(self, action):
        self._ref_commands()
        return super().step_single_env(action)
