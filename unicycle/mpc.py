"""Model-predictive control: `MPC(speed, heading)` rides to a commanded forward speed and
heading by re-planning over a receding horizon at every control step.

Each call shifts the last plan one step (warm start), puts the measured state at its
start and runs `iterations` SQP iterations of `unicycle.planning.Planner` on the C model
(real-time iteration: one by default, no line search), then applies the first torque.
The controller reads the full state: on the gymnasium envs it is a privileged expert
(`MPC.policy(env)`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .model import IDX, NQ, _real_vector
from .planning import TILT_MAX, Planner

_FREE = [IDX[n] for n in ("psi", "alpha", "gamma", "beta", "eta")]
#: what counts as a miss of the predicted state (z units: rad, rad/s); psi and eta free
#: the wheel-rate grid (rad/s) of the conserved rows (one per commanded speed; a ramp
#: would otherwise linearize at every step)
ROW_STEP = 0.05
#: the time constant (s) of the speed the path reference assumes, from the robot's to the command
SPEED_LAG = 1.0
#: a path MPC commanded faster than this (m/s) raises its reference speed from the robot's at
#: `speed_ramp` m/s^2 instead of asking for the whole speed at once: from rest at 1.3 m/s the
#: step swerved 0.76 m off a line in the first 2 s, the ramp 0.08 m (docs/motion.md)
RAMP_ABOVE = 0.8
_MISS_SCALE = np.array([np.inf, 0.02, 0.02, 0.02, np.inf, 1.0, 0.2, 0.2, 0.2, 1.0])


def conserved_row(model, actuation: str, psid: float) -> np.ndarray:
    """The row v (10,) with v . z conserved by the linearization about the riding
    equilibrium at wheel rate `psid`: the left null vector of [A B] (scaled to v[9] = 1),
    the vertical angular momentum plus f_alpha times the heading, which no motor torque
    changes (internal torques; only the yaw friction does, through alpha). A reference
    state must lie on its current value, or the tracking cost fights physics: that sets
    the turntable rate eta' a held heading needs."""
    from .linearize import equilibrium, linearize

    z0, u0 = equilibrium(model, actuation, psid=psid)
    lin = linearize(model, actuation, z0, u0)
    _, s, vt = np.linalg.svd(np.hstack([lin.A, lin.B]).T)
    v = vt[-1]
    if not s[-1] < 1e-9 * s[0]:
        raise RuntimeError(f"MPC: no conserved direction at psi' = {psid}")
    return v / v[9]


