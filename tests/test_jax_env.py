"""unicycle.jax.make: the functional env (docs/rl.md, "The functional JAX env") against the
gymnasium ids' C task kernel, its gradients against central differences, its batching
(one C call per vmapped batch), per-env parameters as an input, the auto-reset wrapper,
determinism, the refusals; the workspace bound of the FFI step.

JAX runs in subprocesses (tests/test_jax_step.py says why); the scripts print JSON."""

import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, computed_once

pytestmark = pytest.mark.skipif(importlib.util.find_spec("jax") is None, reason="needs jax")

PRELUDE = r"""
import json
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import unicycle
import unicycle.jax as uj
from unicycle import _diffstep
out = {}
"""

SCRIPT = PRELUDE + r"""
from unicycle.envs.env_batch import EnvBatch
from unicycle.linearize import diff_state, full_state_diff

span = lambda v: [float(v.min()), float(v.max())]  # noqa: E731


# one step's differences between the JAX state s and the kernel's outputs, folded into r;
# the envs compared (returned): those finite in both and not failed in the kernel
def compare(r, s, eb, obs, rew, term):
    ok = np.isfinite(np.asarray(s.pipeline_state.x)).all(1) & (eb.batch.status != 1)
    o = np.asarray(s.obs)
    r["obs"] = max(r["obs"], float(np.max(np.abs(o[ok] - obs[ok]) /
                                          np.maximum(np.abs(obs[ok]), 1e-30))))
    r["reward"] = max(r["reward"], float(np.max(np.abs(np.asarray(s.reward)[ok] - rew[ok]))))
    r["done_equal"] &= bool(np.array_equal(np.asarray(s.done)[ok] == 1, term[ok]))
    r["state_bits"] &= bool(np.array_equal(np.asarray(s.pipeline_state.x)[ok],
                                           diff_state(eb.batch.state[ok])))
    r["compared"] += int(ok.sum())
    return ok

# the gymnasium kernel (EnvBatch.step, the C task step) from the same states, 20 steps
# (Path: 40, from the same paths and closest arcs, so that some envs leave their path)
for env_id, task in (("unicycle/Balance-v1", "balance"), ("unicycle/Ride-v1", "ride"),
                     ("unicycle/Path-v1", "path")):
    env, n = uj.make(env_id), 64
    s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n))
    eb = EnvBatch(n, task=task, normalized_actions=True)
    step = jax.jit(jax.vmap(env.step))
    rng = np.random.default_rng(0)
    r = {"obs": 0.0, "reward": 0.0, "done_equal": True, "state_bits": True, "compared": 0,
         "command": 0.0, "arc": 0.0, "done": 0}

    def load(s):
        eb.batch.reset(None, full_state_diff(eb.batch, np.asarray(s.pipeline_state.x)))
        eb.command[:] = np.asarray(s.pipeline_state.command)
        if task == "path":
            path = np.asarray(s.pipeline_state.path)
            eb.task_kernel.set_paths(path[:, :5])
            eb.task_kernel.arc[:] = path[:, 5]
            eb.task_kernel.lateral[:] = 0.0
    load(s)
    r["reset_obs_bits"] = bool(np.array_equal(np.asarray(s.obs), eb.observe()))
    if task == "path":   # 16 envs start 0.99 m left or right of the path: some leave it
        ps = s.pipeline_state
        side = np.where(np.arange(16) % 2 == 0, 0.99, -0.99)
        s = s.replace(pipeline_state=ps.replace(x=ps.x.at[:16, 1].set(side)))
    for k in range(40 if task == "path" else 20):
        a = rng.uniform(-1.5, 1.5, (n, env.action_size))   # beyond the Box: clipped
        load(s)
        obs, rew, term, _ = eb.step(a)
        s = step(s, a)
        ok = compare(r, s, eb, obs, rew, term)
        r["command"] = max(r["command"], float(np.max(np.abs(
            np.asarray(s.pipeline_state.command)[ok] - eb.command[ok]))))
        if task == "path":
            r["arc"] = max(r["arc"], float(np.max(np.abs(
                np.asarray(s.pipeline_state.path)[ok, 5] - eb.task_kernel.arc[ok]))))
            # off the path: the path's own end
            r["off_path"] = r.get("off_path", 0) + int(np.sum(
                term[ok] & (np.abs(eb.task_kernel.lateral[ok]) > 1.0)))
        r["done"] += int(np.sum(term[ok]))
    r["obs_dtype"] = str(s.obs.dtype)
    r["sizes"] = [env.observation_size, env.action_size]
    out[task] = r

# Path's reset: the gymnasium env's path distribution, drawn by the C draw from JAX uniforms
penv = uj.make("unicycle/Path-v1")
s = jax.jit(jax.vmap(penv.reset))(jax.random.split(jax.random.PRNGKey(1), 3000))
q, c = np.asarray(s.pipeline_state.path), np.asarray(s.pipeline_state.command)
lane = q[:, 0] == 2
out["path_reset"] = {"kinds": np.bincount(q[:, 0].astype(int), minlength=3).tolist(),
                     "radius": [float(q[:, 1].min()), float(q[:, 1].max())],
                     "sides": sorted(set(q[:, 2].tolist())),
                     "shift": [float(np.abs(q[lane, 3]).min()), float(np.abs(q[lane, 3]).max())],
                     "shift_side": bool(np.all(np.sign(q[lane, 3]) == q[lane, 2])),
                     "length": [float(q[lane, 4].min()), float(q[lane, 4].max())],
                     "others_zero": bool((q[~lane, 3:5] == 0).all()),
                     "arc0": bool((q[:, 5] == 0).all()), "heading0": bool((c[:, 1] == 0).all()),
                     "speed": [float(c[:, 0].min()), float(c[:, 0].max())],
                     "lateral_obs0": bool((np.asarray(s.obs)[:, 13] == 0).all())}
# RideCommands-v1: the same from states mid-episode (steps 150..600: segment starts and
# ramps inside the 40 steps), the kernel's schedule and step count set to the JAX env's
env, n = uj.make("unicycle/RideCommands-v1"), 64
s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(4), n))
rng = np.random.default_rng(1)
k0 = rng.integers(150, 600, n)
s = s.replace(pipeline_state=s.pipeline_state.replace(time=jnp.asarray(k0 * env.dt)))
eb = EnvBatch(n, task="ride_commands", normalized_actions=True)
eb.schedule[:] = np.asarray(s.pipeline_state.schedule).reshape(n, 4, -1)
step = jax.jit(jax.vmap(env.step))
r = {"obs": 0.0, "reward": 0.0, "done_equal": True, "state_bits": True, "compared": 0,
     "command_bits": True, "speed_changes": 0, "heading_changes": 0}
for k in range(40):
    a = rng.uniform(-1.5, 1.5, (n, env.action_size))
    eb.batch.reset(None, full_state_diff(eb.batch, np.asarray(s.pipeline_state.x)))
    eb.task_kernel.steps[:] = k0 + k
    eb.command[:] = np.asarray(s.pipeline_state.command)
    obs, rew, term, _ = eb.step(a)
    before = np.asarray(s.pipeline_state.command)
    s = step(s, a)
    compare(r, s, eb, obs, rew, term)
    c = np.asarray(s.pipeline_state.command)
    r["command_bits"] &= bool(np.array_equal(c, eb.command))
    r["speed_changes"] += int((c[:, 0] != before[:, 0]).sum())
    r["heading_changes"] += int((c[:, 1] != before[:, 1]).sum())
r["obs_dtype"] = str(s.obs.dtype)
r["sizes"] = [env.observation_size, env.action_size]
out["ride_commands"] = r

# RideCommands' schedule: the C draw of the uniforms the gymnasium env's generator gives
# (the same bits as EnvBatch.reset_all's); a row of draws outside [0, 1) is NaN
import copy
eb = EnvBatch(32, task="ride_commands", normalized_actions=True)
eb.seed([np.random.default_rng(100 + i) for i in range(32)], np.random.default_rng(0))
gens = [copy.deepcopy(g) for g in eb.rngs]
eb.reset_all()
draws = []
for g in gens:
    g.random(3 + 5 + 1 + 2)              # tilt, rates, psi (random_crank), the command
    draws.append(g.random(uj.SCHEDULE_DRAWS))
got = uj.schedules(jnp.asarray(eb.command.copy()), jnp.asarray(np.array(draws)),
                   env.schedule_options)
bad = uj.schedules(jnp.zeros((2, 2)), jnp.full((2, uj.SCHEDULE_DRAWS), 0.5).at[1, 7].set(1.0),
                   env.schedule_options)
out["schedule_draw"] = {"bits": bool(np.array_equal(np.asarray(got).reshape(32, 4, -1),
                                                    eb.schedule)),
                        "nan_row": bool(np.isnan(np.asarray(bad[1])).all()),
                        "finite_row": bool(np.isfinite(np.asarray(bad[0])).all())}

# its reset distribution from JAX keys: the schedule's ranges, the first segment the command
s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(5), 2000))
sch = np.asarray(s.pipeline_state.schedule).reshape(2000, 4, -1)
lengths, ramps = np.diff(sch[:, 0], axis=1), sch[:, 3, 1:]
out["schedule_reset"] = {
    "first": bool(sch[:, 0, 0].max() == 0 and np.array_equal(
        sch[:, 1:3, 0], np.asarray(s.pipeline_state.command))),
    "lengths": span(lengths), "speeds": span(sch[:, 1, 1:]), "headings": span(sch[:, 2, 1:]),
    "ramped_fraction": float((ramps > 0).mean()), "ramps": span(ramps[ramps > 0]),
    "ramp0": bool((sch[:, 3, 0] == 0).all())}

# the reset distribution: the gymnasium env's bounds (init_noise 0.05, rates 0.1)
env = uj.make("unicycle/Ride-v1")
s = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(1), 4000))
x, c = np.asarray(s.pipeline_state.x), np.asarray(s.pipeline_state.command)
out["reset"] = {"tilt_max": float(np.abs(x[:, 3:6]).max()),
                "tilt_min": float(np.abs(x[:, 3:6]).min()),
                "rates_max": float(np.abs(x[:, 7:]).max()), "psi": span(x[:, 2]),
                "v_cmd": span(c[:, 0]), "heading": span(c[:, 1]),
                "rest": bool((x[:, [0, 1, 6]] == 0).all()),
                "done0": bool((np.asarray(s.done) == 0).all())}

# under vmap, one C call per FFI target for the whole batch (no loop), forward and backward
s8 = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(2), 8))
a8 = jnp.zeros((8, env.action_size))
hlo = jax.jit(jax.vmap(env.step)).lower(s8, a8).as_text()
ret = lambda a: jnp.sum(jax.vmap(env.step)(s8, a).reward)  # noqa: E731
hlo_grad = jax.jit(jax.grad(ret)).lower(a8).as_text()
out["hlo"] = {"calls": hlo.count("stablehlo.custom_call"), "loop": "while" in hlo,
              "grad_calls": hlo_grad.count("stablehlo.custom_call"),
              "grad_loop": "while" in hlo_grad}
cmds = uj.make("unicycle/RideCommands-v1")
keys8 = jax.random.split(jax.random.PRNGKey(2), 8)
hlo = jax.jit(jax.vmap(cmds.step)).lower(jax.vmap(cmds.reset)(keys8), a8).as_text()
hlo_reset = jax.jit(jax.vmap(cmds.reset)).lower(keys8).as_text()
# (the reset's threefry draws are loops of their own: its calls' operands are the batch's)
calls = [ln for ln in hlo_reset.splitlines() if "stablehlo.custom_call" in ln]
out["hlo_commands"] = {"calls": hlo.count("stablehlo.custom_call"), "loop": "while" in hlo,
                       "reset_calls": len(calls),
                       "reset_batched": all("tensor<8x" in ln for ln in calls)}

# jax.grad of a 15-step return (Ride-v1, 3 envs, open-loop actions inside the Box) against
# Richardson-extrapolated central differences along random directions; RideCommands-v1's
# from states whose schedule changes the command within the 15 steps
def return_grad_rel(env, s3):
    def ret(acts):
        def body(s, a):
            s = jax.vmap(env.step)(s, a)
            return s, jnp.sum(s.reward)
        return jnp.sum(jax.lax.scan(body, s3, acts)[1])
    rng = np.random.default_rng(5)
    acts = rng.uniform(-0.5, 0.5, (15, 3, env.action_size))
    f, g = jax.jit(ret), jax.jit(jax.grad(ret))(acts)
    rel = []
    for _ in range(3):
        v = rng.normal(0, 1, acts.shape)
        d = lambda h: (float(f(acts + h * v)) - float(f(acts - h * v))) / (2 * h)  # noqa: E731
        rich = (4 * d(5e-4) - d(1e-3)) / 3
        rel.append(abs(float(np.sum(g * v)) - rich) / abs(rich))
    return rel
out["return_grad_rel"] = return_grad_rel(env, jax.vmap(env.reset)(
    jax.random.split(jax.random.PRNGKey(3), 3)))
cmds = uj.make("unicycle/RideCommands-v1")
s3 = jax.vmap(cmds.reset)(jax.random.split(jax.random.PRNGKey(3), 3))
starts = np.asarray(s3.pipeline_state.schedule)[:, 1]          # each env's second segment
k = np.ceil(starts / cmds.dt) - 8                               # 8 steps before it starts
s3 = s3.replace(pipeline_state=s3.pipeline_state.replace(time=jnp.asarray(k * cmds.dt)))
after = jax.vmap(cmds.step)(s3, jnp.zeros((3, 4)))
for _ in range(14):
    after = jax.vmap(cmds.step)(after, jnp.zeros((3, 4)))
out["commands_grad"] = {
    "rel": return_grad_rel(cmds, s3),
    "changed": bool((np.asarray(after.pipeline_state.command)[:, 1] !=
                     np.asarray(s3.pipeline_state.command)[:, 1]).all())}

# the task's reverse mode (csrc/task_grad.c) alone: the reward (float64) and the observation
# (float32: differences of h = 1e-2, Richardson) at random states, in x and u
task = uj.make("unicycle/Ride-v1")
def outputs(x, u, w):
    o, r, _ = uj.task_outputs(x, u, jnp.asarray([[0.6, 0.2]] * 5), jnp.tile(task.params, (5, 1)),
                              jnp.zeros(5, jnp.int32), task.task_attr, task.nobs)
    return jnp.sum(r), jnp.sum(o.astype(jnp.float64) * w)
x = rng.normal(0, 0.2, (5, 12))
u = rng.normal(0, 1.0, (5, 4))
w = rng.normal(0, 1, (5, task.nobs))
gr = jax.grad(lambda x, u: outputs(x, u, w)[0], argnums=(0, 1))(x, u)
go = jax.grad(lambda x, u: outputs(x, u, w)[1], argnums=(0, 1))(x, u)
task_err = {"reward": 0.0, "obs": 0.0}
for _ in range(4):
    vx, vu = rng.normal(0, 1, x.shape), rng.normal(0, 1, u.shape)
    for key, k, h0 in (("reward", 0, 1e-4), ("obs", 1, 1e-2)):
        gg = gr if k == 0 else go
        d = lambda h: (float(outputs(x + h * vx, u + h * vu, w)[k]) -  # noqa: E731
                       float(outputs(x - h * vx, u - h * vu, w)[k])) / (2 * h)
        rich = (4 * d(h0 / 2) - d(h0)) / 3
        exact = float(np.sum(gg[0] * vx) + np.sum(gg[1] * vu))
        task_err[key] = max(task_err[key], abs(exact - rich) / max(abs(rich), 1.0))
out["task_grad"] = task_err

# Path-v1: the return's gradient through the closest point (6 envs, all three kinds), and the
# path task's reverse mode alone at positions off the paths (reward float64, observation
# float32), in x, u and the command stepped with
s6 = jax.vmap(penv.reset)(jax.random.split(jax.random.PRNGKey(3), 6))
out["path_kinds_in_grad"] = sorted(set(np.asarray(s6.pipeline_state.path)[:, 0].tolist()))
# 0.25 m off the path and 0.2 rad off its heading: no |lateral| or |heading_err| crosses its
# kink at 0 in the 15 steps (a difference across it is no derivative)
ps = s6.pipeline_state
s6 = s6.replace(pipeline_state=ps.replace(
    x=ps.x.at[:, 1].set(jnp.asarray([0.25, -0.25] * 3)).at[:, 3].add(0.2)))
def pret(acts):
    def body(s, a):
        s = jax.vmap(penv.step)(s, a)
        return s, jnp.sum(s.reward)
    return jnp.sum(jax.lax.scan(body, s6, acts)[1])
acts = rng.uniform(-0.5, 0.5, (15, 6, penv.action_size))
f, g = jax.jit(pret), jax.jit(jax.grad(pret))(acts)
rel = []
for _ in range(3):   # steps of 1e-5: the turntable may yet turn a heading_err through 0
    v = rng.normal(0, 1, acts.shape)
    d = lambda h: (float(f(acts + h * v)) - float(f(acts - h * v))) / (2 * h)  # noqa: E731
    rich = (4 * d(1e-5) - d(2e-5)) / 3
    rel.append(abs(float(np.sum(g * v)) - rich) / abs(rich))
out["path_return_grad_rel"] = rel

from unicycle.envs.tasks import path_of
m = 12
s12 = jax.vmap(penv.reset)(jax.random.split(jax.random.PRNGKey(4), m))
paths = np.asarray(s12.pipeline_state.path).copy()
# the last closest arcs; a lane change's in its shift, where its curvature changes, the three
# observed points 0.1 m or more from a knot of the spline (its curvature's slope jumps there)
lane = paths[:, 0] == 2
paths[:, 5] = np.where(lane, rng.uniform(3.2, 3.8, m), rng.uniform(0.5, 6.0, m))
out["path_lanes_in_task_grad"] = int(lane.sum())
x = rng.normal(0, 0.2, (m, 12))
for i in range(m):                                             # 0.15 m or so off the path
    x[i, :2] = np.asarray(path_of(paths[i, :5]).point(paths[i, 5])) + rng.normal(0, 0.15, 2)
cmd = np.stack([rng.uniform(0.3, 0.8, m), rng.uniform(-3, 3, m)], 1)
u = rng.normal(0, 1.0, (m, 4))
pp = jnp.tile(penv.params, (m, 1))
w, wc, wq = rng.normal(0, 1, (m, 17)), rng.normal(0, 1, (m, 2)), rng.normal(0, 1, (m, 6))
def pouts(x, u, c):
    o, r, _, c2, q2 = uj.path_outputs(x, u, c, pp, jnp.zeros(m, jnp.int32), jnp.asarray(paths),
                                      penv.task_attr, penv.path_attr)
    return jnp.sum(r), (jnp.sum(o.astype(jnp.float64) * w) + jnp.sum(c2 * wc) +
                        jnp.sum(q2 * wq))
gr = jax.grad(lambda *a: pouts(*a)[0], argnums=(0, 1, 2))(x, u, cmd)
go = jax.grad(lambda *a: pouts(*a)[1], argnums=(0, 1, 2))(x, u, cmd)
task_err = {"reward": 0.0, "obs": 0.0}
for _ in range(4):
    vs = [rng.normal(0, 1, a.shape) for a in (x, u, cmd)]
    for key, k, h0 in (("reward", 0, 1e-4), ("obs", 1, 1e-2)):
        gg = gr if k == 0 else go
        d = lambda h: (float(pouts(*[a + h * v for a, v in zip((x, u, cmd), vs)])[k]) -  # noqa
                       float(pouts(*[a - h * v for a, v in zip((x, u, cmd), vs)])[k])) / (2 * h)
        rich = (4 * d(h0 / 2) - d(h0)) / 3
        exact = float(sum(np.sum(a * v) for a, v in zip(gg, vs)))
        task_err[key] = max(task_err[key], abs(exact - rich) / max(abs(rich), 1.0))
out["path_task_grad"] = task_err

# Path under vmap: one C call per target, forward and backward
s8 = jax.vmap(penv.reset)(jax.random.split(jax.random.PRNGKey(2), 8))
hlo = jax.jit(jax.vmap(penv.step)).lower(s8, a8).as_text()
pr = lambda a: jnp.sum(jax.vmap(penv.step)(s8, a).reward)  # noqa: E731
hlo_grad = jax.jit(jax.grad(pr)).lower(a8).as_text()
out["path_hlo"] = {"calls": hlo.count("stablehlo.custom_call"), "loop": "while" in hlo,
                   "grad_calls": hlo_grad.count("stablehlo.custom_call"),
                   "grad_loop": "while" in hlo_grad}

# Path's auto-reset: a time-out and leaving the path each redraw the path
pshort = uj.AutoReset(penv, episode_length=5)
s = pshort.reset(jax.random.PRNGKey(11))
first = s
for _ in range(5):
    s = jax.jit(pshort.step)(s, jnp.zeros(4))
out["path_truncated"] = [float(s.done), float(s.info["truncation"]),
                         bool(not np.array_equal(np.asarray(s.pipeline_state.path),
                                                 np.asarray(first.pipeline_state.path))),
                         float(np.asarray(s.pipeline_state.path)[5])]
away = first.replace(pipeline_state=first.pipeline_state.replace(
    x=first.pipeline_state.x.at[1].set(-1.3)))                     # 1.3 m right of the start
s = jax.jit(pshort.step)(away, jnp.zeros(4))
plain = jax.jit(penv.step)(away, jnp.zeros(4))
out["path_off"] = [float(plain.done), float(plain.obs[13]), float(s.done),
                   float(s.info["truncation"]),
                   bool(not np.array_equal(np.asarray(s.pipeline_state.path),
                                           np.asarray(first.pipeline_state.path))),
                   float(np.abs(np.asarray(s.pipeline_state.x)[:2]).max())]
try:
    bad = first.replace(pipeline_state=first.pipeline_state.replace(
        path=first.pipeline_state.path.at[0].set(5.0)))
    jax.block_until_ready(jax.jit(penv.step)(bad, jnp.zeros(4)))
    out["path_bad"] = "no error"
except Exception as e:  # XLA's JaxRuntimeError, the handler's message in it
    out["path_bad"] = f"{type(e).__name__}: {e}"

# determinism: the same key, the same bits; another key, another rollout
auto = uj.AutoReset(env)
def rollout(key):
    s = jax.vmap(auto.reset)(jax.random.split(key, 16))
    def body(s, _):
        s = jax.vmap(auto.step)(s, jnp.tanh(s.obs.astype(jnp.float64)[:, :4]))
        return s, s.reward
    return jax.lax.scan(body, s, None, length=50)
r1, r2 = jax.jit(rollout)(jax.random.PRNGKey(7)), jax.jit(rollout)(jax.random.PRNGKey(7))
r3 = jax.jit(rollout)(jax.random.PRNGKey(8))
out["deterministic"] = all(bool(np.array_equal(a, b)) for a, b in
                           zip(jax.tree.leaves(r1), jax.tree.leaves(r2)))
out["other_key_differs"] = not np.array_equal(np.asarray(r1[1]), np.asarray(r3[1]))

# the auto-reset wrapper: truncation after episode_length, a fall's reset
short = uj.AutoReset(env, episode_length=5)
s = short.reset(jax.random.PRNGKey(9))
first = s
for _ in range(5):
    s = jax.jit(short.step)(s, jnp.zeros(4))
out["truncated"] = [float(s.done), float(s.info["truncation"]), int(s.info["steps"]),
                    float(s.pipeline_state.time)]
out["truncated_fresh"] = bool(np.abs(np.asarray(s.pipeline_state.x)[3:6]).max() <= 0.05 and
                              not np.array_equal(np.asarray(s.pipeline_state.x),
                                                 np.asarray(first.pipeline_state.x)))
tilted = first.replace(pipeline_state=first.pipeline_state.replace(
    x=first.pipeline_state.x.at[4].set(0.6)))                      # gamma past fall_roll
s = jax.jit(short.step)(tilted, jnp.zeros(4))
out["fell"] = [float(s.done), float(s.info["truncation"]), int(s.info["steps"]),
               float(np.abs(np.asarray(s.pipeline_state.x)[4]))]
# RideCommands: the auto-reset draws a new schedule, whose first command is the state's
short = uj.AutoReset(uj.make("unicycle/RideCommands-v1"), episode_length=5)
s = first = short.reset(jax.random.PRNGKey(9))
for _ in range(5):
    s = jax.jit(short.step)(s, jnp.zeros(4))
sch, sch0 = np.asarray(s.pipeline_state.schedule), np.asarray(first.pipeline_state.schedule)
out["commands_reset"] = {
    "done": float(s.done), "time": float(s.pipeline_state.time),
    "redrawn": bool((sch[1:30] != sch0[1:30]).all()),
    "first_is_command": bool(np.array_equal(sch[[30, 60]], np.asarray(s.pipeline_state.command)))}

# per-env parameters as an input: one compilation for fresh tables, each env's own physics
traces = []
def stepped(x, u, p):
    traces.append(1)
    return uj.step(x, u, params=p, return_status=True)
jstep = jax.jit(stepped)
x = np.zeros((6, 12))
x[:, 5] = 0.1
x[:, 7] = 1.0
u = rng.normal(0, 0.5, (6, 4))
base = unicycle.Params().to_array()
bits = True
for k in range(3):
    table = np.tile(base, (6, 1))
    table[:, 11] *= 1 + 0.1 * rng.uniform(-1, 1, 6)             # r_w per env
    got, st = jstep(x, u, jnp.asarray(table))
    want, _ = _diffstep.step(x, u, params=table)
    bits &= bool(np.array_equal(np.asarray(got), want)) and not np.asarray(st).any()
out["params_bits"], out["params_traces"] = bits, len(traces)
table[2, 0] = -1.0                                                 # m_w < 0: env 2 alone fails
got, st = jstep(x, u, jnp.asarray(table))
ok = [0, 1, 3, 4, 5]
want, _ = _diffstep.step(x[ok], u[ok], params=table[ok])
out["bad_params"] = {"status": np.asarray(st).tolist(),
                     "nan_row": bool(np.isnan(np.asarray(got)[2]).all()),
                     "others_bits": bool(np.array_equal(np.asarray(got)[ok], want))}

# the refusals, each naming its argument
errors = {}
for name, call in (
        ("n0", lambda: uj.step(np.zeros((0, 12)), np.zeros((0, 4)))),
        ("id", lambda: uj.make("CartPole-v1")),
        ("noise", lambda: uj.make("unicycle/Balance-v1", obs_noise=0.1)),
        ("option", lambda: uj.make("unicycle/Balance-v1", frameskip=2)),
        ("action", lambda: env.step(env.reset(jax.random.PRNGKey(0)), jnp.zeros(3))),
        ("params_shape", lambda: uj.step(x, u, params=jnp.zeros((5, 37)))),
        ("params_grad", lambda: jax.grad(lambda p: jnp.sum(uj.step(x, u, params=p)))(
            jnp.asarray(base)))):
    try:
        call()
        errors[name] = "no error"
    except (TypeError, ValueError) as e:
        errors[name] = f"{type(e).__name__}: {e}"
out["errors"] = errors
print(json.dumps(out))
"""

