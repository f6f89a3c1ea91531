"""Shared strategies and bookkeeping of the property-based tests (tests/test_properties_*.py).

`anything()` draws what a user might pass where an array is expected: arrays of any shape,
dtype, byte order, layout (strided, Fortran, read-only) and values (NaN, inf, huge, tiny),
and non-arrays (lists, strings, None, dicts). `acceptable()` is the oracle of what the
binding must accept: real numbers (int or float dtype), the right shape, finite.

`Tally` counts the inputs each property actually ran on; at the end of a module the
counts are printed (past pytest's capture) so the test output says how much was tried,
and each test asserts a floor, so a strategy that filters everything out fails.
"""

from __future__ import annotations

import collections
import math
import os
import warnings

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

#: The share of each property's inputs that runs: 1 unless UNICYCLE_PROPERTY_SHARE says
#: otherwise. scripts/sanitize.sh runs half under ASan + UBSan, where hypothesis' drawing and
#: shrinking (Python, every allocation through ASan's malloc) is most of a property's time:
#: every property and every kind of input still runs there, the full counts in `make test`.
SHARE = float(os.environ.get("UNICYCLE_PROPERTY_SHARE") or 1)


def examples(n):
    """n inputs times SHARE: a property's max_examples, and the floor its tally must reach."""
    return max(1, math.ceil(n * SHARE))


FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)
# values a physical state can take, and the ones that break numerics
NASTY = st.sampled_from([np.nan, np.inf, -np.inf, 1e308, -1e308, 1e200, 5e-324, -0.0, 1e-300,
                         np.pi / 2, -np.pi / 2])
MODERATE = st.floats(-10, 10, allow_nan=False)

REAL_DTYPES = st.sampled_from([np.float64, np.float32, np.float16, np.int64, np.int32, np.int8,
                               np.uint8, np.uint64, np.longdouble])
OTHER_DTYPES = st.sampled_from([np.bool_, np.complex128, np.complex64, object, "U3", "S2",
                                "datetime64[s]", "timedelta64[s]"])


@st.composite
def real_arrays(draw, shape):
    """Real arrays of the given shape with any real dtype, byte order and memory layout."""
    dtype = np.dtype(draw(REAL_DTYPES))
    if dtype.kind == "f":
        a = draw(hnp.arrays(np.float64, shape, elements=st.one_of(MODERATE, FLOATS, NASTY)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a = a.astype(dtype)
    else:
        a = draw(hnp.arrays(dtype, shape))
    if draw(st.booleans()) and dtype.itemsize > 1:
        a = a.astype(dtype.newbyteorder())
    return draw(layouts(a))


@st.composite
def layouts(draw, a):
    """The same values, laid out differently: strided views, Fortran order, read-only."""
    kind = draw(st.sampled_from(["c", "strided", "reversed", "fortran"]))
    if kind == "strided" and a.ndim >= 1:
        big = np.empty((a.shape[0] * 3,) + a.shape[1:], dtype=a.dtype)
        big[::3] = a
        a = big[::3]
    elif kind == "reversed" and a.ndim >= 1:
        a = a[::-1].copy()[::-1]
    elif kind == "fortran":
        a = np.asfortranarray(a)
    if draw(st.booleans()):
        a = a.view()
        a.setflags(write=False)
    return a


SHAPES = st.one_of(
    st.just((11,)),
    hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=12),
)


@st.composite
def anything(draw, n=11):
    """Where an (n,) float array is expected: mostly near misses, sometimes right."""
    which = draw(st.sampled_from(["right", "right", "real", "other_dtype", "list", "scalar",
                                  "none", "string", "dict", "nested"]))
    if which == "right":
        return draw(real_arrays((n,)))
    if which == "real":
        return draw(real_arrays(draw(st.one_of(st.just((n,)), st.just((n, 1)), SHAPES))))
    if which == "other_dtype":
        dt = draw(OTHER_DTYPES)
        return np.zeros(n, dtype=dt) if dt is not object else np.array([None] * n, dtype=object)
    if which == "list":
        return draw(st.lists(st.one_of(FLOATS, st.integers(-2**70, 2**70)), min_size=n - 1,
                             max_size=n + 1))
    if which == "scalar":
        return draw(st.one_of(FLOATS, st.integers()))
    if which == "none":
        return None
    if which == "string":
        return draw(st.text(max_size=12))
    if which == "dict":
        return {"q": np.zeros(n)}
    return [[0.0] * n]


def acceptable(x, n=11):
    """(True, float64 copy) when the binding must accept x as an (n,) real vector."""
    if isinstance(x, (str, bytes, dict)) or x is None:
        return False, None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a = np.asarray(x)
            if a.dtype.kind not in "iuf" or a.shape != (n,):
                return False, None
            f = a.astype(np.float64)
    except (TypeError, ValueError, OverflowError):
        return False, None
    if not np.all(np.isfinite(f)):
        return False, None
    return True, f


class Tally:
    """Inputs tried per property, printed at module teardown and checked against a floor."""

    def __init__(self):
        self.counts = collections.Counter()
        self.outcomes = collections.defaultdict(collections.Counter)

    def hit(self, name, outcome="ok"):
        self.counts[name] += 1
        self.outcomes[name][outcome] += 1

    def report(self, request, title):
        lines = [f"{title}: inputs tried per property"]
        total = 0
        for name, n in sorted(self.counts.items()):
            total += n
            kinds = ", ".join(f"{k} {v}" for k, v in sorted(self.outcomes[name].items()))
            lines.append(f"  {name:44s} {n:6d}  ({kinds})")
        lines.append(f"  {'total':44s} {total:6d}")
        capman = request.config.pluginmanager.getplugin("capturemanager")
        if capman is not None:
            with capman.global_and_fixture_disabled():
                print("\n" + "\n".join(lines))
        else:
            print("\n".join(lines))
