"""The single-unicycle model: thin Python face of the C core's per-env functions."""

from __future__ import annotations

import numpy as np

from . import _core
from .params import Params

MAX_SUBSTEPS = 1_000_000


def check_substeps(substeps):
    """substeps as an int in 1..MAX_SUBSTEPS, refused by name (a bool or a float is no count)"""
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)):
        raise TypeError(f"substeps: expected an int, got {substeps!r}")
    if not 1 <= substeps <= MAX_SUBSTEPS:
        raise ValueError(f"substeps: expected 1 <= substeps <= {MAX_SUBSTEPS}, got {substeps}")
    return int(substeps)

#: generalized coordinates, the order of every q / qd array
COORDS = ("x0", "y0", "psi", "alpha", "gamma", "beta", "th1", "th2", "th3", "th4", "eta")
#: the five velocity degrees of freedom (the rest follow from the constraints)
FREE = ("psi", "alpha", "gamma", "beta", "eta")
NQ = _core.NQ
NC = _core.NC
IDX = {name: i for i, name in enumerate(COORDS)}
#: loop residual (m, max |c1..c4|) above which a given state is not silently projected:
#: `simulate` refuses such a q0 and `Model.project` warns (`ProjectionWarning`). The zero
#: state q = 0 is open by 0.55 m; projecting it moves the thighs and shanks by up to 1.3 rad.
LOOP_TOLERANCE = 1e-3


#: the most a thigh or shank angle may turn in one `Model.step` (rad): more is a diverged
#: step, and `step` raises FloatingPointError (checked in the binding, model_object.c)
MAX_JOINT_STEP = np.pi


class ProjectionWarning(UserWarning):
    """A state far off its leg-loop constraints was projected (more than `LOOP_TOLERANCE`)."""


def loop_gap(model, q) -> float:
    """max |c1..c4| (m) of q: how far its leg loops are open."""
    return float(np.max(np.abs(model.loop_residual(q))))


