"""Linearization about upright, controllability, LQR."""

import numpy as np
import pytest

import unicycle
from unicycle import linearize as L
from unicycle import simulate

M = unicycle.Model()


@pytest.fixture(scope="module")
def rest():
    z0, u0 = L.equilibrium(M, "pattern2")
    return L.linearize(M, "pattern2", z0, u0)


def test_equilibrium_balances(rest):
    x = rest.x0
    qdd, _ = M.accelerations(x[:11], x[11:], M.actuate(rest.u0, "pattern2"))
    assert np.max(np.abs(qdd)) < 1e-10
    assert -0.2 < rest.z0[3] < -0.05   # leans back: the legs' mass is ahead of the axle
    z = L.unforced_equilibrium(M)
    assert np.max(np.abs(L.dynamics(M, z, np.zeros(6), "all"))) < 1e-10


def test_jacobians_are_converged(rest):
    coarse = L.linearize(M, "pattern2", rest.z0, rest.u0, h=1e-4)
    np.testing.assert_allclose(coarse.A, rest.A, rtol=0, atol=1e-6 * np.abs(rest.A).max())
    np.testing.assert_allclose(coarse.B, rest.B, rtol=0, atol=1e-6 * np.abs(rest.B).max())


def test_linear_model_predicts_the_nonlinear_motion(rest):
    expm = pytest.importorskip("scipy.linalg").expm
    dz = np.zeros(10)
    dz[2], dz[3], dz[7] = 1e-6, -2e-6, 1e-6  # roll, pitch, roll rate
    x = L.full_state(M, rest.z0 + dz)
    hold = unicycle.Linear(np.zeros((4, 22)), u0=rest.u0, actuation="pattern2")
    tr = simulate(hold, t_final=0.4, q0=x[:11], qd0=x[11:], substeps=2)
    for k in (100, 200, 400):
        lin = expm(rest.A * tr.t[k]) @ dz
        nonlin = L.reduced_state(np.concatenate([tr.q[k], tr.qd[k]])) - rest.z0
        assert np.linalg.norm(nonlin - lin) < 1e-3 * np.linalg.norm(lin)


def test_controllability(rest):
    ev = rest.eigenvalues
    assert np.sum(ev.real > 1) == 2           # pitch and roll fall
    assert rest.controllability_rank() == 9   # heading: one of alpha, eta is free
    assert all(abs(e) < 1e-9 for e in rest.uncontrollable_modes())
    assert rest.unstable_controllable()


def test_numpy_care_matches_scipy(rest):
    pytest.importorskip("scipy")
    idx = np.array(L.LQR_STATES_REST)
    A, B = rest.A[np.ix_(idx, idx)], rest.B[idx]
    Q, R = np.diag(1 / L.STATE_SCALE[idx] ** 2), np.eye(4) / 100
    P1, P2 = L.care(A, B, Q, R), L.care_numpy(A, B, Q, R)
    np.testing.assert_allclose(P2, P1, rtol=1e-7, atol=1e-9 * np.abs(P1).max())
    res = A.T @ P2 + P2 @ A - P2 @ B @ np.linalg.solve(R, B.T) @ P2 + Q
    assert np.abs(res).max() < 1e-8 * np.abs(P2).max()


def test_lqr_closed_loop_is_stable_and_recovers_where_pattern2_does_not():
    ctrl, lin, K = L.lqr_controller(M, "pattern2")
    idx = np.array(L.LQR_STATES_RIDE)
    cl = np.linalg.eigvals((lin.A - lin.B @ K)[np.ix_(idx, idx)])
    assert cl.real.max() < 0
    tilt = 0.1
    q0 = M.assemble(alpha=tilt, beta=tilt, gamma=tilt)
    assert not simulate(unicycle.Pattern2(), q0=q0).upright
    lqr = simulate(ctrl, q0=q0)
    assert lqr.upright
    assert abs(lqr.rate("psi")[-1] - L.RIDE_SPEED) < 0.5


def test_full_state_is_the_one_builder():
    """Model.full_state (uc_full_state) is assemble + consistent_velocity bit for bit, and
    what Batch.assemble builds; it refuses a wrong shape or a non-finite z by name."""
    m = unicycle.Model()
    rng = np.random.default_rng(5)
    z = np.concatenate([rng.uniform(-0.3, 0.3, (4, 5)), rng.uniform(-1, 1, (4, 5))], axis=1)
    z[:, 0] = rng.uniform(0, 2 * np.pi, 4)  # any crank angle
    b = unicycle.Batch(4)
    xb = b.assemble(np.arange(4), z)
    for zi, xi in zip(z, xb):
        psi, alpha, gamma, beta, eta = zi[:5]
        q = m.assemble(psi=psi, beta=beta, alpha=alpha, gamma=gamma, eta=eta)
        x = np.concatenate([q, m.consistent_velocity(q, *zi[5:])])
        np.testing.assert_array_equal(m.full_state(zi), x)
        np.testing.assert_array_equal(xi, x)
        assert np.abs(m.loop_residual(x[:11])).max() < 1e-12
        np.testing.assert_allclose(m.constraint_jacobian(x[:11]) @ x[11:], 0, atol=1e-12)
    with pytest.raises(ValueError, match="z"):
        m.full_state(np.zeros(9))
    with pytest.raises(ValueError, match="z"):
        m.full_state(np.full(10, np.nan))
