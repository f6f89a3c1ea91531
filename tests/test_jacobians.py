"""Exact step Jacobians (csrc/jacobian.c): against complex-step differentiation of an
independent complex NumPy step (tests/step_reference.py), against central differences of
`Model.step`, bit-identical end states, the batch, and bad input."""

import numpy as np
import pytest

import unicycle
from unicycle.linearize import full_state, reduced_state

pytest.importorskip("sympy")
from step_reference import StepReference, complex_step_jacobians  # noqa: E402

M = unicycle.Model()
NU = {"pattern1": 3, "pattern2": 4, "all": 6}


@pytest.fixture(scope="module")
def ref():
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


@pytest.mark.parametrize("dt", [1e-3, 1e-2])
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
