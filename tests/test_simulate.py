"""simulate(): the paper's experiments, the C and Python paths, outputs."""

import csv
import warnings

import numpy as np
import pytest

import unicycle
from unicycle import Pattern1, Pattern2, simulate
from unicycle.trajectory import Trajectory


@pytest.fixture(scope="module")
def paper_runs():
    return {"pattern1": simulate(Pattern1()), "pattern2": simulate(Pattern2())}


@pytest.mark.parametrize("name", ["pattern1", "pattern2"])
def test_paper_experiments_stay_upright_and_roll_settles(paper_runs, name):
    tr = paper_runs[name]
    assert tr.upright and tr.t[-1] == pytest.approx(10.0)
    s = tr.summary()
    assert s["roll_settle_s"] is not None and s["roll_settle_s"] < 1.0
    assert abs(s["gamma_final"]) < 1e-5
    assert s["beta_abs_max"] < 0.05                # pitch stays in a small range
    assert abs(s["alpha_final"]) > 0.05             # yaw does not return to zero
    assert s["residual_max"] < 1e-12


def test_pattern2_smaller_pitch_range_and_leg_torque_than_pattern1(paper_runs):
    s1, s2 = paper_runs["pattern1"].summary(), paper_runs["pattern2"].summary()
    assert s2["beta_range"] < s1["beta_range"]
    assert s2["tau_leg_peak"] < s1["tau_leg_peak"]


def test_hip_torque_alternates_with_the_crank(paper_runs):
    tr = paper_runs["pattern1"]
    right = np.array([unicycle.control.pattern1_right(p) for p in tr.coord("psi")[:-1]])
    assert np.all(tr.torque("tau_th3")[right] == 0)
    assert np.all(tr.torque("tau_th1")[~right] == 0)
    assert right.any() and (~right).any()


def test_python_callable_path_matches_c_rollout():
    c = Pattern2()
    fast = simulate(c, t_final=0.5)
    slow = simulate(lambda t, q, qd: c(t, q, qd), t_final=0.5, actuation="pattern2")
    np.testing.assert_allclose(slow.q, fast.q, rtol=0, atol=1e-11)
    np.testing.assert_allclose(slow.u, fast.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(slow.energy, fast.energy, rtol=1e-12)


def test_chunked_progress_run_equals_one_call():
    a = simulate(Pattern1(), t_final=2.5, progress=False)
    b = simulate(Pattern1(), t_final=2.5, progress=True)
    assert len(a) == len(b) == 2501
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.u, b.u)


def test_unforced_fall_stops_at_tilt_limit_and_balances_energy():
    tr = simulate(None, t_final=5.0)
    assert tr.status == "fell" and not tr.upright
    assert 0.2 < tr.t[-1] < 2.0
    assert max(abs(tr.coord("beta")[-1]), abs(tr.coord("gamma")[-1])) > 1.0
    assert max(abs(tr.coord("beta")[-2]), abs(tr.coord("gamma")[-2])) <= 1.0
    e = tr.energy_balance()
    assert e["dissipated"] > 0.1
    assert abs(e["defect"]) < 1e-4 * e["dissipated"]


def test_energy_balance_with_motors(paper_runs):
    e = paper_runs["pattern2"].energy_balance()
    assert abs(e["defect"]) < 1e-3 * e["work_in"]


def test_tilt_limit_and_bad_arguments():
    tr = simulate(None, t_final=5.0, tilt_limit=0.2)
    assert tr.status == "fell" and abs(tr.coord("beta")[-1]) > 0.2
    with pytest.raises(ValueError, match="dt"):
        simulate(Pattern2(), dt=0)
    with pytest.raises(ValueError, match="tilt_limit"):
        simulate(Pattern2(), tilt_limit=2.0)
    with pytest.raises(ValueError, match="controller returned shape"):
        simulate(lambda t, q, qd: np.zeros(3), t_final=0.01, actuation="all")


