"""Train a Balance (or Ride, --env unicycle/Ride-v0) policy with Stable-Baselines3 PPO
through the native vector env, then
evaluate it on 100 seeded episodes (seeds 0..99, deterministic actions).

    pip install -e .[rl]
    python examples/train_ppo.py --timesteps 1500000 --out runs/balance

Writes <out>/model.zip, <out>/vecnormalize.pkl, <out>/curve.csv (timesteps, wall time, mean
episode return and length over the last 100 episodes) and <out>/result.json; --figure also
draws the learning curve.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time

import numpy as np


def evaluate(policy, obs_rms, n_episodes=100, **env_kwargs):
    """Fraction of seeded episodes (seed i for episode i) that balance the full episode.

    Runs them side by side in the native vector env with per-env seeds, which gives env i
    exactly the episode of `gymnasium.make(id).reset(seed=i)`."""
    from gymnasium.vector import AutoresetMode

    from unicycle.envs import MAX_EPISODE_STEPS, UnicycleVectorEnv

    env = UnicycleVectorEnv(num_envs=n_episodes, autoreset_mode=AutoresetMode.DISABLED,
                            max_episode_steps=MAX_EPISODE_STEPS, **env_kwargs)
    obs, _ = env.reset(seed=list(range(n_episodes)))
    alive = np.ones(n_episodes, dtype=bool)
    length = np.zeros(n_episodes, dtype=int)
    ret = np.zeros(n_episodes)
    errors = []  # Ride: |v_err|, |heading_err| over the second half of the episodes
    for k in range(MAX_EPISODE_STEPS):
        norm = np.clip((obs - obs_rms.mean) / np.sqrt(obs_rms.var + 1e-8), -10, 10)
        action, _ = policy.predict(norm.astype(np.float32), deterministic=True)
        obs, reward, terminated, _truncated, _ = env.step(action)
        ret += np.where(alive, reward, 0.0)
        length += alive
        alive &= ~terminated
        if obs.shape[1] > 10 and k >= MAX_EPISODE_STEPS // 2:
            errors.append(np.abs(obs[alive, 11:13]).mean(axis=0))
    out = {"success_rate": float(alive.mean()), "mean_length": float(length.mean()),
           "mean_return": float(ret.mean()), "episodes": n_episodes}
    if errors:
        e = np.mean(errors, axis=0)
        out.update(mean_abs_speed_error=float(e[0]), mean_abs_heading_error=float(e[1]))
    return out


def gym_spec(env_id):
    import gymnasium

    import unicycle  # noqa: F401  (registers the ids)

    return gymnasium.spec(env_id)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="unicycle/Balance-v0", help="a registered unicycle id")
    ap.add_argument("--timesteps", type=int, default=1_500_000)
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument("--actuation", default="pattern2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/balance")
    ap.add_argument("--figure", default=None, help="PNG path for the learning curve")
    args = ap.parse_args(argv)

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from unicycle.sb3 import make_vec_env

    torch.set_num_threads(1)  # the other core steps the envs
    env_kwargs = {"actuation": args.actuation, "normalized_actions": True}
    os.makedirs(args.out, exist_ok=True)
    venv = VecNormalize(VecMonitor(make_vec_env(args.env, args.num_envs,
                                                seed=args.seed, **env_kwargs)),
                        norm_obs=True, norm_reward=True, gamma=0.99)
    rows = []
    t0 = time.perf_counter()

    class Curve(BaseCallback):
        def _on_rollout_end(self):
            buf = self.model.ep_info_buffer
            if buf:
                rows.append((self.num_timesteps, time.perf_counter() - t0,
                             float(np.mean([e["r"] for e in buf])),
                             float(np.mean([e["l"] for e in buf]))))
                n, w, r, ln = rows[-1]
                print(f"steps {n:8d}  wall {w:6.0f} s  return {r:7.1f}  length {ln:6.1f}",
                      flush=True)

        def _on_step(self):
            return True

    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=1024, n_epochs=10,
                learning_rate=3e-4, gamma=0.99, gae_lambda=0.95, clip_range=0.2,
                ent_coef=0.0, policy_kwargs={"net_arch": [64, 64], "log_std_init": -0.5},
                seed=args.seed, verbose=0, device="cpu")
    model.learn(total_timesteps=args.timesteps, callback=Curve())
    wall = time.perf_counter() - t0
    model.save(os.path.join(args.out, "model.zip"))
    venv.save(os.path.join(args.out, "vecnormalize.pkl"))
    with open(os.path.join(args.out, "curve.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["timesteps", "wall_s", "ep_return_mean", "ep_length_mean"])
        w.writerows(rows)
    task = gym_spec(args.env).kwargs["task"]
    result = evaluate(model, venv.obs_rms, task=task, **env_kwargs)
    result.update(env=args.env, train_wall_s=wall, timesteps=args.timesteps, num_envs=args.num_envs,
                  actuation=args.actuation, seed=args.seed)
    with open(os.path.join(args.out, "result.json"), "w") as f:
        json.dump(result, f, indent=1)
    print(json.dumps(result, indent=1))
    if args.figure:
        plot_curve(rows, args.figure, result)


def plot_curve(rows, path, result):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = np.array(rows)
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    ax[0].plot(a[:, 0], a[:, 3])
    ax[0].set(xlabel="environment steps", ylabel="mean episode length (steps)",
              title=f"{result['env']}, PPO")
    ax[0].axhline(1000, color="gray", lw=0.8, ls="--")
    ax[1].plot(a[:, 1] / 60, a[:, 2])
    ax[1].set(xlabel="wall time (min)", ylabel="mean episode return")
    fig.suptitle(f"held-out: {100 * result['success_rate']:.0f}% of 100 seeded episodes "
                 "balance the full 10 s", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
