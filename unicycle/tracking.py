"""`RideLQR`: a gain-scheduled discrete LQR that rides `unicycle/Ride-v1` from its observation.

It is the expert the Ride policy of docs/rl.md imitates, and a baseline of its own. Design
(PATTERN 2 motors, about the riding operating points of `unicycle.linearize.equilibrium` at
wheel speeds 1..5 rad/s, i.e. 0.2..1.0 m/s):

- states: heading error (alpha - alpha_cmd), roll gamma, pitch beta, wheel rate psi', and the
  rates alpha', gamma', beta', eta' -- every one of them is in the Ride observation, so the
  controller needs nothing a real robot's sensors do not give;
- the linearization, discretized with a zero-order hold at the 10 ms control period (scipy:
  `pip install unicycle[rl]`), has one uncontrollable direction w (the vertical angular
  momentum, which only the viscous yaw friction f_alpha changes, plus the heading it has
  already bought). The LQR is solved on the
  controllable subspace, and the reference turntable rate is moved along w so that the error
  lies in that subspace: holding a new heading keeps the turntable turning slowly
  (eta' ~ -f_alpha * dalpha / I_t, of the order of 1 rad/s per rad of heading), which the
  friction of the yaw axis makes necessary;
- the wheel-speed reference is raised toward 0.6 m/s while the robot still leans
  (|gamma| / 0.02 + |gamma'| / 0.2, capped at 1): at 0.2 m/s the wheel steers too little to
  catch a 0.05 rad start, and the LQR at that speed falls in about a third of the episodes.
"""

from __future__ import annotations

import numpy as np

from .linearize import equilibrium, linearize
from .model import Model, torque_limits

#: indices into the 10 independent states z (linearize): alpha, gamma, beta, psi', alpha',
#: gamma', beta', eta'
STATES = (1, 2, 3, 5, 6, 7, 8, 9)
#: Bryson weights: acceptable deviation per state (rad, rad/s) and torque (N m)
STATE_SCALE = (0.2, 0.02, 0.05, 1.0, 0.5, 0.2, 0.5, 5.0)
TORQUE_SCALE = 10.0
#: wheel speeds of the gain schedule, rad/s
GRID = np.linspace(1.0, 5.0, 9)
#: the speed the reference rises to while the robot leans (m/s), and the lean that makes it
BOOST_SPEED, BOOST_ROLL, BOOST_ROLL_RATE = 0.6, 0.02, 0.2


def _design(model, psid, dt):
    import scipy.linalg as sl

    z0, u0 = equilibrium(model, "pattern2", psid=psid)
    lin = linearize(model, "pattern2", z0, u0)
    idx = np.array(STATES)
    A, B = lin.A[np.ix_(idx, idx)], lin.B[idx]
    n, nu = A.shape[0], B.shape[1]
    M = sl.expm(np.block([[A, B], [np.zeros((nu, n + nu))]]) * dt)
    Ad, Bd = M[:n, :n], M[:n, n:]
    C = np.hstack([np.linalg.matrix_power(Ad, k) @ Bd for k in range(n)])
    U, s, _ = np.linalg.svd(C)
    r = int(np.sum(s > 1e-9 * s[0]))
    if r != n - 1:
        raise RuntimeError(f"RideLQR: expected one uncontrollable direction at psi' = {psid}, "
                           f"found {n - r}")
    T, w = U[:, :r], U[:, r]
    Q = np.diag(1 / np.square(STATE_SCALE))
    R = np.eye(nu) / TORQUE_SCALE**2
    Ac, Bc = T.T @ Ad @ T, T.T @ Bd
    P = sl.solve_discrete_are(Ac, Bc, T.T @ Q @ T, R)
    K = np.linalg.solve(R + Bc.T @ P @ Bc, Bc.T @ P @ Ac) @ T.T
    return K, w / w[-1], u0, z0[3]


class RideLQR:
    """Torques (n, 4) in N m (PATTERN 2: tau_psi, tau_th2, tau_th4, tau_eta) from Ride
    observations (n, 13), for the nominal `Params` at control period `dt`. Call
    `act(obs)`; `normalized(obs)` divides by the torque limits (for the `-v1` ids)."""

    actuation = "pattern2"

    def __init__(self, model=None, dt=0.01, torque_limit=None):
        model = model or Model()
        self.r_w = model.params.r_w
        parts = [_design(model, p, dt) for p in GRID]
        self.K = np.array([p[0] for p in parts])           # (g, 4, 8)
        self.w = np.array([p[1] for p in parts])           # (g, 8), w[-1] = 1
        self.u0 = np.array([p[2] for p in parts])          # (g, 4)
        self.beta0 = np.array([p[3] for p in parts])       # (g,)
        self.torque_limit = torque_limits(torque_limit, "pattern2")

    def act(self, obs):
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        gamma, beta, gammad, betad = obs[:, 0], obs[:, 1], obs[:, 2], obs[:, 3]
        alphad, psid, etad, v_cmd, herr = obs[:, 4], obs[:, 5], obs[:, 7], obs[:, 10], obs[:, 12]
        boost = np.minimum(1.0, np.abs(gamma) / BOOST_ROLL + np.abs(gammad) / BOOST_ROLL_RATE)
        v_ref = v_cmd + np.maximum(BOOST_SPEED - v_cmd, 0.0) * boost
        p = np.clip(v_ref / self.r_w, GRID[0], GRID[-1])
        k = np.clip(np.searchsorted(GRID, p) - 1, 0, len(GRID) - 2)
        f = ((p - GRID[k]) / (GRID[k + 1] - GRID[k]))[:, None]

        def lerp(a):
            return (1 - f.reshape((-1,) + (1,) * (a.ndim - 1))) * a[k] + f.reshape(
                (-1,) + (1,) * (a.ndim - 1)) * a[k + 1]

        K, w, u0, beta0 = lerp(self.K), lerp(self.w), lerp(self.u0), lerp(self.beta0)
        d = np.column_stack([-herr, gamma, beta - beta0, psid - v_ref / self.r_w, alphad,
                             gammad, betad, etad])
        d[:, -1] -= np.einsum("ij,ij->i", w, d)  # into the controllable subspace (w[-1] = 1)
        return u0 - np.einsum("ikj,ij->ik", K, d)

    def normalized(self, obs):
        return np.clip(self.act(obs) / self.torque_limit, -1.0, 1.0)
