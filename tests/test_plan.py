"""The trajectory optimizer (csrc/plan.c) and the MPC built on it (docs/motion.md)."""

import math

import numpy as np
import pytest

import unicycle
from unicycle import MPC, PlanError, Planner, simulate
from unicycle.envs import TORQUE_LIMITS
from unicycle.model import ACTUATORS, NQ
from unicycle.simulation import paper_initial_state


def dense_kkt(K):
    ap, ai, ax = K
    n = len(ap) - 1
    D = np.zeros((n, n))
    for j in range(n):
        D[ai[ap[j]:ap[j + 1]], j] = ax[ap[j]:ap[j + 1]]
    return D


def stacked(step, N, nu):
    """the step in the KKT's unknown order: du_k, dz_{k+1}, lam_k per stage"""
    return np.concatenate([np.concatenate([step["du"][k], step["dz"][k + 1], step["dlam"][k]])
                           for k in range(N)])


@pytest.fixture(scope="module")
def turned_planner():
    """a planner a few iterations into the paper-start turn: defects, active barrier terms"""
    p = Planner(0.5, 0.5, horizon=0.6)
    q0, qd0 = paper_initial_state(p.model)
    p.solve(q0, qd0, iterations=3)
    return p


def test_kkt_sparse_ldl_klu_riccati_agree_with_dense(turned_planner):
    p = turned_planner
    N, nu = p.steps, 4
    K, rhs, _ = p.kkt("ldl")
    D = dense_kkt(K)
    assert np.array_equal(D, D.T)
    ref = np.linalg.solve(D, rhs)
    scale = np.max(np.abs(ref))
    for solver in ("ldl", "klu", "riccati"):
        _, rhs_s, step = p.kkt(solver)
        assert np.array_equal(rhs_s, rhs)
        s = stacked(step, N, nu)
        assert np.max(np.abs(s - ref)) <= 1e-9 * scale, solver
        assert np.all(step["dz"][0] == 0)          # the initial state is not a variable
    # its dynamics rows hold the shooting defects F(z_k, u_k) - z_{k+1}
    from unicycle.linearize import reduced_state
    a, m = p.arrays(), p.model
    defect = np.array([reduced_state(np.concatenate(m.step(
        a["x"][k, :NQ], a["x"][k, NQ:], m.actuate(a["u"][k], "pattern2"), 0.01))) - a["z"][k + 1]
        for k in range(N)])
    assert np.max(np.abs(rhs.reshape(N, nu + 20)[:, nu + 10:] - defect)) < 1e-12


def test_plan_converges_and_its_torques_replay_the_planned_states():
    tr = unicycle.plan(0.5, 0.0, horizon=1.0)
    assert tr.info["converged"] and tr.info["defect"] < 1e-8
    m = unicycle.Model()
    q, qd = tr.q[0], tr.qd[0]
    for k in range(len(tr.u)):
        q, qd = m.step(q, qd, m.actuate(tr.u[k], "pattern2"), 0.01)
    # open loop through the plant: an unstable system, so a loose but real bound
    assert np.max(np.abs(q - tr.q[-1])) < 1e-5
    assert abs(0.2 * tr.rate("psi")[-1] - 0.5) < 0.01
    limits = np.array([TORQUE_LIMITS[n] for n in ACTUATORS["pattern2"]])
    assert np.all(np.abs(tr.u) < limits)
    assert tr.upright and len(tr) == 101


@pytest.mark.parametrize("solver", ["ldl", "klu", "riccati"])
def test_solvers_reach_the_same_plan(solver):
    p = Planner(0.3, 0.2, horizon=0.4, solver=solver)
    q0, qd0 = paper_initial_state(p.model)
    p.solve(q0, qd0, iterations=40)
    assert p.info["converged"]
    ref = Planner(0.3, 0.2, horizon=0.4, solver="ldl")
    ref.solve(q0, qd0, iterations=40)
    assert np.max(np.abs(p.arrays()["u"] - ref.arrays()["u"])) < 1e-4