class Model(_core.Model):
    """One unicycle: constant parameters plus the C core's functions on (q, qd).

    Equations (docs/dynamics.md): ``M(q) qdd + h(q, qd) = Q + A(q)^T lam`` with
    ``A(q) qdd = -Adot(q, qd) qd``; `A` stacks the 4 loop rows (c1..c4) and the
    2 rolling rows (x, y). Arrays are float64 of length 11 in `COORDS` order.

    Methods implemented in C (see their docstrings): ``accelerations(q, qd, Q)
    -> (qdd, lam)``, ``step(q, qd, Q, dt, substeps=1) -> (q, qd)``, ``energy(q,
    qd)``, ``mass_matrix(q)``, ``bias(q, qd)``, ``constraint_jacobian(q)``,
    ``constraint_bias(q, qd)``, ``loop_residual(q)``, ``assemble(psi=0, beta=0,
    alpha=0, gamma=0, eta=0, x0=0, y0=0)``, ``complete_velocity(q, qd)``,
    ``project(q, qd)``, ``full_state(z) -> x`` (22); exact derivatives: ``step_jacobians``,
    ``acceleration_jacobians``. An exception raised from a core status carries its name as
    ``e.status`` (``unicycle.batch.STATUS``: ``"nonfinite"``, ``"solve"``, ``"projection"``...).
    """

    def __init__(self, params: Params | None = None):
        if params is None:
            params = Params()
        if not isinstance(params, Params):
            raise TypeError("params: expected unicycle.Params or None, got "
                            f"{type(params).__name__}")
        super().__init__(params.to_array())
        self._params = params

    @property
    def params(self) -> Params:
        return self._params

    def __repr__(self):
        return f"Model({self._params!r})"

    def __reduce__(self):
        return (Model, (self._params,))

    def step(self, *args, **kwargs):
        """step(q, qd, Q, dt, substeps=1) -> (q, qd): one Runge-Kutta-Gill step of `dt` (s)
        under generalized forces `Q` (11), each substep followed by constraint projection.
        Expects a consistent state (`assemble`, `consistent_velocity`, `project`); it is not
        checked (hot path). The C binding checks the arguments."""
        try:
            return super().step(*args, **kwargs)
        except FloatingPointError as e:
            if getattr(e, "status", None) != "projection":  # the C status, never the text
                raise
            names = ("q", "qd", "Q", "dt", "substeps")
            a = dict(zip(names, args)) | kwargs
            q, dt, substeps = a["q"], a["dt"], a.get("substeps", 1)
            gap = loop_gap(self, q)
            why = (f"the input's leg loops are open by {gap:.3g} m (build it with assemble())"
                   if gap > LOOP_TOLERANCE else
                   f"dt = {dt:g} s with {substeps} substep(s) moved the state too far from the "
                   f"constraints for the projection to bring it back: use a smaller dt (the "
                   f"defaults are 1e-3 s for simulate, 0.01 s for the envs) or more substeps")
            err = FloatingPointError(f"{e}: {why}")
            err.status = e.status
            raise err from None

    def assemble(self, psi=0.0, beta=0.0, alpha=0.0, gamma=0.0, eta=0.0, x0=0.0, y0=0.0):
        """q (11) with the leg loops closed at the given free coordinates (rad, m); the
        tilts |beta|, |gamma| must be at most pi/2 (the wheel flat on the ground, where the
        coordinates are singular; beyond, the wheel would be below the ground)."""
        for v, name in ((beta, "beta"), (gamma, "gamma")):
            if isinstance(v, (int, float, np.integer, np.floating)) and not abs(v) <= np.pi / 2:
                raise ValueError(f"{name}: expected |{name}| <= pi/2 rad (the wheel flat on the "
                                 f"ground at pi/2, below it beyond), got {v!r}")
        return super().assemble(psi, beta, alpha, gamma, eta, x0, y0)

    def project(self, q, qd):
        """(q, qd) moved onto c(q) = 0 and A(q) qd = 0; warns (`ProjectionWarning`) when
        q's loops are open by more than `LOOP_TOLERANCE` m, as such a move is large."""
        gap = loop_gap(self, q)
        if gap > LOOP_TOLERANCE:
            import warnings

            warnings.warn(f"project: q's leg loops are open by {gap:.3g} m (> LOOP_TOLERANCE = "
                          f"{LOOP_TOLERANCE:g} m): the projection moves the legs far; build "
                          f"states with Model.assemble()", ProjectionWarning, stacklevel=2)
        return super().project(q, qd)

    def residuals(self, q, qd):
        """(loop residuals c1..c4 in m, velocity residuals A(q) qd: 4 loop rows in m/s,
        then x and y rolling in m/s)."""
        A = self.constraint_jacobian(q)
        return self.loop_residual(q), A @ _real_vector(qd, "qd")

    def consistent_velocity(self, q, psid=0.0, alphad=0.0, gammad=0.0, betad=0.0, etad=0.0):
        """qd from the five free rates, the dependent ones solved so that A(q) qd = 0."""
        qd = np.zeros(NQ)
        for name, v in zip(FREE, (psid, alphad, gammad, betad, etad)):
            qd[IDX[name]] = v
        return self.complete_velocity(q, qd)

    def actuate(self, u, actuation="pattern2"):
        """Generalized forces Q (11) from motor torques `u` of an actuation pattern."""
        return _core.actuate(actuation_code(actuation), u)

    def step_jacobians(self, q, qd, u, dt, actuation="pattern2", substeps=1, full=False,
                       wrt_params=False):
        """Exact derivatives of one control step (`step` with Q = actuate(u) held).

        Returns (A, B): A (10, 10) = dz+/dz and B (10, nu) = dz+/du in the independent
        states z = (psi, alpha, gamma, beta, eta, then their rates) of
        `unicycle.linearize` (`reduced_state` / `full_state`), the start state (q, qd),
        which must be consistent, moved along the constraint manifold. With ``full=True``
        returns (A, B, P, q_next, qd_next): P (2, 10 + nu) = d(x0+, y0+)/d(z, u) and the
        stepped state, bit for bit what `step` returns. Forward-mode differentiation in C
        (docs/dynamics.md, "Exact derivatives"), not differences.

        With ``wrt_params=True`` also S (12, 37) = ds+/dp, the 12-state s+ = (x0, y0, z)+
        differentiated in the 37 parameter slots (`unicycle.params.FIELDS`), the start state
        re-assembled in p from its 12-state (docs/gradients.md, "Parameter gradients"):
        (A, B, S), or with ``full=True`` (A, B, P, S, q_next, qd_next).
        """
        self._closed(q, "step_jacobians")
        substeps = check_substeps(substeps)
        A, B, P, xn, S = _core.step_jacobians(self, actuation_code(actuation), q, qd, u, dt,
                                              substeps, bool(wrt_params))
        if wrt_params:
            return (A, B, P, S, xn[:NQ], xn[NQ:]) if full else (A, B, S)
        return (A, B, P, xn[:NQ], xn[NQ:]) if full else (A, B)

    def step_vjp(self, q, qd, u, g, dt, actuation="pattern2", substeps=1, wrt_params=False):
        """Reverse mode of `step_jacobians`: (gs (12), gu (nu), x_next (22)) with gs =
        (ds+/ds)^T g and gu = (ds+/du)^T g for the 12-state s = (x0, y0, z)
        (`unicycle.linearize.DIFF_STATES`) and a cotangent g (12) of s+; exact (the
        adjoint of the forward mode in C, docs/gradients.md), the Jacobians never formed.
        x_next is `step`'s, bit for bit. With ``wrt_params=True``: (gs, gu, gp (37),
        x_next), gp = (ds+/dp)^T g = S^T g of ``step_jacobians(..., wrt_params=True)``, by
        the reverse mode (gs, gu, x_next keep their bits)."""
        self._closed(q, "step_vjp")
        gs, gu, xn, gp = _core.step_vjp(self, actuation_code(actuation), q, qd, u, g, dt,
                                        check_substeps(substeps), bool(wrt_params))
        return (gs, gu, gp, xn) if wrt_params else (gs, gu, xn)

    def _closed(self, q, what):
        # derivatives along the constraint manifold mean nothing off it (the forward and
        # reverse modes then differentiate different extensions: the fuzz harness found it)
        gap = loop_gap(self, q)
        if not gap <= LOOP_TOLERANCE:
            raise ValueError(f"q: {what} needs a consistent state, but its leg loops are open "
                             f"by {gap:.3g} m (> LOOP_TOLERANCE = {LOOP_TOLERANCE:g} m): build q "
                             f"with assemble() or project()")

    def acceleration_jacobians(self, q, qd, u, actuation="pattern2"):
        """(Az, Bu): exact d(psi'', alpha'', gamma'', beta'', eta'')/dz (5, 10) and /du
        (5, nu) at the consistent state (q, qd) under torques u, z as in `step_jacobians`."""
        Az, Bu, _ = _core.acceleration_jacobians(self, actuation_code(actuation), q, qd, u)
        return Az, Bu


