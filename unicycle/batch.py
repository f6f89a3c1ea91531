"""Many unicycles stepped together in C: the batch engine's Python face."""

from __future__ import annotations

import math

import numpy as np

from . import _core
from .control import _CController
from .model import actuation_code, check_substeps
from .params import LAYOUT, NPARAM, Params

SOLVERS = {"dense": _core.SOLVER_DENSE, "klu": _core.SOLVER_KLU}
#: the faster solver on the benchmark (docs/performance.md): dense at every n
DEFAULT_SOLVER = "dense"

#: Batch.status codes -> names, the core's one status table (csrc/model.c; `MEANINGS`
#: says what each means): 0 ok, 1 nonfinite, 2 solve, 3 projection, 4 fell (past
#: tilt_limit); 5..8 are the constructor's (param, assembly, argument, memory)
STATUS = {code: name for code, (name, _) in enumerate(_core.STATUS)}
MEANINGS = {code: meaning for code, (_, meaning) in enumerate(_core.STATUS)}


def params_table(n: int, params=None) -> np.ndarray:
    """The (37,) or (n, 37) float64 parameter layout of `params`.

    `params`: None (Table 1), a `Params`, an (n, 37) or (37,) array, or a dict of
    Params field names to a scalar or an array of shape (n,) (triples: a 3-tuple
    or an (n, 3) array). Only per-env fields make the table (n, 37)."""
    if params is None:
        return Params().to_array()
    if isinstance(params, Params):
        return params.to_array()
    if isinstance(params, dict):
        base = Params().to_array()
        per_env = {}
        for name, v in params.items():
            if name not in LAYOUT:
                raise ValueError(f"params: unknown field {name!r}; expected Params fields")
            k, width = LAYOUT[name]
            a = np.asarray(v, dtype=np.float64)
            if width == 1 and a.shape == ():
                base[k] = a
            elif width == 3 and a.shape == (3,):
                base[k:k + 3] = a
            elif (width == 1 and a.shape == (n,)) or (width == 3 and a.shape == (n, 3)):
                per_env[name] = a
            else:
                want = "a scalar or shape (n,)" if width == 1 else "a 3-tuple or shape (n, 3)"
                raise ValueError(f"params[{name!r}]: expected {want} with n = {n}, got "
                                 f"shape {a.shape}")
        # checked by Params for a clear message; per-env rows are checked in C
        Params.from_array(base)
        if not per_env:
            return base
        table = np.tile(base, (n, 1))
        for name, a in per_env.items():
            k, width = LAYOUT[name]
            table[:, k:k + width] = a.reshape(n, width)
        return table
    if isinstance(params, (str, bytes)):
        raise TypeError(f"params: expected None, Params, a dict or an array, got {params!r}")
    try:
        a = np.asarray(params, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"params: expected None, Params, a dict or an array of numbers, got "
                        f"{type(params).__name__}") from None
    if a.shape not in ((NPARAM,), (n, NPARAM)):
        raise ValueError(f"params: expected None, Params, a dict, or an array of shape "
                         f"({NPARAM},) or ({n}, {NPARAM}); got shape {a.shape}")
    return a


def _tilt(v, name):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name}: expected a number (rad), got {type(v).__name__}")
    if not float(v) > 0:
        raise ValueError(f"{name}: expected an angle > 0 rad (inf: no limit), got {v!r}")
    return float(v)



def check_step(dt, substeps):
    """(float dt, int substeps) of a control step, refused by name: substeps an int in
    1..1e6, dt a finite number > 0 (Batch and the differentiable step share it)."""
    substeps = check_substeps(substeps)
    # a bool is an int to Python and a str converts: neither is a time step
    if isinstance(dt, (bool, np.bool_, str, bytes)):
        raise TypeError(f"dt: expected a number (s), got {dt!r}")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise TypeError(f"dt: expected a number, got {dt!r}") from None
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt: expected a finite time step > 0, got {dt!r}")
    return dt, int(substeps)

