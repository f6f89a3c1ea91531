"""The NumPy engine behind `unicycle.torch.step` (and the checks `unicycle.jax` shares):
one control step of n envs on the 12-state s = (x0, y0, z) (`linearize.DIFF_STATES`) and
the exact vector-Jacobian product of that step. No torch or jax here.

A step assembles each env's 22-state from s (`Batch.assemble`: the knees closed, knees in
front; the dependent rates from the velocity constraints), sets (x0, y0), runs the batch
step (`Batch.step`: the same bits as `Model.step`) and selects s' from the result. The
batches are cached per (n, dt, substeps, actuation, parameters), with a lock each, so a
training loop pays their set-up once.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

from .batch import STATUS, Batch, params_table
from .linearize import DIFF_IDX
from .model import ACTUATORS

NS = 12
#: the ucStatus code of a non-finite state or torque
NONFINITE = next(c for c, name in STATUS.items() if name == "nonfinite")
_CACHE_SIZE = 8
_cache: OrderedDict = OrderedDict()
_cache_lock = threading.Lock()


def check_options(dt, actuation, substeps):
    """(dt, substeps, nu) checked, the messages naming the argument."""
    if actuation not in ACTUATORS:
        raise ValueError(f"actuation: expected one of {sorted(ACTUATORS)}, got {actuation!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)):
        raise TypeError(f"substeps: expected an int, got {substeps!r}")
    if not 1 <= substeps <= 1_000_000:
        raise ValueError(f"substeps: expected 1 <= substeps <= 1000000, got {substeps}")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise TypeError(f"dt: expected a number, got {dt!r}") from None
    if not (dt > 0 and np.isfinite(dt)):
        raise ValueError(f"dt: expected a finite time step > 0, got {dt!r}")
    return dt, int(substeps), len(ACTUATORS[actuation])


def batch_for(n, dt, actuation, substeps, params):
    """(batch, lock): the cached Batch of n envs for these options (no tilt limit: the
    differentiable step never 'falls', it only fails on non-finite numbers, a singular
    KKT system or a loop that cannot be re-closed)."""
    table = params_table(n, params)
    key = (n, dt, actuation, substeps, table.shape, table.tobytes())
    with _cache_lock:
        hit = _cache.get(key)
        if hit is not None:
            _cache.move_to_end(key)
            return hit
    b = Batch(n, params=table, dt=dt, substeps=substeps, actuation=actuation,
              tilt_limit=(np.inf, np.inf))
    hit = (b, threading.Lock())
    with _cache_lock:
        _cache[key] = hit
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return hit


def _assemble(b, s, status):
    """The (n, 22) states of the 12-states s; rows whose status is already nonzero, or
    that cannot be assembled, get zeros and their status."""
    free = np.ascontiguousarray(s[:, 2:])
    ok = status == 0
    free[~ok] = 0.0
    try:
        x = b.assemble(None, free)
    except (FloatingPointError, ValueError):
        # one env cannot be closed: find which, env by env (rare; the others unaffected)
        x = np.zeros((len(s), 22))
        for i in np.flatnonzero(ok):
            try:
                x[i] = b.assemble([i], free[i:i + 1])[0]
            except (FloatingPointError, ValueError):
                status[i] = STATUS_ASSEMBLY
    x[:, :2] = np.where(status[:, None] == 0, s[:, :2], 0.0)
    return x


STATUS_ASSEMBLY = next(c for c, name in STATUS.items() if name == "assembly")


def check_arrays(s, u, nu):
    """s (n, 12), u (n, nu) as C-contiguous float64 NumPy arrays (no copy if they are)."""
    s = np.ascontiguousarray(s, dtype=np.float64)
    u = np.ascontiguousarray(u, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != NS or s.shape[0] < 1:
        raise ValueError(f"x: expected shape (n, {NS}) with n >= 1, got {s.shape}")
    if u.shape != (s.shape[0], nu):
        raise ValueError(f"u: expected shape ({s.shape[0]}, {nu}) for n = {s.shape[0]} and "
                         f"{nu} torques, got {u.shape}")
    return s, u


def start(b, s, u):
    """(x22 (n, 22), u (n, nu) with failed rows zeroed, status (n,) int32): the assembled
    start states; a row with a non-finite number, or that cannot be assembled, has its
    status set and zeros elsewhere."""
    status = np.where(np.isfinite(s).all(1) & np.isfinite(u).all(1), 0, NONFINITE)
    status = status.astype(np.int32)
    x = _assemble(b, s, status)
    if status.any():
        u = np.where(status[:, None] == 0, u, 0.0)
    return x, u, status


def step(s, u, dt=0.01, actuation="pattern2", substeps=1, params=None):
    """(s' (n, 12), status (n,) int32, x22 (n, 22) the start states, u): one control step.
    A failed env (status != 0) has NaN in its row of s'; the others are unaffected."""
    dt, substeps, nu = check_options(dt, actuation, substeps)
    s, u = check_arrays(s, u, nu)
    b, lock = batch_for(s.shape[0], dt, actuation, substeps, params)
    with lock:
        x, u, status = start(b, s, u)
        b.reset(None, x)
        b.status[:] = status
        b.step(u)
        out = b.state[:, DIFF_IDX]
        status = np.maximum(status, b.status)
    out[status != 0] = np.nan
    return out, status, x, u


def vjp(x, u, g, dt, actuation, substeps, params, status):
    """(gs (n, 12), gu (n, nu)): J^T g for the step from the 22-states x under u, by the
    C core's reverse mode (Batch.step_vjp). Envs whose forward step failed get zero rows."""
    n = u.shape[0]
    b, lock = batch_for(n, dt, actuation, substeps, params)
    g = np.ascontiguousarray(g, dtype=np.float64)
    with lock:
        b.reset(None, x)
        gs, gu, st = b.step_vjp(u, g)
    # an env that failed forward has no derivative: zero rows; one that fails only here
    # (a non-finite cotangent) gets NaN, as the arithmetic would
    failed = status != 0
    gs[(st != 0) & ~failed] = np.nan
    gu[(st != 0) & ~failed] = np.nan
    gs[failed] = 0.0
    gu[failed] = 0.0
    return gs, gu


def vjp_jacobians(x, u, g, dt, actuation, substeps, params, status):
    """(gs (n, 12), gu (n, nu)): J^T g for the step from the 22-states x under u, by the
    forward-mode step Jacobians (Batch.step_jacobians): J = [[I2, P_z], [0, A]] for s and
    [[P_u], [B]] for u. Failed envs get zero rows."""
    n, nu = u.shape
    b, lock = batch_for(n, dt, actuation, substeps, params)
    with lock:
        b.reset(None, x)
        A, B, P, _, st = b.step_jacobians(u, full=True)
    g = np.ascontiguousarray(g, dtype=np.float64)
    gxy, gz = g[:, :2], g[:, 2:]
    gs = np.empty((n, NS))
    gs[:, :2] = gxy
    gs[:, 2:] = np.einsum("nij,ni->nj", A, gz) + np.einsum("nij,ni->nj", P[:, :, :10], gxy)
    gu = np.einsum("nij,ni->nj", B, gz) + np.einsum("nij,ni->nj", P[:, :, 10:], gxy)
    bad = (st != 0) | (status != 0)
    gs[bad] = 0.0
    gu[bad] = 0.0
    return gs, gu
