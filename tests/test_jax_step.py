"""unicycle.jax.step: the differentiable step through XLA's FFI (docs/gradients.md)."""

import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

jax = pytest.importorskip("jax")
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import unicycle  # noqa: E402
from unicycle import _diffstep  # noqa: E402

uj = pytest.importorskip("unicycle.jax")


def states(rng, n, tilt=0.3, rate=1.0):
    s = np.zeros((n, 12))
    s[:, :2] = rng.normal(0, 1, (n, 2))
    s[:, 2:7] = rng.normal(0, tilt, (n, 5))
    s[:, 7:] = rng.normal(0, rate, (n, 5))
    return s


def test_import_unicycle_does_not_import_jax_and_missing_jax_names_the_extra():
    code = ("import sys, unicycle; assert 'jax' not in sys.modules, 'jax imported'\n"
            "sys.modules['jax'] = None\n"
            "try:\n    import unicycle.jax\nexcept ImportError as e:\n    print(e)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert "unicycle[jax]" in res.stdout


def test_step_and_gradient_are_the_c_cores_under_jit_and_vmap():
    rng = np.random.default_rng(1)
    s, u = states(rng, 6), rng.normal(0, 1, (6, 4))
    want, status = _diffstep.step(s, u)
    assert not status.any()
    assert np.array_equal(np.asarray(uj.step(s, u)), want)
    assert np.array_equal(np.asarray(jax.jit(uj.step)(s, u)), want)
    g = rng.normal(0, 1, (6, 12))
    gs, gu = jax.jit(jax.grad(lambda s, u: jnp.sum(uj.step(s, u) * g), argnums=(0, 1)))(s, u)
    rs, ru = _diffstep.vjp_jacobians(s, u, g)          # the formed Jacobians, transposed
    assert np.allclose(gs, rs, rtol=1e-12, atol=1e-12 * np.abs(rs).max())
    assert np.allclose(gu, ru, rtol=1e-12, atol=1e-12 * np.abs(ru).max())
    S, U = np.stack([s, 0.5 * s, -s]), np.stack([u, -u, 2 * u])
    V = jax.vmap(uj.step)(S, U)
    for k in range(3):
        assert np.array_equal(np.asarray(V[k]), _diffstep.step(S[k], U[k])[0])
    Gs = jax.vmap(jax.grad(lambda s, u: jnp.sum(uj.step(s, u) * g)))(S, U)
    assert np.array_equal(np.asarray(Gs[0]), np.asarray(gs))


def rollout_cost(x0, us, dt=0.01):
    """A 100-step open-loop rollout from x0 (n, 12) under us (T, n, 4): the squared
    distance of the final contact point from (0.2, 0.1), the final heading from 0.3 and a
    tilt penalty along the way."""
    def body(x, u):
        x = uj.step(x, u, dt=dt)
        return x, jnp.sum(x[:, 4] ** 2 + x[:, 5] ** 2)
    xT, tilt = jax.lax.scan(body, x0, us)
    return (jnp.sum((xT[:, 0] - 0.2) ** 2 + (xT[:, 1] - 0.1) ** 2 + (xT[:, 3] - 0.3) ** 2)
            + 1e-2 * jnp.sum(tilt))


def test_grad_of_a_100_step_rollout_matches_richardson_differences():
    """jax.grad of rollout_cost against Richardson-extrapolated central differences along
    random directions (h = 1e-3 and 5e-4: truncation O(h^4) ~ 1e-12), to 1e-8 relative."""
    rng = np.random.default_rng(2)
    n, T = 2, 100
    x0 = states(rng, n, tilt=0.05, rate=0.3)
    us = rng.normal(0, 0.5, (T, n, 4))
    f = jax.jit(rollout_cost)
    gx, gu = jax.jit(jax.grad(rollout_cost, argnums=(0, 1)))(x0, us)
    for _ in range(3):
        vx, vu = rng.normal(0, 1, x0.shape), rng.normal(0, 1, us.shape)
        exact = float(np.sum(gx * vx) + np.sum(gu * vu))

        def d(h, vx=vx, vu=vu):
            return (float(f(x0 + h * vx, us + h * vu)) - float(f(x0 - h * vx, us - h * vu))) \
                / (2 * h)
        h = 1e-3
        rich = (4 * d(h / 2) - d(h)) / 3
        assert abs(exact - rich) <= 1e-8 * abs(rich), (exact, rich)


def test_a_jitted_scan_rollout_and_its_gradient_make_no_python_call_per_step(monkeypatch):
    calls = {"step": 0, "vjp": 0}
    real_step, real_vjp = uj._call_step, uj._call_vjp

    def count_step(*a):
        calls["step"] += 1
        return real_step(*a)

    def count_vjp(*a):
        calls["vjp"] += 1
        return real_vjp(*a)
    monkeypatch.setattr(uj, "_call_step", count_step)
    monkeypatch.setattr(uj, "_call_vjp", count_vjp)
    rng = np.random.default_rng(3)
    x0, us = states(rng, 3, tilt=0.05, rate=0.3), rng.normal(0, 0.5, (100, 3, 4))
    vg = jax.jit(jax.value_and_grad(rollout_cost, argnums=1))
    v1, g1 = vg(x0, us)
    traced = dict(calls)
    assert 1 <= traced["step"] <= 4 and traced["vjp"] == 1, traced  # tracing, not 100 steps
    v2, g2 = vg(x0, 0.9 * us)
    assert calls == traced                                      # the compiled call: none
    assert np.isfinite(g2).all() and float(v2) != float(v1)


def test_nan_env_isolated_status_and_float32_refused():
    rng = np.random.default_rng(4)
    s, u = states(rng, 5), rng.normal(0, 1, (5, 4))
    s[1, 3] = np.nan
    out, status = uj.step(s, u, return_status=True)
    assert np.asarray(status).tolist() == [0, 1, 0, 0, 0]
    assert np.isnan(np.asarray(out[1])).all()
    ok = [0, 2, 3, 4]
    assert np.array_equal(np.asarray(out)[ok], _diffstep.step(s[ok], u[ok])[0])
    gs = jax.grad(lambda s: jnp.sum(jnp.where(jnp.isfinite(uj.step(s, u)), uj.step(s, u), 0)))(s)
    assert (np.asarray(gs[1]) == 0).all() and np.isfinite(np.asarray(gs)).all()
    with pytest.raises(TypeError, match="x: expected float64"):
        uj.step(jnp.asarray(s, dtype=jnp.float32), u)
    with pytest.raises(ValueError, match=r"u: expected shape \(n, 4\)"):
        uj.step(s, u[:, :3])
    assert unicycle.ACTUATORS["pattern1"] and uj.step(s[ok], u[ok, :3],
                                                      actuation="pattern1").shape == (4, 12)