# the FFI step's workspaces do not grow with fresh parameters: RSS after 100 calls with a
# new table each (jitted, a JAX table; eager, a NumPy one) at n = 2048
LEAK = PRELUDE + r"""
import resource
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20
n = 2048
x, u = np.zeros((n, 12)), np.zeros((n, 4))
base = unicycle.Params().to_array()
jstep = jax.jit(lambda x, u, p: uj.step(x, u, params=p))
rng = np.random.default_rng(0)
def fresh():
    t = np.tile(base, (n, 1))
    t[:, 11] *= 1 + 0.05 * rng.uniform(-1, 1, n)
    return t
for k in range(10):                                   # warm-up: compilation, the workspace
    jstep(x, u, jnp.asarray(fresh())).block_until_ready()
    uj.step(x, u, params=fresh()).block_until_ready()
before = rss()
for k in range(100):
    jstep(x, u, jnp.asarray(fresh())).block_until_ready()
    uj.step(x, u, params=fresh()).block_until_ready()
out["growth_mib"] = rss() - before
print(json.dumps(out))
"""


def _run(script):
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def env_runs(tmp_path_factory, worker_id):
    # a minute of XLA compiles: once per session, not once per xdist worker
    return computed_once(tmp_path_factory, worker_id, "jax_env_runs", lambda: _run(SCRIPT))


