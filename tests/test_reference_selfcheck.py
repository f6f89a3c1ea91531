"""Physical self-checks of the independent NumPy reference model (unicycle/reference.py).

The reference is loaded by file path (tests/conftest.py's `load_reference`, as
tests/test_dynamics_reference.py loads it), so it shares nothing with the C core.  These tests
check the reference against physics and against itself, never against the C core.
"""

import numpy as np
import pytest
from conftest import FRICTIONLESS, load_reference

ref = load_reference()
I = ref.IDX


def _random_assembled(rng, p, n):
    """n assembled states with consistent velocities, tilted and moving."""
    out = []
    for _ in range(n):
        q = ref.assemble(p, psi=rng.uniform(-np.pi, np.pi), beta=rng.uniform(-0.5, 0.5),
                         alpha=rng.uniform(-np.pi, np.pi), gamma=rng.uniform(-0.8, 0.8),
                         eta=rng.uniform(-np.pi, np.pi), x0=rng.normal(), y0=rng.normal())
        qd = ref.consistent_velocity(q, p, *rng.normal(scale=2.0, size=5))
        out.append((q, qd))
    return out


# ------------------------------------------------------------------------------- parameters
def test_params_object_and_dict_agree():
    p = ref.default_params()
    d = {k: getattr(p, k) for k in ref.PARAM_NAMES}
    q = ref.assemble(p, psi=0.4, beta=0.1, gamma=0.2)
    assert np.array_equal(ref.mass_matrix(q, p), ref.mass_matrix(q, d))
    assert p.I_2 == (0.0077, 0.0077, 0.0)
    with pytest.raises(KeyError):
        ref.mass_matrix(q, {k: v for k, v in d.items() if k != "e4"})


# ------------------------------------------------------------------------------- hand values
def test_kinematics_and_inertia_hand_values():
    """Centres of mass from docs/dynamics.md's frame table worked out by hand at simple
    configurations, and three mass-matrix entries at q = 0 computed by hand."""
    p = ref.default_params()
    r, e1, e2, e3, e4, e5, e6 = p.r_w, p.e1, p.e2, p.e3, p.e4, p.e5, p.e6
    q = np.zeros(11)
    pos, rot = ref.kinematics(q, p)
    expect = [(0, 0, r), (0, 0, r + e5), (e2, 0, r + e1), (e3, 0, r + e4), (e2, 0, r + e1),
              (-e3, 0, r + e4), (0, 0, r + e6)]
    np.testing.assert_allclose(pos, expect, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rot, np.broadcast_to(np.eye(3), (7, 3, 3)), atol=0)
    # wheel turned a quarter: right pedal goes down (Ry(pi/2) maps +x to -z, +z to +x), so with
    # th2 = th4 = 0 both shanks point forward (+x) from their pedals
    q = np.zeros(11)
    q[I["psi"]] = np.pi / 2
    q[I["x0"]], q[I["y0"]] = 0.3, -0.2
    pos, _ = ref.kinematics(q, p)
    np.testing.assert_allclose(pos[3], (0.3 + e4, -0.2, r - e3), atol=1e-15)
    np.testing.assert_allclose(pos[5], (0.3 + e4, -0.2, r + e3), atol=1e-15)
    # body pitched forward by beta: com moves to +x
    q = np.zeros(11)
    q[I["beta"]] = 0.2
    pos, _ = ref.kinematics(q, p)
    np.testing.assert_allclose(pos[1], (e5 * np.sin(0.2), 0, r + e5 * np.cos(0.2)), atol=1e-15)
    np.testing.assert_allclose(
        pos[2], (e1 * np.sin(0.2) + e2 * np.cos(0.2), 0, r + e1 * np.cos(0.2) - e2 * np.sin(0.2)),
        atol=1e-15)
    # roll gamma about the heading (+x) axis, then yaw alpha = pi/2: heading +y, tilt towards +x
    q = np.zeros(11)
    q[I["gamma"]], q[I["alpha"]] = 0.3, np.pi / 2
    pos, _ = ref.kinematics(q, p)
    np.testing.assert_allclose(pos[6], ((r + e6) * np.sin(0.3), 0, (r + e6) * np.cos(0.3)),
                               atol=1e-15)
    # mass matrix at q = 0 by hand
    M = ref.mass_matrix(np.zeros(11), p)
    assert M[I["psi"], I["psi"]] == pytest.approx(
        p.I_w[1] + 2 * (p.I_2[1] + p.m_2 * (e3**2 + e4**2)), rel=1e-14)
    assert M[I["eta"], I["eta"]] == pytest.approx(p.I_t[2], rel=1e-14)
    heights = [(p.m_w, r), (p.m_b, r + e5), (2 * p.m_1, r + e1), (2 * p.m_2, r + e4),
               (p.m_t, r + e6)]
    Ixx = p.I_w[0] + p.I_b[0] + 2 * p.I_1[0] + 2 * p.I_2[0] + p.I_t[0]
    # link 1/3 coms are at y = 0 but x = e2: rolling about x only sees y^2 + z^2
    assert M[I["gamma"], I["gamma"]] == pytest.approx(
        sum(m * z * z for m, z in heights) + Ixx, rel=1e-14)


