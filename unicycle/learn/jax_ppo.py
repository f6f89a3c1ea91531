"""PPO (Schulman et al., 2017) in JAX on the functional env (`unicycle.jax.make`), in
PureJaxRL's style: one iteration, the rollout of `n` envs for `horizon` steps under the
Gaussian policy (no gradient through the simulator: PPO's gradient is the likelihood
ratio's), GAE(lambda), then `epochs` of shuffled minibatch updates of the clipped surrogate
and the value loss (optax Adam, each network's gradient norm clipped), is ONE jitted
function, `JaxPPO.iteration`, of a pytree `PPOState`; runs are deterministic per seed.

The networks are `unicycle.learn.jax_shac`'s (tanh MLPs, float32; the physics float64), the
actor SB3's MlpPolicy layout with a state-independent log standard deviation, the
observations normalized by running statistics (frozen into the export): `export_sb3`
writes the same SB3 PPO zip and VecNormalize pickle as the SHAC learner. A time-out
bootstraps its last reward with the value of the state it reached (the episode is cut,
not ended); a fall ends it.

Needs jax, optax and gymnasium; `import unicycle.learn` needs torch (its package)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .jax_shac import JaxSHAC, _mlp, first_draw, fresh_resets, init_jitted, make_env, merge_norm

__all__ = ["JaxPPO", "PPOConfig", "PPOState"]


@dataclasses.dataclass
class PPOConfig:
    horizon: int = 32           # control steps per env per iteration (the rollout)
    gamma: float = 0.99
    lam: float = 0.95           # GAE(lambda)
    lr: float = 3e-4            # both networks', decayed linearly to lr_final x over the run
    lr_final: float = 0.1
    epochs: int = 4
    minibatches: int = 8
    clip: float = 0.2           # the surrogate's ratio clip
    vf_coef: float = 0.5
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5  # each network's gradient norm
    log_std_init: float = -1.0
    reward_scale: float = 0.1   # the rewards the value fits (returns of ~10, not ~100)
    net: tuple = (64, 64)
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class PPOState:
    """Everything an iteration reads and writes: the envs' states (vmapped), their episode
    step counts, the actor ([(W, b)] and `log_std`), the critic, the optimizer's state, the
    observation normalizer (count, mean, M2), the key."""

    env: object
    steps: jax.Array
    actor: list
    log_std: jax.Array
    critic: list
    opt: object
    norm: tuple
    key: jax.Array


jax.tree_util.register_pytree_node(
    PPOState, lambda s: ([getattr(s, f.name) for f in dataclasses.fields(s)], None),
    lambda _, leaves: PPOState(*leaves))


def _gaussian_logp(mean, log_std, a):
    z = (a - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z ** 2 - log_std - 0.5 * np.log(2 * np.pi), axis=-1)


class JaxPPO:
    """PPO over `n` envs of `env_id` (`options` as `unicycle.jax.make` takes them),
    `config` a `PPOConfig`, the learning rate decayed linearly over `total_iters`;
    `robust` a `unicycle.learn.robust.RobustOptions`, as `JaxSHAC` takes it."""

    normalize = staticmethod(JaxSHAC.normalize)
    act = JaxSHAC.act
    evaluate = JaxSHAC.evaluate
    evaluation_for = JaxSHAC.evaluation_for

    def __init__(self, env_id="unicycle/Balance-v1", n=64, config=None, total_iters=1000,
                 dtype=jnp.float32, robust=None, **options):
        self.cfg = c = config or PPOConfig()
        self.dtype = jnp.dtype(dtype)
        self.env = make_env(env_id, robust, options)
        self.n, self.total_iters = int(n), int(total_iters)
        samples = self.n * c.horizon
        if c.minibatches < 1 or samples % c.minibatches:
            raise ValueError(f"n: expected n * horizon divisible by minibatches "
                             f"({c.minibatches}), got n = {n}")
        sched = optax.linear_schedule(c.lr, c.lr * c.lr_final,
                                      self.total_iters * c.epochs * c.minibatches)

        def adam():
            return optax.chain(optax.clip_by_global_norm(c.max_grad_norm),
                               optax.adam(sched, eps=1e-5))
        # the actor (with log_std) and the critic each their own clip
        self.tx = optax.multi_transform({"actor": adam(), "critic": adam()},
                                        ("actor", "actor", "critic"))
        self.iteration = jax.jit(self._iteration)
        self._evals = {}

    def window(self, it):
        """the rollout's length of iteration `it`: `horizon` (JaxSHAC's interface)"""
        return self.cfg.horizon

    def iteration_for(self, h):
        """the jitted iteration of an h-step rollout: h must be the config's `horizon`"""
        if int(h) != self.cfg.horizon:
            raise ValueError(f"h: expected the config's horizon {self.cfg.horizon}, got {h}")
        return self.iteration

    def init(self, seed=None):
        """The first `PPOState` of a run (seed: the config's by default)"""
        return init_jitted(self, seed)

    def _init(self, key):
        key, actor, critic, es, norm = first_draw(self, key)
        log_std = jnp.full(self.env.action_size, self.cfg.log_std_init, self.dtype)
        return PPOState(es, jnp.zeros(self.n, jnp.int32), actor, log_std, critic,
                        self.tx.init((actor, log_std, critic)), norm, key)

    def _iteration(self, ts):
        c, env, h, n = self.cfg, self.env, self.cfg.horizon, self.n
        key, kreset, kact, kperm = jax.random.split(ts.key, 4)
        # envs that end restart from one batch of fresh resets drawn per iteration (as
        # JaxSHAC's window does)
        fresh = fresh_resets(self, kreset, ts.env)
        std = jnp.exp(ts.log_std).astype(jnp.float64)

        def body(carry, k):
            es, steps = carry
            obs = es.obs
            mean = _mlp(ts.actor, self.normalize(ts.norm, obs))
            a = mean + std * jax.random.normal(k, mean.shape, jnp.float64)
            nxt = jax.vmap(env.step)(es, a)
            steps = steps + 1
            fell = nxt.done > 0
            timed_out = (steps >= env.episode_length) & ~fell
            done = fell | timed_out
            pick = lambda f, s: jnp.where(  # noqa: E731
                done.reshape(done.shape + (1,) * (s.ndim - 1)), f, s)
            es = jax.tree.map(pick, fresh, nxt)
            logp = _gaussian_logp(mean, ts.log_std.astype(jnp.float64), a)
            return (es, jnp.where(done, 0, steps)), (obs, a, logp, nxt.reward, nxt.obs,
                                                       fell, timed_out)

        (es, steps), (obs, act, logp, rew, obs_next, fell, timed_out) = jax.lax.scan(
            body, (ts.env, ts.steps), jax.random.split(kact, h))
        value = lambda o: _mlp(ts.critic, self.normalize(ts.norm, o))[..., 0]  # noqa: E731
        v = value(obs)                                   # (h, n)
        v_last = value(es.obs)
        r = c.reward_scale * rew + jnp.where(timed_out, c.gamma * value(obs_next), 0.0)
        done = fell | timed_out
        v_next = jnp.concatenate([v[1:], v_last[None]])

        def gae(adv, x):
            r, vt, vn, d = x
            delta = r + c.gamma * jnp.where(d, 0.0, vn) - vt
            adv = delta + c.gamma * c.lam * jnp.where(d, 0.0, adv)
            return adv, adv
        _, adv = jax.lax.scan(gae, jnp.zeros(n), (r, v, v_next, done), reverse=True)
        ret = adv + v
        m = n * h
        X = self.normalize(ts.norm, obs.reshape(m, -1)).astype(self.dtype)
        data = (X, act.reshape(m, -1), logp.reshape(m), adv.reshape(m), ret.reshape(m))

        def loss(params, x, a, lp_old, adv, ret):
            actor, log_std, critic = params
            mean = _mlp(actor, x)
            lp = _gaussian_logp(mean, log_std.astype(jnp.float64), a)
            ratio = jnp.exp(lp - lp_old)
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            pg = -jnp.mean(jnp.minimum(ratio * adv,
                                       jnp.clip(ratio, 1 - c.clip, 1 + c.clip) * adv))
            vl = 0.5 * jnp.mean((_mlp(critic, x)[..., 0] - ret) ** 2)
            ent = jnp.sum(log_std.astype(jnp.float64) + 0.5 * np.log(2 * np.pi * np.e))
            return pg + c.vf_coef * vl - c.ent_coef * ent, (pg, vl)

        def epoch(carry, k):
            params, opt = carry
            # a shuffle by one sort of random keys (jax.random.permutation sorts twice)
            idx = jnp.argsort(jax.random.bits(k, (m,), jnp.uint32)).reshape(c.minibatches, -1)

            def mb(carry, i):
                params, opt = carry
                (_, parts), g = jax.value_and_grad(loss, has_aux=True)(
                    params, *(d[i] for d in data))
                upd, opt = self.tx.update(g, opt, params)
                return (optax.apply_updates(params, upd), opt), parts
            (params, opt), parts = jax.lax.scan(mb, (params, opt), idx)
            return (params, opt), parts

        (params, opt), (pg, vl) = jax.lax.scan(
            epoch, ((ts.actor, ts.log_std, ts.critic), ts.opt),
            jax.random.split(kperm, c.epochs))
        actor, log_std, critic = params
        norm = merge_norm(ts.norm, obs)
        ts = PPOState(es, steps, actor, log_std, critic, opt, norm, key)
        stats = {"policy_loss": pg[-1, -1], "value_loss": vl[-1, -1],
                 "falls": jnp.sum(fell), "mean_reward": jnp.mean(rew),
                 "std": jnp.mean(jnp.exp(log_std))}
        return ts, stats


def export_sb3(learner, ts, env_id, path, vecnormalize_path=None):
    """`unicycle.learn.jax_shac.export_sb3` of a `JaxPPO` run's `PPOState`: the SB3 PPO zip
    (the mean action, the critic and the learned log_std) and its VecNormalize pickle."""
    from . import jax_shac

    return jax_shac.export_sb3(learner, ts, env_id, path, vecnormalize_path,
                               log_std=np.asarray(ts.log_std))
