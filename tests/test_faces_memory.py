"""The torch face's workspaces do not grow with fresh parameters: RSS over 100 calls of
`unicycle.torch.step` with a new (n, 37) table each (domain randomization), in a
subprocess (this process's RSS holds whatever the other tests left). The JAX face's bound
is tests/test_jax_env.py's, its handlers keep their workspaces in C on the same policy."""

import importlib.util
import json
import os
import subprocess
import sys

import pytest
from conftest import ROOT

pytestmark = pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="needs torch")

SCRIPT = r"""
import json, resource
import numpy as np
import torch
import unicycle
import unicycle.torch as ut
torch.set_num_threads(1)
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20
n = 2048
x, u = torch.zeros(n, 12, dtype=torch.float64), torch.zeros(n, 4, dtype=torch.float64)
x[:, 5] = 0.05
base = unicycle.Params().to_array()
rng = np.random.default_rng(0)
def fresh():
    t = np.tile(base, (n, 1))
    t[:, 11] *= 1 + 0.05 * rng.uniform(-1, 1, n)
    return torch.from_numpy(t)
ut.step(x, u, params=fresh())               # warm-up: the one workspace
xg = x.clone().requires_grad_(True)
ut.step(xg, u, params=fresh()).sum().backward()
before = rss()
for k in range(100):
    ut.step(x, u, params=fresh())
    ut.step(xg, u, params=fresh()).sum().backward()
print(json.dumps({"growth_mib": rss() - before}))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS and /proc: Linux")
@pytest.mark.skipif("asan" in os.environ.get("LD_PRELOAD", ""),
                    reason="AddressSanitizer keeps freed memory in its quarantine (256 MB): RSS "
                    "measures no leak under it (its leak checker does)")
def test_fresh_params_do_not_grow_the_torch_workspaces():
    """with a workspace per parameter table (the 8 last used kept) the same loop grew by
    15 MiB, 2.5 MiB per workspace at n = 2048 (measured here: 0.7 MiB now)"""
    res = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert json.loads(res.stdout.strip().splitlines()[-1])["growth_mib"] < 3


def test_the_torch_and_jax_faces_keep_the_same_number_of_workspaces():
    """one policy: the JAX handlers keep theirs in C (no Python runs per call under jit), as
    many as _diffstep.Workspaces keeps, keyed by the same options"""
    import re

    from unicycle import _diffstep
    text = (ROOT / "csrc" / "python" / "jax_ffi.c").read_text()
    assert int(re.search(r"enum \{ NWORK = (\d+) \};", text).group(1)) == _diffstep.WORKSPACES_KEPT
