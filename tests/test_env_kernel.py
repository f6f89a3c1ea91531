"""The C task kernel (`_core.Task`, csrc/task.c) behind both envs: held to the NumPy
restatement in env_reference.py on random and edge-case states, and its step semantics
(resets, time-outs, refused actions) checked directly."""

import env_reference as ref
import numpy as np
import pytest

import unicycle
from unicycle.envs import EnvBatch, UnicycleEnv
from unicycle.params import FIELDS

R_W = FIELDS.index("r_w")


def random_states(n, rng):
    """States the observation and reward read (not physical ones: the kernel only reads
    them): wide angles (wrap), rates past the Box (clipping), exact wrap points."""
    x = rng.normal(size=(n, 22)) * rng.choice([0.1, 1.0, 10.0, 100.0], size=(n, 22))
    eta, alpha = unicycle.IDX["eta"], unicycle.IDX["alpha"]
    x[:8, eta] = [np.pi, -np.pi, 3 * np.pi, 0.0, -0.0, 2 * np.pi, 1e6, -7 * np.pi]
    x[8:12, alpha] = [np.pi, -np.pi, 0.0, 1e3]
    return x


@pytest.mark.parametrize("task", ["balance", "ride"])
@pytest.mark.parametrize("actuation", ["pattern1", "pattern2", "all"])
@pytest.mark.parametrize("normalized", [False, True])
def test_kernel_matches_the_numpy_formulas(task, actuation, normalized):
    rng = np.random.default_rng(7)
    n = 64
    sim = EnvBatch(n, task=task, actuation=actuation, randomize=0.2, normalized_actions=normalized,
              threads=1)
    sim.seed([np.random.default_rng(i) for i in range(n)], np.random.default_rng(99))
    sim.reset_all()  # randomized parameters: r_w differs per env
    r_w = sim.params_rows[:, R_W]
    assert np.ptp(r_w) > 0
    x = random_states(n, rng)
    sim.batch.state[:] = x
    cmd = rng.uniform(-3, 3, size=(n, 2))
    cmd[0] = (0.5, np.pi)
    sim.command[:] = cmd if task == "ride" else 0.0
    command = sim.command.copy()
    high = sim.obs_high.astype(np.float64)
    noise = rng.normal(size=(n, sim.task_kernel.nobs))

    assert np.array_equal(sim.task_kernel.observe(),
                          ref.observe(task, x, command, r_w, high))
    assert np.array_equal(sim.task_kernel.observe(noise),
                          ref.observe(task, x, command, r_w, high, noise))
    u = rng.normal(size=(n, sim.nu)) * sim.torque_limit
    expected = ref.reward(task, x, u, command, r_w, sim.torque_limit, sim.fall_roll,
                          sim.fall_pitch)
    assert np.array_equal(sim.task_kernel.reward(u), expected)  # the same operations, in order
    status = sim.batch.status.copy()
    assert np.array_equal(sim.task_kernel.fallen(),
                          ref.fallen(x, status, sim.fall_roll, sim.fall_pitch))


def test_step_clips_actions_and_rewards_what_it_applied():
    for normalized in (False, True):
        sim = EnvBatch(8, normalized_actions=normalized, threads=1)
        sim.reset_all()
        a = np.random.default_rng(1).normal(size=(8, sim.nu)) * (3 if normalized else 60)
        x0 = sim.batch.state.copy()
        obs, reward, term, trunc = sim.step(a.astype(np.float32))
        u = ref.torques(a.astype(np.float32), sim.torque_limit, normalized)
        assert np.array_equal(sim.task_kernel.torques, u)
        assert np.array_equal(sim.batch.last_action, u)
        # the same step through the bare batch: the kernel adds nothing to the physics
        b = unicycle.Batch(8, dt=sim.control_dt, substeps=sim.frame_skip, threads=1,
                           tilt_limit=(sim.fall_roll, sim.fall_pitch))
        b.reset(state=x0)
        b.step(u)
        assert np.array_equal(b.state, sim.batch.state)
        assert np.array_equal(reward, sim.task_kernel.reward(u))
        assert obs.dtype == np.float32 and reward.dtype == np.float64
        assert term.dtype == np.bool_ and trunc.dtype == np.bool_


