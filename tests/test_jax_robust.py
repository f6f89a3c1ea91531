"""unicycle.learn.robust: the action delay, observation noise, parameter randomization and
pushes inside the functional env's rollout (docs/rl.md, "Robust training"): each does
exactly what it says against the unwrapped env from the same keys, under jit, vmap and grad,
deterministic per key; the learners take them (a short run per algorithm, and with the
options off the learner's bits are the unwrapped env's). In subprocesses, as
tests/test_jax_step.py explains."""

import importlib.util
import json
import subprocess
import sys

import pytest
from conftest import ROOT, computed_once

pytestmark = pytest.mark.skipif(
    any(importlib.util.find_spec(m) is None for m in ("jax", "optax", "torch")),
    reason="needs jax, optax (and torch: unicycle.learn's package)")

WRAPPER = r"""
import json
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import unicycle
import unicycle.jax as uj
from unicycle.envs.env_batch import RANDOMIZED
from unicycle.learn.robust import Robust, RobustOptions
from unicycle.params import columns

out = {}
bits = lambda a, b: all(bool(np.array_equal(x, y)) for x, y in
                        zip(jax.tree.leaves(a), jax.tree.leaves(b)))
ride = uj.make("unicycle/Ride-v1")
n, T = 48, 6
keys = jax.random.split(jax.random.PRNGKey(7), n)
acts = jax.random.uniform(jax.random.PRNGKey(8), (T, n, 4), jnp.float64, -1, 1)

def run(env, acts, s=None):
    s = jax.vmap(env.reset)(keys) if s is None else s
    def body(s, a):
        s = jax.vmap(env.step)(s, a)
        return s, (s.pipeline_state.x, s.obs, s.reward)
    return jax.lax.scan(body, s, acts)
run = jax.jit(run, static_argnums=0)
plain_s, (px, pobs, prew) = run(ride, acts)

# zero actions are zero torque under both mappings (the delay's first steps)
out["zero_torque"] = [float(jnp.max(jnp.abs(uj.torques(jnp.zeros(e.nu), e.task_attr))))
                      for e in (ride, uj.make("unicycle/Ride-v0"),
                                uj.make("unicycle/Balance-v1"))]

# all off: the unwrapped env's bits
off = Robust(ride, RobustOptions())
s_off, (ox, oobs, orew) = run(off, acts)
out["off_bits"] = bits((ox, oobs, orew), (px, pobs, prew))

# the delay: the plain env under the actions shifted by each env's delay, zeros first
out["delay"] = {}
for D in (1, 2):
    env = Robust(ride, delay=D)
    s0 = jax.vmap(env.reset)(keys)
    d = np.asarray(s0.info["delay"])
    _, (dx, _, drew) = run(env, acts, s0)
    shifted = np.zeros_like(np.asarray(acts))
    for i in range(n):
        shifted[d[i]:, i] = np.asarray(acts)[:T - d[i], i]
    # (both resets eager: a jitted reset may round the command differently)
    _, (wx, _, wrew) = run(ride, jnp.asarray(shifted), jax.vmap(ride.reset)(keys))
    out["delay"][D] = {"counts": np.bincount(d, minlength=3).tolist(),
                       "same_bits": bits((dx, drew), (wx, wrew)),
                       "differs_from_undelayed": bool(np.all(np.any(
                           np.asarray(dx)[:, d > 0] != np.asarray(px)[:, d > 0], axis=(0, 2))))}
# each episode's delay uniform in 0..2 over many resets
many = jax.vmap(Robust(ride, delay=2).reset)(jax.random.split(jax.random.PRNGKey(9), 6000))
out["delay_freq"] = (np.bincount(np.asarray(many.info["delay"]), minlength=3) / 6000).tolist()

# the noise: N(0, sigma^2) on every component, the dynamics untouched
sigma = 0.01
noisy = Robust(ride, obs_noise=sigma)
big = jax.random.split(jax.random.PRNGKey(10), 2000)
s0n = jax.vmap(noisy.reset)(big)
s0p = jax.vmap(ride.reset)(big)
a1 = jax.random.uniform(jax.random.PRNGKey(11), (2000, 4), jnp.float64, -1, 1)
s1n, s1p = jax.vmap(noisy.step)(s0n, a1), jax.vmap(ride.step)(s0p, a1)
e = np.concatenate([np.asarray(s0n.obs, np.float64) - np.asarray(s0p.obs, np.float64),
                    np.asarray(s1n.obs, np.float64) - np.asarray(s1p.obs, np.float64)])
out["noise_std"] = e.std(0).tolist()
out["noise_mean"] = e.mean(0).tolist()
out["noise_state_bits"] = bits(s1n.pipeline_state, s1p.pipeline_state)
# the gradient passes the addition: d obs / d action is the unwrapped env's
one = lambda env, s: jax.jit(jax.jacobian(lambda a: jax.vmap(env.step)(
    jax.tree.map(lambda v: v[:4], s), a).obs.astype(jnp.float64)))(a1[:4])
out["noise_grad_err"] = float(jnp.max(jnp.abs(one(noisy, s0n) - one(ride, s0p))))

# randomization: each field's factor in the band, per env, per reset, nominal elsewhere
F = 0.05
rnd = Robust(ride, randomize=F)
nominal = np.asarray(ride.params)
p1 = np.asarray(jax.vmap(rnd.reset)(keys).pipeline_state.params)
p2 = np.asarray(jax.vmap(rnd.reset)(jax.random.split(jax.random.PRNGKey(12), n))
                .pipeline_state.params)
cols = sorted(c for k in RANDOMIZED for c in columns(k))
rest = [c for c in range(nominal.size) if c not in cols]
nz = [c for c in cols if nominal[c] != 0]       # I_2's z inertia is 0, and stays 0
f1 = p1[:, nz] / nominal[nz]
out["zero_stays"] = bool(np.all(p1[:, [c for c in cols if nominal[c] == 0]] == 0))
out["factor_range"] = [float(f1.min()), float(f1.max())]
out["rest_bits"] = bool(np.array_equal(p1[:, rest], np.tile(nominal[rest], (n, 1))))
out["per_env_distinct"] = int(len(np.unique(p1[:, 0])))
out["per_reset_differs"] = bool(np.all(p1[:, nz] != p2[:, nz]))
out["field_shares_factor"] = max(float(np.ptp(p1[:, c] / nominal[c], axis=1).max())
                                 for k in RANDOMIZED for c in [[j for j in columns(k)
                                                                if nominal[j] != 0]]
                                 if len(c) > 1)
# the physics takes them: the same key and actions ride differently
_, (rx, _, _) = run(rnd, acts)
out["randomized_moves"] = bool(np.all(np.any(np.asarray(rx) != np.asarray(px), axis=(0, 2))))

# a push: only the roll and pitch rates change, with probability P, by N(0, S^2)
P, S = 0.3, 0.2
pushy = Robust(ride, push_prob=P, push_scale=S)
xs = jnp.asarray(np.random.default_rng(0).normal(0, 0.1, (8000, 12)))
kicked = jax.vmap(pushy.push)(jax.random.split(jax.random.PRNGKey(13), 8000), xs)
dxs = np.asarray(kicked - xs)
hit = np.any(dxs != 0, axis=1)
out["push_cols"] = sorted(set(np.nonzero(np.any(dxs != 0, axis=0))[0].tolist()))
out["push_freq"] = float(hit.mean())
out["push_std"] = dxs[hit][:, [9, 10]].std(0).tolist()
# the step is the env's from the pushed state, with the step's own push key
s0u = jax.vmap(pushy.reset)(keys)
s1u = jax.vmap(pushy.step)(s0u, acts[0])
kp = jax.vmap(lambda k: jax.random.split(k, 3)[1])(s0u.info["robust_key"])
xp = jax.vmap(pushy.push)(kp, s0u.pipeline_state.x)
want = jax.vmap(ride.step)(s0u.replace(pipeline_state=s0u.pipeline_state.replace(x=xp)),
                           acts[0])
out["push_step_bits"] = bits(s1u.pipeline_state, want.pipeline_state)
out["push_some_hit"] = int(np.sum(np.any(np.asarray(xp != s0u.pipeline_state.x), axis=1)))

# everything on: jit + vmap + grad through a rollout (its return in open-loop actions, the
# keys fixed) against Richardson-extrapolated central differences along random directions;
# and the delay's gradient: with d = 2 the action of step 0 reaches the rewards from step 2 on
# (6 envs, actions in +-0.5: no reward cap or fall crossed between the differences)
allon = Robust(ride, delay=2, obs_noise=0.01, randomize=0.05, push_prob=0.1, push_scale=0.1)
s6 = jax.vmap(allon.reset)(keys[:6])
out["grad_delays"] = np.asarray(s6.info["delay"]).tolist()
a6 = 0.5 * acts[:, :6]
def ret(a):
    def body(s, a):
        s = jax.vmap(allon.step)(s, a)
        return s, s.reward
    return jnp.sum(jax.lax.scan(body, s6, a)[1])
f, g = jax.jit(ret), np.asarray(jax.jit(jax.grad(ret))(a6))
rng = np.random.default_rng(5)
rel = []
for i in range(6):   # one env's actions per direction (a sum over envs may cancel)
    v = np.zeros(a6.shape)
    v[:, i] = rng.normal(0, 1, (a6.shape[0], 4))
    dd = lambda h: (float(f(a6 + h * v)) - float(f(a6 - h * v))) / (2 * h)  # noqa: E731
    rich = (4 * dd(5e-4) - dd(1e-3)) / 3
    rel.append(abs(float(np.sum(g * v)) - rich) / abs(rich))
out["grad_rel"] = rel
sa = jax.vmap(allon.reset)(keys)
def rewards_of(a0):
    s = jax.vmap(allon.step)(sa, a0)
    rs = [s.reward]
    for t in range(1, 4):
        s = jax.vmap(allon.step)(s, acts[t])
        rs.append(s.reward)
    return jnp.stack(rs)                                  # (4, n)
J = np.asarray(jax.jit(jax.jacobian(rewards_of))(acts[0]))          # (4, n, n, 4)
own = np.stack([J[:, i, i] for i in range(n)], 1)          # (4, n, 4): env i's own action
d = np.asarray(sa.info["delay"])
out["delay_grad"] = {str(k): [float(np.abs(own[t, d == k]).max()) for t in range(4)]
                     for k in (0, 1, 2)}
# deterministic per key
s_a, r_a = run(allon, acts)
s_b, r_b = run(allon, acts)
out["same_key_bits"] = bits((s_a, r_a), (s_b, r_b))
s_c = jax.vmap(allon.reset)(jax.random.split(jax.random.PRNGKey(99), n))
out["other_key_differs"] = not bits(s_c.obs, sa.obs)

# bad options name themselves
errs = {}
for kw in ({"delay": 3}, {"delay": 1.5}, {"delay": True}, {"obs_noise": -0.1},
           {"obs_noise": float("nan")}, {"randomize": 1.0}, {"push_prob": 1.5},
           {"push_prob": 0.1}, {"push_scale": -1.0}):
    try:
        RobustOptions(**kw)
        errs[str(kw)] = None
    except ValueError as ex:
        errs[str(kw)] = str(ex)
out["errors"] = errs
try:
    jax.vmap(allon.step)(sa, acts[0][:, :2])
    out["action_error"] = None
except ValueError as ex:
    out["action_error"] = str(ex)
print("JSON" + json.dumps(out))
"""


