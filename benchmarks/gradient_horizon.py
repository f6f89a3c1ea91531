"""Gradient-norm growth against the horizon on the upright robot (docs/gradients.md; not a
test): python -m benchmarks.gradient_horizon [--json F]

The upright unicycle at rest (`linearize.equilibrium`, PATTERN 2, dt = 0.01) is open-loop
unstable: the linearization's largest eigenvalue is about 5.0 /s. For horizons T, with
jax (unicycle.jax.step in a jitted lax.scan):
- open loop: |d x_T / d u|_F, the sensitivity of the final 12-state to the whole torque
  sequence (u = u0 + du at du = 0: the robot stays balanced), and |d J / d du| for the
  running tilt J = sum_t gamma_t + (beta_t - beta*) (its first-order sensitivity);
- truncated: |d J / d du| with the backward cut every K = 25 steps (0.25 s; stop_gradient
  on the state: truncated backpropagation through time);
- closed loop: the same J with an LQR in the loop, u = u0 - K_lqr (z - z0) + du.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main(argv=None):
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    import unicycle
    import unicycle.jax as uj
    from unicycle.linearize import equilibrium, linearize, lqr

    ap = argparse.ArgumentParser()
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    model = unicycle.Model()
    z0, u0 = equilibrium(model, "pattern2")
    lin = linearize(model, "pattern2", z0, u0)
    lam = float(np.max(lin.eigenvalues.real))
    K = jnp.asarray(lqr(lin))
    dt, window = 0.01, 25
    s0 = jnp.asarray(np.concatenate([[0.0, 0.0], z0]))[None]

    def rollout(s, du, closed=False, cut=0):
        def body(carry, d):
            x, k = carry
            if cut:
                x = jax.lax.cond(k % cut == 0, jax.lax.stop_gradient, lambda v: v, x)
            u = jnp.asarray(u0) + d
            if closed:
                u = u - K @ (x[0, 2:] - jnp.asarray(z0))
            x = uj.step(x, u[None], dt=dt)
            return (x, k + 1), x[0, 4] + (x[0, 5] - z0[3])
        (xT, _), tilt = jax.lax.scan(body, (s, 0), du)
        return xT[0], jnp.sum(tilt)

    rows = []
    for T in (25, 50, 100, 200, 400):
        du = jnp.zeros((T, 4))
        sens = jax.jit(jax.jacrev(lambda d: rollout(s0, d)[0]))(du)
        row = {"T": T, "seconds": T * dt, "dxT_du": float(jnp.linalg.norm(sens))}
        for name, kw in (("open", {}), ("truncated", {"cut": window}),
                         ("closed", {"closed": True})):
            g = jax.jit(jax.grad(lambda d, kw=kw: rollout(s0, d, **kw)[1]))(du)
            row[f"dJ_du_{name}"] = float(jnp.linalg.norm(g))
        rows.append(row)
    out = {"largest_eigenvalue": lam, "dt": dt, "window": window, "rows": rows}
    print(f"largest open-loop eigenvalue {lam:.3f} /s: e^(lam * 1 s) = {np.exp(lam):.0f}")
    print(f"{'T (s)':>6} {'|dx_T/du|':>11} {'|dJ/du| open':>13} {'truncated':>11} {'LQR loop':>10}")
    for r in rows:
        print(f"{r['seconds']:6.2f} {r['dxT_du']:11.3g} {r['dJ_du_open']:13.3g} "
              f"{r['dJ_du_truncated']:11.3g} {r['dJ_du_closed']:10.3g}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return out


if __name__ == "__main__":
    main()
