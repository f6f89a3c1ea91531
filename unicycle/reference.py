"""Independent, deliberately slow reference model of the Sheng & Yamafuji (1995) robot unicycle.

This module is a *second formulation* of the constrained dynamics whose conventions
docs/dynamics.md fixes (coordinates, frames, constraints, friction).  The C core uses Kane /
Newton-Euler with symbolic Jacobians; this file shares none of that code or of those
derivations, so that the test suite can check one against the other (qdd to ~1e-9 relative)
without the two sharing an error.  It depends on NumPy only and imports nothing
from the ``unicycle`` package, so it can be loaded on its own by file path.

Method
------
* Forward kinematics is written straight from docs/dynamics.md's frame table: for each of the
  seven bodies (wheel, body, link 1, link 2, link 3, link 4, turntable, in that order) the world
  position of its centre of mass and its world rotation matrix, with ``R = Rz(alpha) Rx(gamma)``
  and right-handed elementary rotations.  Everything is vectorised over leading axes and works
  for complex ``q``.
* Linear velocity Jacobians ``Jv_b = dp_b/dq`` by complex-step differentiation (step 1e-30 i,
  exact to rounding).  Angular velocity Jacobians (world frame): column ``j`` is
  ``vee((dR_b/dq_j) R_b^T)`` with ``dR_b/dq_j`` by complex step.
* ``M(q) = sum_b m_b Jv_b^T Jv_b + Jw_b^T (R_b I_b R_b^T) Jw_b``.
* ``h(q, qd)`` from Lagrange's equations (not Newton-Euler)::

      h = (sum_j dM/dq_j qd_j) qd - 1/2 [qd^T dM/dq_i qd]_i + dV/dq + F qd

  with ``V = g sum_b m_b z_b`` and the viscous friction ``F = diag(f)`` on psi, alpha, beta,
  th1..th4, eta.  ``dM/dq_j`` cannot be a nested complex step, so it is an 8th-order central
  difference of the (complex-step exact) ``M`` with step 5e-3 (error ~1e-13 relative to max|M|;
  the self-check tests measure it).  ``dV/dq`` comes from the complex-step Jacobians.
* Constraints: the four loop equations c1..c4 of docs/dynamics.md, their Jacobian rows by
  complex step, then the two rolling rows ``x0' - r_w psi' cos(alpha)``,
  ``y0' - r_w psi' sin(alpha)``.
  ``Adot qd`` for the loop rows is ``d/de [A(q + e qd) qd]`` at ``e = 0``, where the inner
  directional derivative is a complex step of ``c`` and the outer one an 8th-order central
  difference; the rolling rows are analytic.
* ``accelerations`` solves the 17 x 17 KKT system ``[[M, -A^T], [A, 0]] [qdd; lam] =
  [Q - h; -Adot qd]``, i.e. ``M qdd + h = Q + A^T lam``, ``A qdd = -Adot qd``.

Every call re-does all of this numerically (about a thousand kinematics evaluations per ``h``), so
it is slow - a few milliseconds per call - and is meant for tests, not for simulation.

Coordinates: ``q = (x0, y0, psi, alpha, gamma, beta, th1, th2, th3, th4, eta)``.
Parameters: any object with the attribute names of ``unicycle.Params`` (docs/api.md), or a dict
with those keys (``default_params()`` / ``make_params(**overrides)`` build one).
"""

from __future__ import annotations

import types
from collections.abc import Mapping

import numpy as np

__all__ = [
    "NQ", "NC", "BODIES", "IDX", "PARAM_NAMES",
    "default_params", "make_params",
    "rx", "ry", "rz", "kinematics", "body_jacobians",
    "mass_matrix", "mass_matrix_derivatives", "potential", "potential_gradient",
    "friction_forces", "bias_forces", "kinetic_energy", "energy",
    "constraints", "constraint_jacobian", "constraint_bias",
    "accelerations", "residuals", "assemble", "consistent_velocity", "knee_positions",
    "rhs",
]

NQ = 11
NC = 6
BODIES = ("wheel", "body", "link1", "link2", "link3", "link4", "turntable")
IDX = {n: i for i, n in enumerate(
    ("x0", "y0", "psi", "alpha", "gamma", "beta", "th1", "th2", "th3", "th4", "eta"))}

