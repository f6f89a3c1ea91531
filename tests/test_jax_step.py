"""unicycle.jax.step: the differentiable step through XLA's FFI (docs/gradients.md).

JAX runs in one subprocess (the `jax_runs` fixture): JAX starts threads, and the test
process forks later (SubprocVecEnv, the forked-child batch test), which JAX warns may
deadlock. The script checks everything and prints JSON; the tests assert on it."""

import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, computed_once

# found, not imported: this process stays free of JAX's threads
pytestmark = pytest.mark.skipif(importlib.util.find_spec("jax") is None, reason="needs jax")

SCRIPT = r"""
import json
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import unicycle
from unicycle import _diffstep
import unicycle.jax as uj

out = {}
def states(rng, n, tilt=0.3, rate=1.0):
    s = np.zeros((n, 12))
    s[:, :2] = rng.normal(0, 1, (n, 2))
    s[:, 2:7] = rng.normal(0, tilt, (n, 5))
    s[:, 7:] = rng.normal(0, rate, (n, 5))
    return s

# the step and its gradient are the C core's, under jit and vmap
rng = np.random.default_rng(1)
s, u = states(rng, 6), rng.normal(0, 1, (6, 4))
want, status = _diffstep.step(s, u)
out["status_clean"] = status.tolist()
out["eager_bits"] = bool(np.array_equal(np.asarray(uj.step(s, u)), want))
out["jit_bits"] = bool(np.array_equal(np.asarray(jax.jit(uj.step)(s, u)), want))
g = rng.normal(0, 1, (6, 12))
gs, gu = jax.jit(jax.grad(lambda s, u: jnp.sum(uj.step(s, u) * g), argnums=(0, 1)))(s, u)
rs, ru = _diffstep.vjp_jacobians(s, u, g)          # the formed Jacobians, transposed
out["grad_rel"] = max(float(np.max(np.abs(gs - rs)) / np.max(np.abs(rs))),
                      float(np.max(np.abs(gu - ru)) / np.max(np.abs(ru))))
out["grad_is_torch_vjp_bits"] = bool(np.array_equal(np.asarray(gs), _diffstep.vjp(s, u, g)[0]))
S, U = np.stack([s, 0.5 * s, -s]), np.stack([u, -u, 2 * u])
V = jax.vmap(uj.step)(S, U)
out["vmap_bits"] = all(bool(np.array_equal(np.asarray(V[k]), _diffstep.step(S[k], U[k])[0]))
                       for k in range(3))
Gs = jax.vmap(jax.grad(lambda s, u: jnp.sum(uj.step(s, u) * g)))(S, U)
out["vmap_grad_bits"] = bool(np.array_equal(np.asarray(Gs[0]), np.asarray(gs)))

# a 100-step rollout's gradient against Richardson-extrapolated central differences
def rollout_cost(x0, us, dt=0.01):
    def body(x, u):
        x = uj.step(x, u, dt=dt)
        return x, jnp.sum(x[:, 4] ** 2 + x[:, 5] ** 2)
    xT, tilt = jax.lax.scan(body, x0, us)
    return (jnp.sum((xT[:, 0] - 0.2) ** 2 + (xT[:, 1] - 0.1) ** 2 + (xT[:, 3] - 0.3) ** 2)
            + 1e-2 * jnp.sum(tilt))

rng = np.random.default_rng(2)
x0, us = states(rng, 2, tilt=0.05, rate=0.3), rng.normal(0, 0.5, (100, 2, 4))
f = jax.jit(rollout_cost)
gx, gu = jax.jit(jax.grad(rollout_cost, argnums=(0, 1)))(x0, us)
rel = []
for _ in range(3):
    vx, vu = rng.normal(0, 1, x0.shape), rng.normal(0, 1, us.shape)
    exact = float(np.sum(gx * vx) + np.sum(gu * vu))
    def d(h, vx=vx, vu=vu):
        return (float(f(x0 + h * vx, us + h * vu)) - float(f(x0 - h * vx, us - h * vu))) / (2 * h)
    rich = (4 * d(5e-4) - d(1e-3)) / 3
    rel.append(abs(exact - rich) / abs(rich))
out["richardson_rel"] = rel

# the compiled rollout and its gradient make no Python call per step
calls = {"step": 0, "vjp": 0}
real_step, real_vjp = uj._call_step, uj._call_vjp
def count_step(*a):
    calls["step"] += 1
    return real_step(*a)
def count_vjp(*a):
    calls["vjp"] += 1
    return real_vjp(*a)
uj._call_step, uj._call_vjp = count_step, count_vjp
rng = np.random.default_rng(3)
x0, us = states(rng, 3, tilt=0.05, rate=0.3), rng.normal(0, 0.5, (100, 3, 4))
vg = jax.jit(jax.value_and_grad(rollout_cost, argnums=1))
v1, g1 = vg(x0, us)
out["traced_calls"] = dict(calls)
v2, g2 = vg(x0, 0.9 * us)
out["compiled_calls"] = dict(calls)
out["second_call_finite_and_new"] = bool(np.isfinite(g2).all() and float(v2) != float(v1))
uj._call_step, uj._call_vjp = real_step, real_vjp

# a NaN env: its status, NaN row, zero gradient rows; the others unaffected
rng = np.random.default_rng(4)
s, u = states(rng, 5), rng.normal(0, 1, (5, 4))
s[1, 3] = np.nan
o, st = uj.step(s, u, return_status=True)
ok = [0, 2, 3, 4]
out["nan_status"] = np.asarray(st).tolist()
out["nan_row"] = bool(np.isnan(np.asarray(o[1])).all())
out["nan_others_bits"] = bool(np.array_equal(np.asarray(o)[ok], _diffstep.step(s[ok], u[ok])[0]))
gs = jax.grad(lambda s: jnp.sum(jnp.where(jnp.isfinite(uj.step(s, u)), uj.step(s, u), 0)))(s)
out["nan_grad"] = bool((np.asarray(gs[1]) == 0).all() and np.isfinite(np.asarray(gs)).all())
out["pattern1_shape"] = list(uj.step(s[ok], u[ok, :3], actuation="pattern1").shape)
errors = {}
for name, call in (("f32", lambda: uj.step(jnp.asarray(s, dtype=jnp.float32), u)),
                   ("shape", lambda: uj.step(s, u[:, :3]))):
    try:
        call()
    except (TypeError, ValueError) as e:
        errors[name] = f"{type(e).__name__}: {e}"
out["errors"] = errors

# docs/gradients.md's JAX worked example: the heading after 2 s, and the torch run's
from scipy.optimize import minimize
from unicycle.linearize import equilibrium
model = unicycle.Model()
z0, u0 = equilibrium(model, "pattern2")
s0 = jnp.asarray(np.concatenate([[0.0, 0.0], z0]))[None]
T, dt = 200, 0.01
def rollout_jax(du):
    def body(s, d):
        s = uj.step(s, (jnp.asarray(u0) + d)[None], dt=dt)
        return s, s[0]
    return jax.lax.scan(body, s0, du)[1]
def cost_jax(flat):
    du = flat.reshape(T, 4)
    path = rollout_jax(du)
    tilt = jnp.mean(path[:, 4] ** 2 + (path[:, 5] - z0[3]) ** 2)
    return 100 * (path[-1, 3] - 0.5) ** 2 + 100 * tilt + 1e-4 * jnp.mean(du ** 2)
value_and_grad = jax.jit(jax.value_and_grad(cost_jax))
res = minimize(lambda w: tuple(np.asarray(v, dtype=float) for v in value_and_grad(w)),
               np.zeros(T * 4), jac=True, method="L-BFGS-B", options={"maxiter": 200})
out["example_heading"] = float(rollout_jax(res.x.reshape(T, 4))[-1, 3])
print(json.dumps(out))
"""


