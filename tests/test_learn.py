"""unicycle.learn: the task formulas in torch held to the C kernel, the differentiable step's
backward held to differences, the SHAC learner's determinism, and the committed SHAC policies
scored."""

import importlib.util
import os

import numpy as np
import pytest
from conftest import ROOT

torch = pytest.importorskip("torch")

import unicycle  # noqa: E402
from unicycle.envs import EnvBatch  # noqa: E402
from unicycle.learn import evaluate as ev  # noqa: E402
from unicycle.learn import task as T  # noqa: E402
from unicycle.learn.sim import Z_COLS, DiffEnv  # noqa: E402
from unicycle.params import FIELDS  # noqa: E402

R_W = FIELDS.index("r_w")


def _random_states(n, rng):
    """Wide angles (the wraps), rates past the Box (the clips), tilts past the fall limits."""
    x = rng.normal(size=(n, 22)) * rng.choice([0.1, 1.0, 10.0, 100.0], size=(n, 22))
    eta, alpha = unicycle.IDX["eta"], unicycle.IDX["alpha"]
    x[:6, eta] = [np.pi, -np.pi, 3 * np.pi, 0.0, 2 * np.pi, -7 * np.pi]
    x[6:10, alpha] = [np.pi, -np.pi, 0.0, 1e3]
    return x


@pytest.mark.parametrize("task", ["balance", "ride"])
def test_torch_task_matches_the_c_kernel(task):
    rng = np.random.default_rng(3)
    n = 256
    sim = EnvBatch(n, task=task, randomize=0.2, normalized_actions=True, threads=1)
    sim.seed([np.random.default_rng(i) for i in range(n)], np.random.default_rng(9))
    sim.reset_all()  # per-env r_w
    x = _random_states(n, rng)
    sim.batch.state[:] = x
    if task == "ride":
        sim.command[:] = rng.uniform(-3, 3, size=(n, 2))
    k = sim.task_kernel
    z = torch.from_numpy(x[:, Z_COLS])
    cmd = torch.from_numpy(sim.command.copy()) if task == "ride" else None
    r_w = torch.from_numpy(sim.params_rows[:, R_W].copy())
    high = torch.from_numpy(sim.obs_high.astype(np.float64))
    limit = torch.from_numpy(sim.torque_limit.copy())

    obs = T.observe(z, cmd, r_w, high).numpy()
    c_obs = k.observe()  # float32
    # the float64 values round to the C kernel's float32 observation (within one float32 ulp:
    # the lanes' sin/cos may differ from libm's in the last float64 bit)
    np.testing.assert_allclose(obs, c_obs, rtol=2 ** -23, atol=1e-30)
    assert np.mean(obs.astype(np.float32) == c_obs) > 0.999

    a = rng.normal(size=(n, sim.nu)) * 2  # many past the +-1 Box
    a32 = a.astype(np.float32)  # what the env reads
    u = T.torques(torch.from_numpy(a32.astype(np.float64)), limit)
    k.load(a32)
    np.testing.assert_array_equal(k.torques, u.numpy())

    kw = dict(fall_roll=sim.fall_roll, fall_pitch=sim.fall_pitch,
              effort_weight=sim.task_config.effort_weight)
    if task == "ride":
        kw.update(command=cmd, r_w=r_w, speed_scale=2.0, heading_scale=1.0)
    r = T.reward(z, u, limit, **kw).numpy()
    np.testing.assert_allclose(r, k.reward(u.numpy()), rtol=0, atol=4e-16 * np.abs(r).max())
    np.testing.assert_array_equal(T.fallen(z, sim.fall_roll, sim.fall_pitch).numpy(),
                                  k.fallen())