# ------------------------------------------------------------------------------- mass matrix
def test_mass_matrix_symmetric_positive_definite():
    rng = np.random.default_rng(1)
    p = ref.default_params()
    m_tot = p.m_w + p.m_b + 2 * p.m_1 + 2 * p.m_2 + p.m_t
    states = [q for q, _ in _random_assembled(rng, p, 10)]
    # also arbitrary (non-assembled) configurations away from |gamma| = pi/2
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, size=11)
        q[I["gamma"]] = rng.uniform(-1.2, 1.2)
        states.append(q)
    for q in states:
        M = ref.mass_matrix(q, p)
        scale = np.abs(M).max()
        assert np.abs(M - M.T).max() <= 1e-15 * scale
        w = np.linalg.eigvalsh(M)
        assert w.min() > 1e-3, w            # smallest inertia here ~0.01 kg m^2
        # translation of everything: total mass, no x-y coupling
        assert M[0, 0] == pytest.approx(m_tot, rel=1e-14)
        assert M[1, 1] == pytest.approx(m_tot, rel=1e-14)
        assert abs(M[0, 1]) <= 1e-14 * m_tot


def test_kinetic_energy_matches_finite_difference_body_velocities():
    """0.5 qd^T M qd against body velocities from plain central differences of the kinematics
    (positions and rotation matrices): checks the complex-step Jacobians and the vee map."""
    rng = np.random.default_rng(2)
    p = ref.default_params()
    P = ref._pp(p)
    for q, qd in _random_assembled(rng, p, 5):
        dt = 1e-4
        offs = np.array([-2, -1, 1, 2]) * dt
        pos, rot = ref.kinematics(q[None, :] + offs[:, None] * qd[None, :], p)
        w4 = np.array([1, -8, 8, -1]) / (12 * dt)
        v = np.einsum("k,kbi->bi", w4, pos)
        Rd = np.einsum("k,kbij->bij", w4, rot)
        _, R0 = ref.kinematics(q, p)
        W = Rd @ np.swapaxes(R0, -1, -2)
        assert np.abs(W + np.swapaxes(W, -1, -2)).max() < 1e-9   # skew: omega is well defined
        om = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=-1)
        T_fd = 0.5 * np.sum(P.masses * np.sum(v * v, axis=-1))
        for b in range(7):
            Iw = R0[b] @ np.diag(P.inertias[b]) @ R0[b].T
            T_fd += 0.5 * om[b] @ Iw @ om[b]
        T = ref.kinetic_energy(q, qd, p)
        assert T == pytest.approx(T_fd, rel=1e-9)


