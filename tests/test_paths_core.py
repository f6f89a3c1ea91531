"""The paths' geometry in C (`csrc/path.c`, `csrc/path_spline.c`, `unicycle._core.Path`):
held to the NumPy restatement `tests/path_reference.py` on many random arc lengths (inside,
beyond both ends, laps, negative) for all four kinds, then checked on its own geometry
(unit speed, heading slope = curvature, the spline through its points, the closest point's
residual normal to the path), its array shapes, pickling, refusals and memory."""

import copy
import math
import pickle

import numpy as np
import path_reference as ref
import pytest
from path_task_reference import draw_path

from unicycle import _core, paths

LANE = draw_path(np.random.default_rng(0))   # seed 0 draws a lane change
assert isinstance(LANE, paths.Waypoints)
WAYPOINTS = [[1, 0.2], [2, 1], [3, 0.5], [4, 0]]

# (the C path, its NumPy reference)
CASES = {
    "line": (paths.Line(0.3, (1.0, -2.0)), ref.Line(0.3, (1.0, -2.0))),
    "circle": (paths.Circle(1.5), ref.Circle(1.5)),
    "circle-right": (paths.Circle(0.7, -1), ref.Circle(0.7, -1)),
    "eight": (paths.FigureEight(2.0), ref.FigureEight(2.0)),
    "eight-large": (paths.FigureEight(40.0), ref.FigureEight(40.0)),
    "waypoints": (paths.Waypoints(WAYPOINTS), ref.Waypoints(WAYPOINTS)),
    "waypoints-free": (paths.Waypoints([[0.5, 2.0], [1.5, 2.5], [1.0, 4.0]], start_heading=1.2,
                                       through_origin=False),
                       ref.Waypoints([[0.5, 2.0], [1.5, 2.5], [1.0, 4.0]], start_heading=1.2,
                                     through_origin=False)),
    "two-points": (paths.Waypoints([[2.0, 1.0]], start_heading=-0.4),
                   ref.Waypoints([[2.0, 1.0]], start_heading=-0.4)),
    "lane-change": (LANE, ref.Waypoints(np.array(LANE.points))),
}


