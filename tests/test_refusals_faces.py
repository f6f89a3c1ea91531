"""Nothing silent on the newer surfaces (docs/reliability.md): the paths, the env options, the
planner's and the batch's arguments, the Trajectory's views and the SB3 adapter. Each case was
accepted silently, or failed with a raw error naming no argument (IndexError, OverflowError,
ZeroDivisionError, AttributeError), or cost without bound, before the fix; each now raises an
exception naming the argument, or does the bounded work it should."""

import math

import gymnasium as gym
import numpy as np
import pytest

import unicycle
import unicycle.envs  # noqa: F401 - registers the ids
from unicycle import _core, paths
from unicycle.paths import Circle, FigureEight, Line, Waypoints


# ---- paths: NaN and inf are refused by name
@pytest.mark.parametrize("path", [Line(), Circle(1.5), FigureEight(2.0),
                                  Waypoints([[1.0, 0.0], [2.0, 1.0]])],
                         ids=["line", "circle", "figure8", "waypoints"])
def test_paths_refuse_non_finite_input_by_name(path):
    for s in (math.nan, math.inf, -math.inf, [0.0, math.nan]):
        for f in (path.point, path.heading, path.tangent, path.curvature):
            with pytest.raises(ValueError, match="s: expected finite arc lengths"):
                f(s)
    with pytest.raises(ValueError, match="xy: expected a finite point"):
        path.closest([math.nan, 0.0])
    with pytest.raises(ValueError, match="s_hint: expected a finite arc length"):
        path.closest([0.1, 0.0], s_hint=math.nan)
    with pytest.raises(TypeError, match="s_hint"):
        path.closest([0.1, 0.0], s_hint="0")
    # a finite hint still works: the closest point's offset is normal to the path there
    xy = np.array([0.3, 0.05])
    s = path.closest(xy, s_hint=0.0)
    assert abs((xy - path.point(s)) @ path.tangent(s)) < 1e-9


def test_waypoints_and_radius_arguments_by_name():
    with pytest.raises(ValueError, match="start_heading: expected a finite angle"):
        Waypoints([[1.0, 0.0]], start_heading=math.nan)
    with pytest.raises(TypeError, match="start_heading"):
        Waypoints([[1.0, 0.0]], start_heading="north")
    for r in (1e300, math.inf, 0.0, -1.0):
        with pytest.raises(ValueError, match=r"radius: expected a length 0 < radius <= 1e\+06"):
            Circle(r)
    with pytest.raises(ValueError, match="points: expected at most 100000 points"):
        Waypoints(np.zeros((paths.MAX_WAYPOINTS + 1, 2)) + 1.0)


def test_cost_is_bounded_and_the_answer_still_exact():
    # a 1e4 m figure-eight: the first closest-point search was 1.26e7 samples; the C
    # search counts the path evaluations it makes (_core.Path.evaluations)
    f = FigureEight(1e4)
    xy = np.array([3.0, 1.0])
    s = f.closest(xy)
    assert 20_001 < f._c.evaluations < 10 * paths.CLOSEST_SAMPLES   # more than one pass
    near = np.linspace(s - 1.0, s + 1.0, 20_001)                # 0.1 mm around the answer
    assert np.min(np.hypot(*(f.point(near) - xy).T)) >= np.hypot(*(f.point(s) - xy)) - 1e-9
    assert abs(s - 3.0) < 0.01                                  # by the origin, heading +x
    # a small one: the same branch as a dense brute-force search
    g = FigureEight(2.0)
    dense = np.linspace(0.0, g.length, 400_001)
    for xy in ([0.5, 0.3], [1.0, -3.9], [-0.2, 2.1]):
        brute = dense[np.argmin(np.sum((g.point(dense) - xy) ** 2, axis=1))]
        assert g.closest(xy) == pytest.approx(brute, abs=1e-4)
    # a 1e6 m waypoint leg: the arc-length table was 1e8 pieces
    w = Waypoints([[1e6, 0.0]])
    assert len(w._s) <= paths.MAX_TABLE + 1
    assert w.length == pytest.approx(1e6, rel=1e-12)
    np.testing.assert_allclose(w.point(5e5), [5e5, 0.0], atol=1e-6)


