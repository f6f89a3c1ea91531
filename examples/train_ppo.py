"""Train a Balance (or Ride, --env unicycle/Ride-v1) policy with Stable-Baselines3 PPO
through the native vector env, then
evaluate it on 100 seeded episodes (seeds 0..99, deterministic actions).

    pip install -e .[rl]
    python examples/train_ppo.py --timesteps 1500000 --out runs/balance

The env's options are those of its id (`-v1`: actions in [-1, 1], scaled by the torque
limits). Writes <out>/model.zip, <out>/vecnormalize.pkl, <out>/curve.csv (timesteps, wall
time, mean episode return and length over the last 100 episodes, and, every --eval-every
steps, falls and mean |v_err|, |heading_err| over the last 5 s of 20 held-out seeded episodes,
seeds 1000..1019) and <out>/result.json; --figure also draws the learning curve.
`examples/evaluate.py <out>/model.zip --env <id>` evaluates the result again.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time

import numpy as np

from unicycle.learn.evaluate import SB3Policy, evaluate

#: held-out seeds of the learning curve's periodic evaluation (the final one uses 0..99)
CURVE_SEEDS = list(range(1000, 1020))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="unicycle/Balance-v1", help="a registered unicycle id")
    ap.add_argument("--timesteps", type=int, default=1_500_000)
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument("--actuation", default="pattern2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/balance")
    ap.add_argument("--init", default=None,
                    help="fine-tune this SB3 PPO zip (its .vecnormalize.pkl observation "
                         "normalization is kept fixed) instead of starting from scratch")
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--eval-every", type=int, default=200_000,
                    help="environment steps between the learning curve's evaluations")
    ap.add_argument("--figure", default=None, help="PNG path for the learning curve")
    args = ap.parse_args(argv)

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from unicycle.sb3 import make_vec_env

    torch.set_num_threads(1)  # the other core steps the envs
    env_kwargs = {"actuation": args.actuation}
    os.makedirs(args.out, exist_ok=True)
    venv = VecNormalize(VecMonitor(make_vec_env(args.env, args.num_envs,
                                                seed=args.seed, **env_kwargs)),
                        norm_obs=True, norm_reward=True, gamma=0.99)
    rows = []
    t0 = time.perf_counter()
    t_eval = [0.0]  # wall time spent in the curve's evaluations, not counted as training

    class Curve(BaseCallback):
        next_eval = 0

        def _on_rollout_end(self):
            buf = self.model.ep_info_buffer
            if not buf:
                return
            held = [np.nan] * 3
            if self.num_timesteps >= self.next_eval:
                self.next_eval += args.eval_every
                te = time.perf_counter()
                r = evaluate(args.env, SB3Policy(self.model, venv.obs_rms), CURVE_SEEDS,
                             **env_kwargs)
                t_eval[0] += time.perf_counter() - te
                held = [r["falls"], r.get("v_err", np.nan), r.get("heading_err", np.nan)]
            rows.append((self.num_timesteps, time.perf_counter() - t0 - t_eval[0],
                         float(np.mean([e["r"] for e in buf])),
                         float(np.mean([e["l"] for e in buf])), *held))
            n, w, r, ln = rows[-1][:4]
            print(f"steps {n:8d}  wall {w:6.0f} s  return {r:7.1f}  length {ln:6.1f}"
                  + (f"  held-out falls {held[0]}, |v_err| {held[1]:.3f}, |heading_err| "
                     f"{held[2]:.3f}" if not np.isnan(held[0]) else ""), flush=True)

        def _on_step(self):
            return True

    hyper = dict(n_steps=256, batch_size=1024, n_epochs=10, learning_rate=args.lr, gamma=0.99,
                 gae_lambda=0.95, clip_range=0.2, ent_coef=0.0)
    if args.init:
        venv.obs_rms = SB3Policy.load(args.init).obs_rms
        venv.training = False  # the policy's input normalization stays what it learned on
        model = PPO.load(args.init, env=venv, device="cpu", custom_objects=hyper)
    else:
        model = PPO("MlpPolicy", venv, **hyper, seed=args.seed, verbose=0, device="cpu",
                    policy_kwargs={"net_arch": [64, 64], "log_std_init": -0.5})
    model.learn(total_timesteps=args.timesteps, callback=Curve())
    wall = time.perf_counter() - t0 - t_eval[0]
    model.save(os.path.join(args.out, "model.zip"))
    venv.save(os.path.join(args.out, "vecnormalize.pkl"))
    with open(os.path.join(args.out, "curve.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["timesteps", "wall_s", "ep_return_mean", "ep_length_mean", "eval_falls",
                    "eval_v_err", "eval_heading_err"])
        w.writerows(rows)
    result = evaluate(args.env, SB3Policy(model, venv.obs_rms), list(range(100)), **env_kwargs)
    result.update(env=args.env, train_wall_s=wall, timesteps=args.timesteps, num_envs=args.num_envs,
                  actuation=args.actuation, seed=args.seed)
    with open(os.path.join(args.out, "result.json"), "w") as f:
        json.dump(result, f, indent=1)
    print(json.dumps(result, indent=1))
    if args.figure:
        plot_curve(rows, args.figure, result)


def plot_curve(rows, path, result):
    """Survival (mean training-episode length) and the held-out evaluations: falls of 20
    seeded episodes and, for Ride, their tracking errors over the last 5 s."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = np.array(rows, dtype=float)
    ev = a[~np.isnan(a[:, 4])]
    fig, ax = plt.subplots(1, 2, figsize=(9.5, 3.4))
    ax[0].plot(a[:, 0], a[:, 3], label="training episodes: mean length")
    ax[0].axhline(1000, color="gray", lw=0.8, ls="--")
    ax[0].set(xlabel="environment steps", ylabel="steps (1000 = 10 s)",
              title=f"{result['env']}, PPO")
    ax[0].plot(ev[:, 0], 1000 * (1 - ev[:, 4] / len(CURVE_SEEDS)), "o", ms=3,
               label="held-out: 1000 x fraction without a fall")
    ax[0].legend(fontsize=7, loc="lower right")
    if np.all(np.isnan(ev[:, 5])):
        ax[1].plot(ev[:, 0], ev[:, 4], "o-", ms=3)
        ax[1].set(xlabel="environment steps", ylabel=f"falls in {len(CURVE_SEEDS)} episodes")
        head = (f"held-out: {result['episodes'] - result['falls']} of {result['episodes']} "
                "seeded episodes balance the full 10 s")
    else:
        ax[1].plot(ev[:, 0], ev[:, 5], "o-", ms=3, label="|v_err| (m/s)")
        ax[1].plot(ev[:, 0], ev[:, 6], "s-", ms=3, label="|heading_err| (rad)")
        ax[1].axhline(0.10, color="gray", lw=0.8, ls="--", label="target (0.10)")
        ax[1].axhline(0.25, color="C1", lw=0.8, ls=":", label="never turning (0.25 rad)")
        ax[1].set(xlabel="environment steps", ylabel="mean over the last 5 s\n"
                  f"({len(CURVE_SEEDS)} held-out episodes)", yscale="log")
        ax[1].legend(fontsize=7)
        head = (f"held-out, 100 seeded episodes: {result['falls']} falls, |v_err| "
                f"{result['v_err']:.3f} m/s, |heading_err| {result['heading_err']:.3f} rad")
    fig.suptitle(head, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
