"""The paths' geometry in NumPy: a restatement of `csrc/path.c` and `csrc/path_spline.c`
(what `unicycle.paths` was before its geometry moved to C) that the tests and
benchmarks/bench_paths.py hold the C evaluation to. The same classes (`Line`, `Circle`,
`FigureEight`, `Waypoints`), arguments, rules and algorithm: the clamped cubic spline of
chord length by its tridiagonal system, the arc-length table (Gauss-Legendre, 5 nodes per
1 cm piece) inverted by cubic Hermite interpolation, `closest`'s bounded 1 cm search and 4
Newton steps. Nothing here is imported by the package."""

from __future__ import annotations

import math

import numpy as np

#: the local search of `closest`: +- this many metres of arc around the hint, in 1 cm samples
WINDOW = 1.0
#: the samples of one pass of `closest`'s search over a whole lap: a long lap is searched
#: coarse to fine (each pass +- 2 samples of the last around its best) down to 1 cm
CLOSEST_SAMPLES = 20001
#: the largest radius (m) of a `Circle` or `FigureEight` and the most `Waypoints` points:
#: beyond them a path's tables and searches would cost more than any follower needs
MAX_RADIUS = 1e6
MAX_WAYPOINTS = 100_000
#: the most pieces of a `Waypoints` arc-length table (1 cm each, longer on a long path)
MAX_TABLE = 200_000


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


def _point(xy):
    xy = _reals(xy, "xy")
    if xy.shape not in ((2,), (1, 2), (2, 1)):
        raise ValueError(f"xy: expected a point (x, y), got shape {xy.shape}")
    xy = xy.reshape(2)
    if not np.all(np.isfinite(xy)):
        raise ValueError(f"xy: expected a finite point, got {xy}")
    return xy


class Path:
    """The arc-length parametrized curve every path is; subclasses give `_local(s)` on
    [0, length): (point (..., 2), heading, curvature)."""

    length: float = math.inf
    closed: bool = False
    lap_turn: float = 0.0      # heading gained over one lap (closed paths)

    # ---------------------------------------------------------------- geometry
    def _eval(self, s):
        s = _reals(s, "s")
        if not np.all(np.isfinite(s)):
            raise ValueError("s: expected finite arc lengths (m), got NaN or inf")
        if self.closed:
            laps = np.floor(s / self.length)
            p, h, k = self._local(s - laps * self.length)
            return p, h + laps * self.lap_turn, k
        if math.isinf(self.length):
            return self._local(s)
        # open and finite: straight on beyond both ends
        sc = np.clip(s, 0.0, self.length)
        p, h, k = self._local(sc)
        over = (s - sc)[..., None]
        t = np.stack([np.cos(h), np.sin(h)], axis=-1)
        return p + over * t, h, np.where(s == sc, k, 0.0)

    def point(self, s) -> np.ndarray:
        """The point (..., 2) at arc length s (m)."""
        return self._eval(s)[0]

    def heading(self, s) -> np.ndarray:
        """The tangent's angle (rad), continuous along s."""
        return self._eval(s)[1]

    def tangent(self, s) -> np.ndarray:
        """The unit tangent (..., 2)."""
        h = self.heading(s)
        return np.stack([np.cos(h), np.sin(h)], axis=-1)

    def curvature(self, s) -> np.ndarray:
        """Signed curvature (1/m), positive turning left."""
        return self._eval(s)[2]

    # ---------------------------------------------------------------- projection
    def closest(self, xy, s_hint: float | None = None, window: float = WINDOW) -> float:
        """The arc length of the path's point closest to `xy` (2,); with `s_hint`, the
        closest within +- `window` m of arc of it (a follower's branch)."""
        xy = _point(xy)
        window = _finite(window, "window", "a finite window > 0 m")
        if not window > 0:
            raise ValueError(f"window: expected a finite window > 0 m, got {window!r}")
        if s_hint is None:
            span = self.length if math.isfinite(self.length) else None
            if span is None:
                return self._refine(xy, 0.0)
            lo, hi = 0.0, span
        else:
            s_hint = _finite(s_hint, "s_hint", "a finite arc length (m) or None")
            lo, hi = s_hint - window, s_hint + window
            if not (self.closed or math.isinf(self.length)):
                lo, hi = max(lo, -window), min(hi, self.length + window)
        while True:  # 1 cm samples, or coarse to fine over a long span
            n = max(201, min(CLOSEST_SAMPLES, int((hi - lo) / 0.01) + 1))
            s = np.linspace(lo, hi, n)
            best = float(s[np.argmin(np.sum((self.point(s) - xy) ** 2, axis=-1))])
            step = (hi - lo) / (n - 1)
            if step <= 0.01:  # Newton's answer where it is closer than the sample
                r = self._refine(xy, best)
                dist = [float(np.hypot(*(self.point(v) - xy))) for v in (r, best)]
                return r if dist[0] <= dist[1] else best
            lo, hi = best - 2 * step, best + 2 * step

    def _refine(self, xy, s):
        # Newton on (p(s) - xy) . t(s) = 0: its derivative is 1 - kappa (xy - p) . n
        for _ in range(4):
            p, h, k = self._eval(s)
            t = np.array([math.cos(h), math.sin(h)])
            n = np.array([-t[1], t[0]])
            r = xy - p
            den = 1.0 - float(k) * float(r @ n)
            s = s + float(r @ t) / (den if den > 0.2 else 1.0)
        return float(s)

    def errors(self, xy, s_hint: float | None = None):
        """(s, lateral error, heading): the closest point's arc length, the signed distance
        of `xy` from the path (m, positive to the left of its direction) and its heading."""
        s = self.closest(xy, s_hint)
        p, h, _ = self._eval(s)
        r = np.asarray(xy, dtype=np.float64) - p
        return s, float(-math.sin(h) * r[0] + math.cos(h) * r[1]), float(h)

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

    def _local(self, s):
        t = np.array([math.cos(self.h0), math.sin(self.h0)])
        return self.start + s[..., None] * t, np.full(s.shape, self.h0), np.zeros(s.shape)

    def closest(self, xy, s_hint=None, window=WINDOW):
        xy = _point(xy)
        if s_hint is not None:
            _finite(s_hint, "s_hint", "a finite arc length (m) or None")
        return float((xy - self.start) @ np.array([math.cos(self.h0), math.sin(self.h0)]))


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
        self.direction = direction
        self.length = 2 * math.pi * self.radius
        self.lap_turn = 2 * math.pi * direction

    def _local(self, s):
        R, d = self.radius, self.direction
        a = s / R
        p = np.stack([R * np.sin(a), d * R * (1 - np.cos(a))], axis=-1)
        return p, d * a, np.full(s.shape, d / R)


