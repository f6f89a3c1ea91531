"""An allocation failure in the core is UC_ERR_MEMORY, raised as MemoryError: a batch too
large for a lowered address-space limit, in a subprocess (the limit would hobble this one)."""

import os
import subprocess
import sys

import pytest
from conftest import ROOT

SCRIPT = r"""
import resource, sys
import numpy as np
import unicycle
from unicycle import _core

soft, hard = resource.getrlimit(resource.RLIMIT_AS)
# what the interpreter and NumPy hold now, plus 256 MB: far below what the batch needs
with open("/proc/self/statm") as f:
    held = int(f.read().split()[0]) * resource.getpagesize()
resource.setrlimit(resource.RLIMIT_AS, (held + (256 << 20), hard))
n = 20_000_000  # 20 M envs: 3.5 GB of states alone
try:
    unicycle.Batch(n)
except MemoryError as e:
    print("MemoryError:", e)
else:
    sys.exit("no MemoryError")
b = unicycle.Batch(4)  # the process is fine afterwards, and so is a small batch
b.step(np.zeros((4, b.nu)))
assert (b.status == 0).all()
assert _core.STATUS[8][0] == "memory"
print("ok")
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS and /proc: Linux")
@pytest.mark.skipif("asan" in os.environ.get("LD_PRELOAD", ""),
                    reason="AddressSanitizer reserves its shadow memory past any RLIMIT_AS")
def test_batch_too_large_is_memory_error():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "MemoryError: Batch(n=20000000): an allocation failed" in out.stdout
    assert out.stdout.strip().endswith("ok")
