"""python -m unicycle.learn train (unicycle/learn/__main__.py): a short schedule writes the
policy zip, its VecNormalize pickle, the curve and the result; the --max-seconds guard stops
a run before its schedule, says so on stderr and in result.json, and exits 3 unless
--allow-partial; the robust options and --env-kwargs reach the learner and the result, and
bad ones name their flag. In subprocesses (JAX, as tests/test_jax_step.py explains)."""

import csv
import importlib.util
import json
import os
import subprocess
import sys

import pytest
from conftest import ROOT

pytestmark = pytest.mark.skipif(
    any(importlib.util.find_spec(m) is None for m in ("jax", "optax", "torch",
                                                      "stable_baselines3")),
    reason="needs jax, optax, torch and stable-baselines3")

SHORT = ["--env", "unicycle/Balance-v1", "--seed", "1", "--iterations", "4", "--envs", "8",
         "--horizon", "8", "--eval-every", "2", "--eval-episodes", "4", "--no-progress"]


def _train(out, *extra):
    return subprocess.run([sys.executable, "-m", "unicycle.learn", "train", "--out", str(out),
                           *SHORT, *extra], capture_output=True, text=True, cwd=ROOT,
                          timeout=600)


@pytest.mark.training
def test_a_short_schedule_writes_the_policy_curve_and_result(tmp_path):
    res = _train(tmp_path, "--algo", "shac", "--snapshot-every", "2")
    assert res.returncode == 0, res.stderr[-3000:]
    r = json.loads((tmp_path / "result.json").read_text())
    assert r["iterations"] == r["iterations_planned"] == 4 and not r["partial"]
    assert r["env_steps"] == 4 * 8 * 8 and r["stopped_by"] is None and r["env_kwargs"] == {}
    assert r["robust"] == {"delay": 0, "obs_noise": 0.0, "randomize": 0.0, "push_prob": 0.0,
                           "push_scale": 0.0}
    assert 0 <= r["eval_no_fall"] <= 1 and r["eval_return"] > 0
    rows = list(csv.DictReader((tmp_path / "curve.csv").open()))
    assert [int(x["iteration"]) for x in rows] == [1, 2, 3, 4]
    check = ("from stable_baselines3 import PPO; import sys; "
             "m = PPO.load(sys.argv[1], device='cpu'); print(m.policy.action_space.shape)")
    load = subprocess.run([sys.executable, "-c", check, str(tmp_path / "policy.zip")],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert load.returncode == 0 and load.stdout.strip() == "(4,)", load.stderr[-2000:]
    assert (tmp_path / "policy.vecnormalize.pkl").stat().st_size > 0
    # --snapshot-every 2: the policies of iterations 2 and 4, on the run's clock, the last
    # one the policy written at the end
    snaps = list(csv.DictReader((tmp_path / "snapshots.csv").open()))
    assert [int(x["iteration"]) for x in snaps] == [2, 4]
    assert [int(x["env_steps"]) for x in snaps] == [2 * 64, 4 * 64]
    assert 0 < float(snaps[0]["seconds"]) <= float(snaps[1]["seconds"]) <= r["seconds"]
    for x in snaps:
        assert x["policy"].endswith(f"iteration_{int(x['iteration']):05d}.zip")
        assert os.path.getsize(x["policy"]) > 0
        assert os.path.getsize(x["policy"][:-4] + ".vecnormalize.pkl") > 0
    same = ("import sys, zipfile; a, b = (zipfile.ZipFile(p).read('policy.pth') for p in "
            "sys.argv[1:]); print(a == b)")
    last = subprocess.run([sys.executable, "-c", same, snaps[1]["policy"],
                           str(tmp_path / "policy.zip")], capture_output=True, text=True)
    assert last.stdout.strip() == "True", last.stderr[-2000:]


@pytest.mark.training
def test_the_time_guard_stops_says_so_and_fails_unless_allowed(tmp_path):
    res = _train(tmp_path / "a", "--algo", "apg", "--max-seconds", "0")
    assert res.returncode == 3
    assert "--max-seconds 0 stopped the run at iteration 0 of 4" in res.stderr
    r = json.loads((tmp_path / "a" / "result.json").read_text())
    assert r["partial"] and r["stopped_by"] == "max-seconds" and r["iterations"] == 0
    res = _train(tmp_path / "b", "--algo", "apg", "--max-seconds", "0", "--allow-partial")
    assert res.returncode == 0 and "stopped the run" in res.stderr


@pytest.mark.training
def test_ppo_writes_an_sb3_policy_with_its_log_std(tmp_path):
    """--algo ppo (unicycle.learn.jax_ppo, one jitted iteration) writes the same files; the
    zip's Gaussian has the learned log_std"""
    res = _train(tmp_path, "--algo", "ppo")
    assert res.returncode == 0, res.stderr[-3000:]
    r = json.loads((tmp_path / "result.json").read_text())
    assert r["algo"] == "ppo" and r["iterations"] == 4 and r["env_steps"] == 4 * 8 * 8
    assert 0 <= r["eval_no_fall"] <= 1 and r["eval_return"] > 0
    check = ("from stable_baselines3 import PPO; import sys; "
             "m = PPO.load(sys.argv[1], device='cpu'); "
             "print(m.policy.action_space.shape, float(m.policy.log_std.mean()) > -2.5)")
    load = subprocess.run([sys.executable, "-c", check, str(tmp_path / "policy.zip")],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert load.returncode == 0 and load.stdout.strip() == "(4,) True", load.stderr[-2000:]
    assert (tmp_path / "policy.vecnormalize.pkl").stat().st_size > 0


def test_bad_robust_options_name_the_flag(tmp_path):
    for flags, msg in ((["--delay", "3"], "train: --delay: expected an int in 0..2"),
                       (["--obs-noise", "-0.1"], "train: --obs-noise: expected a finite number"),
                       (["--randomize", "1"], "train: --randomize: expected a finite number in "
                                              "[0.0, 1.0)"),
                       (["--push-prob", "0.1"], "train: --push-scale: a push needs both"),
                       (["--snapshot-every", "-1"], "train: --snapshot-every: expected an "
                                                    "int >= 0, got -1")):
        res = _train(tmp_path, *flags)
        assert res.returncode == 2 and msg in res.stderr, (flags, res.stderr[-2000:])
        assert not (tmp_path / "result.json").exists()


@pytest.mark.training
def test_the_robust_options_reach_the_learner_and_the_result(tmp_path):
    res = _train(tmp_path, "--algo", "ppo", "--max-seconds", "0", "--allow-partial",
                 "--delay", "2", "--obs-noise", "0.01", "--randomize", "0.05",
                 "--push-prob", "0.1", "--push-scale", "0.2",
                 "--env-kwargs", '{"task_kwargs": {"effort_weight": 0.1}}')
    assert res.returncode == 0, res.stderr[-3000:]
    r = json.loads((tmp_path / "result.json").read_text())
    assert r["env_kwargs"] == {"task_kwargs": {"effort_weight": 0.1}}
    assert r["robust"] == {"delay": 2, "obs_noise": 0.01, "randomize": 0.05,
                           "push_prob": 0.1, "push_scale": 0.2}
    assert 0 <= r["eval_no_fall"] <= 1


def test_env_kwargs_parse_reach_the_env_and_bad_ones_name_the_flag(tmp_path, capsys):
    """--env-kwargs: a JSON object passed to the functional env as options (here the
    tracking scales, which the C task reads from the env's task attribute); a value that is
    not JSON, or not an object, is argparse's error naming the flag; an option the env
    refuses names the flag too. No training: the learners are built, never stepped."""
    from unicycle.learn.__main__ import _parser

    a = _parser().parse_args(["train", "--out", "x", "--env-kwargs",
                              '{"task_kwargs": {"speed_scale": 0.5}}'])
    assert a.env_kwargs == {"task_kwargs": {"speed_scale": 0.5}}
    assert _parser().parse_args(["train", "--out", "x"]).env_kwargs == {}
    for bad in ("{speed_scale: 0.5}", "[1, 2]", "0.5"):
        with pytest.raises(SystemExit) as e:
            _parser().parse_args(["train", "--out", "x", "--env-kwargs", bad])
        err = capsys.readouterr().err
        assert e.value.code == 2 and "argument --env-kwargs: expected a JSON object" in err, err
    res = _train(tmp_path, "--env-kwargs", '{"task_kwargs": {"speed_scale": -1}}')
    assert res.returncode == 2 and "train: --env-kwargs:" in res.stderr, res.stderr[-2000:]
    assert "speed_scale" in res.stderr and not (tmp_path / "result.json").exists()
    build = ("import jax; jax.config.update('jax_enable_x64', True)\n"
             "from unicycle.learn.__main__ import _parser, build_learner\n"
             "from unicycle.learn.robust import RobustOptions\n"
             "for algo in ('shac', 'ppo'):\n"
             "    for kw in ('{\"task_kwargs\": {\"speed_scale\": 0.5, \"heading_scale\": 2}}',"
             " '{}'):\n"
             "        a = _parser().parse_args(['train', '--out', 'x', '--algo', algo, '--env',"
             " 'unicycle/RideCommands-v1', '--env-kwargs', kw])\n"
             "        learner, _ = build_learner(a, RobustOptions())\n"
             "        print(algo, learner.env.task_attr[-2:])\n")
    res = subprocess.run([sys.executable, "-c", build], capture_output=True, text=True,
                         cwd=ROOT, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split("\n")[:4] == ["shac (0.5, 2.0)", "shac (2.0, 1.0)",
                                         "ppo (0.5, 2.0)", "ppo (2.0, 1.0)"], res.stdout
