"""unicycle.learn.precompile: the train command's compilations made side by side before the
first iteration give the runs the functions jax.jit would have compiled one by one: the same
bits for SHAC (two window lengths) and PPO, the first state, the iterations and the
held-out evaluation each compiled once (XLA's compiles: a minute of CPU, so with the
training tests). In a subprocess, as tests/test_jax_step.py explains."""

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
from unicycle.learn.jax_ppo import JaxPPO
from unicycle.learn.jax_shac import JaxSHAC
from unicycle.learn.precompile import precompile

key = jax.random.fold_in(jax.random.PRNGKey(3), 0x5EED)
same = lambda x, y: all(bool(np.array_equal(p, q)) for p, q in
                        zip(jax.tree.leaves(x), jax.tree.leaves(y)))

def run(make, windows, pre):
    L = make()
    if pre:
        precompile(L, 3, set(windows), key, 4)
    ts = L.init(3)
    for h in windows:
        ts, stats = L.iteration_for(h)(ts)
    return L, ts, stats, L.evaluate(ts, key, n=4)

out = {}
for name, make, windows in (
        ("shac", lambda: JaxSHAC("unicycle/Balance-v1", n=8, total_iters=4), (32, 16, 32)),
        ("ppo", lambda: JaxPPO("unicycle/Balance-v1", n=8, total_iters=2), None)):
    if windows is None:
        windows = (make().cfg.horizon,) * 2
    _, a, sa, ea = run(make, windows, False)
    L, b, sb, eb = run(make, windows, True)
    out[name] = {
        "same_state": same(a, b), "same_stats": same(sa, sb), "same_eval": ea == eb,
        "compiled": all(isinstance(f, jax.stages.Compiled) for f in
                        [L._init_jit, L.evaluation_for(4)] +
                        [L.iteration_for(h) for h in set(windows)])}
print(json.dumps(out))
"""


def test_precompiled_runs_are_the_jitted_runs_bit_for_bit():
    res = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         cwd=ROOT, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    for name in ("shac", "ppo"):
        assert out[name] == {"same_state": True, "same_stats": True, "same_eval": True,
                             "compiled": True}, (name, out[name])