@pytest.mark.parametrize("task", ["balance", "ride", "ride_commands", "path"])
def test_obs_reward_done_and_state_are_the_gymnasium_kernels(env_runs, task):
    r = env_runs[task]
    assert r["compared"] >= (40 if task == "ride_commands" else 20) * 60  # nearly every env
    assert r["obs"] <= np.finfo(np.float32).eps      # float32 rounding of the same doubles
    assert r["reward"] <= 1e-12
    assert r["done_equal"] and r["state_bits"]
    assert r["obs_dtype"] == "float32"
    assert r["sizes"] == {"balance": [10, 4], "ride": [13, 4], "ride_commands": [13, 4],
                          "path": [17, 4]}[task]
    if task != "ride_commands":   # its commands: test_ride_commands_follows_the_kernels_schedule
        assert r["command"] == 0.0                   # Path: the heading at the closest point
        assert r["reset_obs_bits"]
    if task == "path":
        assert r["arc"] == 0.0                       # the same closest points
        assert r["off_path"] >= 5 and r["done"] >= 20   # episodes ended off the path too


def test_path_reset_draws_the_gymnasium_distribution(env_runs):
    r = env_runs["path_reset"]
    assert all(900 < k < 1100 for k in r["kinds"]), r["kinds"]   # 3000 draws, a third each
    assert 1.5 <= r["radius"][0] < 1.51 and 2.99 < r["radius"][1] < 3.0
    assert r["sides"] == [-1.0, 1.0] and r["shift_side"] and r["others_zero"]
    assert 0.5 <= r["shift"][0] < 0.51 and 0.99 < r["shift"][1] < 1.0
    assert 2.0 <= r["length"][0] < 2.01 and 3.99 < r["length"][1] < 4.0
    assert 0.3 <= r["speed"][0] < 0.31 and 0.79 < r["speed"][1] < 0.8
    assert r["arc0"] and r["heading0"] and r["lateral_obs0"]