PARAM_NAMES = (
    "m_w", "m_b", "m_1", "m_2", "m_t",
    "e1", "e2", "e3", "e4", "e5", "e6", "r_w", "r_t",
    "I_w", "I_b", "I_1", "I_2", "I_t",
    "f_psi", "f_alpha", "f_beta", "f_th1", "f_th2", "f_th3", "f_th4", "f_eta",
    "g",
)

_CS_STEP = 1e-30            # complex step
_FD_STEP = 5e-3             # step of the 8th-order central differences (radians / metres)
# 8th-order central first-derivative stencil: offsets +-1..+-4
_FD8_OFFS = np.array([1.0, 2.0, 3.0, 4.0])
_FD8_W = np.array([4.0 / 5.0, -1.0 / 5.0, 4.0 / 105.0, -1.0 / 280.0])


# --------------------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------------------
def default_params() -> types.SimpleNamespace:
    """Table 1 of the paper, with a shank's inertia about its own axis 0 (SI units; docs/api.md)."""
    return types.SimpleNamespace(
        m_w=1.0, m_b=3.5, m_1=0.5, m_2=0.5, m_t=2.0,
        e1=0.43, e2=0.215, e3=0.12, e4=0.215, e5=0.33, e6=0.66, r_w=0.20, r_t=0.4,
        I_w=(0.014, 0.029, 0.014),
        I_b=(0.032, 0.033, 0.0012),
        I_1=(0.0, 0.0077, 0.0077),
        I_2=(0.0077, 0.0077, 0.0),
        I_t=(0.108, 0.108, 0.216),
        f_psi=0.25, f_alpha=0.25, f_beta=0.15,
        f_th1=0.15, f_th2=0.15, f_th3=0.15, f_th4=0.15, f_eta=0.2,
        g=9.81,
    )


def make_params(**overrides) -> types.SimpleNamespace:
    """``default_params()`` with some fields replaced (unknown names are an error)."""
    p = default_params()
    for k, v in overrides.items():
        if k not in PARAM_NAMES:
            raise KeyError(f"unknown parameter {k!r}")
        setattr(p, k, v)
    return p


class _P:
    """Plain float view of a parameter object / dict (all ``Params`` names are required)."""

    def __init__(self, p):
        if p is None:
            p = default_params()
        get = (lambda k: p[k]) if isinstance(p, Mapping) else (lambda k: getattr(p, k))
        for k in PARAM_NAMES:
            try:
                v = get(k)
            except (KeyError, AttributeError) as exc:
                raise KeyError(f"parameter {k!r} missing") from exc
            if k.startswith("I_"):
                v = np.asarray(v, dtype=float).reshape(3)
            else:
                v = float(v)
            setattr(self, k, v)
        self.masses = np.array([self.m_w, self.m_b, self.m_1, self.m_2, self.m_1, self.m_2,
                                self.m_t])
        self.inertias = np.array([self.I_w, self.I_b, self.I_1, self.I_2, self.I_1, self.I_2,
                                  self.I_t])                               # (7, 3)
        f = np.zeros(NQ)
        f[IDX["psi"]] = self.f_psi
        f[IDX["alpha"]] = self.f_alpha
        f[IDX["beta"]] = self.f_beta
        f[IDX["th1"]] = self.f_th1
        f[IDX["th2"]] = self.f_th2
        f[IDX["th3"]] = self.f_th3
        f[IDX["th4"]] = self.f_th4
        f[IDX["eta"]] = self.f_eta
        self.friction = f


def _pp(p) -> _P:
    return p if isinstance(p, _P) else _P(p)


# --------------------------------------------------------------------------------------------
# kinematics (from docs/dynamics.md's frame table; vectorised over leading axes; complex-safe)
# --------------------------------------------------------------------------------------------
def _rot(a, axis):
    a = np.asarray(a)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(c), np.zeros_like(c)
    if axis == "x":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def rx(a):
    """Right-handed rotation about x: [[1,0,0],[0,c,-s],[0,s,c]] (vectorised)."""
    return _rot(a, "x")


