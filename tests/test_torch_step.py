"""unicycle.torch.step: the differentiable step on the 12-state (docs/gradients.md)."""

import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

import unicycle
from unicycle.linearize import DIFF_STATES, diff_state, full_state_diff

torch = pytest.importorskip("torch")
import unicycle.torch as ut  # noqa: E402  (plainly: a broken import fails, not skips)


def states(rng, n, tilt=0.3, rate=1.0):
    s = np.zeros((n, 12))
    s[:, :2] = rng.normal(0, 1, (n, 2))
    s[:, 2:7] = rng.normal(0, tilt, (n, 5))
    s[:, 7:] = rng.normal(0, rate, (n, 5))
    return s


def test_import_unicycle_does_not_import_torch_and_missing_torch_names_the_extra():
    code = ("import sys, unicycle; assert 'torch' not in sys.modules, 'torch imported'\n"
            "sys.modules['torch'] = None\n"
            "try:\n    import unicycle.torch\nexcept ImportError as e:\n    print(e)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert "unicycle[torch]" in res.stdout


def test_state_conversion_round_trip_and_matches_model_step():
    rng = np.random.default_rng(1)
    model = unicycle.Model()
    s = states(rng, 6)
    x = full_state_diff(model, s)
    assert DIFF_STATES[:3] == ("x0", "y0", "psi") and len(DIFF_STATES) == 12
    assert np.array_equal(diff_state(x), s)
    b = unicycle.Batch(6)
    assert np.array_equal(full_state_diff(b, s), x)          # the batch's C assembly: same bits
    assert np.max(np.abs([model.residuals(r[:11], r[11:])[0] for r in x])) < 1e-12
    u = rng.normal(0, 1, (6, 4))
    out = ut.step(torch.from_numpy(s), torch.from_numpy(u), dt=0.01).numpy()
    for i in range(6):
        q, qd = model.step(x[i, :11], x[i, 11:], model.actuate(u[i]), 0.01)
        assert np.array_equal(out[i], diff_state(np.concatenate([q, qd])))


def test_gradcheck_and_exact_transpose_of_the_step_jacobians():
    rng = np.random.default_rng(2)
    s, u = states(rng, 4), rng.normal(0, 1, (4, 4))
    xt = torch.tensor(s, requires_grad=True)
    ut_ = torch.tensor(u, requires_grad=True)
    for sub in (1, 2):
        def f(a, b, sub=sub):
            return ut.step(a, b, substeps=sub)
        assert torch.autograd.gradcheck(f, (xt, ut_), eps=1e-6, atol=1e-6, rtol=1e-5)
    # the backward is (A, B, P)^T g of Model.step_jacobians
    model = unicycle.Model()
    g = rng.normal(0, 1, (4, 12))
    ut.step(xt, ut_).backward(torch.from_numpy(g))
    for i in range(4):
        x = full_state_diff(model, s[i])
        A, B, P, *_ = model.step_jacobians(x[:11], x[11:], u[i], 0.01, full=True)
        J = np.zeros((12, 16))
        J[:2, :2] = np.eye(2)
        J[:2, 2:12], J[:2, 12:] = P[:, :10], P[:, 10:]
        J[2:, 2:12], J[2:, 12:] = A, B
        want = J.T @ g[i]
        got = np.concatenate([xt.grad[i].numpy(), ut_.grad[i].numpy()])
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


def test_no_graph_when_no_gradient_is_wanted_and_the_same_bits_either_way():
    rng = np.random.default_rng(5)
    s, u = states(rng, 9), rng.normal(0, 1, (9, 4))
    plain = ut.step(torch.from_numpy(s), torch.from_numpy(u))
    assert plain.grad_fn is None and not plain.requires_grad
    xt = torch.tensor(s, requires_grad=True)
    graph = ut.step(xt, torch.from_numpy(u))
    assert graph.grad_fn is not None
    with torch.no_grad():
        off = ut.step(xt, torch.from_numpy(u))
    assert off.grad_fn is None
    assert torch.equal(plain, graph.detach()) and torch.equal(plain, off)
    # a strided view (every other env) goes in as its contiguous copy
    st, ust = torch.from_numpy(states(rng, 18)), torch.from_numpy(rng.normal(0, 1, (18, 4)))
    assert torch.equal(ut.step(st[::2], ust[::2]), ut.step(st[::2].clone(), ust[::2].clone()))
    # diff_state is C-ordered: from_numpy of it goes in without a copy
    assert diff_state(full_state_diff(unicycle.Batch(9), s)).flags.c_contiguous


def test_nan_env_is_isolated_and_reported():
    rng = np.random.default_rng(3)
    s, u = states(rng, 5), rng.normal(0, 1, (5, 4))
    s[2, 4] = np.nan
    u[4, 0] = np.inf
    xt = torch.tensor(s, requires_grad=True)
    ut_ = torch.tensor(u, requires_grad=True)
    out, status = ut.step(xt, ut_, return_status=True)
    assert status.dtype == torch.int32
    assert status.tolist() == [0, 0, 1, 0, 1]
    assert torch.isnan(out[[2, 4]]).all() and torch.isfinite(out[[0, 1, 3]]).all()
    ok = [0, 1, 3]
    ref = ut.step(torch.from_numpy(s[ok]), torch.from_numpy(u[ok]))
    assert torch.equal(out[ok], ref)
    out[ok].sum().backward()
    assert (xt.grad[[2, 4]] == 0).all() and (ut_.grad[[2, 4]] == 0).all()
    assert torch.isfinite(xt.grad).all()


def test_bad_arguments_name_themselves():
    x, u = torch.zeros(3, 12, dtype=torch.float64), torch.zeros(3, 4, dtype=torch.float64)
    with pytest.raises(TypeError, match="x: expected a float64"):
        ut.step(x.float(), u)
    with pytest.raises(ValueError, match=r"u: expected shape \(3, 4\)"):
        ut.step(x, u[:, :3])
    with pytest.raises(ValueError, match=r"x: expected shape \(n, 12\)"):
        ut.step(x[:, :11], u)
    with pytest.raises(ValueError, match="actuation"):
        ut.step(x, u, actuation="pattern9")
    with pytest.raises(ValueError, match="dt"):
        ut.step(x, u, dt=-1.0)
    with pytest.raises(TypeError, match="u: expected a torch.Tensor"):
        ut.step(x, np.zeros((3, 4)))
