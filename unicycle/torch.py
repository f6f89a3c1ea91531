"""PyTorch face of the differentiable step (docs/gradients.md): `step(x, u)` on (n, 12)
float64 tensors of the 12-state (x0, y0, psi, alpha, gamma, beta, eta, then the five rates;
`unicycle.linearize.DIFF_STATES`) and (n, nu) torques (N m), with an exact backward.

The step and its VJP are PyTorch custom operators (``torch.ops.unicycle.step`` and
``torch.ops.unicycle.step_vjp``, `torch.library.custom_op`) with a registered backward, fake
(shape) functions and vmap rules, so autograd, `torch.func` (`grad`, `vmap`, `jacrev`, `vjp`,
`jvp`, `jacfwd`) and `torch.compile` (no graph break at the step) all run the same C calls;
forward mode (dual tensors, `jvp`, `jacfwd`) is the C forward mode (`Batch.step_jacobians`).
Second-order derivatives are refused with a RuntimeError (docs/gradients.md).

Needs the extra ``unicycle[torch]``; `import unicycle` never imports this module.
"""

from __future__ import annotations

try:
    import torch as _torch
except ImportError as e:  # pragma: no cover - exercised by the packaging test
    raise ImportError("unicycle.torch needs PyTorch: pip install 'unicycle[torch]'") from e

import numpy as np
import torch.autograd.forward_ad as _fwad
from torch.compiler import is_compiling as _compiling

from . import _diffstep
from .batch import params_table
from .params import NPARAM

__all__ = ["step"]

SECOND_ORDER = ("unicycle.torch.step: second-order derivatives (a Hessian, gradgradcheck, the "
                "gradient of a gradient) are not implemented; the first-order gradient is exact "
                "(docs/gradients.md)")

def _check_tensor(t, name):
    if not isinstance(t, _torch.Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(t).__name__}")
    if t.dtype != _torch.float64:
        raise TypeError(f"{name}: expected a float64 tensor, got {t.dtype}")
    if t.device.type != "cpu":
        raise ValueError(f"{name}: expected a CPU tensor, got device {t.device}")


def _options(dt, actuation, substeps, params):
    return _diffstep.options(dt, actuation, substeps,
                             None if params is None else params.detach().numpy())


_wrapped = _torch._C._functorch.is_functorch_wrapped_tensor
_legacy_batched = _torch._C._functorch.is_legacy_batchedtensor


def _direct(*tensors):
    """True when the ops' bodies may be called directly, skipping the dispatcher (a call of
    ~10 us at n = 1): no torch.compile tracing, no torch.func transform or batched tensor
    (autograd.functional's vectorize), no forward-AD level; under any of these the custom
    ops must be seen, for their fake, vmap and autograd rules."""
    if _compiling() or _torch._C._are_functorch_transforms_active() or _fwad._current_level >= 0:
        return False
    return not any(_wrapped(t) or _legacy_batched(t) for t in tensors if t is not None)


def _step_impl(x, u, dt, actuation, substeps, params):
    out, status = _options(dt, actuation, substeps, params).step(x.numpy(), u.numpy())
    return _torch.from_numpy(out), _torch.from_numpy(status)


def _vjp_impl(x, u, g, dt, actuation, substeps, params):
    gs, gu = _options(dt, actuation, substeps, params).vjp(x.numpy(), u.numpy(), g.numpy())
    return _torch.from_numpy(gs), _torch.from_numpy(gu)


def _vjp_params_impl(x, u, g, dt, actuation, substeps, params):
    out = _options(dt, actuation, substeps, params).vjp(x.numpy(), u.numpy(), g.numpy(), True)
    return tuple(map(_torch.from_numpy, out))


# the ops' bodies see plain CPU tensors (below autograd and the functorch transforms): NumPy
# views of their memory, no copy unless one is not C-contiguous (then _diffstep copies once)
@_torch.library.custom_op("unicycle::step", mutates_args=(), device_types="cpu")
def _step_op(x: _torch.Tensor, u: _torch.Tensor, dt: float, actuation: str, substeps: int,
             params: _torch.Tensor | None) -> tuple[_torch.Tensor, _torch.Tensor]:
    return _step_impl(x, u, dt, actuation, substeps, params)


@_torch.library.custom_op("unicycle::step_vjp", mutates_args=(), device_types="cpu")
def _vjp_op(x: _torch.Tensor, u: _torch.Tensor, g: _torch.Tensor, dt: float, actuation: str,
            substeps: int, params: _torch.Tensor | None) -> tuple[_torch.Tensor, _torch.Tensor]:
    return _vjp_impl(x, u, g, dt, actuation, substeps, params)


