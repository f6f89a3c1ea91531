"""The single env: gymnasium's checker, registration, seeding, actions, falls, pickling, render."""

import os
import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import unicycle
from unicycle.envs import TORQUE_LIMITS, UnicycleEnv

IDS = ("unicycle/Balance-v0", "unicycle/Ride-v0")
PATTERNS = ("pattern1", "pattern2", "all")


def rollout(env, seed, steps, actions=None):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rng = np.random.default_rng(123)
    for _ in range(steps):
        a = env.action_space.sample() if actions is None else actions
        a = rng.uniform(env.action_space.low, env.action_space.high) if actions is None else a
        obs, r, te, tr, info = env.step(a)
        out.append(np.concatenate([obs, [r, te, tr, info["status"]]]))
        if te or tr:
            break
    return out


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("pattern", PATTERNS)
def test_gymnasium_check_env(env_id, pattern):
    env = gym.make(env_id, actuation=pattern, obs_noise=0.01, randomize=0.1)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.spec.max_episode_steps == 1000
    assert env.action_space.shape == (len(unicycle.ACTUATORS[pattern]),)
    assert env.action_space.dtype == np.float32 and env.observation_space.dtype == np.float32


def test_render_check_and_frames():
    env = gym.make("unicycle/Ride-v0", render_mode="rgb_array")
    check_env(env.unwrapped)
    env.reset(seed=1)
    f0 = env.render()
    assert f0.shape == (400, 400, 3) and f0.dtype == np.uint8
    assert (f0 < 128).any() and (f0 > 200).any()  # something dark drawn on a light ground
    for _ in range(30):
        env.step(np.zeros(4))
    assert np.abs(env.render().astype(int) - f0).sum() > 0  # the unicycle moved


def test_registration_in_fresh_interpreter():
    tests = os.path.dirname(__file__)
    code = """
import sys, gymnasium
assert "unicycle/Balance-v0" not in gymnasium.registry
env = gymnasium.make("unicycle:unicycle/Balance-v0")
env.reset(seed=0); env.step(env.action_space.sample())
print(type(env.unwrapped).__name__, env.spec.max_episode_steps,
      gymnasium.spec("unicycle/Ride-v0").id)
"""
    root = os.path.dirname(tests)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root,
                         env={**os.environ, "PYTHONPATH": root}, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["UnicycleEnv", "1000", "unicycle/Ride-v0"]


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_trajectory_bit_for_bit(env_id):
    kw = {"obs_noise": 0.02, "randomize": 0.2, "init_noise": 0.1}
    a = rollout(gym.make(env_id, **kw), 7, 60)
    b = rollout(gym.make(env_id, **kw), 7, 60)
    c = rollout(gym.make(env_id, **kw), 8, 60)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])


def test_reset_without_seed_continues_the_stream():
    env = gym.make("unicycle/Balance-v0")
    o1, _ = env.reset(seed=3)
    o2, _ = env.reset()
    assert not np.array_equal(o1, o2)
    env2 = gym.make("unicycle/Balance-v0")
    env2.reset(seed=3)
    assert np.array_equal(env2.reset()[0], o2)