def wrap(angle: float) -> float:
    """The angle in [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


class MPC:
    """A controller for `simulate(controller, t_final, dt=0.01)`: a callable
    ``(t, q, qd) -> u`` with an `actuation` attribute.

    speed: commanded forward speed r_w psi' (m/s); heading: commanded yaw alpha (rad), any
    angle: the robot takes the shorter way round from its yaw when the command is given
    (choosing once, and holding that target, unwrapped, until the next command).
    horizon: seconds planned ahead (default 1 s = 100 steps of `dt`); dt: the control step,
    which `simulate` takes from the controller; iterations: SQP iterations per control step;
    first_iterations: on the first call (a cold start); max_iterations: what a call takes
    when the measured state misses the last plan's prediction of it by more than
    `miss_tol` times `_MISS_SCALE` (0.02 rad on the angles, 0.2 rad/s on the rates: a push),
    within the 10 ms real-time budget at N = 100. filter_gain: None (the state is read as
    given), or the gain in (0, 1] of a fixed-gain observer on the measured state (predicted
    by the last plan; docs/motion.md's noise figures). tilt_limit: the tilt bound of the
    plans (rad, the envs' fall limit 0.5 by default), also the fall limit `simulate` uses
    for this controller. speed_ramp: a path MPC commanded faster than `RAMP_ABOVE` (0.8 m/s)
    raises its reference speed from the robot's at this acceleration (m/s^2; None: the whole
    command at once), which bounds the swerve of a fast start (docs/motion.md). Other keyword
    options go to `Planner` (weights, torque limits, solver).
    `solve_times` collects the wall time of every call's solve (s), `solve_cpu_times` the
    CPU time of the calling thread (what the solve costs when a shared machine preempts it).
    An MPC pickles (to send it to a subprocess): its planner's C workspace is made again.
    """

    def __init__(self, speed: float = 0.0, heading: float = 0.0, actuation: str = "pattern2",
                 horizon: float = 1.0, dt: float = 0.01, iterations: int = 1,
                 first_iterations: int = 10, tilt_limit: float = TILT_MAX,
                 max_iterations: int = 5, miss_tol: float = 1.0, path=None,
                 converge_time: float = 1.0, filter_gain: float | None = None,
                 speed_ramp: float | None = 0.5, **options):
        if "tilt_max" in options:
            raise ValueError("tilt_max: MPC takes tilt_limit (rad), the plans' bound and the "
                             "fall limit of simulate")
        for name, v in (("iterations", iterations), ("first_iterations", first_iterations),
                        ("max_iterations", max_iterations)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        if path is not None:
            from .paths import Path
            if not isinstance(path, Path):
                raise ValueError(f"path: expected a unicycle.paths path (Line(), Circle(r), "
                                 f"FigureEight(r), Waypoints(points)), got {path!r}")
            if heading != 0.0:
                raise ValueError("heading: a path MPC takes its headings from the path")
        if not (isinstance(converge_time, (int, float)) and converge_time > 0):
            raise ValueError(f"converge_time: expected a time > 0 s, got {converge_time!r}")
        self.path, self.converge_time = path, float(converge_time)
        self.label = "MPC" if path is None else f"MPC on {type(path).__name__}"
        if filter_gain is not None and not (isinstance(filter_gain, (int, float))
                                            and 0 < filter_gain <= 1):
            raise ValueError(f"filter_gain: expected None or a number in (0, 1], got "
                             f"{filter_gain!r}")
        self.filter_gain = filter_gain
        if speed_ramp is not None and not (isinstance(speed_ramp, (int, float))
                                           and not isinstance(speed_ramp, bool)
                                           and 0 < speed_ramp < math.inf):
            raise ValueError(f"speed_ramp: expected None or an acceleration > 0 m/s^2, got "
                             f"{speed_ramp!r}")
        self.speed_ramp = None if speed_ramp is None else float(speed_ramp)
        self._ramp = None        # the ramped reference speed, from the robot's at the start
        self._s = None           # the arc length of the closest path point (path following)
        self._lap = 0.0          # the multiple of 2 pi between the robot's yaw and the path's
        self.planner = Planner(speed, heading, actuation, horizon=horizon, dt=dt,
                               tilt_max=tilt_limit, **options)
        self._speed = self.planner.speed   # the command (a path MPC may ramp towards it)
        self.actuation = actuation
        self.dt = self.planner.dt
        self.tilt_limit = self.planner.tilt_max
        self.iterations, self.first_iterations = int(iterations), int(first_iterations)
        self.max_iterations = max(int(max_iterations), self.iterations)
        if not (isinstance(miss_tol, (int, float)) and miss_tol > 0):
            raise ValueError(f"miss_tol: expected a number > 0, got {miss_tol!r}")
        self.miss_tol = float(miss_tol)
        #: SQP iterations of each call (more than `iterations` after a push)
        self.iteration_counts: list[int] = []
        self.solve_times: list[float] = []
        self.solve_cpu_times: list[float] = []
        self._started = False
        self._target = None      # the unwrapped heading the robot turns to (chosen at a call)
        self._rows: dict = {}    # conserved_row per commanded wheel rate

    @property
    def command(self) -> tuple[float, float]:
        """The current command (speed in m/s, heading in rad as given to `set_command`)."""
        return self._speed, self.planner.heading

    @property
    def target_heading(self) -> float | None:
        """The unwrapped yaw the robot is turning to (None before the first call after a
        new heading command): the command plus the multiple of 2 pi nearest the yaw at
        that call."""
        return self._target

    @property
    def reference(self) -> tuple[float, float]:
        """What the last call rode to: (speed in m/s, unwrapped heading in rad; a path's
        heading at the closest point plus the lateral correction). `simulate` records it
        per step as `Trajectory.command`."""
        z = self.planner._stages[0] if self.planner._stages is not None else self.planner.zref
        return self.planner.speed, float(z[1])

    def set_command(self, speed: float, heading: float = 0.0) -> None:
        """Change the command: forward speed (m/s) and heading (rad, any angle). A new
        heading is taken the shorter way round from the yaw at the next call; the same
        heading again keeps the turn already chosen (so a policy may set it every step).
        A path MPC takes the speed only (its headings are the path's)."""
        if self.path is not None and heading != 0.0:
            raise ValueError("heading: a path MPC takes its headings from the path")
        new_heading = float(heading) != self.planner.heading
        self.planner.set_command(speed, heading)
        self._speed = float(speed)
        if new_heading:
            self._target = None

    def reset(self) -> None:
        """Forget the warm start and the chosen turn (a new episode)."""
        self.planner.reset()
        self._started = False
        self._target = None
        self._s = None
        self._ramp = None

    def __call__(self, t, q, qd) -> np.ndarray:
        t0, c0 = time.perf_counter(), time.thread_time()
        q, qd = _real_vector(q, "q"), _real_vector(qd, "qd")  # named, before any indexing
        if self.filter_gain is not None and self._started:
            q, qd = self._filtered(q, qd)
        # the commanded heading nearest the yaw when it was commanded, then held: choosing
        # anew at every call flips the target when the turn passes half a circle
        if self.path is not None and self.speed_ramp is not None:
            self._ramp_speed(float(qd[IDX["psi"]]))
        alpha = float(q[IDX["alpha"]])
        if self._target is None:
            self._target = alpha + wrap(self.planner.heading - alpha)
        zref = self.planner.zref
        zref[1] = self._target
        # the turntable rate consistent with the conserved momentum at the reference
        # (docs/motion.md: a held heading keeps the turntable turning)
        key = round(float(zref[5]) / ROW_STEP) * ROW_STEP   # ramps: a row per 0.05 rad/s
        if key not in self._rows:
            self._rows[key] = conserved_row(self.planner.model, self.actuation, key)
        v = self._rows[key]
        z = np.concatenate([q[_FREE], qd[_FREE]])
        if self.path is not None:
            self.planner.set_reference(self._path_reference(q, z, v))
        else:
            zref[9] = 0.0
            zref[9] = float(v @ z - v @ zref)
        if self._started:
            self.planner.shift()
            # a push (or a model error) shows as the measured state leaving the plan's
            # prediction of it: then take more iterations, all in one C call, to
            # re-plan from there (each ~1.5 ms at N = 100)
            miss = float(np.max(np.abs(z - self._predicted) / _MISS_SCALE))
            n = self.max_iterations if miss > self.miss_tol else self.iterations
            u = self.planner.solve(q, qd, n, line_search=False)
            self.iteration_counts.append(n)
        else:
            u = self.planner.solve(q, qd, self.first_iterations, line_search=True)
            self.iteration_counts.append(self.planner.info["iterations"])
            self._started = True
        self._predicted = self.planner.arrays()["z"][1]
        self.solve_times.append(time.perf_counter() - t0)
        self.solve_cpu_times.append(time.thread_time() - c0)
        return u  # strictly inside the torque bounds: the planner's barrier keeps its iterate there

    def _ramp_speed(self, psid):
        """A path MPC's reference speed: the command when it is at most `RAMP_ABOVE`; above,
        from the robot's forward speed at the first call (at least 0) up by `speed_ramp` dt
        per call to the command (a lower command is taken at once)."""
        cmd = self._speed
        if cmd <= RAMP_ABOVE:
            v = cmd
        else:
            start = max(self.planner.params.r_w * psid, 0.0) if self._ramp is None else self._ramp
            v = min(cmd, start + self.speed_ramp * self.dt)
        self._ramp = v
        if v != self.planner.speed:
            self.planner.set_command(v, self.planner.heading)

    def _filtered(self, q, qd):
        """The state estimate of a noisy measurement: the last plan's prediction of this
        state (one exact step of the model under the torque applied) corrected by
        `filter_gain` times the measured innovation (a fixed-gain observer), made a
        consistent state again."""
        z = np.concatenate([q[_FREE], qd[_FREE]])
        zh = self._predicted + self.filter_gain * (z - self._predicted)
        model = self.planner.model
        qh = model.assemble(psi=zh[0], alpha=zh[1], gamma=zh[2], beta=zh[3], eta=zh[4])
        qh[IDX["x0"]], qh[IDX["y0"]] = q[IDX["x0"]], q[IDX["y0"]]
        return qh, model.consistent_velocity(qh, *zh[5:])

    def _path_reference(self, q, z, v):
        """The stage references of path following: along the horizon the path's heading
        and yaw rate at the arc length the commanded speed reaches, the lean of a steady
        turn there, and a heading offset that closes the lateral error e as
        e exp(-t / converge_time); the turntable rate on the conserved momentum."""
        p, N, dt = self.planner, self.planner.steps, self.planner.dt
        xy = np.array([q[IDX["x0"]], q[IDX["y0"]]])
        s0, e, h0 = self.path.errors(xy, self._s)
        if self._s is None:      # the path's heading nearest the robot's yaw, held
            self._lap = 2 * math.pi * round((float(q[IDX["alpha"]]) - h0) / (2 * math.pi))
        self._s = s0
        speed = p.speed
        t = np.arange(N + 1) * dt
        # the arc the robot covers: from its speed now towards the command (time constant
        # SPEED_LAG), so that a start from rest does not leave the reference ahead of it
        v_now = p.params.r_w * float(z[5])
        s = s0 + speed * t + (v_now - speed) * SPEED_LAG * (1 - np.exp(-t / SPEED_LAG))
        vt = speed + (v_now - speed) * np.exp(-t / SPEED_LAG)
        heading = self.path.heading(s) + self._lap
        kappa = self.path.curvature(s)
        tau = self.converge_time
        vmin = max(abs(speed), 0.1)
        ez = e * np.exp(-t / tau)
        correct = np.arcsin(np.clip(-ez / (tau * vmin), -0.8, 0.8))   # de/dt = v sin(offset)
        Z = np.tile(p.zref, (N + 1, 1))
        Z[:, 1] = heading + correct
        Z[:, 6] = vt * kappa
        # leaning into the turn (gamma > 0 leans right): centripetal balance
        Z[:, 2] = -np.arctan(vt**2 * kappa / p.params.g)
        Z[:, 9] = 0.0
        Z[:, 9] = v @ z - Z @ v
        return Z

    def policy(self, env):
        """A function ``obs -> action`` for a `unicycle/Ride-v0/v1/v2` or `Balance` env (a
        single `UnicycleEnv`, unwrapped or not): it reads the env's full state and command
        (privileged) and returns the action in the env's units (raw N m, or fractions of
        the torque limits when the env's actions are normalized)."""
        return _EnvPolicy(self, env)


class _EnvPolicy:
    def __init__(self, mpc: MPC, env):
        self.mpc, self.sim = mpc, env.unwrapped.sim
        if self.sim.n != 1:
            raise ValueError("MPC.policy: expected a single env (UnicycleEnv), got a batch of "
                             f"{self.sim.n}")
        if self.sim.actuation != mpc.actuation:
            raise ValueError(f"MPC.policy: the env's actuation is {self.sim.actuation!r}, the "
                             f"MPC's {mpc.actuation!r}")
        if abs(self.sim.control_dt - mpc.dt) > 1e-12:
            raise ValueError(f"MPC.policy: the env's control step is {self.sim.control_dt} s, "
                             f"the MPC's dt {mpc.dt} s")
        self._steps = None

    def __call__(self, obs=None):
        sim = self.sim
        x = np.asarray(sim.batch.state[0], dtype=np.float64)
        pathed = sim.task_config.name == "Path"
        steps = int(sim.steps[0])
        if self._steps is None or steps <= self._steps - 1 or steps == 0:
            self.mpc.reset()                 # a new episode: no warm start across it
            if pathed:                       # Path-v1: this episode's path
                self.mpc.path = sim.task_config.paths[0]
        if pathed:
            self.mpc.set_command(float(sim.command[0, 0]))
        else:
            self.mpc.set_command(float(sim.command[0, 0]), float(sim.command[0, 1]))
        self._steps = steps
        u = self.mpc(0.0, x[:NQ], x[NQ:])
        if sim.normalized_actions:
            return (u / sim.torque_limit).astype(np.float32)
        return u.astype(np.float32)