def test_path_gradients_match_central_differences(env_runs):
    """through the closest point: the 15-step return to 1e-7 (the three kinds among the
    envs), the path task's reverse mode alone as Ride's (the reward to 1e-8, the float32
    observation, the new command and path state to 1e-4)"""
    assert env_runs["path_kinds_in_grad"] == [0.0, 1.0, 2.0]
    assert env_runs["path_lanes_in_task_grad"] >= 2
    assert max(env_runs["path_return_grad_rel"]) <= 1e-7, env_runs["path_return_grad_rel"]
    assert env_runs["path_task_grad"]["reward"] <= 1e-8, env_runs["path_task_grad"]
    assert env_runs["path_task_grad"]["obs"] <= 1e-4, env_runs["path_task_grad"]


def test_path_auto_reset_redraws_the_path(env_runs):
    done, trunc, redrawn, arc = env_runs["path_truncated"]
    assert (done, trunc, redrawn, arc) == (1.0, 1.0, True, 0.0)
    plain_done, lateral, done, trunc, redrawn, xy = env_runs["path_off"]
    assert plain_done == 1.0 and lateral < -1.0      # 1.3 m right of the path: ended
    assert (done, trunc, redrawn, xy) == (1.0, 0.0, True, 0.0)


def test_path_refuses_parameters_no_draw_makes(env_runs):
    assert "unicycle: path: expected each env's path parameters" in env_runs["path_bad"]


