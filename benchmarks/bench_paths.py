"""The paths' geometry in C (`unicycle.paths` on `_core.Path`) against the NumPy
implementation it replaced (tests/path_reference.py, the same algorithm), in one run:

    python -m benchmarks.bench_paths [--repeats 31] [--json F] [--txt F]

Rows, on Path-v1's lane change (the spline `PathFollow.draw_path` draws with seed 0: 35
points, 64 m, 6400 table pieces):
- `Waypoints(points)`: the construction (the spline's tridiagonal solve, the arc-length
  table by 5-node Gauss-Legendre per 1 cm piece);
- `closest(xy, s_hint)`: the search of +-1 m of arc in 1 cm samples and 4 Newton steps;
- `errors(xy, s_hint)`: the same and the lateral error and heading (what Path-v1 calls per
  env per step);
- `curvature(s)` of one arc length (Path-v1 reads three per env per step);
- the `unicycle/Path-v1` vector env's step of 64 envs (zero actions), per env-step, with its
  paths drawn as the C classes or as the reference's (unicycle.paths' classes swapped for
  the run): the path task still runs in Python, one `errors` and three `curvature` calls per
  env per step.
Each row: the median (and minimum) of `repeats` timings of a loop long enough to take
about 20 ms, per call, and the ratio NumPy / C of the medians.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import pathlib
import platform
import time

import numpy as np

import unicycle
from benchmarks.bench_envs import median_time
from unicycle import paths
from unicycle.envs.tasks import PathFollow

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def reference():
    """tests/path_reference.py, loaded by file path (tests/ is not a package)"""
    spec = importlib.util.spec_from_file_location("path_reference",
                                                  ROOT / "tests" / "path_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def machine():
    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")),
                       cpu)
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "machine": platform.machine(),
            "isa": unicycle.build_info()["isa"], "python": platform.python_version(),
            "numpy": np.__version__, "load_average": os.getloadavg()[0]}


def per_call(fn, repeats, budget=0.02):
    """median and minimum seconds per call of fn over `repeats` loops of ~`budget` s"""
    fn()
    t = time.perf_counter()
    fn()
    return median_time(fn, repeats, max(1, int(budget / max(time.perf_counter() - t, 1e-7))))


@contextlib.contextmanager
def drawn_as(module):
    """unicycle.paths' path classes swapped for `module`'s (None: kept) while inside: what
    the env draws at its resets, autoresets included"""
    kinds = ("Circle", "FigureEight", "Waypoints")
    saved = {k: getattr(paths, k) for k in kinds}
    try:
        for k in kinds:
            setattr(paths, k, getattr(module, k) if module else saved[k])
        yield
    finally:
        for k in kinds:
            setattr(paths, k, saved[k])


def vector_step(module, repeats, n=64):
    """(median, min) seconds per env-step of a Path-v1 vector env of n envs"""
    import gymnasium as gym

    import unicycle.envs  # noqa: F401 - registers the ids

    with drawn_as(module):
        env = gym.make_vec("unicycle/Path-v1", num_envs=n, vectorization_mode="vector_entry_point")
        env.reset(seed=0)
        a = np.zeros(env.action_space.shape, np.float32)
        med, low = per_call(lambda: env.step(a), repeats)
    return med / n, low / n


def run(repeats):
    ref = reference()
    lane = PathFollow().draw_path(np.random.default_rng(0))
    pts = np.array(lane.points)
    impls = {"numpy": ref.Waypoints(pts), "c": paths.Waypoints(pts)}
    s0 = 30.0
    xy = impls["c"].point(s0) + np.array([0.05, 0.12])
    rows = []
    cases = [
        ("Waypoints(points)", {"numpy": lambda: ref.Waypoints(pts),
                               "c": lambda: paths.Waypoints(pts)}),
        ("closest(xy, s_hint)", {k: (lambda p=p: p.closest(xy, s0 - 0.1))
                                 for k, p in impls.items()}),
        ("errors(xy, s_hint)", {k: (lambda p=p: p.errors(xy, s0 - 0.1))
                                for k, p in impls.items()}),
        ("curvature(s)", {k: (lambda p=p: p.curvature(s0)) for k, p in impls.items()}),
    ]
    timings = [(name, per_call(fns["numpy"], repeats), per_call(fns["c"], repeats))
               for name, fns in cases]
    timings.append(("Path-v1 step, per env", vector_step(ref, repeats),
                    vector_step(None, repeats)))
    for name, (tn, tn_min), (tc, tc_min) in timings:
        rows.append({"row": name, "numpy_us": tn * 1e6, "numpy_min_us": tn_min * 1e6,
                     "c_us": tc * 1e6, "c_min_us": tc_min * 1e6, "ratio": tn / tc})
    return {"machine": machine(), "repeats": repeats,
            "path": {"points": len(pts), "length_m": impls["c"].length,
                     "pieces": impls["c"]._c.pieces, "bytes": impls["c"]._c.nbytes},
            "rows": rows}


def text(res):
    m, p = res["machine"], res["path"]
    out = [f"paths: C (_core.Path) against NumPy (tests/path_reference.py), medians of "
           f"{res['repeats']}",
           f"machine: {m['cpu']}, {m['cores']} cores, {m['machine']}, batch ISA {m['isa']}, "
           f"Python {m['python']}, NumPy {m['numpy']}, load average {m['load_average']:.1f} "
           f"(the cores are shared: the ratios, timed in the same run, are what counts)",
           f"path: Path-v1's lane change (seed 0), {p['points']} points, "
           f"{p['length_m']:.2f} m, {p['pieces']} table pieces, {p['bytes']} bytes",
           f"{'row':24s} {'NumPy (us)':>12s} {'C (us)':>10s} {'NumPy / C':>10s}"]
    for r in res["rows"]:
        out.append(f"{r['row']:24s} {r['numpy_us']:12.2f} {r['c_us']:10.2f} {r['ratio']:10.1f}")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=31)
    ap.add_argument("--json", default=str(RESULTS / "paths.json"))
    ap.add_argument("--txt", default=str(RESULTS / "paths.txt"))
    args = ap.parse_args()
    res = run(args.repeats)
    print(text(res))
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(res, indent=1) + "\n")
    if args.txt:
        pathlib.Path(args.txt).write_text(text(res) + "\n")


if __name__ == "__main__":
    main()