def test_mass_matrix_derivative_step_independence():
    """dM/dq (8th order, h = 5e-3) against a 6th-order stencil with h = 2e-3 and an 8th-order
    one with h = 1e-2: agreement ~1e-13 of max|M|; cyclic coordinates give dM = 0."""
    rng = np.random.default_rng(3)
    p = ref.default_params()
    worst = 0.0
    for q, _ in _random_assembled(rng, p, 4):
        M = ref.mass_matrix(q, p)
        s = np.abs(M).max()
        dM = ref.mass_matrix_derivatives(q, p)
        for step, order in ((2e-3, 6), (1e-2, 8), (1e-3, 4)):
            alt = ref.mass_matrix_derivatives(q, p, step=step, order=order)
            err = np.abs(alt - dM).max() / s
            worst = max(worst, err)
            assert err < 2e-11, (step, order, err)
        assert np.abs(dM - np.swapaxes(dM, -1, -2)).max() <= 1e-13 * s
        # x0, y0 translate everything; the turntable is axisymmetric (I_t x = y, com on axis)
        for k in ("x0", "y0", "eta"):
            assert np.abs(dM[I[k]]).max() <= 1e-12 * s
        assert np.abs(dM).max() > 0.1 * s   # the derivatives are not trivially small
    assert worst < 2e-11


# ------------------------------------------------------------------------------- constraints
def test_loop_equations_match_the_frame_table():
    """R^T (knee via thigh - knee via shank) = (c1, 0, c2) and (c3, 0, c4) at arbitrary q:
    docs/dynamics.md's loop equations follow from the body frames."""
    rng = np.random.default_rng(4)
    p = ref.default_params()
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, size=11)
        q[I["gamma"]] = rng.uniform(-1.3, 1.3)
        K1, K2, K3, K4 = ref.knee_positions(q, p)
        R = ref.rz(q[I["alpha"]]) @ ref.rx(q[I["gamma"]])
        c = ref.constraints(q, p)
        np.testing.assert_allclose(R.T @ (K1 - K2), [c[0], 0.0, c[1]], rtol=0, atol=1e-15)
        np.testing.assert_allclose(R.T @ (K3 - K4), [c[2], 0.0, c[3]], rtol=0, atol=1e-15)


def test_assembly_closes_loops_on_front_branch():
    p = ref.default_params()
    psis = np.linspace(-np.pi, np.pi, 181)
    for beta in (-0.6, -0.2, 0.0, 0.3, 0.6):
        prev = None
        for psi in psis:
            q = ref.assemble(p, psi=psi, beta=beta, alpha=0.7, gamma=-0.3, eta=1.1, x0=0.2,
                             y0=-0.4)
            assert np.abs(ref.constraints(q, p)).max() <= 1e-13
            np.testing.assert_array_equal(
                q[[0, 1, 2, 3, 4, 5, 10]], [0.2, -0.4, psi, 0.7, -0.3, beta, 1.1])
            _, _, pts = ref.kinematics(q, p, points=True)
            R = ref.rz(0.7) @ ref.rx(-0.3)
            W = pts["W"]
            for K, Pd in (("K1", "PR"), ("K3", "PL")):
                k = R.T @ (pts[K] - W)
                h = R.T @ (pts["H"] - W)
                ped = R.T @ (pts[Pd] - W)
                assert abs(k[1]) < 1e-15 and abs(ped[1]) < 1e-15        # legs in mid-plane
                d, r = ped - h, k - h
                # knee strictly on the +x side of the hip -> pedal line (hip above pedal)
                assert d[2] < 0
                assert d[2] * r[0] - d[0] * r[2] < -0.05          # (d x r)_y < 0: front side
                if beta == 0.0:
                    assert k[0] > 0.25                             # in front of the axle
            if prev is not None:                                  # one continuous branch
                dth = np.abs(np.angle(np.exp(1j * (q[6:10] - prev))))
                assert dth.max() < 0.1
            prev = q[6:10]


