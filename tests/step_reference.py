"""A complex-capable NumPy step of the unicycle, for complex-step reference Jacobians.

It computes the same map as `Model.step` -- Runge-Kutta-Gill with Q held, then the loops
closed by Newton on the knees and the dependent rates completed -- but shares no code with
the C core's step or its derivatives: M(q), h(q, qd) of the *full* 11-coordinate form and the
loop constraints come from the sympy derivation (csrc/gen/derive.py, lambdified here), the
accelerations from the 17 x 17 KKT system (`numpy.linalg.solve`, as unicycle/reference.py does;
the C core eliminates to a 5 x 5 system in the 9-speed rolling form instead), the start state
from Newton on c(q) = 0 and a linear solve of A(q) qd = 0, all in complex arithmetic. The
dynamics expressions are the ones the C core's are checked against unicycle/reference.py with
(tests/test_dynamics_reference.py); what this checks is everything built on them.

Every function is vectorised over a leading axis, so all states and all perturbation
directions of a test are stepped together.
"""

from __future__ import annotations

import functools
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
NQ = 11
FREE = [2, 3, 4, 5, 10]  # psi alpha gamma beta eta
DEP = [6, 7, 8, 9]       # th1 th2 th3 th4
SQ = np.sqrt(0.5)
RKG_A = [[], [0.5], [-0.5 + SQ, 1 - SQ], [0.0, -SQ, 1 + SQ]]
RKG_B = [1 / 6, (2 - 2 * SQ) / 6, (2 + 2 * SQ) / 6, 1 / 6]


@functools.cache
def _kernels():
    """Lambdified M, h (full form, no friction), c, dc/dq and the loop bias, flat lists."""
    import sympy as sp
    sys.path.insert(0, str(ROOT / "csrc/gen"))
    import derive as D
    M, h, _ = D.derive()
    c = D.loop_constraints()
    J = c.jacobian(sp.Matrix(D.q))
    bl = (J * sp.Matrix(D.qd)).jacobian(sp.Matrix(D.q)) * sp.Matrix(D.qd)
    par = [D.P[k] for k in "m_w m_b m_1 m_2 m_t e1 e2 e3 e4 e5 e6 r_w g".split()]
    par += [s for k in ("I_w", "I_b", "I_1", "I_2", "I_t") for s in D.INERTIA[k]]
    args = [list(D.q), list(D.qd), par]

    def lam(exprs):
        return sp.lambdify(args, list(exprs), "numpy", cse=True)

    return lam(list(M) + list(h)), lam(list(c)), lam(list(J)), lam(list(bl))


def _params(params):
    p = params
    flat = [p.m_w, p.m_b, p.m_1, p.m_2, p.m_t, p.e1, p.e2, p.e3, p.e4, p.e5, p.e6, p.r_w, p.g]
    flat += [*p.I_w, *p.I_b, *p.I_1, *p.I_2, *p.I_t]
    fr = np.zeros(NQ)
    fr[[2, 3, 5, 6, 7, 8, 9, 10]] = [p.f_psi, p.f_alpha, p.f_beta, p.f_th1, p.f_th2, p.f_th3,
                                     p.f_th4, p.f_eta]
    return flat, fr


def _stack(values, n, shape):
    return np.stack([np.broadcast_to(np.asarray(v, dtype=complex), (n,)) for v in values],
                    axis=-1).reshape(n, *shape)


