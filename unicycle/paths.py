"""Paths on the ground for the MPC to follow: `Line`, `Circle`, `FigureEight`, `Waypoints`.

Every path is parametrized by its arc length s (m) and, by default, starts at the origin
tangent to +x, where `simulate` starts the robot (its paper initial state: x0 = y0 = 0,
heading 0.01 rad). A path gives, at any s (arrays broadcast):

- `point(s)` (..., 2), `tangent(s)` (..., 2), `heading(s)`: the tangent's angle, continuous
  (unwrapped) along s — a circle's grows by 2 pi per lap;
- `curvature(s)`: signed, 1/m, positive when the path turns left (counter-clockwise);
- `closest(xy, s_hint=None)`: the arc length of the closest point (near `s_hint` when given,
  which is how a follower keeps to its branch where a figure-eight crosses itself), and
  `errors(xy, s_hint)`: (s, signed lateral error (m, positive left of the path), heading);
- `length` (m, inf for a `Line`) and `closed`. A closed path repeats: s beyond `length` is
  the next lap. An open one continues straight along its end tangents.

`cross_track(traj, path)` is the distance (m) of a `Trajectory`'s wheel contact point
(x0, y0) to the path at every sample. `unicycle.MPC(path=..., speed=...)` follows a path
(docs/motion.md).

The geometry is the C core's (`csrc/path.c`, `csrc/path_spline.c`; docs/motion.md, "Paths"):
each path holds one constant `unicycle._core.Path`, built once by its constructor (a
`Waypoints` spline's coefficients and arc-length table, at most 15.2 MB, about 207 kB for
`unicycle/Path-v1`'s lane change), which every method evaluates without allocating; these
classes check the arguments and shape the answers. A path pickles as its constructor's
arguments (env snapshots pickle paths) and is rebuilt from them.
"""

from __future__ import annotations

import math

import numpy as np

from . import _core

#: the local search of `closest`: +- this many metres of arc around the hint, in 1 cm samples
WINDOW = _core.PATH_WINDOW
#: the samples of one pass of `closest`'s search over a whole lap: a long lap is searched
#: coarse to fine (each pass +- 2 samples of the last around its best) down to 1 cm
CLOSEST_SAMPLES = _core.PATH_CLOSEST_SAMPLES
#: the largest radius (m) of a `Circle` or `FigureEight` and the most `Waypoints` points:
#: beyond them a path's tables and searches would cost more than any follower needs
MAX_RADIUS = _core.PATH_MAX_RADIUS
MAX_WAYPOINTS = _core.PATH_MAX_POINTS
#: the most pieces of a `Waypoints` arc-length table (1 cm each, longer on a long path)
MAX_TABLE = _core.PATH_MAX_TABLE


def _finite(v, name, what="a finite number"):
    """v as a float, refused by name unless a finite real number"""
    if isinstance(v, (bool, np.bool_, str, bytes)):
        raise TypeError(f"{name}: expected {what}, got {v!r}")
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected {what}, got {v!r}") from None
    if not math.isfinite(f):
        raise ValueError(f"{name}: expected {what}, got {v!r}")
    return f


def _reals(v, name):
    """v as a float64 array, a TypeError naming `name` for what is not real numbers"""
    if isinstance(v, (str, bytes)):
        raise TypeError(f"{name}: expected real numbers, got {v!r}")
    try:
        return np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected real numbers, got {type(v).__name__}") from None


class Path:
    """The arc-length parametrized curve every path is: its C object `_c` (a
    `unicycle._core.Path`, which each subclass's constructor builds) evaluates it. Arc
    lengths s are refused by name (TypeError, ValueError) unless finite real numbers."""

    length: float = math.inf
    closed: bool = False
    lap_turn: float = 0.0      # heading gained over one lap (closed paths)
    _c: _core.Path
    _args: tuple               # the constructor's arguments: what a pickle rebuilds from

    def __reduce__(self):
        return type(self), self._args

    # ---------------------------------------------------------------- geometry
    def _eval(self, s):
        """(point (..., 2), heading, curvature) at s"""
        return self._c.eval(s)

    def point(self, s) -> np.ndarray:
        """The point (..., 2) at arc length s (m)."""
        return self._c.point(s)

    def heading(self, s) -> np.ndarray:
        """The tangent's angle (rad), continuous along s."""
        return self._c.heading(s)

    def tangent(self, s) -> np.ndarray:
        """The unit tangent (..., 2)."""
        h = self._c.heading(s)
        return np.stack([np.cos(h), np.sin(h)], axis=-1)

    def curvature(self, s) -> np.ndarray:
        """Signed curvature (1/m), positive turning left."""
        return self._c.curvature(s)

    # ---------------------------------------------------------------- projection
    def closest(self, xy, s_hint: float | None = None, window: float = WINDOW) -> float:
        """The arc length of the path's point closest to `xy` (2,); with `s_hint`, the
        closest within +- `window` m of arc of it (a follower's branch)."""
        return self._c.closest(xy, s_hint, window)

    def errors(self, xy, s_hint: float | None = None):
        """(s, lateral error, heading): the closest point's arc length, the signed distance
        of `xy` from the path (m, positive to the left of its direction) and its heading."""
        return self._c.errors(xy, s_hint)

    def samples(self, ds: float = 0.01, extra: float = 0.0) -> np.ndarray:
        """Points (n, 2) every `ds` m over one lap (or 0..`extra` m of a Line)."""
        span = self.length if math.isfinite(self.length) else extra
        return self.point(np.linspace(0.0, span, max(2, int(span / ds) + 1)))


