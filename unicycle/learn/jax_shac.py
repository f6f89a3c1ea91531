"""SHAC (Xu et al., ICLR 2022) in JAX on the functional env (`unicycle.jax.make`): one
iteration, the window's rollout through the simulator (`lax.scan` of the vmapped env step,
the C step's and the task's reverse modes), the actor's update (optax Adam, the gradient's
norm clipped), the critic's TD(lambda) fit and the target critic's soft update, is ONE
jitted function, `JaxSHAC.iteration`, of a pytree `TrainState`; runs are deterministic per
seed. Its hyperparameters are `SHACConfig`'s (docs/rl.md, "SHAC, APG and PPO in JAX");
the formulas of the task are the C kernel's, with their C gradients (no restatement here).
`export_sb3` writes a run's policy as an SB3 PPO zip (`unicycle.learn.export`).

Needs jax, optax and gymnasium; `import unicycle.learn` needs torch (its package)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .. import jax as uj

__all__ = ["JaxSHAC", "SHACConfig", "TrainState", "export_sb3", "make_env", "merge_norm"]


@dataclasses.dataclass
class SHACConfig:
    """SHAC's hyperparameters (`JaxSHAC`'s; the command's flags set some of them)."""

    horizon: int = 32           # h: control steps per window through the simulator
    late_horizon: int = 0       # if > 0: the window from iteration late_from on
    late_from: int = 0
    gamma: float = 0.99
    lam: float = 0.95           # TD(lambda) of the critic targets
    actor_lr: float = 2e-3
    critic_lr: float = 2e-3
    lr_final: float = 0.1       # both learning rates decay linearly to this fraction
    critic_epochs: int = 8
    critic_minibatches: int = 4
    target_tau: float = 0.2     # V' <- tau V' + (1 - tau) V after each iteration
    grad_clip: float = 1.0      # the actor gradient's norm
    net: tuple = (64, 64)
    through_caps: bool = True   # Ride's capped terms keep their slope past the caps
    seed: int = 0


def _mlp_init(key, sizes, last_scale=1.0, dtype=jnp.float32):
    """tanh MLP layers [(W, b)] of `sizes` in `dtype`, Glorot-uniform (drawn in float64,
    then cast), the last layer scaled"""
    layers = []
    keys = jax.random.split(key, len(sizes) - 1)
    for k, (a, b) in zip(keys, zip(sizes[:-1], sizes[1:])):
        lim = np.sqrt(6.0 / (a + b))
        layers.append((jax.random.uniform(k, (a, b), jnp.float64, -lim, lim).astype(dtype),
                       jnp.zeros(b, dtype)))
    w, b = layers[-1]
    layers[-1] = (w * jnp.asarray(last_scale, dtype), b)
    return layers


def _mlp(layers, x):
    """the MLP in its layers' dtype (x cast to it on the way in, float64 on the way out:
    the physics and the returns stay float64; gradients pass both casts)"""
    x = x.astype(layers[0][0].dtype)
    for w, b in layers[:-1]:
        x = jnp.tanh(x @ w + b)
    w, b = layers[-1]
    return (x @ w + b).astype(jnp.float64)


def merge_norm(norm, obs):
    """the normalizer's (count, mean, M2) with the raw observations obs (..., nobs) merged
    in (Chan et al.), in float64"""
    count, mean, m2 = norm
    raw = obs.reshape(-1, obs.shape[-1]).astype(jnp.float64)
    k = raw.shape[0]
    bmean, bm2 = raw.mean(0), raw.var(0) * k
    delta, total = bmean - mean, count + k
    return total, mean + delta * k / total, m2 + bm2 + delta ** 2 * count * k / total


@dataclasses.dataclass(frozen=True)
class TrainState:
    """Everything an iteration reads and writes: the envs' states (`unicycle.jax.State`,
    vmapped), their episode step counts, the actor, critic and target critic parameters,
    the two optimizers' states, the observation normalizer (count, mean, M2), the key."""

    env: object
    steps: jax.Array
    actor: list
    critic: list
    target: list
    actor_opt: object
    critic_opt: object
    norm: tuple
    key: jax.Array


jax.tree_util.register_pytree_node(
    TrainState, lambda s: ([getattr(s, f.name) for f in dataclasses.fields(s)], None),
    lambda _, leaves: TrainState(*leaves))


