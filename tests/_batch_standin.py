"""A pure-Python stand-in for `unicycle.Batch`, used by the env tests only when the C batch
engine is not built. Same interface and semantics (issue 3), built on `Model.step` in a loop:
slow, but it lets the env layer be developed and tested on its own. Never shipped in the package.
"""

from __future__ import annotations

import numpy as np

import unicycle
from unicycle.model import ACTUATORS, NQ, actuation_code
from unicycle.params import FIELDS, NPARAM, Params

NX = 2 * NQ
_GAMMA, _BETA = unicycle.IDX["gamma"], unicycle.IDX["beta"]


def _params_rows(n, params):
    base = Params().to_array() if not isinstance(params, Params) else params.to_array()
    if params is None or isinstance(params, Params):
        return np.tile(base, (n, 1))
    if isinstance(params, dict):
        rows = np.tile(Params().to_array(), (n, 1))
        for name, value in params.items():
            v = np.asarray(value, dtype=np.float64)
            if name in FIELDS:
                rows[:, FIELDS.index(name)] = np.broadcast_to(v, (n,))
            elif f"{name}[0]" in FIELDS:
                k = FIELDS.index(f"{name}[0]")
                rows[:, k:k + 3] = np.broadcast_to(v, (n, 3))
            else:
                raise ValueError(f"params: unknown field {name!r}")
        return rows
    a = np.asarray(params, dtype=np.float64)
    if a.shape != (n, NPARAM):
        raise ValueError(f"params: expected shape ({n}, {NPARAM}), got {a.shape}")
    return a.copy()


class Batch:
    """`n` unicycles stepped together; see issue 3 for the contract this mirrors."""

    def __init__(self, n, params=None, dt=1e-3, substeps=1, actuation="pattern2", threads=None,
                 solver=None, tilt_limit=(1.0, 1.0), controller=None):
        if controller is not None:
            raise NotImplementedError("the stand-in batch has no controllers")
        self.n, self.dt, self.substeps, self.actuation = int(n), float(dt), int(substeps), actuation
        self._code = actuation_code(actuation)
        self.nu = len(ACTUATORS[actuation])
        self.tilt_limit = tuple(float(x) for x in tilt_limit)
        self.params_array = _params_rows(self.n, params)
        self._models = [unicycle.Model(Params.from_array(r)) for r in self.params_array]
        self.state = np.zeros((self.n, NX))
        self.time = np.zeros(self.n)
        self.status = np.zeros(self.n, dtype=np.int32)
        self.reset_state = np.zeros((self.n, NX))
        for i, m in enumerate(self._models):
            self.reset_state[i, :NQ] = m.assemble()
        self.state[:] = self.reset_state

    def reset(self, index=None, state=None):
        idx = np.arange(self.n)[index] if index is not None else np.arange(self.n)
        idx = np.atleast_1d(idx)
        if state is None:
            rows = np.zeros((len(idx), NX))
            for k, i in enumerate(idx):
                rows[k, :NQ] = self._models[i].assemble()
        else:
            rows = np.broadcast_to(np.asarray(state, dtype=np.float64), (len(idx), NX))
        self.state[idx] = rows
        self.time[idx] = 0.0
        self.status[idx] = 0

    def step(self, actions=None, reset_mask=None):
        u = np.zeros((self.n, self.nu)) if actions is None else np.asarray(actions, np.float64)
        if u.shape != (self.n, self.nu):
            raise ValueError(f"actions: expected shape ({self.n}, {self.nu}), got {u.shape}")
        mask = np.zeros(self.n, bool) if reset_mask is None else np.asarray(reset_mask, bool)
        for i in range(self.n):
            if mask[i]:
                self.state[i] = self.reset_state[i]
                self.time[i] = 0.0
                self.status[i] = 0
                continue
            if self.status[i] != 0:
                continue
            m = self._models[i]
            Q = unicycle._core.actuate(self._code, u[i])
            try:
                q, qd = m.step(self.state[i, :NQ], self.state[i, NQ:], Q, self.dt, self.substeps)
            except FloatingPointError as e:
                self.status[i] = 2 if "positive definite" in str(e) else (
                    3 if "loop closure" in str(e) else 1)
                continue
            self.state[i, :NQ], self.state[i, NQ:] = q, qd
            self.time[i] += self.dt
            if abs(q[_GAMMA]) > self.tilt_limit[0] or abs(q[_BETA]) > self.tilt_limit[1]:
                self.status[i] = 4


def install():
    """Make `unicycle.Batch` this stand-in when the C batch is not built; returns the class used."""
    if not hasattr(unicycle, "Batch"):
        unicycle.Batch = Batch
    return unicycle.Batch
