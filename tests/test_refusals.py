"""Nothing silent (docs/reliability.md, section 9): the planner's KKT solves check what they
return, the planner checks its start as `simulate` does, numeric arguments are refused by name
with their range, options that would do nothing are refused or applied, stale planner outputs
are refused, a fallen env follows gymnasium's rules, and `Task.reset` takes its Generator's
lock. Each case failed (silently accepted, or with a misleading error) before the fix."""

import math
import threading

import gymnasium as gym
import numpy as np
import pytest

import unicycle
from unicycle import MPC, Model, PlanError, Planner
from unicycle.envs.env_batch import EnvBatch
from unicycle.envs.single import UnicycleEnv
from unicycle.envs.vector import UnicycleVectorEnv
from unicycle.model import NQ


@pytest.fixture(scope="module")
def start():
    m = Model()
    return m.assemble(beta=0.01, gamma=0.01), np.zeros(NQ)


# ---- 1. every KKT solve checks its result
def kkt_backward_error(p):
    """the componentwise backward error of the planner's stored step in its exported KKT"""
    (ap, ai, ax), rhs, step = p.kkt()
    n = len(rhs)
    x = np.concatenate([np.concatenate([step["du"][k], step["dz"][k + 1], step["dlam"][k]])
                        for k in range(p.steps)])
    r, w = rhs.copy(), np.abs(rhs)
    for j in range(n):
        rows, vals = ai[ap[j]:ap[j + 1]], ax[ap[j]:ap[j + 1]]
        np.subtract.at(r, rows, vals * x[j])
        np.add.at(w, rows, np.abs(vals * x[j]))
    with np.errstate(invalid="ignore", divide="ignore"):
        e = np.where(w > 0, np.abs(r) / w, np.where(r == 0, 0, np.inf))
    return np.max(e)


@pytest.mark.parametrize("solver", ["ldl", "klu", "riccati"])
def test_an_inaccurate_newton_step_is_a_named_failure(solver, start):
    # state weights spanning 1e-15 .. 1e86 with reg = 0: KLU used to return a step with
    # backward error 1 (|step| 1e43) as success
    scale = np.logspace(7.5, -43, 10)
    p = Planner(0.5, 0, horizon=0.2, solver=solver, reg=0.0, state_scale=scale)
    with pytest.raises(PlanError, match="backward error") as e:
        p.solve(*start, 3)
    assert e.value.status == "solve" and not p.info["kkt_error"] <= 1e-8


@pytest.mark.parametrize("solver", ["ldl", "klu", "riccati"])
def test_an_accepted_newton_step_solves_its_kkt(solver, start):
    p = Planner(0.5, 0.2, horizon=0.3, solver=solver)
    p.solve(*start, 3)
    assert p.info["kkt_error"] <= 1e-12
    assert kkt_backward_error(p) <= 1e-12


# ---- 2. the planner's start is checked like Model's and simulate's
def test_planner_refuses_an_unassembled_start():
    p = Planner(0.5, 0, horizon=0.2)
    with pytest.raises(ValueError, match="^q: its leg loops are open by 0.55"):
        p.solve(np.zeros(11), np.zeros(11), 10)


@pytest.mark.parametrize("bad", [np.zeros(11, "datetime64[s]"), np.array(["0"] * 11),
                                 np.zeros(11, complex)])
def test_planner_refuses_non_real_states(bad, start):
    p = Planner(0.5, 0, horizon=0.05)
    with pytest.raises(TypeError, match="^q: expected real numbers"):
        p.solve(bad, start[1], 1)
    with pytest.raises(TypeError, match="^qd: expected real numbers"):
        p.solve(start[0], bad, 1)


