"""What the agent is asked to do: the observations, commands and rewards of Balance, Ride,
RideCommands and Path, each a task object with its kernel configuration and its hooks.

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


def option_pair(v, name, low=0.0, strict=True, ordered=True, high=math.inf):
    """A (lo, hi) option as two floats, refused by name unless two finite numbers above
    `low` (strictly, or not) and at most `high`, lo <= hi when `ordered`"""
    if isinstance(v, (str, bytes)):
        raise TypeError(f"{name}: expected two numbers, got {v!r}")
    try:
        a = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected two numbers, got {v!r}") from None
    above = all(x > low if strict else x >= low for x in a)
    if (len(a) != 2 or not all(map(math.isfinite, a)) or not above or max(a) > high
            or (ordered and a[0] > a[1])):
        op = "<" if strict else "<="
        if ordered:
            want = f"{low:g} {op} lo <= hi"
        else:
            want = f"each {'>' if strict else '>='} {low:g}"
        if high < math.inf:
            want += f" <= {high:g}" if ordered else f" and <= {high:g}"
        raise ValueError(f"{name}: expected two finite numbers, {want}, got {v!r}")
    return a


def option_number(v, name, low=0.0, high=math.inf, strict=False):
    """A number option as a float, refused by name unless finite, >= low (> low when
    `strict`) and <= high"""
    if isinstance(v, (str, bytes, bool, np.bool_)):
        raise TypeError(f"{name}: expected a number, got {v!r}")
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a number, got {v!r}") from None
    if not (math.isfinite(f) and (f > low if strict else f >= low) and f <= high):
        want = f"{'>' if strict else '>='} {low:g}" + (f" and <= {high:g}" if high < math.inf
                                                       else "")
        raise ValueError(f"{name}: expected a finite number {want}, got {v!r}")
    return f


#: the largest |speed| (m/s) and |heading| (rad) a command range may reach: far beyond a ride
#: (the wheel-rate bound is 100 rad/s), and small enough for the float32 observation bounds
MAX_SPEED, MAX_HEADING = 100.0, 1e3


class Task:
    """What every task object has: the C kernel's configuration (`code`, `kernel_options`,
    `kernel_obs_high`) and the hooks `EnvBatch` calls around the kernel: `attach` (per-env
    state for n envs), `after_reset` (envs `idx` just drawn), `after_step` (the kernel's
    step outputs), `observe` (the kernel's observation), `snapshot`/`restore` (the per-env
    state). A task done wholly in C keeps the defaults; `kernel_only` says so, and the
    single env then binds its step to the C call itself."""

    kernel_only = True
    ncommand = 0
    #: observations' noise drawn and discarded before each step's (0: none)
    discarded_noise = 0

    def kernel_options(self):
        """The task's keyword arguments of `_core.Task`."""
        return {"effort_weight": self.effort_weight}

    def kernel_obs_high(self):
        """The bounds of the observation the kernel computes."""
        return self.obs_high()

    def attach(self, n):
        pass

    def bind_kernel(self, kernel, old=None):
        """The kernel just built (`old`: the one it replaces, whose state it takes)."""

    def after_reset(self, sim, idx):
        pass

    def after_step(self, sim, out, reset_mask=None):
        return out

    def after_step_single(self, sim, out):
        return out

    def observe(self, sim, obs):
        return obs

    def snapshot(self):
        return {}

    def restore(self, s):
        pass


class Balance(Task):
    """Stay upright. Reward per control step, in [-effort_weight, 1]:
    ``1 - tilt_cost - effort_weight * effort_cost``, where
    ``tilt_cost = 0.5 (gamma / fall_roll)^2 + 0.5 (beta / fall_pitch)^2`` (0 upright, 1 at
    the fall limits) and ``effort_cost`` is the mean of the squared torques as fractions of
    their limits (0 .. 1). Alive is worth more than dying, so there is no incentive to end an
    episode.

    Accepted options: `effort_weight` (finite, >= 0)."""

    name = "Balance"
    code = _core.TASK_BALANCE
    obs_names = BASE_OBS
    ncommand = 0

    def __init__(self, effort_weight=0.05):
        self.effort_weight = option_number(effort_weight, "effort_weight")

    def obs_high(self):
        return _BASE_HIGH