def _run(script, timeout=300):
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         cwd=ROOT, timeout=timeout)
    assert res.returncode == 0, res.stderr[-3000:]
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("JSON")][-1]
    return json.loads(line[4:])


@pytest.fixture(scope="module")
def wrapper(tmp_path_factory, worker_id):
    # half a minute of XLA compiles: once per session, not once per xdist worker (worksteal
    # hands the module's tail to the other worker while this one builds the fixture)
    return computed_once(tmp_path_factory, worker_id, "jax_robust_wrapper",
                         lambda: _run(WRAPPER))


def test_zero_action_is_zero_torque_and_all_off_is_the_env(wrapper):
    assert wrapper["zero_torque"] == [0.0, 0.0, 0.0]
    assert wrapper["off_bits"]


def test_delay_applies_the_action_of_d_steps_before_and_zeros_first(wrapper):
    for D in ("1", "2"):
        w = wrapper["delay"][D]
        assert w["same_bits"], D
        assert w["differs_from_undelayed"], D
        assert all(c > 0 for c in w["counts"][:int(D) + 1]) and w["counts"][int(D) + 1:] == \
            [0] * (2 - int(D))
    # 6000 draws: each of 0, 1, 2 within 0.03 of 1/3 (sd 0.006)
    assert all(abs(f - 1 / 3) < 0.03 for f in wrapper["delay_freq"])


