"""The functional env under Brax (docs/rl.md, "The functional JAX env"): Brax's own training
wrappers and its `brax.training.agents.ppo` and `apg` trainers, unmodified, on
`unicycle.jax.Cast(unicycle.jax.make("unicycle/Balance-v1"), jnp.float64)`, each a short
run (a few updates; not a learning result: the evaluation's return is finite and positive,
the episode 20 steps). Brax 0.14 still calls `jax.device_put_replicated`, which jax 0.10
removed (google/brax#671): the script defines it again from public jax APIs, as Brax's own
fix does. In subprocesses, as tests/test_jax_step.py explains."""

import importlib.util
import json
import subprocess
import sys

import pytest
from conftest import ROOT

pytestmark = [pytest.mark.skipif(importlib.util.find_spec("brax") is None,
                                 reason="needs brax (the extra unicycle[brax])"),
              pytest.mark.training]

SCRIPT = r"""
import json, sys
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp

if not hasattr(jax, "device_put_replicated") or jax.__version_info__ >= (0, 10):
    def device_put_replicated(x, devices):
        mesh = jax.sharding.Mesh(np.array(devices), ("d",))
        sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("d"))
        return jax.tree.map(lambda a: jax.device_put(jnp.stack([a] * len(devices)), sharding), x)
    jax.device_put_replicated = device_put_replicated

from brax.envs.wrappers import training as bw
import unicycle.jax as uj

env = uj.Cast(uj.make("unicycle/Balance-v1"), jnp.float64)
out = {}
if sys.argv[1] == "wrappers":
    w = bw.EvalWrapper(bw.wrap(env, episode_length=5))
    s = jax.jit(w.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    step = jax.jit(w.step)
    for _ in range(5):
        s = step(s, jnp.zeros((4, env.action_size)))
    out["done"] = np.asarray(s.done).tolist()                # Brax's EpisodeWrapper: 5 steps
    out["steps"] = np.asarray(s.info["steps"]).tolist()
    out["reward"] = float(np.asarray(s.info["eval_metrics"].episode_metrics["reward"]).min())
elif sys.argv[1] == "ppo":
    from brax.training.agents.ppo import train as ppo
    _, _, metrics = ppo.train(environment=env, num_timesteps=2048, episode_length=20,
                              num_envs=16, batch_size=16, num_minibatches=2, unroll_length=8,
                              num_updates_per_batch=1, num_evals=2, num_eval_envs=16, seed=0)
    out["reward"] = float(metrics["eval/episode_reward"])
else:
    from brax.training.agents.apg import train as apg
    _, _, metrics = apg.train(environment=env, episode_length=20, policy_updates=2,
                              horizon_length=10, num_envs=8, num_eval_envs=8, num_evals=2,
                              use_float64=True, seed=0)
    out["reward"] = float(metrics["eval/episode_reward"])
print(json.dumps(out))
"""


def _run(what):
    res = subprocess.run([sys.executable, "-c", SCRIPT, what], capture_output=True, text=True,
                         cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_brax_wrappers_run_the_env():
    r = _run("wrappers")
    assert r["done"] == [1.0] * 4 and r["steps"] == [5.0] * 4
    assert 0 < r["reward"] <= 5          # five steps of a reward in [-0.05, 1]


@pytest.mark.parametrize("algo", ["ppo", "apg"])
def test_brax_trainers_run_on_the_env(algo):
    """a 20-step episode's return: at most 20 (a reward <= 1 per step), positive (upright
    for the first steps whatever the policy does: the start tilt is at most 0.05 rad)"""
    r = _run(algo)
    assert 0 < r["reward"] <= 20, r