class Ride(Task):
    """Ride at a commanded forward speed `v_cmd` (m/s, along the wheel's heading) and heading
    `alpha_cmd` (rad, world yaw), drawn per episode uniformly from `speed_range` and
    `heading_range`. Reward per control step, in [-effort_weight, 1]:
    ``1 - 0.5 tilt_cost - 0.25 min(1, |v_err| / speed_scale)
    - 0.25 min(1, |heading_err| / heading_scale) - effort_weight * effort_cost``,
    with ``v_err = v_cmd - r_w psi'`` (rolling) and ``heading_err = alpha_cmd - alpha`` wrapped
    to [-pi, pi). The tracking terms are linear up to wide caps (2 m/s, 1 rad): a quadratic
    term capped at 0.5 m/s left PPO without a gradient once it rode 2.5 m/s too fast, and it
    stayed there.

    Accepted options: `speed_range` (lo <= hi, each in [-100, 100] m/s), `heading_range`
    (lo <= hi, each in [-1000, 1000] rad), `speed_scale` and `heading_scale` (finite, > 0),
    `effort_weight` (finite, >= 0)."""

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
        self.speed_range = option_pair(speed_range, "speed_range", low=-MAX_SPEED,
                                       strict=False, high=MAX_SPEED)
        self.heading_range = option_pair(heading_range, "heading_range", low=-MAX_HEADING,
                                         strict=False, high=MAX_HEADING)
        self.speed_scale = option_number(speed_scale, "speed_scale", strict=True)
        self.heading_scale = option_number(heading_scale, "heading_scale", strict=True)
        self.effort_weight = option_number(effort_weight, "effort_weight")

    def kernel_options(self):
        return {"effort_weight": self.effort_weight, "speed_scale": self.speed_scale,
                "heading_scale": self.heading_scale,
                "command_range": self.speed_range + self.heading_range}

    def obs_high(self):
        vmax = max(abs(v) for v in self.speed_range)
        return np.concatenate([_BASE_HIGH, [vmax, vmax + 20.0, np.pi]])


class RideCommands(Ride):
    """Ride with commands that change during the episode (`unicycle/RideCommands-v1`): the
    first command is Ride's draw (speed in `speed_range`, heading over the full circle by
    default); then every `segment` seconds (uniform in the range) a new one: a speed from
    `speed_range`, reached by a step or (probability `ramp_probability`) a linear ramp of
    `ramp` seconds, and a new heading anywhere in `heading_range` (turns up to pi either
    way). Observation and reward are Ride's.

    All of it runs in the C task kernel (`csrc/task.c`): the schedule of `SEGMENTS`
    segments is drawn at each reset from the env's own generator right after the command
    (`Task.schedule` holds it per env), and before each step every env's command is set to
    the schedule's at the step's end (so the reward of the step in which a command changes
    uses the new command, which the observation shows from then on).

    Accepted options, besides Ride's: `segment` (0 < lo <= hi <= 1e6 s), `ramp`
    (0 <= lo <= hi <= 1e6 s), `ramp_probability` (in [0, 1])."""

    name = "RideCommands"
    code = _core.TASK_RIDE_COMMANDS
    #: segments drawn per episode (at >= 2 s each, 60 s of commands)
    SEGMENTS = _core.TASK_SEGMENTS

    def __init__(self, speed_range=(0.0, 1.0), heading_range=(-np.pi, np.pi),
                 segment=(2.0, 4.0), ramp=(1.0, 3.0), ramp_probability=0.5, **kwargs):
        super().__init__(speed_range=speed_range, heading_range=heading_range, **kwargs)
        self.segment = option_pair(segment, "segment", high=1e6)
        self.ramp = option_pair(ramp, "ramp", strict=False, high=1e6)
        self.ramp_probability = option_number(ramp_probability, "ramp_probability", high=1.0)

    def kernel_options(self):
        return dict(super().kernel_options(), segment=self.segment, ramp=self.ramp,
                    ramp_probability=self.ramp_probability)


def path_of(params):
    """The `unicycle.paths` object of one env's path parameters (a row of the kernel's
    `path_params`: kind, radius, side, shift, length), the geometry the kernel built."""
    from ..paths import Circle, FigureEight, Line, Waypoints

    kind, r, side, shift, length = (float(v) for v in params)
    if kind == -1:
        return Line()
    if kind == 0:
        return Circle(r, int(side))
    if kind == 1:
        return FigureEight(r)
    # knots along both straights keep the spline straight there (task_path.c's points)
    return Waypoints([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [3.0 + length, shift],
                      [4.0 + length, shift], [5.0 + length, shift], [6.0 + length, shift]]
                     + [[6.0 + length + 2.0 * k, shift] for k in range(1, 28)])


class _KernelPaths:
    """`PathFollow.paths`: env i's path as a `unicycle.paths` object, made from the kernel's
    parameters when first asked for (and again once they change)."""

    def __init__(self, task):
        self._task, self._made = task, {}

    def __len__(self):
        return len(self._task.kernel.path_params)

    def __getitem__(self, i):
        q = tuple(self._task.kernel.path_params[i].tolist())
        hit = self._made.get(i)
        if hit is None or hit[0] != q:
            hit = self._made[i] = (q, path_of(q))
        return hit[1]

    def __iter__(self):
        return (self[i] for i in range(len(self)))