def test_delay_gradient_reaches_the_rewards_from_step_d_on(wrapper):
    g = wrapper["delay_grad"]
    # the action computed at step 0 is applied at step d: no reward before depends on it
    assert g["0"][0] > 1e-6
    assert g["1"][0] == 0.0 and g["1"][1] > 1e-6
    assert g["2"][0] == 0.0 and g["2"][1] == 0.0 and g["2"][2] > 1e-6


def test_observation_noise_has_its_std_and_leaves_the_physics(wrapper):
    # 4000 draws per component: the sample std within 5 % of 0.01 (its sd is 1.1 %)
    assert all(abs(s - 0.01) < 5e-4 for s in wrapper["noise_std"]), wrapper["noise_std"]
    assert all(abs(m) < 1.5e-3 * 0.5 for m in wrapper["noise_mean"])
    assert wrapper["noise_state_bits"]
    # float32 observations: the Jacobian equal to its rounding
    assert wrapper["noise_grad_err"] < 1e-5


def test_randomized_parameters_are_in_the_band_per_env_and_per_reset(wrapper):
    lo, hi = wrapper["factor_range"]
    assert 0.95 <= lo < 0.96 and 1.04 < hi <= 1.05
    assert wrapper["rest_bits"] and wrapper["zero_stays"]
    assert wrapper["per_env_distinct"] == 48
    assert wrapper["per_reset_differs"]
    assert wrapper["field_shares_factor"] < 1e-15
    assert wrapper["randomized_moves"]


