"""What the agent is asked to do: the observations, commands and rewards of Balance and Ride.

The formulas run in C (`csrc/task.c`, one step shared by the single and the vector env); this
module holds what configures them and what documents them. `tests/env_reference.py` restates
them in NumPy and the tests hold the two together.
"""

from __future__ import annotations

import math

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


def option_pair(v, name, low=0.0, strict=True, ordered=True):
    """A (lo, hi) option as two floats, refused by name unless two finite numbers above
    `low` (strictly, or not), lo <= hi when `ordered`"""
    try:
        a = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected two numbers, got {v!r}") from None
    above = all(x > low if strict else x >= low for x in a)
    if len(a) != 2 or not all(map(math.isfinite, a)) or not above or (ordered and a[0] > a[1]):
        op = "<" if strict else "<="
        want = f"{low:g} {op} lo <= hi" if ordered else f"each {'>' if strict else '>='} {low:g}"
        raise ValueError(f"{name}: expected two finite numbers, {want}, got {v!r}")
    return a


def option_number(v, name, low=0.0):
    """A number option as a float, refused by name unless finite and >= low"""
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a number, got {v!r}") from None
    if not (math.isfinite(f) and f >= low):
        raise ValueError(f"{name}: expected a finite number >= {low:g}, got {v!r}")
    return f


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


class RideChanges(Ride):
    """Ride with commands that change during the episode (`unicycle/Ride-v2`): the first
    command is Ride's draw (speed in `speed_range`, heading over the full circle by
    default); then every `segment` seconds (uniform in the range) a new one: a speed from
    `speed_range`, reached by a step or (probability `ramp_probability`) a linear ramp of
    `ramp` seconds, and a new heading anywhere in `heading_range` (turns up to pi either
    way). The schedule is drawn at each reset from the env's own generator, after the
    reset's draws, and applied in Python before each C step with the time at the step's
    end (so the reward of the step in which a command changes uses the new command, which
    the observation shows from then on). Observation and reward are Ride's."""

    name = "RideChanges"
    #: segments drawn per episode (at >= 2 s each, 60 s of commands)
    SEGMENTS = 30

    def __init__(self, speed_range=(0.0, 1.0), heading_range=(-np.pi, np.pi),
                 segment=(2.0, 4.0), ramp=(1.0, 3.0), ramp_probability=0.5, **kwargs):
        super().__init__(speed_range=speed_range, heading_range=heading_range, **kwargs)
        self.segment = option_pair(segment, "segment")
        self.ramp = tuple(float(v) for v in ramp)
        self.ramp_probability = float(ramp_probability)
        if not (0 < self.segment[0] <= self.segment[1] and 0 <= self.ramp[0] <= self.ramp[1]
                and 0 <= self.ramp_probability <= 1):
            raise ValueError("segment, ramp, ramp_probability: expected 0 < segment lo <= hi, "
                             "0 <= ramp lo <= hi, a probability")

    def schedule(self, rng, first):
        """(times, speeds, headings, ramps), each (SEGMENTS,): segment j starts at times[j]
        (s) with the speed ramped from the previous one over ramps[j] s (0: a step)."""
        k = self.SEGMENTS
        dur = rng.uniform(*self.segment, size=k - 1)
        times = np.concatenate([[0.0], np.cumsum(dur)])
        speeds = np.concatenate([[first[0]], rng.uniform(*self.speed_range, size=k - 1)])
        headings = np.concatenate([[first[1]], rng.uniform(*self.heading_range, size=k - 1)])
        ramped = rng.uniform(size=k - 1) < self.ramp_probability
        ramps = np.concatenate([[0.0], np.where(ramped, rng.uniform(*self.ramp, size=k - 1),
                                                0.0)])
        return times, speeds, headings, ramps

    @staticmethod
    def command_at(sched, t):
        """The commands (n, 2) of schedules (times, speeds, headings, ramps), each (n, K),
        at times t (n,)."""
        times, speeds, headings, ramps = sched
        j = np.maximum(np.sum(times <= t[:, None], axis=1) - 1, 0)
        r = np.arange(len(t))
        prev = speeds[r, np.maximum(j - 1, 0)]
        frac = np.where(ramps[r, j] > 0, np.clip((t - times[r, j]) / np.where(
            ramps[r, j] > 0, ramps[r, j], 1.0), 0.0, 1.0), 1.0)
        return np.column_stack([prev + (speeds[r, j] - prev) * frac, headings[r, j]])


