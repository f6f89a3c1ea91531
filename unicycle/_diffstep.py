"""The NumPy engine behind `unicycle.torch.step` (and the checks `unicycle.jax` shares):
one control step of n envs on the 12-state s = (x0, y0, z) (`linearize.DIFF_STATES`) and
the exact vector-Jacobian product of that step. No torch or jax here.

A step assembles each env's 22-state from s (the bits of `uc_batch_assemble`: the knees
closed in front; the dependent rates from the velocity constraints), sets (x0, y0), runs
the batch step (the same bits as `Model.step`) and selects s', all in C on the batch's
threads and inside the SIMD lanes (csrc/diffstep.c, lanes/assemble.inl's diff_step_group:
the 22-states never reach memory); the VJP assembles again and runs the C reverse mode
(csrc/lanes/vjp.inl), so nothing but s and u is kept between the two. The batches are cached
per (n, dt, substeps, actuation), with a lock each, the 4 most recently used, the
parameters set into them per call (`Workspaces`, the one policy of both faces), so a
training loop pays their set-up once and fresh parameters allocate nothing,
and so are the checked options of Table 1 (`options`); `check_options` and `check_shapes`
are the faces' shared refusals.
"""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict

import numpy as np

from . import _core
from .batch import Batch, check_step, params_table
from .linearize import full_state_diff
from .model import ACTUATORS
from .params import NPARAM, Params

NS = 12
WORKSPACES_KEPT = 4  # a training loop uses one or two sizes; each Batch is ~1 kB per env
_TABLE1 = Params().to_array()


def check_options(dt, actuation, substeps):
    """(dt, substeps, nu) checked, the messages naming the argument."""
    if not isinstance(actuation, str) or actuation not in ACTUATORS:
        raise ValueError(f"actuation: expected one of {sorted(ACTUATORS)}, got {actuation!r}")
    dt, substeps = check_step(dt, substeps)
    return dt, substeps, len(ACTUATORS[actuation])


def check_shapes(x_shape, u_shape, nu):
    """n, from the shapes of x (n, 12) and u (n, nu), refused by name (x first: u's expected
    shape follows from x's n). The faces call it on their arrays' shapes (abstract ones too)."""
    x_shape, u_shape = tuple(x_shape), tuple(u_shape)
    if len(x_shape) != 2 or x_shape[1] != NS or x_shape[0] < 1:
        raise ValueError(f"x: expected shape (n, {NS}) with n >= 1, got {x_shape}")
    n = x_shape[0]
    if u_shape != (n, nu):
        raise ValueError(f"u: expected shape ({n}, {nu}) for n = {n} and {nu} torques, got "
                         f"{u_shape}")
    return n


class Workspace:
    """One Batch the faces' C calls run on, its lock, and which parameters its models hold
    now (`load` sets them per call, under the lock)."""

    __slots__ = ("batch", "lock", "_table1")

    def __init__(self, batch):
        self.batch, self.lock, self._table1 = batch, threading.Lock(), True

    def load(self, params):
        """Each env's model from `params` (None: Table 1, a `Params`, a dict or a table), by
        `uc_batch_set_params`: an env whose parameters did not change is not derived again,
        so a rollout's every call with the same table costs a comparison. Under the lock."""
        if params is None:
            if self._table1:  # the common case, per call: nothing to build or compare
                return
            table = _TABLE1
        else:
            table = params_table(self.batch.n, params)
        n = self.batch.n
        if table.ndim == 1:  # one table for every env (np.broadcast_to costs more at n = 1)
            rows = np.empty((n, NPARAM))
            rows[:] = table
        else:
            rows = np.ascontiguousarray(table, dtype=np.float64)
        self._table1 = False  # a refused row leaves that env as it was: unknown from here
        status = self.batch._set_params(rows)
        bad = np.flatnonzero(status)
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"params (env {i}): {_core.STATUS[status[i]][1]}")
        self._table1 = params is None