def test_npz_and_csv_round_trip(tmp_path):
    tr = simulate(Pattern2(), t_final=0.2)
    tr.to_npz(tmp_path / "r.npz")
    back = Trajectory.from_npz(tmp_path / "r.npz")
    np.testing.assert_array_equal(back.q, tr.q)
    assert back.summary() == tr.summary()
    tr.to_csv(tmp_path / "r.csv")
    with open(tmp_path / "r.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][:4] == ["t", "x0", "y0", "psi"] and "tau_eta" in rows[0]
    assert len(rows) == len(tr) + 1
    assert float(rows[-1][0]) == pytest.approx(0.2)


def test_plot_writes_six_panels(tmp_path):
    tr = simulate(Pattern1(), t_final=0.3)
    fig = tr.plot(tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 10_000
    axes = fig.get_axes()
    assert len(axes) == 6
    assert [a.get_title()[:3] for a in axes] == ["(a)", "(b)", "(c)", "(d)", "(e)", "(f)"]
    assert all(a.get_ylabel() for a in axes) and all(a.get_legend() for a in axes)


def test_no_function_of_the_package_shadows_one_of_its_modules():
    """`unicycle.plan` and `unicycle.simulate` are functions; their modules are
    `unicycle.planning` and `unicycle.simulation`, each importable and holding what the docs
    name (docs/api.md), and no package attribute hides a submodule of the same name."""
    import importlib
    import pkgutil
    import types

    planning = importlib.import_module("unicycle.planning")
    simulation = importlib.import_module("unicycle.simulation")
    assert unicycle.plan is planning.plan and unicycle.simulate is simulation.simulate
    assert planning.MAX_HORIZON == 20.0 and set(planning.SOLVERS) == {"ldl", "klu", "riccati"}
    q0, qd0 = simulation.paper_initial_state(unicycle.Model())
    assert q0[unicycle.IDX["beta"]] == q0[unicycle.IDX["gamma"]] == simulation.PAPER_TILT
    assert not qd0.any()
    modules = {info.name for info in pkgutil.iter_modules(unicycle.__path__)}
    assert {"planning", "simulation"} <= modules and not {"plan", "simulate"} & modules
    for name in modules:
        if hasattr(unicycle, name):
            assert isinstance(getattr(unicycle, name), types.ModuleType), name


# ---- errors that name what was wrong ----

def test_simulate_refuses_what_is_not_a_controller_naming_controller():
    with pytest.raises(TypeError, match=r"got the class Pattern2.*simulate\(Pattern2\(\)"):
        unicycle.simulate(unicycle.Pattern2, t_final=0.01)
    with pytest.raises(TypeError, match=r"^controller: expected .* got 'pattern2'"):
        unicycle.simulate("pattern2", t_final=0.01)
    with pytest.raises(TypeError, match=r"lqr_controller\(\)\[0\]"):
        unicycle.simulate(unicycle.linearize.lqr_controller(), t_final=0.01)


def test_simulate_refuses_a_q0_with_open_loops_above_the_tolerance():
    m = unicycle.Model()
    with pytest.raises(ValueError, match=r"q0: its leg loops are open by 0\.55 m"):
        unicycle.simulate(unicycle.Pattern2(), q0=np.zeros(11), t_final=0.01)
    # a closed q0 a little off (below LOOP_TOLERANCE) is projected without a word
    q = m.assemble(beta=0.01)
    q[unicycle.IDX["th1"]] += 1e-4
    assert 0 < np.abs(m.loop_residual(q)).max() < unicycle.model.LOOP_TOLERANCE
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr = unicycle.simulate(unicycle.Pattern2(), q0=q, t_final=0.01)
    assert tr.residual[0, 0] < 1e-9


def test_project_warns_above_the_tolerance_and_step_explains_a_failed_closure():
    m = unicycle.Model()
    with pytest.warns(unicycle.model.ProjectionWarning, match=r"open by 0\.55 m"):
        q, _ = m.project(np.zeros(11), np.zeros(11))
    assert np.abs(m.loop_residual(q)).max() < 1e-9
    q = m.assemble(beta=0.01)
    qd = m.consistent_velocity(q, psid=1.0)
    with pytest.raises(FloatingPointError, match=r"loop closure.*dt = 10 s.*smaller dt"):
        m.step(q, qd, np.zeros(11), 10.0)


def test_params_scaled_lists_the_fields():
    with pytest.raises(TypeError, match=r"unknown field 'foo'; the fields are m_w, .* g$"):
        unicycle.Params().scaled(foo=2)