class FigureEight(Path):
    """Two lobes of `radius` m that meet at the origin, tangent to +x there: first the left
    (counter-clockwise) circle around (0, R), then the right one around (0, -R). The
    curvature steps from +1/R to -1/R where they meet; a lap is 4 pi R long and turns the
    heading by 0 in all."""

    closed = True
    lap_turn = 0.0

    def __init__(self, radius: float = 2.0):
        self.radius = _check_radius(radius)
        self.length = 4 * math.pi * self.radius

    def _local(self, s):
        R = self.radius
        second = s >= 2 * math.pi * R
        a = np.where(second, s - 2 * math.pi * R, s) / R
        d = np.where(second, -1.0, 1.0)
        p = np.stack([R * np.sin(a), d * R * (1 - np.cos(a))], axis=-1)
        h = np.where(second, 2 * math.pi - a, a)
        return p, h, d / R


class Waypoints(Path):
    """A smooth path through `points` (k, 2) m, in order: a cubic spline of the chord
    length, leaving the first point along `start_heading` (default +x); the origin is put
    first when the points do not start there. Its arc length is integrated numerically
    (Gauss-Legendre, 5 nodes per 1 cm piece) and inverted by cubic Hermite interpolation."""

    def __init__(self, points, start_heading: float = 0.0, through_origin: bool = True):
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
            raise ValueError(f"points: expected a finite (k, 2) array, got shape {pts.shape}")
        if len(pts) > MAX_WAYPOINTS:
            raise ValueError(f"points: expected at most {MAX_WAYPOINTS} points, got {len(pts)}")
        start_heading = _finite(start_heading, "start_heading", "a finite angle (rad)")
        if through_origin and (len(pts) == 0 or np.hypot(*pts[0]) > 1e-9):
            pts = np.vstack([[0.0, 0.0], pts])
        chords = np.hypot(*np.diff(pts, axis=0).T)
        if len(pts) < 2 or np.any(chords < 1e-6):
            raise ValueError("points: expected at least one point besides the start, and no "
                             "two consecutive points equal")
        self.points = pts
        self.knots = np.concatenate([[0.0], np.cumsum(chords)])
        t0 = np.array([math.cos(start_heading), math.sin(start_heading)])
        self._coef = np.stack([_clamped_spline(self.knots, pts[:, j], t0[j]) for j in (0, 1)])
        # arc length on a fine grid of the spline parameter: 1 cm pieces, at most MAX_TABLE
        # (and no fewer than two per spline piece) on a long path
        pieces = min(int(self.knots[-1] / 0.01), max(MAX_TABLE, 2 * len(chords)))
        u = np.linspace(0.0, self.knots[-1], max(2, pieces) + 1)
        gx, gw = np.polynomial.legendre.leggauss(5)
        du = np.diff(u)
        mid, half = 0.5 * (u[:-1] + u[1:]), 0.5 * du
        nodes = mid[:, None] + half[:, None] * gx
        speed = np.hypot(*self._spline(nodes, 1))
        self._u = u
        self._s = np.concatenate([[0.0], np.cumsum(np.sum(speed * gw, axis=1) * half)])
        self.length = float(self._s[-1])
        d1 = self._spline(u, 1)
        self._dudt = 1.0 / np.hypot(d1[0], d1[1])        # du/ds at the table's nodes
        self._h = np.unwrap(np.arctan2(d1[1], d1[0]))

    def _u_of_s(self, s):
        """u(s): cubic Hermite on the table (values and slopes du/ds = 1/|p'(u)|), so that
        p(u(s)) is arc-length parametrized to O(h^4), its derivative included."""
        i = np.clip(np.searchsorted(self._s, s, side="right") - 1, 0, len(self._s) - 2)
        h = self._s[i + 1] - self._s[i]
        t = (s - self._s[i]) / h
        t2, t3 = t * t, t * t * t
        return ((2 * t3 - 3 * t2 + 1) * self._u[i] + (t3 - 2 * t2 + t) * h * self._dudt[i]
                + (-2 * t3 + 3 * t2) * self._u[i + 1] + (t3 - t2) * h * self._dudt[i + 1])

    def _spline(self, u, der=0):
        """The spline (2, ...) or its derivative at parameters u."""
        u = np.asarray(u, dtype=np.float64)
        i = np.clip(np.searchsorted(self.knots, u, side="right") - 1, 0, len(self.knots) - 2)
        x = u - self.knots[i]
        a, b, c, d = (self._coef[:, m, i] for m in range(4))
        if der == 0:
            return a + x * (b + x * (c + x * d))
        if der == 1:
            return b + x * (2 * c + 3 * x * d)
        return 2 * c + 6 * x * d

    def _local(self, s):
        u = self._u_of_s(s)
        p = np.moveaxis(self._spline(u), 0, -1)
        d1, d2 = self._spline(u, 1), self._spline(u, 2)
        k = (d1[0] * d2[1] - d1[1] * d2[0]) / np.hypot(d1[0], d1[1]) ** 3
        # the heading from the unwrapped table, corrected to the exact tangent angle there
        h_table = np.interp(u, self._u, self._h)
        h = h_table + (np.arctan2(d1[1], d1[0]) - h_table + math.pi) % (2 * math.pi) - math.pi
        return p, h, k


