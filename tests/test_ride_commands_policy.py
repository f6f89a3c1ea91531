"""The committed RideCommands-v1 policy (JAX SHAC from scratch, docs/rl.md): it loads with its
normalization and rides changing commands."""

import os

import numpy as np
import pytest
from conftest import ROOT

import unicycle  # noqa: F401  (registers the ids)

POLICY = os.path.join(ROOT, "examples", "policies", "ridecommands_v1_shac.zip")


def test_committed_ride_commands_policy_rides_changing_commands():
    """Two seeded episodes side by side for their 10 s (seeds 0 and 1, 1000 control steps):
    no fall, each turns to its new headings (at least one new heading per episode in the last
    5 s; their last-5-s mean |heading_err| under pi/2, a heading at random's); then the
    targets docs/rl.md reports met, on its 100 episodes (seeds 0..99): >= 96 without a fall,
    last-5-s mean |v_err| <= 0.12 m/s and |heading_err| <= 0.45 rad (a mean over 100
    episodes: two alone spread too widely, 0.50 and 0.63 rad on seeds 0 and 1 against 0.34
    over the 100)."""
    pytest.importorskip("stable_baselines3")
    from gymnasium.vector import AutoresetMode

    from unicycle.envs import UnicycleVectorEnv
    from unicycle.learn import evaluate as ev

    policy = ev.SB3Policy.load(POLICY)
    assert policy.obs_rms is not None and policy.model.observation_space.shape == (13,)
    env = UnicycleVectorEnv(num_envs=2, task="ride_commands", normalized_actions=True,
                            autoreset_mode=AutoresetMode.DISABLED, max_episode_steps=1000)
    policy.check("unicycle/RideCommands-v1", env)
    obs, _ = env.reset(seed=[0, 1])
    heading, commands = [], []
    for _ in range(1000):
        obs, _, terminated, truncated, _ = env.step(policy(obs, env))
        assert not terminated.any()
        heading.append(np.abs(obs[:, -1]))
        commands.append(env.sim.command[:, 1].copy())
    assert truncated.all()
    late = np.array(commands[500:])
    assert (np.ptp(late, axis=0) > 0.1).all()          # a new heading in each episode's last 5 s
    assert np.mean(heading[500:]) < np.pi / 2          # and it turns toward them
    r = ev.evaluate("unicycle/RideCommands-v1", policy, list(range(100)))
    assert r["falls"] <= 4 and r["v_err"] <= 0.12 and r["heading_err"] <= 0.45, r