def first_draw(learner, key):
    """What a run's first state is made of, JaxSHAC's and JaxPPO's alike: (key, actor,
    critic, env states, normalizer): the networks drawn from `key`, `learner.n` resets, and
    VecNormalize's running statistics (count, mean, M2) of their observations"""
    c, env = learner.cfg, learner.env
    key, ka, kc, ke = jax.random.split(key, 4)
    nobs, nu = env.observation_size, env.action_size
    actor = _mlp_init(ka, (nobs, *c.net, nu), last_scale=0.01, dtype=learner.dtype)
    critic = _mlp_init(kc, (nobs, *c.net, 1), dtype=learner.dtype)
    es = jax.vmap(env.reset)(jax.random.split(ke, learner.n))
    obs = es.obs.astype(jnp.float64)
    norm = (jnp.asarray(float(learner.n)), obs.mean(0), obs.var(0) * learner.n)
    return key, actor, critic, es, norm


def make_env(env_id, robust, options):
    """the learners' env: `unicycle.jax.make(env_id, **options)`, inside
    `unicycle.learn.robust.Robust` when `robust` (a `RobustOptions`) has anything on"""
    from .robust import Robust, RobustOptions

    if robust is not None and not isinstance(robust, RobustOptions):
        raise ValueError(f"robust: expected a RobustOptions or None, got "
                         f"{type(robust).__name__}")
    env = uj.make(env_id, **options)
    return Robust(env, robust) if robust is not None and robust.active else env


def fresh_resets(learner, key, es):
    """one batch of `learner.n` fresh resets from `key` for the envs that end, with the
    parameters of the states `es` (a randomizing `Robust` env: drawn anew from the nominal
    parameters at each reset)"""
    keys = jax.random.split(key, learner.n)
    if getattr(learner.env, "options", None) is not None and learner.env.options.randomize:
        return jax.vmap(learner.env.reset)(keys)
    return jax.vmap(learner.env.reset)(keys, es.pipeline_state.params)


def init_jitted(learner, seed=None):
    """`learner._init` of the seed's key (the config's seed by default), one jitted function
    of the key: eagerly, its many small ops would each compile"""
    if not hasattr(learner, "_init_jit"):
        learner._init_jit = jax.jit(learner._init)
    return learner._init_jit(jax.random.PRNGKey(learner.cfg.seed if seed is None else seed))