class Line(Path):
    """The straight line through `start` (default the origin) at `heading` (default 0: +x)."""

    def __init__(self, heading: float = 0.0, start=(0.0, 0.0)):
        self.h0 = float(heading)
        self.start = np.asarray(start, dtype=np.float64).reshape(2)
        if not (math.isfinite(self.h0) and np.all(np.isfinite(self.start))):
            raise ValueError("Line: expected a finite heading and start")
        self.start.flags.writeable = False          # the C path holds its own copy
        self._c = _core.Path.line(self.h0, *self.start)
        self._args = (self.h0, tuple(float(v) for v in self.start))


def _check_radius(radius):
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not (
            math.isfinite(radius) and 0 < radius <= MAX_RADIUS):
        raise ValueError(f"radius: expected a length 0 < radius <= {MAX_RADIUS:g} m, got "
                         f"{radius!r}")
    return float(radius)


class Circle(Path):
    """A circle of `radius` m through the origin, tangent to +x there; `direction` +1 turns
    left (counter-clockwise, centre (0, R)), -1 right."""

    closed = True

    def __init__(self, radius: float = 1.5, direction: int = 1):
        self.radius = _check_radius(radius)
        if direction not in (1, -1):
            raise ValueError(f"direction: expected +1 (left) or -1 (right), got {direction!r}")
        self.direction = int(direction)
        self._c = _core.Path.circle(self.radius, self.direction)
        self.length = self._c.length
        self.lap_turn = self._c.lap_turn
        self._args = (self.radius, self.direction)


class FigureEight(Path):
    """Two lobes of `radius` m that meet at the origin, tangent to +x there: first the left
    (counter-clockwise) circle around (0, R), then the right one around (0, -R). The
    curvature steps from +1/R to -1/R where they meet; a lap is 4 pi R long and turns the
    heading by 0 in all."""

    closed = True
    lap_turn = 0.0

    def __init__(self, radius: float = 2.0):
        self.radius = _check_radius(radius)
        self._c = _core.Path.eight(self.radius)
        self.length = self._c.length
        self._args = (self.radius,)


class Waypoints(Path):
    """A smooth path through `points` (k, 2) m, in order: a cubic spline of the chord
    length, leaving the first point along `start_heading` (default +x); the origin is put
    first when the points do not start there. Its arc length is integrated numerically
    (Gauss-Legendre, 5 nodes per 1 cm piece) and inverted by cubic Hermite interpolation.
    The spline is the C core's (`uc_path_spline`): `points` (the origin first when put
    there), `knots` (the cumulative chord lengths) and its table are views of it."""

    def __init__(self, points, start_heading: float = 0.0, through_origin: bool = True):
        pts = _reals(points, "points")
        if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
            raise ValueError(f"points: expected a finite (k, 2) array, got shape {pts.shape}")
        if len(pts) > MAX_WAYPOINTS:
            raise ValueError(f"points: expected at most {MAX_WAYPOINTS} points, got {len(pts)}")
        self.start_heading = _finite(start_heading, "start_heading", "a finite angle (rad)")
        self.through_origin = bool(through_origin)
        self._c = _core.Path.spline(pts, self.start_heading, self.through_origin)
        self.points, self.knots = self._c.points, self._c.knots
        self._coef = self._c.coef                    # (2, 4, k-1): x, y; powers 0..3
        self._u, self._s, self._dudt, self._h = self._c.table
        self.length = self._c.length
        self._args = (np.array(self.points), self.start_heading, self.through_origin)

    def _spline(self, u, der=0):
        """The spline (2, ...) or its derivative at parameters u."""
        return self._c.spline_at(u, der)


def cross_track(traj, path: Path) -> np.ndarray:
    """The distance (m) of the wheel's contact point (x0, y0) to `path` at every sample of
    `traj` (n+1,), following the path from the closest point to the first sample (so that
    a figure-eight's crossing is counted on the branch the robot is on)."""
    xy = np.column_stack([traj.coord("x0"), traj.coord("y0")])
    out = np.empty(len(xy))
    s = None
    for i, r in enumerate(xy):
        s = path.closest(r, s)
        out[i] = float(np.hypot(*(path.point(s) - r)))
    return out


__all__ = ["Circle", "FigureEight", "Line", "Path", "Waypoints", "cross_track"]