def test_many_waypoints_spline_is_banded_and_scipy_s():
    scipy = pytest.importorskip("scipy.interpolate")
    k = 20_000  # the dense system would be 3.2 GB
    x = np.cumsum(np.full(k, 0.5))
    pts = np.column_stack([x, np.sin(0.01 * np.arange(k))])
    w = Waypoints(pts, start_heading=0.2)
    for j in (0, 1):
        ref = scipy.CubicSpline(w.knots, w.points[:, j],
                                bc_type=((1, [math.cos(0.2), math.sin(0.2)][j]), "natural"))
        np.testing.assert_allclose(w._coef[j][::-1], ref.c, rtol=1e-9, atol=1e-9)


def test_mpc_on_a_large_figure_eight_starts_quickly():
    path = FigureEight(1e4)
    mpc = unicycle.MPC(0.5, horizon=0.2, path=path)
    before = path._c.evaluations
    q, qd = unicycle.simulate.__globals__["paper_initial_state"](mpc.planner.model)
    mpc(0.0, q, qd)
    assert 0 < path._c.evaluations - before < 10 * paths.CLOSEST_SAMPLES


# ---- env options
@pytest.mark.parametrize("kw, match", [
    ({"cross_track_weight": math.nan}, "cross_track_weight: expected a finite number"),
    ({"cross_track_weight": math.inf}, "cross_track_weight: expected a finite number"),
    ({"cross_track_weight": -1.0}, "cross_track_weight: expected a finite number >= 0"),
    ({"preview": (math.nan, math.nan)}, "preview: expected two finite numbers"),
    ({"preview": (0.5,)}, "preview: expected two finite numbers"),
])
def test_path_v1_options_by_name(kw, match):
    with pytest.raises(ValueError, match=match):
        gym.make("unicycle/Path-v1", task_kwargs=kw)


@pytest.mark.parametrize("segment, err", [((math.inf, math.inf), ValueError),
                                          ((1.0,), ValueError), ((3.0, 2.0), ValueError),
                                          ((0.0, 1.0), ValueError), ("ab", TypeError)])
def test_ride_commands_segment_by_name(segment, err):
    with pytest.raises(err, match="segment: expected two"):
        gym.make("unicycle/RideCommands-v1", task_kwargs={"segment": segment})


NAN, INF = math.nan, math.inf


