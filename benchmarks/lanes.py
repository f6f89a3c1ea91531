"""The batch step on each SIMD path this machine has, in one run.

    python -m benchmarks.lanes [--quick] [--json FILE]

Each path (scalar, avx2, avx512; neon on aarch64) runs in its own subprocess with UNICYCLE_ISA set,
through the same `batch_rate` as `python -m benchmarks` (the hanging unicycle, RKG
dt = 1e-3, random torques of 0.2 N m, medians). The paths run one after the other, so
their ratios are same-run ratios even on a loaded machine."""

import argparse
import json
import os
import subprocess
import sys

import unicycle

FULL = [1, 4, 16, 64, 256, 1024, 4096, 16384, 65536, 262144, 1048576]
QUICK = [1, 64, 4096, 65536]

CHILD = """
import json, sys
import unicycle
from benchmarks.__main__ import batch_rate
sizes, repeats, min_time = json.loads(sys.argv[1])
rows = []
for n in sizes:
    reps = repeats if n < 262144 else max(2, repeats - 2)
    rows.append([n, batch_rate(n, 1, "dense", reps, min_time),
                 batch_rate(n, 2, "dense", reps, min_time)])
print(json.dumps({"isa": unicycle.build_info()["isa"], "rows": rows}))
"""


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.lanes", description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    sizes = QUICK if args.quick else FULL
    repeats, min_time = (3, 0.05) if args.quick else (5, 0.3)
    out = {}
    for isa in unicycle.build_info()["available"]:
        env = dict(os.environ, UNICYCLE_ISA=isa)
        res = subprocess.run([sys.executable, "-c", CHILD, json.dumps([sizes, repeats, min_time])],
                             env=env, capture_output=True, text=True, check=True)
        r = json.loads(res.stdout)
        assert r["isa"] == isa
        out[isa] = r["rows"]
    isas = list(out)
    print("batch step (RKG, dt = 1e-3, dense, pattern2), env-steps/s, medians, per SIMD path:")
    print(f"{'n':>9}" + "".join(f" {isa + ' 1T':>13} {isa + ' 2T':>13}" for isa in isas))
    for k, n in enumerate(sizes):
        print(f"{n:>9}" + "".join(f" {out[i][k][1]:>13,.0f} {out[i][k][2]:>13,.0f}" for i in isas))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return out


if __name__ == "__main__":
    main()