def arc_lengths(path, rng, n=4000):
    """inside, beyond both ends (several laps of a closed path), negative"""
    L = path.length if math.isfinite(path.length) else 50.0
    return np.concatenate([rng.uniform(0, L, n), rng.uniform(-3 * L, 0, n // 4),
                           rng.uniform(L, 4 * L, n // 4), [0.0, L, -L, 2 * L, 1e-300]])


@pytest.mark.parametrize("name", CASES)
def test_c_evaluation_is_the_numpy_reference(name):
    path, r = CASES[name]
    s = arc_lengths(path, np.random.default_rng(1))
    p, h, k = path._eval(s)
    pr, hr, kr = r._eval(s)
    np.testing.assert_allclose(p, pr, rtol=0, atol=1e-12)
    np.testing.assert_allclose(h, hr, rtol=0, atol=1e-12)
    scale = np.max(np.abs(kr))    # a spline's curvature crosses 0: relative to its largest
    np.testing.assert_allclose(k, kr, rtol=1e-9, atol=1e-9 * scale)
    if math.isfinite(r.length):
        assert path.length == pytest.approx(r.length, rel=1e-12, abs=0)
    assert (path.closed, path.lap_turn) == (r.closed, r.lap_turn)
    # closest and errors, with and without a hint, from points off the path
    rng = np.random.default_rng(2)
    si = s[rng.integers(0, 4000, 60)]
    for sj in si:
        hj = path.heading(sj)
        xy = path.point(sj) + rng.uniform(-0.4, 0.4) * np.array([-np.sin(hj), np.cos(hj)]) \
            + rng.uniform(-0.05, 0.05, 2)
        hint = sj + rng.uniform(-0.3, 0.3)
        np.testing.assert_allclose(path.errors(xy, hint), r.errors(xy, hint), rtol=0, atol=1e-9)
        assert path.closest(xy, hint, 2.5) == pytest.approx(r.closest(xy, hint, 2.5), abs=1e-9)
    for xy in ([0.3, 0.1], [1.0, -0.5], [-0.7, 1.9]):
        assert path.closest(xy) == pytest.approx(r.closest(xy), abs=1e-9)


@pytest.mark.parametrize("name", CASES)
def test_unit_speed_heading_slope_and_orthogonal_residual(name):
    path, _ = CASES[name]
    L = path.length if math.isfinite(path.length) else 50.0
    s = np.random.default_rng(3).uniform(-2.0, L + 2.0, 500)
    e = 1e-5
    speed = np.hypot(*((path.point(s + e) - path.point(s - e)) / (2 * e)).T)
    # arc length to O(h^4) of the 1 cm pieces, 1e-8 here; 2e-6 in a piece that holds a knot,
    # where the spline's third derivative jumps (the reference's table does the same)
    np.testing.assert_allclose(speed, 1.0, atol=5e-6)
    assert np.median(np.abs(speed - 1.0)) < 1e-7
    # d heading / ds = curvature, away from its steps (the eight's lobes, a spline's ends)
    steps = [0.0, L] + ([2 * math.pi * path.radius] if isinstance(path, paths.FigureEight)
                        else [])
    far = np.min(np.abs(np.mod(s, L)[:, None] - np.array(steps)), axis=1) > 1e-3 \
        if path.closed else np.min(np.abs(s[:, None] - np.array(steps)), axis=1) > 1e-3
    dh = (path.heading(s + e) - path.heading(s - e)) / (2 * e)
    np.testing.assert_allclose(dh[far], path.curvature(s)[far], atol=1e-5)
    for sj in s[::25]:                                 # the residual is normal to the path
        xy = path.point(sj) + 0.2 * np.array([-np.sin(path.heading(sj)), np.cos(path.heading(sj))])
        sc = path.closest(xy, sj + 0.1)
        assert abs((xy - path.point(sc)) @ path.tangent(sc)) < 1e-9


@pytest.mark.parametrize("name", ["waypoints", "waypoints-free", "two-points", "lane-change"])
def test_spline_goes_through_its_points_along_its_start_heading(name):
    w, _ = CASES[name]
    np.testing.assert_allclose(w.point(0.0), w.points[0], atol=1e-12)
    assert w.heading(0.0) == pytest.approx(w.start_heading, abs=1e-12)
    for q in w.points[1:]:
        s, lateral, _ = w.errors(q, None)
        assert abs(lateral) < 1e-9 and np.hypot(*(w.point(s) - q)) < 1e-9
    assert abs(w.curvature(w.length)) < 1e-9                   # the natural end: no curvature
    np.testing.assert_allclose(w.point(w.length), w.points[-1], atol=1e-9)
    # the knots are the cumulative chords; beyond the end the path runs straight on
    np.testing.assert_allclose(w.knots, np.concatenate([[0], np.cumsum(np.hypot(
        *np.diff(w.points, axis=0).T))]), rtol=1e-15)
    h = w.heading(w.length)
    np.testing.assert_allclose(w.point(w.length + 3.0), w.points[-1] + 3.0 * np.array(
        [math.cos(h), math.sin(h)]), atol=1e-9)


def test_shapes_broadcast_and_scalars():
    for path, _ in CASES.values():
        s = np.linspace(0.0, 3.0, 12).reshape(3, 4)
        assert path.point(s).shape == (3, 4, 2) and path.heading(s).shape == (3, 4)
        assert path.curvature(s).shape == (3, 4) and path.tangent(s).shape == (3, 4, 2)
        np.testing.assert_array_equal(path.point(s)[1, 2], path.point(s[1, 2]))
        assert path.point(1.0).shape == (2,) and np.shape(path.heading(1.0)) == ()
        assert path.point([]).shape == (0, 2) and path.curvature(2).shape == ()
        big = np.linspace(-5.0, 5.0, 10_001)                   # evaluated without the GIL
        np.testing.assert_array_equal(path.heading(big)[::1000], path.heading(big[::1000]))


def test_paths_pickle_as_their_arguments():
    for path, _ in CASES.values():
        for clone in (pickle.loads(pickle.dumps(path)), copy.deepcopy(path)):
            assert type(clone) is type(path) and clone._c is not path._c
            s = np.linspace(-3.0, 80.0, 301)
            np.testing.assert_array_equal(clone._eval(s)[0], path._eval(s)[0])
            assert clone.errors([0.4, 0.3], 1.0) == path.errors([0.4, 0.3], 1.0)
    # a lane change's pickle is its points and two arguments, not its 200 kB table
    assert len(pickle.dumps(LANE)) < 2000 < LANE._c.nbytes / 100


def test_memory_and_table_bounds():
    pieces = int(LANE.knots[-1] / 0.01)
    assert LANE._c.pieces == pieces and len(LANE._s) == pieces + 1
    # 8 bytes each: 2 k points, k knots, 8 (k - 1) coefficients, 4 (pieces + 1) table rows
    k = len(LANE.points)
    spline = 8 * (3 * k + 8 * (k - 1) + 4 * (pieces + 1))
    assert 0 < LANE._c.nbytes - spline < 256                  # and the ucPath itself
    assert 195_000 < LANE._c.nbytes < 215_000
    assert paths.Circle(3.0)._c.nbytes < 256 and paths.Circle(3.0)._c.table is None
    # the largest spline: every point, the whole table
    x = np.arange(1, paths.MAX_WAYPOINTS + 1) * 0.5
    w = paths.Waypoints(np.column_stack([x, np.zeros_like(x)]))
    assert w._c.pieces == paths.MAX_TABLE and 15.1e6 < w._c.nbytes < 15.3e6
    assert w.length == pytest.approx(x[-1], rel=1e-12)


def test_the_core_refuses_by_argument_name():
    P = _core.Path
    for r in (0.0, -1.0, math.nan, math.inf, 1e6 * (1 + 1e-15)):
        with pytest.raises(ValueError, match="radius: expected a length 0 < radius <= 1e"):
            P.circle(r, 1)
        with pytest.raises(ValueError, match="radius"):
            P.eight(r)
    with pytest.raises(ValueError, match="direction: expected"):
        P.circle(1.0, 0)
    with pytest.raises(ValueError, match="Line: expected a finite heading and start"):
        P.line(0.0, math.nan, 0.0)
    for pts, match in (([[0.0, 0.0]], "points: expected at least one point besides"),
                       ([[1.0, 0.0], [1.0, 0.0]], "no two consecutive points equal"),
                       ([[1.0, math.nan]], "points: expected finite coordinates"),
                       ([[1e308, 0.0], [-1e308, 0.0]], "points: expected a path of finite "
                                                        "length")):
        with pytest.raises(ValueError, match=match):
            P.spline(np.array(pts), 0.0, True)
    with pytest.raises(ValueError, match="points: expected at most 100000 points"):
        P.spline(np.ones((paths.MAX_WAYPOINTS + 1, 2)), 0.0, True)
    with pytest.raises(ValueError, match=r"points: expected shape \(n, 2\)"):
        P.spline(np.ones(4), 0.0, True)
    with pytest.raises(ValueError, match="start_heading: expected a finite angle"):
        P.spline(np.ones((1, 2)), math.inf, True)
    # through the face: the overflowing spline was an OverflowError naming nothing
    with pytest.raises(ValueError, match="points: expected a path of finite length"):
        paths.Waypoints([[1e308, 0.0], [-1e308, 0.0]])
    c = paths.Circle(1.0)._c
    with pytest.raises(ValueError, match="s: expected finite arc lengths"):
        c.point(np.array([0.0, math.inf]))
    with pytest.raises(TypeError, match="s: expected real numbers"):
        c.heading("1")
    with pytest.raises(ValueError, match=r"xy: expected a point \(x, y\), got shape \(3,\)"):
        c.closest([0.0, 1.0, 2.0])
    with pytest.raises(TypeError, match="xy: expected real numbers"):
        c.closest("ab")
    for w in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="window: expected a finite window > 0 m"):
            c.closest([0.0, 1.0], 0.0, w)
    with pytest.raises(TypeError, match="window"):
        c.closest([0.0, 1.0], 0.0, True)
    with pytest.raises(ValueError, match="window: expected a search span"):
        c.closest([0.0, 1.0], 1e308, 1e308)                     # its end overflows
    with pytest.raises(ValueError, match="der: expected 0, 1 or 2 on a spline"):
        c.spline_at(0.0)
    assert c.evaluations == 0                                  # no search ran


def test_search_costs_are_the_bounds():
    # with a hint: one pass of 1 cm samples over the window, then 4 Newton steps and the
    # two distances that keep Newton's answer only where it is closer than the sample
    c = paths.FigureEight(2.0)
    c.closest([0.3, 0.1], 0.2)
    assert c._c.evaluations == 201 + 6
    c.closest([0.3, 0.1], 0.2, 3.0)
    assert c._c.evaluations - 207 == 601 + 6
    # without: a whole lap in passes of at most CLOSEST_SAMPLES, coarse to fine
    big = paths.FigureEight(1e5)
    big.closest([1.0, 2.0])
    passes = big._c.evaluations - 6
    assert paths.CLOSEST_SAMPLES < passes <= 3 * paths.CLOSEST_SAMPLES
    # a line's is its projection, no search
    line = paths.Line(0.5)
    assert line.closest([1.0, 1.0]) == pytest.approx(math.cos(0.5) + math.sin(0.5), abs=1e-15)
    assert line._c.evaluations == 0


def test_one_path_shared_by_threads_gives_the_serial_answers():
    # the C evaluation is reentrant: threads evaluating one path at once (the GIL released
    # for large arrays) get the bits of one thread alone
    from concurrent.futures import ThreadPoolExecutor

    s = [np.random.default_rng(i).uniform(-10.0, 80.0, 50_000) for i in range(8)]
    serial = [LANE._eval(si) for si in s]
    with ThreadPoolExecutor(4) as pool:
        threaded = list(pool.map(LANE._eval, s))
    for a, b in zip(serial, threaded):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
