"""What the agent is asked to do: observations, commands and rewards of Balance and Ride.

Everything here is NumPy over a batch of states `x` (n, 22) (`q` then `qd`, `unicycle.COORDS`
order); the physics is never here (it is one call into the batch engine, see `core.py`).
"""

from __future__ import annotations

import numpy as np

from ..model import IDX, NQ

_G, _B, _A, _P, _E = IDX["gamma"], IDX["beta"], IDX["alpha"], IDX["psi"], IDX["eta"]

#: the sensor observation shared by both tasks: what an IMU plus joint encoders measure
BASE_OBS = (
    ("gamma", "rad", "roll (tilt sideways), IMU"),
    ("beta", "rad", "pitch of the body (tilt forward), IMU"),
    ("gamma_dot", "rad/s", "roll rate, gyro"),
    ("beta_dot", "rad/s", "pitch rate, gyro"),
    ("alpha_dot", "rad/s", "yaw rate, gyro"),
    ("psi_dot", "rad/s", "wheel spin rate, wheel encoder + gyro"),
    ("eta", "rad", "turntable angle relative to the body, wrapped to [-pi, pi), encoder"),
    ("eta_dot", "rad/s", "turntable rate relative to the body, encoder"),
    ("sin_psi", "1", "crank phase, sine"),
    ("cos_psi", "1", "crank phase, cosine"),
)
#: Box bounds; observations are clipped to them (rates beyond are far outside any balance)
_BASE_HIGH = np.array([np.pi, np.pi, 50.0, 50.0, 50.0, 100.0, np.pi, 100.0, 1.0, 1.0])


def wrap(a):
    """Angles to [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


_BASE_COLS = np.array([_G, _B, NQ + _G, NQ + _B, NQ + _A, NQ + _P, _E, NQ + _E, _P, _P])


def base_obs(x):
    obs = x[:, _BASE_COLS]
    obs[:, 6] = wrap(obs[:, 6])
    obs[:, 8] = np.sin(obs[:, 8])
    obs[:, 9] = np.cos(obs[:, 9])
    return obs


def tilt_cost(x, fall_roll, fall_pitch):
    """0 upright, 1 at the fall limits: the mean of the squared normalized roll and pitch."""
    # elementwise only (no BLAS reduction), so a row's value never depends on the batch size
    g, b = x[:, _G], x[:, _B]
    return (0.5 / fall_roll**2) * (g * g) + (0.5 / fall_pitch**2) * (b * b)


def effort_cost(u, limit):
    """Mean squared torque as a fraction of the limits (0 .. 1)."""
    un = u / limit
    return (un * un).sum(axis=1) / u.shape[1]


class Balance:
    """Stay upright. Reward per control step:
    ``1 - tilt_cost - effort_weight * effort_cost`` (in [-effort_weight, 1]; alive is worth
    more than dying, so there is no incentive to end an episode)."""

    name = "Balance"
    obs_names = BASE_OBS
    ncommand = 0

    def __init__(self, effort_weight=0.05):
        self.effort_weight = float(effort_weight)

    def obs_high(self):
        return _BASE_HIGH

    def sample_command(self, rng):
        return np.zeros(0)

    def observe(self, x, command, r_w):
        return base_obs(x)

    def reward(self, x, u, command, sim):
        return (1.0 - tilt_cost(x, sim.fall_roll, sim.fall_pitch)
                - self.effort_weight * effort_cost(u, sim.torque_limit))


class Ride:
    """Ride at a commanded forward speed `v_cmd` (m/s, along the wheel's heading) and heading
    `alpha_cmd` (rad, world yaw), drawn per episode uniformly from `speed_range` and
    `heading_range`. Reward per control step, in [-effort_weight, 1]:
    ``1 - 0.5 tilt_cost - 0.25 min(1, |v_err| / speed_scale)
    - 0.25 min(1, |heading_err| / heading_scale) - effort_weight * effort_cost``,
    with ``v = r_w psi'`` (rolling) and the heading error wrapped to [-pi, pi). The tracking
    terms are linear up to wide caps (2 m/s, 1 rad): a quadratic term capped at 0.5 m/s left
    PPO without a gradient once it rode 2.5 m/s too fast, and it stayed there."""

    name = "Ride"
    obs_names = BASE_OBS + (
        ("v_cmd", "m/s", "commanded forward speed"),
        ("v_err", "m/s", "v_cmd - r_w psi_dot"),
        ("heading_err", "rad", "alpha_cmd - alpha, wrapped to [-pi, pi)"),
    )
    ncommand = 2

    def __init__(self, speed_range=(0.2, 1.0), heading_range=(-0.5, 0.5), speed_scale=2.0,
                 heading_scale=1.0, effort_weight=0.05):
        self.speed_range = tuple(float(v) for v in speed_range)
        self.heading_range = tuple(float(v) for v in heading_range)
        self.speed_scale, self.heading_scale = float(speed_scale), float(heading_scale)
        self.effort_weight = float(effort_weight)

    def obs_high(self):
        vmax = max(abs(v) for v in self.speed_range)
        return np.concatenate([_BASE_HIGH, [vmax, vmax + 20.0, np.pi]])

    def sample_command(self, rng):
        return np.array([rng.uniform(*self.speed_range), rng.uniform(*self.heading_range)])

    def errors(self, x, command, r_w):
        v_err = command[:, 0] - r_w * x[:, NQ + _P]
        return v_err, wrap(command[:, 1] - x[:, _A])

    def observe(self, x, command, r_w):
        v_err, h_err = self.errors(x, command, r_w)
        return np.concatenate([base_obs(x), command[:, :1], v_err[:, None], h_err[:, None]], 1)

    def reward(self, x, u, command, sim):
        v_err, h_err = self.errors(x, command, sim.r_w)
        return (1.0 - 0.5 * tilt_cost(x, sim.fall_roll, sim.fall_pitch)
                - 0.25 * np.minimum(1.0, np.abs(v_err) / self.speed_scale)
                - 0.25 * np.minimum(1.0, np.abs(h_err) / self.heading_scale)
                - self.effort_weight * effort_cost(u, sim.torque_limit))


TASKS = {"balance": Balance, "ride": Ride}
