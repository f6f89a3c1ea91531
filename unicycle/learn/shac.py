"""SHAC: short-horizon actor-critic through the differentiable simulator (Xu et al., ICLR 2022).

Each iteration rolls every env of a `DiffEnv` `horizon` control steps forward under the
(deterministic) actor, keeping the autograd graph through the exact step, and maximizes

    J = sum_t gamma^t r_t + gamma^h V'(s_h)          (per env, mean over envs and steps)

by backpropagating through the window: V' is a target critic that stands for everything after
it. Falls end an env's sum (no value after a fall, the gradient stops there, the env is reset
from its own stream and its sum starts again at gamma^0); time-outs add gamma V'(s_T) and reset.
The window's states are then detached and the next window starts where this one ended. The
critic is fit to TD(lambda) targets of the window (under V'), several epochs of minibatches,
and V' follows it by a soft update. Observations are normalized by running statistics of
everything seen (frozen into the exported policy); the actor's gradient is clipped by its norm.
On one torch thread and one batch thread the whole run is deterministic for a seed.

The actor has the layout of a Stable-Baselines3 ``MlpPolicy`` (tanh MLP ``policy_net`` then a
linear ``action_net``; the critic ``value_net`` likewise), so `export_sb3` writes it as a PPO
zip that `stable_baselines3.PPO.load` reads, with a `VecNormalize` pickle beside it.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import torch
from torch import nn


class Adam:
    """Adam (Kingma & Ba) on a list of parameters: the textbook update, written out because
    `torch.optim.Adam` imports torch._dynamo on construction (seconds on a loaded machine, in
    every test that makes a learner). `lr` may be changed between steps."""

    def __init__(self, params, lr, betas=(0.9, 0.999), eps=1e-8):
        self.params = [p for p in params]
        self.lr, (self.b1, self.b2), self.eps, self.t = lr, betas, eps, 0
        self.m = [torch.zeros_like(p) for p in self.params]
        self.v = [torch.zeros_like(p) for p in self.params]

    def zero_grad(self):
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self):
        self.t += 1
        c1, c2 = 1 - self.b1 ** self.t, 1 - self.b2 ** self.t
        for p, m, v in zip(self.params, self.m, self.v):
            if p.grad is None:
                continue
            m.mul_(self.b1).add_(p.grad, alpha=1 - self.b1)
            v.mul_(self.b2).addcmul_(p.grad, p.grad, value=1 - self.b2)
            p.addcdiv_(m / c1, (v / c2).sqrt_().add_(self.eps), value=-self.lr)


def clip_grad_norm(params, max_norm):
    """Scale the gradients to a total 2-norm of at most max_norm; returns the norm before."""
    grads = [p.grad for p in params if p.grad is not None]
    norm = torch.sqrt(sum((g * g).sum() for g in grads))
    if torch.isfinite(norm) and norm > max_norm:
        for g in grads:
            g.mul_(max_norm / norm)
    return norm


class Normalizer:
    """Running mean and variance of the observations (float64), applied as SB3's VecNormalize
    does: ``clip((obs - mean) / sqrt(var + eps), -clip, clip)``."""

    def __init__(self, size, clip=10.0, eps=1e-8):
        self.mean = torch.zeros(size, dtype=torch.float64)
        self.var = torch.ones(size, dtype=torch.float64)
        self.count = 1e-4
        self.clip, self.eps = clip, eps

    def update(self, x):
        x = x.detach().reshape(-1, x.shape[-1])
        bm, bv, bn = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        delta, tot = bm - self.mean, self.count + bn
        self.mean = self.mean + delta * bn / tot
        m2 = self.var * self.count + bv * bn + delta ** 2 * self.count * bn / tot
        self.var, self.count = m2 / tot, tot

    def __call__(self, x):
        return torch.clamp((x - self.mean) / torch.sqrt(self.var + self.eps), -self.clip,
                           self.clip)


def _mlp(n_in, net):
    layers, k = [], n_in
    for h in net:
        layers += [nn.Linear(k, h), nn.Tanh()]
        k = h
    return nn.Sequential(*layers), k


class Actor(nn.Module):
    """SB3 MlpPolicy's actor: ``action_net(policy_net(obs))``, a mean action (clipped to
    [-1, 1] by the env)."""

    def __init__(self, nobs, nu, net=(64, 64)):
        super().__init__()
        self.policy_net, k = _mlp(nobs, net)
        self.action_net = nn.Linear(k, nu)
        with torch.no_grad():  # small first actions, as SB3 initializes its action_net
            self.action_net.weight.mul_(0.01)
            self.action_net.bias.zero_()

    def forward(self, obs):
        return self.action_net(self.policy_net(obs))


class Critic(nn.Module):
    def __init__(self, nobs, net=(64, 64)):
        super().__init__()
        self.value_net_body, k = _mlp(nobs, net)
        self.value_net = nn.Linear(k, 1)

    def forward(self, obs):
        return self.value_net(self.value_net_body(obs)).squeeze(-1)


@dataclasses.dataclass
class SHACConfig:
    horizon: int = 32           # h: control steps per window through the simulator
    late_horizon: int = 0       # if > 0: the window from iteration late_from on (see below)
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
    action_noise: float = 0.0   # Gaussian noise on the executed actions (normalized units)
    through_caps: bool = True  # Ride's capped terms keep their slope past the caps
    seed: int = 0


class SHAC:
    """The learner over a `unicycle.learn.sim.DiffEnv`. `train(iters)` runs iterations;
    `iteration()` runs one and returns its statistics."""

    def __init__(self, env, config=None, total_iters=1000):
        self.env, self.cfg = env, config or SHACConfig()
        c = self.cfg
        torch.manual_seed(c.seed)
        self.noise_gen = torch.Generator().manual_seed(c.seed + 1)
        nobs, nu = env.observe(env.z).shape[1], len(env.limit)
        self.actor = Actor(nobs, nu, c.net).double()
        self.critic = Critic(nobs, c.net).double()
        self.target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = Adam(self.actor.parameters(), lr=c.actor_lr, betas=(0.7, 0.95))
        self.critic_opt = Adam(self.critic.parameters(), lr=c.critic_lr, betas=(0.7, 0.95))
        self.norm = Normalizer(nobs)
        self.norm.update(env.observe(env.z))
        self.total_iters, self.iters, self.env_steps = total_iters, 0, 0
        self.episode_returns, self._ret = [], np.zeros(env.n)
        self.episode_lengths = []

    def act(self, obs):
        """Deterministic normalized actions (n, nu) for raw observations (n, nobs)."""
        return self.actor(self.norm(obs))

    def _decay(self):
        frac = min(1.0, self.iters / max(1, self.total_iters))
        k = 1.0 - (1.0 - self.cfg.lr_final) * frac
        for opt, lr in ((self.actor_opt, self.cfg.actor_lr), (self.critic_opt, self.cfg.critic_lr)):
            opt.lr = lr * k

    def window(self):
        """The window length of the next iteration: `horizon`, then `late_horizon` from
        iteration `late_from` on. Short windows learn to balance cheaply; tracking the speed
        needs long ones: slowing an inverted pendulum down starts by speeding the wheel up
        (the body must first lean back), so within 0.32 s every way to slow down looks like a
        loss and only the critic's tail can say otherwise (docs/rl.md)."""
        c = self.cfg
        return c.late_horizon if c.late_horizon > 0 and self.iters >= c.late_from else c.horizon

    def iteration(self):
        c, env = self.cfg, self.env
        n, h = env.n, self.window()
        self._decay()
        z = env.z.detach()
        obs_buf, rew_buf, next_v, cut = [], [], [], []
        disc = torch.ones(n, dtype=torch.float64)
        total = torch.zeros(n, dtype=torch.float64)
        raw_obs = []
        falls = 0
        for t in range(h):
            obs = env.observe(z)
            raw_obs.append(obs.detach())
            obs_n = self.norm(obs)
            obs_buf.append(obs_n.detach())
            a = self.actor(obs_n)
            if c.action_noise > 0:
                a = a + c.action_noise * torch.randn(a.shape, generator=self.noise_gen,
                                                     dtype=a.dtype)
            z1, r, fell, timed_out = env.step(z, a, c.through_caps)
            total = total + disc * r
            done = fell | timed_out
            last = t == h - 1
            boot = timed_out | (last & ~fell)  # envs whose sum ends here with a value
            # V'(s_{t+1}): the actor's tail where its sum ends with a value, and the critic's
            # TD(lambda) targets (0 after a fall)
            v_all = self.target(self.norm(env.observe(z1)))
            v_next = torch.where(torch.from_numpy(fell), torch.zeros_like(v_all), v_all)
            if boot.any():
                total = total + torch.where(torch.from_numpy(boot), disc * c.gamma * v_all,
                                            torch.zeros_like(v_all))
            rew_buf.append(r.detach())
            next_v.append(v_next.detach())
            cut.append(torch.from_numpy(done | last))
            dm = torch.from_numpy(done)
            disc = torch.where(dm, torch.ones_like(disc), disc * c.gamma)
            self._ret += r.detach().numpy()
            for i in np.flatnonzero(done):
                self.episode_returns.append(self._ret[i])
                self.episode_lengths.append(int(env.t[i]))
                self._ret[i] = 0.0
            falls += int(fell.sum())
            z = env.reset(done, z1)
        env.z = z.detach()
        loss = -total.sum() / (n * h)
        self.actor_opt.zero_grad()
        loss.backward()
        gnorm = float(clip_grad_norm(list(self.actor.parameters()), c.grad_clip))
        if np.isfinite(gnorm):
            self.actor_opt.step()
        # critic: TD(lambda) targets of the window under V'
        targets = [None] * h
        nxt = None
        for t in reversed(range(h)):
            r, v, k = rew_buf[t], next_v[t], cut[t]
            if nxt is None:
                g = r + c.gamma * v
            else:
                g = torch.where(k, r + c.gamma * v,
                                r + c.gamma * ((1 - c.lam) * v + c.lam * nxt))
            targets[t] = g
            nxt = g
        X = torch.cat(obs_buf)
        Y = torch.cat(targets)
        closs = self._fit_critic(X, Y)
        with torch.no_grad():
            for pt, p in zip(self.target.parameters(), self.critic.parameters()):
                pt.mul_(c.target_tau).add_((1 - c.target_tau) * p)
        self.norm.update(torch.cat(raw_obs))
        self.iters += 1
        self.env_steps += n * h
        return {"actor_loss": float(loss.detach()), "critic_loss": closs, "grad_norm": gnorm,
                "falls": falls, "mean_reward": float(torch.stack(rew_buf).mean())}

    def _fit_critic(self, X, Y):
        c = self.cfg
        m = len(X)
        g = torch.Generator().manual_seed(c.seed * 7919 + self.iters)
        loss = torch.tensor(0.0)
        for _ in range(c.critic_epochs):
            perm = torch.randperm(m, generator=g)
            for idx in perm.chunk(c.critic_minibatches):
                loss = ((self.critic(X[idx]) - Y[idx]) ** 2).mean()
                self.critic_opt.zero_grad()
                loss.backward()
                self.critic_opt.step()
        return float(loss.detach())

    def train(self, iters, callback=None):
        """Run `iters` iterations; `callback(self, stats)` after each (return True to stop)."""
        for _ in range(iters):
            stats = self.iteration()
            if callback is not None and callback(self, stats):
                break
        return self

    def policy(self):
        """A float32 NumPy policy ``obs (n, nobs) -> actions (n, nu)`` in [-1, 1], as the
        exported SB3 zip acts."""
        actor = copy.deepcopy(self.actor).float()
        mean = self.norm.mean.float()
        std = torch.sqrt(self.norm.var + self.norm.eps).float()
        clip = self.norm.clip

        def act(obs, env=None):
            with torch.no_grad():
                x = torch.as_tensor(obs, dtype=torch.float32)
                x = torch.clamp((x - mean) / std, -clip, clip)
                return np.clip(actor(x).numpy(), -1.0, 1.0)
        return act


