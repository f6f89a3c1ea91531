"""Physics of the C core: conservation, convergence order, constraints, symmetry."""

import numpy as np
import pytest
from conftest import FRICTIONLESS

import unicycle

ZERO = np.zeros(11)


def tilted_moving_start(model):
    q = model.assemble(psi=0.3, beta=0.2, gamma=0.15, alpha=0.1, eta=0.2)
    qd = model.consistent_velocity(q, psid=2.0, alphad=0.5, gammad=-0.3, betad=0.4, etad=1.0)
    return q, qd


def run(model, q, qd, Q, dt, steps, every=None):
    out = []
    for _ in range(steps):
        q, qd = model.step(q, qd, Q, dt)
        if every is not None:
            every(q, qd)
        out.append(np.concatenate([q, qd]))
    return np.array(out)


@pytest.mark.parametrize("g", [0.0, -9.81])
def test_energy_conserved_10s(g):
    """Passive, frictionless: relative energy drift <= 1e-8 over 10 s at dt = 1e-3."""
    model = unicycle.Model(unicycle.Params(g=g, **FRICTIONLESS))
    q, qd = tilted_moving_start(model)
    E0 = model.energy(q, qd)
    drift = []
    run(model, q, qd, ZERO, 1e-3, 10_000, lambda q, qd: drift.append(model.energy(q, qd) - E0))
    # relative to the energy scale: |E0| (g = -9.81) or the kinetic energy (g = 0)
    assert np.max(np.abs(drift)) / abs(E0) <= 1e-8


def test_energy_conserved_during_real_fall():
    """With real gravity the robot falls: energy holds over the fall until |tilt| = 1 rad."""
    model = unicycle.Model(unicycle.Params(**FRICTIONLESS))
    q = model.assemble(alpha=0.01, beta=0.01, gamma=0.01)
    qd = np.zeros(11)
    E0 = model.energy(q, qd)
    t, worst = 0.0, 0.0
    while abs(q[4]) < 1.0 and abs(q[5]) < 1.0:
        q, qd = model.step(q, qd, ZERO, 1e-3)
        t += 1e-3
        worst = max(worst, abs(model.energy(q, qd) - E0))
        assert t < 10, "an unforced unicycle must fall"
    assert 0.5 < t < 5.0  # from 0.01 rad at rest: about two seconds
    assert worst / abs(E0) <= 1e-8


def test_friction_dissipates_exactly():
    """With friction and Q = 0, dE/dt = -sum f_i qd_i^2: integrated, to 1e-6 relative."""
    model = unicycle.Model(unicycle.Params(g=-9.81))
    q, qd = tilted_moving_start(model)
    f = np.array([0, 0, .25, .25, 0, .15, .15, .15, .15, .15, .2])
    E0, dt, loss = model.energy(q, qd), 1e-3, 0.0
    p_prev = np.sum(f * qd ** 2)
    for _ in range(2000):
        q, qd = model.step(q, qd, ZERO, dt)
        p = np.sum(f * qd ** 2)
        loss += 0.5 * dt * (p + p_prev)  # trapezoid; O(dt^2) ~ 1e-7 of the loss
        p_prev = p
    assert loss > 0.1
    assert abs((E0 - model.energy(q, qd)) - loss) <= 1e-5 * loss