def _clamped_spline(x, y, slope0):
    """Cubic pieces (4, k-1) (a, b, c, d: a + b t + c t^2 + d t^3 from each knot) through
    (x, y) with first derivative slope0 at the start and zero second derivative at the end
    (scipy's CubicSpline(bc_type=((1, slope0), 'natural')), which the tests compare)."""
    n = len(x)
    h = np.diff(x)
    if n == 2:   # a cubic with the start slope and zero end curvature
        dy = y[1] - y[0]
        c = 1.5 * (dy / h[0] - slope0) / h[0]
        return np.array([[y[0]], [slope0], [c], [-c / (3 * h[0])]])
    # second derivatives M at the knots: the tridiagonal system (sub, diag, sup), O(n)
    slope = np.diff(y) / h
    sub = np.concatenate([h[:-1], [0.0]])                       # row i + 1's, i = 0..n-2
    diag = np.concatenate([[2 * h[0]], 2 * (h[:-1] + h[1:]), [1.0]])
    sup = np.concatenate([[h[0]], h[1:]])                       # row i's, i = 0..n-2
    r = np.concatenate([[6 * (slope[0] - slope0)], 6 * np.diff(slope), [0.0]])
    M = _tridiagonal(sub, diag, sup, r)
    a = y[:-1]
    b = (y[1:] - y[:-1]) / h - h * (2 * M[:-1] + M[1:]) / 6
    return np.array([a, b, M[:-1] / 2, (M[1:] - M[:-1]) / (6 * h)])


def _tridiagonal(sub, diag, sup, r):
    """x of the tridiagonal system (Thomas' algorithm; the spline's is diagonally dominant)"""
    n = len(diag)
    c, d = np.empty(n - 1), np.empty(n)
    c[0], d[0] = sup[0] / diag[0], r[0] / diag[0]
    for i in range(1, n):
        den = diag[i] - sub[i - 1] * c[i - 1]
        if i < n - 1:
            c[i] = sup[i] / den
        d[i] = (r[i] - sub[i - 1] * d[i - 1]) / den
    for i in range(n - 2, -1, -1):
        d[i] -= c[i] * d[i + 1]
    return d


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