def test_a_push_kicks_only_the_roll_and_pitch_rates(wrapper):
    assert wrapper["push_cols"] == [9, 10]          # gamma_dot, beta_dot
    # 8000 draws: P = 0.3 within 0.02 (sd 0.005); S = 0.2 within 5 % (sd 1 %)
    assert abs(wrapper["push_freq"] - 0.3) < 0.02
    assert all(abs(s - 0.2) < 0.01 for s in wrapper["push_std"])
    assert wrapper["push_step_bits"]
    assert 5 <= wrapper["push_some_hit"] <= 30    # 48 envs at P = 0.3


def test_everything_on_is_differentiable_and_deterministic(wrapper):
    assert set(wrapper["grad_delays"]) == {0, 1, 2}
    assert max(wrapper["grad_rel"]) <= 1e-8, wrapper["grad_rel"]
    assert wrapper["same_key_bits"] and wrapper["other_key_differs"]


def test_bad_options_raise_naming_the_option(wrapper):
    e = wrapper["errors"]
    assert e["{'delay': 3}"].startswith("delay: expected an int in 0..2")
    assert e["{'delay': 1.5}"].startswith("delay:")
    assert e["{'delay': True}"].startswith("delay:")
    assert e["{'obs_noise': -0.1}"].startswith("obs_noise: expected a finite number")
    assert e["{'obs_noise': nan}"].startswith("obs_noise:")
    assert e["{'randomize': 1.0}"].startswith("randomize: expected a finite number in [0.0, 1.0)")
    assert e["{'push_prob': 1.5}"].startswith("push_prob:")
    assert e["{'push_prob': 0.1}"].startswith("push_scale: a push needs both")
    assert e["{'push_scale': -1.0}"].startswith("push_scale:")
    assert wrapper["action_error"].startswith("action: expected shape (4,)")