def test_step_counts_resets_and_time_outs():
    sim = EnvBatch(4, max_steps=3, threads=1)
    sim.reset_all()
    a = np.zeros((4, sim.nu))
    for k in range(1, 3):
        *_, trunc = sim.step(a)
        assert np.array_equal(sim.steps, [k] * 4) and not trunc.any()
    *_, trunc = sim.step(a)
    assert trunc.all()
    # reset two envs on the next step: back to their reset_state, reward 0, neither flag
    sim.batch.state[1, unicycle.IDX["gamma"]] = 0.9  # fallen: terminated on its next step
    mask = np.array([True, False, False, True])
    obs, reward, term, trunc = sim.step(a, mask)
    assert np.array_equal(sim.steps, [0, 4, 4, 0])
    assert reward[0] == reward[3] == 0.0 and not (term[mask] | trunc[mask]).any()
    assert np.array_equal(sim.batch.state[mask], sim.batch.reset_state[mask])
    assert np.array_equal(obs, sim.task_kernel.observe())
    assert term[1] and trunc[1] and trunc[2]


def test_refused_actions_move_nothing():
    sim = EnvBatch(3, threads=1)
    sim.reset_all()
    x, steps = sim.batch.state.copy(), sim.steps.copy()
    bad = np.zeros((3, sim.nu))
    bad[2, 1] = np.nan
    for actions, match in [(bad, "env 2 element 1 is NaN"), (np.zeros((3, 2)), "shape"),
                           (np.zeros((3, sim.nu), complex), "real"), ("abc", "real"),
                           (np.full((3, sim.nu), np.inf), "finite")]:
        with pytest.raises(ValueError, match=match):
            sim.step(actions)
        with pytest.raises(ValueError, match=match):
            sim.check_actions(actions)
    assert np.array_equal(sim.batch.state, x) and np.array_equal(sim.steps, steps)
    good = sim.check_actions(np.ones((3, sim.nu), np.float32))  # what the step then reads
    assert good.dtype == np.float64 and np.array_equal(good, np.ones((3, sim.nu)))


def test_single_env_step_reads_any_real_action_alike():
    outs = []
    for a in (np.array([1.0, -2.0, 3.0, 0.5]), np.array([1.0, -2.0, 3.0, 0.5], np.float32),
              [1, -2, 3, 0.5], np.array([[1.0, 0.0], [-2.0, 0], [3.0, 0], [0.5, 0]])[:, 0],
              np.array([1.0, -2.0, 3.0, 0.5]).astype(">f8")):
        env = UnicycleEnv()
        env.reset(seed=3)
        outs.append(env.step(a))
    for o in outs[1:]:
        assert np.array_equal(o[0], outs[0][0]) and o[1:4] == outs[0][1:4]
        assert o[4] == outs[0][4]


def test_task_arguments_are_checked():
    b = unicycle.Batch(2)
    from unicycle import _core

    high = np.ones(10)
    with pytest.raises(ValueError, match="kind"):
        _core.Task(b, 5, np.ones(b.nu), high, 0.5, 0.5)
    with pytest.raises(ValueError, match="limit"):
        _core.Task(b, 0, np.ones(b.nu + 1), high, 0.5, 0.5)
    with pytest.raises(ValueError, match="obs_high"):
        _core.Task(b, 1, np.ones(b.nu), high, 0.5, 0.5)  # Ride has 13 observations
    for kw in ({"fall_roll": 2.0}, {"fall_pitch": 0.0}, {"effort_weight": -1.0},
               {"speed_scale": 0.0}, {"max_steps": -1}):
        args = {"fall_roll": 0.5, "fall_pitch": 0.5, **kw}
        with pytest.raises(ValueError, match="Task: expected"):
            _core.Task(b, 0, np.ones(b.nu), high, **args)
    with pytest.raises(ValueError, match="Task: expected"):
        _core.Task(b, 0, -np.ones(b.nu), high, 0.5, 0.5)
    with pytest.raises(TypeError):
        _core.Task(object(), 0, np.ones(b.nu), high, 0.5, 0.5)
    t = _core.Task(b, 0, np.ones(b.nu), high, 0.5, 0.5)
    with pytest.raises(ValueError, match="2 envs, not 1"):
        t.step_single_env(np.zeros(b.nu))


def _trajectory(dt, frame_skip, seconds=0.5):
    env = UnicycleEnv(dt=dt, frame_skip=frame_skip, init_noise=0.02, fall_roll=1.4,
                      fall_pitch=1.4)
    env.reset(seed=11)
    rng = np.random.default_rng(5)
    xs = []
    for _ in range(round(seconds / 0.01)):
        env.step(0.5 * rng.uniform(-1, 1, env.sim.nu) * env.sim.torque_limit)
        xs.append(env.sim.batch.state[0].copy())
    assert env.sim.batch.status[0] == 0
    xs = np.array(xs)
    assert np.abs(xs[:, [unicycle.IDX["gamma"], unicycle.IDX["beta"]]]).max() > 1.0  # a fall
    return xs