def _jax_runs():
    res = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         cwd=ROOT)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def jax_runs(tmp_path_factory, worker_id):
    # XLA's compiles: once per session, not once per xdist worker
    return computed_once(tmp_path_factory, worker_id, "jax_step_runs", _jax_runs)


def test_import_unicycle_does_not_import_jax_and_missing_jax_names_the_extra():
    code = ("import sys, unicycle; assert 'jax' not in sys.modules, 'jax imported'\n"
            "sys.modules['jax'] = None\n"
            "try:\n    import unicycle.jax\nexcept ImportError as e:\n    print(e)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert "unicycle[jax]" in res.stdout


def test_step_and_gradient_are_the_c_cores_under_jit_and_vmap(jax_runs):
    r = jax_runs
    assert r["status_clean"] == [0] * 6
    assert r["eager_bits"] and r["jit_bits"] and r["vmap_bits"] and r["vmap_grad_bits"]
    assert r["grad_rel"] <= 1e-12            # the transposed Jacobians
    assert r["grad_is_torch_vjp_bits"]       # the same C VJP as unicycle.torch


def test_grad_of_a_100_step_rollout_matches_richardson_differences(jax_runs):
    """jax.grad of a 100-step lax.scan rollout cost along 3 random directions against
    Richardson-extrapolated central differences (h = 1e-3 and 5e-4: truncation O(h^4))."""
    assert max(jax_runs["richardson_rel"]) <= 1e-8, jax_runs["richardson_rel"]


def test_a_jitted_scan_rollout_and_its_gradient_make_no_python_call_per_step(jax_runs):
    traced, compiled = jax_runs["traced_calls"], jax_runs["compiled_calls"]
    assert 1 <= traced["step"] <= 4 and traced["vjp"] == 1, traced   # tracing, not 100 steps
    assert compiled == traced                                        # the compiled call: none
    assert jax_runs["second_call_finite_and_new"]


def test_nan_env_isolated_status_and_bad_input_refused(jax_runs):
    r = jax_runs
    assert r["nan_status"] == [0, 1, 0, 0, 0]
    assert r["nan_row"] and r["nan_others_bits"] and r["nan_grad"]
    assert r["pattern1_shape"] == [4, 12]
    assert r["errors"]["f32"].startswith("TypeError: x: expected float64")
    assert r["errors"]["shape"].startswith("ValueError: u: expected shape (n, 4)")


def test_the_docs_jax_example_finds_the_torch_examples_heading(jax_runs):
    """docs/gradients.md's JAX version of the worked example: the heading 0.5 rad after 2 s,
    and the same optimum as the torch version (0.49998515..., the same C step and VJP)."""
    assert abs(jax_runs["example_heading"] - 0.5) < 1e-3
    assert np.isclose(jax_runs["example_heading"], 0.4999851519953711, rtol=0, atol=1e-9)
