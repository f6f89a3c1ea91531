"""Does evaluating the generated kernel for W envs at once (structure of arrays) pay?

    python benchmarks/simd/experiment.py

Rewrites the generated rolling-form kernels `ucg_mass9` + `ucg_bias9` (then one kernel,
`ucg_mass_bias9`, 36 % of an env-step) so every temporary is an array of W lanes and every
statement a loop over them, the layout compilers vectorize across environments; compiles it
and `bench_lanes.c` with the shipped flags and with `-march=native`, and prints ns per env for
W scalar calls against one W-lane call, and whether
the lanes are bit-identical to the scalar kernel. Results: docs/performance.md.
"""

import pathlib
import re
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]
FLAGS = {"shipped (-O3, SSE2)": ["-O3"], "-O3 -march=native": ["-O3", "-march=native"]}
SIG = ("void ucg_mass_bias9_lanes(const ucParams* p, const double (*sc)[18], "
       "const double (*qd)[11], double (*M)[81], double (*h)[9])")


def lane(expr):
    expr = re.sub(r"\b([tu]\d+)\b", r"\1[l]", expr)
    expr = re.sub(r"\b(sc|qd)\[(\d+)\]", r"\1[l][\2]", expr)
    return re.sub(r"pow\(([^,()]+), 2\)", r"((\1)*(\1))", expr)


def lanes_source(w):
    src = (ROOT / "csrc/gen/dynamics_gen.c").read_text()
    def body_of(name):
        return re.search(r"void " + name + r"\([^)]*\)\n\{\n(.*?)\n\}", src, re.DOTALL).group(1)

    # the kernel is two since M9 and h9 were split: both, h9's temporaries renamed u<k>
    body = body_of("ucg_mass9") + "\n" + re.sub(r"\bt(\d+)\b", r"u\1", body_of("ucg_bias9"))
    out = [f"#define W {w}", '#include "internal.h"', "#include <math.h>", SIG + ";", SIG, "{"]
    for line in body.splitlines():
        line = line.strip()
        if m := re.match(r"const double ([tu]\d+) = (.*);", line):
            out.append(f"  double {m[1]}[W]; for (int l = 0; l < W; l++) {m[1]}[l] = "
                       f"{lane(m[2])};")
        elif m := re.match(r"(M|h)\[(\d+)\] = (.*);", line):
            out.append(f"  for (int l = 0; l < W; l++) {m[1]}[l][{m[2]}] = {lane(m[3])};")
    return "\n".join([*out, "}"]) + "\n"


def main():
    core = [str(ROOT / f) for f in ("csrc/gen/dynamics_gen.c", "csrc/dynamics.c",
                                    "csrc/model.c", "csrc/constraint.c", "csrc/lanes_scalar.c")]
    with tempfile.TemporaryDirectory() as tmp:
        for w in (4, 8):
            lanes = pathlib.Path(tmp) / f"lanes{w}.c"
            lanes.write_text(lanes_source(w))
            for label, flags in FLAGS.items():
                exe = pathlib.Path(tmp) / "bench"
                subprocess.run(["cc", "-std=c11", *flags, "-fno-math-errno", f"-DW={w}",
                                f"-I{ROOT / 'csrc'}", "-o", str(exe),
                                str(ROOT / "benchmarks/simd/bench_lanes.c"), str(lanes), *core,
                                "-lm"], check=True)
                res = subprocess.run([str(exe)], check=True, capture_output=True, text=True)
                print(f"{label:<22} {res.stdout.strip()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