# the params cotangent is a third op, not an output of step_vjp: a table that does not
# require grad costs nothing (the C reverse mode without its parameter columns)
@_torch.library.custom_op("unicycle::step_vjp_params", mutates_args=(), device_types="cpu")
def _vjp_params_op(x: _torch.Tensor, u: _torch.Tensor, g: _torch.Tensor, dt: float,
                   actuation: str, substeps: int, params: _torch.Tensor | None
                   ) -> tuple[_torch.Tensor, _torch.Tensor, _torch.Tensor]:
    return _vjp_params_impl(x, u, g, dt, actuation, substeps, params)


@_torch.library.custom_op("unicycle::step_jvp", mutates_args=(), device_types="cpu")
def _jvp_op(x: _torch.Tensor, u: _torch.Tensor, tx: _torch.Tensor, tu: _torch.Tensor,
            dt: float, actuation: str, substeps: int, params: _torch.Tensor | None,
            tp: _torch.Tensor | None) -> _torch.Tensor:
    return _torch.from_numpy(_options(dt, actuation, substeps, params).jvp(
        x.numpy(), u.numpy(), tx.numpy(), tu.numpy(), None if tp is None else tp.numpy()))


@_jvp_op.register_fake
def _jvp_fake(x, u, tx, tu, dt, actuation, substeps, params, tp):
    return _torch.empty_like(x, memory_format=_torch.contiguous_format)


@_vjp_params_op.register_fake
def _vjp_params_fake(x, u, g, dt, actuation, substeps, params):
    return (_torch.empty_like(x, memory_format=_torch.contiguous_format),
            _torch.empty_like(u, memory_format=_torch.contiguous_format),
            x.new_empty((x.shape[0], NPARAM)))


@_step_op.register_fake
def _step_fake(x, u, dt, actuation, substeps, params):
    return _torch.empty_like(x, memory_format=_torch.contiguous_format), \
        x.new_empty((x.shape[0],), dtype=_torch.int32)


@_vjp_op.register_fake
def _vjp_fake(x, u, g, dt, actuation, substeps, params):
    return (_torch.empty_like(x, memory_format=_torch.contiguous_format),
            _torch.empty_like(u, memory_format=_torch.contiguous_format))


class _Step(_torch.autograd.Function):
    """autograd's and torch.func's view of the op: forward and backward are the two custom
    ops (their vmap rules batch the C calls: generate_vmap_rule), setup_context saves what
    the backward's C VJP reassembles from (the op's own register_autograd does not compose
    with torch.func in this PyTorch: its generated Function has no setup_context)."""

    generate_vmap_rule = True

    @staticmethod
    def forward(x, u, dt, actuation, substeps, params):
        return (_step_impl if _direct(x, u) else _step_op)(x, u, dt, actuation, substeps, params)

    @staticmethod
    def setup_context(ctx, inputs, output):
        x, u, dt, actuation, substeps, params = inputs
        ctx.save_for_backward(x, u)  # torch refuses the backward if x, u change
        ctx.save_for_forward(x, u)
        ctx.options = (dt, actuation, substeps, params)
        ctx.mark_non_differentiable(output[1])

    @staticmethod
    def backward(ctx, g, _gstatus):
        return _backward(ctx, g)

    @staticmethod
    def jvp(ctx, tx, tu, _dt, _actuation, _substeps, tp):
        x, u = ctx.saved_tensors
        tx = _torch.zeros_like(x) if tx is None else tx
        tu = _torch.zeros_like(u) if tu is None else tu
        return _Jvp.apply(x, u, tx, tu, *ctx.options, tp), None


def _params_grad(gp, params):
    """the cotangent of params' own shape: a (37,) table broadcast to every env gets the
    sum of the envs' rows"""
    return gp.sum(-2) if params.dim() == 1 else gp


def _backward(ctx, g):
    x, u = ctx.saved_tensors
    params = ctx.options[3]
    if ctx.needs_input_grad[5]:
        gs, gu, gp = _VjpParams.apply(x, u, g, *ctx.options)
        return gs, gu, None, None, None, _params_grad(gp, params)
    gs, gu = _Vjp.apply(x, u, g, *ctx.options)
    return gs, gu, None, None, None, None


def _numpy(t):
    return (t.detach() if t.requires_grad else t).numpy()


