"""Cost per optimizer iteration against the horizon N (docs/motion.md).

    python -m benchmarks.bench_plan [--quick] [--json F]    (or python -m benchmarks --only plan)

For each N: a Planner (PATTERN 2, the Scenario A command) two SQP iterations into the paper
start's turn, then medians of repeats of
- linearize: the N step Jacobians and the cost derivatives (uc_plan_linearize);
- the Newton step by SuiteSparse LDL (numeric refactorization + solves, the symbolic
  analysis done once at construction), by SuiteSparse KLU (refactor), by the Riccati
  recursion, and by a dense LU of the same exported KKT matrix (NumPy / LAPACK, N <= 200:
  the matrix has (24 N)^2 entries);
- one real-time iteration (what an MPC control step costs: evaluate, linearize, step).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

# one BLAS thread for the dense peer (only effective when NumPy is not imported yet): the
# machine is shared and the sparse paths are single-threaded too
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from unicycle import _core  # noqa: E402
from unicycle.planning import SOLVERS, Planner  # noqa: E402
from unicycle.simulation import paper_initial_state  # noqa: E402

FULL_N = [50, 100, 200, 500, 1000, 2000]
QUICK_N = [50, 200, 1000]
DENSE_MAX_N = 200


def _median_time(fn, repeats, clock=time.thread_time):
    """CPU time of one call, the median of `repeats`: a shared machine's preemption does not
    count, its cache traffic does. The calling thread's clock, where the work runs on it with
    the GIL released; `time.process_time` for the sparse solvers and the real-time iteration,
    whose polled sparse step of a long horizon runs on a helper thread while the caller waits
    (csrc/plan_kkt.c, sparse_step_interruptibly): the caller's clock would leave it out"""
    fn()
    out = []
    for _ in range(repeats):
        t = clock()
        fn()
        out.append(clock() - t)
    return statistics.median(out)


def row(N, repeats=5):
    p = Planner(0.5, 0.5, horizon=N * 0.01)
    q0, qd0 = paper_initial_state(p.model)
    p.solve(q0, qd0, iterations=2)
    cap = p._cap
    r = {"N": N, "kkt_dim": N * (4 + 20)}
    r["linearize_ms"] = 1e3 * _median_time(lambda: _core.plan_newton(cap, 2, True), repeats)
    for name, code in SOLVERS.items():
        clock = time.thread_time if name == "riccati" else time.process_time
        r[f"{name}_ms"] = 1e3 * _median_time(lambda c=code: _core.plan_newton(cap, c, False),
                                             max(repeats, 7), clock)
    # the linearize time without any solve: linearize+riccati minus riccati
    r["linearize_ms"] -= r["riccati_ms"]
    if N <= DENSE_MAX_N:
        (ap, ai, ax), rhs, _ = p.kkt("ldl")
        n = len(rhs)

        def dense():
            D = np.zeros((n, n))
            cols = np.repeat(np.arange(n), np.diff(ap))
            D[ai, cols] = ax
            return np.linalg.solve(D, rhs)
        r["dense_ms"] = 1e3 * _median_time(dense, 3)
    p2 = Planner(0.5, 0.5, horizon=N * 0.01)
    p2.solve(q0, qd0, iterations=2)

    def rti():
        p2.shift()
        p2.solve(q0, qd0, iterations=1, line_search=False)
    r["rti_ms"] = 1e3 * _median_time(rti, repeats, time.process_time)
    return r


def describe(r):
    dense = f"{r['dense_ms']:9.2f}" if "dense_ms" in r else f"{'-':>9}"
    return (f"{r['N']:>6} {r['linearize_ms']:10.2f} {r['ldl_ms']:9.3f} {r['klu_ms']:9.3f} "
            f"{r['riccati_ms']:9.3f} {dense} {r['rti_ms']:9.2f}")


HEADER = (f"{'N':>6} {'linearize':>10} {'LDL':>9} {'KLU':>9} {'Riccati':>9} {'dense':>9} "
          f"{'RTI iter':>9}   (ms of CPU time, medians)")


def rows(quick=False):
    return [row(N, 3 if quick else 5) for N in (QUICK_N if quick else FULL_N)]


def slopes(rs):
    """Log-log slope of each column between the smallest and largest N (1 = linear)."""
    out = {}
    for key in ("linearize_ms", "ldl_ms", "klu_ms", "riccati_ms", "dense_ms", "rti_ms"):
        pts = [(r["N"], r[key]) for r in rs if key in r]
        if len(pts) >= 2:
            (n0, t0), (n1, t1) = pts[0], pts[-1]
            out[key] = float(np.log(t1 / t0) / np.log(n1 / n0))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_plan", description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    print("trajectory optimizer, cost per iteration (PATTERN 2, dt = 10 ms):")
    print(HEADER)
    rs = []
    for N in QUICK_N if args.quick else FULL_N:
        rs.append(row(N, 3 if args.quick else 5))
        print(describe(rs[-1]), flush=True)
    s = slopes(rs)
    print("log-log slope in N (1 = linear): "
          + ", ".join(f"{k[:-3]} {v:.2f}" for k, v in s.items()))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rs, "slopes": s}, f, indent=1)
    return rs


if __name__ == "__main__":
    main()
