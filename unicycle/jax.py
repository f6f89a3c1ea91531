"""JAX face of the differentiable step (docs/gradients.md) and the functional RL env
(docs/rl.md, "The functional JAX env"): `step(x, u)` on (n, 12) float64 arrays of the
12-state (x0, y0, psi, alpha, gamma, beta, eta, then the five rates;
`unicycle.linearize.DIFF_STATES`) and (n, nu) torques (N m), through XLA's typed FFI: the
C handlers compiled into unicycle's extension (csrc/python/jax_ffi.c) run the step and, in
a `jax.custom_vjp`, the C reverse mode. No Python runs per step under `jax.jit`;
`jax.vmap` batches the call into one C call over the whole batch (the FFI's
``broadcast_all`` batching); `jax.grad` and `lax.scan` rollouts work. The physical
parameters are an operand (traced like x and u, and differentiated: `jax.grad` with
respect to them is the C reverse mode's parameter cotangent), so a rollout may randomize
them per env without compiling again; a call with fresh parameters reuses its workspace.

`make(env_id)` (unicycle/jax_env.py) is the functional env on top: `reset(key)`,
`step(state, action)`, Brax's convention.

Needs the extra ``unicycle[jax]`` and ``jax.config.update("jax_enable_x64", True)`` (the
core is float64); `import unicycle` never imports this module.
"""

from __future__ import annotations

import functools

try:
    import jax as _jax
    import jax.numpy as _jnp
except ImportError as e:  # pragma: no cover - exercised by the packaging test
    raise ImportError("unicycle.jax needs JAX: pip install 'unicycle[jax]'") from e

import numpy as np

from . import _core, _diffstep
from .batch import params_table
from .model import actuation_code
from .params import Params

__all__ = ["make", "step"]

for _name, _capsule in _core.jax_handlers().items():
    _jax.ffi.register_ffi_target(_name, _capsule, platform="cpu")

NPARAM = Params().to_array().shape[0]
_F64, _I32 = _jnp.float64, _jnp.int32


def _ffi(name, *outs):
    """the FFI call `name` with these results, batched under vmap into one call over the
    whole batch (every operand broadcast to the batch: the handlers take (..., k))"""
    return _jax.ffi.ffi_call(name, outs, vmap_method="broadcast_all")


def _sds(shape, dtype):
    return _jax.ShapeDtypeStruct(shape, dtype)


def _check_float64(name, a):
    if a.dtype != _F64:
        raise TypeError(f"{name}: expected float64, got {a.dtype} (the core is float64: "
                        "jax.config.update('jax_enable_x64', True) before making arrays)")


def _check(x, u, nu):
    for name, a, cols in (("x", x, _diffstep.NS), ("u", u, nu)):
        _check_float64(name, a)
        if a.ndim != 2 or a.shape[1] != cols:
            raise ValueError(f"{name}: expected shape (n, {cols}), got {a.shape}")
    if x.shape[0] < 1:
        raise ValueError(f"x: expected shape (n, {_diffstep.NS}) with n >= 1, got {x.shape}")
    if u.shape[0] != x.shape[0]:
        raise ValueError(f"u: expected shape ({x.shape[0]}, {nu}) for n = {x.shape[0]}, "
                         f"got {u.shape}")


def params_operand(n, params):
    """(n, 37) float64: the parameters of n envs as the step's operand. `params`: None
    (Table 1), a `Params`, a dict of per-env fields, a (37,) or (n, 37) NumPy table
    (checked here: the messages name the field), or a JAX array of those shapes (traced:
    an env whose row is out of range fails alone, status "param" or "assembly")."""
    if isinstance(params, _jax.Array) or isinstance(params, _jax.core.Tracer):
        p = _jnp.asarray(params)
        _check_float64("params", p)
        if p.shape not in ((NPARAM,), (n, NPARAM)):
            raise ValueError(f"params: expected shape ({NPARAM},) or ({n}, {NPARAM}), got "
                             f"{p.shape}")
    else:
        p = _jnp.asarray(params_table(n, params))
    return _jnp.broadcast_to(p, (n, NPARAM))


def _step_options(dt, actuation, substeps, threads):
    dt, substeps, nu = _diffstep.check_options(dt, actuation, substeps)
    if threads is None:
        threads = 0
    elif not (isinstance(threads, (int, np.integer)) and 1 <= threads <= 256):
        raise ValueError(f"threads: expected None or an int in 1 .. 256, got {threads!r}")
    return (actuation_code(actuation), dt, substeps, int(threads)), nu


def _attrs(opts):
    act, dt, substeps, threads = opts
    return dict(actuation=np.int32(act), dt=np.float64(dt), substeps=np.int32(substeps),
                threads=np.int32(threads))


def _eager(out):
    """an eager call's results, waited for here so that a Ctrl-C that stopped it raises
    KeyboardInterrupt (under jit the stopped computation raises XLA's error, then Python
    the KeyboardInterrupt at its next bytecode)"""
    if any(isinstance(a, _jax.core.Tracer) for a in _jax.tree.leaves(out)):
        return out
    try:
        return _jax.block_until_ready(out)
    except _jax.errors.JaxRuntimeError as e:
        if "unicycle: interrupted" in str(e):
            raise KeyboardInterrupt from None
        raise


