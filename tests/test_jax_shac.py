"""unicycle.learn.jax_shac: SHAC in JAX on the functional env, one jitted iteration (window
rollout through the C step and task reverse modes, actor update, critic TD(lambda) fit,
target update): deterministic per seed, and a short Balance run that learns to stay up.
The full time-to-solve runs belong in benchmarks, not here. In a subprocess, as
tests/test_jax_step.py explains."""

import importlib.util
import json
import subprocess
import sys

import pytest
from conftest import ROOT

pytestmark = [pytest.mark.skipif(
    any(importlib.util.find_spec(m) is None for m in ("jax", "optax", "torch")),
    reason="needs jax, optax (and torch: unicycle.learn's package)"), pytest.mark.training]

SCRIPT = r"""
import json
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
from unicycle.learn.jax_shac import JaxSHAC, SHACConfig

out = {}
L = JaxSHAC("unicycle/Balance-v1", n=32, config=SHACConfig(seed=3), total_iters=80)
def run(seed, iters):
    ts = L.init(seed)
    for _ in range(iters):
        ts, stats = L.iteration(ts)
    return ts, stats
a, _ = run(3, 3)
b, _ = run(3, 3)
c, _ = run(4, 3)
same = lambda x, y: all(bool(np.array_equal(p, q)) for p, q in
                        zip(jax.tree.leaves(x), jax.tree.leaves(y)))
out["same_seed_bits"] = same(a, b)
out["other_seed_differs"] = not same(a.actor, c.actor)
out["before"] = L.evaluate(L.init(3), jax.random.PRNGKey(11), n=50, steps=300)
ts, stats = run(3, 80)
out["after"] = L.evaluate(ts, jax.random.PRNGKey(11), n=50, steps=300)
out["finite"] = all(bool(np.isfinite(v)) for v in stats.values())

# the exported SB3 zip acts as the learner does (float32 policy, VecNormalize's statistics)
import tempfile, os
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize
from unicycle.learn.jax_shac import export_sb3
from unicycle.sb3 import make_vec_env
with tempfile.TemporaryDirectory() as d:
    path, vn = export_sb3(L, ts, "unicycle/Balance-v1", os.path.join(d, "policy.zip"))
    model = PPO.load(path, device="cpu")
    venv = VecNormalize.load(vn, make_vec_env("unicycle/Balance-v1", num_envs=1, seed=0))
obs = np.asarray(jax.vmap(L.env.reset)(jax.random.split(jax.random.PRNGKey(5), 16)).obs)
mine = np.asarray(L.act(ts, obs))
sb3, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
out["export_err"] = float(np.max(np.abs(np.clip(mine, -1, 1) - sb3)))

# Ride's straight-through caps: nothing in value, the linear slope past the cap only
import jax.numpy as jnp
R = JaxSHAC("unicycle/Ride-v1", n=4, config=SHACConfig(seed=0), total_iters=1)
o = jnp.zeros((2, R.env.nobs), jnp.float32).at[:, -1].set(jnp.array([0.5, 2.0]))
out["st_on"] = R.through_caps
out["st_commands"] = JaxSHAC("unicycle/RideCommands-v1", n=4, config=SHACConfig(seed=0),
                             total_iters=1).through_caps
out["st_value"] = float(jnp.max(jnp.abs(R._straight_through(o))))
g = jax.grad(lambda o: R._straight_through(o).sum())(o)
out["st_slope"] = [float(g[0, -1]), float(g[1, -1]), float(jnp.abs(g[:, :-1]).max())]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def runs():
    res = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         cwd=ROOT, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_runs_are_deterministic_per_seed(runs):
    assert runs["same_seed_bits"] and runs["other_seed_differs"]


def test_a_short_run_learns_to_balance(runs):
    """80 iterations of 32 envs x 32 steps (82k env-steps): from an untrained actor whose
    50 evaluation episodes all fall within 3 s to all 50 upright for 3 s, a return near the
    300 of a perfect balance (1 per step)"""
    ret0, alive0 = runs["before"]
    ret, alive = runs["after"]
    assert alive0 < 0.5 and ret0 < 200
    assert alive == 1.0 and ret > 290, runs["after"]
    assert runs["finite"]


def test_the_exported_sb3_policy_acts_as_the_learner(runs):
    """PPO.load of the zip and its VecNormalize give the learner's actions to float32"""
    assert runs["export_err"] <= 1e-5, runs["export_err"]


def test_ride_through_caps_is_value_neutral_with_the_linear_slope_past_the_cap(runs):
    """SHACConfig.through_caps on Ride: the added term is 0; its gradient is 0 below the
    heading cap (|err| = 0.5 rad) and the linear term's -0.25 / scale past it (2 rad)"""
    assert runs["st_on"] and runs["st_value"] == 0.0
    # not on RideCommands-v1: measured worse with it there (docs/rl.md)
    assert not runs["st_commands"]
    assert runs["st_slope"] == [0.0, -0.25, 0.0], runs["st_slope"]
