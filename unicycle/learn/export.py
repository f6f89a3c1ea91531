"""The learners' policies as Stable-Baselines3 zips (needs torch and stable-baselines3).

`export_sb3` writes a JAX run's actor and critic, tanh MLPs as ``[(W (in, out), b), ...]``,
into SB3's ``MlpPolicy`` (its ``policy_net`` and ``action_net``, its ``value_net`` body and
head) as a PPO zip that `stable_baselines3.PPO.load` reads, and the observation statistics
as the ``VecNormalize`` pickle beside it (the convention of examples/policies).
`unicycle.learn.jax_shac.export_sb3` and `unicycle.learn.jax_ppo.export_sb3` call it with a
run's state.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

__all__ = ["export_sb3"]

#: VecNormalize's clip and epsilon, as the learners normalize (JaxSHAC.normalize)
CLIP_OBS, EPSILON = 10.0, 1e-8


def _load(layers, body, head):
    """the MLP layers [(W (in, out), b)] into SB3's Linear modules of `body` then `head`
    (float32, as SB3's policy holds them)"""
    linears = [m for m in body if isinstance(m, nn.Linear)] + [head]
    for lin, (w, b) in zip(linears, layers, strict=True):
        lin.weight.copy_(torch.from_numpy(np.asarray(w, np.float32).T.copy()))
        lin.bias.copy_(torch.from_numpy(np.asarray(b, np.float32).copy()))


def export_sb3(actor, critic, norm, net, seed, env_id, path, vecnormalize_path=None,
               log_std=None):
    """Write the `actor` and `critic` layers (`net`: the hidden widths) as a Stable-Baselines3
    PPO zip at `path` (its object seeded with `seed`), and `norm`, the observations' (count,
    mean, var), as a `VecNormalize` pickle (default: `<path without .zip>.vecnormalize.pkl`).
    `log_std` (nu,): the Gaussian's log standard deviations (default -3 for every action;
    the deterministic policy reads only the mean). Returns (path, vecnormalize_path)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecNormalize

    from ..sb3 import make_vec_env

    venv = VecNormalize(make_vec_env(env_id, num_envs=1, seed=0), norm_obs=True,
                        norm_reward=False, training=False, clip_obs=CLIP_OBS, epsilon=EPSILON)
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": list(net), "activation_fn": nn.Tanh,
                                                  "log_std_init": -3.0},
                seed=seed, device="cpu", verbose=0)
    p = model.policy
    with torch.no_grad():
        _load(actor, p.mlp_extractor.policy_net, p.action_net)
        _load(critic, p.mlp_extractor.value_net, p.value_net)
        if log_std is not None:
            p.log_std.copy_(torch.from_numpy(np.array(log_std, np.float32)))
    count, mean, var = norm
    rms = RunningMeanStd(shape=np.shape(mean))
    rms.mean, rms.var = np.array(mean, np.float64), np.array(var, np.float64)
    rms.count = float(count)
    venv.obs_rms = rms
    model.save(path)
    if vecnormalize_path is None:
        vecnormalize_path = (path[:-4] if path.endswith(".zip") else path) + ".vecnormalize.pkl"
    venv.save(vecnormalize_path)
    venv.close()
    return path, vecnormalize_path
