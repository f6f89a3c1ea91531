"""Riding anywhere (docs/motion.md): the API of the planner and the MPC, headings over the full
circle, paths. Closed-loop runs here are short (seconds); the command grid and the laps of
docs/motion.md are scripts/motion_grid.py's."""

import json
import math
import pickle

import numpy as np
import pytest

import unicycle
from unicycle import MPC, PlanError, Planner, simulate


def test_horizons_are_seconds_everywhere():
    assert MPC(0.5, 0.0, horizon=0.5).planner.steps == 50
    assert Planner(0.5, 0.0, horizon=0.3).steps == 30
    assert MPC(0.5, 0.0).planner.horizon == pytest.approx(1.0)
    # a number of steps passed as seconds is refused, naming the unit
    for make in (lambda: unicycle.plan(0.5, 0.5, horizon=100), lambda: MPC(0.5, 0.0, horizon=100),
                 lambda: Planner(0.5, 0.0, horizon=60)):
        with pytest.raises(ValueError, match="horizon: it is in seconds"):
            make()
    with pytest.raises(ValueError, match="whole number"):
        Planner(0.5, 0.0, horizon=0.105)
    with pytest.raises(ValueError, match="horizon"):
        MPC(0.5, 0.0, horizon=True)


def test_simulate_takes_the_mpc_dt_and_fall_limit():
    m = MPC(0.5, 0.0)
    tr = simulate(m, t_final=0.05)
    assert tr.t[1] == pytest.approx(0.01) and len(tr) == 6
    assert tr.tilt_limit == 0.5 == m.tilt_limit
    assert isinstance(tr.upright, bool) and json.dumps(tr.upright) == "true"
    with pytest.raises(ValueError, match="dt = 0.01 s"):
        simulate(MPC(0.5, 0.0), t_final=0.05, dt=1e-3)
    assert simulate(MPC(0.5, 0.0), t_final=0.02, dt=0.01).t[-1] == pytest.approx(0.02)


def test_unconverged_plans_say_so_and_hint():
    with pytest.raises(PlanError, match="iterations=") as e:
        unicycle.plan(0.5, 3.0, horizon=1.0, iterations=2)
    assert e.value.status == "converge" and "horizon=3.0" in str(e.value)
    tr = unicycle.plan(0.5, 3.0, horizon=1.0, iterations=2, require_converged=False)
    assert tr.status == "unconverged" and not tr.info["converged"] and not tr.upright


def test_mpc_and_planner_pickle_with_their_warm_start():
    m = MPC(0.5, 0.5)
    tr = simulate(m, t_final=0.1)
    q, qd = tr.q[-1], tr.qd[-1]
    m2 = pickle.loads(pickle.dumps(m))
    assert m2.planner.steps == m.planner.steps and m2.command == m.command
    np.testing.assert_allclose(m2(0.1, q, qd), m(0.1, q, qd), rtol=0, atol=1e-9)
    p = pickle.loads(pickle.dumps(Planner(0.2, 0.1, horizon=0.2)))   # never solved: cold
    assert p.solve(q, qd, 3).shape == (4,)


def test_a_raising_controller_leaves_its_partial_run_on_the_exception():
    def ctrl(t, q, qd):
        if t > 0.0045:
            raise RuntimeError("boom")
        return np.zeros(4)
    ctrl.actuation = "pattern2"
    with pytest.raises(RuntimeError, match="boom") as e:
        simulate(ctrl, t_final=1.0)
    tr = e.value.trajectory
    assert tr.status == "controller_error" and len(tr) == 6 and len(tr.u) == 5
    assert tr.t[-1] == pytest.approx(0.005) and not tr.upright
    assert any(".trajectory" in n for n in e.value.__notes__)


def test_u_turn_takes_one_way_round_and_holds_it():
    """MPC(0.5, pi) used to fall at 1.15 s: the counter-yaw crossed the wrap and the target
    jumped to the other side"""
    m = MPC(0.5, math.pi)
    tr = simulate(m, t_final=2.5)
    assert tr.upright
    assert m.target_heading in (math.pi, -math.pi)
    alpha = tr.coord("alpha")
    # it turns towards the target it chose, through the whole run
    assert np.sign(alpha[-1]) == np.sign(m.target_heading) and abs(alpha[-1]) > 1.0
    m.set_command(0.5, math.pi)                      # the same command: the same turn
    assert m.target_heading is not None
    m.set_command(0.5, -3 * math.pi / 2)             # a new one: chosen at the next call
    assert m.target_heading is None
    m(2.5, tr.q[-1], tr.qd[-1])
    turn = m.target_heading - alpha[-1]
    assert abs(turn) <= math.pi and abs(math.remainder(m.target_heading + 1.5 * math.pi,
                                                       2 * math.pi)) < 1e-12


