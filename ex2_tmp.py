import time, numpy as np, jax, jax.numpy as jnp
jax.config.update("jax_enable_x64", True)
from scipy.optimize import minimize
import unicycle, unicycle.jax as uj
from unicycle.linearize import equilibrium
model = unicycle.Model()
z0, u0 = equilibrium(model, "pattern2")
x0 = jnp.asarray(np.concatenate([[0.0, 0.0], z0]))[None]
T, dt = 200, 0.01
def rollout(du):          # du: (T, 4) on top of u0
    def body(x, d):
        x = uj.step(x, (jnp.asarray(u0) + d)[None], dt=dt)
        return x, x[0]
    return jax.lax.scan(body, x0, du)
def cost(flat):
    du = flat.reshape(T, 4)
    xT, xs = rollout(du)
    a = xT[0]
    return (100 * (a[3] - 0.5)**2 + 100 * jnp.mean(xs[:, 4]**2 + (xs[:, 5] - z0[3])**2)
            + 1e-4 * jnp.mean(du**2))
vg = jax.jit(jax.value_and_grad(cost))
f = lambda w: tuple(np.asarray(r, dtype=float) for r in vg(jnp.asarray(w)))
t = time.time()
res = minimize(f, np.zeros(T * 4), jac=True, method="L-BFGS-B", options={"maxiter": int(__import__('sys').argv[1])})
print(res.fun, res.nit, res.message, time.time() - t)
xT, xs = jax.jit(rollout)(res.x.reshape(T, 4))
print("alpha", float(xT[0,3]), "rates", np.asarray(xT[0,7:]), "max roll", float(jnp.max(jnp.abs(xs[:,4]))), "max dpitch", float(jnp.max(jnp.abs(xs[:,5]-z0[3]))), "max du", np.abs(res.x).max())
from unicycle.linearize import full_state
du = res.x.reshape(T, 4)
x22 = full_state(model, z0)
ctrl = unicycle.Callback(lambda t, q, qd: u0 + du[min(int(round(t / dt)), T - 1)], "pattern2")
traj = unicycle.simulate(ctrl, t_final=2.0, dt=dt, q0=x22[:11], qd0=x22[11:])
print(len(traj), traj.coord("alpha")[-1], float(xT[0,3]), traj.coord("alpha")[-1]-float(xT[0,3]), traj.upright)
print(traj.t[:3], traj.t[-1])