class PathFollow(Ride):
    """Follow a random path at a commanded speed (`unicycle/Path-v1`). At each reset a path
    is drawn from the env's generator (after the reset's draws): with equal probability a
    circle (radius in `radius_range`, turning left or right), a figure-eight (lobes of a
    radius in `radius_range`) or a lane change (3 m straight, then a shift of
    `lane_shift` m to either side over 2-4 m of road, then straight on), each starting at
    the origin along +x where the robot starts; and a speed in `speed_range`.

    After each step the closest point is found again (searching +-1 m of arc around the
    last), the command's heading becomes the path's tangent there, and the observation is
    Ride's with that heading (so heading_err is path-relative) extended by the signed
    lateral error (m, positive left of the path) and the path's curvature (1/m) at the
    closest point and `preview` m ahead. Reward: Ride's (under the heading the step was
    taken with) minus `cross_track_weight` min(1, |lateral error| / off_path). An episode
    ends on a fall or when the robot is more than `off_path` m from the path.

    All of it runs in the C task kernel (`csrc/task_path.c`): the path's draws (the same
    bits as NumPy's `rng.integers(3)`, `rng.uniform` in the order above), its geometry
    (`ucPath`) and the per-step work. `paths[i]` is env i's path as a `unicycle.paths`
    object (made from the kernel's `path_params` when asked for); `arc` and `lateral` are
    views of the kernel's closest arc lengths and lateral errors. Observation noise: the
    stream advances by two observations' draws per step, the first discarded, as when the
    step observed twice.

    Accepted options, besides Ride's `speed_range`, `speed_scale`, `heading_scale` and
    `effort_weight`: `radius_range` (0 < lo <= hi <= 1000 m), `lane_shift` (0 <= lo <= hi
    <= 10 m: a wider shift lengthens the lane change's spline and its arc-length table),
    `off_path` (0 < off_path <= 100 m), `cross_track_weight` (finite, >= 0), `preview`
    (two distances, each in [0, 100] m)."""

    name = "Path"
    code = _core.TASK_PATH
    path_obs = (
        ("lateral_err", "m", "signed distance to the path, positive left of it"),
        ("kappa_0", "1/m", "the path's curvature at the closest point"),
        ("kappa_ahead_1", "1/m", "the curvature preview[0] m ahead"),
        ("kappa_ahead_2", "1/m", "the curvature preview[1] m ahead"),
    )
    #: observations' noise drawn and discarded before each step's (Path-v1's stream)
    discarded_noise = 1
    #: the accepted ranges of the path options (see the class)
    MAX_RADIUS, MAX_LANE_SHIFT, MAX_OFF_PATH, MAX_PREVIEW = 1000.0, 10.0, 100.0, 100.0

    def __init__(self, speed_range=(0.3, 0.8), radius_range=(1.5, 3.0),
                 lane_shift=(0.5, 1.0), off_path=1.0, cross_track_weight=0.25,
                 preview=(0.5, 1.0), **kwargs):
        super().__init__(speed_range=speed_range, heading_range=(0.0, 0.0), **kwargs)
        self.radius_range = option_pair(radius_range, "radius_range", high=self.MAX_RADIUS)
        self.lane_shift = option_pair(lane_shift, "lane_shift", strict=False,
                                      high=self.MAX_LANE_SHIFT)
        self.off_path = option_number(off_path, "off_path", strict=True, high=self.MAX_OFF_PATH)
        self.cross_track_weight = option_number(cross_track_weight, "cross_track_weight")
        self.preview = option_pair(preview, "preview", strict=False, ordered=False,
                                   high=self.MAX_PREVIEW)
        self.obs_names = Ride.obs_names + self.path_obs
        self.kernel = None
        self.paths = _KernelPaths(self)

    def kernel_options(self):
        return dict(super().kernel_options(), radius_range=self.radius_range,
                    lane_shift=self.lane_shift, off_path=self.off_path,
                    cross_track_weight=self.cross_track_weight, preview=self.preview)

    def obs_high(self):
        return np.concatenate([super().obs_high(), [2.0 * self.off_path, 10.0, 10.0, 10.0]])

    def bind_kernel(self, kernel, old=None):
        self.kernel = kernel
        if old is not None:  # the paths outlive a rebuild (randomized parameters)
            kernel.set_paths(old.path_params)
            kernel.arc[:], kernel.lateral[:] = old.arc, old.lateral

    @property
    def arc(self):
        """(n,) view: each env's arc length (m) of its closest point."""
        return self.kernel.arc

    @property
    def lateral(self):
        """(n,) view: each env's signed lateral error (m, positive left of its path)."""
        return self.kernel.lateral

    def snapshot(self):
        k = self.kernel
        return {"path_params": k.path_params.copy(), "arc": k.arc.copy(),
                "lateral": k.lateral.copy()}

    def restore(self, s):
        k = self.kernel
        k.set_paths(s["path_params"])
        k.arc[:], k.lateral[:] = s["arc"], s["lateral"]


TASKS = {"balance": Balance, "ride": Ride, "ride_commands": RideCommands, "path": PathFollow}
