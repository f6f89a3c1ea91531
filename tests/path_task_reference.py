"""Path-v1's task as it was restated in Python before it moved into the C task kernel
(`csrc/task_path.c`): the path drawn per env after each reset, the closest point, the
re-observation, the cross-track penalty and the off-path end, each a NumPy/Python call per
env per step over Ride's kernel. tests/test_env_path.py holds the kernel to it."""

import numpy as np

from unicycle import _core
from unicycle.envs.tasks import Ride, option_number, option_pair


class PathFollowReference(Ride):
    """Path-v1 as the env layer did it before the C kernel's path task: a Python task over
    Ride's C kernel whose hooks draw each env's path after the reset's draws, find the
    closest point after each step, observe again (a second draw of observation noise) and
    add the path's observations, penalty and end. Registered under a name of its own by
    the tests (`TASKS`) and driven beside the kernel's Path-v1 on the same actions."""

    name = "Path"
    path_obs = (
        ("lateral_err", "m", "signed distance to the path, positive left of it"),
        ("kappa_0", "1/m", "the path's curvature at the closest point"),
        ("kappa_ahead_1", "1/m", "the curvature preview[0] m ahead"),
        ("kappa_ahead_2", "1/m", "the curvature preview[1] m ahead"),
    )

    kernel_only = False
    code = _core.TASK_RIDE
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
        self.attach(0)

    def obs_high(self):
        return np.concatenate([super().obs_high(), [2.0 * self.off_path, 10.0, 10.0, 10.0]])

    def kernel_obs_high(self):
        return super().obs_high()

    # ---- the hooks around Ride's C kernel
    def attach(self, n):
        self.paths = [None] * n
        self.arc = np.zeros(n)
        self.lateral = np.zeros(n)

    def after_reset(self, sim, idx):
        """A path and a speed per env just reset, drawn from its generator after the reset's
        draws; the closest point at the path's start."""
        for i in idx:
            rng = sim.rngs[i]
            self.paths[i] = self.draw_path(rng)
            sim.command[i] = (rng.uniform(*self.speed_range), 0.0)
            self.arc[i], self.lateral[i] = 0.0, 0.0

    def _track(self, sim, reset_mask=None):
        """Closest points after a step (or a reset): arc lengths, lateral errors, and the
        command's heading set to the path's tangent there."""
        x = sim.batch.state
        for i in range(sim.n):
            fresh = reset_mask is not None and reset_mask[i]
            s, e, h = self.paths[i].errors(x[i, :2], 0.0 if fresh else self.arc[i])
            self.arc[i], self.lateral[i] = s, e
            sim.command[i, 1] = h

    def observe(self, sim, obs):
        """The kernel's observation extended by the lateral error and the curvatures."""
        extra = np.column_stack([
            self.lateral,
            [p.curvature(s) for p, s in zip(self.paths, self.arc)],
            [p.curvature(s + self.preview[0]) for p, s in zip(self.paths, self.arc)],
            [p.curvature(s + self.preview[1]) for p, s in zip(self.paths, self.arc)]])
        hi = sim.obs_high[-4:]
        return np.concatenate([obs, np.clip(extra, -hi, hi).astype(np.float32)], axis=-1)

    def after_step(self, sim, out, reset_mask=None):
        """The step's outputs with the path's: the closest points found again, the
        observation made again with the path's tangent, the cross-track penalty and the
        off-path end."""
        obs, reward, terminated, truncated = out[:4]
        self._track(sim, reset_mask)
        kernel = sim.task_kernel
        obs = self.observe(sim, kernel.observe(sim.noise((sim.n, kernel.nobs))))
        off = np.abs(self.lateral) > self.off_path
        if reset_mask is not None:
            off &= ~np.asarray(reset_mask, dtype=bool)
        reward = reward - self.cross_track_weight * np.minimum(1.0, np.abs(self.lateral)
                                                               / self.off_path)
        if reset_mask is not None:
            reward = np.where(reset_mask, 0.0, reward)
        terminated = terminated | off
        return (obs, reward, terminated, truncated) + tuple(out[4:])

    def after_step_single(self, sim, out):
        obs, reward, terminated, truncated = self.after_step(
            sim, (out[0][None], np.array([out[1]]), np.array([out[2]]), np.array([out[3]])))
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), out[4]

    def snapshot(self):
        return {"paths": list(self.paths), "arc": self.arc.copy(),
                "lateral": self.lateral.copy()}

    def restore(self, s):
        self.paths, self.arc[:], self.lateral[:] = list(s["paths"]), s["arc"], s["lateral"]

    def draw_path(self, rng):
        """A random path: circle, figure-eight or lane change (see the class)."""
        from unicycle.paths import Circle, FigureEight, Waypoints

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


def draw_path(rng, **kwargs):
    """A path drawn as Path-v1 draws it (kernel's draws restated in Python)."""
    return PathFollowReference(**kwargs).draw_path(rng)
