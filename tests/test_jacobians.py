"""Exact step Jacobians (csrc/jacobian.c): against complex-step differentiation of an
independent complex NumPy step (tests/step_reference.py), against central differences of
`Model.step`, bit-identical end states, the batch, and bad input."""

import numpy as np
import pytest
from step_reference import StepReference, complex_step_jacobians

import unicycle
from unicycle.linearize import full_state, reduced_state

M = unicycle.Model()
NU = {"pattern1": 3, "pattern2": 4, "all": 6}


@pytest.fixture(scope="module")
def ref():
    """The complex-step reference: its equations are the sympy derivation's, so the tests
    that use it (and only those) need sympy."""
    pytest.importorskip("sympy")
    return StepReference(M.params)


def random_states(n, seed):
    """n random consistent states (tilts within +-0.4 rad, lively rates) and torques."""
    rng = np.random.default_rng(seed)
    z = np.column_stack([
        rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-0.4, 0.4, n), rng.uniform(-0.4, 0.4, n), rng.uniform(-np.pi, np.pi, n),
        rng.normal(0, 1, (n, 5)) * [5, 1, 1, 1, 2]])
    return np.stack([full_state(M, zi) for zi in z]), rng


def relative_errors(A, B, P, A0, B0, P0):
    """Worst over states of max|error| / max|reference| for B and P, and for A relative to
    its part beyond the identity (A = I + O(dt)): what the step changes."""
    eye = np.eye(10)
    ea = np.max(np.abs(A - A0), axis=(1, 2)) / np.max(np.abs(A0 - eye), axis=(1, 2))
    eb = np.max(np.abs(B - B0), axis=(1, 2)) / np.max(np.abs(B0), axis=(1, 2))
    ep = np.max(np.abs(P - P0), axis=(1, 2)) / np.max(np.abs(P0), axis=(1, 2))
    return ea.max(), eb.max(), ep.max()


def c_jacobians(X, U, dt, actuation="pattern2", substeps=1):
    out = [M.step_jacobians(x[:11], x[11:], u, dt, actuation, substeps, full=True)
           for x, u in zip(X, U)]
    return [np.stack(v) for v in zip(*out)]


# dt = 1e-3: ten times the NumPy reference's complex-step substeps (45 s here, several
# times that under ASan, for the same C calls as dt = 1e-2): slow, left out of make sanitize
@pytest.mark.parametrize("dt", [pytest.param(1e-3, marks=pytest.mark.slow), 1e-2])
def test_step_jacobians_match_complex_step(ref, dt):
    """200 random consistent states, PATTERN 2: <= 1e-9 relative to complex step."""
    X, rng = random_states(200, seed=int(dt * 1e4))
    U = rng.normal(0, 2, (200, 4))
    A0, B0, P0, _ = complex_step_jacobians(ref, X, M.actuate, U, dt)
    A, B, P, _, _ = c_jacobians(X, U, dt)
    ea, eb, ep = relative_errors(A, B, P, A0, B0, P0)
    assert ea <= 1e-9 and eb <= 1e-9 and ep <= 1e-9, (ea, eb, ep)
    # the reference is not trivially close: its Jacobian moves with the state
    assert np.std(B0[:, 8, 0]) > 0.1 * np.abs(B0[:, 8, 0]).mean()


@pytest.mark.parametrize("actuation", ["pattern1", "all"])
@pytest.mark.parametrize("substeps", [1, 3])
def test_patterns_and_substeps_match_complex_step(ref, actuation, substeps):
    X, rng = random_states(30, seed=substeps)
    U = rng.normal(0, 2, (30, NU[actuation]))
    dt = 1e-2
    A0, B0, P0, _ = complex_step_jacobians(
        ref, X, lambda u: M.actuate(u, actuation), U, dt, substeps)
    A, B, P, _, _ = c_jacobians(X, U, dt, actuation, substeps)
    assert max(relative_errors(A, B, P, A0, B0, P0)) <= 1e-9


def test_central_differences_of_model_step():
    """The Jacobian is the derivative of Model.step's own map (h = 1e-6: FD error ~1e-9)."""
    X, rng = random_states(5, seed=7)
    h, dt = 1e-6, 1e-2
    for x in X:
        u = rng.normal(0, 2, 4)
        A, B = M.step_jacobians(x[:11], x[11:], u, dt, substeps=2)
        z = reduced_state(x)

        def F(zz, uu):
            xx = full_state(M, zz)
            q, qd = M.step(xx[:11], xx[11:], M.actuate(uu), dt, substeps=2)
            return reduced_state(np.concatenate([q, qd]))

        Afd = np.column_stack([(F(z + h * e, u) - F(z - h * e, u)) / (2 * h) for e in np.eye(10)])
        Bfd = np.column_stack([(F(z, u + h * e) - F(z, u - h * e)) / (2 * h) for e in np.eye(4)])
        assert np.max(np.abs(A - Afd)) <= 1e-7 * np.max(np.abs(A - np.eye(10)))
        assert np.max(np.abs(B - Bfd)) <= 1e-6 * np.max(np.abs(B))


