"""unicycle.torch.step under torch.func, torch.compile and the derivatives it refuses
(docs/gradients.md, "PyTorch"): `grad`, `vjp`, `vmap`, `jacrev` and autograd.functional's
vectorized Jacobian give autograd's bits; forward mode (dual tensors, `jvp`, `jacfwd`) is the
C forward mode; a compiled rollout has no graph break at the step and gives the eager bits,
forward and backward; a Hessian and gradgradcheck raise RuntimeError naming what is not
implemented (before, the Hessian was silently zero and a dual tensor's tangent silently
dropped); and the options are refused by name whatever the
calls before them."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")
import unicycle.torch as ut  # noqa: E402  (after torch: a broken import fails, not skips)


@pytest.fixture(scope="module")
def xu():
    g = torch.Generator().manual_seed(3)
    n = 3
    x = torch.zeros(n, 12, dtype=torch.float64)
    x[:, :2] = torch.randn(n, 2, generator=g, dtype=torch.float64)
    x[:, 2:7] = 0.2 * torch.randn(n, 5, generator=g, dtype=torch.float64)
    x[:, 7:] = 0.5 * torch.randn(n, 5, generator=g, dtype=torch.float64)
    u = torch.randn(n, 4, generator=g, dtype=torch.float64)
    w = torch.randn(n, 12, generator=g, dtype=torch.float64)
    return x, u, w


def autograd_grads(x, u, w, **kw):
    xx, uu = x.clone().requires_grad_(), u.clone().requires_grad_()
    (ut.step(xx, uu, **kw) * w).sum().backward()
    return xx.grad, uu.grad


def test_func_grad_and_vjp_are_autograd_bits(xu):
    x, u, w = xu
    gx, gu = autograd_grads(x, u, w, substeps=2)
    fx, fu = torch.func.grad(lambda a, b: (ut.step(a, b, substeps=2) * w).sum(),
                             argnums=(0, 1))(x, u)
    assert torch.equal(fx, gx) and torch.equal(fu, gu)
    out, pull = torch.func.vjp(lambda a, b: ut.step(a, b, substeps=2), x, u)
    assert torch.equal(out, ut.step(x, u, substeps=2))
    vx, vu = pull(w)
    assert torch.equal(vx, gx) and torch.equal(vu, gu)
    assert gx.abs().sum() > 0 and gu.abs().sum() > 0


def test_jacrev_and_vectorized_jacobian_are_autograd_bits(xu):
    x, u, _ = xu
    J = torch.autograd.functional.jacobian(lambda a, b: ut.step(a, b), (x, u))
    R = torch.func.jacrev(lambda a, b: ut.step(a, b), argnums=(0, 1))(x, u)
    V = torch.autograd.functional.jacobian(lambda a, b: ut.step(a, b), (x, u), vectorize=True)
    for j, r, v in zip(J, R, V, strict=True):
        assert torch.equal(r, j) and torch.equal(v, j)
    # the envs are independent, and x0, y0 carry over: d x0' / d x0 = 1
    assert torch.equal(J[0][0, :, 1], torch.zeros(12, 12, dtype=torch.float64))
    assert J[0][0, 0, 0, 0] == 1.0


def test_vmap_is_the_batched_call_bits(xu):
    x, u, _ = xu
    X = torch.stack([x, x + 1e-3, x - 1e-3])
    U = torch.stack([u, u, 0.5 * u])
    V, S = torch.func.vmap(lambda a, b: ut.step(a, b, return_status=True))(X, U)
    for k in range(3):
        assert torch.equal(V[k], ut.step(X[k], U[k]))
        assert S[k].tolist() == [0, 0, 0]
    # x mapped, u shared
    V2 = torch.func.vmap(ut.step, in_dims=(0, None))(X, u)
    assert torch.equal(V2[2], ut.step(X[2], u))
    # per-example gradients: vmap of grad
    G = torch.func.vmap(torch.func.grad(lambda a, b: ut.step(a, b).sum()))(X, U)
    for k in range(3):
        assert torch.equal(G[k], torch.func.grad(lambda a, b: ut.step(a, b).sum())(X[k], U[k]))


def rollout(x, us):
    for k in range(us.shape[0]):
        x = ut.step(x, us[k])
    return x


def test_compiled_rollout_has_no_graph_break_and_eager_bits(xu):
    x, u, _ = xu
    us = 0.1 * torch.stack([u, -u, u, 0.5 * u])
    explained = torch._dynamo.explain(rollout)(x, us)
    assert explained.graph_break_count == 0, explained.break_reasons
    compiled = torch.compile(rollout, fullgraph=True, backend="eager")
    assert torch.equal(compiled(x, us), rollout(x, us))
    # and its backward
    xe, xc = x.clone().requires_grad_(), x.clone().requires_grad_()
    rollout(xe, us).sum().backward()
    compiled(xc, us).sum().backward()
    assert torch.equal(xc.grad, xe.grad)


def test_per_env_parameters_under_func_and_compile(xu):
    from unicycle.batch import params_table

    x, u, _ = xu
    P = {"m_w": np.array([1.0, 1.2, 1.4])}
    want = ut.step(x, u, params=P)
    assert not torch.equal(want, ut.step(x, u))                  # the parameters matter
    X = torch.stack([x, x + 1e-3])
    V = torch.func.vmap(lambda a: ut.step(a, u, params=P))(X)
    assert torch.equal(V[0], want) and torch.equal(V[1], ut.step(X[1], u, params=P))
    g = torch.func.grad(lambda a: ut.step(a, u, params=P).sum())(x)
    xx = x.clone().requires_grad_()
    ut.step(xx, u, params=P).sum().backward()
    assert torch.equal(g, xx.grad)
    # a table tensor is traced whole; a dict is built outside the graph (one break)
    T = torch.from_numpy(params_table(3, P))
    assert torch.equal(ut.step(x, u, params=T), want)
    compiled = torch.compile(lambda a: ut.step(a, u, params=T), fullgraph=True, backend="eager")
    assert torch.equal(compiled(x), want)
    with pytest.raises(ValueError, match=r"params: expected a table of shape \(37,\) or \(3, 37\)"):
        torch.compile(lambda a: ut.step(a, u, params=T[:2]), backend="eager")(x)


def test_second_order_is_refused_by_name(xu):
    x, u, _ = xu
    with pytest.raises(RuntimeError, match="second-order derivatives .* not implemented"):
        torch.autograd.functional.hessian(lambda a: ut.step(a, u).square().sum(), x)
    xx = x.clone().requires_grad_()
    with pytest.raises(RuntimeError, match="second-order"):
        torch.autograd.gradgradcheck(lambda a: ut.step(a, u), (xx,))
    # torch.func.hessian is jacfwd of jacrev: the forward mode of the backward refuses
    with pytest.raises(RuntimeError, match="second-order"):
        torch.func.hessian(lambda a: ut.step(a, u).square().sum())(x)
    with pytest.raises(RuntimeError, match="second-order"):
        torch.func.jacrev(torch.func.jacfwd(lambda a: ut.step(a, u).square().sum()))(x)
    with pytest.raises(RuntimeError, match="second-order"):
        torch.func.jacrev(torch.func.jacrev(lambda a: ut.step(a, u).square().sum()))(x)
    # first order with create_graph=True is still exact, the refusal only on its use
    g, = torch.autograd.grad(ut.step(xx, u).sum(), xx, create_graph=True)
    assert torch.equal(g, torch.func.grad(lambda a: ut.step(a, u).sum())(x))


def test_forward_mode_is_the_c_forward_mode(xu):
    """dual tensors, torch.func.jvp and jacfwd run the C step Jacobians (Batch.step_jacobians):
    the transpose of the reverse mode to rounding (before, a dual tensor's tangent was
    silently dropped), a failed env's tangent rows NaN and the others unaffected"""
    import torch.autograd.forward_ad as fwAD

    x, u, w = xu
    Jr = torch.func.jacrev(lambda a, b: ut.step(a, b), argnums=(0, 1))(x, u)
    Jf = torch.func.jacfwd(lambda a, b: ut.step(a, b), argnums=(0, 1))(x, u)
    for r, f in zip(Jr, Jf, strict=True):
        assert (r - f).abs().max() <= 1e-12 * r.abs().max()
    with fwAD.dual_level():
        out = ut.step(fwAD.make_dual(x, w), u)
        primal, tangent = fwAD.unpack_dual(out)
    assert torch.equal(primal, ut.step(x, u))
    want = torch.einsum("nimj,mj->ni", Jr[0], w)
    assert (tangent - want).abs().max() <= 1e-12 * want.abs().max()
    out2, tangent2 = torch.func.jvp(lambda a: ut.step(a, u), (x,), (w,))
    assert torch.equal(out2, primal) and torch.equal(tangent2, tangent)
    bad = x.clone()
    bad[1, 4] = float("nan")
    with fwAD.dual_level():
        t = fwAD.unpack_dual(ut.step(fwAD.make_dual(bad, w), u)).tangent
    assert torch.isnan(t[1]).all() and torch.equal(t[[0, 2]], tangent[[0, 2]])


