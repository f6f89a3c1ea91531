"""Trajectory optimization on the exact step map: `Planner` and `plan(...)`.

The optimizer runs in C (csrc/plan.c, csrc/plan_kkt.c): N control steps of `Model.step`
as multiple-shooting constraints on the 10 independent states z = (psi, alpha, gamma,
beta, eta, then their rates), a tracking cost on forward speed r_w psi' and heading
alpha (plus tilt, rates and effort), the torque limits and a tilt bound as a log
barrier, and SQP iterations with the Gauss-Newton Hessian whose whole-horizon KKT
system is factored by SuiteSparse LDL (or KLU, or solved by a Riccati recursion).
docs/motion.md describes the method and its measurements.
"""

from __future__ import annotations

import math

import numpy as np

from . import _core
from .batch import STATUS
from .model import ACTUATORS, IDX, NQ, Model, actuation_code
from .model import torque_limits as _limits
from .params import Params
from .trajectory import Trajectory

SOLVERS = {"ldl": 0, "klu": 1, "riccati": 2}
#: state weights: 1 / scale^2 of (psi, alpha, gamma, beta, eta, psi', alpha', gamma',
#: beta', eta'); psi (the wheel angle) is free, eta (the turntable) nearly so
STATE_SCALE = np.array([np.inf, 0.1, 0.02, 0.05, np.inf, 0.1, 1.0, 0.2, 0.5, 1.0])
TORQUE_SCALE = 10.0
#: the tilt bound of the plans: the envs' fall limit (fall_roll = fall_pitch = 0.5 rad)
TILT_MAX = 0.5
#: the wheel-rate grid (rad/s) of the pitch references (interpolated linearly between)
PITCH_STEP = 0.05
#: the longest horizon accepted (s): longer ones are nearly always a number of steps passed
#: as seconds (horizon=100 would be 10 000 steps of 10 ms)
MAX_HORIZON = 20.0


class PlanError(RuntimeError):
    """The optimizer could not produce a plan: bad input, an infeasible start, or a
    diverging iterate. `status` is the C core's status name."""

    def __init__(self, message: str, status: str = "argument"):
        super().__init__(message)
        self.status = status


