"""Benchmark of the exact step Jacobians (not a test): median-of-N timings, per SIMD path.

    python -m benchmarks.bench_jacobians [--quick] [--isa avx2 ...] [--json out.json]

Every SIMD path this CPU has (or those named by --isa) is measured in its own process
(UNICYCLE_ISA forces the batch's path, which the exact Jacobians and the FD steps share).
Rows, per path and control step dt (1e-2 and 1e-3), PATTERN 2 (10 states, 4 torques):
- exact: `Model.step_jacobians` from Python, one state per call; and `Batch.step_jacobians`
  over `n` states, 1 and 2 threads (us per Jacobian = call time / n).
- central FD through the batch engine: the 2 (10 + nu) = 28 perturbed start states of each
  state assembled on the manifold (`Batch.assemble`), stepped as one batch (`Batch.step`),
  differenced; for one state (a 28-env batch) and for `n` states (28 n envs), 1 and 2 threads.
- MuJoCo's `mjd_transitionFD` (centred, eps = 1e-6) on its sketch of the robot
  (benchmarks/mujoco_peer.py: a different, softer model; semi-implicit Euler, since
  mjd_transitionFD refuses the sketch's RK4; timing only).
Accuracy: each Jacobian against complex-step differentiation of the independent complex
NumPy step of tests/step_reference.py on the same states: the worst over states of
max|error| / max|J - [I 0]| (the metric of tests/test_jacobians.py).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import unicycle
from unicycle.linearize import full_state, reduced_state

NZ, NU = 10, 4
FD_STEP = 1e-6


def states(n, seed=0):
    m = unicycle.Model()
    rng = np.random.default_rng(seed)
    z = np.column_stack([
        rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n), rng.uniform(-np.pi, np.pi, n),
        rng.normal(0, 1, (n, 5)) * [5, 1, 1, 1, 2]])
    return np.stack([full_state(m, zi) for zi in z]), rng.normal(0, 2, (n, NU))


def median_us(fn, per_call, repeats, min_time):
    """Median over repeats of microseconds per unit (one call = `per_call` units)."""
    fn()
    t = time.perf_counter()
    fn()
    calls = max(1, int(min_time / max(time.perf_counter() - t, 1e-7)))
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(calls):
            fn()
        out.append((time.perf_counter() - t) / (calls * per_call) * 1e6)
    return statistics.median(out)


class CentralFD:
    """Central differences of the step through one batch of 2 (10 + nu) n envs."""

    def __init__(self, n, dt, threads, h=FD_STEP):
        self.n, self.h, self.nd = n, h, NZ + NU
        self.batch = unicycle.Batch(2 * self.nd * n, dt=dt, threads=threads)
        e = np.eye(self.nd) * h
        self.dz = np.concatenate([e[:, :NZ], -e[:, :NZ]])  # (2 nd, 10)
        self.du = np.concatenate([e[:, NZ:], -e[:, NZ:]])  # (2 nd, nu)

    def __call__(self, X, U):
        z = np.stack([reduced_state(x) for x in X]) if X.ndim == 2 else reduced_state(X)[None]
        U = np.atleast_2d(U)
        free = (z[:, None, :] + self.dz[None]).reshape(-1, NZ)
        u = (U[:, None, :] + self.du[None]).reshape(-1, NU)
        b = self.batch
        b.reset(None, b.assemble(None, free))
        b.step(u)
        x = b.state
        zn = np.concatenate([x[:, [2, 3, 4, 5, 10]], x[:, [13, 14, 15, 16, 21]]], axis=1)
        zn = zn.reshape(self.n, 2, self.nd, NZ)
        J = np.transpose((zn[:, 0] - zn[:, 1]) / (2 * self.h), (0, 2, 1))
        return J[:, :, :NZ], J[:, :, NZ:]


def accuracy(A, B, A0, B0):
    """(worst over states of the A error relative to |A0 - I|, the B error relative to |B0|)."""
    ea = np.max(np.abs(A - A0), axis=(1, 2)) / np.max(np.abs(A0 - np.eye(NZ)), axis=(1, 2))
    eb = np.max(np.abs(B - B0), axis=(1, 2)) / np.max(np.abs(B0), axis=(1, 2))
    return float(ea.max()), float(eb.max())


def reference(X, U, dt):
    root = pathlib.Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "tests"))
    from step_reference import StepReference, complex_step_jacobians
    m = unicycle.Model()
    A0, B0, _, _ = complex_step_jacobians(StepReference(m.params), X, m.actuate, U, dt)
    return A0, B0


def mujoco_row(repeats, min_time):
    try:
        import mujoco

        from .mujoco_peer import make
    except ImportError:
        return None
    model, data = make()
    # the sketch integrates with RK4, which mjd_transitionFD refuses: its derivatives are
    # of the semi-implicit Euler step (one mj_step per perturbation, the cheapest)
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    data.ctrl[:] = (0.5, 0.0, 0.0, 0.2)
    nx = 2 * model.nv + model.na
    A = np.zeros((nx, nx))
    B = np.zeros((nx, model.nu))

    def fd():
        mujoco.mjd_transitionFD(model, data, 1e-6, 1, A, B, None, None)

    def step():
        mujoco.mj_step(model, data)

    step_us = median_us(step, 1, repeats, min_time)
    mujoco.mj_resetData(model, data)
    data.ctrl[:] = (0.5, 0.0, 0.0, 0.2)
    mujoco.mj_forward(model, data)
    return {"version": mujoco.__version__, "nv": model.nv, "nu": model.nu,
            "us": median_us(fd, 1, repeats, min_time), "dt": model.opt.timestep,
            "step_us": step_us}


def round_robin(fns, repeats, min_time):
    """{name: [us per unit, one per round]}: fns = {name: (fn, units per call)}, each timed
    once per round in turn, so that the load of a shared machine hits all alike."""
    calls = {}
    for name, (fn, _units) in fns.items():
        fn()
        t = time.perf_counter()
        fn()
        calls[name] = max(1, int(min_time / max(time.perf_counter() - t, 1e-7)))
    out = {name: [] for name in fns}
    for _ in range(repeats):
        for name, (fn, units) in fns.items():
            t = time.perf_counter()
            for _ in range(calls[name]):
                fn()
            out[name].append((time.perf_counter() - t) / (calls[name] * units) * 1e6)
    return out


PAIRS = {"single": ("fd_single", "exact_model"), "batch1": ("fd_batch1", "exact_batch1"),
         "batch2": ("fd_batch2", "exact_batch2")}


def dt_row(dt, X, U, repeats, min_time):
    n = len(X)
    m = unicycle.Model()
    r = {"dt": dt}
    A0, B0 = reference(X, U, dt)
    cycle = iter(range(10 ** 12))
    fd1 = CentralFD(1, dt, threads=1)

    def single():
        i = next(cycle) % n
        m.step_jacobians(X[i, :11], X[i, 11:], U[i], dt)

    def fd_single():
        i = next(cycle) % n
        fd1(X[i], U[i])

    fns = {"exact_model": (single, 1), "fd_single": (fd_single, 1)}
    for threads in (1, 2):
        b = unicycle.Batch(n, dt=dt, threads=threads)
        b.state[:] = X
        fdn = CentralFD(n, dt, threads=threads)
        fns[f"exact_batch{threads}"] = (lambda b=b: b.step_jacobians(U), n)
        fns[f"fd_batch{threads}"] = (lambda f=fdn: f(X, U), n)
    times = round_robin(fns, repeats, min_time)
    for name, ts in times.items():
        r[name + "_us"] = statistics.median(ts)
    r["speedup"] = {k: statistics.median(a / b for a, b in zip(times[fd], times[ex]))
                    for k, (fd, ex) in PAIRS.items()}
    A, B, status = b.step_jacobians(U)
    assert not status.any()
    r["exact_err"] = accuracy(A, B, A0, B0)
    r["fd_err"] = accuracy(*fdn(X, U), A0, B0)
    return r


def measure(quick=False):
    """The rows of this process's SIMD path (unicycle.build_info()["isa"])."""
    repeats, min_time = (3, 0.05) if quick else (9, 0.2)
    n = 64 if quick else 256
    X, U = states(n)
    load = os.getloadavg()[0]
    out = {"isa": unicycle.build_info()["isa"], "n": n, "fd_step": FD_STEP, "repeats": repeats,
           "dts": [dt_row(dt, X, U, repeats, min_time) for dt in (1e-2, 1e-3)]}
    out["load"] = (load, os.getloadavg()[0])
    return out