def test_consistent_velocity_and_rolling_law():
    rng = np.random.default_rng(5)
    p = ref.default_params()
    for q, qd in _random_assembled(rng, p, 10):
        A = ref.constraint_jacobian(q, p)
        assert np.abs(A @ qd).max() <= 1e-13
        a = q[I["alpha"]]
        assert qd[I["x0"]] == pytest.approx(p.r_w * qd[I["psi"]] * np.cos(a), rel=1e-14, abs=1e-15)
        assert qd[I["y0"]] == pytest.approx(p.r_w * qd[I["psi"]] * np.sin(a), rel=1e-14, abs=1e-15)
        # the wheel's material point at the contact has zero velocity (no slip, free pivot)
        pos, rot, Jv, Jw = ref.body_jacobians(q, p)
        vW, wW = Jv[0] @ qd, Jw[0] @ qd
        P0 = np.array([q[0], q[1], 0.0])
        v_contact = vW + np.cross(wW, P0 - pos[0])
        assert np.abs(v_contact).max() <= 1e-13
        # both knees move identically whether reached through the thigh or the shank
        h = 1e-30
        _, _, pts = ref.kinematics(q + 1j * h * qd, p, points=True)
        for a_, b_ in (("K1", "K2"), ("K3", "K4")):
            assert np.abs((pts[a_].imag - pts[b_].imag) / h).max() <= 1e-13


def test_constraint_bias_against_independent_second_derivative():
    """Adot qd against d^2/ds^2 c(q + s qd) by the complex 'eighth-root' formula
    Im[c(q + h w qd) + c(q - h w qd)] / h^2, w = exp(i pi/4) (no nested differences), and the
    rolling rows against a plain central difference of A(q + e qd) qd."""
    rng = np.random.default_rng(6)
    p = ref.default_params()
    w = np.exp(1j * np.pi / 4)
    for q, qd in _random_assembled(rng, p, 6):
        b = ref.constraint_bias(q, qd, p)
        s = 1e-3 / np.abs(qd).max()
        d2 = (ref.constraints(q + s * w * qd, p) + ref.constraints(q - s * w * qd, p)).imag / s**2
        np.testing.assert_allclose(b[:4], d2, rtol=0, atol=1e-9 * max(1.0, np.abs(d2).max()))
        e = 1e-5
        Ab = (ref.constraint_jacobian(q + e * qd, p) @ qd
              - ref.constraint_jacobian(q - e * qd, p) @ qd) / (2 * e)
        np.testing.assert_allclose(b[4:], Ab[4:], rtol=0, atol=1e-8)


def test_kkt_solution_satisfies_equations():
    rng = np.random.default_rng(7)
    p = ref.default_params()
    for q, qd in _random_assembled(rng, p, 4):
        Q = rng.normal(size=11)
        qdd, lam, k = ref.accelerations(q, qd, Q, p, return_kkt=True)
        M, h, A, b = k["M"], k["h"], k["A"], k["Adot_qd"]
        scale = np.abs(h).max() + np.abs(Q).max()
        assert np.abs(M @ qdd + h - Q - A.T @ lam).max() <= 1e-11 * scale
        assert np.abs(A @ qdd + b).max() <= 1e-11 * (1 + np.abs(b).max())
        # friction enters h as +f qd (generalized friction force -f qd), gravity as +dV/dq
        _, parts = ref.bias_forces(q, qd, p, return_parts=True)
        np.testing.assert_allclose(parts["friction"], ref._pp(p).friction * qd, rtol=1e-15)
        assert parts["friction"][[0, 1, 4]].tolist() == [0.0, 0.0, 0.0]
        eps = 1e-6
        for j in range(11):
            dq = np.zeros(11)
            dq[j] = eps
            fd = (ref.potential(q + dq, p) - ref.potential(q - dq, p)) / (2 * eps)
            assert parts["gravity"][j] == pytest.approx(fd, abs=1e-7)


# ------------------------------------------------------------------------------- trajectories
def _integrate(p, q0, qd0, T, Q=None):
    """DOP853 on (q, qd, int lam4 dt, int lam5 dt, int qd^T F qd dt)."""
    from scipy.integrate import solve_ivp

    P = ref._pp(p)
    Qv = np.zeros(11) if Q is None else np.asarray(Q, float)

    def f(t, y):
        q, qd = y[:11], y[11:22]
        qdd, lam = ref.accelerations(q, qd, Qv, P)
        return np.concatenate([qd, qdd, lam[4:6], [qd @ (P.friction * qd)]])

    y0 = np.concatenate([q0, qd0, np.zeros(3)])
    sol = solve_ivp(f, (0.0, T), y0, method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=np.linspace(0.0, T, 16))
    assert sol.success
    return sol