def test_the_default_control_step_is_one_accurate_rkg_step():
    """The default dt = 10 ms with frame_skip 1: one Runge-Kutta-Gill step per control step.
    Against 1 ms x 10 (error ~1e-9 here) it is off by < 1e-5 rad (measured 4.1e-6) after
    0.5 s of random torques at half the limits, falling past 1 rad of tilt under gravity,
    and the error is 4th order (halving dt divides it by 16.0), so 10 ms is inside RKG's
    asymptotic range, not at its edge."""
    env = UnicycleEnv()
    assert (env.sim.dt, env.sim.frame_skip) == (0.01, 1)
    fine = _trajectory(1e-3, 10)
    e10 = np.abs(_trajectory(1e-2, 1) - fine)[:, :11].max()
    e5 = np.abs(_trajectory(5e-3, 2) - fine)[:, :11].max()
    assert e10 < 1e-5
    assert 14 < e10 / e5 < 18


def test_a_refused_action_changes_nothing_the_next_step_sees():
    """With observation noise too: a refused step leaves the noise stream alone, so the run
    continues exactly as if the bad call had not been made."""
    runs = []
    for bad in (False, True):
        env = UnicycleEnv(obs_noise=0.01)
        env.reset(seed=4)
        a = np.full(env.sim.nu, 0.5, np.float32)
        env.step(a)
        if bad:
            with pytest.raises(ValueError, match="finite"):
                env.step(np.full(env.sim.nu, np.nan))
        runs.append([env.step(a)[0] for _ in range(3)])
    assert all(np.array_equal(x, y) for x, y in zip(*runs))