LEARNERS = r"""
import json
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
import unicycle.jax_env as je
from unicycle.learn.jax_ppo import JaxPPO
from unicycle.learn.jax_shac import JaxSHAC, SHACConfig, fresh_resets
from unicycle.learn.robust import Robust, RobustOptions

out = {}
bits = lambda a, b: all(bool(np.array_equal(x, y)) for x, y in
                        zip(jax.tree.leaves(a), jax.tree.leaves(b)))
opts = RobustOptions(delay=2, obs_noise=0.01, randomize=0.05, push_prob=0.1, push_scale=0.2)
def run(L, iters=2):
    ts = L.init(1)
    for _ in range(iters):
        ts, stats = L.iteration(ts)
    return ts, stats
def shac(robust):
    return JaxSHAC("unicycle/Ride-v1", n=16, config=SHACConfig(seed=1, horizon=16),
                   total_iters=10, critic_batch=64, robust=robust)
# options off: the env unwrapped, the learner's bits those of robust=None
a, _ = run(shac(None))
b, _ = run(shac(RobustOptions()))
out["off_unwrapped"] = isinstance(shac(RobustOptions()).env, je.Env)
out["off_bits"] = bits(a, b)
# on: wrapped, deterministic per seed, finite, and another seed differs
L = shac(opts)
c, st = run(L)
d, _ = run(L)
out["on_wrapped"] = isinstance(L.env, Robust)
out["on_bits"] = bits(c, d)
out["on_differs_from_off"] = not bits(a.actor, c.actor)
out["on_finite"] = all(bool(np.isfinite(v)) for v in st.values())
out["delays"] = sorted(set(np.asarray(c.env.info["delay"]).tolist()))
# the learner's fresh resets draw new parameters from the nominal ones (not the state's)
fresh = jax.jit(lambda k, es: fresh_resets(L, k, es))(jax.random.PRNGKey(3), c.env)
p_old, p_new = np.asarray(c.env.pipeline_state.params), np.asarray(fresh.pipeline_state.params)
nominal = np.asarray(L.env.params)
out["fresh_params_new"] = bool(np.all(p_old[:, 0] != p_new[:, 0]))
out["fresh_params_band"] = float(np.max(np.abs(p_new[:, 0] / nominal[0] - 1)))
ppo = lambda r: JaxPPO("unicycle/Ride-v1", n=16, total_iters=10, robust=r)
P = ppo(opts)
e, st = run(P)
f, _ = run(P)
out["ppo_bits"] = bits(e, f)
out["ppo_finite"] = all(bool(np.isfinite(v)) for v in st.values())
out["ppo_off_bits"] = bits(run(ppo(None))[0], run(ppo(RobustOptions()))[0])
try:
    shac({"delay": 1})
    out["robust_error"] = None
except ValueError as ex:
    out["robust_error"] = str(ex)
print("JSON" + json.dumps(out))
"""


@pytest.mark.training
def test_the_learners_train_through_it_deterministically_and_unchanged_when_off():
    r = _run(LEARNERS, timeout=900)
    assert r["off_unwrapped"] and r["off_bits"] and r["ppo_off_bits"]
    assert r["on_wrapped"] and r["on_bits"] and r["on_differs_from_off"] and r["on_finite"]
    assert r["delays"] == [0, 1, 2]
    assert r["fresh_params_new"] and r["fresh_params_band"] <= 0.05
    assert r["ppo_bits"] and r["ppo_finite"]
    assert r["robust_error"].startswith("robust: expected a RobustOptions or None")