def test_rkg_is_fourth_order():
    """Error ratio on halving dt is 16 +- 2 on a smooth (hanging, forced) trajectory."""
    model = unicycle.Model(unicycle.Params(g=-9.81))
    q0, qd0 = tilted_moving_start(model)
    Q = np.zeros(11)
    Q[7], Q[10] = 0.5, 0.2

    def end(h, T=1.0):
        return run(model, q0, qd0, Q, h, int(round(T / h)))[-1]

    ref = end(1 / 1280)
    errs = [np.max(np.abs(end(h) - ref)) for h in (1 / 20, 1 / 40, 1 / 80)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(14 <= r <= 18 for r in ratios), ratios


def test_substeps_equal_smaller_steps():
    model = unicycle.Model()
    q, qd = tilted_moving_start(model)
    a = model.step(q, qd, ZERO, 2e-3, substeps=4)
    b = (q, qd)
    for _ in range(4):
        b = model.step(*b, ZERO, 5e-4)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_constraints_hold_after_every_step():
    """Loop and velocity residuals <= 1e-12 after each step, with forcing and real gravity."""
    model = unicycle.Model()
    q, qd = tilted_moving_start(model)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(300):
        Q = np.zeros(11)
        Q[[2, 6, 7, 8, 9, 10]] = rng.normal(size=6) * 2
        q, qd = model.step(q, qd, Q, 1e-3)
        c, v = model.residuals(q, qd)
        worst = max(worst, np.max(np.abs(c)), np.max(np.abs(v)))
    assert worst <= 1e-12


def test_rolling_law():
    """x0', y0' = r_w psi' (cos alpha, sin alpha) at every step, and the path integrates it."""
    model = unicycle.Model(unicycle.Params(g=-9.81))
    q, qd = tilted_moving_start(model)
    r = model.params.r_w
    xs, rates = [q[:2].copy()], [r * qd[2] * np.array([np.cos(q[3]), np.sin(q[3])])]
    dt = 1e-3
    for _ in range(2000):
        q, qd = model.step(q, qd, ZERO, dt)
        expect = r * qd[2] * np.array([np.cos(q[3]), np.sin(q[3])])
        np.testing.assert_allclose(qd[:2], expect, rtol=0, atol=1e-14)
        xs.append(q[:2].copy())
        rates.append(expect)
    rates = np.array(rates)
    travelled = np.sum(0.5 * (rates[1:] + rates[:-1]), axis=0) * dt
    assert np.linalg.norm(xs[-1] - xs[0]) > 0.2
    np.testing.assert_allclose(xs[-1] - xs[0], travelled, rtol=0, atol=1e-6)


MIRROR = np.array([1, -1, 1, -1, -1, 1, 1, 1, 1, 1, -1], dtype=float)


def test_mirror_symmetry():
    """Reflection through the wheel's vertical plane (y -> -y): a mirrored start stays mirrored."""
    model = unicycle.Model()
    q, qd = tilted_moving_start(model)
    q[3], qd[3] = 0.0, qd[3]  # heading along x so the mirror plane is the x-z plane
    qd = model.complete_velocity(q, qd)
    qm, qdm = MIRROR * q, MIRROR * qd
    Q = np.zeros(11)
    Q[[2, 7, 10]] = (1.0, 0.5, 0.3)
    a = run(model, q, qd, Q, 1e-3, 500)
    b = run(model, qm, qdm, MIRROR * Q, 1e-3, 500)
    mirror22 = np.concatenate([MIRROR, MIRROR])
    np.testing.assert_allclose(a * mirror22, b, rtol=0, atol=1e-11)
    assert np.max(np.abs(a[:, 4])) > 0.1  # the roll actually moved


def test_yaw_and_translation_invariance():
    """Turning the world about z and shifting it leaves the motion the same, rotated."""
    model = unicycle.Model()
    q, qd = tilted_moving_start(model)
    a = run(model, q, qd, ZERO, 1e-3, 300)
    phi, shift = 0.7, np.array([1.5, -2.0])
    c, s = np.cos(phi), np.sin(phi)
    R = np.array([[c, -s], [s, c]])
    q2, qd2 = q.copy(), qd.copy()
    q2[:2] = R @ q[:2] + shift
    qd2[:2] = R @ qd[:2]
    q2[3] += phi
    b = run(model, q2, qd2, ZERO, 1e-3, 300)
    np.testing.assert_allclose(b[:, 2:11], a[:, 2:11] + np.eye(11)[3, 2:] * phi, atol=1e-11)
    np.testing.assert_allclose(b[:, 0:2], a[:, 0:2] @ R.T + shift, atol=1e-11)


def test_turntable_momentum_conserved_without_gravity_effects():
    """eta is cyclic and the turntable axisymmetric: with f_eta = 0 and no eta torque, the
    generalized momentum p_eta = (M qd)_eta is constant."""
    model = unicycle.Model(unicycle.Params(g=-9.81, **FRICTIONLESS))
    q, qd = tilted_moving_start(model)
    p0 = (model.mass_matrix(q) @ qd)[10]
    for _ in range(1000):
        q, qd = model.step(q, qd, ZERO, 1e-3)
    assert abs((model.mass_matrix(q) @ qd)[10] - p0) < 1e-10 * max(1.0, abs(p0))


def test_wheel_motor_reaction_is_internal():
    """The wheel motor pushes wheel and body apart: with g = 0 and no friction from rest its
    torque changes the system's energy only through its work tau (psi' - beta')."""
    model = unicycle.Model(unicycle.Params(g=0.0, **FRICTIONLESS))
    q = model.assemble()
    qd = np.zeros(11)
    Q = model.actuate([2.0, 0, 0, 0], "pattern2")
    assert Q[2] == 2.0 and Q[5] == -2.0
    dt, work = 1e-4, 0.0
    for _ in range(2000):
        rel0 = qd[2] - qd[5]
        q, qd = model.step(q, qd, Q, dt)
        work += 2.0 * 0.5 * (rel0 + qd[2] - qd[5]) * dt
    assert abs(model.energy(q, qd) - work) < 1e-6 * work
