"""Many unicycles stepped together in C: the batch engine's Python face."""

from __future__ import annotations

import numpy as np

from . import _core
from .model import actuation_code
from .params import _SCALARS_HEAD, _SCALARS_TAIL, _TRIPLES, FIELDS, NPARAM, Params

SOLVERS = {"dense": _core.SOLVER_DENSE, "klu": _core.SOLVER_KLU}
#: the faster solver on the benchmark (docs/performance.md): dense at every n
DEFAULT_SOLVER = "dense"

#: Batch.status codes (csrc/unicycle.h ucStatus)
STATUS = {
    0: "ok",
    1: "nonfinite",   # a state, torque or result became NaN or infinite
    2: "solve",       # the KKT system could not be factored (|gamma| -> pi/2)
    3: "projection",  # loop closure could not be restored
    4: "fall",        # |gamma| or |beta| passed tilt_limit
}

_OFFSET = {}
_k = 0
for _name in _SCALARS_HEAD:
    _OFFSET[_name] = (_k, 1)
    _k += 1
for _name in _TRIPLES:
    _OFFSET[_name] = (_k, 3)
    _k += 3
for _name in _SCALARS_TAIL:
    _OFFSET[_name] = (_k, 1)
    _k += 1
assert _k == NPARAM == len(FIELDS)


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
            if name not in _OFFSET:
                raise ValueError(f"params: unknown field {name!r}; expected Params fields")
            k, width = _OFFSET[name]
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
            k, width = _OFFSET[name]
            table[:, k:k + width] = a.reshape(n, width)
        return table
    a = np.asarray(params, dtype=np.float64)
    if a.shape not in ((NPARAM,), (n, NPARAM)):
        raise ValueError(f"params: expected None, Params, a dict, or an array of shape "
                         f"({NPARAM},) or ({n}, {NPARAM}); got shape {a.shape}")
    return a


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
                or threads < 1:
            raise ValueError(f"threads: expected None or an int >= 1, got {threads!r}")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)):
            raise TypeError(f"substeps: expected an int, got {substeps!r}")
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise TypeError(f"dt: expected a number, got {dt!r}") from None
        solver = DEFAULT_SOLVER if solver is None else solver
        if solver not in SOLVERS:
            raise ValueError(f"solver: expected one of {sorted(SOLVERS)} or None, got {solver!r}")
        try:
            gmax, bmax = (float(v) for v in tilt_limit)
        except (TypeError, ValueError):
            raise TypeError(f"tilt_limit: expected (gamma_max, beta_max), got {tilt_limit!r}") \
                from None
        super().__init__(n, params_table(n, params), dt, int(substeps),
                         actuation_code(actuation), int(threads), SOLVERS[solver], gmax, bmax,
                         controller)
        self._actuation = actuation
        self._solver = solver

    @property
    def actuation(self) -> str:
        return self._actuation

    @property
    def solver(self) -> str:
        return self._solver

    def step_jacobians(self, u, full=False):
        """Exact step Jacobians of every env at its current state under torques u (n, nu),
        with the batch's dt and substeps: (A (n, 10, 10), B (n, 10, nu), status (n,)), as
        `Model.step_jacobians` env by env, split over `threads` with the GIL released.
        status is 0 where the Jacobian was computed, else the failure's `STATUS` code (that
        env's rows are then meaningless; others are unaffected). With ``full=True``:
        (A, B, P (n, 2, 10 + nu), x_next (n, 22), status). The batch is not changed."""
        A, B, P, xn, status = _core.batch_step_jacobians(self, u)
        return (A, B, P, xn, status) if full else (A, B, status)

    def params_of(self, i: int) -> Params:
        """The parameters of env `i` (for a per-env `Model`)."""
        table = self.params_array
        return Params.from_array(table if table.ndim == 1 else table[i])

    def __repr__(self):
        return (f"Batch(n={self.n}, dt={self.dt}, substeps={self.substeps}, "
                f"actuation={self.actuation!r}, solver={self.solver!r}, threads={self.threads})")
