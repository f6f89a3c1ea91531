"""Train a Path-v1 policy by imitation (DAgger) of the path MPC, as an SB3 PPO policy.

    python examples/train_path_dagger.py --out runs/path_dagger \
        --figure docs/figures/rl_path_dagger_curve.png

The recipe of examples/train_ride_dagger.py with `unicycle.MPC(path=..., speed=...)` as the
expert: one MPC per env, made at the start of each episode for that episode's path and
speed, called at every control step on the state the env is in (the full state: the expert
is privileged) and its torque recorded as the label of that step's Path-v1 observation. The
student reads the Path-v1 observation only (17 numbers: Ride's 13 with the path-relative
heading error, the signed lateral error and the curvature here, 0.5 m and 1 m ahead).

Iteration 0 rolls out the expert; iteration i >= 1 rolls out the student and asks the
experts what they would have done in the states the student reached (DAgger; Ross et al.
2011). Every executed action gets Gaussian noise (--noise, in normalized units). The experts
keep re-planning along the student's states (each call warm-starts from its last plan and
takes more SQP iterations when the state left its prediction). Each iteration adds --envs
episodes of 10 s (seeds 20000 + ..., disjoint from the evaluation seeds) and trains
--grad-steps Adam steps of the mean-squared action error on all the data. After each
iteration the student is evaluated on 20 held-out episodes (seeds 1000..1019); at the end on
100 (seeds 0..99, examples/evaluate.py's). Writes <out>/model.zip, <out>/vecnormalize.pkl,
<out>/curve.csv, <out>/result.json and the data set, <out>/data.npz. Almost all of the time
goes to the MPC's solves (one per env and step). The committed policy: `--iters 5 --envs 20`
(the defaults), 1744 s on a loaded 2-core machine.
"""

from __future__ import annotations

import csv
import json
import os
import time

import numpy as np

from unicycle.learn.dagger import Student, arguments, iterations
from unicycle.learn.evaluate import SB3Policy, evaluate

ENV_ID = "unicycle/Path-v1"
CURVE_SEEDS = list(range(1000, 1020))


def rollout(act, n_envs, seeds, noise, rng):
    """One episode (up to 10 s, ended by a fall or leaving the path) in each of n_envs
    Path-v1 envs, driven by act(obs, labels) (+ noise); returns the observations seen while
    the episode ran and the path MPC's actions there (normalized), and the episodes ended."""
    import gymnasium
    from gymnasium.vector import AutoresetMode

    import unicycle
    from unicycle.envs import UnicycleVectorEnv
    from unicycle.planning import PlanError

    spec = gymnasium.spec(ENV_ID)
    env = UnicycleVectorEnv(num_envs=n_envs, autoreset_mode=AutoresetMode.DISABLED,
                            max_episode_steps=spec.max_episode_steps, **spec.kwargs)
    obs, _ = env.reset(seed=seeds)
    sim = env.sim
    experts = [unicycle.MPC(path=sim.task_config.paths[i], speed=float(sim.command[i, 0]),
                            actuation=sim.actuation) for i in range(n_envs)]
    alive = np.ones(n_envs, dtype=bool)
    xs, ys = [], []
    nq = sim.batch.state.shape[1] // 2
    for _ in range(spec.max_episode_steps):
        x = sim.batch.state
        target = np.zeros((n_envs, len(sim.torque_limit)))
        for i in np.flatnonzero(alive):
            try:
                target[i] = experts[i](0.0, x[i, :nq], x[i, nq:]) / sim.torque_limit
            except PlanError:       # a start the MPC refuses (past its tilt bound): done
                alive[i] = False
        target = np.clip(target, -1.0, 1.0)
        xs.append(obs[alive].copy())
        ys.append(target[alive])
        a = act(obs, target) + noise * rng.standard_normal(target.shape)
        obs, _, terminated, _, _ = env.step(np.clip(a, -1, 1).astype(np.float32))
        alive &= ~terminated
        if not alive.any():
            break
    env.close()
    ended = int(n_envs - alive.sum())
    return np.concatenate(xs), np.concatenate(ys), ended


def main(argv=None):
    args = arguments(__doc__, iters=5, envs=20, out="runs/path_dagger").parse_args(argv)

    import torch

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    student = Student(ENV_ID, args, num_envs=2)
    model, venv = student.model, student.venv
    rows = []
    for it, xt, yt, steps, wall, ended, loss, r in iterations(
            args, student, rollout, 20000, rng,
            lambda: evaluate(ENV_ID, SB3Policy(model, venv.obs_rms), CURVE_SEEDS), t0):
        rows.append((it, steps, wall, ended, loss, r["falls"], r["cross_track_mean"],
                     r["v_err"]))
        print(f"iter {it}: data {len(xt):7d}  wall {wall:6.1f} s  rollout ended {ended:3d}  "
              f"loss {loss:.2e}  held-out ended {r['falls']}  mean |cross-track| "
              f"{r['cross_track_mean']:.4f} m  |v_err| {r['v_err']:.4f}", flush=True)
        model.save(os.path.join(args.out, "model.zip"))   # each iteration: a run cut short
        venv.save(os.path.join(args.out, "vecnormalize.pkl"))  # still leaves a policy
        np.savez_compressed(os.path.join(args.out, "data.npz"), X=xt.numpy(), Y=yt.numpy())
    wall = rows[-1][2]
    with open(os.path.join(args.out, "curve.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["iteration", "env_steps", "wall_s", "rollout_ended", "loss", "eval_ended",
                    "eval_cross_track_mean", "eval_v_err"])
        w.writerows(rows)
    result = evaluate(ENV_ID, SB3Policy(model, venv.obs_rms), list(range(100)))
    result.update(train_wall_s=wall, iterations=len(rows), env_steps=steps, args=vars(args))
    with open(os.path.join(args.out, "result.json"), "w") as f:
        json.dump(result, f, indent=1)
    print(json.dumps({k: v for k, v in result.items() if k not in ("seeds", "args")}, indent=1))
    if args.figure:
        plot_curve(rows, args.figure, result)


def plot_curve(rows, path, result):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = np.array(rows, dtype=float)
    fig, ax = plt.subplots(1, 2, figsize=(9.5, 3.4))
    ax[0].plot(a[:, 1], a[:, 6], "o-", ms=3, color="C0", label="mean |cross-track| (m)")
    ax[0].plot(a[:, 1], a[:, 7], "s-", ms=3, color="C1", label="|v_err| last 5 s (m/s)")
    ax[0].axhline(0.10, color="gray", lw=0.8, ls="--", label="target (0.10 m)")
    ax[0].axhline(0.025, color="C0", lw=0.8, ls=":", label="the MPC's cross-track (0.025 m)")
    ax[0].set(xlabel="environment steps of data", ylabel="20 held-out episodes",
              yscale="log", title=f"{result['env']}, DAgger of the path MPC")
    ax[0].legend(fontsize=7)
    ax[1].plot(a[:, 2], a[:, 5], "o-", ms=3,
               label=f"held-out episodes ended (of {len(CURVE_SEEDS)})")
    ax[1].plot(a[:, 2], a[:, 3], "s-", ms=3, label="ended in the iteration's rollouts")
    ax[1].set(xlabel="training wall time (s)", ylabel="episodes ended (fall or off the path)")
    ax[1].legend(fontsize=7)
    fig.suptitle(f"held-out, 100 seeded episodes: {result['episodes'] - result['falls']} "
                 f"without a fall or leaving the path, mean |cross-track| "
                 f"{result['cross_track_mean']:.3f} m", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
