"""Linearization about the upright equilibrium, controllability, and LQR.

The constrained dynamics have 5 velocity degrees of freedom, so the linear model lives
in the 10 independent states ``z = (psi, alpha, gamma, beta, eta, psi', alpha', gamma',
beta', eta')``. A state z maps to a full, consistent (q, qd) through `Model.assemble`
(both loops closed, knees in front) and `Model.consistent_velocity`; the Jacobians are
the C core's exact derivatives of the constrained accelerations through that map
(`Model.acceleration_jacobians`; central differences with `linearize(..., h=...)`).
`reduced_state` / `full_state` convert between z and the 22-state; `diff_state` /
`full_state_diff` do the same for the 12-state (x0, y0, z) that `unicycle.torch.step` and
`unicycle.jax.step` differentiate (docs/gradients.md).

The equilibrium: with beta = 0 the unicycle is not balanced (the legs' centre of mass,
knees in front, sits ahead of the axle), and at rest the crank angle psi matters
because the legs move with the pedals. `equilibrium` fixes psi (default 0, the
paper's initial crank angle) and solves for the pitch beta* and one constant torque
(the wheel motor, or the link-1 hip motor for PATTERN 1) that make every acceleration
zero; `unforced_equilibrium` instead finds the crank angle and pitch at which gravity
balances with no torque at all.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .control import Linear
from .model import ACTUATORS, FREE, IDX, NQ, Model

FREE_IDX = [IDX[n] for n in FREE]
STATES = tuple(FREE) + tuple(f"{n}_dot" for n in FREE)


def full_state(model: Model, z) -> np.ndarray:
    """The 22-state (q, qd) of the 10 independent states z (x0 = y0 = 0): the core's
    uc_full_state, the one builder the batch, the tasks and the planner use."""
    return model.full_state(z)


def reduced_state(x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return np.concatenate([x[FREE_IDX], x[NQ + np.array(FREE_IDX)]])


#: the differentiable state of `unicycle.torch.step` / `unicycle.jax.step`: the contact
#: point (x0, y0) then z. It determines the 22-state (the knees by assembly, the dependent
#: rates by the velocity constraints); the step's Jacobian in it is
#: [[I2, P_z], [0, A]] (and [[P_u], [B]] for the torques) of `Model.step_jacobians`.
DIFF_STATES = ("x0", "y0") + STATES
#: where each of the 12 sits in the 22-state
DIFF_IDX = np.array([IDX["x0"], IDX["y0"]] + FREE_IDX + [NQ + i for i in FREE_IDX])


def diff_state(x) -> np.ndarray:
    """The 12-state (x0, y0, z) of 22-states x (..., 22): a selection, no arithmetic, C-ordered
    (so `torch.from_numpy` of it goes to `unicycle.torch.step` without a copy)."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[-1:] != (2 * NQ,):
        raise ValueError(f"x: expected shape (..., {2 * NQ}), got {x.shape}")
    return np.take(x, DIFF_IDX, axis=-1)


def full_state_diff(model, s) -> np.ndarray:
    """The 22-states of 12-states s (12,) or (n, 12), loops closed (knees in front) and the
    dependent rates completed: `full_state` of s[2:] with (x0, y0) = s[:2]. `model` is a
    `Model` (one parameter set) or a `Batch` of n envs (each env's own parameters, in C:
    `Batch.assemble`)."""
    s = np.asarray(s, dtype=np.float64)
    if s.shape[-1:] != (12,) or s.ndim not in (1, 2):
        raise ValueError(f"s: expected shape (12,) or (n, 12), got {s.shape}")
    if s.ndim == 1:
        x = full_state(model, s[2:]) if isinstance(model, Model) else \
            model.assemble([0], s[None, 2:])[0]
        x[:2] = s[:2]
        return x
    if isinstance(model, Model):
        x = np.stack([full_state(model, r[2:]) for r in s])
    else:
        x = model.assemble(None, np.ascontiguousarray(s[:, 2:]))
    x[:, :2] = s[:, :2]
    return x


def dynamics(model: Model, z, u, actuation: str) -> np.ndarray:
    """dz/dt of the nonlinear constrained model with motor torques u."""
    x = full_state(model, z)
    qdd, _ = model.accelerations(x[:NQ], x[NQ:], model.actuate(u, actuation))
    return np.concatenate([np.asarray(z[5:], dtype=np.float64), qdd[FREE_IDX]])


def _newton(residual, x, tol=1e-12, h=1e-7, iters=50):
    for _ in range(iters):
        r = residual(x)
        if np.max(np.abs(r)) < tol:
            return x
        J = np.column_stack([(residual(x + h * e) - residual(x - h * e)) / (2 * h)
                             for e in np.eye(len(x))])
        x = x - np.linalg.solve(J, r)
    raise RuntimeError(f"equilibrium: Newton did not converge (residual {np.max(np.abs(r)):.3g})")


