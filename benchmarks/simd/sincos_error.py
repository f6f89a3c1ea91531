"""Error of the core's sin/cos (csrc/lane.h) against mpmath, next to glibc's.

    python benchmarks/simd/sincos_error.py      (needs mpmath and a C compiler)

Builds csrc/lanes_scalar.c as a small shared library, then measures the largest error in
ulp of the exact value on random arguments over the ranges the model meets (the wheel
angle psi grows without bound: up to 1e6 rad, where the polynomial hands over to libm),
and at the doubles nearest to multiples of pi/2, where the reduced argument is tiny."""

import ctypes
import math
import pathlib
import subprocess
import sys
import tempfile

import mpmath
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]


def build():
    lib = pathlib.Path(tempfile.mkdtemp()) / "libsincos.so"
    subprocess.run(["cc", "-std=c11", "-O2", "-fno-math-errno", "-ffp-contract=off", "-shared",
                    "-fPIC", f"-I{ROOT / 'csrc'}", "-o", str(lib),
                    str(ROOT / "csrc/lanes_scalar.c"), "-lm"], check=True)
    f = ctypes.CDLL(str(lib)).ucu_sincos
    f.argtypes = [ctypes.c_double, ctypes.POINTER(ctypes.c_double),
                  ctypes.POINTER(ctypes.c_double)]
    return f


def ulps(got, x, fn):
    ref = fn(mpmath.mpf(x))
    return float(abs(mpmath.mpf(got) - ref) / math.ulp(float(ref)))


def main(samples=20000):
    mpmath.mp.prec = 200
    f = build()
    s, c = ctypes.c_double(), ctypes.c_double()
    rng = np.random.default_rng(1)
    print(f"max error in ulp of the exact value, {samples} random arguments per range:")
    for lo, hi in ((0, math.pi / 4), (-10, 10), (-1e3, 1e3), (-1e6, 1e6)):
        worst = [0.0] * 4
        for x in rng.uniform(lo, hi, samples):
            f(x, ctypes.byref(s), ctypes.byref(c))
            e = (ulps(s.value, x, mpmath.sin), ulps(c.value, x, mpmath.cos),
                 ulps(math.sin(x), x, mpmath.sin), ulps(math.cos(x), x, mpmath.cos))
            worst = [max(a, b) for a, b in zip(worst, e)]
        print(f"  [{lo:g}, {hi:g}]: ours sin {worst[0]:.2f}, cos {worst[1]:.2f}; "
              f"glibc sin {worst[2]:.2f}, cos {worst[3]:.2f}")
    ks = np.unique(np.concatenate([np.arange(1, 2000), rng.integers(1, 630000, 3000)]))
    worst = 0.0
    for k in ks:
        x = float(mpmath.mpf(int(k)) * mpmath.pi / 2)
        f(x, ctypes.byref(s), ctypes.byref(c))
        worst = max(worst, ulps(s.value, x, mpmath.sin), ulps(c.value, x, mpmath.cos))
    print(f"  nearest doubles to k pi/2 ({len(ks)} k up to 6.3e5): ours {worst:.2f}")


if __name__ == "__main__":
    sys.exit(main())