@pytest.mark.parametrize("env_id, kw, err, match", [
    # Balance
    ("unicycle/Balance-v1", {"effort_weight": NAN}, ValueError, "effort_weight: expected a finite"),
    ("unicycle/Balance-v1", {"effort_weight": -1.0}, ValueError, "effort_weight: .* >= 0"),
    ("unicycle/Balance-v1", {"effort_weight": "a"}, TypeError, "effort_weight: expected a number"),
    # Ride
    ("unicycle/Ride-v1", {"effort_weight": INF}, ValueError, "effort_weight: expected a finite"),
    ("unicycle/Ride-v1", {"speed_range": (NAN, 1.0)}, ValueError, "speed_range: expected two"),
    ("unicycle/Ride-v1", {"speed_range": (1.0, 0.0)}, ValueError, "speed_range: .*lo <= hi"),
    ("unicycle/Ride-v1", {"speed_range": (0.0, 1e3)}, ValueError, "speed_range: .*<= 100"),
    ("unicycle/Ride-v1", {"speed_range": (0.5,)}, ValueError, "speed_range: expected two"),
    ("unicycle/Ride-v1", {"speed_range": 3.0}, TypeError, "speed_range: expected two numbers"),
    ("unicycle/Ride-v1", {"heading_range": (-INF, INF)}, ValueError, "heading_range: expected"),
    ("unicycle/Ride-v1", {"heading_range": (1.0, -1.0)}, ValueError, "heading_range: .*lo <= hi"),
    ("unicycle/Ride-v1", {"speed_scale": 0.0}, ValueError, "speed_scale: expected a finite .* > 0"),
    ("unicycle/Ride-v1", {"heading_scale": NAN}, ValueError, "heading_scale: expected a finite"),
    # RideCommands
    ("unicycle/RideCommands-v1", {"segment": (1e7, 1e7)}, ValueError, "segment: .*<= 1e\\+06"),
    ("unicycle/RideCommands-v1", {"ramp": (NAN, 1.0)}, ValueError, "ramp: expected two"),
    ("unicycle/RideCommands-v1", {"ramp": (2.0, 1.0)}, ValueError, "ramp: .*lo <= hi"),
    ("unicycle/RideCommands-v1", {"ramp": (-1.0, 1.0)}, ValueError, "ramp: .*0 <= lo"),
    ("unicycle/RideCommands-v1", {"ramp": (1.0, INF)}, ValueError, "ramp: expected two"),
    ("unicycle/RideCommands-v1", {"ramp_probability": NAN}, ValueError, "ramp_probability: "),
    ("unicycle/RideCommands-v1", {"ramp_probability": 1.5}, ValueError, "ramp_probability: .*<= 1"),
    ("unicycle/RideCommands-v1", {"ramp_probability": -0.1}, ValueError, "ramp_probability: "),
    ("unicycle/RideCommands-v1", {"ramp_probability": None}, TypeError, "ramp_probability: "),
    ("unicycle/RideCommands-v1", {"ramp_probability": True}, TypeError, "ramp_probability: "),
    ("unicycle/RideCommands-v1", {"speed_range": (2.0, 1.0)}, ValueError, "speed_range: "),
    ("unicycle/RideCommands-v1", {"heading_range": (0.0, NAN)}, ValueError, "heading_range: "),
    # Path
    ("unicycle/Path-v1", {"radius_range": (INF, INF)}, ValueError, "radius_range: expected two"),
    ("unicycle/Path-v1", {"radius_range": (0.0, 1.0)}, ValueError, "radius_range: .*0 < lo"),
    ("unicycle/Path-v1", {"radius_range": (3.0, 2.0)}, ValueError, "radius_range: .*lo <= hi"),
    ("unicycle/Path-v1", {"radius_range": (1.0, 1e4)}, ValueError, "radius_range: .*<= 1000"),
    ("unicycle/Path-v1", {"lane_shift": (1e5, 1e5)}, ValueError, "lane_shift: .*<= 10"),
    ("unicycle/Path-v1", {"lane_shift": (1e300,) * 2}, ValueError, "lane_shift: .*<= 10"),
    ("unicycle/Path-v1", {"lane_shift": (NAN, 1.0)}, ValueError, "lane_shift: expected two"),
    ("unicycle/Path-v1", {"lane_shift": (1.0,)}, ValueError, "lane_shift: expected two"),
    ("unicycle/Path-v1", {"off_path": NAN}, ValueError, "off_path: expected a finite"),
    ("unicycle/Path-v1", {"off_path": 0.0}, ValueError, "off_path: .* > 0"),
    ("unicycle/Path-v1", {"off_path": 1e300}, ValueError, "off_path: .*<= 100"),
    ("unicycle/Path-v1", {"preview": (1.0, 1e9)}, ValueError, "preview: .*<= 100"),
    ("unicycle/Path-v1", {"preview": (-1.0, 1.0)}, ValueError, "preview: .*>= 0"),
    ("unicycle/Path-v1", {"speed_range": (0.5, INF)}, ValueError, "speed_range: expected two"),
])
def test_task_options_by_name(env_id, kw, err, match):
    with pytest.raises(err, match=match):
        gym.make(env_id, task_kwargs=kw)


def test_kernel_refuses_a_bad_schedule_config():
    b = unicycle.Batch(1, dt=0.01)
    high = np.full(13, 10.0)
    args = (b, _core.TASK_RIDE_COMMANDS, np.ones(b.nu), high, 0.5, 0.5)
    _core.Task(*args, command_range=(0, 1, -1, 1))
    for kw in ({"segment": (0.0, 1.0)}, {"segment": (2.0, 1.0)}, {"segment": (1.0, 2e6)},
               {"ramp": (-1.0, 1.0)}, {"ramp": (2.0, 1.0)}, {"ramp_probability": 1.5},
               {"ramp_probability": math.nan}, {"command_range": (1, 0, -1, 1)},
               {"command_range": (0, 1, 1, -1)}):
        with pytest.raises(ValueError, match="ride_commands: 0 < segment"):
            _core.Task(*args, **{"command_range": (0, 1, -1, 1), **kw})
    for kw, name in (({"segment": (math.inf, math.inf)}, "segment"),
                     ({"ramp": (math.nan, 1.0)}, "ramp"), ({"segment": (1.0,)}, "segment")):
        with pytest.raises(ValueError, match=f"^{name}"):
            _core.Task(*args, **kw)


def test_reset_options_and_vector_episode_length_by_name():
    env = gym.make("unicycle/RideCommands-v1")
    with pytest.raises(TypeError, match="options: expected a dict or None, got str"):
        env.reset(options="x")
    venv = gym.make_vec("unicycle/Path-v1", num_envs=2)
    with pytest.raises(TypeError, match="options: expected a dict or None"):
        venv.reset(options=["reset_mask"])
    for env_id in ("unicycle/Balance-v1", "unicycle/Path-v1", "unicycle/RideCommands-v1"):
        with pytest.raises(ValueError, match="max_episode_steps: expected None or an int >= 1"):
            gym.make_vec(env_id, num_envs=2, max_episode_steps=0)
    assert gym.make_vec("unicycle/Path-v1", num_envs=2, max_episode_steps=5).max_episode_steps == 5