def test_ride_commands_follows_the_kernels_schedule(env_runs):
    """the command of every step is the C kernel's (uc_task_step's, at (steps + 1) dt), and
    the 40 steps from mid-episode saw new segments (a new heading) and ramps"""
    r = env_runs["ride_commands"]
    assert r["command_bits"]
    assert r["heading_changes"] >= 5 and r["speed_changes"] > r["heading_changes"]


def test_ride_commands_schedule_is_the_gymnasium_draw(env_runs):
    """the C draw of NumPy's uniforms gives EnvBatch.reset_all's schedules to the bit; from
    JAX keys, the env's ranges (segments 2-4 s, speeds 0-1 m/s, headings +-pi, half the
    speeds ramped over 1-3 s), the first segment the reset's command"""
    d = env_runs["schedule_draw"]
    assert d["bits"] and d["nan_row"] and d["finite_row"]
    r = env_runs["schedule_reset"]
    assert r["first"] and r["ramp0"]
    assert 2.0 <= r["lengths"][0] < 2.01 and 3.99 < r["lengths"][1] < 4.0
    assert 0.0 <= r["speeds"][0] < 0.01 and 0.99 < r["speeds"][1] < 1.0
    assert -np.pi <= r["headings"][0] < -np.pi + 0.01 and np.pi - 0.01 < r["headings"][1] < np.pi
    assert abs(r["ramped_fraction"] - 0.5) < 0.02     # 58,000 draws: 4 standard deviations
    assert 1.0 <= r["ramps"][0] < 1.01 and 2.99 < r["ramps"][1] < 3.0