@pytest.mark.parametrize("task", ["balance", "ride"])
@pytest.mark.parametrize("random_crank", [True, False])
@pytest.mark.parametrize("randomize", [None, 0.2])
@pytest.mark.parametrize("seed", [0, 7])
def test_reset_states_are_the_plain_draws(task, random_crank, randomize, seed):
    """The resets drawn in C (`_core.Task.reset`, continuing each env's NumPy generator) give
    exactly the states and commands of drawing each env the plain way in NumPy (`uniform`
    calls one at a time, `Model.assemble`, `consistent_velocity`), with each env's own
    (randomized) parameters, and leave every generator where those draws leave it: for
    `reset_all`, for the immediate resets and for the NEXT_STEP ones into `reset_state`."""
    import copy

    from unicycle.params import Params

    n = 12
    sim = EnvBatch(n, task=task, randomize=randomize, random_crank=random_crank,
                   init_noise=0.2, init_rate_noise=1.0, threads=1,
                   task_kwargs={"speed_range": (-0.3, 0.9)} if task == "ride" else None)
    sim.seed([np.random.default_rng(seed + i) for i in range(n)], np.random.default_rng(99))
    idx = np.array([0, 3, 4, 11])
    mask = np.isin(np.arange(n), idx)

    def plain_draws(which, rngs):
        for i in which:
            model = unicycle.Model(Params.from_array(sim.params_rows[i]))
            yield i, ref.initial_state(model, rngs[i], sim.init_noise, sim.init_rate_noise,
                                       random_crank, sim.task_config)

    sim.batch.status[:] = 3  # a reset makes an env healthy again, at time 0, steps 0
    sim.steps[:] = 5
    before = [copy.deepcopy(r) for r in sim.rngs]
    sim.reset_all()
    if randomize:  # the parameters are drawn first, then the states
        for r in before:
            r.uniform(1 - np.full(len(sim.randomize), 0.2), 1.2)
    for i, (xi, ci) in plain_draws(range(n), before):
        assert np.array_equal(sim.batch.state[i], xi) and np.array_equal(sim.command[i], ci)
    assert not sim.batch.status.any() and not sim.batch.time.any() and not sim.steps.any()
    for r, p in zip(sim.rngs, before):
        assert r.bit_generator.state == p.bit_generator.state
    for now in (True, False):
        plain = [copy.deepcopy(r) for r in sim.rngs]
        untouched = sim.batch.state[~mask].copy(), sim.batch.reset_state[~mask].copy()
        sim.reset_now(mask) if now else sim.prepare_autoreset(mask)
        target = sim.batch.state if now else sim.batch.reset_state
        for i, (xi, ci) in plain_draws(idx, plain):
            assert np.array_equal(target[i], xi) and np.array_equal(sim.command[i], ci)
        assert np.array_equal(sim.batch.state[~mask], untouched[0])
        assert np.array_equal(sim.batch.reset_state[~mask], untouched[1])
    with pytest.raises(TypeError, match=r"generators\[1\]: expected a numpy.random.Generator"):
        sim.task_kernel.reset([sim.rngs[0], 3], [0, 1])
    with pytest.raises(ValueError, match="generators: expected 2"):
        sim.task_kernel.reset(sim.rngs[:1], [0, 1])
    with pytest.raises(ValueError, match="index outside"):
        sim.task_kernel.reset(sim.rngs[:1], [n])
    with pytest.raises(ValueError, match="free: expected finite"):
        sim.batch.assemble([0], np.array([[np.nan, 0, 0, 0, 0, 0, 0, 0, 0, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        sim.batch.assemble([0, 1], np.zeros((1, 10)))
    with pytest.raises(IndexError):
        sim.batch.assemble([n], np.zeros((1, 10)))


@pytest.mark.parametrize("task", ["balance", "ride"])
@pytest.mark.parametrize("threads", [1, 2])
def test_fused_step_equals_the_separate_calls(task, threads):
    """The step's observation, reward, fall and time-out, computed by each batch worker right
    after its lane groups step, are exactly what `observe()`, `reward()` and `fallen()` give
    afterwards, in every lane position, remainder group and worker share, with frozen envs,
    envs being reset and observation noise (n = 300: lane groups of 8 or 4, a remainder,
    two workers)."""
    n = 300
    sim = EnvBatch(n, task=task, threads=threads, max_steps=4, obs_noise=0.01,
                   init_noise=0.2, init_rate_noise=0.5)
    sim.seed([np.random.default_rng(i) for i in range(n)], np.random.default_rng(5))
    sim.reset_all()
    rng = np.random.default_rng(3)
    sim.batch.status[::17] = 4  # frozen: stepped by nobody, still observed and rewarded
    sim.prepare_autoreset(np.arange(n) % 13 == 0)
    for k in range(5):
        a = (rng.uniform(-1, 1, (n, sim.nu)) * sim.torque_limit).astype(np.float32)
        mask = (np.arange(n) % 13 == 0) if k == 1 else None
        noise = sim.noise_rng.bit_generator.state
        obs, reward, term, trunc = sim.step(a, mask)
        sim.noise_rng.bit_generator.state = noise  # the same noise again for observe()
        assert np.array_equal(obs, sim.observe())
        stepped = np.ones(n, bool) if mask is None else ~mask
        assert np.array_equal(reward[stepped], sim.reward(sim.task_kernel.torques)[stepped])
        assert not reward[~stepped].any() and not (term | trunc)[~stepped].any()
        assert np.array_equal(term[stepped], sim.fallen()[stepped])
        assert np.array_equal(trunc, sim.steps >= 4)
        if k == 1:
            assert not sim.steps[mask].any()


def test_a_nan_env_leaves_every_other_env_bit_identical():
    """A NaN state in one env of the vector env (its lane group, its worker) terminates that
    env alone: every other env's observation, reward, flags and state are the bits of a clean
    run, step after step, NEXT_STEP autoreset included."""
    from unicycle.envs import UnicycleVectorEnv

    n, bad = 70, 9
    envs = [UnicycleVectorEnv(num_envs=n, threads=2) for _ in range(2)]
    for e in envs:
        e.reset(seed=4)
    envs[1].sim.batch.state[bad, unicycle.IDX["beta"]] = np.nan  # stepped in a lane group
    rng = np.random.default_rng(0)
    ok = np.arange(n) != bad
    for k in range(4):
        a = (0.2 * rng.uniform(-1, 1, (n, envs[0].sim.nu)) * envs[0].sim.torque_limit)
        clean, dirty = (e.step(a.astype(np.float32)) for e in envs)
        for c, d in zip(clean[:4], dirty[:4]):
            assert np.array_equal(c[ok], d[ok])
        assert np.array_equal(envs[0].sim.batch.state[ok], envs[1].sim.batch.state[ok])
        if k == 0:
            assert dirty[2][bad] and envs[1].sim.batch.status[bad] != 0
