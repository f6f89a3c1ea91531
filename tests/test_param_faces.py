"""Gradients with respect to the parameters through the faces: `unicycle.torch.step(x, u,
params=P)` fills P.grad, `jax.grad` of `unicycle.jax.step` with respect to its params
operand; both against Richardson differences of the forward step (tests/param_reference.py)
and against each other (JAX in a subprocess: tests/test_jax_step.py says why)."""

import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

import unicycle
from unicycle import _diffstep

sys.path.insert(0, str(ROOT / "tests"))
from param_reference import param_jacobian  # noqa: E402

N = 4


def states(rng, n, tilt=0.2, rate=1.0):
    s = np.zeros((n, 12))
    s[:, :2] = rng.normal(0, 1, (n, 2))
    s[:, 2:7] = rng.normal(0, tilt, (n, 5))
    s[:, 7:] = rng.normal(0, rate, (n, 5))
    return s


def case(seed=0):
    """(s, u, table (n, 37) of perturbed parameters, g): the states, torques, parameters
    and cotangents the faces are checked at"""
    rng = np.random.default_rng(seed)
    s, u = states(rng, N), rng.normal(0, 1, (N, 4))
    table = np.tile(unicycle.Params().to_array(), (N, 1))
    table *= 1 + 0.05 * rng.uniform(-1, 1, table.shape)
    return s, u, table, rng.normal(0, 1, (N, 12))


def reference(s, u, table, g, dt=0.01, substeps=1):
    """(ds+/dp)^T g of each env by differences, and the scale each is compared at"""
    want = np.stack([param_jacobian(s[i], u[i], table[i], dt, substeps=substeps).T @ g[i]
                     for i in range(len(s))])
    return want, np.abs(want).max(axis=1, keepdims=True)


def test_the_oracle_converges():
    """the differences at two steps (1e-3 and 3e-4 of each slot) agree: their error is
    far below the tolerances the faces are held to"""
    import param_reference as ref
    s, u, table, _ = case(1)
    a = param_jacobian(s[0], u[0], table[0])
    old = ref.REL_STEP
    try:
        ref.REL_STEP = 3e-4
        b = param_jacobian(s[0], u[0], table[0])
    finally:
        ref.REL_STEP = old
    assert np.abs(a - b).max() < 1e-7 * np.abs(a).max()


def test_diffstep_vjp_wrt_params_matches_the_differences():
    s, u, table, g = case()
    gs, gu, gp = _diffstep.vjp(s, u, g, params=table, wrt_params=True)
    want, scale = reference(s, u, table, g)
    assert np.all(np.abs(gp - want) <= 1e-6 * scale), np.abs(gp - want).max()
    # the state and torque cotangents are the plain VJP's bits
    gs0, gu0 = _diffstep.vjp(s, u, g, params=table)
    assert np.array_equal(gs, gs0) and np.array_equal(gu, gu0)


torch_only = pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="needs torch")


@torch_only
def test_torch_params_grad_against_the_differences_and_gradcheck():
    import torch

    import unicycle.torch as ut
    s, u, table, g = case()
    x, uu, w = map(torch.from_numpy, (s, u, g))
    P = torch.from_numpy(table.copy()).requires_grad_()
    (ut.step(x, uu, params=P) * w).sum().backward()
    want, scale = reference(s, u, table, g)
    assert np.all(np.abs(P.grad.numpy() - want) <= 1e-6 * scale)
    # one (37,) table for every env: its gradient is the envs' sum
    P1 = torch.from_numpy(table[0].copy()).requires_grad_()
    (ut.step(x, uu, params=P1) * w).sum().backward()
    want1, _ = reference(s, u, np.tile(table[0], (N, 1)), g)
    assert np.allclose(P1.grad.numpy(), want1.sum(0), rtol=1e-6, atol=1e-6 * np.abs(want1).max())
    # torch's own differences of the whole function (x, u and P at once), the parameters as
    # relative changes (a slot at 0, I_1[0], may not go negative)
    t2 = torch.from_numpy(table[:2].copy())
    assert torch.autograd.gradcheck(
        lambda a, b, d: ut.step(a, b, params=t2 * (1 + d)),
        (x[:2].clone().requires_grad_(), uu[:2].clone().requires_grad_(),
         torch.zeros(2, 37, dtype=torch.float64, requires_grad=True)), eps=1e-7, atol=1e-5,
        rtol=1e-4)


@torch_only
def test_torch_params_grad_under_func_vmap_compile_and_forward_mode():
    import torch

    import unicycle.torch as ut
    s, u, table, g = case(2)
    x, uu, w = map(torch.from_numpy, (s, u, g))
    T = torch.from_numpy(table)
    P = T.clone().requires_grad_()
    (ut.step(x, uu, params=P) * w).sum().backward()

    def f(p):
        return (ut.step(x, uu, params=p) * w).sum()
    assert torch.equal(torch.func.grad(f)(T), P.grad)
    # a table per mapped call: one C call of all their envs, each call its own gradient
    G = torch.func.vmap(torch.func.grad(f))(torch.stack([T, T * 1.01]))
    assert torch.equal(G[0], P.grad)
    Q = (T * 1.01).requires_grad_()
    f(Q).backward()
    assert torch.equal(G[1], Q.grad)
    Pc = T.clone().requires_grad_()
    torch.compile(f, fullgraph=True, backend="eager")(Pc).backward()
    assert torch.equal(Pc.grad, P.grad)
    # forward mode: S tp from the C forward mode, the reverse mode's transpose to rounding
    tp = torch.from_numpy(np.random.default_rng(3).normal(0, 1, table.shape)) * T * 1e-2
    _, jvp = torch.func.jvp(lambda p: ut.step(x, uu, params=p), (T,), (tp,))
    vjp_dot = (P.grad * tp).sum()
    assert abs(float((jvp * w).sum() - vjp_dot)) < 1e-10 * float(
        (P.grad.abs() * tp.abs()).sum())