# ---- 5. numbers: named, with their range
def test_planner_numbers_are_refused_by_name(start):
    p = Planner(0.5, 0, horizon=0.05)
    for it in (2**31, -1):
        with pytest.raises(ValueError, match="^iterations: expected an int in 0..1000000"):
            p.solve(*start, it)
    with pytest.raises(TypeError, match="^iterations"):
        p.solve(*start, 2.5)
    with pytest.raises(ValueError, match="^iterations"):
        MPC(0.5, 0, iterations=-1)
    with pytest.raises(ValueError, match="^dt: expected a finite"):
        unicycle.plan(0.5, 0, dt=0)
    with pytest.raises(ValueError, match="^horizon: .* MAX_STEPS .* GiB"):
        unicycle.plan(0.5, 0, dt=1e-300)
    with pytest.raises(ValueError, match="^horizon: .* MAX_STEPS .* GiB"):
        unicycle.plan(0.5, 0, horizon=10000.0)
    with pytest.raises(ValueError, match="^torque_scale: expected a finite number > 0"):
        Planner(0.5, 0, torque_scale=0)
    with pytest.raises(ValueError, match="^speed: no balanced riding pitch"):
        unicycle.plan(1e6, 0)
    with pytest.raises(TypeError, match="^speed: expected a number"):
        MPC("fast", 0)
    p.solve(*start, 1)
    with pytest.raises(ValueError, match="^solver: expected one of"):
        p.kkt("bad")


def test_the_binding_refuses_an_out_of_range_iteration_count(start):
    # (int) of a double beyond INT_MAX is undefined in C: refused before the cast
    p = Planner(0.5, 0, horizon=0.05)
    x0 = np.concatenate(start)
    with pytest.raises(ValueError, match="max_iter"):
        unicycle._core.plan_solve(p._cap, x0, 2.0**31, True, p.zref)


def test_ldl_with_zero_regularization_names_the_kkt_not_the_tilt(start):
    p = Planner(0.5, 0, horizon=0.2, solver="ldl", reg=0.0, state_scale=np.full(10, np.inf))
    with pytest.raises(PlanError, match="KKT") as e:
        p.solve(*start, 3)
    assert "pi/2" not in str(e.value)


def test_mpc_names_the_state_argument_when_given_observations():
    env = UnicycleEnv()
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="^q: expected shape"):
        MPC(0.5, 0)(0, obs, obs)


# ---- 7. stale planner outputs
def test_stale_planner_outputs_are_refused(start):
    p = Planner(0.5, 0, horizon=0.1)
    with pytest.raises(RuntimeError, match="^trajectory: no evaluated plan"):
        p.trajectory()
    p.guess(np.zeros((11, 10)), np.zeros((10, 4)))
    with pytest.raises(RuntimeError, match="^kkt: the iterate has not been evaluated"):
        p.kkt()
    p.solve(*start, 0)                        # evaluates the guess: now it is honest
    p.kkt()
    tr = p.trajectory()
    assert tr.residual[:, 0].max() < 1e-9     # the loops of every planned state closed


# ---- 6. options that did nothing
def test_vector_env_set_attr_applies_or_refuses():
    envs = UnicycleVectorEnv(num_envs=2, init_noise=0.0, init_rate_noise=0.0)
    envs.reset(seed=0)
    envs.set_attr("max_episode_steps", 3)
    a = np.zeros((2, envs.single_action_space.shape[0]), np.float32)
    trunc = [envs.step(a)[3] for _ in range(3)]
    assert not trunc[0].any() and not trunc[1].any() and trunc[2].all()
    with pytest.raises(AttributeError, match="num_envs"):
        envs.set_attr("num_envs", 5)
    with pytest.raises(ValueError, match="max_episode_steps"):
        envs.set_attr("max_episode_steps", -1)


@pytest.mark.parametrize("kw, match", [
    ({"obs_noise": math.nan}, "^obs_noise"), ({"obs_noise": -1}, "^obs_noise"),
    ({"init_noise": 1e300}, "^init_noise"), ({"init_noise": -0.1}, "^init_noise"),
    ({"task": "ride", "task_kwargs": {"speed_range": (1, 0)}}, "speed_range"),
])
def test_env_options_that_would_do_nothing_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        EnvBatch(2, **kw)