def test_end_state_is_model_step_bit_for_bit():
    X, rng = random_states(50, seed=3)
    for i, x in enumerate(X):
        u, dt, sub = rng.normal(0, 2, 4), [1e-3, 1e-2, 0.02][i % 3], 1 + i % 3
        _, _, _, q, qd = M.step_jacobians(x[:11], x[11:], u, dt, substeps=sub, full=True)
        q1, qd1 = M.step(x[:11], x[11:], M.actuate(u), dt, substeps=sub)
        assert np.array_equal(q, q1) and np.array_equal(qd, qd1)


def test_acceleration_jacobians_are_the_step_limit():
    """dz+/dz = I + dt [[0, I], [Az]] + O(dt^2): the two exact derivatives agree."""
    X, rng = random_states(5, seed=11)
    dt = 1e-7
    for x in X:
        u = rng.normal(0, 2, 4)
        Az, Bu = M.acceleration_jacobians(x[:11], x[11:], u)
        A, B = M.step_jacobians(x[:11], x[11:], u, dt)
        scale = np.abs(Az).max()
        assert np.max(np.abs((A[5:] - np.eye(10)[5:]) / dt - Az)) <= 1e-5 * scale
        assert np.max(np.abs(B[5:] / dt - Bu)) <= 1e-5 * np.abs(Bu).max()


def test_batch_matches_model_and_isolates_a_bad_env():
    X, rng = random_states(40, seed=5)
    U = rng.normal(0, 2, (40, 4))
    b = unicycle.Batch(40, dt=1e-2, substeps=2, threads=2)
    b.state[:] = X
    b.state[7, 13] = np.nan  # env 7's psi' is NaN
    A, B, P, xn, status = b.step_jacobians(U, full=True)
    assert unicycle.batch.STATUS[status[7]] == "nonfinite"
    assert np.count_nonzero(status) == 1
    for i in (0, 6, 8, 39):
        Ai, Bi, Pi, q, qd = M.step_jacobians(X[i, :11], X[i, 11:], U[i], 1e-2, substeps=2,
                                             full=True)
        assert np.array_equal(A[i], Ai) and np.array_equal(B[i], Bi) and np.array_equal(P[i], Pi)
        assert np.array_equal(xn[i], np.concatenate([q, qd]))
    one = unicycle.Batch(40, dt=1e-2, substeps=2, threads=1)
    one.state[:] = b.state
    A1, B1, s1 = one.step_jacobians(U)
    assert np.array_equal(A1, A) and np.array_equal(B1, B) and np.array_equal(s1, status)
    assert np.isnan(b.state[7, 13]) and np.array_equal(b.state[0], X[0])  # batch unchanged


@pytest.mark.parametrize("kwargs, exc, words", [
    (dict(dt=0.0), ValueError, "dt"),
    (dict(dt=-1e-3), ValueError, "dt"),
    (dict(dt=float("nan")), ValueError, "dt"),
    (dict(dt="0.01"), TypeError, "dt"),
    (dict(substeps=0), ValueError, "substeps"),
    (dict(substeps=1.5), TypeError, "substeps"),
    (dict(u=[1.0, 2.0]), ValueError, "u"),
    (dict(u=[0.0, np.nan, 0.0, 0.0]), ValueError, "u"),
    (dict(q=np.zeros(10)), ValueError, "q"),
    (dict(qd=np.full(11, np.inf)), ValueError, "qd"),
    (dict(actuation="pattern3"), ValueError, "actuation"),
])
def test_bad_input_is_refused_by_name(kwargs, exc, words):
    x = full_state(M, np.zeros(10))
    args = dict(q=x[:11], qd=x[11:], u=np.zeros(4), dt=1e-2)
    args.update(kwargs)
    with pytest.raises(exc, match=words):
        M.step_jacobians(**args)


def test_batch_bad_torques_are_refused():
    b = unicycle.Batch(3)
    with pytest.raises(ValueError, match="u"):
        b.step_jacobians(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="u"):
        b.step_jacobians(np.full((3, 4), np.nan))


def test_acceleration_jacobians_match_complex_step(ref):
    X, rng = random_states(20, seed=13)
    U = rng.normal(0, 2, (20, 4))
    h, free = 1e-30, [2, 3, 4, 5, 10]
    for x, u in zip(X, U):
        Az, Bu = M.acceleration_jacobians(x[:11], x[11:], u)
        z = reduced_state(x)
        cols = []
        for j in range(14):
            zj, uj = z.astype(complex), u.astype(complex)
            if j < 10:
                zj[j] += 1j * h
            else:
                uj[j - 10] += 1j * h
            xs = ref.full_state(zj[None], x[None, :11])
            Q = M.actuate(uj.real) + 1j * M.actuate(uj.imag / h) * h
            qdd = ref.accelerations(xs[:, :11], xs[:, 11:], Q[None])[0]
            cols.append(qdd[free].imag / h)
        J0 = np.column_stack(cols)
        assert np.max(np.abs(np.hstack([Az, Bu]) - J0)) <= 1e-9 * np.max(np.abs(J0))