def horizon_steps(horizon, dt) -> int:
    """The number of control steps of `horizon` seconds at step `dt`; a clear ValueError
    for what is not a time (horizons are in seconds everywhere: `plan`, `Planner`, `MPC`)."""
    if isinstance(horizon, bool) or not isinstance(horizon, (int, float, np.integer,
                                                             np.floating)):
        raise ValueError(f"horizon: expected a time in seconds, got {horizon!r}")
    if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a finite control step > 0 s, got {dt!r}")
    horizon = float(horizon)
    if not (math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon: expected a time > 0 s, got {horizon!r}")
    steps = round(horizon / dt)
    if horizon > MAX_HORIZON * (1 + 1e-9):
        raise ValueError(f"horizon: it is in seconds; {horizon:g} s would be {steps} steps of "
                         f"{dt:g} s, more than the {MAX_HORIZON:g} s accepted (the default is "
                         f"1 s: horizon=1.0)")
    if steps < 1 or abs(steps * dt - horizon) > 1e-6 * max(horizon, dt):
        raise ValueError(f"horizon: expected a whole number (>= 1) of control steps of dt = "
                         f"{dt:g} s, got {horizon:g} s")
    return steps


class Planner:
    """A constant problem (horizon, weights, bounds) and the workspace of its solves.

    speed (m/s) and heading (rad) are the command; horizon: seconds planned ahead (a whole
    number `steps` of `dt`); `solve(q, qd, iterations)` runs SQP iterations from the current
    iterate (warm start) and returns the first torque. A Planner pickles (the C workspace is
    made again on unpickling, warm start included).
    """

    def __init__(self, speed: float = 0.0, heading: float = 0.0, actuation: str = "pattern2",
                 horizon: float = 1.0, dt: float = 0.01, substeps: int = 1,
                 params: Params | None = None, state_scale=None, torque_scale: float = TORQUE_SCALE,
                 terminal: float = 10.0, torque_limits=None, tilt_max: float = TILT_MAX,
                 barrier: float = 1e-3, reg: float = 1e-8, solver: str = "ldl"):
        if solver not in SOLVERS:
            raise ValueError(f"solver: expected one of {sorted(SOLVERS)}, got {solver!r}")
        steps = horizon_steps(horizon, dt)
        self._init = dict(speed=speed, heading=heading, actuation=actuation, horizon=horizon,
                          dt=dt, substeps=substeps, params=params, state_scale=state_scale,
                          torque_scale=torque_scale, terminal=terminal,
                          torque_limits=torque_limits, tilt_max=tilt_max, barrier=barrier,
                          reg=reg, solver=solver)
        self.params = params or Params()
        self.model = Model(self.params)
        self.actuation = actuation
        self.code = actuation_code(actuation)
        self.steps, self.dt, self.substeps = steps, float(dt), int(substeps)
        self.horizon = self.steps * self.dt
        scale = STATE_SCALE if state_scale is None else np.asarray(state_scale, dtype=np.float64)
        self.wz = 1.0 / np.square(scale)
        nu = len(ACTUATORS[actuation])
        self.wu = np.full(nu, 1.0 / torque_scale**2)
        self.u_max = (_limits(None, actuation) if torque_limits is None
                      else np.broadcast_to(np.asarray(torque_limits, np.float64), (nu,)).copy())
        self.tilt_max = float(tilt_max)
        self.solver = solver
        self.terminal, self.barrier, self.reg = float(terminal), float(barrier), float(reg)
        self.set_command(speed, heading)
        self._make()
        self.info: dict = {}
        self._warm = False
        self._stages = None

    def _make(self):
        self._cap = _core.plan_new(self.params.to_array(), self.code, self.steps, self.dt,
                                   self.substeps, self.zref, self.wz, self.wu, self.terminal,
                                   self.u_max, self.tilt_max, self.barrier, self.reg,
                                   SOLVERS[self.solver])

    def __getstate__(self):
        # the C workspace (a capsule) does not pickle: keep the problem and the iterate
        state = {k: v for k, v in self.__dict__.items() if k != "_cap"}
        if self._warm:
            a = self.arrays()
            state["_iterate"] = (a["z"], a["u"])
        return state

    def __setstate__(self, state):
        iterate = state.pop("_iterate", None)
        self.__dict__.update(state)
        self._make()
        if state.get("_stages") is not None:
            _core.plan_reference(self._cap, state["_stages"])
        if iterate is not None:
            self.guess(*iterate)

    def set_command(self, speed: float, heading: float) -> None:
        """The commanded forward speed r_w psi' (m/s) and heading alpha (rad)."""
        if not (math.isfinite(speed) and math.isfinite(heading)):
            raise ValueError(f"command: expected finite speed and heading, got {speed!r}, "
                             f"{heading!r}")
        self.speed, self.heading = float(speed), float(heading)
        self.zref = np.zeros(10)
        self.zref[1] = self.heading
        self.zref[5] = self.speed / self.params.r_w
        self.zref[3] = self._pitch(self.zref[5])

    def _pitch(self, psid: float) -> float:
        # the pitch at which the unicycle balances at this wheel speed (crank angle 0):
        # the reference for beta, so that the tilt cost does not fight the speed; solved on
        # a grid of PITCH_STEP rad/s and interpolated linearly between (a speed ramp would
        # otherwise solve an equilibrium, ~3 ms, at every control step)
        g = psid / PITCH_STEP
        lo = math.floor(g)
        if abs(g - round(g)) < 1e-9:
            return self._pitch_at(round(g))
        f = g - lo
        return (1 - f) * self._pitch_at(lo) + f * self._pitch_at(lo + 1)

    def _pitch_at(self, k: int) -> float:
        from .linearize import equilibrium
        cache = self.__dict__.setdefault("_pitch_cache", {})
        if k not in cache:
            try:
                cache[k] = float(equilibrium(self.model, self.actuation,
                                             psid=k * PITCH_STEP)[0][3])
            except RuntimeError:
                cache[k] = 0.0
        return cache[k]

    def set_reference(self, zref=None) -> None:
        """A reference per stage, (N+1, 10) (row k for z_k: a path's headings, yaw rates and
        leans along the horizon), or None: the command's one reference again."""
        if zref is not None:
            zref = np.asarray(zref, dtype=np.float64)
        _core.plan_reference(self._cap, zref)
        self._stages = None if zref is None else zref.copy()

    def reset(self) -> None:
        """Forget the iterate: the next solve starts from the constant current state."""
        _core.plan_guess(self._cap, None, None)
        self._warm = False

    def guess(self, z, u) -> None:
        """Start the next solve from this iterate: z (N+1, 10), u (N, nu)."""
        _core.plan_guess(self._cap, z, u)
        self._warm = True

    def shift(self) -> None:
        """Move the iterate one step earlier (the warm start of the next control step)."""
        _core.plan_shift(self._cap)

    def solve(self, q, qd, iterations: int = 20, line_search: bool = True) -> np.ndarray:
        """SQP iterations from (q, qd); returns the plan's first torque (nu,)."""
        x0 = np.concatenate([np.asarray(q, np.float64), np.asarray(qd, np.float64)])
        info, u0 = _core.plan_solve(self._cap, x0, int(iterations), bool(line_search), self.zref)
        st, it, conv, cost, defect, step, alpha = info.tolist()
        st = int(st)
        self._warm = st == 0
        self.info = {"status": st, "iterations": int(it), "converged": bool(conv), "cost": cost,
                     "defect": defect, "step": step, "alpha": alpha}
        if st != 0:
            name = STATUS.get(st, str(st))
            why = {"argument": "bad input or an infeasible start (tilt outside tilt_max)",
                   "nonfinite": "the iterate became non-finite"}.get(name, "an iterate diverged")
            raise PlanError(f"plan: {why} (status {name!r})", name)
        return u0

    def arrays(self) -> dict:
        """Copies of the iterate: z (N+1, 10), u (N, nu), lam (N, 10), x (N+1, 22)."""
        return dict(zip(("z", "u", "lam", "x"), _core.plan_arrays(self._cap)))

    def kkt(self, solver: str | None = None):
        """(K, rhs, step): the KKT matrix of the current linearization (scipy-free CSC as
        (indptr, indices, data)), its right-hand side and the step `solver` solves."""
        _core.plan_newton(self._cap, SOLVERS[solver or self.solver], True)
        ap, ai, ax, rhs = _core.plan_kkt(self._cap)
        dz, du, dlam = _core.plan_arrays(self._cap)[4:]
        return (ap, ai, ax), rhs, {"dz": dz, "du": du, "dlam": dlam}

    def trajectory(self, label: str = "plan", status: str = "ok") -> Trajectory:
        """The current iterate as a `Trajectory` (plots and animates like simulate's)."""
        a = self.arrays()
        x = a["x"]
        n = len(x)
        res = np.array([[np.max(np.abs(c)), np.max(np.abs(v))]
                        for c, v in (self.model.residuals(xi[:NQ], xi[NQ:]) for xi in x)])
        energy = np.array([self.model.energy(xi[:NQ], xi[NQ:]) for xi in x])
        return Trajectory(t=np.arange(n) * self.dt, q=x[:, :NQ].copy(), qd=x[:, NQ:].copy(),
                          u=a["u"], residual=res, energy=energy, actuation=self.actuation,
                          status=status, t_final=(n - 1) * self.dt, tilt_limit=self.tilt_max,
                          label=label, params=self.params)


def plan(speed: float, heading: float, q0=None, qd0=None, horizon: float = 2.0,
         actuation: str = "pattern2", dt: float = 0.01, iterations: int = 50,
         require_converged: bool = True, **options) -> Trajectory:
    """An open-loop plan over `horizon` seconds from (q0, qd0) (default the paper's
    initial state) to the commanded speed (m/s) and heading (rad), as a `Trajectory`
    with `info` (iterations, convergence, cost). Raises `PlanError` when the optimizer
    fails or (with `require_converged`) stops before converging; with
    ``require_converged=False`` an unconverged plan is returned with status
    'unconverged' (and ``info["converged"]`` False), never 'ok'."""
    from .simulate import paper_initial_state
    p = Planner(speed, heading, actuation, horizon=horizon, dt=dt, **options)
    if q0 is None:
        q0, qd_paper = paper_initial_state(p.model)
        qd0 = qd_paper if qd0 is None else qd0
    elif qd0 is None:
        qd0 = np.zeros(NQ)
    q0, qd0 = p.model.project(q0, qd0)
    p.solve(q0, qd0, iterations=iterations, line_search=True)
    converged = p.info["converged"]
    if require_converged and not converged:
        turn = abs(heading - float(q0[IDX["alpha"]]))
        hint = ("; a large heading change over a short horizon converges slowly: give it "
                "more time (horizon=3.0), " if turn > 1.0 and horizon < 3.0 else "; try ")
        raise PlanError(f"plan: not converged in {p.info['iterations']} iterations (step "
                        f"{p.info['step']:.3g}, defect {p.info['defect']:.3g}){hint}more "
                        f"iterations (iterations={2 * iterations}), or keep the last iterate "
                        f"with require_converged=False (status 'unconverged')", "converge")
    traj = p.trajectory(status="ok" if converged else "unconverged")
    traj.info = dict(p.info)
    return traj