def rows(quick=False, isas=None):
    """{"isas": {isa: measure() in a process forced to it}, "mujoco": ...}."""
    isas = isas or unicycle.build_info()["available"]
    root = pathlib.Path(__file__).resolve().parents[1]
    out = {"isas": {}}
    for isa in isas:
        with tempfile.TemporaryDirectory() as tmp:
            js = pathlib.Path(tmp) / "one.json"
            cmd = [sys.executable, "-m", "benchmarks.bench_jacobians", "--one", "--json", str(js)]
            subprocess.run(cmd + (["--quick"] if quick else []), check=True, cwd=root,
                           env=dict(os.environ, UNICYCLE_ISA=isa))
            out["isas"][isa] = json.loads(js.read_text())
    repeats, min_time = (3, 0.05) if quick else (9, 0.2)
    out["mujoco"] = mujoco_row(repeats, min_time)
    return out


def describe_isa(res):
    lo, hi = res["load"]
    lines = [f"[{res['isa']}] step Jacobians, PATTERN 2 (A 10x10, B 10x4), n = {res['n']} states,"
             f" medians of {res['repeats']} rounds; central FD step {res['fd_step']:g}; "
             f"load average {lo:.1f} -> {hi:.1f} (2 cores)"]
    lines.append(f"{'dt':>6} {'method':<44} {'us/Jac':>8} {'err A':>9} {'err B':>9}")
    for r in res["dts"]:
        ea, eb = r["exact_err"]
        fa, fb = r["fd_err"]
        dt = f"{r['dt']:g}"
        lines += [
            f"{dt:>6} {'exact, Model.step_jacobians (Python call)':<44} "
            f"{r['exact_model_us']:>8.1f} {ea:>9.1e} {eb:>9.1e}",
            f"{'':>6} {'exact, Batch.step_jacobians, 1 thread':<44} {r['exact_batch1_us']:>8.1f}",
            f"{'':>6} {'exact, Batch.step_jacobians, 2 threads':<44} {r['exact_batch2_us']:>8.1f}",
            f"{'':>6} {'central FD, one state (28-env batch)':<44} {r['fd_single_us']:>8.1f} "
            f"{fa:>9.1e} {fb:>9.1e}",
            f"{'':>6} {'central FD, n states (28 n envs), 1 thread':<44} "
            f"{r['fd_batch1_us']:>8.1f}",
            f"{'':>6} {'central FD, n states (28 n envs), 2 threads':<44} "
            f"{r['fd_batch2_us']:>8.1f}",
        ]
    return lines


