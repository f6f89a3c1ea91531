"""Ctrl-C reaches the differentiable calls (docs/reliability.md, "Interrupts"): a SIGINT sent
while `Batch.step_vjp` or `unicycle.torch.step` (forward, forward recording a graph, backward)
runs in C raises KeyboardInterrupt within interrupt_cases.py's load-scaled bound, and leaves
the batch (or the face's cached workspace) usable. Each case runs in a child interpreter
(tests/interrupt_faces_cases.py)."""

import os
import pathlib
import subprocess
import sys

import pytest

CASES = pathlib.Path(__file__).with_name("interrupt_faces_cases.py")


@pytest.mark.parametrize("case", ["case_step_vjp_is_interrupted",
                                  "case_torch_forward_is_interrupted",
                                  "case_torch_forward_with_graph_is_interrupted",
                                  "case_torch_backward_is_interrupted"])
def test_interrupt_faces(case):
    if "torch" in case:
        pytest.importorskip("torch")
    root = str(CASES.parents[1])
    res = subprocess.run([sys.executable, str(CASES), case], cwd=root, capture_output=True,
                         text=True, timeout=180, check=False,
                         env={**os.environ,
                              "PYTHONPATH": os.pathsep.join([root, str(CASES.parent)])})
    print(res.stdout)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Ctrl-C latency" in res.stdout
