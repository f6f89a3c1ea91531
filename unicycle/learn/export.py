"""The learners' policies as Stable-Baselines3 zips (needs torch and stable-baselines3).

`Actor` and `Critic` have the layout of SB3's ``MlpPolicy`` (a tanh MLP ``policy_net`` then a
linear ``action_net``; the critic's ``value_net`` likewise), `Normalizer` holds the running
observation statistics as SB3's ``VecNormalize`` applies them, and `export_sb3` writes them
as a PPO zip that `stable_baselines3.PPO.load` reads, with a ``VecNormalize`` pickle beside
it (the convention of examples/policies). `unicycle.learn.jax_shac.export_sb3` and
`unicycle.learn.jax_ppo.export_sb3` fill these modules from a JAX run's state and call it.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

__all__ = ["Actor", "Critic", "Normalizer", "export_sb3"]


class Normalizer:
    """Running mean and variance of the observations (float64) and their count, applied as
    SB3's VecNormalize does: ``clip((obs - mean) / sqrt(var + eps), -clip, clip)``."""

    def __init__(self, size, clip=10.0, eps=1e-8):
        self.mean = torch.zeros(size, dtype=torch.float64)
        self.var = torch.ones(size, dtype=torch.float64)
        self.count = 1e-4
        self.clip, self.eps = clip, eps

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
    """SB3 MlpPolicy's critic: ``value_net(value_net_body(obs))``, one value per row."""

    def __init__(self, nobs, net=(64, 64)):
        super().__init__()
        self.value_net_body, k = _mlp(nobs, net)
        self.value_net = nn.Linear(k, 1)

    def forward(self, obs):
        return self.value_net(self.value_net_body(obs)).squeeze(-1)


def export_sb3(learner, env_id, path, vecnormalize_path=None, log_std=None):
    """Write `learner.actor` (an `Actor`) and `learner.critic` (a `Critic`) as a
    Stable-Baselines3 PPO zip at `path`, loadable by `stable_baselines3.PPO.load`, and
    `learner.norm` (a `Normalizer`) as a `VecNormalize` pickle (default: `<path without
    .zip>.vecnormalize.pkl`); `learner.cfg.net` is the hidden layers' widths and
    `learner.cfg.seed` seeds the PPO object. `log_std` (nu,): the Gaussian's log standard
    deviations (default -3 for every action; the deterministic policy reads only the mean)."""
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