def test_a_held_heading_settles_on_the_momentum_the_robot_carries():
    """a large turn at speed: the turntable rate reference from the conserved vertical
    momentum (MPC.conserved_row) leaves no steady heading offset (it was 0.03-0.24 rad)"""
    m = MPC(1.5, 2.0)
    tr = simulate(m, t_final=6.0)
    assert tr.upright
    last = tr.t >= 5.0
    assert np.max(np.abs(tr.coord("alpha")[last] - 2.0)) < 0.02
    assert np.max(np.abs(tr.speed()[last] - 1.5)) < 0.01


@pytest.mark.parametrize("rate", ["gamma", "beta"])
def test_a_push_of_2_rad_per_s_is_recovered(rate):
    from unicycle.model import FREE, IDX
    m = MPC(0.5, 0.0)
    tr0 = simulate(m, t_final=1.0)
    q, qd = tr0.q[-1], tr0.qd[-1]
    rates = [qd[IDX[n]] + (-2.0 if n == rate else 0.0) for n in FREE]
    tr = simulate(m, t_final=3.0, q0=q, qd0=m.planner.model.consistent_velocity(q, *rates))
    assert tr.upright and abs(tr.coord("gamma")[-1]) < 0.05
    assert max(m.iteration_counts[100:110]) == m.max_iterations  # it re-planned harder
    assert np.median(m.iteration_counts[-100:]) == 1            # and then rode on one


# ---------------------------------------------------------------- paths
from unicycle import paths  # noqa: E402


@pytest.mark.parametrize("path", [paths.Line(), paths.Circle(1.5), paths.Circle(1.0, -1),
                                  paths.FigureEight(2.0),
                                  paths.Waypoints([[1, 0.2], [2, 1], [3, 0.5], [4, 0]])],
                         ids=["line", "circle", "circle-right", "eight", "waypoints"])
def test_paths_start_at_the_origin_along_x_and_are_arc_length_parametrized(path):
    np.testing.assert_allclose(path.point(0.0), [0, 0], atol=1e-12)
    assert path.heading(0.0) == pytest.approx(0.0, abs=1e-12)
    s = np.linspace(0.05, min(path.length, 20.0) - 0.05, 200)
    e = 1e-6
    # d point / ds is the unit tangent, d heading / ds the curvature (central differences)
    dp = (path.point(s + e) - path.point(s - e)) / (2 * e)
    tol = 1e-6
    np.testing.assert_allclose(dp, path.tangent(s), atol=tol)
    dh = (path.heading(s + e) - path.heading(s - e)) / (2 * e)
    far = np.abs(np.remainder(s, 2 * math.pi * 2.0)) > 1e-3   # the eight's curvature step
    np.testing.assert_allclose(dh[far], path.curvature(s)[far], atol=5 * tol)
    # closest point: a point pushed off the path by d along the normal comes back to s
    n = np.stack([-path.tangent(s)[:, 1], path.tangent(s)[:, 0]], axis=-1)
    for si, ni in list(zip(s, n))[::20]:
        xy = path.point(si) + 0.05 * ni
        sc, lat, _ = path.errors(xy, si + 0.1)
        assert sc == pytest.approx(si, abs=1e-6) and lat == pytest.approx(0.05, abs=1e-6)


def test_path_lengths_and_laps():
    c, f = paths.Circle(1.5), paths.FigureEight(2.0)
    assert c.length == pytest.approx(2 * math.pi * 1.5) and f.length == pytest.approx(8 * math.pi)
    assert c.heading(c.length + 1.0) == pytest.approx(2 * math.pi + 1.0 / 1.5)
    np.testing.assert_allclose(f.point(2 * math.pi * 2.0 + 0.5 * math.pi * 2.0), [2, -2],
                               atol=1e-12)                       # the right lobe's far side
    assert f.curvature(1.0) == pytest.approx(0.5) and f.curvature(13.0) == pytest.approx(-0.5)
    w = paths.Waypoints([[2, 0], [4, 1]])
    poly = w.samples(1e-4)
    assert w.length == pytest.approx(np.sum(np.hypot(*np.diff(poly, axis=0).T)), rel=1e-6)
    with pytest.raises(ValueError, match="radius"):
        paths.Circle(0.0)
    with pytest.raises(ValueError, match="points"):
        paths.Waypoints([[0, 0], [0, 0]])