def ry(a):
    """Right-handed rotation about y: [[c,0,s],[0,1,0],[-s,0,c]] (vectorised)."""
    return _rot(a, "y")


def rz(a):
    """Right-handed rotation about z: [[c,-s,0],[s,c,0],[0,0,1]] (vectorised)."""
    return _rot(a, "z")


def kinematics(q, p=None, points=False):
    """World centres of mass and rotation matrices of the 7 bodies.

    ``q`` has shape ``(..., 11)`` (real or complex).  Returns ``pos`` of shape ``(..., 7, 3)`` and
    ``rot`` of shape ``(..., 7, 3, 3)``, bodies in the order of ``BODIES``.  With ``points=True``
    also a dict of the named points W, H, PR, PL, P0 and both knees reached through the thighs
    (K1, K3) and through the shanks (K2, K4).
    """
    P = _pp(p)
    q = np.asarray(q)
    x0, y0, psi, alpha, gamma, beta, th1, th2, th3, th4, eta = np.moveaxis(q, -1, 0)
    R = rz(alpha) @ rx(gamma)
    zero = np.zeros_like(x0)
    P0 = np.stack([x0, y0, zero], axis=-1)

    def col(Rm, k):
        return Rm[..., :, k]

    R_wheel = R @ ry(psi)
    R_body = R @ ry(beta)
    R_l1 = R @ ry(beta + th1)
    R_l3 = R @ ry(beta + th3)
    R_l2 = R @ ry(psi + th2)
    R_l4 = R @ ry(psi + th4)
    R_tt = R_body @ rz(eta)

    W = P0 + P.r_w * col(R, 2)
    p_body = W + P.e5 * col(R_body, 2)
    H = W + P.e1 * col(R_body, 2)
    p_l1 = H + P.e2 * col(R_l1, 0)
    p_l3 = H + P.e2 * col(R_l3, 0)
    PR = W + P.e3 * col(R_wheel, 0)
    PL = W - P.e3 * col(R_wheel, 0)
    p_l2 = PR + P.e4 * col(R_l2, 2)
    p_l4 = PL + P.e4 * col(R_l4, 2)
    p_tt = W + P.e6 * col(R_body, 2)

    pos = np.stack([W, p_body, p_l1, p_l2, p_l3, p_l4, p_tt], axis=-2)
    rot = np.stack([R_wheel, R_body, R_l1, R_l2, R_l3, R_l4, R_tt], axis=-3)
    if not points:
        return pos, rot
    pts = dict(P0=P0, W=W, H=H, PR=PR, PL=PL,
               K1=H + 2 * P.e2 * col(R_l1, 0), K3=H + 2 * P.e2 * col(R_l3, 0),
               K2=PR + 2 * P.e4 * col(R_l2, 2), K4=PL + 2 * P.e4 * col(R_l4, 2))
    return pos, rot, pts


def _vee_skew(S):
    """vee of the skew part of S (..., 3, 3) -> (..., 3)."""
    return 0.5 * np.stack([S[..., 2, 1] - S[..., 1, 2],
                           S[..., 0, 2] - S[..., 2, 0],
                           S[..., 1, 0] - S[..., 0, 1]], axis=-1)


def body_jacobians(q, p=None):
    """Complex-step Jacobians at real ``q`` of shape ``(..., 11)``.

    Returns ``pos (..., 7, 3)``, ``rot (..., 7, 3, 3)``, ``Jv (..., 7, 3, 11)`` and
    ``Jw (..., 7, 3, 11)`` (angular velocity in the world frame: omega_b = Jw_b qd).
    """
    P = _pp(p)
    q = np.asarray(q, dtype=float)
    qc = q[..., None, :] + (1j * _CS_STEP) * np.eye(NQ)           # (..., j, 11)
    posc, rotc = kinematics(qc, P)  # (..., j, 7, 3), (..., j, 7, 3, 3)
    pos = posc[..., 0, :, :].real
    rot = rotc[..., 0, :, :, :].real
    Jv = np.moveaxis(posc.imag / _CS_STEP, -3, -1)                 # (..., 7, 3, j)
    dR = rotc.imag / _CS_STEP                                      # (..., j, 7, 3, 3)
    S = dR @ np.swapaxes(rot, -1, -2)[..., None, :, :, :]          # dR_j R^T
    Jw = np.moveaxis(_vee_skew(S), -3, -1)                         # (..., 7, 3, j)
    return pos, rot, Jv, Jw


