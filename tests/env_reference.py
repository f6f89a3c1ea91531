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