class PathFollow(Ride):
    """Follow a random path at a commanded speed (`unicycle/Path-v1`). At each reset a path
    is drawn from the env's generator (after the reset's draws): with equal probability a
    circle (radius in `radius_range`, turning left or right), a figure-eight (lobes of a
    radius in `radius_range`) or a lane change (3 m straight, then a shift of
    `lane_shift` m to either side over 2-4 m of road, then straight on), each starting at
    the origin along +x where the robot starts; and a speed in `speed_range`.

    A Python-side task layered on the C kernel of Ride: before each step the command's
    heading is the path's tangent at the closest point; after it the closest point is found
    again (searching +-1 m of arc around the last), the observation is made again with that
    tangent (so heading_err is path-relative) and extended by the signed lateral error
    (m, positive left of the path) and the path's curvature (1/m) at the closest point and
    `preview` m ahead. Reward: Ride's (with that heading) minus `cross_track_weight`
    min(1, |lateral error| / off_path). An episode ends on a fall or when the robot is more
    than `off_path` m from the path."""

    name = "Path"
    path_obs = (
        ("lateral_err", "m", "signed distance to the path, positive left of it"),
        ("kappa_0", "1/m", "the path's curvature at the closest point"),
        ("kappa_ahead_1", "1/m", "the curvature preview[0] m ahead"),
        ("kappa_ahead_2", "1/m", "the curvature preview[1] m ahead"),
    )

    def __init__(self, speed_range=(0.3, 0.8), radius_range=(1.5, 3.0),
                 lane_shift=(0.5, 1.0), off_path=1.0, cross_track_weight=0.25,
                 preview=(0.5, 1.0), **kwargs):
        super().__init__(speed_range=speed_range, heading_range=(0.0, 0.0), **kwargs)
        self.radius_range = tuple(float(v) for v in radius_range)
        self.lane_shift = tuple(float(v) for v in lane_shift)
        self.off_path = float(off_path)
        self.cross_track_weight = option_number(cross_track_weight, "cross_track_weight")
        self.preview = option_pair(preview, "preview", strict=False, ordered=False)
        if not (0 < self.radius_range[0] <= self.radius_range[1] and self.off_path > 0
                and len(self.preview) == 2):
            raise ValueError("radius_range, off_path, preview: expected 0 < lo <= hi, a "
                             "distance > 0 and two preview distances")
        self.obs_names = Ride.obs_names + self.path_obs

    def obs_high(self):
        return np.concatenate([super().obs_high(), [2.0 * self.off_path, 10.0, 10.0, 10.0]])

    def draw_path(self, rng):
        """A random path: circle, figure-eight or lane change (see the class)."""
        from ..paths import Circle, FigureEight, Waypoints

        kind = int(rng.integers(3))
        r = rng.uniform(*self.radius_range)
        side = 1 if rng.uniform() < 0.5 else -1
        if kind == 0:
            return Circle(r, side)
        if kind == 1:
            return FigureEight(r)
        shift = side * rng.uniform(*self.lane_shift)
        length = 2.0 + 2.0 * rng.uniform()
        # knots along both straights keep the spline straight there
        return Waypoints([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [3.0 + length, shift],
                          [4.0 + length, shift], [5.0 + length, shift], [6.0 + length, shift]]
                         + [[6.0 + length + 2.0 * k, shift] for k in range(1, 28)])


TASKS = {"balance": Balance, "ride": Ride, "ride_changes": RideChanges, "path": PathFollow}