def test_ride_commands_auto_reset_draws_a_new_schedule(env_runs):
    r = env_runs["commands_reset"]
    assert r["done"] == 1.0 and r["time"] == 0.0
    assert r["redrawn"] and r["first_is_command"]


def test_reset_draws_the_gymnasium_distribution(env_runs):
    r = env_runs["reset"]
    assert 0.049 < r["tilt_max"] <= 0.05 and r["tilt_min"] < 1e-4
    assert 0.099 < r["rates_max"] <= 0.1
    assert r["psi"][0] < 0.01 and r["psi"][1] > 2 * np.pi - 0.01
    assert 0.2 <= r["v_cmd"][0] < 0.21 and 0.99 < r["v_cmd"][1] < 1.0
    assert -0.5 <= r["heading"][0] < -0.49 and 0.49 < r["heading"][1] < 0.5
    assert r["rest"] and r["done0"]


def test_vmap_makes_one_c_call_per_target_for_the_whole_batch(env_runs):
    """torques, step, task: three FFI calls, no loop (vmap_method broadcast_all, not
    sequential); the gradient of the rewards: the torques and the step forward (the task's
    values are not needed, XLA drops that call) and the three reverse-mode calls"""
    h = env_runs["hlo"]
    assert h["calls"] == 3 and not h["loop"]
    assert h["grad_calls"] == 5 and not h["grad_loop"]
    h = env_runs["path_hlo"]                         # Path: its task call in place of Ride's
    assert h["calls"] == 3 and not h["loop"]
    assert h["grad_calls"] == 5 and not h["grad_loop"]
    # RideCommands: and the command of the schedule; its reset the schedule's draw and the
    # observation
    h = env_runs["hlo_commands"]
    assert h["calls"] == 4 and not h["loop"]
    assert h["reset_calls"] == 2 and h["reset_batched"]