class JaxSHAC:
    """SHAC over `n` envs of `env_id` (`unicycle/Balance-v1`, `unicycle/Ride-v1`; `options`
    as `unicycle.jax.make` takes them), `config` a `SHACConfig` (its `horizon`, `gamma`,
    `lam`, learning rates, critic epochs and minibatches, `target_tau`, `grad_clip`, `net`,
    `seed`, the late window by `window(it)` and `iteration_for(h)`, `through_caps` for
    Ride),
    the learning rates decayed linearly to `lr_final` over `total_iters`. `robust`: a
    `unicycle.learn.robust.RobustOptions` (action delay, observation noise, parameter
    randomization, pushes inside the rollout; None or all off: the env as it is)."""

    def __init__(self, env_id="unicycle/Balance-v1", n=64, config=None, total_iters=1000,
                 critic=True, dtype=jnp.float32, critic_batch=None, through_caps=None,
                 robust=None, **options):
        self.cfg = c = config or SHACConfig()
        #: the networks' dtype (float32: twice float64's speed on the CPU); the physics,
        #: the returns and the normalizer stay float64
        self.dtype = jnp.dtype(dtype)
        #: False: APG (analytic policy gradients), the window's return alone, no critic
        self.use_critic = bool(critic)
        self.env = make_env(env_id, robust, options)
        #: Ride: the capped tracking terms' slope past their caps in the actor's gradient
        #: (the reward's value unchanged; SHACConfig.through_caps by default)
        self.through_caps = bool(c.through_caps if through_caps is None else through_caps) \
            and self.env.task in ("ride", "path")
        self.n, self.total_iters = int(n), int(total_iters)
        #: None: each epoch of the critic's fit is the window's samples in
        #: `critic_minibatches` minibatches (SHACConfig's); an int: each
        #: epoch's minibatches are `critic_batch` samples each, drawn uniformly from the
        #: window's (with replacement), so the fit's cost stays the same however many envs
        #: the window has
        self.critic_batch = None if critic_batch is None else int(critic_batch)
        samples = self.n * c.horizon
        if self.critic_batch is None:
            if self.n < c.critic_minibatches or samples % c.critic_minibatches:
                raise ValueError(f"n: expected n * horizon divisible by critic_minibatches "
                                 f"({c.critic_minibatches}), got n = {n}")
        elif not 1 <= self.critic_batch * c.critic_minibatches <= samples:
            raise ValueError(f"critic_batch: expected critic_batch * critic_minibatches <= "
                             f"n * horizon ({samples}), got {critic_batch}")

        def adam(lr):
            sched = optax.linear_schedule(lr, lr * c.lr_final, self.total_iters)
            return optax.chain(optax.clip_by_global_norm(c.grad_clip),
                               optax.adam(sched, b1=0.7, b2=0.95))

        self.actor_tx = adam(c.actor_lr)
        self.critic_tx = optax.adam(optax.linear_schedule(
            c.critic_lr, c.critic_lr * c.lr_final,
            self.total_iters * c.critic_epochs * c.critic_minibatches), b1=0.7, b2=0.95)
        self._jitted = {}  # the compiled iterations, per window length
        #: one iteration with the config's `horizon` (`iteration_for(h)`: another window)
        self.iteration = self.iteration_for(c.horizon)
        self._evals = {}  # the compiled evaluations, per (episodes, steps)

    # ---- the state
    def init(self, seed=None):
        """The first `TrainState` of a run (seed: the config's by default)"""
        return init_jitted(self, seed)

    def _init(self, key):
        key, actor, critic, es, norm = first_draw(self, key)
        return TrainState(es, jnp.zeros(self.n, jnp.int32), actor, critic, critic,
                          self.actor_tx.init(actor), self.critic_tx.init(critic), norm, key)

    @staticmethod
    def normalize(norm, obs):
        """SB3's VecNormalize of the running (count, mean, M2): clip((obs - mean) /
        sqrt(var + 1e-8), -10, 10)"""
        count, mean, m2 = norm
        return jnp.clip((obs - mean) / jnp.sqrt(m2 / count + 1e-8), -10.0, 10.0)

    def act(self, ts, obs):
        """Deterministic actions (..., nu) for raw observations (..., nobs): SB3 MlpPolicy's
        mean action (what `export_sb3` writes), which the env clips to [-1, 1]"""
        return _mlp(ts.actor, self.normalize(ts.norm, obs.astype(jnp.float64)))

    def iteration_for(self, h):
        """the jitted iteration `ts -> (ts, stats)` of an `h`-step window (SHAC's late
        window: `SHACConfig.late_horizon` from iteration `late_from` on; compiled once per
        h, the same `TrainState`)"""
        h = int(h)
        if h < 1:
            raise ValueError(f"h: expected an int >= 1, got {h}")
        if self.critic_batch is not None and self.critic_batch * self.cfg.critic_minibatches \
                > self.n * h:
            raise ValueError(f"critic_batch: expected critic_batch * critic_minibatches <= "
                             f"n * h ({self.n * h})")
        if h not in self._jitted:
            self._jitted[h] = jax.jit(lambda ts: self._iteration(ts, h))
        return self._jitted[h]

    def window(self, it):
        """the window length of iteration `it` (1-based): `horizon`, then `late_horizon`
        from iteration `late_from` on. Short windows learn to balance cheaply; tracking the
        speed needs long ones: slowing an inverted pendulum down starts by speeding the wheel
        up (the body must first lean back), so within 0.32 s every way to slow down looks like
        a loss and only the critic's tail can say otherwise (docs/rl.md)."""
        c = self.cfg
        return c.late_horizon if c.late_horizon > 0 and it > c.late_from else c.horizon

    # ---- one iteration
    def _rollout(self, actor, ts, h=None):
        """the window from ts's envs under `actor`: the actor's loss (minus the mean
        discounted window return with the target critic's tail) and what the critic fits.

        What makes it cheap (the same loss as summing each time-out's tail in its step):
        the target critic enters the actor's loss only at time-outs and at the window's end,
        and an env times out at most once in a window (h <= the episode's length), so the
        scan returns the next observations and discounts and the tails of the time-outs
        are one batch of n after it (each env's time-out step gathered, its gradient
        scattered back into the scan's outputs); the critic's targets read the target
        critic once on all the window's next observations, outside the gradient. The envs
        that end in the window restart from one batch of fresh resets drawn at the window's
        start (`env.reset` once per window, not per step): an env that ends twice in one
        window starts both episodes from the same draw."""
        c, env, h = self.cfg, self.env, h or self.cfg.horizon
        def value(obs):
            if not self.use_critic:
                return jnp.zeros(obs.shape[:-1])
            return _mlp(ts.target, self.normalize(ts.norm, obs))[..., 0]
        key, kreset = jax.random.split(ts.key)
        fresh = fresh_resets(self, kreset, ts.env)
        zero = jnp.zeros(self.n)
        if h > env.episode_length:
            raise ValueError(f"h: expected at most the episode's {env.episode_length} steps")

        def body(carry, _):
            es, steps, disc, total = carry
            obs = es.obs
            a = _mlp(actor, self.normalize(ts.norm, obs))
            nxt = jax.vmap(env.step)(es, a)
            steps = steps + 1
            fell = nxt.done > 0
            timed_out = (steps >= env.episode_length) & ~fell
            r = nxt.reward
            if self.through_caps:
                r = r + self._straight_through(nxt.obs)
            total = total + disc * r
            done = fell | timed_out
            pick = lambda f, s: jnp.where(  # noqa: E731
                done.reshape(done.shape + (1,) * (s.ndim - 1)), f, s)
            es = jax.tree.map(pick, fresh, nxt)
            out = (jax.lax.stop_gradient(obs), jax.lax.stop_gradient(r), nxt.obs, disc,
                   timed_out, done, fell)
            return (es, jnp.where(done, 0, steps), jnp.where(done, 1.0, disc * c.gamma),
                    total), out

        init = (ts.env, ts.steps, jnp.ones(self.n), zero)
        (es, steps, disc, total), (obs, rew, obs_next, discs, timed_out, done, fell) = \
            jax.lax.scan(body, init, None, length=h)
        # the time-outs' tails (at most one per env in the window), with their gradients
        if self.use_critic:
            at = jnp.argmax(timed_out, axis=0)
            envs = jnp.arange(self.n)
            tail = discs[at, envs] * c.gamma * value(obs_next[at, envs])
            total = total + jnp.where(timed_out.any(0), tail, 0.0)
        # the window's tail: the target critic at the last state, for envs still running
        total = total + disc * value(es.obs)
        loss = -jnp.sum(total) / (self.n * h)
        # V'(s_{t+1}) of every step at once (0 after a fall), for the TD(lambda) targets
        v_next = jnp.where(fell, 0.0, value(jax.lax.stop_gradient(obs_next)))
        return loss, (es, steps, obs, rew, v_next, done, fell, key)

    def _straight_through(self, obs):
        """0 in value; in the gradient, Ride's capped terms -0.25 min(1, |err| / scale) of
        v_err and heading_err (observations 11 and 12, with the C task's reverse mode)
        get their linear part's slope past the caps (straight-through: a heading error past
        1 rad otherwise has no gradient back)"""
        sg = jax.lax.stop_gradient
        speed_scale, heading_scale = self.env.task_attr[24], self.env.task_attr[25]
        out = 0.0
        for err, scale in ((obs[..., 11], speed_scale), (obs[..., 12], heading_scale)):
            f = jnp.abs(err.astype(jnp.float64)) / scale
            past = f - jnp.minimum(f, 1.0)      # 0 below the cap, its value has slope 0
            out = out - 0.25 * (past - sg(past))
        return out

    def _targets(self, rew, v_next, done):
        """TD(lambda) targets of the window (h, n), cut where an episode ends"""
        c = self.cfg

        def back(nxt, x):
            r, v, cut = x
            g = jnp.where(cut, r + c.gamma * v, r + c.gamma * ((1 - c.lam) * v + c.lam * nxt))
            return g, g

        last = rew[-1] + c.gamma * v_next[-1]
        _, g = jax.lax.scan(back, last, (rew[:-1], v_next[:-1], done[:-1]), reverse=True)
        return jnp.concatenate([g, last[None]])

    def _fit_critic(self, ts, key, X, Y):
        c = self.cfg
        m = self.critic_batch or X.shape[0] // c.critic_minibatches

        def loss(p, x, y):
            return jnp.mean((_mlp(p, x)[..., 0] - y) ** 2)

        def epoch(carry, k):
            p, opt = carry
            if self.critic_batch is None:   # the window's samples, shuffled
                idx = jax.random.permutation(k, X.shape[0]).reshape(c.critic_minibatches, m)
            else:   # uniform draws (a shuffle of the window sorts it: most of the fit's cost)
                idx = jax.random.randint(k, (c.critic_minibatches, m), 0, X.shape[0])

            def mb(carry, i):
                p, opt = carry
                val, g = jax.value_and_grad(loss)(p, X[i], Y[i])
                upd, opt = self.critic_tx.update(g, opt, p)
                return (optax.apply_updates(p, upd), opt), val
            (p, opt), vals = jax.lax.scan(mb, (p, opt), idx)
            return (p, opt), jnp.mean(vals)

        (p, opt), losses = jax.lax.scan(epoch, (ts.critic, ts.critic_opt),
                                        jax.random.split(key, c.critic_epochs))
        return p, opt, losses[-1]

    def _iteration(self, ts, h=None):
        c = self.cfg
        (loss, aux), g = jax.value_and_grad(self._rollout, has_aux=True)(ts.actor, ts, h)
        es, steps, obs, rew, v_next, done, fell, key = aux
        gnorm = optax.global_norm(g)
        upd, actor_opt = self.actor_tx.update(g, ts.actor_opt, ts.actor)
        finite = jnp.isfinite(gnorm)
        actor = jax.tree.map(lambda p, u: jnp.where(finite, p + u, p), ts.actor, upd)
        actor_opt = jax.tree.map(lambda new, old: jnp.where(finite, new, old), actor_opt,
                                 ts.actor_opt)
        Y = self._targets(rew, v_next, done).reshape(-1)
        X = self.normalize(ts.norm, obs.reshape(-1, obs.shape[-1])).astype(self.dtype)
        key, kc = jax.random.split(key)
        if self.use_critic:
            critic, critic_opt, closs = self._fit_critic(ts, kc, X, Y)
        else:
            critic, critic_opt, closs = ts.critic, ts.critic_opt, jnp.zeros(())
        target = jax.tree.map(lambda t, p: c.target_tau * t + (1 - c.target_tau) * p,
                              ts.target, critic)
        norm = merge_norm(ts.norm, obs)
        ts = TrainState(es, steps, actor, critic, target, actor_opt, critic_opt, norm, key)
        stats = {"actor_loss": loss, "critic_loss": closs, "grad_norm": gnorm,
                 "falls": jnp.sum(fell), "mean_reward": jnp.mean(rew)}
        return ts, stats

    def evaluate(self, ts, key, n=100, steps=None):
        """(the mean return, the fraction without a fall) of n fresh episodes of `steps`
        control steps (default the id's length) under the deterministic actor"""
        ret, alive = self.evaluation_for(n, steps)(ts, key)
        return float(ret), float(alive)

    def evaluation_for(self, n=100, steps=None):
        """the jitted evaluation `(ts, key) -> (mean return, fraction without a fall)` of n
        episodes of `steps` control steps (default the id's length), compiled once per (n,
        steps)"""
        env, T = self.env, int(steps or self.env.episode_length)
        if (n, T) in self._evals:
            return self._evals[n, T]

        def run(ts, key):
            es = jax.vmap(env.reset)(jax.random.split(key, n))

            def body(carry, _):
                es, alive, ret = carry
                es = jax.vmap(env.step)(es, self.act(ts, es.obs))
                ret = ret + jnp.where(alive, es.reward, 0.0)
                return (es, alive & (es.done == 0), ret), None
            (es, alive, ret), _ = jax.lax.scan(body, (es, jnp.ones(n, bool), jnp.zeros(n)),
                                               None, length=T)
            return jnp.mean(ret), jnp.mean(alive)
        self._evals[n, T] = jax.jit(run)
        return self._evals[n, T]


def export_sb3(learner, ts, env_id, path, vecnormalize_path=None, log_std=None):
    """`unicycle.learn.export.export_sb3` of a `JaxSHAC` run's `TrainState`: the actor (and
    critic) as a Stable-Baselines3 PPO zip at `path` with its `VecNormalize` pickle (the
    normalizer's count, mean and M2 / count)."""
    from .export import export_sb3 as export

    count, mean, m2 = (np.asarray(v) for v in ts.norm)
    return export(ts.actor, ts.critic, (count, mean, m2 / count), learner.cfg.net,
                  learner.cfg.seed, env_id, path, vecnormalize_path, log_std=log_std)
