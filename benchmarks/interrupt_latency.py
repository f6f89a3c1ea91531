"""Benchmark of Ctrl-C latency (not a test): the time from a SIGINT to the KeyboardInterrupt in
the long calls, quiet and with two spinning processes loading both cores, medians and maxima.

    python -m benchmarks.interrupt_latency [--repeats 5] [--json F]

Each row runs one case of tests/interrupt_faces_cases.py or tests/interrupt_cases.py in a
fresh interpreter (the signal comes 0.3 s into a call of seconds) and reads the latency it
prints; docs/reliability.md's bounds are 0.2 s quiet and 0.5 s under the two spinners."""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import statistics
import subprocess
import sys

TESTS = pathlib.Path(__file__).resolve().parents[1] / "tests"
CASES = [("interrupt_cases.py", "case_batch_step_is_interrupted_at_a_block_boundary"),
         ("interrupt_faces_cases.py", "case_step_vjp_is_interrupted"),
         ("interrupt_faces_cases.py", "case_torch_forward_is_interrupted"),
         ("interrupt_faces_cases.py", "case_torch_forward_with_graph_is_interrupted"),
         ("interrupt_faces_cases.py", "case_torch_backward_is_interrupted")]
SPIN = "while True: pass"


def latency(script, case):
    """seconds from the SIGINT to the KeyboardInterrupt in one child (its own bound aside)"""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS.parent), str(TESTS)])}
    res = subprocess.run([sys.executable, str(TESTS / script), case], capture_output=True,
                         text=True, timeout=300, check=False, env=env, cwd=TESTS.parent)
    m = re.search(r"Ctrl-C latency ([0-9.]+) ms", res.stdout)
    if not m:
        raise RuntimeError(f"{case}: no latency printed\n{res.stdout}{res.stderr}")
    return float(m.group(1)) / 1e3


def rows(repeats):
    out = []
    for load in (0, 2):
        spinners = [subprocess.Popen([sys.executable, "-c", SPIN]) for _ in range(load)]
        try:
            for script, case in CASES:
                t = [latency(script, case) for _ in range(repeats)]
                out.append({"case": case, "spinners": load, "median_s": statistics.median(t),
                            "max_s": max(t), "loadavg": os.getloadavg()[0]})
                r = out[-1]
                print(f"{case:55s} spinners {load}: median {r['median_s'] * 1e3:7.1f} ms, "
                      f"max {r['max_s'] * 1e3:7.1f} ms (load {r['loadavg']:.1f})", flush=True)
        finally:
            for p in spinners:
                p.kill()
                p.wait()
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json")
    a = ap.parse_args()
    r = rows(a.repeats)
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps(r, indent=1) + "\n")


if __name__ == "__main__":
    main()