def test_task_gradients_are_the_formula_slopes():
    z = torch.zeros(1, 10, dtype=torch.float64)
    z[0, T.GAMMA], z[0, T.ALPHA], z[0, T.DPSI] = 0.1, 0.2, 1.0
    z.requires_grad_(True)
    cmd = torch.tensor([[0.5, 0.0]], dtype=torch.float64)
    u = torch.zeros(1, 4, dtype=torch.float64)
    r = T.reward(z, u, torch.ones(4, dtype=torch.float64), command=cmd,
                 r_w=torch.tensor([0.2], dtype=torch.float64))
    r.backward()
    g = z.grad[0]
    assert g[T.GAMMA].item() == pytest.approx(-0.5 * 0.1 / 0.25)  # -tilt/2: -gamma/fall^2/2*2
    assert g[T.ALPHA].item() == pytest.approx(-0.25)  # |h_err| = 0.2 grows with alpha
    assert g[T.DPSI].item() == pytest.approx(0.25 * 0.2 / 2.0)  # v_err = 0.5 - 0.2 psi' > 0


@pytest.mark.parametrize("backend", ["torch", "jacobians"])
def test_step_backward_matches_central_differences(backend):
    env = DiffEnv(2, task="ride", seed=5, backend=backend)
    x0 = env.batch.state.copy()
    rng = np.random.default_rng(0)
    a = torch.tensor(rng.uniform(-0.5, 0.5, size=(2, 4)), requires_grad=True)
    z = env.z.clone().requires_grad_(True)
    w = torch.from_numpy(rng.normal(size=(2, 10)))
    z1, *_ = env.step(z, a)
    (w * z1).sum().backward()

    def f(x, aa):
        zz, *_ = env.step(env.set_state(x), torch.from_numpy(aa))
        return float((w * zz).sum())

    h = 1e-6
    for j in range(4):  # actions
        da = np.zeros((2, 4))
        da[:, j] = h
        fd = (f(x0, a.detach().numpy() + da) - f(x0, a.detach().numpy() - da)) / (2 * h)
        assert a.grad[:, j].sum().item() == pytest.approx(fd, rel=1e-6, abs=1e-9)
    free = x0[:, Z_COLS]
    for j in (2, 3, 6, 8):  # gamma, beta, alpha', beta': states, moved along the constraints
        dz = np.zeros((2, 10))
        dz[:, j] = h
        xp = env.batch.assemble(None, free + dz)
        xm = env.batch.assemble(None, free - dz)
        xp[:, :2] = xm[:, :2] = x0[:, :2]
        fd = (f(xp, a.detach().numpy()) - f(xm, a.detach().numpy())) / (2 * h)
        assert z.grad[:, j].sum().item() == pytest.approx(fd, rel=1e-5, abs=1e-8)


def _learn(iters=3):
    from unicycle.learn.shac import SHAC, SHACConfig

    torch.manual_seed(123)  # the learner seeds itself: this must not matter
    env = DiffEnv(8, task="ride", seed=1)
    learner = SHAC(env, SHACConfig(horizon=8, seed=2), total_iters=10)
    stats = [learner.iteration() for _ in range(iters)]
    return learner, stats


def test_shac_smoke_deterministic_finite_and_learning_signal():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        l1, s1 = _learn()
        l2, s2 = _learn()
    finally:
        torch.set_num_threads(threads)
    assert s1 == s2  # losses, gradient norms, falls: the same run
    for p, q in zip(l1.actor.parameters(), l2.actor.parameters()):
        assert torch.equal(p, q)
    for s in s1:
        assert np.isfinite(s["actor_loss"]) and np.isfinite(s["critic_loss"])
        assert s["grad_norm"] > 1e-6
    assert l1.env_steps == 3 * 8 * 8


def test_shac_window_lengthens_at_late_from():
    from unicycle.learn.shac import SHAC, SHACConfig

    env = DiffEnv(4, task="ride", seed=1)
    learner = SHAC(env, SHACConfig(horizon=3, late_horizon=5, late_from=2), total_iters=10)
    steps = []
    for _ in range(3):
        learner.iteration()
        steps.append(learner.env_steps)
    assert steps == [4 * 3, 4 * 6, 4 * 11]  # windows of 3, 3, then 5 control steps


POLICIES = os.path.join(ROOT, "examples", "policies")


@pytest.mark.parametrize("name, env_id", [("balance_v1_shac.zip", "unicycle/Balance-v1"),
                                          ("ride_v1_shac.zip", "unicycle/Ride-v1"),
                                          ("path_v1_shac.zip", "unicycle/Path-v1")])
