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
from .batch import MEANINGS, STATUS
from .model import ACTUATORS, LOOP_TOLERANCE, NQ, Model, _real_vector, actuation_code, loop_gap
from .model import torque_limits as _limits
from .params import Params
from .trajectory import Trajectory

SOLVERS = {"ldl": 0, "klu": 1, "riccati": 2}
#: state weights: 1 / scale^2 of (psi, alpha, gamma, beta, eta, psi', alpha', gamma',
#: beta', eta'); psi (the wheel angle) is free, eta (the turntable) nearly so
STATE_SCALE = np.array([np.inf, 0.1, 0.02, 0.05, np.inf, 0.1, 1.0, 0.2, 0.5, 1.0])
TORQUE_SCALE = 10.0
TILT_MAX = 0.5
#: the longest horizon (control steps) a Planner takes (20 s at dt = 0.01 s): each step holds
#: about 11 kB of workspace and one SQP iteration costs about 0.4 ms per step (N = 1e5: 1.1 GiB,
#: 37.6 s); the KKT factorization, the one piece Ctrl-C cannot cut, stays near 0.1-0.2 s here
MAX_HORIZON = 2_000
#: SQP iterations one solve may run
MAX_ITERATIONS = 1_000_000
#: the componentwise backward error above which a Newton step is a failed solve (plan_kkt.c)
KKT_TOL = 1e-8


class PlanError(RuntimeError):
    """The optimizer could not produce a plan: bad input, an infeasible start, or a
    diverging iterate. `status` is the C core's status name."""

    def __init__(self, message: str, status: str = "argument"):
        super().__init__(message)
        self.status = status



def _number(v, name, low=None, high=None, positive=False):
    """v as a float, a TypeError naming `name` for what is not a real number and a
    ValueError for what is not finite or outside its range."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name}: expected a real number, got {type(v).__name__}")
    f = float(v)
    if not math.isfinite(f) or (positive and not f > 0) or (low is not None and f < low) or (
            high is not None and f > high):
        rng = ("> 0" if positive else "") + (f" >= {low:g}" if low is not None else "") + (
            f" <= {high:g}" if high is not None else "")
        raise ValueError(f"{name}: expected a finite number{' ' + rng if rng else ''}, got {v!r}")
    return f


def _count(v, name, low, high):
    """v as an int in [low, high] (NumPy integers too), named in the error."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise TypeError(f"{name}: expected an int, got {type(v).__name__}")
    if not low <= int(v) <= high:
        raise ValueError(f"{name}: expected an int in {low}..{high}, got {v!r}")
    return int(v)


def _horizon_memory(n):
    """(bytes, seconds per SQP iteration) a horizon of n steps needs, as measured at
    N = 1e5 (1.1 GiB, 37.6 s on the 2-core build machine)"""
    return 1.1 * 2**30 * n / 1e5, 37.6 * n / 1e5