def test_waypoint_spline_is_scipys_clamped_natural_spline():
    from scipy.interpolate import CubicSpline
    w = paths.Waypoints([[1, 0.2], [2, 1], [3, 0.5], [4, 0]])
    u = np.linspace(0, w.knots[-1], 97)
    for j, slope in ((0, 1.0), (1, 0.0)):
        ref = CubicSpline(w.knots, w.points[:, j], bc_type=((1, slope), "natural"))
        np.testing.assert_allclose(w._spline(u)[j], ref(u), atol=1e-12)


def test_cross_track_of_a_straight_ride_is_its_lateral_offset():
    tr = simulate(MPC(0.5, 0.0), t_final=0.5)
    ct = paths.cross_track(tr, paths.Line())
    np.testing.assert_allclose(ct, np.abs(tr.coord("y0")), atol=1e-12)
    ct2 = paths.cross_track(tr, paths.Line(start=(0.0, 0.3)))
    np.testing.assert_allclose(ct2, np.abs(tr.coord("y0") - 0.3), atol=1e-12)


def test_the_mpc_follows_a_circle():
    """4 s on a 1.5 m circle at 0.8 m/s from rest (scripts/motion_grid.py rides the laps)"""
    path = paths.Circle(1.5)
    m = MPC(path=path, speed=0.8)
    tr = simulate(m, t_final=4.0)
    assert tr.upright
    ct = paths.cross_track(tr, path)
    assert np.max(ct) < 0.25 and np.sqrt(np.mean(ct[tr.t >= 3.5] ** 2)) < 0.05
    assert m._s == pytest.approx(path.closest([tr.coord("x0")[-2], tr.coord("y0")[-2]]),
                                 abs=1e-6)
    with pytest.raises(ValueError, match="heading"):
        MPC(path=path, speed=0.5, heading=1.0)
    with pytest.raises(ValueError, match="path"):
        MPC(path="circle", speed=0.5)


def test_a_fast_start_on_a_path_is_ramped_and_stays_near_it():
    """From rest at 1.3 m/s on a line: the reference speed ramps at 0.5 m/s^2 (the whole
    command at once swerves 0.76 m in the first 2 s, docs/motion.md); the robot keeps within
    0.15 m of the line and is back within 3 cm (RMS) once at speed"""
    path = paths.Line()
    m = MPC(path=path, speed=1.3)
    tr = simulate(m, t_final=5.0)
    assert tr.upright
    ct = paths.cross_track(tr, path)
    assert np.max(ct) < 0.15, np.max(ct)
    assert np.sqrt(np.mean(ct[tr.t >= 4.0] ** 2)) < 0.03
    assert m.command == (1.3, 0.0)                     # the command as given
    v = m.planner.params.r_w * tr.qd[-1, unicycle.IDX["psi"]]
    assert m.reference[0] == pytest.approx(1.3) and v == pytest.approx(1.3, abs=0.1)
    # at or below RAMP_ABOVE the command is taken at once: the same run to the bit
    a, b = (simulate(MPC(path=paths.Circle(1.5), speed=0.8, speed_ramp=r), t_final=0.3)
            for r in (0.5, None))
    np.testing.assert_array_equal(a.q, b.q)
    for bad in (0.0, -1.0, math.inf, math.nan, True, "0.5"):
        with pytest.raises(ValueError, match="speed_ramp"):
            MPC(path=path, speed=1.3, speed_ramp=bad)


def test_motion_runs_record_their_command_and_plot_it(tmp_path):
    pytest.importorskip("matplotlib")
    m = MPC(0.5, 1.0)
    tr = simulate(m, t_final=0.3)
    assert tr.command.shape == (len(tr.u), 2) and tr.label == "MPC"
    np.testing.assert_allclose(tr.command[-1], [0.5, 1.0])
    fig = tr.plot(tmp_path / "ride.png")
    assert fig.axes[3].get_ylabel().endswith("(m/s)")
    assert all(len(ax.child_axes) == 0 for ax in fig.axes)      # no 0.6 s insets on a ride
    fig = tr.plot_track(paths.Line(), file=tmp_path / "track.png")
    assert "cross-track RMS" in fig.axes[0].get_title()
    assert (tmp_path / "track.png").stat().st_size > 1000
    assert simulate(unicycle.Pattern2(), t_final=0.01).command is None