def _mass_from_jac(rot, Jv, Jw, P):
    Iw = (rot * P.inertias[:, None, :]) @ np.swapaxes(rot, -1, -2)  # R diag(I) R^T
    Mt = np.einsum("b,...bki,...bkj->...ij", P.masses, Jv, Jv)
    Mr = np.einsum("...bki,...bkl,...blj->...ij", Jw, Iw, Jw)
    return Mt + Mr


def mass_matrix(q, p=None):
    """M(q), shape (..., 11, 11)."""
    P = _pp(p)
    _, rot, Jv, Jw = body_jacobians(q, P)
    return _mass_from_jac(rot, Jv, Jw, P)


def mass_matrix_derivatives(q, p=None, step=_FD_STEP, order=8):
    """dM/dq_j for j = 0..10, shape (11, 11, 11) with index [j] = dM/dq_j.

    Central difference of the complex-step-exact M: ``order`` 8 (default), 6 or 4.
    """
    P = _pp(p)
    q = np.asarray(q, dtype=float)
    if order == 8:
        offs, w = _FD8_OFFS, _FD8_W
    elif order == 6:
        offs, w = np.array([1.0, 2.0, 3.0]), np.array([3.0 / 4.0, -3.0 / 20.0, 1.0 / 60.0])
    elif order == 4:
        offs, w = np.array([1.0, 2.0]), np.array([2.0 / 3.0, -1.0 / 12.0])
    else:
        raise ValueError("order must be 4, 6 or 8")
    E = np.eye(NQ)
    # points q +- k h e_j: shape (j, 2, k, 11)
    d = step * offs[None, None, :, None] * np.array([1.0, -1.0])[None, :, None, None] \
        * E[:, None, None, :]
    Ms = mass_matrix(q + d, P)                                     # (j, 2, k, 11, 11)
    return np.einsum("k,jkab->jab", w, Ms[:, 0] - Ms[:, 1]) / step


def potential(q, p=None):
    """V(q) = g sum_b m_b z_b."""
    P = _pp(p)
    pos, _ = kinematics(np.asarray(q), P)
    return P.g * np.einsum("b,...b->...", P.masses, pos[..., 2])


def potential_gradient(q, p=None):
    """dV/dq by complex step, shape (11,)."""
    P = _pp(p)
    q = np.asarray(q, dtype=float)
    qc = q + (1j * _CS_STEP) * np.eye(NQ)
    return potential(qc, P).imag / _CS_STEP


def friction_forces(qd, p=None):
    """The friction part of h: f_i qd_i (so the generalized friction force is -f_i qd_i)."""
    return _pp(p).friction * np.asarray(qd, dtype=float)


def bias_forces(q, qd, p=None, return_parts=False):
    """h(q, qd) from Lagrange's equations: Coriolis/centrifugal + gravity + friction."""
    P = _pp(p)
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    dM = mass_matrix_derivatives(q, P)                             # (j, 11, 11)
    Mdot = np.einsum("jab,j->ab", dM, qd)
    cor = Mdot @ qd - 0.5 * np.einsum("a,iab,b->i", qd, dM, qd)
    grav = potential_gradient(q, P)
    fric = friction_forces(qd, P)
    h = cor + grav + fric
    if return_parts:
        return h, dict(coriolis=cor, gravity=grav, friction=fric)
    return h


def kinetic_energy(q, qd, p=None):
    qd = np.asarray(qd, dtype=float)
    return 0.5 * qd @ mass_matrix(q, p) @ qd


def energy(q, qd, p=None):
    """Total mechanical energy 0.5 qd^T M qd + V."""
    P = _pp(p)
    return float(kinetic_energy(q, qd, P) + potential(np.asarray(q, dtype=float), P))