def _call_step(x, u, p, opts):
    return _ffi("unicycle_step", _sds(x.shape, _F64), _sds(x.shape[:-1], _I32))(
        x, u, p, **_attrs(opts))


def _call_vjp(x, u, p, g, opts):
    return _ffi("unicycle_step_vjp", _sds(x.shape, _F64), _sds(u.shape, _F64))(
        x, u, p, g, **_attrs(opts))


def _call_vjp_params(x, u, p, g, opts):
    return _ffi("unicycle_step_vjp_params", _sds(x.shape, _F64), _sds(u.shape, _F64),
                _sds(p.shape, _F64))(x, u, p, g, **_attrs(opts))


@functools.partial(_jax.custom_vjp, nondiff_argnums=(3,))
def _step(x, u, p, opts):
    return _call_step(x, u, p, opts)


def _step_fwd(x, u, p, opts):
    # the parameters' cotangent only when they are differentiated: the other VJP handler
    # runs the C reverse mode without its parameter columns (the residuals' structure,
    # static, says which)
    wrt = (p.value,) if p.perturbed else ()
    x, u, p = x.value, u.value, p.value
    return _step(x, u, p, opts), (x, u, p) + wrt


def _step_bwd(opts, res, cot):
    x, u, p = res[:3]
    g = cot[0]
    if isinstance(g, _jax.custom_derivatives.SymbolicZero):
        return _jnp.zeros_like(x), _jnp.zeros_like(u), None
    if len(res) == 4:
        return tuple(_eager(tuple(_call_vjp_params(x, u, p, g, opts))))
    return tuple(_eager(tuple(_call_vjp(x, u, p, g, opts)))) + (None,)


_step.defvjp(_step_fwd, _step_bwd, symbolic_zeros=True)


def step(x, u, *, dt=0.01, actuation="pattern2", substeps=1, params=None, threads=None,
         return_status=False):
    """One control step of n unicycles: x (n, 12) float64, u (n, nu) float64 (N m, the
    order of `unicycle.ACTUATORS[actuation]`) -> x' (n, 12), differentiable in x and u
    through the C reverse mode (exact, not differences).

    `dt` (s), `substeps` (static: part of the compiled call) as `Batch`; `params` an
    operand (`params_operand`: None, a `Params`, a dict of per-env fields, an (n, 37) or
    (37,) table, NumPy or JAX; differentiable: a JAX table's cotangent is (ds+/dp)^T g,
    summed over the envs for a (37,) one); `threads` the C step's worker threads
    (None: the CPU count). With ``return_status=True`` returns (x', status), status an (n,)
    int32 array: 0, or the env's `unicycle.batch.STATUS` code (its row of x' is NaN and
    its gradient rows zero; the other envs are unaffected). A SIGINT stops a long call
    within about 10 ms (KeyboardInterrupt)."""
    opts, nu = _step_options(dt, actuation, substeps, threads)
    x, u = _jnp.asarray(x), _jnp.asarray(u)
    _check(x, u, nu)
    p = params_operand(x.shape[0], params)
    out, status = _eager(_step(x, u, p, opts))
    return (out, status) if return_status else out


# ---- the task kernel's formulas (csrc/lanes/task.inl, their reverse mode csrc/task_grad.c),
# for the functional env (jax_env.py): each env's values and gradients from C

@functools.partial(_jax.custom_vjp, nondiff_argnums=(1,))
def torques(action, task):
    """the torques (..., nu) of actions (..., nu) float64 under the task's limits (the
    gymnasium env's mapping: clipped, scaled when normalized); NaN where not finite.
    `task`: the env's task attribute (jax_env.Env.task_attr)"""
    return _ffi("unicycle_torques", _sds(action.shape, _F64))(action, task=np.asarray(task))[0]


def _torques_fwd(action, task):
    return torques(action, task), action


def _torques_bwd(task, action, gu):
    return tuple(_ffi("unicycle_torques_vjp", _sds(action.shape, _F64))(
        action, gu, task=np.asarray(task)))


torques.defvjp(_torques_fwd, _torques_bwd)


@functools.partial(_jax.custom_vjp, nondiff_argnums=(5, 6))
def task_outputs(x, u, command, p, status, task, nobs):
    """(obs (..., nobs) float32, reward (...) float64, fallen (...) int32) of the
    12-states x (..., 12) after a step under torques u, with their commands (..., 2),
    parameters (..., 37) and step statuses: the C task kernel's, differentiable in x and u
    (the observation's and the reward's reverse mode in C)"""
    lead = x.shape[:-1]
    return _ffi("unicycle_task", _sds(lead + (nobs,), _jnp.float32), _sds(lead, _F64),
                _sds(lead, _I32))(x, u, command, p, status, task=np.asarray(task))


def _task_fwd(x, u, command, p, status, task, nobs):
    return task_outputs(x, u, command, p, status, task, nobs), (x, u, command, p)