def export_sb3(learner, env_id, path, vecnormalize_path=None, log_std=None):
    """Write the actor (and critic) as a Stable-Baselines3 PPO zip at `path`, loadable by
    `stable_baselines3.PPO.load`, and the observation normalization as a `VecNormalize` pickle
    (default: `<path without .zip>.vecnormalize.pkl`), the convention of examples/policies.
    `log_std` (nu,): the Gaussian's log standard deviations (default -3 for every action;
    the deterministic policy reads only the mean)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecNormalize

    from ..sb3 import make_vec_env

    venv = VecNormalize(make_vec_env(env_id, num_envs=1, seed=0), norm_obs=True,
                        norm_reward=False, training=False, clip_obs=learner.norm.clip,
                        epsilon=learner.norm.eps)
    net = list(learner.cfg.net)
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": net, "activation_fn": nn.Tanh,
                                                  "log_std_init": -3.0},
                seed=learner.cfg.seed, device="cpu", verbose=0)
    p = model.policy
    with torch.no_grad():
        for dst, src in ((p.mlp_extractor.policy_net, learner.actor.policy_net),
                         (p.action_net, learner.actor.action_net),
                         (p.mlp_extractor.value_net, learner.critic.value_net_body),
                         (p.value_net, learner.critic.value_net)):
            dst.load_state_dict({k: v.float() for k, v in src.state_dict().items()})
        if log_std is not None:
            p.log_std.copy_(torch.from_numpy(np.array(log_std, np.float32)))
    rms = RunningMeanStd(shape=learner.norm.mean.shape)
    rms.mean, rms.var = learner.norm.mean.numpy().copy(), learner.norm.var.numpy().copy()
    rms.count = learner.norm.count
    venv.obs_rms = rms
    model.save(path)
    if vecnormalize_path is None:
        vecnormalize_path = (path[:-4] if path.endswith(".zip") else path) + ".vecnormalize.pkl"
    venv.save(vecnormalize_path)
    venv.close()
    return path, vecnormalize_path
