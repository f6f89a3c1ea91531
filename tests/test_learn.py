"""unicycle.learn: the committed SHAC policies (the JAX learner's, `python -m unicycle.learn
train`) scored on seeded episodes, and the robust Ride-v1 policy under a one-step delay."""

import importlib.util
import os

import pytest
from conftest import ROOT

torch = pytest.importorskip("torch")

from unicycle.learn import evaluate as ev  # noqa: E402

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
    else:  # the JAX SHAC's, from scratch: 984.99 on seeds 0..99 (docs/rl.md)
        assert r["mean_return"] > 950


def test_the_robust_shac_policy_rides_a_one_step_delay_as_without_it():
    """examples/policies/ride_v1_shac.zip, trained under a 0..1-step delay: on seeds 0..7
    with examples/robustness.py's delay it rides as it does without (measured: 0 falls,
    0.0338 m/s, 0.0173 rad nominal, 0.0331, 0.0165 delayed; the retired torch SHAC's policy,
    trained without, fell in 18 of 100 with the delay)"""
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