class Planner:
    """A constant problem (horizon, weights, bounds) and the workspace of its solves.

    speed (m/s) and heading (rad) are the command; `solve(q, qd, iterations)` runs
    SQP iterations from the current iterate (warm start) and returns the first torque.
    """

    def __init__(self, speed: float = 0.0, heading: float = 0.0, actuation: str = "pattern2",
                 horizon: int = 100, dt: float = 0.01, substeps: int = 1,
                 params: Params | None = None, state_scale=None, torque_scale: float = TORQUE_SCALE,
                 terminal: float = 10.0, torque_limits=None, tilt_max: float = TILT_MAX,
                 barrier: float = 1e-3, reg: float = 1e-8, solver: str = "ldl"):
        if solver not in SOLVERS:
            raise ValueError(f"solver: expected one of {sorted(SOLVERS)}, got {solver!r}")
        if not (isinstance(horizon, (int, np.integer)) and horizon >= 1):
            raise ValueError(f"horizon: expected an integer number of steps >= 1, got {horizon!r}")
        if horizon > MAX_HORIZON:
            mem, sec = _horizon_memory(int(horizon))
            raise ValueError(f"horizon: expected at most MAX_HORIZON = {MAX_HORIZON} steps, got "
                             f"{horizon} (about {mem / 2**30:.3g} GiB and {sec:.3g} s per "
                             f"iteration); use a longer dt or a shorter horizon")
        dt = _number(dt, "dt", positive=True)
        substeps = _count(substeps, "substeps", 1, 1_000_000)
        torque_scale = _number(torque_scale, "torque_scale", positive=True)
        terminal = _number(terminal, "terminal", low=0)
        barrier = _number(barrier, "barrier", positive=True)
        reg = _number(reg, "reg", low=0)
        self.params = params or Params()
        self.model = Model(self.params)
        self.actuation = actuation
        self.code = actuation_code(actuation)
        self.horizon, self.dt, self.substeps = int(horizon), float(dt), int(substeps)
        scale = STATE_SCALE if state_scale is None else np.asarray(state_scale, dtype=np.float64)
        if scale.shape != (10,) or not np.all(scale > 0):
            raise ValueError(f"state_scale: expected 10 scales > 0 (inf: unweighted), got {scale}")
        self.wz = 1.0 / np.square(scale)
        nu = len(ACTUATORS[actuation])
        self.wu = np.full(nu, 1.0 / torque_scale**2)
        self.u_max = (_limits(None, actuation) if torque_limits is None
                      else np.broadcast_to(np.asarray(torque_limits, np.float64), (nu,)).copy())
        self.tilt_max = float(tilt_max)
        self.solver = solver
        self.set_command(speed, heading)
        self._cap = _core.plan_new(self.params.to_array(), self.code, self.horizon, self.dt,
                                   self.substeps, self.zref, self.wz, self.wu, float(terminal),
                                   self.u_max, self.tilt_max, float(barrier), float(reg),
                                   SOLVERS[solver])
        self.info: dict = {}
        self._evaluated = False  # the workspace's states and linearization are the iterate's

    def set_command(self, speed: float, heading: float) -> None:
        """The commanded forward speed r_w psi' (m/s) and heading alpha (rad)."""
        for v, name in ((speed, "speed"), (heading, "heading")):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise TypeError(f"{name}: expected a number (command), got {type(v).__name__}")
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
        # the reference for beta, so that the tilt cost does not fight the speed
        from .linearize import equilibrium
        key = round(psid, 6)
        cache = self.__dict__.setdefault("_pitch_cache", {})
        if key not in cache:
            try:
                cache[key] = float(equilibrium(self.model, self.actuation, psid=key)[0][3])
            except (RuntimeError, np.linalg.LinAlgError):
                cache[key] = math.nan
        if not abs(cache[key]) < 0.5 * math.pi:
            raise ValueError(f"speed: no balanced riding pitch found at {self.speed!r} m/s (the "
                             f"equilibrium of unicycle.linearize); expected a few m/s at most")
        return cache[key]

    def reset(self) -> None:
        """Forget the iterate: the next solve starts from the constant current state."""
        _core.plan_guess(self._cap, None, None)
        self._evaluated = False

    def guess(self, z, u) -> None:
        """Start the next solve from this iterate: z (N+1, 10), u (N, nu)."""
        _core.plan_guess(self._cap, z, u)
        self._evaluated = False

    def shift(self) -> None:
        """Move the iterate one step earlier (the warm start of the next control step)."""
        _core.plan_shift(self._cap)
        self._evaluated = False

    def solve(self, q, qd, iterations: int = 20, line_search: bool = True) -> np.ndarray:
        """SQP iterations from (q, qd); returns the plan's first torque (nu,).
        q, qd: 11 finite real numbers each, q's leg loops closed within `LOOP_TOLERANCE` (as
        `simulate` checks its q0) and its tilt inside `tilt_max`; iterations: an int in
        0..`MAX_ITERATIONS` (0 evaluates the iterate, e.g. a `guess`, without a step)."""
        q, qd = _real_vector(q, "q"), _real_vector(qd, "qd")
        iterations = _count(iterations, "iterations", 0, MAX_ITERATIONS)
        gap = loop_gap(self.model, q)
        if gap > LOOP_TOLERANCE:
            raise ValueError(f"q: its leg loops are open by {gap:.3g} m (max |c1..c4|), more than "
                             f"unicycle.model.LOOP_TOLERANCE = {LOOP_TOLERANCE:g} m; build it "
                             f"with Model.assemble() (or Model.project())")
        self._evaluated = False
        info, u0 = _core.plan_solve(self._cap, np.concatenate([q, qd]), iterations,
                                    bool(line_search), self.zref)
        st, it, conv, cost, defect, step, alpha, kkt_error = info.tolist()
        st = int(st)
        self.info = {"status": st, "iterations": int(it), "converged": bool(conv), "cost": cost,
                     "defect": defect, "step": step, "alpha": alpha, "kkt_error": kkt_error}
        if st != 0:
            name = STATUS.get(st, str(st))
            if name == "argument":
                why = (f"an infeasible start: |gamma| = {abs(q[4]):.3g}, |beta| = "
                       f"{abs(q[5]):.3g} rad, the tilt bound tilt_max = {self.tilt_max:g} rad")
            elif name == "solve" and not math.isnan(kkt_error):
                why = (f"the Newton step's KKT system ({self.solver}) could not be solved "
                       f"accurately: backward error {kkt_error:.3g} > {KKT_TOL:g} (singular or "
                       f"ill-conditioned: weights too extreme, or reg = 0 with zero weights)")
            elif name == "nonfinite":
                why = "the iterate became non-finite"
            else:
                why = f"an iterate diverged ({MEANINGS.get(st, name)})"
            raise PlanError(f"plan: {why} (status {name!r})", name)
        self._evaluated = True
        return u0

    def arrays(self) -> dict:
        """Copies of the iterate: z (N+1, 10), u (N, nu), lam (N, 10), x (N+1, 22)."""
        return dict(zip(("z", "u", "lam", "x"), _core.plan_arrays(self._cap)))

    def kkt(self, solver: str | None = None):
        """(K, rhs, step): the KKT matrix of the current linearization (scipy-free CSC as
        (indptr, indices, data)), its right-hand side and the step `solver` solves."""
        if solver is not None and solver not in SOLVERS:
            raise ValueError(f"solver: expected one of {sorted(SOLVERS)} or None, got {solver!r}")
        if not self._evaluated:
            raise RuntimeError("kkt: the iterate has not been evaluated since the last guess(), "
                               "shift(), reset() or failed solve (its states and linearization "
                               "would be stale): call solve(q, qd, iterations) first (0 "
                               "iterations evaluates a guess)")
        _core.plan_newton(self._cap, SOLVERS[solver or self.solver], True)
        ap, ai, ax, rhs = _core.plan_kkt(self._cap)
        dz, du, dlam = _core.plan_arrays(self._cap)[4:]
        return (ap, ai, ax), rhs, {"dz": dz, "du": du, "dlam": dlam}

    def trajectory(self, label: str = "plan") -> Trajectory:
        """The current iterate as a `Trajectory` (plots and animates like simulate's); only
        after a successful solve (before, the workspace holds no evaluated plan)."""
        if not self._evaluated:
            raise RuntimeError("trajectory: no evaluated plan (no successful solve since the "
                               "last guess(), shift(), reset() or failed solve): call "
                               "solve(q, qd, iterations) first")
        a = self.arrays()
        x = a["x"]
        n = len(x)
        res = np.array([[np.max(np.abs(c)), np.max(np.abs(v))]
                        for c, v in (self.model.residuals(xi[:NQ], xi[NQ:]) for xi in x)])
        energy = np.array([self.model.energy(xi[:NQ], xi[NQ:]) for xi in x])
        return Trajectory(t=np.arange(n) * self.dt, q=x[:, :NQ].copy(), qd=x[:, NQ:].copy(),
                          u=a["u"], residual=res, energy=energy, actuation=self.actuation,
                          status="ok", t_final=(n - 1) * self.dt, tilt_limit=self.tilt_max,
                          label=label, params=self.params)


