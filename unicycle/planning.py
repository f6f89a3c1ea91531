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
from .model import ACTUATORS, IDX, LOOP_TOLERANCE, NQ, Model, _real_vector, actuation_code, loop_gap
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


#: SQP iterations one solve may run
MAX_ITERATIONS = 1_000_000
#: the most control steps a horizon may have (each holds about 11 kB of workspace and costs
#: about 0.4 ms per SQP iteration: N = 1e5 took 1.1 GiB and 37.6 s per iteration)
MAX_STEPS = 20_000
#: torque_scale's range: its weight 1 / torque_scale^2 stays a normal float
TORQUE_SCALE_RANGE = (1e-150, 1e150)
#: the componentwise backward error above which a Newton step is a failed solve (plan_kkt.c)
KKT_TOL = 1e-8


def _count(v, name, low, high):
    """v as an int in [low, high] (NumPy integers too), named in the error."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise TypeError(f"{name}: expected an int, got {type(v).__name__}")
    if not low <= int(v) <= high:
        raise ValueError(f"{name}: expected an int in {low}..{high}, got {v!r}")
    return int(v)


def _positive(v, name, zero=False):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name}: expected a real number, got {type(v).__name__}")
    if not (math.isfinite(v) and (v >= 0 if zero else v > 0)):
        raise ValueError(f"{name}: expected a finite number {'>= 0' if zero else '> 0'}, got "
                         f"{v!r}")
    return float(v)


def _kkt_failure(solver, how="its factorization failed"):
    return (f"the Newton step's KKT system ({solver}) could not be solved accurately: {how} "
            f"(singular or ill-conditioned: weights too extreme, or reg = 0 with zero weights)")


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
    if not horizon / dt <= MAX_STEPS:
        n = horizon / dt
        raise ValueError(f"horizon: {horizon:g} s at dt = {dt:g} s is {n:.3g} steps, more than "
                         f"MAX_STEPS = {MAX_STEPS} (about {1.1 * n / 1e5:.3g} GiB and "
                         f"{37.6 * n / 1e5:.3g} s per iteration); use a longer dt")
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
        substeps = _count(substeps, "substeps", 1, 1_000_000)
        torque_scale = _positive(torque_scale, "torque_scale")
        if not TORQUE_SCALE_RANGE[0] <= torque_scale <= TORQUE_SCALE_RANGE[1]:
            raise ValueError(f"torque_scale: expected {TORQUE_SCALE_RANGE[0]:g} <= torque_scale "
                             f"<= {TORQUE_SCALE_RANGE[1]:g} N m (its weight 1 / torque_scale^2 a "
                             f"finite number > 0), got {torque_scale!r}")
        terminal = _positive(terminal, "terminal", zero=True)
        barrier = _positive(barrier, "barrier")
        reg = _positive(reg, "reg", zero=True)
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
        if scale.shape != (10,) or not np.all(scale > 0):
            raise ValueError(f"state_scale: expected 10 scales > 0 (inf: unweighted), got {scale}")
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
        if not abs(self.zref[3]) < 0.5 * math.pi:
            raise ValueError(f"speed: no balanced riding pitch found at {self.speed!r} m/s (the "
                             f"equilibrium of unicycle.linearize); expected a few m/s at most")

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
            except np.linalg.LinAlgError:
                cache[k] = math.nan
        return cache[k]

    def set_reference(self, zref=None) -> None:
        """A reference per stage, (N+1, 10) (row k for z_k: a path's headings, yaw rates and
        leans along the horizon), or None: the command's one reference again."""
        if zref is not None:
            zref = np.asarray(zref, dtype=np.float64)
        _core.plan_reference(self._cap, zref)
        self._stages = None if zref is None else zref.copy()

    def reset(self) -> None:
        """Forget the iterate (and KLU's pivots): the next solve starts from the constant
        current state, as a new Planner's does, to the bit."""
        _core.plan_guess(self._cap, None, None)
        self._warm = False
        self._evaluated = False

    def guess(self, z, u) -> None:
        """Start the next solve from this iterate: z (N+1, 10), u (N, nu)."""
        _core.plan_guess(self._cap, z, u)
        self._warm = True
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
        self._warm = st == 0
        self.info = {"status": st, "iterations": int(it), "converged": bool(conv), "cost": cost,
                     "defect": defect, "step": step, "alpha": alpha, "kkt_error": kkt_error}
        if st != 0:
            name = STATUS.get(st, str(st))
            if name == "argument":
                why = (f"an infeasible start: |gamma| = {abs(q[4]):.3g}, |beta| = "
                       f"{abs(q[5]):.3g} rad, the tilt bound tilt_max = {self.tilt_max:g} rad")
            elif name == "solve" and not math.isnan(kkt_error):
                why = _kkt_failure(self.solver, f"backward error {kkt_error:.3g} > {KKT_TOL:g}")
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
        if not getattr(self, "_evaluated", False):
            raise RuntimeError("kkt: the iterate has not been evaluated since the last guess(), "
                               "shift(), reset() or failed solve (its states and linearization "
                               "would be stale): call solve(q, qd, iterations) first (0 "
                               "iterations evaluates a guess)")
        try:
            _core.plan_newton(self._cap, SOLVERS[solver or self.solver], True)
        except FloatingPointError as e:
            if getattr(e, "status", None) != "solve":
                raise
            # the status's own meaning names the tilt's coordinate singularity, a step's cause
            raise PlanError(f"kkt: {_kkt_failure(solver or self.solver)} (status 'solve')",
                            "solve") from None
        ap, ai, ax, rhs = _core.plan_kkt(self._cap)
        dz, du, dlam = _core.plan_arrays(self._cap)[4:]
        return (ap, ai, ax), rhs, {"dz": dz, "du": du, "dlam": dlam}

    def trajectory(self, label: str = "plan", status: str = "ok") -> Trajectory:
        """The current iterate as a `Trajectory` (plots and animates like simulate's); only
        after a successful solve (before, the workspace holds no evaluated plan)."""
        if not getattr(self, "_evaluated", False):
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
    from .simulation import paper_initial_state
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