# ---- the planner, the batch, the model
def test_planner_arguments_and_kkt_failure_by_name():
    with pytest.raises(ValueError, match="torque_scale: expected 1e-150 <= torque_scale"):
        unicycle.Planner(torque_scale=1e-200)
    with pytest.raises(ValueError, match="torque_scale"):
        unicycle.Planner(torque_scale=1e200)
    # a singular KKT (no weight on anything, no regularization) at a tilt of 0.01 rad: the
    # Newton step names the KKT system, not the tilt's coordinate singularity
    p = unicycle.Planner(0.5, horizon=0.1, state_scale=np.full(10, np.inf), torque_scale=1e150,
                         reg=0.0, terminal=0.0)
    q = p.model.assemble(beta=0.01, gamma=0.01)
    p.solve(q, np.zeros(11), iterations=0)
    with pytest.raises(unicycle.PlanError, match=r"kkt: the Newton step's KKT system \(ldl\)") \
            as e:
        p.kkt()
    assert "gamma" not in str(e.value) and e.value.status == "solve"


def test_batch_controller_and_model_substeps_by_name():
    with pytest.raises(TypeError, match="controller: expected None or a controller that runs"):
        unicycle.Batch(2, controller=object())
    m = unicycle.Model()
    q = m.assemble(beta=0.01, gamma=0.01)
    for f in (lambda s: m.step_jacobians(q, np.zeros(11), np.zeros(4), 0.01, substeps=s),
              lambda s: m.step_vjp(q, np.zeros(11), np.zeros(4), np.zeros(12), 0.01,
                                   substeps=s)):
        with pytest.raises(ValueError, match="substeps: expected 1 <= substeps <= 1000000"):
            f(2**63)
        with pytest.raises(TypeError, match="substeps: expected an int"):
            f(True)
    with pytest.raises(TypeError, match="dt: expected a number"):
        unicycle.Batch(2, dt=True)


# ---- the Trajectory's views
@pytest.fixture(scope="module")
def ride():
    return unicycle.simulate(unicycle.Pattern2(), t_final=0.2, progress=False)


def test_trajectory_repr_is_one_line_and_views_refuse_by_name(ride, tmp_path):
    r = repr(ride)
    assert r == "Trajectory('pattern2', 201 samples, t = 0 .. 0.2 s, status 'ok')"
    empty = unicycle.Trajectory(t=np.zeros(0), q=np.zeros((0, 11)), qd=np.zeros((0, 11)),
                                u=np.zeros((0, 4)), residual=np.zeros((0, 2)),
                                energy=np.zeros(0), actuation="pattern2")
    assert empty._repr_mimebundle_() == {"text/plain": repr(empty)}
    pytest.importorskip("plotly")
    with pytest.raises(ValueError, match=r"trajs\[0\]: expected a Trajectory with at least one"):
        empty.to_html(tmp_path / "x.html")
    with pytest.raises(TypeError, match=r"trajs\[1\]: expected a Trajectory, got str"):
        ride.to_html(tmp_path / "x.html", "x")


def test_trajectory_rich_display_has_an_html_fallback(ride):
    pytest.importorskip("plotly")
    b = ride._repr_mimebundle_()
    assert set(b) == {"application/vnd.plotly.v1+json", "text/html", "text/plain"}
    assert b["text/plain"] == repr(ride)
    assert len(b["application/vnd.plotly.v1+json"]["frames"]) > 1
    html = b["text/html"]
    # plotly.js itself inside (nbconvert's page has no other copy), and the figure's frames
    assert "Plotly.newPlot(" in html and "Plotly.addFrames(" in html and len(html) > 3_000_000


# ---- the SB3 adapter
def test_sb3_adapter_metadata_and_default_id():
    pytest.importorskip("stable_baselines3")
    from unicycle.sb3 import make_vec_env

    venv = make_vec_env(num_envs=2)
    assert venv.metadata["render_fps"] == 100  # 1 / the 0.01 s control step
    assert venv.action_space.high.tolist() == [1.0] * 4  # -v1: normalized actions
    from stable_baselines3.common.vec_env import VecVideoRecorder

    rec = VecVideoRecorder(make_vec_env(num_envs=1, render_mode="rgb_array"), "videos",
                           record_video_trigger=lambda i: False, video_length=2)
    assert rec.frames_per_sec == 100