class Workspaces:
    """The differentiable faces' one workspace policy: a Batch per (n, dt, actuation,
    substeps), the `size` most recently used kept, whatever the parameters (set per call:
    `Workspace.load`), so a loop over fresh (domain-randomized) parameters allocates
    nothing. The JAX handlers keep theirs in C on the same policy (csrc/python/jax_ffi.c,
    NWORK = `WORKSPACES_KEPT`). `get` makes one on a miss (no tilt limit: the
    differentiable step never 'falls', it only fails on non-finite numbers, a singular KKT
    system or a loop that cannot be re-closed). Dropping one from the cache frees it only
    when no caller holds it any more."""

    def __init__(self, size=WORKSPACES_KEPT):
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"size: expected an int >= 1, got {size!r}")
        self.size = size
        self._cache: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self):
        return len(self._cache)

    def get(self, n, dt, actuation, substeps):
        """The `Workspace` of these options."""
        key = (n, dt, actuation, substeps)
        with self._lock:
            hit = self._cache.get(key)
            if hit is not None:
                self._cache.move_to_end(key)
                return hit
        # per-env models (an (n, 37) table), so that each env's parameters can be set alone
        hit = Workspace(Batch(n, params=np.tile(_TABLE1, (n, 1)), dt=dt, substeps=substeps,
                              actuation=actuation, tilt_limit=(np.inf, np.inf)))
        with self._lock:
            hit = self._cache.setdefault(key, hit)  # another thread's, made meanwhile, wins
            self._cache.move_to_end(key)
            while len(self._cache) > self.size:
                self._cache.popitem(last=False)
        return hit


WORKSPACES = Workspaces()


def batch_for(n, dt, actuation, substeps):
    """The Batch of these options' workspace (`WORKSPACES.get`), to set its threads."""
    return WORKSPACES.get(n, dt, actuation, substeps).batch


def check_arrays(s, u, nu):
    """s (n, 12), u (n, nu) as C-contiguous float64 NumPy arrays (no copy if they are)."""
    s = np.ascontiguousarray(s, dtype=np.float64)
    u = np.ascontiguousarray(u, dtype=np.float64)
    check_shapes(s.shape, u.shape, nu)
    return s, u


class Options:
    """One call's checked options (dt, actuation, substeps, params), the faces' handle on the
    C step and VJP: checked once where a forward and its backward share them."""

    __slots__ = ("dt", "actuation", "substeps", "nu", "params")

    def __init__(self, dt=0.01, actuation="pattern2", substeps=1, params=None):
        self.dt, self.substeps, self.nu = check_options(dt, actuation, substeps)
        self.actuation, self.params = actuation, params

    def workspace(self, n):
        return WORKSPACES.get(n, self.dt, self.actuation, self.substeps)

    def with_params(self, params):
        """These checked options with other parameters (not checked here: `Workspace.load`
        refuses a bad row), for a call whose table changes every time"""
        o = Options.__new__(Options)
        o.dt, o.actuation, o.substeps, o.nu, o.params = (self.dt, self.actuation,
                                                          self.substeps, self.nu, params)
        return o

    def step(self, s, u):
        """(s' (n, 12), status (n,) int32): one control step of the 12-states s under
        torques u, in C on the cached batch's threads (`_core.Batch._step_diff`: the
        assembly, the step, the selection). A failed env (status != 0) has NaN in its row
        of s'; the others are unaffected."""
        s, u = check_arrays(s, u, self.nu)
        w = self.workspace(s.shape[0])
        with w.lock:
            w.load(self.params)
            return w.batch._step_diff(s, u)

    def vjp(self, s, u, g, wrt_params=False):
        """(gs (n, 12), gu (n, nu)): J^T g for the step from the 12-states s under u, by
        the C core's reverse mode (`_core.Batch._step_diff_vjp`). An env whose step fails
        gets zero rows, NaN rows when its cotangent is not finite (the core's rule,
        `uc_batch_step_diff_vjp` in csrc/unicycle.h, the same for every face). With
        ``wrt_params=True``: (gs, gu, gp (n, 37)), gp = (ds+/dp)^T g of each env in the
        options' parameters (env i's row of the table for per-env ones), the start state
        re-assembled in p from s (`uc_batch_step_diff_vjp_params`); a failed env's gp row
        as its gs row."""
        s, u = check_arrays(s, u, self.nu)
        g = np.ascontiguousarray(g, dtype=np.float64)
        if g.shape != s.shape:
            raise ValueError(f"g: expected shape {s.shape}, got {g.shape}")
        w = self.workspace(s.shape[0])
        with w.lock:
            w.load(self.params)
            gs, gu, _, gp = w.batch._step_diff_vjp(s, u, g, bool(wrt_params))
        return (gs, gu, gp) if wrt_params else (gs, gu)

    def jvp(self, s, u, ts, tu, tp=None):
        """ts' (n, 12): the step's Jacobian times the tangents (ts (n, 12), tu (n, nu), and
        tp (n, 37) of the parameter tables when not None), by the C forward mode
        (`Batch.step_jacobians` at the assembled states: J = [[I2, P_z], [0, A]] for s,
        [[P_u], [B]] for u, S = ds+/dp for the parameters). Envs whose step fails (a
        non-finite state, a loop that cannot close, a failed solve) get NaN rows, as their
        row of s' is NaN."""
        s, u = check_arrays(s, u, self.nu)
        n = s.shape[0]
        ts = np.ascontiguousarray(ts, dtype=np.float64)
        tu = np.ascontiguousarray(tu, dtype=np.float64)
        if ts.shape != s.shape or tu.shape != u.shape:
            raise ValueError(f"tangents: expected shapes {s.shape} and {u.shape}, got "
                             f"{ts.shape} and {tu.shape}")
        w = self.workspace(n)
        b = w.batch
        ok = np.all(np.isfinite(s), axis=1) & np.all(np.isfinite(u), axis=1)
        with w.lock:
            w.load(self.params)
            b.reset()                       # every env a valid start; the failed stay so
            x = np.zeros((n, 22))

            def assembled(idx):             # each env its own parameters (Batch.assemble)
                xi = b.assemble(idx, np.ascontiguousarray(s[idx, 2:]))
                xi[:, :2] = s[idx, :2]
                return xi

            try:
                x[ok] = assembled(np.flatnonzero(ok))
            except ValueError:              # a loop that cannot close: which, env by env
                for i in np.flatnonzero(ok):
                    try:
                        x[i] = assembled(np.array([i]))[0]
                    except ValueError:
                        ok[i] = False
            b.reset(np.flatnonzero(ok), x[ok])
            uu = np.where(ok[:, None], u, 0.0)
            if tp is None:
                A, B, P, _, st = b.step_jacobians(uu, full=True)
            else:
                A, B, P, S, _, st = b.step_jacobians(uu, full=True, wrt_params=True)
        tz = ts[:, 2:]
        out = np.empty((n, NS))
        out[:, :2] = (ts[:, :2] + np.einsum("nij,nj->ni", P[:, :, :10], tz)
                      + np.einsum("nij,nj->ni", P[:, :, 10:], tu))
        out[:, 2:] = np.einsum("nij,nj->ni", A, tz) + np.einsum("nij,nj->ni", B, tu)
        if tp is not None:
            out += np.einsum("nij,nj->ni", S, np.broadcast_to(tp, (n, NPARAM)))
        out[~ok | (st != 0)] = np.nan
        return out


