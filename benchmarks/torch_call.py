"""Benchmark of the PyTorch face's per-call cost at small n (not a test): medians of
interleaved rounds, in one run, of

- vjp: `Batch(n).step_vjp` (the C reverse mode alone, the floor);
- forward: `unicycle.torch.step` on inputs that need no gradient;
- forward + backward: the same with x requiring a gradient, and `.backward()`;
- func.grad: `torch.func.grad` of sum(step) (the custom op's functorch path).

    python -m benchmarks.torch_call [--n 1] [--rounds 9] [--calls 500] [--face FILE]

--face FILE times another version of unicycle/torch.py (for a before/after in one run,
e.g. `git show REV:unicycle/torch.py > /tmp/face.py`), loaded as a module of the package;
its rows are printed next to the installed face's. torch runs on one intra-op thread."""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import time

import numpy as np
import torch

import unicycle
import unicycle.torch as installed


def load_face(path):
    spec = importlib.util.spec_from_file_location("unicycle._face_under_test", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def rows(face, n):
    x = torch.zeros(n, 12, dtype=torch.float64)
    x[:, 4] = 0.01
    u = torch.zeros(n, 4, dtype=torch.float64)
    b = unicycle.Batch(n, dt=0.01)
    un, g = np.zeros((n, b.nu)), np.ones((n, 12))

    def fwd_bwd():
        xx = x.clone().requires_grad_()
        face.step(xx, u).sum().backward()

    grad = torch.func.grad(lambda a: face.step(a, u).sum())
    return {"vjp": lambda: b.step_vjp(un, g), "forward": lambda: face.step(x, u),
            "forward + backward": fwd_bwd, "func.grad": lambda: grad(x)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--calls", type=int, default=500)
    ap.add_argument("--face")
    a = ap.parse_args()
    torch.set_num_threads(1)
    faces = {"installed": installed}
    if a.face:
        faces["--face"] = load_face(a.face)
    table = {(f, k): fn for f, face in faces.items() for k, fn in rows(face, a.n).items()}
    times = {key: [] for key in table}
    for fn in table.values():
        for _ in range(50):
            try:
                fn()
            except RuntimeError:  # a face without torch.func support
                break
    for _ in range(a.rounds):
        for key, fn in table.items():
            t = time.perf_counter()
            try:
                for _ in range(a.calls):
                    fn()
            except RuntimeError:
                continue
            times[key].append((time.perf_counter() - t) / a.calls)
    print(f"n = {a.n}, per call, median of {a.rounds} rounds of {a.calls}")
    for (f, k), t in times.items():
        cell = f"{statistics.median(t) * 1e6:8.1f} us" if t else "   fails"
        print(f"  {f:10s} {k:20s} {cell}")


if __name__ == "__main__":
    main()