def _real_vector(x, name):
    """x as a finite float64 (NQ,) array, refused like the C binding refuses it."""
    try:
        a = np.asarray(x)
    except ValueError:
        a = np.asarray(x, dtype=object)
    if a.dtype.kind not in "iuf":
        raise TypeError(f"{name}: expected real numbers (int or float), got {a.dtype}")
    if a.shape != (NQ,):
        raise ValueError(f"{name}: expected shape ({NQ},), got {a.shape}")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite values")
    return a


ACTUATIONS = {"pattern1": _core.PATTERN1, "pattern2": _core.PATTERN2, "all": _core.ALL}
#: motor torques of each pattern, the order of action vectors
ACTUATORS = {
    "pattern1": ("tau_th1", "tau_th3", "tau_eta"),
    "pattern2": ("tau_psi", "tau_th2", "tau_th4", "tau_eta"),
    "all": ("tau_psi", "tau_th1", "tau_th2", "tau_th3", "tau_th4", "tau_eta"),
}


#: default torque limits, N m: about twice the peaks of the paper's controllers in its
#: experiments (reproduced with `Model.step`, 10 s from 0.01 rad: PATTERN 1 hips 84 N m,
#: PATTERN 2 ankles 15 N m, wheel A = 10 N m, turntable 12 N m), hips 1.2x (docs/rl.md).
#: The envs, the planner and the tracking controller read them here.
TORQUE_LIMITS = {"tau_psi": 20.0, "tau_th1": 100.0, "tau_th2": 30.0, "tau_th3": 100.0,
                 "tau_th4": 30.0, "tau_eta": 20.0}


def torque_limits(torque_limit, actuation) -> np.ndarray:
    """The limits (N m) of `actuation`'s torques: TORQUE_LIMITS for None, a dict's entries
    over them, or one number or sequence for all; finite and > 0."""
    names = ACTUATORS[actuation]
    if torque_limit is None:
        lim = [TORQUE_LIMITS[a] for a in names]
    elif isinstance(torque_limit, dict):
        unknown = set(torque_limit) - set(names)
        if unknown:
            raise ValueError(f"torque_limit: {sorted(unknown)} are not actuators of {actuation!r} "
                             f"({names})")
        lim = [float(torque_limit.get(a, TORQUE_LIMITS[a])) for a in names]
    else:
        lim = np.broadcast_to(np.asarray(torque_limit, dtype=np.float64), (len(names),))
    lim = np.array(lim, dtype=np.float64)
    if not np.all(np.isfinite(lim) & (lim > 0)):
        raise ValueError(f"torque_limit: expected finite limits > 0, got {lim}")
    return lim


def actuation_code(actuation) -> int:
    if actuation not in ACTUATIONS:
        raise ValueError(f"actuation: expected one of {sorted(ACTUATIONS)}, got {actuation!r}")
    return ACTUATIONS[actuation]