@functools.lru_cache(maxsize=32)
def _table1_options(dt, actuation, substeps):
    return Options(dt, actuation, substeps)


def options(dt=0.01, actuation="pattern2", substeps=1, params=None):
    """The checked `Options` of a call: of Table 1 (params None) one object per (dt,
    actuation, substeps), checked once (a training loop's every call asks for the same).
    Only a float dt, an int substeps and a str actuation are cached: the cache's keys
    compare True == 1 == 1.0, so any other type is checked afresh, every call."""
    if params is None and type(dt) is float and type(substeps) is int and type(actuation) is str:
        return _table1_options(dt, actuation, substeps)
    return Options(dt, actuation, substeps, params)


def step(s, u, dt=0.01, actuation="pattern2", substeps=1, params=None):
    """`Options.step` of these options."""
    return options(dt, actuation, substeps, params).step(s, u)


def vjp(s, u, g, dt=0.01, actuation="pattern2", substeps=1, params=None, wrt_params=False):
    """`Options.vjp` of these options."""
    return options(dt, actuation, substeps, params).vjp(s, u, g, wrt_params)


def vjp_jacobians(s, u, g, dt=0.01, actuation="pattern2", substeps=1, params=None):
    """`vjp` by the forward-mode step Jacobians instead (Batch.step_jacobians, formed and
    transposed: J = [[I2, P_z], [0, A]] for s and [[P_u], [B]] for u): the reference the
    tests hold the reverse mode to. Failed envs get zero rows."""
    dt, substeps, nu = check_options(dt, actuation, substeps)
    s, u = check_arrays(s, u, nu)
    n = s.shape[0]
    w = WORKSPACES.get(n, dt, actuation, substeps)
    b = w.batch
    with w.lock:
        w.load(params)
        b.reset(None, full_state_diff(b, s))
        A, B, P, _, st = b.step_jacobians(u, full=True)
    g = np.ascontiguousarray(g, dtype=np.float64)
    gxy, gz = g[:, :2], g[:, 2:]
    gs = np.empty((n, NS))
    gs[:, :2] = gxy
    gs[:, 2:] = np.einsum("nij,ni->nj", A, gz) + np.einsum("nij,ni->nj", P[:, :, :10], gxy)
    gu = np.einsum("nij,ni->nj", B, gz) + np.einsum("nij,ni->nj", P[:, :, 10:], gxy)
    gs[st != 0] = 0.0
    gu[st != 0] = 0.0
    return gs, gu