class _EagerStep(_torch.autograd.Function):
    """_Step for plain eager autograd, on the checked `_diffstep.Options` (the same C calls
    without the setup_context form, whose apply binds the arguments through
    inspect.signature on every call, ~100 us at n = 1)"""

    @staticmethod
    def forward(ctx, x, u, p, opts):
        out, status = opts.step(_numpy(x), _numpy(u))
        ctx.opts, ctx.p = opts, p
        ctx.save_for_backward(x, u)  # torch refuses the backward if they change in place
        st = _torch.from_numpy(status)
        ctx.mark_non_differentiable(st)
        return _torch.from_numpy(out), st

    @staticmethod
    def backward(ctx, g, _gstatus):
        x, u = ctx.saved_tensors
        o, p = ctx.opts, ctx.p
        wrt_params = ctx.needs_input_grad[2]
        if _torch.is_grad_enabled() or not _direct(x, u, g):  # create_graph, or a transform
            table = None if o.params is None else _torch.from_numpy(
                np.ascontiguousarray(params_table(x.shape[0], o.params)))
            if wrt_params:
                gs, gu, gp = _VjpParams.apply(x, u, g, o.dt, o.actuation, o.substeps, table)
            else:
                gs, gu = _Vjp.apply(x, u, g, o.dt, o.actuation, o.substeps, table)
        else:
            out = map(_torch.from_numpy, o.vjp(_numpy(x), _numpy(u), g.numpy(), wrt_params))
            gs, gu, *gp = out
            gp = gp[0] if gp else None
        return gs, gu, _params_grad(gp, p) if wrt_params else None, None


class _Derivative(_torch.autograd.Function):
    """a derivative's op (forward in the subclass), whose own derivative is refused by name"""

    generate_vmap_rule = True

    @staticmethod
    def setup_context(ctx, inputs, output):
        pass

    @staticmethod
    def backward(ctx, *grads):
        raise RuntimeError(SECOND_ORDER)

    @staticmethod
    def jvp(ctx, *tangents):
        raise RuntimeError(SECOND_ORDER)


class _Jvp(_Derivative):
    """the forward mode: the C step Jacobians times the tangents"""

    @staticmethod
    def forward(x, u, tx, tu, dt, actuation, substeps, params, tp):
        return _jvp_op(x, u, tx, tu, dt, actuation, substeps, params, tp)


class _Vjp(_Derivative):
    """the backward: the C reverse mode"""

    @staticmethod
    def forward(x, u, g, dt, actuation, substeps, params):
        call = _vjp_impl if _direct(x, u, g) else _vjp_op
        return call(x, u, g, dt, actuation, substeps, params)


class _VjpParams(_Derivative):
    """the backward with the parameters' cotangent: the C reverse mode, wrt_params"""

    @staticmethod
    def forward(x, u, g, dt, actuation, substeps, params):
        call = _vjp_params_impl if _direct(x, u, g, params) else _vjp_params_op
        return call(x, u, g, dt, actuation, substeps, params)


# under torch.compile the step is the op itself, with its own backward (Dynamo does not trace
# an autograd.Function with a jvp): AOTAutograd records both ops, no graph break
def _op_setup(ctx, inputs, output):
    x, u, dt, actuation, substeps, params = inputs
    ctx.save_for_backward(x, u)
    ctx.options = (dt, actuation, substeps, params)


def _op_backward(ctx, g, _gstatus):
    x, u = ctx.saved_tensors
    if ctx.needs_input_grad[5]:
        gs, gu, gp = _vjp_params_op(x, u, g, *ctx.options)
        return gs, gu, None, None, None, _params_grad(gp, ctx.options[3])
    return (*_vjp_op(x, u, g, *ctx.options), None, None, None, None)


def _refuse_second_order(ctx, *grads):
    raise RuntimeError(SECOND_ORDER)


_step_op.register_autograd(_op_backward, setup_context=_op_setup)
_vjp_op.register_autograd(_refuse_second_order, setup_context=lambda ctx, inputs, output: None)
_vjp_params_op.register_autograd(_refuse_second_order,
                                 setup_context=lambda ctx, inputs, output: None)


def _rows(t, d, size):
    """t with its vmapped dimension d (None: not mapped, broadcast) first and merged into its
    rows: a (size, n, ...) batch of calls becomes one call of size * n envs"""
    t = t.expand(size, *t.shape) if d is None else t.movedim(d, 0)
    return t.reshape(size * t.shape[1], *t.shape[2:])


def _params_rows(params, d, size, n):
    if params is None or (d is None and params.ndim == 1):
        return params
    if d is None:
        return params.repeat(size, 1)  # (n, 37) per env: the same table for every mapped call
    p = params.movedim(d, 0)  # a table per mapped call: (size, 37) or (size, n, 37)
    return (p[:, None] if p.ndim == 2 else p).expand(size, n, NPARAM).reshape(size * n, NPARAM)