def test_vector_env_counts_and_seeds_are_integers():
    with pytest.raises(TypeError, match="^num_envs"):
        UnicycleVectorEnv(num_envs=1.5)
    envs = UnicycleVectorEnv(num_envs=3)
    with pytest.raises(ValueError, match="^seed"):
        envs.reset(seed=[1.5, 2, 3])
    a = envs.reset(seed=np.int64(4))[0]
    b = envs.reset(seed=4)[0]
    assert np.array_equal(a, b)


def test_batch_tilt_limits_are_checked():
    b = unicycle.Batch(2)
    for name in ("gamma_max", "beta_max"):
        with pytest.raises(ValueError, match=f"^{name}"):
            setattr(b, name, math.nan)
        with pytest.raises(ValueError, match=f"^{name}"):
            setattr(b, name, -1.0)
    b.gamma_max = 0.3
    assert b.tilt_limit == (0.3, 1.0)


def test_numpy_integer_substeps_are_accepted(start):
    m = Model()
    A, B = m.step_jacobians(*start, np.zeros(4), 0.01, substeps=np.int32(2))
    A2, B2 = m.step_jacobians(*start, np.zeros(4), 0.01, substeps=2)
    assert np.array_equal(A, A2) and np.array_equal(B, B2)
    with pytest.raises(TypeError, match="^substeps"):
        m.step_jacobians(*start, np.zeros(4), 0.01, substeps=2.0)


def test_a_diverged_model_step_raises(start):
    m = Model()
    with pytest.raises(FloatingPointError, match="diverged"):
        m.step(*start, np.zeros(11), 1.0)
    q, qd = m.step(*start, np.zeros(11), 0.01)        # a sane step is unchanged
    assert np.max(np.abs(q - start[0])) < 0.1


def test_assemble_refuses_the_wheel_past_flat():
    m = Model()
    for kw in ({"gamma": 2.0}, {"beta": -1.6}, {"gamma": math.nan}):
        with pytest.raises(ValueError, match="pi/2"):
            m.assemble(**kw)


# ---- 8. a fallen env follows gymnasium's rules
def test_single_env_refuses_a_step_after_termination():
    env = UnicycleEnv(init_noise=0.0)
    env.reset(seed=0)
    m = env.sim.model(0)
    q = m.assemble(gamma=0.49)                        # falling past fall_roll = 0.5
    env.sim.batch.reset(index=[0], state=np.concatenate([q, m.consistent_velocity(q, gammad=5)]))
    a = np.zeros(env.action_space.shape, np.float32)
    assert env.step(a)[2]                            # terminated
    with pytest.raises(gym.error.ResetNeeded):
        env.step(a)
    env.reset(seed=1)
    env.step(a)                                       # after a reset it steps again


def test_vector_env_refuses_a_step_before_reset():
    envs = UnicycleVectorEnv(num_envs=2)
    with pytest.raises(gym.error.ResetNeeded):
        envs.step(np.zeros((2, envs.single_action_space.shape[0]), np.float32))
    envs.reset(seed=0)
    envs.step(np.zeros((2, envs.single_action_space.shape[0]), np.float32))


# ---- 3. Task.reset holds the Generator's lock
def test_task_reset_takes_the_generators_lock():
    sim = EnvBatch(1)
    seed, chunks, chunk = 7, 10, 500000
    rng = np.random.Generator(np.random.PCG64(seed))
    sim.seed([rng], rng)
    go = threading.Event()

    def draw():                                      # draws without the GIL, under the lock
        go.wait()
        for _ in range(chunks):
            rng.random(chunk)

    t = threading.Thread(target=draw)
    t.start()
    go.set()
    resets = 0
    while t.is_alive() or resets < 10:
        sim.reset_all()
        resets += 1
    t.join()
    # the draws of both threads, each exactly once: the state a serial replay reaches
    per_reset = 3 + 5 + 1                            # beta gamma alpha, 5 rates, psi
    ref = np.random.PCG64(seed)
    ref.advance(chunks * chunk + resets * per_reset)
    assert rng.bit_generator.state == ref.state