class StepReference:
    """x -> x+ for arrays of states x (n, 22), complex or real."""

    def __init__(self, params):
        self.p, self.friction = _params(params)
        self.r = params.r_w
        self.mh, self.c, self.J, self.bl = _kernels()

    def _args(self, q, qd):
        return [q[:, i] for i in range(NQ)], [qd[:, i] for i in range(NQ)], self.p

    def loop(self, q):
        return _stack(self.c(*self._args(q, q)), len(q), (4,))

    def loop_jacobian(self, q):
        return _stack(self.J(*self._args(q, q)), len(q), (4, NQ))

    def accelerations(self, q, qd, Q):
        n = len(q)
        mh = _stack(self.mh(*self._args(q, qd)), n, (NQ * NQ + NQ,))
        M, h = mh[:, :NQ * NQ].reshape(n, NQ, NQ), mh[:, NQ * NQ:] + self.friction * qd
        A = np.zeros((n, 6, NQ), dtype=complex)
        A[:, :4] = self.loop_jacobian(q)
        b = np.zeros((n, 6), dtype=complex)
        b[:, :4] = _stack(self.bl(*self._args(q, qd)), n, (4,))
        ca, sa, w = np.cos(q[:, 3]), np.sin(q[:, 3]), self.r * qd[:, 2] * qd[:, 3]
        A[:, 4, 0], A[:, 4, 2] = 1, -self.r * ca
        A[:, 5, 1], A[:, 5, 2] = 1, -self.r * sa
        b[:, 4], b[:, 5] = w * sa, -w * ca
        K = np.zeros((n, NQ + 6, NQ + 6), dtype=complex)
        K[:, :NQ, :NQ] = M
        K[:, :NQ, NQ:] = -np.transpose(A, (0, 2, 1))
        K[:, NQ:, :NQ] = A
        rhs = np.concatenate([Q - h, -b], axis=1)
        return np.linalg.solve(K, rhs[..., None])[:, :NQ, 0]

    def close(self, q, iters=6):
        """Newton on th1..th4 with the other coordinates held (complex-safe)."""
        q = q.copy()
        for _ in range(iters):
            J = self.loop_jacobian(q)[:, :, DEP]
            q[:, DEP] -= np.linalg.solve(J, self.loop(q)[..., None])[..., 0]
        return q

    def complete(self, q, qd):
        """The dependent rates (x0', y0', th1'..th4') from the free ones."""
        qd = qd.copy()
        J = self.loop_jacobian(q)
        ind = [2, 5]
        rhs = -np.einsum("nij,nj->ni", J[:, :, ind], qd[:, ind])
        qd[:, DEP] = np.linalg.solve(J[:, :, DEP], rhs[..., None])[..., 0]
        qd[:, 0] = self.r * qd[:, 2] * np.cos(q[:, 3])
        qd[:, 1] = self.r * qd[:, 2] * np.sin(q[:, 3])
        return qd

    def full_state(self, z, q_guess):
        """The consistent state of independent states z (n, 10), the knees by Newton from
        q_guess (n, 11): x0, y0 and the knees' branch taken from it."""
        q = np.asarray(q_guess, dtype=complex).copy()
        q[:, FREE] = z[:, :5]
        q = self.close(q)
        qd = np.zeros_like(q)
        qd[:, FREE] = z[:, 5:]
        return np.concatenate([q, self.complete(q, qd)], axis=1)

    def step(self, x, Q, dt, substeps=1):
        x = np.asarray(x, dtype=complex)
        h = dt / substeps
        for _ in range(substeps):
            k = []
            for s in range(4):
                y = x + sum(h * a * kj for a, kj in zip(RKG_A[s], k))
                q, qd = y[:, :NQ], y[:, NQ:]
                k.append(np.concatenate([qd, self.accelerations(q, qd, Q)], axis=1))
            x = x + h * sum(b * kj for b, kj in zip(RKG_B, k))
            q = self.close(x[:, :NQ])
            x = np.concatenate([q, self.complete(q, x[:, NQ:])], axis=1)
        return x


def reduced(x):
    return np.concatenate([x[:, FREE], x[:, [NQ + i for i in FREE]]], axis=1)


def complex_step_jacobians(ref, x0, Q_of_u, u, dt, substeps=1, h=1e-30):
    """(A (n, 10, 10), B (n, 10, nu), P (n, 2, 10 + nu)) of z+ = F(z, u) by complex step at the
    real consistent states x0 (n, 22) under torques u (n, nu); Q_of_u(u) -> Q, linear."""
    n, nu = u.shape
    nd = 10 + nu
    z0 = reduced(x0)
    Z = np.repeat(z0[:, None, :], nd, axis=1).astype(complex)
    U = np.repeat(u[:, None, :], nd, axis=1).astype(complex)
    for j in range(nd):
        if j < 10:
            Z[:, j, j] += 1j * h
        else:
            U[:, j, j - 10] += 1j * h
    Z, U = Z.reshape(n * nd, 10), U.reshape(n * nd, nu)
    xs = ref.full_state(Z, np.repeat(x0[:, :NQ], nd, axis=0))
    Q = np.stack([Q_of_u(ui.real) for ui in U]).astype(complex)
    Q = Q + 1j * np.stack([Q_of_u(ui.imag / h) for ui in U]) * h
    xn = ref.step(xs, Q, dt, substeps)
    d = (xn.imag / h).reshape(n, nd, 2 * NQ)
    dz = reduced(d.reshape(n * nd, 2 * NQ)).reshape(n, nd, 10)
    J = np.transpose(dz, (0, 2, 1))
    P = np.transpose(d[:, :, :2], (0, 2, 1))
    return J[:, :, :10], J[:, :, 10:], P, xn.real.reshape(n, nd, 2 * NQ)[:, 0]
