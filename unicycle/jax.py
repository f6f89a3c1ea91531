"""JAX face of the differentiable step (docs/gradients.md): `step(x, u)` on (n, 12) float64
arrays of the 12-state (x0, y0, psi, alpha, gamma, beta, eta, then the five rates;
`unicycle.linearize.DIFF_STATES`) and (n, nu) torques (N m), through XLA's typed FFI: the
C handlers compiled into unicycle's extension (csrc/python/jax_ffi.c) run the step and, in
a `jax.custom_vjp`, the C reverse mode. No Python runs per step under `jax.jit`; `jax.vmap`
maps the call over a leading batch axis (sequentially, a loop inside XLA); `jax.grad` and
`lax.scan` rollouts work.

Needs the extra ``unicycle[jax]`` and ``jax.config.update("jax_enable_x64", True)`` (the
core is float64); `import unicycle` never imports this module.
"""

from __future__ import annotations

import functools
import threading

try:
    import jax as _jax
    import jax.numpy as _jnp
except ImportError as e:  # pragma: no cover - exercised by the packaging test
    raise ImportError("unicycle.jax needs JAX: pip install 'unicycle[jax]'") from e

import numpy as np

from . import _core, _diffstep
from .batch import Batch, params_table

__all__ = ["step"]

for _name, _capsule in _core.jax_handlers().items():
    _jax.ffi.register_ffi_target(_name, _capsule, platform="cpu")

# the workspaces the compiled calls name by address: kept for the life of the process (a
# jitted function may hold one's address as long as it lives)
_batches: dict = {}
_lock = threading.Lock()


def _batch_key(n, dt, actuation, substeps, params):
    """The key of the workspace Batch for these options (made on first use)."""
    table = params_table(n, params)
    key = (n, dt, actuation, substeps, table.shape, table.tobytes())
    with _lock:
        if key not in _batches:
            _batches[key] = Batch(n, params=table, dt=dt, substeps=substeps,
                                  actuation=actuation, tilt_limit=(np.inf, np.inf))
    return key


def _batch(n, dt, actuation, substeps, params):
    return _batches[_batch_key(n, dt, actuation, substeps, params)]


def _check(x, u, nu):
    for name, a, cols in (("x", x, _diffstep.NS), ("u", u, nu)):
        if a.dtype != _jnp.float64:
            raise TypeError(f"{name}: expected float64, got {a.dtype} (the core is float64: "
                            "jax.config.update('jax_enable_x64', True) before making arrays)")
        if a.ndim != 2 or a.shape[1] != cols:
            want = f"(n, {cols})"
            raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    if x.shape[0] != u.shape[0] or x.shape[0] < 1:
        raise ValueError(f"u: expected shape ({x.shape[0]}, {nu}) for n = {x.shape[0]}, "
                         f"got {u.shape}")


def _call_step(b, x, u):
    n = x.shape[0]
    out = (_jax.ShapeDtypeStruct((n, _diffstep.NS), _jnp.float64),
           _jax.ShapeDtypeStruct((n,), _jnp.int32))
    return _jax.ffi.ffi_call("unicycle_step", out, vmap_method="sequential")(
        x, u, batch=np.uint64(b._address))


def _call_vjp(b, x, u, g):
    out = (_jax.ShapeDtypeStruct(x.shape, _jnp.float64),
           _jax.ShapeDtypeStruct(u.shape, _jnp.float64))
    return _jax.ffi.ffi_call("unicycle_step_vjp", out, vmap_method="sequential")(
        x, u, g, batch=np.uint64(b._address))


@functools.partial(_jax.custom_vjp, nondiff_argnums=(2,))
def _step(x, u, key):
    return _call_step(_batches[key], x, u)


def _step_fwd(x, u, key):
    return _call_step(_batches[key], x, u), (x, u)


def _step_bwd(key, res, cot):
    x, u = res
    g = cot[0]
    return _call_vjp(_batches[key], x, u, g)


_step.defvjp(_step_fwd, _step_bwd)


def step(x, u, *, dt=0.01, actuation="pattern2", substeps=1, params=None,
         return_status=False):
    """One control step of n unicycles: x (n, 12) float64, u (n, nu) float64 (N m, the
    order of `unicycle.ACTUATORS[actuation]`) -> x' (n, 12), differentiable in x and u
    through the C reverse mode (exact, not differences).

    `dt` (s), `substeps` and `params` (None, a `Params`, a dict of per-env fields or an
    (n, 37) table) as `Batch`; they are static (part of the compiled call). With
    ``return_status=True`` returns (x', status), status an (n,) int32 array: 0, or the
    env's `unicycle.batch.STATUS` code (its row of x' is NaN and its gradient rows zero;
    the other envs are unaffected)."""
    dt, substeps, nu = _diffstep.check_options(dt, actuation, substeps)
    x, u = _jnp.asarray(x), _jnp.asarray(u)
    _check(x, u, nu)
    key = _batch_key(x.shape[0], dt, actuation, substeps, params)
    out, status = _step(x, u, key)
    return (out, status) if return_status else out