def _task_bwd(task, nobs, res, cot):
    x, u, command, p = res
    g_obs, g_reward = cot[0], cot[1]
    gs, gu = _ffi("unicycle_task_vjp", _sds(x.shape, _F64), _sds(u.shape, _F64))(
        x, u, command, p, g_obs.astype(_jnp.float32), g_reward, task=np.asarray(task))
    return gs, gu, None, None, None


task_outputs.defvjp(_task_fwd, _task_bwd)


# ---- the path task (csrc/task_path_states.c, its reverse mode csrc/task_path_grad.c): the
# env's path is its parameters and last closest arc, (..., 6) in the state; C keeps the
# splines it builds of them (csrc/path_cache.c's ucPathCache)

def path_start(x, p, uniforms, bits, task, path):
    """(obs (..., 17) float32, command (..., 2), path (..., 6)) of a Path reset: the path and
    speed the C draw makes of `uniforms` (..., 5) in [0, 1) and `bits` (..., 2) uint32, the
    observation at the 12-states x (..., 12) with parameters p (..., 37). `task`, `path`:
    the env's attributes (jax_env.Env.task_attr, path_attr)"""
    lead = x.shape[:-1]
    return _ffi("unicycle_path_start", _sds(lead + (17,), _jnp.float32), _sds(lead + (2,), _F64),
                _sds(lead + (6,), _F64))(x, p, uniforms, bits, task=np.asarray(task),
                                         path=np.asarray(path))


@functools.partial(_jax.custom_vjp, nondiff_argnums=(6, 7))
def path_outputs(x, u, command, p, status, path, task, path_attr):
    """(obs (..., 17) float32, reward, fallen int32, command (..., 2), path (..., 6)) after a
    step to x under torques u with the command and path state it was taken with: the C path
    task's, differentiable in x, u and the command (the closest point moving with the
    position: csrc/task_path_grad.c)"""
    lead = x.shape[:-1]
    return _ffi("unicycle_path_task", _sds(lead + (17,), _jnp.float32), _sds(lead, _F64),
                _sds(lead, _I32), _sds(lead + (2,), _F64), _sds(lead + (6,), _F64))(
        x, u, command, p, status, path, task=np.asarray(task), path=np.asarray(path_attr))


def _path_fwd(x, u, command, p, status, path, task, path_attr):
    return path_outputs(x, u, command, p, status, path, task, path_attr), (x, u, command, p, path)


def _path_bwd(task, path_attr, res, cot):
    x, u, command, p, path = res
    g_obs, g_reward, _, g_command, g_path = cot
    gs, gu, gc = _ffi("unicycle_path_task_vjp", _sds(x.shape, _F64), _sds(u.shape, _F64),
                      _sds(command.shape, _F64))(
        x, u, command, p, path, g_obs.astype(_jnp.float32), g_reward, g_command, g_path,
        task=np.asarray(task), path=np.asarray(path_attr))
    return gs, gu, gc, None, None, None


path_outputs.defvjp(_path_fwd, _path_bwd)


#: RideCommands' uniforms per schedule (csrc/task_schedule.c's draw)
SCHEDULE_DRAWS = _core.TASK_SCHEDULE_DRAWS
SCHEDULE_SIZE = 4 * _core.TASK_SEGMENTS


def schedules(first, draws, options):
    """RideCommands' schedules (..., 120) (segment start times, speeds, headings, ramps,
    `unicycle.envs.tasks.RideCommands.SEGMENTS` each) of first commands (..., 2) and
    `SCHEDULE_DRAWS` uniforms in [0, 1) each (..., 145): the gymnasium env's draw
    (`uc_task_schedules_of`) of the uniforms its generator would give; NaN for a row of draws
    outside [0, 1). `options`: the task's (command_range (4), segment (2), ramp (2),
    ramp_probability). Not differentiable (the commands are a function of time)."""
    lead = first.shape[:-1]
    return _ffi("unicycle_schedule", _sds(lead + (SCHEDULE_SIZE,), _F64))(
        first, draws, schedule=np.asarray(options, np.float64))[0]


def commands_at(schedule, time):
    """the commands (..., 2) of schedules (..., 120) at times (...) s: `uc_task_command_at`,
    what the gymnasium env's step sets before it steps (at the step's end)"""
    return _ffi("unicycle_command", _sds(time.shape + (2,), _F64))(schedule, time)[0]


def make(env_id, **options):
    """The functional env of a gymnasium id (`unicycle/Balance-v1`, `unicycle/Ride-v1`,
    their -v0; `unicycle/RideCommands-v1`, `unicycle/Path-v1`), with the id's defaults and
    `options` as `gymnasium.make` takes them: a `unicycle.jax_env.Env` (docs/rl.md);
    `AutoReset(make(id))` ends and restarts episodes, `Cast(env, jnp.float64)` is what Brax's
    trainers take. Needs gymnasium (`unicycle[rl]`)."""
    from .jax_env import Env

    return Env(env_id, **options)


def __getattr__(name):
    # the env's classes (unicycle/jax_env.py, which needs gymnasium) on first use
    if name in ("AutoReset", "Cast", "Env", "State"):
        from . import jax_env

        return getattr(jax_env, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
