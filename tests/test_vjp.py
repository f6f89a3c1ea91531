"""Reverse mode of the control step (csrc/lanes/vjp.inl, vjp.c; docs/gradients.md): the C
VJP equals the transposed forward-mode step Jacobians, its end state is the step's, every
SIMD path and thread count gives the same bits, and a failing env touches no other."""

import json
import zlib

import numpy as np
import pytest
from isa_support import run_per_isa_once

import unicycle
from unicycle.linearize import DIFF_STATES, diff_state


def jacobian_12(A, B, P):
    """The (12, 12 + nu) Jacobian of s+ = (x0+, y0+, z+) in (s, u) from step_jacobians."""
    nu = B.shape[-1]
    J = np.zeros(A.shape[:-2] + (12, 12 + nu))
    J[..., 0, 0] = J[..., 1, 1] = 1.0
    J[..., :2, 2:] = P
    J[..., 2:, 2:12] = A
    J[..., 2:, 12:] = B
    return J


def random_batch(rng, n, actuation, substeps, dt=0.01, wild=False):
    """n envs at random states: moderate ones, and with `wild` large tilt (roll to 1.2 rad,
    pitch to 1 rad) and high wheel speed (to 60 rad/s, 3 m/s) and rates."""
    b = unicycle.Batch(n, dt=dt, substeps=substeps, actuation=actuation)
    f = rng.normal(0, 1, (n, 10)) * [1.0, 0.5, 0.1, 0.1, 1, 3, 1, 0.5, 0.5, 3]
    f[:, 0] = rng.uniform(-np.pi, np.pi, n)
    if wild:
        f[:, 2] = rng.uniform(-1.2, 1.2, n)
        f[:, 3] = rng.uniform(-1.0, 1.0, n)
        f[:, 5] = rng.uniform(-60, 60, n)
        f[:, 6:] = rng.normal(0, 3, (n, 4))
    x = b.assemble(None, f)
    x[:, :2] = rng.normal(0, 5, (n, 2))
    b.reset(None, x)
    u = rng.normal(0, 3, (n, len(unicycle.ACTUATORS[actuation])))
    return b, u


@pytest.mark.parametrize("actuation, substeps, wild", [
    ("pattern2", 1, False), ("pattern2", 1, True), ("pattern2", 3, True),
    ("pattern1", 2, True), ("all", 1, True), ("pattern2", 40, False)])
def test_vjp_is_the_transposed_step_jacobian(actuation, substeps, wild):
    """>= 200 random states per case (large tilt and high wheel speed with `wild`; 40
    substeps run the checkpointed recomputation): gs, gu = J^T g to 1e-12 relative (the
    max-norm of the error over the max-norm of J^T g, per env), and x_next is the step's."""
    rng = np.random.default_rng(zlib.crc32(f"{actuation}{substeps}{wild}".encode()))
    n = 64 if substeps == 40 else 240
    b, u = random_batch(rng, n, actuation, substeps, wild=wild)
    g = rng.normal(0, 1, (n, 12))
    A, B, P, xn, st = b.step_jacobians(u, full=True)
    gs, gu, xv, sv = b.step_vjp(u, g, full=True)
    ok = st == 0
    assert ok.sum() >= 0.9 * n, np.bincount(st)
    assert np.array_equal(sv, st)
    want = np.einsum("nij,ni->nj", jacobian_12(A, B, P), g)[ok]
    got = np.hstack([gs, gu])[ok]
    rel = np.max(np.abs(got - want), axis=1) / np.max(np.abs(want), axis=1)
    assert rel.max() <= 1e-12, rel.max()
    print(f"{actuation} substeps={substeps} wild={wild}: {ok.sum()}/{n} envs, "
          f"max rel {rel.max():.2e}")
    assert np.array_equal(xv[ok], xn[ok])
    b.step(u)
    assert np.array_equal(b.state[ok], xn[ok])


def test_model_vjp_is_the_batch_one_and_names_the_state():
    rng = np.random.default_rng(5)
    b, u = random_batch(rng, 7, "pattern2", 2, wild=True)
    g = rng.normal(0, 1, (7, 12))
    gs, gu, st = b.step_vjp(u, g)
    m = unicycle.Model()
    for i in range(7):
        x = b.state[i]
        gsi, gui, xn = m.step_vjp(x[:11], x[11:], u[i], g[i], 0.01, substeps=2)
        assert gsi.tobytes() == gs[i].tobytes() and gui.tobytes() == gu[i].tobytes()
        q, qd = m.step(x[:11], x[11:], m.actuate(u[i]), 0.01, substeps=2)
        assert np.array_equal(xn, np.concatenate([q, qd]))
    assert DIFF_STATES == ("x0", "y0", "psi", "alpha", "gamma", "beta", "eta", "psi_dot",
                           "alpha_dot", "gamma_dot", "beta_dot", "eta_dot")
    assert diff_state(b.state).shape == (7, 12)