def _unrows(t, size):
    return t.reshape(size, t.shape[0] // size, *t.shape[1:])


@_step_op.register_vmap
def _step_vmap(info, in_dims, x, u, dt, actuation, substeps, params):
    B, n = info.batch_size, x.shape[-2]
    out, status = _step_op(_rows(x, in_dims[0], B), _rows(u, in_dims[1], B), dt, actuation,
                           substeps, _params_rows(params, in_dims[5], B, n))
    return (_unrows(out, B), _unrows(status, B)), (0, 0)


@_jvp_op.register_vmap
def _jvp_vmap(info, in_dims, x, u, tx, tu, dt, actuation, substeps, params, tp):
    B, n = info.batch_size, x.shape[-2]
    t = _jvp_op(_rows(x, in_dims[0], B), _rows(u, in_dims[1], B), _rows(tx, in_dims[2], B),
                _rows(tu, in_dims[3], B), dt, actuation, substeps,
                _params_rows(params, in_dims[7], B, n), _params_rows(tp, in_dims[8], B, n))
    return _unrows(t, B), 0


@_vjp_op.register_vmap
def _vjp_vmap(info, in_dims, x, u, g, dt, actuation, substeps, params):
    B, n = info.batch_size, x.shape[-2]
    gs, gu = _vjp_op(_rows(x, in_dims[0], B), _rows(u, in_dims[1], B), _rows(g, in_dims[2], B),
                     dt, actuation, substeps, _params_rows(params, in_dims[6], B, n))
    return (_unrows(gs, B), _unrows(gu, B)), (0, 0)


@_vjp_params_op.register_vmap
def _vjp_params_vmap(info, in_dims, x, u, g, dt, actuation, substeps, params):
    B, n = info.batch_size, x.shape[-2]
    out = _vjp_params_op(_rows(x, in_dims[0], B), _rows(u, in_dims[1], B),
                         _rows(g, in_dims[2], B), dt, actuation, substeps,
                         _params_rows(params, in_dims[6], B, n))
    return tuple(_unrows(t, B) for t in out), (0, 0, 0)


def _table(n, params):
    """params' (37,) or (n, 37) float64 table as a tensor. A tensor is taken as it is (the
    C core checks its rows when it makes the workspace), so that torch.compile traces it;
    None, a Params or a dict is built by `params_table`, outside a compiled graph."""
    if isinstance(params, _torch.Tensor):
        _check_tensor(params, "params")
        if tuple(params.shape) not in ((NPARAM,), (n, NPARAM)):
            raise ValueError(f"params: expected a table of shape ({NPARAM},) or ({n}, "
                             f"{NPARAM}), got {tuple(params.shape)}")
        return params.contiguous()
    return _built_table(n, params)


@_torch.compiler.disable
def _built_table(n, params):
    return _torch.from_numpy(np.ascontiguousarray(params_table(n, params)))


def step(x, u, *, dt=0.01, actuation="pattern2", substeps=1, params=None,
         return_status=False):
    """One control step of n unicycles: x (n, 12) float64, u (n, nu) float64 (N m, the
    order of `unicycle.ACTUATORS[actuation]`) -> x' (n, 12), differentiable in x and u
    (the exact transpose of the step's Jacobian, not differences).

    `dt` (s), `substeps` and `params` (None, a `Params`, a dict of per-env fields or an
    (n, 37) table, as `Batch` takes) as `Batch`. With ``return_status=True`` returns
    (x', status), status an (n,) int32 tensor: 0, or the env's `unicycle.batch.STATUS`
    code (its row of x' is NaN and its gradient rows are zero; the other envs are
    unaffected). The torques are held over the step (zero-order hold). Works under
    autograd, forward-mode AD (the C forward mode), `torch.func` (`grad`, `vmap`, `jacrev`,
    `jvp`, `jacfwd`) and `torch.compile`; a second-order derivative raises RuntimeError."""
    if not isinstance(return_status, (bool, np.bool_)):
        raise TypeError(f"return_status: expected a bool, got {return_status!r}")
    _check_tensor(x, "x")
    _check_tensor(u, "u")
    tensor_params = isinstance(params, _torch.Tensor)
    if _compiling() or not _direct(x, u, params if tensor_params else None):
        # the ops, which the tracer or transform sees
        dt, substeps, nu = _diffstep.check_options(dt, actuation, substeps)
        n = _diffstep.check_shapes(x.shape, u.shape, nu)
        table = None if params is None else _table(n, params)
        call = _step_op if _compiling() else _Step.apply
        out, status = call(x, u, dt, actuation, substeps, table)
    else:
        p = None
        opts = _diffstep.options(dt, actuation, substeps, None if tensor_params else params)
        n = _diffstep.check_shapes(x.shape, u.shape, opts.nu)
        if tensor_params:  # a table per call (domain randomization): checked once, in C
            p = _table(n, params)
            opts = opts.with_params(p.detach().numpy())
        p = p if p is not None and p.requires_grad else None
        if _torch.is_grad_enabled() and (x.requires_grad or u.requires_grad or p is not None):
            out, status = _EagerStep.apply(x, u, p, opts)
        else:  # no graph to record: the C step and zero-copy wraps of its results
            out, status = map(_torch.from_numpy, opts.step(x.numpy(), u.numpy()))
    return (out, status) if return_status else out
