"""rl-zoo3 trains the ids with the hyperparameters shipped in unicycle/hyperparams/ppo.yml
(unicycle/zoo.py): the documented command, bounded to one rollout of 16 x 256 steps and its PPO
update, in a subprocess as a user runs it. Skipped by name without rl-zoo3 (`.[rl-clients]`)."""

import os
import re
import subprocess
import sys

import pytest
from conftest import ROOT

pytest.importorskip("torch", reason="rl-zoo3 tests: torch (CPU build) is not installed")
pytest.importorskip("rl_zoo3", reason="rl-zoo3 tests: rl_zoo3 is not installed")
yaml = pytest.importorskip("yaml")

HYPER = os.path.join(ROOT, "unicycle", "hyperparams", "ppo.yml")


def _env():
    # this checkout's unicycle in the subprocess, one torch thread (2 cores shared)
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    return dict(os.environ, PYTHONPATH=path, OMP_NUM_THREADS="1")


def test_the_shipped_file_is_rl_zoo3_yaml_for_every_registered_id():
    import gymnasium

    import unicycle.envs  # noqa: F401 - registers the ids

    with open(HYPER) as f:
        table = yaml.safe_load(f)
    assert set(table) == {k for k in gymnasium.registry if k.startswith("unicycle/")}
    for env_id, hp in table.items():
        # the -v0 ids' N m actions reach the policy as a +-1 Box, as -v1's do
        assert ("env_wrapper" in hp) == env_id.endswith("-v0"), env_id
        if "env_wrapper" in hp:
            env = gymnasium.make(env_id)
            (name, kw), = hp["env_wrapper"][0].items()
            assert name == "gymnasium.wrappers.RescaleAction"
            wrapped = gymnasium.wrappers.RescaleAction(env, **kw)
            assert wrapped.action_space == gymnasium.make(env_id[:-1] + "1").action_space
    for hp in table.values():
        assert hp["n_envs"] == 16 and hp["n_steps"] * hp["n_envs"] % hp["batch_size"] == 0
        assert eval(hp["policy_kwargs"]) == {"net_arch": [64, 64], "log_std_init": -0.5}


def test_rl_zoo3_train_uses_the_shipped_hyperparameters(tmp_path):
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "unicycle/Ride-v1",
           "--gym-packages", "unicycle", "-n", "4096", "-f", str(tmp_path / "logs"),
           "--seed", "0", "--eval-freq", "-1"]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, env=_env(),
                         timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    out = res.stdout + res.stderr
    assert f"Loading hyperparameters from: {HYPER}" in out
    assert "Using 'default' hyperparameters" not in out
    assert "Using 16 environments" in out and re.search(r"total_timesteps +\| 4096 ", out)
    run = tmp_path / "logs" / "ppo" / "unicycle-Ride-v1_1"
    with open(run / "unicycle-Ride-v1" / "config.yml") as f:
        saved = dict(yaml.unsafe_load(f))
    assert saved["n_steps"] == 256 and saved["batch_size"] == 1024 and saved["n_envs"] == 16
    assert (run / "unicycle-Ride-v1" / "vecnormalize.pkl").is_file()  # normalize: True
    from stable_baselines3 import PPO

    model = PPO.load(run / "unicycle-Ride-v1.zip", device="cpu")
    assert model.observation_space.shape == (13,) and model.action_space.shape == (4,)
    assert model.num_timesteps == 4096 and model._n_updates == 10  # one update, 10 epochs


def test_an_explicit_conf_file_and_other_ids_are_left_to_rl_zoo3(tmp_path):
    """The hook only fills the zoo's gap: the zoo's own file stays in use for its ids, and a
    --conf-file given on the command line wins."""
    probe = r"""
import sys
from rl_zoo3.exp_manager import ExperimentManager
import unicycle  # what --gym-packages unicycle does
import argparse
def manager(env, config=None):
    m = ExperimentManager.__new__(ExperimentManager)
    from rl_zoo3.utils import EnvironmentName
    import pathlib, rl_zoo3.exp_manager as em
    m.algo, m.env_name = "ppo", EnvironmentName(env)
    m.config = config or str(pathlib.Path(em.__file__).parent / "hyperparams" / "ppo.yml")
    m.storage = m.study_name = m.trial_id = None
    m.custom_hyperparams, m.env_kwargs = None, {}
    m.read_hyperparameters()
    return m.config
print("CONFIG", manager("unicycle/Balance-v1"))
print("CONFIG", manager("CartPole-v1"))
print("CONFIG", manager("unicycle/Balance-v1", sys.argv[1]))
"""
    mine = tmp_path / "mine.yml"
    mine.write_text("unicycle/Balance-v1:\n  policy: 'MlpPolicy'\n  n_timesteps: 100\n")
    res = subprocess.run([sys.executable, "-c", probe, str(mine)], capture_output=True,
                         text=True, cwd=tmp_path, env=_env(), timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    ours, cartpole, explicit = [ln[7:] for ln in res.stdout.splitlines()
                                if ln.startswith("CONFIG ")]
    assert ours == HYPER
    assert cartpole.endswith(os.path.join("rl_zoo3", "hyperparams", "ppo.yml"))
    assert explicit == str(mine)


def test_import_unicycle_does_not_import_rl_zoo3():
    res = subprocess.run([sys.executable, "-c", "import sys, unicycle, unicycle.envs; "
                          "print(sorted(m for m in ('rl_zoo3', 'yaml', 'torchrl', 'plotly') "
                          "if m in sys.modules))"], capture_output=True, text=True, env=_env())
    assert res.returncode == 0 and res.stdout.strip() == "[]", res.stdout + res.stderr