def describe(res):
    lines = []
    for one in res["isas"].values():
        lines += describe_isa(one)
    lines.append("exact vs central FD through the batch: FD time / exact time, the median of "
                 "same-round ratios")
    lines.append(f"{'ISA':<8} {'dt':>6} {'batch, 1 thread':>16} {'batch, 2 threads':>17} "
                 f"{'one state':>10}")
    for isa, one in res["isas"].items():
        for r in one["dts"]:
            sp_ = r["speedup"]
            lines.append(f"{isa:<8} {r['dt']:>6g} {sp_['batch1']:>15.1f}x {sp_['batch2']:>16.1f}x "
                         f"{sp_['single']:>9.1f}x")
    mj = res.get("mujoco")
    if mj:
        lines.append(f"MuJoCo {mj['version']} mjd_transitionFD (centred, its sketch: nv = "
                     f"{mj['nv']}, nu = {mj['nu']}, dt = {mj['dt']:g}, Euler): {mj['us']:.1f} us"
                     f" (its mj_step: {mj['step_us']:.2f} us)")
    else:
        lines.append("MuJoCo peer: not installed (pip install mujoco)")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_jacobians",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer states, short repeats")
    ap.add_argument("--isa", nargs="+", help="SIMD paths to measure (default: all this CPU has)")
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)  # this process's path
    ap.add_argument("--json", help="also write the results to this file")
    args = ap.parse_args(argv)
    if args.one:
        res = measure(args.quick)
    else:
        res = rows(args.quick, args.isa)
        print(describe(res))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return res


if __name__ == "__main__":
    main()