def test_options_are_checked_whatever_the_calls_before(xu):
    x, u, _ = xu
    ut.step(x, u, substeps=1)          # fills the options cache, which compares True == 1
    ut.step(x, u, dt=1.0)
    with pytest.raises(TypeError, match="substeps: expected an int"):
        ut.step(x, u, substeps=True)
    with pytest.raises(TypeError, match="substeps: expected an int"):
        ut.step(x, u, substeps=1.0)
    with pytest.raises(TypeError, match="dt: expected a number"):
        ut.step(x, u, dt=True)
    with pytest.raises(TypeError, match="dt: expected a number"):
        ut.step(x, u, dt="0.01")
    with pytest.raises(TypeError, match="return_status: expected a bool"):
        ut.step(x, u, return_status="yes")
    with pytest.raises(ValueError, match="actuation: expected one of"):
        ut.step(x, u, actuation=["pattern2"])
    with pytest.raises(TypeError, match="params: expected None, Params"):
        ut.step(x, u, params="table1")
    with pytest.raises(ValueError, match=r"x: expected shape \(n, 12\) with n >= 1"):
        ut.step(x[:0], u[:0])
    # a numpy integer substeps and an int dt are numbers: accepted, the same bits as 1 and 1.0
    assert torch.equal(ut.step(x, u, substeps=np.int64(2)), ut.step(x, u, substeps=2))
    assert np.array_equal(ut.step(x, u, dt=1).numpy(), ut.step(x, u, dt=1.0).numpy(),
                          equal_nan=True)