def test_vjp_bad_input_is_refused_by_name():
    b = unicycle.Batch(3)
    with pytest.raises(ValueError, match="g"):
        b.step_vjp(np.zeros((3, 4)), np.zeros((3, 11)))
    with pytest.raises(ValueError, match="u"):
        b.step_vjp(np.zeros((3, 3)), np.zeros((3, 12)))
    m = unicycle.Model()
    x = b.state[0]
    with pytest.raises(ValueError, match="g"):
        m.step_vjp(x[:11], x[11:], np.zeros(4), np.zeros(13), 0.01)


ISA_SCRIPT = r"""
import hashlib, json
import numpy as np
import unicycle

def run(n, threads, poison=None, actuation="pattern2", nu=4, substeps=2):
    rng = np.random.default_rng(11)
    b = unicycle.Batch(n, dt=1e-2, substeps=substeps, threads=threads, actuation=actuation,
                       params={"m_b": 3.5 * (1 + 0.2 * rng.random(n))})
    f = rng.normal(0, 1, (n, 10)) * [0.8, 0.3, 0.05, 0.05, 1, 2, 1, 0.5, 0.5, 2]
    b.reset(None, b.assemble(None, f))
    u = rng.normal(0, 2, (n, nu))
    g = rng.normal(0, 1, (n, 12))
    if poison is not None:
        b.state[poison, 14] = np.nan       # env `poison`: a NaN rate
        g[(poison + 1) % n, 3] = np.inf    # the next env: a non-finite cotangent
        u[(poison + 2) % n] = 1e300        # and the one after: torques that break its solve
    return b.step_vjp(u, g, full=True)

def digest(res):
    return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in res)).hexdigest()

out = {}
for n in (1, 21):
    for threads in (1, 2):
        out[f"{n}/{threads}"] = digest(run(n, threads))
out["all"] = digest(run(21, 1, actuation="all", nu=6))
out["sub20"] = digest(run(9, 2, substeps=20))
# the 12-state entry points of unicycle.torch / unicycle.jax (csrc/diffstep.c)
for threads in (1, 2):
    rng = np.random.default_rng(5)
    b = unicycle.Batch(21, dt=1e-2, threads=threads, tilt_limit=(np.inf, np.inf))
    s = np.hstack([rng.normal(0, 1, (21, 2)), rng.normal(0, 1, (21, 10)) * 0.2])
    s[7, 4] = np.nan
    u = rng.normal(0, 2, (21, 4))
    g = rng.normal(0, 1, (21, 12))
    out[f"diff/{threads}"] = digest(b._step_diff(s, u) + b._step_diff_vjp(s, u, g))
clean = run(21, 1)
poisoned = {}
for p in (0, 5, 12, 20):
    res = run(21, 2, poison=p)
    keep = np.ones(21, bool)
    keep[[p, (p + 1) % 21, (p + 2) % 21]] = False
    poisoned[p] = [res[-1].tolist(), all(np.array_equal(a[keep], c[keep])
                                         for a, c in zip(res, clean))]
out["poison"] = poisoned
out["isa"] = unicycle.build_info()["isa"]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def isa_runs(tmp_path_factory, worker_id):
    return run_per_isa_once(tmp_path_factory, worker_id, "vjp_isa_runs", ISA_SCRIPT)


def test_every_isa_and_thread_count_gives_the_same_vjp_bits(isa_runs):
    """gs, gu, x_next and status of 1 and 21 envs (per-env parameters), 1 and 2 threads,
    PATTERN 2 and all six torques, 20 substeps (checkpoints): one set of bits per path."""
    ref = isa_runs["scalar"]
    for isa, r in isa_runs.items():
        assert r["isa"] == isa
        for key in ref:
            if key not in ("isa", "poison"):
                assert r[key] == ref[key], f"{isa} differs from scalar in {key}"
        assert r["21/1"] == r["21/2"], isa
        assert r["diff/1"] == r["diff/2"], isa


def test_a_failing_env_leaves_the_other_lanes_vjp_bit_identical(isa_runs):
    for isa, r in isa_runs.items():
        for p, (status, others_equal) in r["poison"].items():
            p = int(p)
            assert status[p] == 1 and status[(p + 1) % 21] == 1, (isa, p, status)
            assert status[(p + 2) % 21] != 0, (isa, p, status)
            assert sum(s != 0 for s in status) == 3, (isa, p, status)
            assert others_equal, (isa, p)
    assert json.dumps(isa_runs["scalar"]["poison"]) == json.dumps(
        isa_runs[unicycle.build_info()["isa"]]["poison"])


def test_open_loops_are_refused_by_both_modes():
    """The derivatives are along the constraint manifold: at a state whose loops are open
    they would differ between the modes (the fuzz input tests/fuzz/corpus/vjp_open_loops),
    so both refuse it by name."""
    m = unicycle.Model()
    q = np.zeros(11)
    q[3] = 0.394  # the thighs and shanks at 0: the loops open by 0.55 m
    qd, u = np.zeros(11), np.zeros(4)
    with pytest.raises(ValueError, match=r"q: step_jacobians .* open by 0\.55"):
        m.step_jacobians(q, qd, u, 0.01)
    with pytest.raises(ValueError, match=r"q: step_vjp .* open by 0\.55"):
        m.step_vjp(q, qd, u, np.ones(12), 0.01)
    q = m.assemble(alpha=0.394)
    m.step_jacobians(q, qd, u, 0.01)
