"""The committed Path-v1 policy (DAgger of the path MPC) and the envelope script's parts."""

import importlib.util
import os

import numpy as np
import pytest
from conftest import ROOT

import unicycle  # noqa: F401  (registers the ids)


def _module(*parts):
    path = os.path.join(ROOT, *parts)
    spec = importlib.util.spec_from_file_location(os.path.basename(path)[:-3], path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


POLICY = os.path.join(ROOT, "examples", "policies", "path_v1_dagger.zip")


def test_committed_path_policy_follows_a_path():
    """It loads with its normalization, reads the 17 Path-v1 numbers, and follows two
    seeded paths side by side for 4 s (seeds 0 and 1; 400 control steps) without a fall,
    within the target (mean |cross-track| <= 0.10 m); the 100-episode score is in
    docs/rl.md."""
    pytest.importorskip("stable_baselines3")
    from gymnasium.vector import AutoresetMode

    from unicycle.envs import UnicycleVectorEnv
    from unicycle.learn import evaluate as ev

    policy = ev.SB3Policy.load(POLICY)
    assert policy.obs_rms is not None and policy.model.observation_space.shape == (17,)
    env = UnicycleVectorEnv(num_envs=2, task="path", normalized_actions=True,
                            autoreset_mode=AutoresetMode.DISABLED, max_episode_steps=1000)
    policy.check("unicycle/Path-v1", env)
    obs, _ = env.reset(seed=[0, 1])
    lateral = []
    for _ in range(400):
        obs, _, terminated, truncated, _ = env.step(policy(obs, env))
        assert not terminated.any() and not truncated.any()
        lateral.append(np.abs(env.sim.task_config.lateral))
    assert np.mean(lateral) <= 0.10
    assert np.max(lateral) < 0.5


def test_envelope_push_changes_one_rate_on_the_manifold():
    env_mod = _module("scripts", "envelope.py")
    from unicycle.model import FREE, IDX

    env = env_mod.make_env(2, "ride", speed=0.5)
    env.reset(seed=[0, 1])
    for _ in range(3):
        env.step(np.zeros((2, 4), np.float32))
    sim = env.sim
    x = sim.batch.state.copy()
    nq = x.shape[1] // 2
    env_mod.push(sim, "gamma", np.array([1.5, -0.5]))
    y = sim.batch.state
    np.testing.assert_allclose(y[:, nq + IDX["gamma"]] - x[:, nq + IDX["gamma"]], [1.5, -0.5],
                               atol=1e-12)
    np.testing.assert_allclose(y[:, :nq], x[:, :nq], atol=1e-12)   # positions unchanged
    for f in FREE:
        if f != "gamma":
            np.testing.assert_allclose(y[:, nq + IDX[f]], x[:, nq + IDX[f]], atol=1e-12)
    assert np.all(sim.steps == 3)


def test_envelope_bisection_brackets_the_limit(monkeypatch):
    """On a condition tolerated below 1.234 (and not above), the search ends within REL of
    it, from below; a limit past the bracket is reported as such."""
    env_mod = _module("scripts", "envelope.py")
    monkeypatch.setattr(env_mod, "run", lambda name, kind, v, seeds: {"ok": v <= 1.234})
    r = env_mod.bisect("x", "push_roll", [0], lambda *a: None)
    assert r["limit"] <= 1.234 < r["failed_at"] and r["failed_at"] / r["limit"] <= env_mod.REL
    monkeypatch.setattr(env_mod, "run", lambda name, kind, v, seeds: {"ok": v >= 0.7})
    r = env_mod.bisect("x", "radius", [0], lambda *a: None)     # smaller is better
    assert r["failed_at"] < 0.7 <= r["limit"] and r["limit"] / r["failed_at"] <= env_mod.REL
    monkeypatch.setattr(env_mod, "run", lambda name, kind, v, seeds: {"ok": True})
    assert env_mod.bisect("x", "speed", [0], lambda *a: None)["beyond"] == "above"
