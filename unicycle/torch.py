"""PyTorch face of the differentiable step (docs/gradients.md): `step(x, u)` on (n, 12)
float64 tensors of the 12-state (x0, y0, psi, alpha, gamma, beta, eta, then the five rates;
`unicycle.linearize.DIFF_STATES`) and (n, nu) torques (N m), with an exact backward.

Needs the extra ``unicycle[torch]``; `import unicycle` never imports this module.
"""

from __future__ import annotations

try:
    import torch as _torch
except ImportError as e:  # pragma: no cover - exercised by the packaging test
    raise ImportError("unicycle.torch needs PyTorch: pip install 'unicycle[torch]'") from e

from . import _diffstep

__all__ = ["step"]


def _numpy(t, name):
    """The float64 CPU tensor t as a NumPy array sharing its memory."""
    if not isinstance(t, _torch.Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(t).__name__}")
    if t.dtype != _torch.float64:
        raise TypeError(f"{name}: expected a float64 tensor, got {t.dtype}")
    if not t.is_cpu:
        raise ValueError(f"{name}: expected a CPU tensor, got device {t.device}")
    # no copy here: a non-contiguous view is made contiguous once, by _diffstep
    return (t.detach() if t.requires_grad else t).numpy()


class _Step(_torch.autograd.Function):
    # s, un: x, u as NumPy arrays (made once, in step); opts: the checked _diffstep.Options
    @staticmethod
    def forward(ctx, x, u, s, un, opts):
        out, status = opts.step(s, un)
        ctx.opts, ctx.status = opts, status
        ctx.save_for_backward(x, u)  # torch refuses the backward if they change in place
        st = _torch.from_numpy(status)
        ctx.mark_non_differentiable(st)
        return _torch.from_numpy(out), st

    @staticmethod
    def backward(ctx, g, _gstatus):
        x, u = ctx.saved_tensors
        gs, gu = ctx.opts.vjp(_numpy(x, "x"), _numpy(u, "u"), _numpy(g, "grad"), ctx.status)
        return _torch.from_numpy(gs), _torch.from_numpy(gu), None, None, None


def step(x, u, *, dt=0.01, actuation="pattern2", substeps=1, params=None,
         return_status=False):
    """One control step of n unicycles: x (n, 12) float64, u (n, nu) float64 (N m, the
    order of `unicycle.ACTUATORS[actuation]`) -> x' (n, 12), differentiable in x and u
    (the exact transpose of the step's Jacobian, not differences).

    `dt` (s), `substeps` and `params` (None, a `Params`, a dict of per-env fields or an
    (n, 37) table, as `Batch` takes) as `Batch`. With ``return_status=True`` returns
    (x', status), status an (n,) int32 tensor: 0, or the env's `unicycle.batch.STATUS`
    code (its row of x' is NaN and its gradient rows are zero; the other envs are
    unaffected). The torques are held over the step (zero-order hold). When no gradient
    is wanted (neither x nor u requires one, or under `torch.no_grad`) no graph is
    recorded: the call is the C step and zero-copy wraps of its results."""
    opts = _diffstep.options(dt, actuation, substeps, params)
    s, un = _numpy(x, "x"), _numpy(u, "u")
    if _torch.is_grad_enabled() and (x.requires_grad or u.requires_grad):
        out, status = _Step.apply(x, u, s, un, opts)
        return (out, status) if return_status else out
    o, st = opts.step(s, un)
    return (_torch.from_numpy(o), _torch.from_numpy(st)) if return_status else _torch.from_numpy(o)
