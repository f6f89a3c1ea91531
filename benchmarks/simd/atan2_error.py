"""Error of the core's atan2 (csrc/lane.h, the assembly's) against mpmath and its bits
against glibc's.

    python benchmarks/simd/atan2_error.py [n]     (needs a C compiler; mpmath for part 1)

Builds lane.h at one lane into a small shared library with a C loop beside it. Part 1: the
largest error in ulp of the exact value (mpmath, 200 bits) of ours and of glibc's on random
arguments. Part 2 (n arguments, default 10^7, half uniform in [-1, 1]^2, half of random
sign and magnitude 2^+-30, in C): how often our result differs from libm's; how often it
called libm (the exact value within UCL_ATAN2_TIE ulp of a rounding midpoint, or an edge
argument); and the largest distance of libm's result from our double-double value, in ulp:
below 1/2 + UCL_ATAN2_TIE, libm rounds as we do wherever we do not call it."""

import ctypes
import math
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]

SHIM = r"""
#define UCL_W 1
#define UCL_FN(name) ucl1_##name
#include "lane.h"
#include <stdint.h>

double ucu_atan2(double y, double x) { return ucl1_atan2(y, x); }

static uint64_t rs;
static double uni(void)
{
  rs ^= rs << 13, rs ^= rs >> 7, rs ^= rs << 17;
  return (double)(rs >> 11) * 0x1p-53;
}

/* out: mismatches, slow calls, worst |libm - (h + e)| / ulp(h) */
void compare(long n, uint64_t seed, double* out)
{
  long mis = 0, slow = 0;
  double worst = 0;
  rs = seed * 2654435761u + 88172645463325252ull;
  for (long i = 0; i < n; i++) {
    double y, x;
    if (i & 1) {
      y = 2 * uni() - 1, x = 2 * uni() - 1;
    } else {
      y = (uni() < 0.5 ? -1 : 1) * exp2(60 * uni() - 30);
      x = (uni() < 0.5 ? -1 : 1) * exp2(60 * uni() - 30);
    }
    double e;
    int64_t s;
    double h, g = atan2(y, x);
    ucl1_atan2_dd(1, &y, &x, &h, &e, &s);
    slow += s != 0;
    mis += ucl1_atan2(y, x) != g;
    if (h != 0 && isfinite(h)) {
      double ulp = nextafter(fabs(h), INFINITY) - fabs(h), d = fabs(((g - h) - e) / ulp);
      if (d > worst) worst = d;
    }
  }
  out[0] = (double)mis, out[1] = (double)slow / (double)n, out[2] = worst;
}
"""


def build():
    d = pathlib.Path(tempfile.mkdtemp())
    (d / "shim.c").write_text(SHIM)
    lib = d / "libatan2.so"
    subprocess.run(["cc", "-std=c11", "-O2", "-fno-math-errno", "-ffp-contract=off", "-shared",
                    "-fPIC", f"-I{ROOT / 'csrc'}", "-o", str(lib), str(d / "shim.c"), "-lm"],
                   check=True)
    f = ctypes.CDLL(str(lib))
    f.ucu_atan2.argtypes = [ctypes.c_double, ctypes.c_double]
    f.ucu_atan2.restype = ctypes.c_double
    f.compare.argtypes = [ctypes.c_long, ctypes.c_uint64, ctypes.POINTER(ctypes.c_double)]
    return f


def compare(lib, n, seed=1):
    out = (ctypes.c_double * 3)()
    lib.compare(n, seed, out)
    return {"mismatches": int(out[0]), "slow": out[1], "worst": out[2]}


def main(n=10 ** 7, samples=20000):
    import mpmath
    import numpy as np
    mpmath.mp.prec = 200
    lib = build()
    rng = np.random.default_rng(1)

    def ulps(got, y, x):
        ref = mpmath.atan2(mpmath.mpf(y), mpmath.mpf(x))
        return float(abs(mpmath.mpf(got) - ref) / math.ulp(float(ref)))

    print(f"max error in ulp of the exact value, {samples} random arguments per range:")
    for name, draw in (("uniform [-1, 1]^2", lambda: rng.uniform(-1, 1, 2)),
                       ("knee-like, |.| in [0.05, 0.5]", lambda: rng.choice([-1, 1], 2)
                        * rng.uniform(0.05, 0.5, 2)),
                       ("magnitudes 2^+-30", lambda: rng.choice([-1, 1], 2)
                        * 2.0 ** rng.uniform(-30, 30, 2))):
        ours = glibc = 0.0
        for _ in range(samples):
            y, x = draw()
            ours = max(ours, ulps(lib.ucu_atan2(y, x), y, x))
            glibc = max(glibc, ulps(math.atan2(y, x), y, x))
        print(f"  {name}: ours {ours:.4f}, glibc {glibc:.4f}")
    r = compare(lib, n)
    print(f"{n} arguments in C: {r['mismatches']} results differ from libm's; libm called "
          f"for {100 * r['slow']:.2f} %; libm within {r['worst']:.6f} ulp of our "
          f"double-double value")


if __name__ == "__main__":
    main(int(float(sys.argv[1])) if len(sys.argv) > 1 else 10 ** 7)