def equilibrium(model: Model, actuation: str = "pattern2", psi: float = 0.0, psid: float = 0.0):
    """(z*, u0): at crank angle `psi` and wheel speed `psid`, the pitch beta* and the
    constant torque of the pattern's first motor (tau_psi, or tau_th1 for PATTERN 1)
    that make psi'' = beta'' = 0 (with psid != 0 an operating point, not a fixed point:
    the crank turns and the legs with it)."""
    nu = len(ACTUATORS[actuation])

    def pieces(v):
        z = np.zeros(10)
        z[0], z[3], z[5] = psi, v[0], psid
        u = np.zeros(nu)
        u[0] = v[1]
        return z, u

    def residual(v):
        z, u = pieces(v)
        return dynamics(model, z, u, actuation)[[5, 8]]  # psi'' and beta''; the rest vanish

    z, u = pieces(_newton(residual, np.zeros(2)))
    return z, u


def unforced_equilibrium(model: Model, psi_guess: float = 0.7):
    """z*: the crank angle and pitch at which the unicycle balances with no torque."""

    def residual(v):
        z = np.zeros(10)
        z[0], z[3] = v
        return dynamics(model, z, np.zeros(6), "all")[[5, 8]]

    v = _newton(residual, np.array([psi_guess, 0.0]))
    z = np.zeros(10)
    z[0], z[3] = v
    return z


@dataclasses.dataclass
class LinearModel:
    """dz/dt = A (z - z0) + B (u - u0) about the equilibrium (z0, u0)."""

    A: np.ndarray
    B: np.ndarray
    z0: np.ndarray
    u0: np.ndarray
    x0: np.ndarray
    actuation: str

    @property
    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    def controllability_rank(self, rtol: float = 1e-9) -> int:
        """Rank of [B, AB, ..., A^9 B] after scaling each block (rtol relative)."""
        blocks, M = [], self.B
        for _ in range(10):
            blocks.append(M / max(np.linalg.norm(M), 1e-300))
            M = self.A @ M
        s = np.linalg.svd(np.hstack(blocks), compute_uv=False)
        return int(np.sum(s > rtol * s[0]))

    def uncontrollable_modes(self, rtol: float = 1e-9) -> list:
        """The uncontrollable modes' eigenvalues (Popov-Belevitch-Hautus): each distinct
        eigenvalue lam once per unit of rank that [A - lam I, B] lacks of 10. A repeated
        eigenvalue is tested once, so a double eigenvalue 0 with one uncontrollable direction
        gives [0], not [0, 0]: the list's length is 10 minus the controllability rank."""
        ev = self.eigenvalues
        scale = max(1.0, float(np.abs(ev).max()))
        out, seen = [], []
        for lam in ev:
            if any(abs(lam - m) <= 1e-6 * scale for m in seen):
                continue
            seen.append(lam)
            M = np.hstack([self.A - lam * np.eye(10), self.B])
            s = np.linalg.svd(M, compute_uv=False)
            out += [lam] * int(np.sum(s < rtol * s[0]))
        return out

    def unstable_controllable(self, tol: float = 1e-8) -> bool:
        """True when every mode with Re(lam) > tol is controllable (PBH)."""
        return all(lam.real <= tol for lam in self.uncontrollable_modes())


def linearize(model: Model | None = None, actuation: str = "pattern2", z0=None, u0=None,
              h: float | None = None) -> LinearModel:
    """Jacobians of `dynamics` about (z0, u0) (default: `equilibrium`): exact (forward mode
    in C, `Model.acceleration_jacobians`), or central differences of step `h` if given."""
    model = model or Model()
    if z0 is None:
        z0, u0 = equilibrium(model, actuation)
    nu = len(ACTUATORS[actuation])
    u0 = np.zeros(nu) if u0 is None else np.asarray(u0, dtype=np.float64)
    if h is None:
        x = full_state(model, z0)
        Az, Bu = model.acceleration_jacobians(x[:NQ], x[NQ:], u0, actuation)
        A = np.zeros((10, 10))
        A[:5, 5:] = np.eye(5)
        A[5:] = Az
        B = np.vstack([np.zeros((5, nu)), Bu])
        return LinearModel(A=A, B=B, z0=np.asarray(z0, float), u0=u0, x0=x,
                           actuation=actuation)
    A = np.column_stack([(dynamics(model, z0 + h * e, u0, actuation)
                          - dynamics(model, z0 - h * e, u0, actuation)) / (2 * h)
                         for e in np.eye(10)])
    B = np.column_stack([(dynamics(model, z0, u0 + h * e, actuation)
                          - dynamics(model, z0, u0 - h * e, actuation)) / (2 * h)
                         for e in np.eye(nu)])
    return LinearModel(A=A, B=B, z0=np.asarray(z0, float), u0=u0, x0=full_state(model, z0),
                       actuation=actuation)


