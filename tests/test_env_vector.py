"""The native vector env: spaces, NEXT_STEP / SAME_STEP autoreset, infos, seeding, equality
with N single envs, pickling. Gymnasium has no vector checker, so these are its checks."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import unicycle
from unicycle.envs import UnicycleEnv, UnicycleVectorEnv

N = 6
BETA_DOT = 11 + unicycle.IDX["beta"]


def falling(venv, envs):
    """Give `envs` a forward pitch rate so they fall within ~40 steps without torque."""
    venv.sim.batch.state[envs, BETA_DOT] += 0.8


def test_make_vec_gives_the_native_env_with_spaces_and_dtypes():
    venv = gym.make_vec("unicycle/Ride-v0", num_envs=N, actuation="pattern1")
    assert isinstance(venv, UnicycleVectorEnv)
    assert venv.max_episode_steps == 1000 and venv.metadata["autoreset_mode"] == \
        AutoresetMode.NEXT_STEP
    assert venv.observation_space == batch_space(venv.single_observation_space, N)
    assert venv.action_space == batch_space(venv.single_action_space, N)
    assert venv.single_action_space.shape == (3,)
    obs, info = venv.reset(seed=0)
    assert obs.dtype == np.float32 and venv.observation_space.contains(obs)
    falling(venv, [0, 2])
    venv.action_space.seed(0)
    for _ in range(80):
        obs, r, te, tr, info = venv.step(venv.action_space.sample())
        assert obs.dtype == np.float32 and venv.observation_space.contains(obs)
        assert r.shape == (N,) and te.dtype == np.bool_ and tr.dtype == np.bool_
        assert set(info) == {"status", "_status", "time", "_time"}
        assert info["status"].dtype == np.int32 and info["_status"].all()
        assert info["time"].shape == (N,) and info["_time"].all()


def test_vector_equals_n_single_envs_step_for_step():
    """Per-env seeds make env i exactly `UnicycleEnv.reset(seed=seeds[i])`, and NEXT_STEP
    autoreset is the single env's `reset()` in the step after an episode ends."""
    kw = {"task": "balance", "actuation": "all", "init_noise": 0.1, "randomize": None}
    seeds = [11, 12, 13, 14]
    venv = UnicycleVectorEnv(num_envs=4, max_episode_steps=25, **kw)
    singles = [UnicycleEnv(max_episode_steps=25, **kw) for _ in seeds]
    vobs, _ = venv.reset(seed=seeds)
    sobs = [e.reset(seed=s)[0] for e, s in zip(singles, seeds)]
    assert np.array_equal(vobs, np.stack(sobs))
    rng = np.random.default_rng(0)
    done = np.zeros(4, bool)
    ends = 0
    for _ in range(70):
        a = rng.uniform(-40, 40, size=(4, 6)).astype(np.float32)
        vobs, vr, vte, vtr, _ = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:
                o, r, te, tr = e.reset()[0], 0.0, False, False
            else:
                o, r, te, tr, _ = e.step(a[i])
            assert np.array_equal(vobs[i], o) and vr[i] == r and (vte[i], vtr[i]) == (te, tr)
            done[i] = te or tr
            ends += done[i]
    assert ends >= 8  # several episodes ended (falls under random torques and time-outs)


def test_int_seed_spawns_independent_streams():
    venv = UnicycleVectorEnv(num_envs=3)
    obs, _ = venv.reset(seed=42)
    children = np.random.SeedSequence(42).spawn(4)
    for i in range(3):
        e = UnicycleEnv()
        e.reset(seed=0)
        e.sim.seed([np.random.Generator(np.random.PCG64(children[i]))], e.np_random)
        e.sim.reset_all()
        assert np.array_equal(e.sim.observe()[0], obs[i])
    assert not np.array_equal(obs[0], obs[1])
    again, _ = UnicycleVectorEnv(num_envs=3).reset(seed=42)
    assert np.array_equal(again, obs)
    other, _ = UnicycleVectorEnv(num_envs=3).reset(seed=43)
    assert not np.array_equal(other, obs)


def test_next_step_autoreset_returns_final_observation_then_reset():
    venv = UnicycleVectorEnv(num_envs=N)
    venv.reset(seed=1)
    falling(venv, [1])
    zero = np.zeros((N, 4))
    for _ in range(200):
        obs, _r, te, _tr, info = venv.step(zero)
        if te[1]:
            break
    assert te[1] and abs(obs[1, 1]) > 0.4 and info["status"][1] == 4  # the final observation
    final_time = info["time"][1]
    reset_row = venv.sim.batch.state[1].copy()
    obs2, r2, te2, tr2, info2 = venv.step(zero)
    assert r2[1] == 0 and not te2[1] and not tr2[1]
    assert info2["status"][1] == 0 and info2["time"][1] == 0 and final_time > 0
    assert abs(obs2[1, 1]) <= 0.1  # back to a fresh upright state drawn by reset
    assert not np.array_equal(venv.sim.batch.state[1], reset_row)
    assert np.array_equal(venv.sim.batch.state[1], venv.sim.batch.reset_state[1])
    others = [i for i in range(N) if i != 1]
    assert (info2["time"][others] > final_time).all()  # the others kept going
    _obs3, r3, *_ = venv.step(zero)
    assert r3[1] > 0 and info2["time"][1] == 0


