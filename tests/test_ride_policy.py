"""Ride-v1 solved: the RideLQR expert, the committed policies and `unicycle.learn.evaluate`
(examples/evaluate.py's command line)."""

import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

pytest.importorskip("torch", reason="unicycle.learn: torch (CPU build) is not installed")

import unicycle  # noqa: E402,F401  (registers the ids)
from unicycle.learn import evaluate as ev  # noqa: E402
from unicycle.tracking import RideLQR  # noqa: E402

SEEDS = list(range(20))
POLICIES = os.path.join(ROOT, "examples", "policies")


def test_ride_lqr_tracks_speed_and_heading():
    r = ev.evaluate("unicycle/Ride-v1", ev.EXPERTS["ride-lqr"](), SEEDS)
    assert r["falls"] == 0
    assert r["v_err"] < 0.05 and r["heading_err"] < 0.02
    # never turning would leave the mean |alpha_cmd| of U(-0.5, 0.5): about 0.25 rad
    assert r["heading_err"] < 0.1 * 0.25


def test_ride_lqr_reads_only_the_observation():
    """Same observation, same torques, whatever the hidden state (x0, y0, psi, eta...)."""
    import gymnasium as gym

    env = gym.make("unicycle/Ride-v1")
    obs, _ = env.reset(seed=3)
    lqr = RideLQR()
    u = lqr.act(obs)
    assert u.shape == (1, 4) and np.all(np.isfinite(u))
    env.unwrapped.sim.batch.state[0, :2] += 5.0  # move the wheel in the world
    np.testing.assert_array_equal(lqr.act(env.unwrapped.sim.observe()[0]), u)
    assert np.all(np.abs(lqr.normalized(obs)) <= 1)


def test_pattern2_expert_runs_through_the_same_interface():
    """The paper's PATTERN 2 gains (tuned for its 1 kHz loop) through the evaluation at
    Balance-v1's 10 ms step: seeds 0 and 1 stay up for the 1000 steps, seed 2 falls (the
    steps are bit-identical on every ISA, so this is exact); the counts agree."""
    r = ev.evaluate("unicycle/Balance-v1", ev.EXPERTS["pattern2"](), [0, 1, 2])
    assert r["episodes"] == 3 and "v_err" not in r
    assert r["falls"] == 1 and r["fallen_seeds"] == [2]
    assert 1000 * 2 / 3 < r["mean_length"] < 1000  # two full episodes and one cut short
    assert r["seeds"] == [0, 1, 2] and r["policy_us_per_env_step"] > 0


def test_evaluate_cli_prints_the_numbers_and_seeds(tmp_path, capsys):
    out = tmp_path / "r.json"
    r = ev.main(["ride-lqr", "--env", "unicycle/Ride-v1", "--episodes", "4", "--first-seed",
                 "7", "--json", str(out)])
    text = capsys.readouterr().out
    assert "4 of 4 episodes without a fall" in text and "seeds: 7..10" in text
    assert "mean |heading_err|" in text and "us per env-step" in text
    assert json.loads(out.read_text())["seeds"] == [7, 8, 9, 10] == r["seeds"]


@pytest.mark.parametrize("name,env_id", [("ride_v1_dagger.zip", "unicycle/Ride-v1"),
                                         ("balance_v1_ppo.zip", "unicycle/Balance-v1")])
def test_committed_policies(name, env_id):
    pytest.importorskip("stable_baselines3")
    policy = ev.SB3Policy.load(os.path.join(POLICIES, name))
    assert policy.obs_rms is not None  # its own .vecnormalize.pkl was found
    r = ev.evaluate(env_id, policy, SEEDS)
    assert r["falls"] == 0
    if "v_err" in r:
        assert r["v_err"] <= 0.05 and r["heading_err"] <= 0.02


def test_a_policy_on_the_wrong_env_is_a_clear_error():
    pytest.importorskip("stable_baselines3")
    path = os.path.join(POLICIES, "balance_v1_ppo.zip")  # 10 observations; Ride has 13
    with pytest.raises(SystemExit, match=r"trained on observations of shape \(10,\), but "
                                         r"unicycle/Ride-v1 .* has \(13,\)"):
        ev.main([path, "--env", "unicycle/Ride-v1", "--episodes", "2"])
    policy = ev.SB3Policy.load(path)
    with pytest.raises(ValueError, match=r"actions of shape \(4,\), but unicycle/Balance-v1 "
                                         r".* has \(3,\)"):
        ev.evaluate("unicycle/Balance-v1", policy, [0], actuation="pattern1")


def _example(name):
    spec = importlib.util.spec_from_file_location(
        name, os.path.join(ROOT, "examples", f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_example_command_line_is_the_modules():
    """examples/evaluate.py, run as a script from another directory, prints what
    `unicycle.learn.evaluate.main` prints for the same arguments (the same seeds, falls)."""
    res = subprocess.run([sys.executable, os.path.join(ROOT, "examples", "evaluate.py"),
                          "pattern2", "--env", "unicycle/Balance-v1", "--episodes", "3"],
                         capture_output=True, text=True, cwd=os.path.dirname(ROOT),
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "2 of 3 episodes without a fall (1 falls: seeds [2])" in res.stdout
    assert "seeds: 0..2" in res.stdout


def test_training_scripts_run_and_write_their_outputs(tmp_path):
    pytest.importorskip("stable_baselines3")
    _example("train_ride_dagger").main(["--iters", "1", "--envs", "2", "--grad-steps", "20",
                                        "--out", str(tmp_path / "dagger"),
                                        "--figure", str(tmp_path / "dagger.png")])
    _example("train_ppo").main(["--env", "unicycle/Ride-v1", "--timesteps", "2048",
                                "--num-envs", "4", "--eval-every", "1000",
                                "--out", str(tmp_path / "ppo"),
                                "--figure", str(tmp_path / "ppo.png")])
    for run in ("dagger", "ppo"):
        r = json.loads((tmp_path / run / "result.json").read_text())
        assert r["episodes"] == 100 and r["seeds"] == list(range(100)) and "heading_err" in r
        for f in ("model.zip", "vecnormalize.pkl", "curve.csv"):
            assert (tmp_path / run / f).stat().st_size > 0
        assert (tmp_path / f"{run}.png").stat().st_size > 10_000
        policy = ev.SB3Policy.load(str(tmp_path / run / "model.zip"))
        assert policy.obs_rms is not None