def care(A, B, Q, R) -> np.ndarray:
    """Stabilizing solution P of A'P + PA - P B R^-1 B'P + Q = 0.

    scipy.linalg.solve_continuous_are when scipy is installed; otherwise the stable
    invariant subspace of the Hamiltonian matrix from its eigenvectors (NumPy)."""
    try:
        from scipy.linalg import solve_continuous_are
    except ImportError:
        solve_continuous_are = None
    if solve_continuous_are is not None:
        return solve_continuous_are(A, B, Q, R)
    return care_numpy(A, B, Q, R)


def care_numpy(A, B, Q, R) -> np.ndarray:
    n = A.shape[0]
    G = B @ np.linalg.solve(R, B.T)
    H = np.block([[A, -G], [-Q, -A.T]])
    w, V = np.linalg.eig(H)
    stable = V[:, w.real < 0]
    if stable.shape[1] != n:
        raise np.linalg.LinAlgError("care: the Hamiltonian has eigenvalues on the imaginary "
                                    "axis (the pair is not stabilizable/detectable)")
    X1, X2 = stable[:n], stable[n:]
    P = np.real(X2 @ np.linalg.inv(X1))
    return 0.5 * (P + P.T)


#: the yaw alpha and turntable angle eta are cyclic (A has zero columns for them) and
#: one combination of them is not controllable (a zero eigenvalue, PBH): the LQR
#: regulates the other states and leaves the heading free, as the paper's does. When
#: riding (psi' != 0) the crank angle psi is not regulated either: psi' tracks the speed.
LQR_STATES_REST = (0, 2, 3, 5, 6, 7, 8, 9)
LQR_STATES_RIDE = (2, 3, 5, 6, 7, 8, 9)
#: default LQR weights, 1 / (acceptable deviation)^2 (Bryson's rule), per state of z:
#: psi, alpha, gamma, beta, eta (rad), then their rates (rad/s)
STATE_SCALE = np.array([1.0, 1.0, 0.02, 0.05, 1.0, 2.0, 1.0, 0.2, 0.5, 5.0])
TORQUE_SCALE = 10.0
#: the LQR's default operating speed: 5 rad/s of wheel, 1 m/s
RIDE_SPEED = 5.0


def lqr(lin: LinearModel, Q=None, R=None, states=None) -> np.ndarray:
    """Gain K (nu x 10) of u - u0 = -K (z - z0) minimizing the integral of
    dz'Q dz + du'R du over `states` (indices into z; default by whether lin rides);
    Q is len(states) square; K's columns outside `states` are zero."""
    nu = lin.B.shape[1]
    if states is None:
        states = LQR_STATES_RIDE if abs(lin.z0[5]) > 0 else LQR_STATES_REST
    idx = np.array(states)
    Q = np.diag(1 / np.square(STATE_SCALE[idx])) if Q is None else np.asarray(Q, float)
    R = np.eye(nu) / TORQUE_SCALE**2 if R is None else np.asarray(R, float)
    A, B = lin.A[np.ix_(idx, idx)], lin.B[idx]
    P = care(A, B, Q, R)
    K = np.zeros((nu, 10))
    K[:, idx] = np.linalg.solve(R, B.T @ P)
    return K


def expand_gain(K10) -> np.ndarray:
    """The nu x 22 gain on the full state: K10's columns on the free coordinates and rates."""
    K10 = np.asarray(K10, dtype=np.float64)
    K = np.zeros((K10.shape[0], 2 * NQ))
    K[:, FREE_IDX] = K10[:, :5]
    K[:, NQ + np.array(FREE_IDX)] = K10[:, 5:]
    return K


def lqr_controller(model: Model | None = None, actuation: str = "pattern2",
                   psid: float = RIDE_SPEED, Q=None, R=None):
    """(Linear controller, LinearModel, K10): LQR about `equilibrium(model, actuation,
    psid=psid)`, on the 22-state. psid = 0 balances in place; the default rides."""
    model = model or Model()
    z0, u0 = equilibrium(model, actuation, psid=psid)
    lin = linearize(model, actuation, z0, u0)
    K = lqr(lin, Q, R)
    return Linear(expand_gain(K), xref=lin.x0, u0=lin.u0, actuation=actuation), lin, K
