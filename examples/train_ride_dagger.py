"""Train a Ride-v1 policy by imitation (DAgger) of the RideLQR expert, as an SB3 PPO policy.

    python examples/train_ride_dagger.py --out runs/ride_dagger \
        --figure docs/figures/rl_ride_dagger_curve.png

The student is a Stable-Baselines3 `PPO("MlpPolicy")` (its actor's mean action is what is
trained; the zip loads with `stable_baselines3.PPO.load`, and PPO can fine-tune it with the
saved `vecnormalize.pkl`). Its observation is the env's own, normalized by the mean and spread
of the first iteration's data (fixed, saved as `vecnormalize.pkl`); the expert,
`unicycle.tracking.RideLQR`, reads the same observation, so the student is asked for nothing
its input does not determine.

Iteration 0 rolls out the expert; iteration i >= 1 rolls out the student and asks the expert
what it would have done in the states the student reached (DAgger; Ross et al. 2011). Every
executed action gets Gaussian noise (--noise, in normalized units) so the data also show how to
recover from small mistakes. Each iteration adds --envs episodes of 10 s (seeds 10000 + ...,
disjoint from the evaluation seeds) to the data set and trains --grad-steps Adam steps of the
mean-squared action error on all of it. After each iteration the student is evaluated on 20
held-out episodes (seeds 1000..1019); at the end on 100 (seeds 0..99, examples/evaluate.py's).
Writes <out>/model.zip, <out>/vecnormalize.pkl, <out>/curve.csv and <out>/result.json.
"""

from __future__ import annotations

import csv
import functools
import json
import os
import time

import numpy as np

from unicycle.learn.dagger import Student, arguments, iterations
from unicycle.learn.evaluate import SB3Policy, evaluate

ENV_ID = "unicycle/Ride-v1"
CURVE_SEEDS = list(range(1000, 1020))


def rollout(expert, act, n_envs, seeds, noise, rng):
    """One 10-s episode in each of n_envs envs, driven by act(obs) (+ noise); returns the
    observations seen while upright and the expert's actions there."""
    from gymnasium.vector import AutoresetMode

    from unicycle.envs import MAX_EPISODE_STEPS, UnicycleVectorEnv

    env = UnicycleVectorEnv(num_envs=n_envs, task="ride", normalized_actions=True,
                            autoreset_mode=AutoresetMode.DISABLED,
                            max_episode_steps=MAX_EPISODE_STEPS)
    obs, _ = env.reset(seed=seeds)
    alive = np.ones(n_envs, dtype=bool)
    xs, ys = [], []
    for _ in range(MAX_EPISODE_STEPS):
        target = expert.normalized(obs)
        xs.append(obs[alive].copy())
        ys.append(target[alive])
        a = act(obs, target) + noise * rng.standard_normal(target.shape)
        obs, _, terminated, _, _ = env.step(np.clip(a, -1, 1).astype(np.float32))
        alive &= ~terminated
    env.close()
    return np.concatenate(xs), np.concatenate(ys), int(n_envs - alive.sum())


def main(argv=None):
    args = arguments(__doc__, iters=8, envs=32, out="runs/ride_dagger").parse_args(argv)

    import torch

    from unicycle.tracking import RideLQR

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    expert = RideLQR()
    student = Student(ENV_ID, args, num_envs=8)
    model, venv = student.model, student.venv
    rows = []
    for it, xt, _, steps, wall, falls, loss, r in iterations(
            args, student, functools.partial(rollout, expert), 10000, rng,
            lambda: evaluate(ENV_ID, SB3Policy(model, venv.obs_rms), CURVE_SEEDS), t0):
        rows.append((it, steps, wall, falls, loss, r["falls"], r["v_err_upright"],
                     r["heading_err_upright"]))
        print(f"iter {it}: data {len(xt):7d}  wall {wall:6.1f} s  rollout falls {falls:3d}  "
              f"loss {loss:.2e}  held-out falls {r['falls']}  without a fall: |v_err| "
              f"{r['v_err_upright']:.4f}  |heading_err| {r['heading_err_upright']:.4f}", flush=True)
    wall = rows[-1][2]
    model.save(os.path.join(args.out, "model.zip"))
    venv.save(os.path.join(args.out, "vecnormalize.pkl"))
    with open(os.path.join(args.out, "curve.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["iteration", "env_steps", "wall_s", "rollout_falls", "loss", "eval_falls",
                    "eval_v_err_upright", "eval_heading_err_upright"])
        w.writerows(rows)
    result = evaluate(ENV_ID, SB3Policy(model, venv.obs_rms), list(range(100)))
    ref = evaluate(ENV_ID, lambda obs, env: expert.normalized(obs), CURVE_SEEDS)
    result["expert_on_curve_seeds"] = {k: ref[k] for k in ("falls", "v_err_upright",
                                                           "heading_err_upright")}
    result.update(train_wall_s=wall, iterations=args.iters + 1, env_steps=steps,
                  args=vars(args))
    with open(os.path.join(args.out, "result.json"), "w") as f:
        json.dump(result, f, indent=1)
    print(json.dumps({k: v for k, v in result.items() if k != "seeds"}, indent=1))
    if args.figure:
        plot_curve(rows, args.figure, result)


def plot_curve(rows, path, result):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = np.array(rows, dtype=float)
    fig, ax = plt.subplots(1, 2, figsize=(9.5, 3.4))
    ref = result["expert_on_curve_seeds"]
    ax[0].plot(a[:, 1], a[:, 6], "o-", ms=3, color="C0", label="|v_err| (m/s)")
    ax[0].plot(a[:, 1], a[:, 7], "s-", ms=3, color="C1", label="|heading_err| (rad)")
    ax[0].axhline(ref["v_err_upright"], color="C0", lw=0.8, ls=":", label="expert's |v_err|")
    ax[0].axhline(ref["heading_err_upright"], color="C1", lw=0.8, ls=":",
                  label="expert's |heading_err|")
    ax[0].axhline(0.10, color="gray", lw=0.8, ls="--", label="target (0.10)")
    ax[0].set(xlabel="environment steps of data",
              ylabel="mean over the last 5 s\n(held-out episodes without a fall)",
              yscale="log", title=f"{result['env']}, DAgger of RideLQR")
    ax[0].legend(fontsize=7)
    ax[1].plot(a[:, 2], a[:, 5], "o-", ms=3,
               label=f"held-out falls (of {len(CURVE_SEEDS)}; the expert: {ref['falls']})")
    ax[1].plot(a[:, 2], a[:, 3], "s-", ms=3, label="falls in the iteration's rollouts")
    ax[1].set(xlabel="training wall time (s)", ylabel="episodes that fell")
    ax[1].legend(fontsize=7)
    fig.suptitle(f"held-out, 100 seeded episodes: {result['falls']} falls, |v_err| "
                 f"{result['v_err']:.3f} m/s, |heading_err| {result['heading_err']:.3f} rad",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