def test_committed_shac_policies_score(name, env_id):
    pytest.importorskip("stable_baselines3")
    path = os.path.join(POLICIES, name)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a 64-wide MLP: two threads only contend (10x slower when loaded)
    try:
        r = ev.evaluate(env_id, ev.SB3Policy.load(path), list(range(8)))
    finally:
        torch.set_num_threads(threads)
    assert r["falls"] == 0
    if "Ride" in env_id:  # the JAX SHAC's trained under delay, noise and parameter errors:
        # measured on these seeds 0.0338 m/s, 0.0173 rad; PPO leaves 0.22 m/s, 0.41 rad, never
        # turning 0.25 rad, the policy before long windows 0.096 m/s, 0.070 rad; the targets
        # are 0.05 / 0.05 (on seeds 0..99: docs/rl.md)
        assert r["v_err"] <= 0.045 and r["heading_err"] <= 0.025
    elif "Path" in env_id:  # the JAX SHAC's, from scratch: on these seeds 0.0279 m of
        # cross-track over the last 5 s, 0.0388 m over the episodes (the previous file, trained
        # before the Path reset's draws changed: 0.0229, 0.0311); the target is 0.04 over the
        # last 5 s on seeds 0..99 (docs/rl.md: 0.0227 there); the path MPC's DAgger policy
        # ends 2 of those 100
        assert r["cross_track_last5"] <= 0.03 and r["cross_track_mean"] <= 0.04
    else:
        assert r["mean_return"] > 950


def test_the_robust_shac_policy_rides_a_one_step_delay_as_without_it():
    """examples/policies/ride_v1_shac.zip, trained under a 0..1-step delay: on seeds 0..7
    with examples/robustness.py's delay it rides as it does without (measured: 0 falls,
    0.0338 m/s, 0.0173 rad nominal, 0.0331, 0.0165 delayed; ride_v1_shac_torch.zip, trained
    without, falls in 18 of 100 with the delay)"""
    pytest.importorskip("stable_baselines3")
    spec = importlib.util.spec_from_file_location(
        "robustness", os.path.join(ROOT, "examples", "robustness.py"))
    rob = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rob)
    path = os.path.join(POLICIES, "ride_v1_shac.zip")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        seeds = list(range(8))
        nominal = ev.evaluate("unicycle/Ride-v1", ev.SB3Policy.load(path), seeds)
        delayed = ev.evaluate("unicycle/Ride-v1", rob.Delayed(ev.SB3Policy.load(path)), seeds)
    finally:
        torch.set_num_threads(threads)
    assert nominal["falls"] == delayed["falls"] == 0
    assert delayed["v_err"] <= 0.045 and delayed["heading_err"] <= 0.025
    assert abs(delayed["v_err"] - nominal["v_err"]) <= 0.005
    assert abs(delayed["heading_err"] - nominal["heading_err"]) <= 0.002


def test_through_caps_keeps_the_value_and_the_slope_past_the_cap():
    z = torch.zeros(2, 10, dtype=torch.float64)
    z[:, T.ALPHA] = torch.tensor([1.5, -0.3])  # a heading error past the 1-rad cap, one inside
    z.requires_grad_(True)
    kw = dict(command=torch.zeros(2, 2, dtype=torch.float64),
              r_w=torch.tensor([0.2, 0.2], dtype=torch.float64))
    limit, u = torch.ones(4, dtype=torch.float64), torch.zeros(2, 4, dtype=torch.float64)
    plain = T.reward(z, u, limit, **kw)
    through = T.reward(z, u, limit, through_caps=True, **kw)
    assert torch.equal(plain, through)
    (g_plain,) = torch.autograd.grad(plain.sum(), z)
    (g_through,) = torch.autograd.grad(through.sum(), z)
    assert g_plain[0, T.ALPHA] == 0 and g_through[0, T.ALPHA] == pytest.approx(-0.25)
    assert g_plain[1, T.ALPHA] == g_through[1, T.ALPHA] == pytest.approx(0.25)