# ---------------------------------------------------------------- RideCommands-v1
def test_ride_commands_change_during_the_episode_and_single_and_vector_agree():
    import env_reference as ref
    import gymnasium as gym
    spec = gym.spec("unicycle/RideCommands-v1")
    assert spec.vector_entry_point and spec.kwargs["task"] == "ride_commands"
    env = gym.make("unicycle/RideCommands-v1")
    env.reset(seed=7)
    sim = env.unwrapped.sim
    cmds = [sim.command[0].copy()]
    for _ in range(400):
        env.step(np.zeros(4, np.float32))
        cmds.append(sim.command[0].copy())
        if sim.fallen()[0]:
            break
    # the schedule is a function of the episode time; check it directly over 60 s
    t = np.arange(0, 6000) * 0.01
    sched = tuple(sim.schedule[[0] * len(t), j] for j in range(4))
    c = ref.command_at(sched, t)
    assert len(np.unique(c[:, 1])) >= 10                   # headings change, over the circle
    assert np.ptp(c[:, 1]) > 4.0 and np.all(np.abs(c[:, 1]) <= math.pi)
    assert np.all((c[:, 0] >= 0) & (c[:, 0] <= 1.0))
    np.testing.assert_allclose(c[0], cmds[0])
    np.testing.assert_allclose(cmds[1:], c[1:len(cmds)], atol=1e-12)
    # the same seed gives the same schedule in the native vector env
    venv = gym.make_vec("unicycle/RideCommands-v1", num_envs=2,
                        vectorization_mode="vector_entry_point")
    venv.reset(seed=[7, 8])
    vsim = venv.unwrapped.sim if hasattr(venv, "unwrapped") else venv.sim
    np.testing.assert_array_equal(vsim.schedule[0], sim.schedule[0])
    for _ in range(5):
        venv.step(np.zeros((2, 4), np.float32))
    np.testing.assert_allclose(vsim.command[0], ref.command_at(
        tuple(sim.schedule[[0], j] for j in range(4)), np.array([0.05]))[0])


def test_the_mpc_rides_a_ride_commands_episode_through_a_command_change():
    import gymnasium as gym
    env = gym.make("unicycle/RideCommands-v1", max_episode_steps=400)
    env.reset(seed=0)
    policy = MPC().policy(env)
    sim = env.unwrapped.sim
    seen = set()
    for _ in range(400):
        _, _, term, trunc, _ = env.step(policy(None))
        seen.add(round(float(sim.command[0, 1]), 9))
        assert not term
        if trunc:
            break
    assert len(seen) >= 2                                   # it lived through a change


# ---------------------------------------------------------------- Path-v1
def test_path_v1_observes_path_relative_errors_and_ends_off_the_path():
    import gymnasium as gym
    spec = gym.spec("unicycle/Path-v1")
    assert spec.vector_entry_point and spec.kwargs["task"] == "path"
    env = gym.make("unicycle/Path-v1")
    obs, _ = env.reset(seed=4)
    sim = env.unwrapped.sim
    assert obs.shape == env.observation_space.shape == (17,)
    path = sim.task_config.paths[0]
    assert obs[14] == pytest.approx(path.curvature(0.0), abs=1e-6)   # kappa at the start
    obs, *_ = env.step(np.zeros(4, np.float32))
    xy = sim.batch.state[0, :2]
    s, e, h = path.errors(xy, 0.0)
    assert obs[13] == pytest.approx(e, abs=1e-6) and sim.command[0, 1] == pytest.approx(h)
    assert obs[15] == pytest.approx(path.curvature(s + 0.5), abs=1e-6)
    # 1 m off the path ends the episode, with the cross-track penalty in the reward
    sim.batch.state[0, 1] += 1.5 * np.sign(path.curvature(0.0) or 1.0)
    _, reward, term, _, _ = env.step(np.zeros(4, np.float32))
    assert term and abs(sim.task_config.lateral[0]) > 1.0
    # the draws: circles, figure-eights and lane changes
    kinds = set()
    for seed in range(12):
        env.reset(seed=seed)
        kinds.add(type(sim.task_config.paths[0]).__name__)
    assert kinds == {"Circle", "FigureEight", "Waypoints"}
    venv = gym.make_vec("unicycle/Path-v1", num_envs=2, vectorization_mode="vector_entry_point")
    vobs, _ = venv.reset(seed=[4, 5])
    assert vobs.shape == (2, 17)


def test_the_mpc_follows_a_path_v1_episode():
    import gymnasium as gym
    env = gym.make("unicycle/Path-v1", max_episode_steps=300)
    env.reset(seed=1)
    policy = MPC().policy(env)
    sim = env.unwrapped.sim
    for _ in range(300):
        _, _, term, trunc, _ = env.step(policy(None))
        assert not term
        if trunc:
            break
    assert policy.mpc.path is sim.task_config.paths[0] and abs(sim.task_config.lateral[0]) < 0.1
