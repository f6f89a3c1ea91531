"""Controllers: the paper's PATTERN 1 / PATTERN 2 (section 4) and linear state feedback.

A controller is anything callable as ``controller(t, q, qd) -> u`` returning the motor
torques of its actuation pattern (`unicycle.model.ACTUATORS`), with an ``actuation``
attribute ('pattern1', 'pattern2' or 'all'). The classes here are also read by the C
core (``kind`` and ``spec``, one array), so `simulate` runs them in one C
call instead of a Python loop; a user's own callable runs through `Model.step`.

Torques are evaluated at the start of each time step and held over it (zero-order
hold), as a digital controller with the simulation's sample time would.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from . import _core
from .model import ACTUATORS, NQ, Model, actuation_code
from .params import Params


@runtime_checkable
class Controller(Protocol):
    """The protocol `simulate` accepts: ``actuation`` and ``__call__(t, q, qd) -> u``."""

    actuation: str

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray: ...


class _CController:
    """Common face of the controllers the C core evaluates (`uc_control`)."""

    kind: str
    actuation: str

    @property
    def actuation_code(self) -> int:
        return actuation_code(self.actuation)

    @property
    def nu(self) -> int:
        return len(ACTUATORS[self.actuation])

    @property
    def spec(self) -> np.ndarray:
        """What the C core copies into its ucController after the kind: the actuation code,
        then A, w, kp1, ki1, kp2, ki2, u0 (6), K (6 x 22, row-major), xref (22), unused
        entries 0."""
        s = np.zeros(1 + 6 + 6 + 6 * 2 * NQ + 2 * NQ)
        s[0] = self.actuation_code
        self._fill(s[1:7], s[7:13], s[13:13 + 6 * 2 * NQ], s[13 + 6 * 2 * NQ:])
        return s

    def control(self, model: Model, t: float, q, qd) -> np.ndarray:
        """Motor torques at time `t` for the state (q, qd) of `model` (C, `uc_control`)."""
        return _core.control(model.params.to_array(), self, t, q, qd)

    def __call__(self, t: float, q, qd, params: Params | None = None) -> np.ndarray:
        return _core.control((params or Params()).to_array(), self, t, q, qd)


@dataclasses.dataclass
class _Paper(_CController):
    A: float = 10.0
    w: float = 1.0
    kp1: float = 0.0
    ki1: float = 0.0
    kp2: float = 1600.0
    ki2: float = 50.0

    def __post_init__(self):
        for f in ("A", "w", "kp1", "ki1", "kp2", "ki2"):
            v = getattr(self, f)
            if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                raise ValueError(f"{f}: expected a finite number, got {v!r}")
            setattr(self, f, float(v))

    def _fill(self, paper, u0, K, xref):
        paper[:] = self.A, self.w, self.kp1, self.ki1, self.kp2, self.ki2


@dataclasses.dataclass
class Pattern1(_Paper):
    """Eq. (20): hip torques alternating between link 1 and link 3 with the crank angle,
    ``u = A sin(2 pi w t) + kp1 beta + ki1 beta'``, and eq. (21) on the turntable,
    ``tau_eta = psi' (kp2 gamma + ki2 gamma')``. Torques (tau_th1, tau_th3, tau_eta), N m.

    Units (angles in rad, rates in rad/s, t in s): A (N m) amplitude of the periodic hip
    torque, w (Hz) its frequency (``sin(2 pi w t)``); kp1 (N m/rad), ki1 (N m s/rad) pitch
    feedback on beta, beta'; kp2 (N m s/rad^2: times psi' in rad/s and gamma in rad),
    ki2 (N m s^2/rad^2) roll feedback through the turntable. Defaults: the paper's gains."""

    kp1: float = 3000.0
    ki1: float = 60.0
    kind = "pattern1"
    actuation = "pattern1"


@dataclasses.dataclass
class Pattern2(_Paper):
    """Eqs. (22)-(23): wheel ``tau_psi = A sin(2 pi w t)``, ankles
    ``tau_th2 = tau_th4 = -kp1 beta - ki1 beta'``, and eq. (21) on the turntable.
    Torques (tau_psi, tau_th2, tau_th4, tau_eta), N m.

    Units (angles in rad, rates in rad/s, t in s): A (N m) amplitude of the periodic wheel
    torque, w (Hz) its frequency; kp1 (N m/rad), ki1 (N m s/rad) the ankles' pitch feedback;
    kp2 (N m s/rad^2), ki2 (N m s^2/rad^2) the turntable's roll feedback, as in `Pattern1`.
    Defaults: the paper's gains (Fig. 8)."""

    kp1: float = 1500.0
    ki1: float = 30.0
    kind = "pattern2"
    actuation = "pattern2"


class Linear(_CController):
    """State feedback ``u = u0 - K (x - xref)`` on the 22-state x = (q, qd)."""

    kind = "linear"

    def __init__(self, K, xref=None, u0=None, actuation: str = "all"):
        actuation_code(actuation)
        self.actuation = actuation
        nu = len(ACTUATORS[actuation])
        self.K = np.array(K, dtype=np.float64, copy=True)
        if self.K.shape != (nu, 2 * NQ):
            raise ValueError(f"K: expected shape ({nu}, {2 * NQ}) for actuation {actuation!r}, "
                             f"got {self.K.shape}")
        self.xref = np.zeros(2 * NQ) if xref is None else np.array(xref, dtype=np.float64)
        if self.xref.shape != (2 * NQ,):
            raise ValueError(f"xref: expected shape ({2 * NQ},), got {self.xref.shape}")
        self.u0 = np.zeros(nu) if u0 is None else np.array(u0, dtype=np.float64)
        if self.u0.shape != (nu,):
            raise ValueError(f"u0: expected shape ({nu},), got {self.u0.shape}")
        for name in ("K", "xref", "u0"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{name}: expected finite values")

    def _fill(self, paper, u0, K, xref):
        u0[:self.nu], K[:self.K.size], xref[:] = self.u0, self.K.ravel(), self.xref

    def __repr__(self):
        return f"Linear(actuation={self.actuation!r}, |K|={np.linalg.norm(self.K):.4g})"


class Callback:
    """Wraps a plain function ``fn(t, q, qd) -> u`` with the actuation its torques are for."""

    def __init__(self, fn: Callable, actuation: str = "all"):
        if not callable(fn):
            raise TypeError(f"fn: expected a callable (t, q, qd) -> u, got {type(fn).__name__}")
        actuation_code(actuation)
        self.fn = fn
        self.actuation = actuation

    def __call__(self, t, q, qd):
        return self.fn(t, q, qd)


def pattern1_right(psi: float, params: Params | None = None) -> bool:
    """True when eq. (20) drives link 1 (right thigh) at crank angle `psi` (C core)."""
    return _core.pattern1_right((params or Params()).to_array(), float(psi)) != 0


def pattern1_windows(params: Params | None = None) -> tuple[float, float, float]:
    """(rho0, rho1, rho2) of eq. (20) from the leg geometry (rho0: the core's, `Model.rho0`)."""
    rho0 = Model(params).rho0
    return rho0, math.pi / 2 + rho0, 3 * math.pi / 2 + rho0
