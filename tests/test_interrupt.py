"""Ctrl-C reaches long C calls (docs/reliability.md "Interrupts"): a SIGINT sent
while `Batch.step`, `Batch.step_jacobians`, `Planner.solve` or `simulate` runs in C raises
KeyboardInterrupt within 0.2 s (the calling thread polls `PyErr_CheckSignals` between chunks
and sets a flag the workers read), and an interrupted batch step leaves each block of envs
stepped whole or not at all. Each call below runs for several seconds uninterrupted; the
signal comes 0.3 s in."""

import os
import pathlib
import subprocess
import sys

import pytest

CASES = pathlib.Path(__file__).with_name("interrupt_cases.py")


@pytest.mark.parametrize("case", ["case_batch_step_is_interrupted_at_a_block_boundary",
                                  "case_step_jacobians_is_interrupted",
                                  "case_param_gradients_are_interrupted",
                                  "case_planner_solve_is_interrupted_and_keeps_its_iterate",
                                  # the reference solves take 8-13 s, several times that
                                  # under ASan, which tests/c's plan_interrupt_handoff
                                  # covers: slow, left out of make sanitize
                                  pytest.param("case_planner_solve_large_ldl",
                                               marks=pytest.mark.slow),
                                  pytest.param("case_planner_solve_large_klu",
                                               marks=pytest.mark.slow),
                                  "case_planner_solve_large_riccati",
                                  "case_simulate_mpc_large",
                                  "case_simulate_is_interrupted"])
def test_interrupt(case):
    # a child interpreter per case (interrupt_cases.py says why); the repository root on its
    # path, as pytest has it here
    root = str(CASES.parents[1])
    res = subprocess.run([sys.executable, str(CASES), case], cwd=root, capture_output=True,
                         text=True, timeout=120, check=False,
                         env={**os.environ, "PYTHONPATH": root})
    print(res.stdout)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Ctrl-C latency" in res.stdout