def test_same_step_autoreset_puts_the_final_observation_in_info():
    kw = {"num_envs": N, "max_episode_steps": 30}
    nxt = UnicycleVectorEnv(**kw)
    same = UnicycleVectorEnv(autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    assert same.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    for v in (nxt, same):
        v.reset(seed=2)
        falling(v, [0, 3])
    zero = np.zeros((N, 4))
    seen_fall = False
    for _ in range(30):
        o1, r1, te1, tr1, _ = nxt.step(zero)
        o2, r2, te2, tr2, info = same.step(zero)
        done = te1 | tr1
        assert np.array_equal(te1, te2) and np.array_equal(tr1, tr2) and np.array_equal(r1, r2)
        if done.any():
            assert np.array_equal(info["_final_obs"], done)
            assert np.array_equal(info["_final_info"], done)
            for i in np.flatnonzero(done):
                assert np.array_equal(info["final_obs"][i], o1[i])
                assert info["final_info"]["status"][i] == (4 if te1[i] else 0)
                assert info["time"][i] == 0.0
            assert np.array_equal(o2[~done], o1[~done]) and not np.array_equal(o2[done], o1[done])
            seen_fall |= bool(te1.any())
            break
    assert seen_fall


def test_disabled_autoreset_and_reset_mask():
    venv = UnicycleVectorEnv(num_envs=N, autoreset_mode=AutoresetMode.DISABLED)
    venv.reset(seed=0)
    falling(venv, [2])
    zero = np.zeros((N, 4))
    for _ in range(100):
        _, _, te, *_ = venv.step(zero)
    frozen = venv.sim.batch.state[2].copy()
    _, _, te, *_ = venv.step(zero)
    assert te[2] and np.array_equal(venv.sim.batch.state[2], frozen)  # a fallen env stays put
    mask = np.zeros(N, bool)
    mask[2] = True
    _obs, info = venv.reset(options={"reset_mask": mask})
    assert info["status"][2] == 0 and info["time"][2] == 0 and info["time"][0] > 0
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.ones(N)})