# --------------------------------------------------------------------------------------------
# constraints
# --------------------------------------------------------------------------------------------
def constraints(q, p=None):
    """The loop residuals c1..c4 of docs/dynamics.md (vectorised, complex-safe), (..., 4)."""
    P = _pp(p)
    q = np.asarray(q)
    psi, beta = q[..., IDX["psi"]], q[..., IDX["beta"]]
    th1, th2, th3, th4 = (q[..., IDX[k]] for k in ("th1", "th2", "th3", "th4"))
    e1, e2, e3, e4 = P.e1, P.e2, P.e3, P.e4
    c1 = e1 * np.sin(beta) + 2 * e2 * np.cos(th1 + beta) - e3 * np.cos(psi) \
        - 2 * e4 * np.sin(psi + th2)
    c2 = e1 * np.cos(beta) - 2 * e2 * np.sin(th1 + beta) + e3 * np.sin(psi) \
        - 2 * e4 * np.cos(psi + th2)
    c3 = e1 * np.sin(beta) + 2 * e2 * np.cos(th3 + beta) + e3 * np.cos(psi) \
        - 2 * e4 * np.sin(psi + th4)
    c4 = e1 * np.cos(beta) - 2 * e2 * np.sin(th3 + beta) - e3 * np.sin(psi) \
        - 2 * e4 * np.cos(psi + th4)
    return np.stack([c1, c2, c3, c4], axis=-1)


def constraint_jacobian(q, p=None):
    """A(q), 6 x 11: rows 0-3 dc1..dc4/dq (complex step), row 4 x-rolling, row 5 y-rolling."""
    P = _pp(p)
    q = np.asarray(q, dtype=float)
    A = np.zeros((NC, NQ))
    A[:4] = (constraints(q + (1j * _CS_STEP) * np.eye(NQ), P).imag / _CS_STEP).T
    a = q[IDX["alpha"]]
    A[4, IDX["x0"]] = 1.0
    A[4, IDX["psi"]] = -P.r_w * np.cos(a)
    A[5, IDX["y0"]] = 1.0
    A[5, IDX["psi"]] = -P.r_w * np.sin(a)
    return A


def constraint_bias(q, qd, p=None):
    """Adot(q, qd) qd, shape (6,).

    Loop rows: d/de [A(q + e qd) qd] at e = 0, the inner directional derivative a complex step of
    c along qd, the outer an 8th-order central difference.  Rolling rows analytic:
    d/dt(-r_w cos a) psi' = r_w psi' a' sin a and d/dt(-r_w sin a) psi' = -r_w psi' a' cos a.
    """
    P = _pp(p)
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    out = np.zeros(NC)
    nrm = np.max(np.abs(qd))
    if nrm > 0.0:
        eps = _FD_STEP / nrm
        e = eps * np.concatenate([_FD8_OFFS, -_FD8_OFFS])           # (8,)
        qs = q[None, :] + (e[:, None] + 1j * _CS_STEP) * qd[None, :]
        g = constraints(qs, P).imag / _CS_STEP                      # A(q + e qd) qd, (8, 4)
        out[:4] = (_FD8_W @ (g[:4] - g[4:])) / eps
    r = P.r_w
    a, ad, psd = q[IDX["alpha"]], qd[IDX["alpha"]], qd[IDX["psi"]]
    out[4] = r * psd * ad * np.sin(a)
    out[5] = -r * psd * ad * np.cos(a)
    return out


def residuals(q, qd, p=None):
    """(c(q) of shape (4,), A(q) qd of shape (6,))."""
    P = _pp(p)
    return constraints(np.asarray(q, dtype=float), P), constraint_jacobian(q, P) @ np.asarray(qd)


# --------------------------------------------------------------------------------------------
# dynamics
# --------------------------------------------------------------------------------------------
def accelerations(q, qd, Q=None, p=None, return_kkt=False):
    """Solve  M qdd + h = Q + A^T lam,  A qdd = -Adot qd.  Returns (qdd (11,), lam (6,))."""
    P = _pp(p)
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    Q = np.zeros(NQ) if Q is None else np.asarray(Q, dtype=float)
    M = mass_matrix(q, P)
    h = bias_forces(q, qd, P)
    A = constraint_jacobian(q, P)
    b = constraint_bias(q, qd, P)
    K = np.zeros((NQ + NC, NQ + NC))
    K[:NQ, :NQ] = M
    K[:NQ, NQ:] = -A.T
    K[NQ:, :NQ] = A
    rhs_ = np.concatenate([Q - h, -b])
    sol = np.linalg.solve(K, rhs_)
    qdd, lam = sol[:NQ], sol[NQ:]
    if return_kkt:
        return qdd, lam, dict(M=M, h=h, A=A, Adot_qd=b, K=K, rhs=rhs_)
    return qdd, lam