@torch_only
def test_torch_a_table_without_grad_skips_the_params_reverse_mode(monkeypatch):
    import torch

    import unicycle.torch as ut
    s, u, table, g = case()
    calls = []
    real = _diffstep.Options.vjp

    def counted(self, *a, **k):
        calls.append(bool(a[3] if len(a) > 3 else k.get("wrt_params", False)))
        return real(self, *a, **k)
    monkeypatch.setattr(_diffstep.Options, "vjp", counted)
    x = torch.from_numpy(s).requires_grad_()
    (ut.step(x, torch.from_numpy(u), params=torch.from_numpy(table)) *
     torch.from_numpy(g)).sum().backward()
    assert calls == [False]
    P = torch.from_numpy(table.copy()).requires_grad_()
    (ut.step(torch.from_numpy(s), torch.from_numpy(u), params=P) *
     torch.from_numpy(g)).sum().backward()
    assert calls == [False, True] and x.grad is not None and P.grad is not None


JAX = r"""
import json, resource
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import unicycle.jax as uj
d = json.loads(input())
s, u, table, g = (np.array(d[k]) for k in ("s", "u", "table", "g"))
out = {}
f = lambda p: jnp.sum(uj.step(s, u, params=p) * g)
out["grad"] = np.asarray(jax.grad(f)(table)).tolist()
out["jit_grad"] = np.asarray(jax.jit(jax.grad(f))(table)).tolist()
out["grad_37"] = np.asarray(jax.grad(f)(table[0])).tolist()
# the x, u and params cotangents at once; then vmap over tables: one C call
gx, gp = jax.grad(lambda x, p: jnp.sum(uj.step(x, u, params=p) * g), argnums=(0, 1))(s, table)
out["gp_with_gx"] = np.asarray(gp).tolist()
Ts = np.stack([table, table * 1.01])
vg = jax.jit(jax.vmap(jax.grad(f)))
out["vmap_grad"] = np.asarray(vg(Ts)).tolist()
out["vmap_grad_second"] = np.asarray(jax.grad(f)(Ts[1])).tolist()
jaxpr = str(jax.make_jaxpr(jax.vmap(jax.grad(f)))(Ts))
out["vmap_vjp_calls"] = jaxpr.count("unicycle_step_vjp_params")
out["vmap_step_calls"] = jaxpr.count("unicycle_step\"") + jaxpr.count("unicycle_step ")
# fresh parameters every call, under grad: the workspaces do not grow
def rss():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() / 2**20
n = 2048
X, U = np.zeros((n, 12)), np.zeros((n, 4))
X[:, 5] = 0.05
base = np.asarray(table[0])
rng = np.random.default_rng(0)
gstep = jax.jit(jax.grad(lambda p: jnp.sum(uj.step(X, U, params=p)[:, 5])))
def fresh():
    t = np.tile(base, (n, 1))
    t[:, 1] *= 1 + 0.05 * rng.uniform(-1, 1, n)
    return jnp.asarray(t)
for _ in range(5):
    gstep(fresh()).block_until_ready()
before = rss()
for _ in range(100):
    gstep(fresh()).block_until_ready()
out["rss_growth_mib"] = rss() - before
print(json.dumps(out))
"""


@pytest.mark.skipif(importlib.util.find_spec("jax") is None, reason="needs jax")
def test_jax_params_grad_against_the_differences_and_the_torch_face():
    s, u, table, g = case()
    arg = json.dumps({k: v.tolist() for k, v in zip(("s", "u", "table", "g"), (s, u, table, g))})
    res = subprocess.run([sys.executable, "-c", JAX], input=arg, capture_output=True,
                         text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    want, scale = reference(s, u, table, g)
    gp = np.array(out["grad"])
    assert np.all(np.abs(gp - want) <= 1e-6 * scale)
    assert np.array_equal(np.array(out["jit_grad"]), gp)
    assert np.array_equal(np.array(out["gp_with_gx"]), gp)
    # the same C reverse mode as the torch face's (and _diffstep's): the same bits
    exact = _diffstep.vjp(s, u, g, params=table, wrt_params=True)[2]
    assert np.abs(gp - exact).max() <= 1e-12 * np.abs(exact).max()
    # a (37,) table: the envs' sum
    g37 = _diffstep.vjp(s, u, g, params=table[0], wrt_params=True)[2].sum(0)
    assert np.allclose(np.array(out["grad_37"]), g37, rtol=1e-12, atol=1e-12 * np.abs(g37).max())
    # vmap over tables: each its own gradient, one C call for the whole batch
    V = np.array(out["vmap_grad"])
    assert np.array_equal(V[0], gp) and np.array_equal(V[1], np.array(out["vmap_grad_second"]))
    assert out["vmap_vjp_calls"] == 1
    # (not under AddressSanitizer, whose quarantine keeps 256 MB of freed memory: its leak
    # checker covers that run)
    assert out["rss_growth_mib"] < 16 or "asan" in os.environ.get("LD_PRELOAD", "")
    if importlib.util.find_spec("torch") is not None:
        import torch

        import unicycle.torch as ut
        P = torch.from_numpy(table.copy()).requires_grad_()
        (ut.step(torch.from_numpy(s), torch.from_numpy(u), params=P)
         * torch.from_numpy(g)).sum().backward()
        assert np.abs(P.grad.numpy() - gp).max() <= 1e-12 * np.abs(gp).max()