def test_bad_input_is_refused_by_name():
    with pytest.raises(ValueError, match="command"):
        MPC(float("nan"), 0.0)
    with pytest.raises(ValueError, match="command"):
        Planner(0.0, math.inf)
    with pytest.raises(ValueError, match="horizon"):
        Planner(0.0, 0.0, horizon=0)
    with pytest.raises(ValueError, match="horizon"):
        unicycle.plan(0.5, 0.0, horizon=0.0)
    with pytest.raises(ValueError, match="tilt_max"):
        Planner(0.0, 0.0, tilt_max=2.0)                 # no interior: past pi/2
    with pytest.raises(ValueError, match="u_max"):
        Planner(0.0, 0.0, torque_limits=0.0)            # infeasible bounds
    with pytest.raises(ValueError, match="solver"):
        Planner(0.0, 0.0, solver="cholesky")
    p = Planner(0.0, 0.0, horizon=0.1)
    q = p.model.assemble(gamma=0.6)
    with pytest.raises(PlanError, match="infeasible") as e:
        p.solve(q, np.zeros(NQ))                        # starts outside |gamma| < 0.5
    assert e.value.status == "argument"
    with pytest.raises(ValueError, match="^q: expected finite"):
        p.solve(np.full(NQ, np.nan), np.zeros(NQ))


def test_a_diverging_iterate_is_a_plan_error_not_a_plan():
    p = Planner(0.0, 0.0, horizon=0.1)
    q0, qd0 = paper_initial_state(p.model)
    z = np.zeros((11, 10))
    z[:, 5] = 1e300                                      # a wheel speed that overflows a step
    p.guess(z, np.zeros((10, 4)))
    with pytest.raises(PlanError) as e:
        p.solve(q0, qd0, iterations=5)
    assert e.value.status in ("nonfinite", "solve", "projection")
    z[:, 5] = np.nan
    p.guess(z, np.zeros((10, 4)))
    with pytest.raises(PlanError, match="non-finite"):
        p.solve(q0, qd0, iterations=5)
    p.reset()                                            # a cold start recovers
    p.solve(q0, qd0, iterations=5)
    assert np.all(np.isfinite(p.arrays()["u"]))


@pytest.fixture(scope="module")
def scenario_a():
    ctrl = MPC(0.5, 0.5)
    return ctrl, simulate(ctrl, 10.0, dt=0.01)


def test_scenario_a_rides_and_turns_to_the_command(scenario_a):
    ctrl, tr = scenario_a
    assert tr.status == "ok" and tr.upright and tr.t[-1] == pytest.approx(10.0)
    after = tr.t >= 5.0
    v = tr.params.r_w * tr.rate("psi")
    assert np.max(np.abs(v[after] - 0.5)) <= 0.05
    assert np.max(np.abs(tr.coord("alpha")[after] - 0.5)) <= 0.05
    limits = np.array([TORQUE_LIMITS[n] for n in ACTUATORS["pattern2"]])
    assert np.all(np.abs(tr.u) <= limits)
    assert tr.summary()["residual_max"] < 1e-12
    assert len(ctrl.solve_times) == 1000


def test_scenario_b_one_ride_episode_as_a_privileged_expert():
    """one seeded Ride-v0 episode (examples/evaluate_mpc.py runs the 100 of docs/motion.md)"""
    import gymnasium as gym
    env = gym.make("unicycle/Ride-v0")
    obs, _ = env.reset(seed=0)
    ctrl = MPC(0.0, 0.0)
    policy = ctrl.policy(env)
    errors, steps = [], 0
    while True:
        obs, _, term, trunc, _ = env.step(policy(obs))
        steps += 1
        assert not term                                   # no fall
        if steps > 500:
            errors.append(np.abs(obs[11:13]))
        if trunc:
            break
    assert steps == 1000
    sim = env.unwrapped.sim
    assert ctrl.command == pytest.approx(tuple(sim.command[0]))
    v_err, heading_err = np.mean(errors, axis=0)
    assert v_err <= 0.05 and heading_err <= 0.05
    with pytest.raises(ValueError, match="control step"):
        MPC(0.0, 0.0, dt=0.02).policy(env)