def test_grad_of_a_short_return_matches_central_differences(env_runs):
    assert max(env_runs["return_grad_rel"]) <= 1e-7, env_runs["return_grad_rel"]
    # RideCommands-v1, across a change of command (a new heading in every env)
    r = env_runs["commands_grad"]
    assert r["changed"] and max(r["rel"]) <= 1e-7, r


def test_the_task_reverse_mode_matches_central_differences(env_runs):
    """the reward in float64 to 1e-8; the observation through its float32 rounding"""
    assert env_runs["task_grad"]["reward"] <= 1e-8, env_runs["task_grad"]
    assert env_runs["task_grad"]["obs"] <= 1e-4, env_runs["task_grad"]


def test_rollouts_are_deterministic_per_key(env_runs):
    assert env_runs["deterministic"] and env_runs["other_key_differs"]


def test_auto_reset_truncates_and_resets_after_a_fall(env_runs):
    done, trunc, steps, t = env_runs["truncated"]
    assert (done, trunc, steps) == (1.0, 1.0, 0) and t == 0.0
    assert env_runs["truncated_fresh"]
    done, trunc, steps, gamma = env_runs["fell"]
    assert (done, trunc, steps) == (1.0, 0.0, 0) and gamma <= 0.05


def test_params_are_an_input_per_env(env_runs):
    assert env_runs["params_bits"] and env_runs["params_traces"] == 1
    b = env_runs["bad_params"]
    assert b["status"] == [0, 0, 5, 0, 0, 0] and b["nan_row"] and b["others_bits"]