def plan(speed: float, heading: float, q0=None, qd0=None, horizon: float = 2.0,
         actuation: str = "pattern2", dt: float = 0.01, iterations: int = 50,
         require_converged: bool = True, **options) -> Trajectory:
    """An open-loop plan over `horizon` seconds from (q0, qd0) (default the paper's
    initial state) to the commanded speed (m/s) and heading (rad), as a `Trajectory`
    with `info` (iterations, convergence, cost). Raises `PlanError` when the optimizer
    fails or (with `require_converged`) stops before converging."""
    from .simulate import paper_initial_state
    if not (isinstance(horizon, (int, float)) and math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon: expected a time > 0 s, got {horizon!r}")
    dt = _number(dt, "dt", positive=True)
    steps = horizon / dt
    if not steps <= MAX_HORIZON:
        mem, sec = _horizon_memory(steps)
        raise ValueError(f"horizon: {horizon!r} s at dt = {dt!r} s is {steps:.3g} steps, more "
                         f"than MAX_HORIZON = {MAX_HORIZON} (about {mem / 2**30:.3g} GiB and "
                         f"{sec:.3g} s per iteration); use a longer dt or a shorter horizon")
    p = Planner(speed, heading, actuation, horizon=max(1, round(steps)), dt=dt, **options)
    if q0 is None:
        q0, qd_paper = paper_initial_state(p.model)
        qd0 = qd_paper if qd0 is None else qd0
    elif qd0 is None:
        qd0 = np.zeros(NQ)
    q0, qd0 = p.model.project(q0, qd0)
    p.solve(q0, qd0, iterations=iterations, line_search=True)
    if require_converged and not p.info["converged"]:
        raise PlanError(f"plan: not converged in {p.info['iterations']} iterations (step "
                        f"{p.info['step']:.3g}, defect {p.info['defect']:.3g})", "converge")
    traj = p.trajectory()
    traj.info = dict(p.info)
    return traj