def test_bad_actions():
    env = gym.make("unicycle/Balance-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, 0.0, np.inf, 0.0]))
    with pytest.raises(ValueError, match="real"):
        env.step(np.array(["a", "b", "c", "d"]))


def test_out_of_bounds_actions_are_clipped_to_the_box():
    big = np.array([1e6, -1e6, 1e6, -1e6])
    lim = np.array([TORQUE_LIMITS[a] for a in unicycle.ACTUATORS["pattern2"]])
    a = rollout(gym.make("unicycle/Balance-v0"), 0, 20, actions=big)
    b = rollout(gym.make("unicycle/Balance-v0"), 0, 20, actions=np.sign(big) * lim)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    n = rollout(gym.make("unicycle/Balance-v0", normalized_actions=True), 0, 20, actions=big)
    assert all(np.array_equal(x, y) for x, y in zip(a, n))


def test_fall_terminates_with_status_and_reward():
    env = gym.make("unicycle/Balance-v0", init_noise=0.0, init_rate_noise=0.0)
    obs, info = env.reset(seed=0)
    assert info == {"status": 0, "time": 0.0} and obs[0] == 0 and obs[1] == 0
    push = np.array([0.0, 0.0, 0.0, 0.0])
    # a forward pitch rate: the uncontrolled body falls over
    env.unwrapped.sim.batch.state[0, 11 + unicycle.IDX["beta"]] = 0.5
    env.unwrapped.sim.batch.reset_state[:] = env.unwrapped.sim.batch.state
    for k in range(200):  # noqa: B007 -- k is read after the loop
        obs, r, te, tr, info = env.step(push)
        if te:
            break
        assert abs(obs[1]) <= 0.5 and 0 < r <= 1
    # the batch flags the fall (status 4, tilt limit = fall limits) and freezes the env at or
    # just before the crossing, within one control step of it
    assert te and not tr and abs(obs[1]) > 0.4 and info["status"] == 4
    assert k * 0.01 - 1e-9 <= info["time"] <= (k + 1) * 0.01 + 1e-9


def test_frame_skip_dt_and_episode_length():
    env = gym.make("unicycle/Balance-v0", dt=2e-3, frame_skip=5, max_episode_steps=3)
    assert env.unwrapped.metadata["render_fps"] == 100
    env.reset(seed=0)
    a = np.zeros(4)
    assert [env.step(a)[3] for _ in range(3)] == [False, False, True]
    assert env.unwrapped.sim.batch.time[0] == pytest.approx(0.03)


def test_domain_randomization_within_spread():
    env = UnicycleEnv(randomize={"m_b": 0.2, "I_t": 0.1})
    seen = []
    for s in range(5):
        env.reset(seed=s)
        p = env.sim.model(0).params
        assert 0.8 * 3.5 <= p.m_b <= 1.2 * 3.5 and p.m_w == 1.0
        ratio = np.array(p.I_t) / np.array(unicycle.Params().I_t)
        assert np.allclose(ratio, ratio[0]) and 0.9 <= ratio[0] <= 1.1
        seen.append(p.m_b)
    assert len(set(seen)) == 5


def test_ride_observation_matches_state():
    env = UnicycleEnv(task="ride")
    obs, _ = env.reset(seed=4)
    for _ in range(5):
        obs, *_ = env.step(np.array([5.0, 0, 0, 0]))
    x = env.sim.batch.state[0]
    v_cmd, alpha_cmd = env.sim.command[0]
    psid, alpha = x[11 + unicycle.IDX["psi"]], x[unicycle.IDX["alpha"]]
    assert 0.2 <= v_cmd <= 1.0 and -0.5 <= alpha_cmd <= 0.5
    assert obs[10] == np.float32(v_cmd)
    assert obs[11] == pytest.approx(v_cmd - 0.2 * psid, rel=1e-6)
    assert obs[12] == pytest.approx(alpha_cmd - alpha, rel=1e-5)
    assert obs[5] == pytest.approx(psid, rel=1e-6)


def test_pickle_midepisode_and_recreate_from_spec():
    env = gym.make("unicycle/Ride-v0", actuation="all", obs_noise=0.01, randomize=0.1)
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-5, 5, size=(20, 6))
    for a in acts[:10]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in acts[10:]:
        x, y = env.step(a), clone.step(a)
        assert np.array_equal(x[0], y[0]) and x[1:4] == y[1:4]
    again = gym.make(env.spec)  # the id and kwargs rebuild it
    assert again.unwrapped._kwargs == env.unwrapped._kwargs
    assert again.spec.kwargs["actuation"] == "all"


def test_human_render_mode_draws_without_returning_frames():
    import matplotlib

    matplotlib.use("Agg", force=True)  # no display here: the window path still runs
    env = gym.make("unicycle/Balance-v0", render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    renderer = env.unwrapped._render._renderer
    assert renderer is not None and renderer.human
    env.step(np.zeros(4))
    env.close()
    assert env.unwrapped._render._renderer is None


def test_import_unicycle_without_gymnasium():
    code = ("import sys; sys.modules['gymnasium'] = None\n"
            "import unicycle\n"
            "assert 'unicycle.envs' not in sys.modules and 'stable_baselines3' not in sys.modules\n"
            "print(unicycle.Model().assemble()[0])")
    root = os.path.dirname(os.path.dirname(__file__))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root,
                         env={**os.environ, "PYTHONPATH": root}, timeout=60, check=False)
    assert res.returncode == 0, res.stderr
    assert float(res.stdout) == 0.0


def test_rewards_at_known_states():
    env = UnicycleEnv(init_noise=0.0, init_rate_noise=0.0, random_crank=False)
    env.reset(seed=0)
    sim = env.sim
    sim.batch.state[0, unicycle.IDX["gamma"]] = 0.25  # half the roll limit
    sim.batch.state[0, unicycle.IDX["beta"]] = -0.5   # at the pitch limit
    u = np.array([[20.0, 0.0, 0.0, 10.0]])  # wheel at its limit, turntable at half
    effort = (1.0 + 0.25) / 4
    assert sim.reward(u)[0] == pytest.approx(1 - 0.5 * (0.25 + 1.0) - 0.05 * effort, rel=1e-12)


