"""The DAgger loop of the imitation examples (examples/train_ride_dagger.py: RideLQR on
Ride-v1; examples/train_path_dagger.py: the path MPC on Path-v1; Ross et al. 2011).

The student is a Stable-Baselines3 `PPO("MlpPolicy")` whose actor's mean action is fitted, by
Adam on the mean-squared action error, to the expert's labels of the states the student
itself reached; its observation normalization is fixed from the first iteration's (the
expert's) data and saved as `vecnormalize.pkl`, so the zip loads with `PPO.load` and PPO can
fine-tune it. Iteration 0 rolls out the expert, iteration i >= 1 the student, each executed
action with Gaussian noise (--noise, normalized units) so the data also show how to recover.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def arguments(doc, iters, envs, out):
    """The options both examples take (their defaults differ)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--iters", type=int, default=iters, help="DAgger iterations after the first")
    ap.add_argument("--envs", type=int, default=envs, help="episodes added per iteration")
    ap.add_argument("--noise", type=float, default=0.05)
    ap.add_argument("--grad-steps", type=int, default=1500)
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--net", type=int, nargs="+", default=[128, 128])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=out)
    ap.add_argument("--figure", default=None, help="PNG path for the learning curve")
    return ap


class Student:
    """The SB3 policy being taught, its fixed normalization and its optimizer."""

    def __init__(self, env_id, args, num_envs):
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import VecNormalize

        from ..sb3 import make_vec_env

        self.torch = torch
        self.venv = VecNormalize(make_vec_env(env_id, num_envs=num_envs, seed=args.seed),
                                 norm_obs=True, norm_reward=True, gamma=0.99, training=False)
        self.model = PPO("MlpPolicy", self.venv,
                         policy_kwargs={"net_arch": args.net, "log_std_init": -2.0},
                         seed=args.seed, device="cpu", verbose=0)
        self.policy = self.model.policy
        self.opt = torch.optim.Adam(self.policy.parameters(), lr=args.lr)

    def mean_action(self, x):
        features = self.policy.extract_features(x, self.policy.pi_features_extractor)
        latent_pi, _ = self.policy.mlp_extractor(features)
        return self.policy.action_net(latent_pi)

    def normalize(self, obs):
        rms = self.venv.obs_rms
        return np.clip((obs - rms.mean) / np.sqrt(rms.var + 1e-8), -10, 10).astype(np.float32)

    def act(self, obs, target):
        with self.torch.no_grad():
            return self.mean_action(self.torch.as_tensor(self.normalize(obs))).numpy()

    def fix_normalization(self, x):
        from stable_baselines3.common.running_mean_std import RunningMeanStd

        self.venv.obs_rms = RunningMeanStd(shape=x.shape[1:])
        self.venv.obs_rms.mean, self.venv.obs_rms.var = x.mean(axis=0), x.var(axis=0) + 1e-6

    def fit(self, xt, yt, grad_steps, batch):
        """grad_steps Adam steps on minibatches of (xt, yt); the last minibatch's loss."""
        torch = self.torch
        for _ in range(grad_steps):
            b = torch.randint(0, len(xt), (batch,))
            loss = torch.mean((self.mean_action(xt[b]) - yt[b]) ** 2)
            self.opt.zero_grad()
            loss.backward()
            self.opt.step()
        return loss.item()


def iterations(args, student, rollout, seed_base, rng, curve, t0):
    """The DAgger iterations: each rolls out --envs episodes (seeds seed_base + ...) with
    rollout(act, n, seeds, noise, rng) -> (observations, expert labels, episodes ended),
    adds them to the data and fits the student on all of it; yields (iteration, data x,
    labels y, env steps so far, training wall time, episodes ended, loss, curve()) where
    curve() (the held-out evaluation) is not counted as training time (t0: its start)."""
    torch = student.torch
    X, Y, steps = [], [], 0
    for it in range(args.iters + 1):
        seeds = [seed_base + it * args.envs + k for k in range(args.envs)]
        act = (lambda obs, target: target) if it == 0 else student.act
        x, y, ended = rollout(act, args.envs, seeds, args.noise, rng)
        steps += len(x)
        if it == 0:  # fixed observation normalization, from the expert's data
            student.fix_normalization(x)
        X.append(student.normalize(x))
        Y.append(y.astype(np.float32))
        xt, yt = torch.as_tensor(np.concatenate(X)), torch.as_tensor(np.concatenate(Y))
        loss = student.fit(xt, yt, args.grad_steps, args.batch)
        wall = time.perf_counter() - t0
        r = curve()
        t0 += time.perf_counter() - t0 - wall  # the curve's evaluations are not training time
        yield it, xt, yt, steps, wall, ended, loss, r
