"""Robust training inside the compiled rollout: `Robust(env, RobustOptions(...))` wraps a
functional env (`unicycle.jax.make`, any of its tasks) with an action delay, observation
noise, per-env parameter randomization and random pushes, each a pure function of the
state that `jax.jit`, `jax.vmap`, `jax.grad` and `lax.scan` take; its randomness comes from a
JAX key carried in the state (`info["robust_key"]`), so a rollout is deterministic per key.
`JaxSHAC(..., robust=)` and `JaxPPO(..., robust=)` train through it (docs/rl.md, "Robust
training").

- delay D: each episode draws its delay d uniformly in 0..D at its reset; the action applied
  at step k is the one computed at step k - d, and zero (zero torque under both action
  mappings, clipped or scaled) while the episode has had fewer than d actions. d = 1 is
  examples/robustness.py's delay. The gradient flows to the action that was applied.
- obs_noise sigma: N(0, sigma^2) added to every observation component in its unit (the
  reset's too), as the gymnasium env's `obs_noise`; the gradient passes the addition.
- randomize F: at each reset the env's parameters (the fields of
  `unicycle.envs.env_batch.RANDOMIZED`, one factor per field) are the nominal ones scaled by
  U(1 - F, 1 + F), passed to the env's `reset(key, params)`: an operand, no recompilation.
- push (prob P, scale S): before each step, with probability P, the roll rate gamma' and the
  pitch rate beta' of the env jump by N(0, S^2) rad/s each: an angular-rate impulse, what a
  short shove on the body does; nothing else in the state changes.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["MAX_DELAY", "Robust", "RobustOptions"]

#: the largest action delay, control steps
MAX_DELAY = 2
#: the 12-state's rates a push kicks (unicycle.linearize.DIFF_STATES: roll, pitch)
PUSHED = ("gamma_dot", "beta_dot")
# the robust wrapper's draws are keyed off the reset's key by this constant, so the inner
# env's initial state is the one the same key gives without the wrapper
_SALT = 0x0B05


def _number(name, value, lo, hi, hi_open=False):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not math.isfinite(value) or value < lo or value > hi \
            or (hi_open and value == hi):
        top = f"{hi})" if hi_open else f"{hi}]"
        raise ValueError(f"{name}: expected a finite number in [{lo}, {top}, got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class RobustOptions:
    """What `Robust` does; all off by default. `delay` (int 0..MAX_DELAY): the largest
    action delay in control steps, each episode's drawn in 0..delay; `obs_noise`: the
    observation noise's standard deviation (each component in its unit); `randomize`: the
    relative spread F of the parameters (U(1 - F, 1 + F)), in [0, 1); `push_prob`: the
    probability per env and step of a push, in [0, 1]; `push_scale`: its standard deviation
    (rad/s) on the roll and pitch rates. Bad values raise ValueError naming the option."""

    delay: int = 0
    obs_noise: float = 0.0
    randomize: float = 0.0
    push_prob: float = 0.0
    push_scale: float = 0.0

    def __post_init__(self):
        d = self.delay
        if isinstance(d, bool) or not isinstance(d, numbers.Integral) \
                or not 0 <= d <= MAX_DELAY:
            raise ValueError(f"delay: expected an int in 0..{MAX_DELAY} (control steps), "
                             f"got {d!r}")
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("delay", int(d))
        set_("obs_noise", _number("obs_noise", self.obs_noise, 0.0, math.inf, hi_open=True))
        set_("randomize", _number("randomize", self.randomize, 0.0, 1.0, hi_open=True))
        set_("push_prob", _number("push_prob", self.push_prob, 0.0, 1.0))
        set_("push_scale", _number("push_scale", self.push_scale, 0.0, math.inf,
                                   hi_open=True))
        if (self.push_prob > 0) != (self.push_scale > 0):
            raise ValueError(f"push_scale: a push needs both push_prob and push_scale > 0, "
                             f"got push_prob {self.push_prob}, push_scale {self.push_scale}")

    @property
    def active(self):
        """whether anything is on (off: the learners use the env unwrapped)"""
        return bool(self.delay or self.obs_noise or self.randomize or self.push_prob)


class Robust:
    """`env` (a `unicycle.jax_env.Env`) under `options` (a `RobustOptions`, or its fields
    as keywords). The same interface: `reset(key, params=None)` (`params`: the nominal
    parameters the randomization scales, default the env's) and `step(state, action)`; the
    state's `info` carries `robust_key`, `delay` (this episode's, int32) and
    `delay_actions` (the last `options.delay` actions, newest first). The episodes end as
    the env's do; a learner restarts them with `reset` (so each reset draws anew). Under
    `unicycle.jax.AutoReset`, which passes the state's (already scaled) parameters to its
    resets, use it without `randomize`."""

    def __init__(self, env, options=None, **fields):
        if options is not None and fields:
            raise ValueError("options: give a RobustOptions or its fields, not both")
        self.env = env
        self.options = o = options if options is not None else RobustOptions(**fields)
        if not isinstance(o, RobustOptions):
            raise ValueError(f"options: expected a RobustOptions, got {type(o).__name__}")
        from ..envs.env_batch import RANDOMIZED
        from ..linearize import DIFF_STATES
        from ..params import columns
        # each randomized field's columns share its factor: column -> field index
        self._cols = np.concatenate([columns(k) for k in RANDOMIZED])
        self._field = np.concatenate([[i] * len(columns(k)) for i, k in enumerate(RANDOMIZED)])
        self._nfields = len(RANDOMIZED)
        self._pushed = np.array([DIFF_STATES.index(k) for k in PUSHED])

    def __getattr__(self, name):
        return getattr(self.env, name)

    @property
    def unwrapped(self):
        return self.env.unwrapped

    def scaled_params(self, key, params=None):
        """the nominal `params` (default the env's) with each randomized field scaled by
        its own U(1 - F, 1 + F) factor from `key` (unchanged without `randomize`)"""
        p = self.env.params if params is None else jnp.asarray(params, jnp.float64)
        f = self.options.randomize
        if not f:
            return p
        factor = jax.random.uniform(key, (self._nfields,), jnp.float64, 1 - f, 1 + f)
        return p.at[self._cols].multiply(factor[self._field])

    def _noisy(self, key, obs):
        s = self.options.obs_noise
        if not s:
            return obs
        return obs + (s * jax.random.normal(key, obs.shape, jnp.float64)).astype(obs.dtype)

    def reset(self, key, params=None):
        o = self.options
        rkey, kpar, kdelay, knoise = jax.random.split(jax.random.fold_in(key, _SALT), 4)
        s = self.env.reset(key, self.scaled_params(kpar, params))
        delay = (jax.random.randint(kdelay, (), 0, o.delay + 1, jnp.int32) if o.delay
                 else jnp.zeros((), jnp.int32))
        info = dict(s.info, robust_key=rkey, delay=delay,
                    delay_actions=jnp.zeros((o.delay, self.env.action_size), jnp.float64))
        return s.replace(obs=self._noisy(knoise, s.obs), info=info)

    def push(self, key, x):
        """the 12-state `x` after this step's push from `key`: with probability
        `push_prob` the roll and pitch rates plus N(0, push_scale^2) rad/s each, else `x`"""
        khit, kkick = jax.random.split(key)
        hit = jax.random.bernoulli(khit, self.options.push_prob)
        kick = self.options.push_scale * jax.random.normal(kkick, (len(self._pushed),),
                                                           jnp.float64)
        return x.at[self._pushed].add(jnp.where(hit, kick, 0.0))

    def step(self, state, action):
        """one control step of the env: the push first (its key the second of
        `jax.random.split(info["robust_key"], 3)`), the delayed action applied, then the
        noise on the observation (the third key; the first is the next step's)"""
        o = self.options
        a = jnp.asarray(action, jnp.float64)
        if a.shape != (self.env.action_size,):
            raise ValueError(f"action: expected shape ({self.env.action_size},), got {a.shape}")
        key, kpush, knoise = jax.random.split(state.info["robust_key"], 3)
        buf, delay = state.info["delay_actions"], state.info["delay"]
        if o.delay:
            # buf[j] is the action of j + 1 steps ago (zeros before the episode's first)
            applied = jnp.where(delay == 0, a, buf[jnp.maximum(delay - 1, 0)])
            buf = jnp.concatenate([a[None], buf[:-1]])
        else:
            applied = a
        if o.push_prob:
            ph = state.pipeline_state
            state = state.replace(pipeline_state=ph.replace(x=self.push(kpush, ph.x)))
        s = self.env.step(state, applied)
        info = dict(s.info, robust_key=key, delay=delay, delay_actions=buf)
        return s.replace(obs=self._noisy(knoise, s.obs), info=info)