class Batch(_core.Batch):
    """n unicycles with one (n, 22) state array, stepped in place by one C call.

    ``state`` (q then qd), ``time``, ``status`` (0 = healthy, else a `STATUS` code; a
    nonzero env is frozen until reset) and ``reset_state`` are NumPy views of the C
    memory, not copies. ``step(actions, reset_mask=None)`` advances every healthy env by
    `dt` (Runge-Kutta-Gill, `substeps`, projection) with the GIL released, split over
    `threads`; results are bit-identical for any thread count and equal to
    `Model.step` env by env.
    """

    def __init__(self, n, params=None, dt=1e-3, substeps=1, actuation="pattern2", threads=None,
                 solver=None, tilt_limit=(1.0, 1.0), controller=None):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
            raise TypeError(f"n: expected an int, got {type(n).__name__}")
        n = int(n)
        if n < 1:
            raise ValueError(f"n: expected >= 1 environments, got {n}")
        if threads is None:
            threads = 0
        elif isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) \
                or not 1 <= threads <= _core.MAX_THREADS:
            raise ValueError(f"threads: expected None or an int in 1..{_core.MAX_THREADS}, got "
                             f"{threads!r}")
        dt, substeps = check_step(dt, substeps)
        solver = DEFAULT_SOLVER if solver is None else solver
        if solver not in SOLVERS:
            raise ValueError(f"solver: expected one of {sorted(SOLVERS)} or None, got {solver!r}")
        try:
            gmax, bmax = (float(v) for v in tilt_limit)
        except (TypeError, ValueError):
            raise TypeError(f"tilt_limit: expected (gamma_max, beta_max), got {tilt_limit!r}") \
                from None
        if not (gmax > 0 and bmax > 0):
            raise ValueError(f"tilt_limit: expected two angles > 0 (rad), got {tilt_limit!r}")
        if controller is not None and not isinstance(controller, _CController):
            raise TypeError(f"controller: expected None or a controller that runs in C "
                            f"(unicycle.Pattern1, Pattern2, Linear), got "
                            f"{type(controller).__name__}")
        super().__init__(n, params_table(n, params), dt, int(substeps),
                         actuation_code(actuation), int(threads), SOLVERS[solver], controller)
        self.gamma_max, self.beta_max = gmax, bmax
        self._actuation = actuation
        self._solver = solver
        self._has_controller = controller is not None

    @property
    def actuation(self) -> str:
        return self._actuation

    @property
    def tilt_limit(self) -> tuple[float, float]:
        """(gamma_max, beta_max), rad: the roll and pitch beyond which an env falls."""
        return (self.gamma_max, self.beta_max)

    # the C members, checked: NaN would switch fall detection off without a word
    @property
    def gamma_max(self) -> float:
        """Roll limit, rad (> 0; inf: never falls sideways)."""
        return _core.Batch.gamma_max.__get__(self)

    @gamma_max.setter
    def gamma_max(self, v):
        _core.Batch.gamma_max.__set__(self, _tilt(v, "gamma_max"))

    @property
    def beta_max(self) -> float:
        """Pitch limit, rad (> 0; inf: never falls forward)."""
        return _core.Batch.beta_max.__get__(self)

    @beta_max.setter
    def beta_max(self, v):
        _core.Batch.beta_max.__set__(self, _tilt(v, "beta_max"))

    @property
    def has_controller(self) -> bool:
        """step() may omit actions: the batch runs its C controller."""
        return getattr(self, "_has_controller", False)

    @property
    def threads(self) -> int:
        """Worker threads used by step, 1..max_threads (results are the same for any)."""
        return self._threads

    @threads.setter
    def threads(self, t):
        if isinstance(t, bool) or not isinstance(t, (int, np.integer)) \
                or not 1 <= t <= self.max_threads:
            raise ValueError(f"threads: expected 1 to {self.max_threads} (the count the batch "
                             f"was made for), got {t!r}")
        self._threads = int(t)

    @property
    def solver(self) -> str:
        return self._solver

    def _index(self, index):
        """None, a bool mask (n,) or integer indices -> None or int64 indices, checked."""
        if index is None:
            return None
        a = np.asarray(index)
        a = a.reshape(1) if a.ndim == 0 else a
        if a.ndim != 1:
            raise ValueError("index: expected a 1-d bool mask or integer indices")
        if a.dtype == np.bool_:
            if a.shape != (self.n,):
                raise ValueError(f"index: a bool mask must have shape ({self.n},)")
            return np.flatnonzero(a)
        if a.dtype.kind not in "iu" and a.size > 0:
            raise TypeError("index: expected a bool mask or integer indices")
        out = a.astype(np.int64)
        bad = out[(out < 0) | (out >= self.n)]
        if bad.size:
            raise IndexError(f"index: {bad[0]} is out of range for {self.n} environments")
        return out

    def reset(self, index=None, state=None):
        """Envs `index` (None: all; a bool mask or indices) to `state` ((k, 22) or (22,);
        None: assembled upright at rest), time 0, status 0."""
        index = self._index(index)
        if state is not None and np.ndim(state) == 1:  # one state for all k
            state = np.broadcast_to(state, (self.n if index is None else len(index), len(state)))
        super().reset(index, state)

    def assemble(self, index, free):
        """(k, 22) states of envs `index` (None: all; a mask or indices), each with its own
        parameters, loops closed at `free` (k, 10): psi, alpha, gamma, beta, eta, then their
        rates (x0 = y0 = 0), dependent rates completed. Changes nothing."""
        return super().assemble(self._index(index), free)

    def step_jacobians(self, u, full=False, wrt_params=False):
        """Exact step Jacobians of every env at its current state under torques u (n, nu),
        with the batch's dt and substeps: (A (n, 10, 10), B (n, 10, nu), status (n,)), as
        `Model.step_jacobians` env by env, split over `threads` with the GIL released.
        status is 0 where the Jacobian was computed, else the failure's `STATUS` code (that
        env's rows are then meaningless; others are unaffected). With ``full=True``:
        (A, B, P (n, 2, 10 + nu), x_next (n, 22), status). The batch is not changed.
        With ``wrt_params=True`` S (n, 12, 37) = ds+/dp of each env in its own parameters
        (`Model.step_jacobians(..., wrt_params=True)`) follows B (and P when full):
        (A, B, S, status) or (A, B, P, S, x_next, status)."""
        A, B, P, xn, status, S = super().step_jacobians(u, bool(wrt_params))
        if wrt_params:
            return (A, B, P, S, xn, status) if full else (A, B, S, status)
        return (A, B, P, xn, status) if full else (A, B, status)

    def step_vjp(self, u, g, full=False, wrt_params=False):
        """Reverse mode of `step_jacobians`: (gs (n, 12), gu (n, nu), status (n,)), env i's
        gs = (ds+/ds)^T g[i] and gu = (ds+/du)^T g[i] at its current state under torques
        u (n, nu), s the 12-state (x0, y0, z) (`unicycle.linearize.DIFF_STATES`), g (n, 12)
        cotangents of s+ (docs/gradients.md), threads, the GIL released. status as in
        `step_jacobians` (a failed env's rows are meaningless; others unaffected). With
        ``full=True``: (gs, gu, x_next (n, 22), status). The batch is not changed.
        With ``wrt_params=True`` gp (n, 37) = (ds+/dp)^T g[i] of each env in its own
        parameters (docs/gradients.md, "Parameter gradients") follows gu: (gs, gu, gp,
        status) or (gs, gu, gp, x_next, status); a failed env's gp row is as its gs row."""
        gs, gu, xn, status, gp = super().step_vjp(u, g, bool(wrt_params))
        if wrt_params:
            return (gs, gu, gp, xn, status) if full else (gs, gu, gp, status)
        return (gs, gu, xn, status) if full else (gs, gu, status)

    def params_of(self, i: int) -> Params:
        """The parameters of env `i` (for a per-env `Model`)."""
        table = self.params_array
        return Params.from_array(table if table.ndim == 1 else table[i])

    def __repr__(self):
        return (f"Batch(n={self.n}, dt={self.dt}, substeps={self.substeps}, "
                f"actuation={self.actuation!r}, solver={self.solver!r}, threads={self.threads})")