ISA_SCRIPT = r"""
import hashlib, json
import numpy as np
import unicycle

def run(n, threads, poison=None, actuation="pattern2", nu=4, params=True):
    rng = np.random.default_rng(11)
    kw = {"params": {"m_b": 3.5 * (1 + 0.2 * rng.random(n)), "e5": 0.33 + 0.02 * rng.random(n)}} \
        if params else {}
    b = unicycle.Batch(n, dt=1e-2, substeps=2, threads=threads, actuation=actuation, **kw)
    f = rng.normal(0, 1, (n, 10)) * [0.8, 0.3, 0.05, 0.05, 1, 2, 1, 0.5, 0.5, 2]
    b.reset(None, b.assemble(None, f))
    u = rng.normal(0, 2, (n, nu))
    if poison is not None:
        b.state[poison, 14] = np.nan       # env `poison`: a NaN rate
        u[(poison + 1) % n] = 1e300        # the next env: torques that break its solve
    return b.step_jacobians(u, full=True)

def digest(res):
    return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in res)).hexdigest()

out = {}
# 21: groups of 8 and 4 with remainders of 5 and 1; 2 threads split them unevenly
for n in (1, 21):
    for threads in (1, 2):
        out[f"{n}/{threads}"] = digest(run(n, threads))
out["all"] = digest(run(21, 1, actuation="all", nu=6))
clean = run(21, 1)
poisoned = {}
for p in (0, 5, 12, 20):  # first, middle, last lane of a group, the remainder
    A, B, P, xn, st = run(21, 2, poison=p)
    keep = np.ones(21, bool)
    keep[[p, (p + 1) % 21]] = False
    poisoned[p] = [st.tolist(), all(np.array_equal(a[keep], c[keep]) for a, c in
                                    zip((A, B, P, xn, st), clean))]
out["poison"] = poisoned
m = unicycle.Model()
b = unicycle.Batch(21, dt=1e-2, substeps=2)
rng = np.random.default_rng(11)
f = rng.normal(0, 1, (21, 10)) * [0.8, 0.3, 0.05, 0.05, 1, 2, 1, 0.5, 0.5, 2]
b.reset(None, b.assemble(None, f))
u = rng.normal(0, 2, (21, 4))
A, B, P, xn, st = b.step_jacobians(u, full=True)
same = True
for i in range(21):
    x = b.state[i]
    Ai, Bi, Pi, q, qd = m.step_jacobians(x[:11], x[11:], u[i], 1e-2, substeps=2, full=True)
    xs = m.step(x[:11], x[11:], unicycle._core.actuate(1, u[i]), 1e-2, substeps=2)
    xi = np.concatenate([q, qd]).tobytes()
    same &= (Ai.tobytes() == A[i].tobytes() and Bi.tobytes() == B[i].tobytes()
             and Pi.tobytes() == P[i].tobytes() and xn[i].tobytes() == xi
             and np.concatenate(xs).tobytes() == xi)
out["batch_is_model"] = bool(same)
out["isa"] = unicycle.build_info()["isa"]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def isa_runs():
    import json
    import os
    import subprocess
    import sys
    runs = {}
    for isa in unicycle.build_info()["available"]:
        env = dict(os.environ, UNICYCLE_ISA=isa)
        res = subprocess.run([sys.executable, "-c", ISA_SCRIPT], env=env, capture_output=True,
                             text=True, check=True)
        runs[isa] = json.loads(res.stdout)
    return runs


def test_every_isa_gives_the_same_jacobian_bits(isa_runs):
    """The Jacobian lanes (csrc/lanes/jacobian.inl at 1, 4 and 8 lanes): A, B, P, x_next and
    status of n = 1 and 21 envs with per-env parameters, 1 and 2 threads, PATTERN 2 and all
    six torques, one set of bits for every path; each env's Jacobians and end state are
    Model.step_jacobians' and Model.step's bit for bit."""
    ref = isa_runs["scalar"]
    for isa, r in isa_runs.items():
        assert r["isa"] == isa
        assert r["batch_is_model"], isa
        for key in ref:
            if key not in ("isa", "poison"):
                assert r[key] == ref[key], f"{isa} differs from scalar in {key}"
        assert r["21/1"] == r["21/2"], isa


def test_a_nan_env_leaves_the_other_lanes_jacobians_bit_identical(isa_runs):
    """A NaN rate in env p and solve-breaking torques in env p + 1, at every lane position:
    those two fail (UC_ERR_NONFINITE for the NaN), every other env's outputs are the clean
    run's to the bit."""
    for isa, r in isa_runs.items():
        for p, (status, others_equal) in r["poison"].items():
            p = int(p)
            assert status[p] == 1, (isa, p, status)
            assert status[(p + 1) % 21] != 0, (isa, p, status)
            assert sum(s != 0 for s in status) == 2, (isa, p, status)
            assert others_equal, (isa, p)
