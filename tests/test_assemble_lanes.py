"""The assembly in SIMD lanes (csrc/lanes/assemble.inl): the 22-state from free coordinates,
W envs at a time in the batch and the differentiable step, one env at a time in
Model.assemble / Model.full_state, one source. Every path gives the same bits, the loops
close to machine precision, and a poisoned env in any lane position touches no other."""

import importlib.util
import math
import platform
import shutil

import numpy as np
import pytest
from conftest import ROOT
from isa_support import run_per_isa_once

import unicycle

SCRIPT = r"""
import hashlib, json
import numpy as np
import unicycle
from unicycle import _diffstep

def h(*a):
    return hashlib.sha256(b"".join(np.ascontiguousarray(x).tobytes() for x in a)).hexdigest()

rng = np.random.default_rng(5)
n = 37                                     # not a multiple of any lane width
params = {"m_b": 3.5 * (1 + 0.2 * rng.random(n)), "e3": 0.1 + 0.04 * rng.random(n)}
s = rng.normal(0, 1, (n, 12)) * [3, 3, 5, 0.5, 0.3, 0.3, 4, 30, 2, 2, 3, 5]
u = rng.normal(0, 1, (n, 4))
out = {"isa": unicycle.build_info()["isa"]}
b = unicycle.Batch(n, params=params)
x = b.assemble(None, np.ascontiguousarray(s[:, 2:]))
out["assemble"] = h(x)
out["model_equal"] = all(
    unicycle.Model(b.params_of(i)).full_state(s[i, 2:]).tobytes() == x[i].tobytes()
    for i in range(n))
clean, st = _diffstep.step(s, u, params=params)
out["step"] = h(clean, st)
out["clean_status"] = st.tolist()
# a NaN or an infinity in each lane position of a group (and in x0, a rate, an angle)
bad = {}
for p in range(9):
    for col, val in ((2 + p % 5, np.nan), (0, np.inf), (7 + p % 5, np.nan)):
        sp = s.copy()
        sp[p, col] = val
        got, stp = _diffstep.step(sp, u, params=params)
        keep = np.arange(n) != p
        bad[f"{p}/{col}"] = [int(stp[p]), bool(np.isnan(got[p]).all()),
                             got[keep].tobytes() == clean[keep].tobytes()
                             and bool((stp[keep] == st[keep]).all())]
out["poisoned"] = bad
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory, worker_id):
    return run_per_isa_once(tmp_path_factory, worker_id, "assemble_lanes_runs", SCRIPT)


def test_every_path_assembles_the_same_bits_as_model_full_state(runs):
    ref = runs["scalar"]
    assert ref["model_equal"]                 # Model.full_state: the one-lane instance
    assert ref["clean_status"] == [0] * 37
    for isa, r in runs.items():
        assert r["isa"] == isa
        for key in ("assemble", "step", "model_equal"):
            assert r[key] == ref[key], f"{isa} differs from scalar in {key}"


def test_a_poisoned_env_in_any_lane_position_is_isolated(runs):
    for isa, r in runs.items():
        for where, (status, nan_row, others_equal) in r["poisoned"].items():
            assert status == 1, (isa, where)  # UC_ERR_NONFINITE
            assert nan_row and others_equal, (isa, where)


def test_assembled_states_close_the_loops_to_machine_precision():
    rng = np.random.default_rng(6)
    n = 400                                   # large tilt, any crank angle, high rates
    f = rng.uniform(-1, 1, (n, 10)) * [np.pi, np.pi, 1.2, 1.2, np.pi, 60, 5, 5, 5, 20]
    b = unicycle.Batch(n)
    x = b.assemble(None, f)
    m = unicycle.Model()
    loop, vel = 0.0, 0.0
    for r in x:
        c, cd = m.residuals(r[:11], r[11:])[:2]
        loop = max(loop, np.abs(c).max())
        vel = max(vel, np.abs(cd).max() / (1 + np.abs(r[11:]).max()))
    # sums of terms of ~0.4 m (1 ulp of 0.4 is 5.6e-17; measured 4.7e-16), rates relative
    # to their size (measured 1.7e-16)
    assert loop < 1e-15 and vel < 1e-15, (loop, vel)
    assert np.array_equal(x[:, [2, 3, 4, 5, 10]], f[:, :5])   # psi, alpha, gamma, beta, eta


def _atan2_error():
    spec = importlib.util.spec_from_file_location("atan2_error",
                                                  ROOT / "benchmarks/simd/atan2_error.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="the claim is glibc's bits")
def test_lane_atan2_gives_glibcs_bits():
    mod = _atan2_error()
    lib = mod.build()
    # 10^6 random arguments (uniform and over 2^+-30), in C: every result libm's bits
    res = mod.compare(lib, 10 ** 6, seed=3)
    assert res["mismatches"] == 0, res
    assert 0.05 < res["slow"] < 0.15, res      # libm called near ties only (2 x 0.05 ulp)
    assert res["worst"] < 0.5 + 0.05 - 0.01, res  # glibc within the tie band of ours
    # the edges: zeros of both signs, infinities, NaN, tiny and huge, exact ratios
    vals = [0.0, -0.0, 1.0, -1.0, 0.5, 3.0, 1e-310, -1e-300, 1e300, -1e300, np.inf, -np.inf,
            np.nan, 0.125, 7.0 / 8, 2.0 ** -401, 2.0 ** 401]
    f = lib.ucu_atan2
    for y in vals:
        for x in vals:
            got, want = f(y, x), math.atan2(y, x)
            assert np.array_equal(np.float64(got), want, equal_nan=True) and \
                np.signbit(got) == np.signbit(want), (y, x, got, want)