def test_refusals_name_the_argument(env_runs):
    e = env_runs["errors"]
    assert e["n0"] == "ValueError: x: expected shape (n, 12) with n >= 1, got (0, 12)"
    assert e["id"].startswith("ValueError: env_id: expected an id of the tasks")
    assert e["noise"].startswith("ValueError: obs_noise: not an option")
    assert e["option"].startswith("TypeError: Env.__init__() got an unexpected keyword "
                                  "argument 'frameskip'")
    assert e["action"] == "ValueError: action: expected shape (4,), got (3,)"
    assert e["params_shape"] == "ValueError: params: expected shape (37,) or (6, 37), got (5, 37)"
    # the parameters are differentiated now (their values: tests/test_param_faces.py)
    assert e["params_grad"] == "no error"


def test_the_docs_example_runs():
    """docs/rl.md's functional-env block (skipped by tests/test_docs.py, which keeps JAX out
    of its process), run here as written"""
    text = (ROOT / "docs" / "rl.md").read_text()
    start = text.index("```python", text.index("tests/test_jax_env.py runs this block"))
    code = text[start + len("```python"):text.index("```", start + 3)]
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.startswith("mean 50-step return ")


@pytest.mark.skipif("asan" in os.environ.get("LD_PRELOAD", ""),
                    reason="AddressSanitizer keeps freed memory in its quarantine (256 MB): RSS "
                    "measures no leak under it (its leak checker does)")
def test_fresh_params_do_not_grow_the_workspaces():
    """before params were an operand, each fresh table kept a workspace for the life of the
    process: +3.8 MiB per call at n = 2048 (+380 MiB here)"""
    assert _run(LEAK)["growth_mib"] < 16
