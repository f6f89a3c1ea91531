"""Model-predictive control: `MPC(speed, heading)` rides to a commanded forward speed and
heading by re-planning over a receding horizon at every control step.

Each call shifts the last plan one step (warm start), puts the measured state at its
start and runs `iterations` SQP iterations of `unicycle.plan.Planner` on the C model
(real-time iteration: one by default, no line search), then applies the first torque.
The controller reads the full state: on the gymnasium envs it is a privileged expert
(`MPC.policy(env)`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .model import IDX, NQ
from .plan import Planner


class MPC:
    """A controller for `simulate(controller, t_final, dt=0.01)`: a callable
    ``(t, q, qd) -> u`` with an `actuation` attribute.

    speed: commanded forward speed r_w psi' (m/s); heading: commanded yaw alpha (rad).
    horizon: steps of `dt` planned ahead (default 100 = 1 s); iterations: SQP iterations
    per control step; first_iterations: on the first call (a cold start). Other keyword
    options go to `Planner` (weights, torque limits, tilt bound, solver).
    `solve_times` collects the wall time of every call's solve (s), `solve_cpu_times` the
    CPU time of the calling thread (what the solve costs when a shared machine preempts it).
    """

    def __init__(self, speed: float, heading: float, actuation: str = "pattern2",
                 horizon: int = 100, dt: float = 0.01, iterations: int = 1,
                 first_iterations: int = 10, **options):
        for v, name in ((iterations, "iterations"), (first_iterations, "first_iterations")):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) \
                    or not 0 <= v <= 1_000_000:
                raise ValueError(f"{name}: expected an int in 0..1000000, got {v!r}")
        self.planner = Planner(speed, heading, actuation, horizon=horizon, dt=dt, **options)
        self.actuation = actuation
        self.dt = dt
        self.iterations, self.first_iterations = int(iterations), int(first_iterations)
        self.solve_times: list[float] = []
        self.solve_cpu_times: list[float] = []
        self._started = False

    @property
    def command(self) -> tuple[float, float]:
        return self.planner.speed, self.planner.heading

    def set_command(self, speed: float, heading: float) -> None:
        self.planner.set_command(speed, heading)

    def reset(self) -> None:
        """Forget the warm start (a new episode)."""
        self.planner.reset()
        self._started = False

    def __call__(self, t, q, qd) -> np.ndarray:
        t0, c0 = time.perf_counter(), time.thread_time()
        # the commanded heading nearest the current yaw (the env wraps heading_err likewise)
        alpha = float(q[IDX["alpha"]])
        err = (self.planner.heading - alpha + math.pi) % (2 * math.pi) - math.pi
        self.planner.zref[1] = alpha + err
        if self._started:
            self.planner.shift()
            u = self.planner.solve(q, qd, self.iterations, line_search=False)
        else:
            u = self.planner.solve(q, qd, self.first_iterations, line_search=True)
            self._started = True
        self.solve_times.append(time.perf_counter() - t0)
        self.solve_cpu_times.append(time.thread_time() - c0)
        return u  # strictly inside the torque bounds: the planner's barrier keeps its iterate there

    def policy(self, env):
        """A function ``obs -> action`` for a `unicycle/Ride-v0` or `Balance-v0` env (a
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
        self.mpc.set_command(float(sim.command[0, 0]), float(sim.command[0, 1]))
        steps = int(sim.steps[0])
        if self._steps is None or steps <= self._steps - 1 or steps == 0:
            self.mpc.reset()                 # a new episode: no warm start across it
        self._steps = steps
        u = self.mpc(0.0, x[:NQ], x[NQ:])
        if sim.normalized_actions:
            return (u / sim.torque_limit).astype(np.float32)
        return u.astype(np.float32)