def test_bad_actions_vector():
    venv = UnicycleVectorEnv(num_envs=N)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros(4))
    a = np.zeros((N, 4))
    a[3, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        venv.step(a)
    a[3, 1] = 1e9
    obs, *_ = venv.step(a)  # clipped to the Box, not an error
    assert venv.observation_space.contains(obs)


def test_pickle_vector_env_midepisode():
    venv = gym.make_vec("unicycle/Balance-v0", num_envs=N, obs_noise=0.01, randomize=0.1,
                        max_episode_steps=15)
    venv.reset(seed=9)
    rng = np.random.default_rng(1)
    acts = rng.uniform(-20, 20, size=(40, N, 4))
    for a in acts[:13]:
        venv.step(a)
    clone = pickle.loads(pickle.dumps(venv))
    assert clone.sim.batch is not venv.sim.batch
    for a in acts[13:]:  # crosses time-outs and NEXT_STEP resets
        x, y = venv.step(a), clone.step(a)
        for u, v in zip(x[:4], y[:4]):
            assert np.array_equal(u, v)
    assert np.array_equal(venv.sim.params_rows, clone.sim.params_rows)


def test_native_vector_env_matches_gymnasiums_sync_vector_env():
    """gymnasium's own SyncVectorEnv over single envs (NEXT_STEP autoreset, TimeLimit) is the
    reference for the native env's semantics, step for step."""
    kw = {"actuation": "pattern1", "max_episode_steps": 20}
    sync = gym.make_vec("unicycle/Balance-v0", num_envs=3, vectorization_mode="sync", **kw)
    native = gym.make_vec("unicycle/Balance-v0", num_envs=3, **kw)
    assert isinstance(native, UnicycleVectorEnv) and not isinstance(sync, UnicycleVectorEnv)
    seeds = [5, 6, 7]
    o1, _ = sync.reset(seed=seeds)
    o2, _ = native.reset(seed=seeds)
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(2)
    resets = 0
    for _ in range(50):
        a = rng.uniform(-100, 100, size=(3, 3)).astype(np.float32)
        s, n = sync.step(a), native.step(a)
        for x, y in zip(s[:4], n[:4]):
            assert np.array_equal(x, y)
        assert np.array_equal(s[4]["status"], n[4]["status"])
        resets += int((s[2] | s[3]).sum())
    assert resets >= 3


# ---- gymnasium's VectorEnv API: render, call, get_attr, set_attr, the vector wrappers ----

def test_render_returns_a_tuple_of_frames_one_per_rendered_env():
    pytest.importorskip("matplotlib")
    envs = gym.make_vec("unicycle/Balance-v0", num_envs=3, render_mode="rgb_array")
    envs.reset(seed=0)
    frames = envs.render()
    assert isinstance(frames, tuple) and len(frames) == 3
    assert all(f.shape == (400, 400, 3) and f.dtype == np.uint8 for f in frames)
    # each frame is its own env: different initial states draw differently
    assert np.abs(frames[0].astype(int) - frames[1]).sum() > 0
    single = UnicycleVectorEnv(num_envs=3, render_mode="rgb_array", render_envs=[2])
    single.reset(seed=0)
    (only,) = single.render()
    assert np.array_equal(only, frames[2])  # same seed, same env 2, same picture
    with pytest.raises(ValueError, match="render_envs"):
        UnicycleVectorEnv(num_envs=3, render_envs=[3])
    envs.close()


def test_call_get_attr_set_attr():
    envs = UnicycleVectorEnv(num_envs=4)
    envs.reset(seed=0)
    assert envs.get_attr("render_mode") == (None,) * 4
    assert envs.get_attr("max_episode_steps") == (1000,) * 4
    assert envs.call("max_episode_steps") == (1000,) * 4  # not callable: the value
    spaces = envs.call("__getattribute__", "single_action_space")
    assert len(spaces) == 4 and spaces[0] == envs.single_action_space
    envs.set_attr("max_episode_steps", 500)
    assert envs.max_episode_steps == 500
    envs.set_attr("max_episode_steps", [7] * 4)
    assert envs.max_episode_steps == 7
    with pytest.raises(ValueError, match="different values"):
        envs.set_attr("max_episode_steps", [1, 2, 3, 4])
    with pytest.raises(ValueError, match="4 values"):
        envs.set_attr("max_episode_steps", [1, 1])
    with pytest.raises(AttributeError):
        envs.get_attr("no_such_attribute")


def test_vector_wrappers_that_fit_a_next_step_env():
    from gymnasium.wrappers import vector as vw

    n = 4
    envs = gym.make_vec("unicycle/Balance-v0", num_envs=n, init_noise=0.3,
                        normalized_actions=True)
    envs = vw.RecordEpisodeStatistics(envs)
    envs = vw.RescaleAction(envs, min_action=np.float32(-2), max_action=np.float32(2))
    envs = vw.ClipAction(envs)  # clips to [-2, 2], RescaleAction maps that to [-1, 1]
    envs = norm = vw.NormalizeObservation(envs)
    envs = vw.NormalizeReward(envs)
    envs = vw.DictInfoToList(envs)
    obs, infos = envs.reset(seed=0)
    assert obs.shape == (n, envs.single_observation_space.shape[0]) and len(infos) == n
    rng = np.random.default_rng(0)
    episodes, lengths = 0, np.zeros(n, dtype=int)
    for _ in range(300):  # unforced at 0.3 rad: every env falls and is reset
        obs, rew, term, trunc, infos = envs.step(rng.uniform(-3, 3, size=(n, 4)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
        lengths += 1
        for i in np.flatnonzero(term | trunc):
            ep = infos[i]["episode"]  # RecordEpisodeStatistics, listed per env
            assert int(ep["l"]) == lengths[i]
            episodes += 1
            lengths[i] = -1  # the next (NEXT_STEP reset) step does not count
    assert episodes >= n
    # NormalizeObservation's running mean has moved off zero
    assert norm.obs_rms.count > 100 and np.abs(norm.obs_rms.mean).max() > 0
    envs.close()


def test_human_rendering_wrapper_headless(monkeypatch):
    pytest.importorskip("matplotlib")
    pytest.importorskip("pygame")
    pytest.importorskip("cv2")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from gymnasium.wrappers.vector import HumanRendering

    envs = HumanRendering(gym.make_vec("unicycle/Balance-v0", num_envs=2,
                                       render_mode="rgb_array"), screen_size=(400, 200))
    envs.reset(seed=0)
    for _ in range(3):
        envs.step(np.zeros((2, 4), dtype=np.float32))
    assert envs.window is not None and envs.num_rows * envs.num_cols >= 2
    import pygame

    pixels = pygame.surfarray.array3d(envs.window)
    assert pixels.shape[:2] == (400, 200) and pixels.std() > 0  # drew something
    envs.close()
