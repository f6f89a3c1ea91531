"""What the agent is asked to do: the observations, commands and rewards of Balance and Ride.

The formulas run in C (`csrc/task.c`, one step shared by the single and the vector env); this
module holds what configures them and what documents them. `tests/env_reference.py` restates
them in NumPy and the tests hold the two together.
"""

from __future__ import annotations

import numpy as np

from .. import _core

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


class Balance:
    """Stay upright. Reward per control step, in [-effort_weight, 1]:
    ``1 - tilt_cost - effort_weight * effort_cost``, where
    ``tilt_cost = 0.5 (gamma / fall_roll)^2 + 0.5 (beta / fall_pitch)^2`` (0 upright, 1 at
    the fall limits) and ``effort_cost`` is the mean of the squared torques as fractions of
    their limits (0 .. 1). Alive is worth more than dying, so there is no incentive to end an
    episode."""

    name = "Balance"
    code = _core.TASK_BALANCE
    obs_names = BASE_OBS
    ncommand = 0

    def __init__(self, effort_weight=0.05):
        self.effort_weight = float(effort_weight)
        self.speed_scale, self.heading_scale = 1.0, 1.0  # unused by Balance

    def obs_high(self):
        return _BASE_HIGH


class Ride:
    """Ride at a commanded forward speed `v_cmd` (m/s, along the wheel's heading) and heading
    `alpha_cmd` (rad, world yaw), drawn per episode uniformly from `speed_range` and
    `heading_range`. Reward per control step, in [-effort_weight, 1]:
    ``1 - 0.5 tilt_cost - 0.25 min(1, |v_err| / speed_scale)
    - 0.25 min(1, |heading_err| / heading_scale) - effort_weight * effort_cost``,
    with ``v_err = v_cmd - r_w psi'`` (rolling) and ``heading_err = alpha_cmd - alpha`` wrapped
    to [-pi, pi). The tracking terms are linear up to wide caps (2 m/s, 1 rad): a quadratic
    term capped at 0.5 m/s left PPO without a gradient once it rode 2.5 m/s too fast, and it
    stayed there."""

    name = "Ride"
    code = _core.TASK_RIDE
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
        for name, r in (("speed_range", self.speed_range), ("heading_range", self.heading_range)):
            if len(r) != 2 or not (np.isfinite(r[0]) and np.isfinite(r[1]) and r[0] <= r[1]):
                raise ValueError(f"task_kwargs[{name!r}]: expected (low, high), finite, low <= "
                                 f"high, got {r}")
        for name, v in (("speed_scale", speed_scale), ("heading_scale", heading_scale)):
            if not 0 < float(v) < np.inf:
                raise ValueError(f"task_kwargs[{name!r}]: expected a finite number > 0, got {v!r}")
        self.speed_scale, self.heading_scale = float(speed_scale), float(heading_scale)
        self.effort_weight = float(effort_weight)

    def obs_high(self):
        vmax = max(abs(v) for v in self.speed_range)
        return np.concatenate([_BASE_HIGH, [vmax, vmax + 20.0, np.pi]])


TASKS = {"balance": Balance, "ride": Ride}