def rhs(t, y, p=None, Q=None):
    """First-order form for ODE solvers: y = (q, qd) -> (qd, qdd)."""
    q, qd = y[:NQ], y[NQ:]
    qdd, _ = accelerations(q, qd, Q, p)
    return np.concatenate([qd, qdd])


# --------------------------------------------------------------------------------------------
# assembly
# --------------------------------------------------------------------------------------------
def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _knee(Hx, Hz, Px, Pz, L1, L2):
    """Intersection of circle (H, L1) and circle (P, L2) in the (x, z) pitch plane, on the side
    of the H->P line to which d = P - H turned by +90 deg about -y points: n = (-dz, dx)/|d|.
    With the hip above the pedal (always, for Table 1) n points to +x: the knee is in front."""
    dx, dz = Px - Hx, Pz - Hz
    D = np.hypot(dx, dz)
    if not (abs(L1 - L2) < D < L1 + L2):
        raise ValueError(f"loop cannot close: hip-pedal distance {D:.6g} m")
    a = (L1 * L1 - L2 * L2 + D * D) / (2.0 * D)
    hgt = np.sqrt(max(L1 * L1 - a * a, 0.0))
    ux, uz = dx / D, dz / D
    nx, nz = -uz, ux
    return Hx + a * ux + hgt * nx, Hz + a * uz + hgt * nz


def assemble(p=None, psi=0.0, beta=0.0, alpha=0.0, gamma=0.0, eta=0.0, x0=0.0, y0=0.0):
    """q with both loops closed (knees on the front branch) for the given free coordinates."""
    P = _pp(p)
    e1, e2, e3, e4 = P.e1, P.e2, P.e3, P.e4
    # pitch-plane (x, z) coordinates relative to W in the frame R = Rz(alpha) Rx(gamma)
    Hx, Hz = e1 * np.sin(beta), e1 * np.cos(beta)
    th = []
    for sgn in (1.0, -1.0):                                          # right (PR), left (PL)
        Px, Pz = sgn * e3 * np.cos(psi), -sgn * e3 * np.sin(psi)
        Kx, Kz = _knee(Hx, Hz, Px, Pz, 2 * e2, 2 * e4)
        # thigh: K - H = 2 e2 (cos(beta+th), -sin(beta+th));
        # shank: K - P = 2 e4 (sin(psi+th), cos(psi+th))
        th_thigh = _wrap(np.arctan2(-(Kz - Hz), Kx - Hx) - beta)
        th_shank = _wrap(np.arctan2(Kx - Px, Kz - Pz) - psi)
        th += [th_thigh, th_shank]
    q = np.array([x0, y0, psi, alpha, gamma, beta, th[0], th[1], th[2], th[3], eta], dtype=float)
    return q


def knee_positions(q, p=None):
    """World knee positions (K1 via right thigh, K2 via right shank, K3 left thigh,
    K4 left shank)."""
    _, _, pts = kinematics(np.asarray(q, dtype=float), p, points=True)
    return pts["K1"], pts["K2"], pts["K3"], pts["K4"]


def consistent_velocity(q, p=None, psid=0.0, alphad=0.0, gammad=0.0, betad=0.0, etad=0.0):
    """qd with the given independent rates and (x0', y0', th1'..th4') solved from A(q) qd = 0."""
    P = _pp(p)
    q = np.asarray(q, dtype=float)
    A = constraint_jacobian(q, P)
    ind = [IDX[k] for k in ("psi", "alpha", "gamma", "beta", "eta")]
    dep = [IDX[k] for k in ("x0", "y0", "th1", "th2", "th3", "th4")]
    qd = np.zeros(NQ)
    qd[ind] = [psid, alphad, gammad, betad, etad]
    qd[dep] = np.linalg.solve(A[:, dep], -A[:, ind] @ qd[ind])
    return qd
