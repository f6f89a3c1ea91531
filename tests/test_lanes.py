"""The batch's SIMD lanes (csrc/lanes/step.inl): every path gives the bits of Model.step.

Each ISA this machine has is forced in a subprocess (UNICYCLE_ISA); the runs step the same
batch (per-env parameters, n not a multiple of any lane width, resets, a NaN env, an env
that fails its solve) and print the bytes of states, statuses and times."""

import os
import platform
import subprocess
import sys

import numpy as np
import pytest
from isa_support import ISAS, run_per_isa_once

import unicycle
from unicycle import Model

SCRIPT = r"""
import hashlib, json, sys
import numpy as np
import unicycle

def run(n, threads, poison, params=True, steps=40):
    rng = np.random.default_rng(7)
    kw = {"params": {"m_b": 3.5 * (1 + 0.2 * rng.random(n)), "e5": 0.33 + 0.02 * rng.random(n)}} \
        if params else {}
    b = unicycle.Batch(n, dt=1e-3, substeps=2, threads=threads, **kw)
    f = rng.normal(0, 1, (n, 10)) * [0.8, 0.3, 0.05, 0.05, 1, 2, 1, 0.5, 0.5, 2]
    b.reset(None, b.assemble(None, f))
    u = rng.normal(0, 0.3, (steps, n, 4))
    for k in range(steps):
        mask = np.zeros(n, bool)
        if k == 25:
            mask[[min(3, n - 1), n - 1]] = True
        if poison and k == 10:
            b.state[poison, 14] = np.nan   # env `poison`: a NaN rate
        if poison and k == 12:
            u[k, poison + 1] = 1e300       # the next env: torques that break its solve
        b.step(u[k], reset_mask=mask)
    return b

out = {}
# 517: two workers on every path (at least 32 lane groups each), a remainder group of 5
for n in (1, 5, 37, 517):
    for threads in (1, 2):
        b = run(n, threads, 0)
        out[f"{n}/{threads}"] = hashlib.sha256(b.state.tobytes() + b.status.tobytes()
                                               + b.time.tobytes()).hexdigest()
b = run(37, 2, 13)
clean = run(37, 2, 0)
out["poison_status"] = b.status.tolist()
keep = np.ones(37, bool)
keep[[13, 14]] = False
out["poison_others_equal"] = bool(
    (b.state[keep].tobytes() == clean.state[keep].tobytes())
    and (b.status[keep] == clean.status[keep]).all() and (b.time[keep] == clean.time[keep]).all())
out["poison_state_kept_finite"] = bool(np.isfinite(b.state[14]).all())
out["shared_vs_per_env"] = hashlib.sha256(run(9, 1, 0, params=False).state.tobytes()).hexdigest()
out["isa"] = unicycle.build_info()["isa"]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory, worker_id):
    return run_per_isa_once(tmp_path_factory, worker_id, "lanes_runs", SCRIPT)


def test_build_info_names_the_path_in_use():
    info = unicycle.build_info()
    assert info["isa"] in info["available"]
    assert info["lanes"] == {"scalar": 1, "neon": 2, "avx2": 4, "avx512": 8}[info["isa"]]
    assert "scalar" in info["available"]
    assert ("neon" in info["available"]) == (platform.machine().lower() in ("aarch64", "arm64"))


def test_a_path_this_machine_lacks_falls_back_and_says_so():
    """UNICYCLE_ISA naming a path this build or CPU does not have (NEON on x86-64, AVX-512
    on aarch64, a typo): the widest path is used and one line on stderr says so."""
    missing = next(i for i in ("neon", "avx512", "avx2") if i not in ISAS)
    for want in (missing, "avx-512"):
        env = dict(os.environ, UNICYCLE_ISA=want)
        res = subprocess.run([sys.executable, "-c", "import unicycle; "
                              "print(unicycle.build_info()['isa'])"],
                             env=env, capture_output=True, text=True, check=True)
        assert res.stdout.strip() == ISAS[-1]  # the widest: "available" runs narrow to wide
        assert f"UNICYCLE_ISA={want} is not a path of this build and CPU; using {ISAS[-1]}" \
            in res.stderr


def test_each_forced_isa_is_used(runs):
    for isa, r in runs.items():
        assert r["isa"] == isa


def test_every_isa_gives_the_same_bits(runs):
    """States, statuses and times at n = 1, 5, 37 (remainder groups of 4 and 8 lanes), 1 and
    2 threads, per-env parameters, resets: one set of bits for scalar, avx2 and avx512."""
    ref = runs["scalar"]
    for isa, r in runs.items():
        for key in ref:
            if key != "isa":
                assert r[key] == ref[key], f"{isa} differs from scalar in {key}"


def test_threads_do_not_change_the_bits(runs):
    for r in runs.values():
        for n in (1, 5, 37, 517):
            assert r[f"{n}/1"] == r[f"{n}/2"]


def test_a_nan_lane_and_a_failed_lane_leave_the_others_bit_identical(runs):
    for isa, r in runs.items():
        st = r["poison_status"]
        assert st[13] == 1, (isa, st)          # UC_ERR_NONFINITE: the NaN rate
        assert st[14] != 0, (isa, st)          # the 1e300 torques fail its step
        assert r["poison_others_equal"], isa   # every other env, in and out of their groups
        assert r["poison_state_kept_finite"], isa  # a failed step leaves the state as it was


def test_batch_equals_model_step_env_by_env():
    """Per-env parameters, the default (widest) path: each env of the batch is Model.step with
    its own parameters, bit for bit, whichever lane of which group it sits in."""
    n = 11
    rng = np.random.default_rng(3)
    b = unicycle.Batch(n, params={"m_t": 2.0 + rng.random(n)}, dt=1e-3, substeps=1, threads=1)
    f = rng.normal(0, 1, (n, 10)) * [0.8, 0.3, 0.05, 0.05, 1, 2, 1, 0.5, 0.5, 2]
    b.reset(None, b.assemble(None, f))
    x = b.state.copy()
    u = rng.normal(0, 0.3, (n, 4))
    for _ in range(5):
        b.step(u)
    for i in range(n):
        m = Model(b.params_of(i))
        q, qd = x[i, :11], x[i, 11:]
        Q = unicycle._core.actuate(1, u[i])
        for _ in range(5):
            q, qd = m.step(q, qd, Q, 1e-3)
        assert np.concatenate([q, qd]).tobytes() == b.state[i].tobytes(), i


def test_lane_code_is_generated_not_edited():
    """lanes_gen.h comes from derive.py (tests/test_generated.py regenerates it); its kernels
    print pow(x, 2) as x*x and nothing else as pow."""
    from conftest import ROOT
    text = (ROOT / "csrc/gen/lanes_gen.h").read_text()
    code = text[text.index("static inline"):]
    assert "Generated by csrc/gen/derive.py" in text and "pow(" not in code
    assert code.count("static inline void UCL_FN(") == 5  # mass9, bias9, loop, its Jacobian, bias