@pytest.mark.parametrize("g", [0.0, -9.81])
def test_energy_and_momenta_conserved_frictionless(g):
    p = ref.make_params(g=g, **FRICTIONLESS)
    q0 = ref.assemble(p, psi=0.3, beta=0.15, alpha=0.2, gamma=0.25, eta=0.1)
    qd0 = ref.consistent_velocity(q0, p, psid=3.0, alphad=0.8, gammad=-0.6, betad=0.7, etad=2.0)
    T = 0.3
    sol = _integrate(p, q0, qd0, T)
    E0 = ref.energy(q0, qd0, p)
    KE0 = ref.kinetic_energy(q0, qd0, p)
    scale = max(abs(E0), KE0)
    drift = max(abs(ref.energy(y[:11], y[11:22], p) - E0) for y in sol.y.T) / scale
    assert drift < 1e-8, drift
    # the motion is not trivial: the kinetic energy is exchanged with something
    KE = [ref.kinetic_energy(y[:11], y[11:22], p) for y in sol.y.T]
    assert np.ptp(KE) > 1e-3 * KE0 or g == 0.0
    # constraints stay satisfied (index-1 integration, no projection)
    for y in sol.y.T:
        c, v = ref.residuals(y[:11], y[11:22], p)
        assert np.abs(c).max() < 1e-9 and np.abs(v).max() < 1e-9
    # eta is cyclic and unconstrained: p_eta = (M qd)_eta is conserved;
    # x0, y0 are cyclic: d/dt (M qd)_{x0,y0} = rolling multipliers lam4, lam5 (ground friction)
    yT = sol.y[:, -1]
    p0 = ref.mass_matrix(q0, p) @ qd0
    pT = ref.mass_matrix(yT[:11], p) @ yT[11:22]
    assert pT[I["eta"]] == pytest.approx(p0[I["eta"]], rel=1e-8)
    np.testing.assert_allclose(pT[[0, 1]] - p0[[0, 1]], yT[22:24], rtol=0,
                               atol=1e-8 * np.abs(p0).max())
    assert np.abs(yT[22:24]).max() > 1e-2      # the ground force did act
    print(f"g={g}: relative energy drift over {T}s = {drift:.2e}")


def test_friction_power_balance_and_applied_torque():
    """With friction and a constant turntable torque tau: E(T) - E(0) = tau (eta(T)-eta(0))
    - int qd^T F qd dt, and d/dt p_eta = tau - f_eta eta'."""
    p = ref.make_params(g=-9.81)
    q0 = ref.assemble(p, psi=-0.5, beta=-0.1, alpha=0.0, gamma=0.2)
    qd0 = ref.consistent_velocity(q0, p, psid=-2.0, alphad=0.3, gammad=0.5, betad=-0.4, etad=1.0)
    tau = 0.7
    Q = np.zeros(11)
    Q[I["eta"]] = tau
    T = 0.2
    sol = _integrate(p, q0, qd0, T, Q)
    yT = sol.y[:, -1]
    E0, ET = ref.energy(q0, qd0, p), ref.energy(yT[:11], yT[11:22], p)
    work = tau * (yT[I["eta"]] - q0[I["eta"]])
    dissipated = yT[24]
    assert dissipated > 1e-3
    assert ET - E0 == pytest.approx(work - dissipated, abs=1e-8 * abs(E0))
    p_eta0 = (ref.mass_matrix(q0, p) @ qd0)[I["eta"]]
    p_etaT = (ref.mass_matrix(yT[:11], p) @ yT[11:22])[I["eta"]]
    expected = p_eta0 + tau * T - p.f_eta * (yT[I["eta"]] - q0[I["eta"]])
    assert p_etaT == pytest.approx(expected, abs=1e-9)