def test_ride_reward_at_a_known_state():
    env = UnicycleEnv(task="ride", init_noise=0.0, init_rate_noise=0.0, random_crank=False)
    env.reset(seed=0)
    sim = env.sim
    sim.command[0] = (0.6, 0.3)  # 0.6 m/s, heading 0.3 rad
    x = sim.batch.state[0]
    x[unicycle.IDX["alpha"]] = -0.2                   # heading error 0.5 rad
    x[11 + unicycle.IDX["psi"]] = 1.0                 # v = r_w psi' = 0.2 m/s: error 0.4
    x[unicycle.IDX["beta"]] = 0.25                    # tilt cost 0.5 * 0.25
    expected = 1 - 0.5 * 0.125 - 0.25 * 0.4 / 2.0 - 0.25 * 0.5 / 1.0
    assert sim.reward(np.zeros((1, 4)))[0] == pytest.approx(expected, rel=1e-12)


def test_unknown_option_names_the_env_and_lists_the_options():
    # Python's own wording (libraries such as torchrl match it), then the options
    with pytest.raises(TypeError, match=r"UnicycleEnv.__init__\(\) got an unexpected keyword "
                                        r"argument 'foo'; the options are "
                                        r"task, .*actuation, dt, frame_skip"):
        gym.make("unicycle/Balance-v0", foo=1)
    with pytest.raises(TypeError, match=r"UnicycleVectorEnv.__init__\(\) got an unexpected "
                                        r"keyword argument 'foo'.*render_envs"):
        gym.make_vec("unicycle/Balance-v0", num_envs=2, foo=1)
    with pytest.raises(TypeError, match=r"argument 'zz' \(and 'aa'\); the options"):
        UnicycleEnv(zz=1, aa=2)


def test_rendering_without_matplotlib_raises_dependency_not_installed(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    env = gym.make("unicycle/Balance-v0", render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(gym.error.DependencyNotInstalled, match=r'pip install "unicycle\[plot\]"'):
        env.render()


def test_reset_from_a_given_state():
    from unicycle.simulation import paper_initial_state

    m = unicycle.Model()
    q, qd = paper_initial_state(m)
    env = gym.make("unicycle/Balance-v0")
    obs, _ = env.reset(seed=0, options={"state": np.concatenate([q, qd])})
    assert obs[0] == np.float32(0.01) and obs[1] == np.float32(0.01)  # gamma, beta
    np.testing.assert_allclose(env.unwrapped.sim.batch.state[0, :11], q, atol=1e-12)
    with pytest.raises(ValueError, match=r"open by 0\.55 m"):
        env.reset(options={"state": np.zeros(22)})
    with pytest.raises(ValueError, match="22 finite values"):
        env.reset(options={"state": np.zeros(5)})


def test_step_is_the_kernels_after_every_rebuild_and_a_subclass_keeps_its_own():
    """`step` is bound straight to the C kernel's `step_single_env`; a reset that draws new
    parameters (`randomize`) builds a new kernel, and `step` follows it; unpickling too. A
    subclass's own `step` is never shadowed, and observation noise keeps the Python step."""
    import pickle

    from unicycle.envs import UnicycleEnv

    env = UnicycleEnv(randomize=0.1)
    for seed in (1, 2):
        env.reset(seed=seed)
        x0 = env.sim.batch.state.copy()
        obs = env.step(np.zeros(env.sim.nu, dtype=np.float32))[0]
        assert not np.array_equal(env.sim.batch.state, x0)
        assert np.array_equal(obs, env.sim.observe()[0])
    clone = pickle.loads(pickle.dumps(env))
    a = np.full(env.sim.nu, 0.5, dtype=np.float32)
    assert np.array_equal(clone.step(a)[0], env.step(a)[0])
    assert np.array_equal(clone.sim.batch.state, env.sim.batch.state)

    class Mine(UnicycleEnv):
        def step(self, action):
            return "mine"

    mine = Mine()
    mine.reset(seed=0)
    assert mine.step(a) == "mine"
    noisy = UnicycleEnv(obs_noise=0.1)
    noisy.reset(seed=0)
    assert "step" not in vars(noisy) and noisy.step(a)[0].shape == (10,)