def test_workspaces_are_bounded_and_independent_of_the_parameters():
    import unicycle
    from unicycle import _diffstep
    from unicycle.linearize import diff_state, full_state_diff
    w = _diffstep.Workspaces(2)
    seen = [w.get(n, 0.01, "pattern2", 1) for n in (1, 2, 3)]
    assert len(w) == 2
    assert w.get(3, 0.01, "pattern2", 1) is seen[2]       # kept: the same Batch
    assert w.get(1, 0.01, "pattern2", 1) is not seen[0]   # dropped, made again
    with pytest.raises(ValueError, match="size: expected an int >= 1"):
        _diffstep.Workspaces(0)
    # fresh parameters every call reuse one workspace, each call its own parameters
    x, u = torch.zeros(2, 12, dtype=torch.float64), torch.zeros(2, 4, dtype=torch.float64)
    x[:, 5] = 0.1
    ut.step(x, u)
    before = _diffstep.WORKSPACES.get(2, 0.01, "pattern2", 1)
    for k in range(3 * _diffstep.WORKSPACES_KEPT):
        p = unicycle.Params(m_w=1.0 + 0.01 * k)
        got = ut.step(x, u, params={"m_w": p.m_w})
        b = unicycle.Batch(2, params=p, dt=0.01, tilt_limit=(np.inf, np.inf))
        b.reset(None, full_state_diff(b, x.numpy()))
        b.step(u.numpy())
        assert np.array_equal(got.numpy(), diff_state(b.state))
    assert _diffstep.WORKSPACES.get(2, 0.01, "pattern2", 1) is before
    assert len(_diffstep.WORKSPACES) <= _diffstep.WORKSPACES_KEPT
    # Table 1 again after other parameters: set back, the same bits as before
    assert torch.equal(ut.step(x, u), ut.step(x, u, params=unicycle.Params()))
    with pytest.raises(ValueError, match=r"params \(env 1\): "):
        ut.step(x, u, params={"m_w": np.array([1.0, -1.0])})
    assert torch.equal(ut.step(x, u, params={"m_w": np.array([1.0, 1.0])})[0],
                       ut.step(x[:1], u[:1], params={"m_w": 1.0})[0])
