"""Train Balance-v1 or Ride-v1 from scratch with SHAC through the exact step gradients.

    python examples/train_ride_shac.py --env unicycle/Ride-v1 --actor-lr 5e-3 --gamma 0.995 \
        --iters 900 --late-horizon 128 --late-from 700 --eval-every-iters 50 --select \
        --max-seconds 590 --out runs/ride_shac
    python examples/train_ride_shac.py --env unicycle/Balance-v1 --out runs/balance_shac

No expert, no imitation data: the learner (`unicycle.learn.shac.SHAC`) reads the env's own
observation and outputs the env's normalized actions; the reward it differentiates is the
env's (`unicycle.learn.task`, equal to the C reward to rounding). Every --eval-every seconds of
training (or every --eval-every-iters iterations) the current policy is scored on 20 held-out
seeded episodes (seeds 1000..1019: the learning curve; not counted as training time); training
stops at --max-seconds or --iters, or with --stop-at at the first evaluation on 32 other
held-out seeds (20000..20031, disjoint from every test seed) that meets it; --select keeps the
policy that scored best on those seeds. At the end it is scored
on seeds 0..99 (examples/evaluate.py's) and written as <out>/model.zip + vecnormalize.pkl
(stable_baselines3.PPO.load), <out>/curve.csv and <out>/result.json.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import os
import time

from unicycle.learn.evaluate import evaluate

CURVE_SEEDS = list(range(1000, 1020))
#: held-out seeds of the checkpoint choice (--select): disjoint from seeds 0..99 and from the
#: 1000 seeds 1000..1999 that docs/rl.md scores on, so nothing is chosen on a test seed
SELECT_SEEDS = list(range(20000, 20032))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="unicycle/Ride-v1")
    ap.add_argument("--envs", type=int, default=64, help="envs in the batch")
    ap.add_argument("--horizon", type=int, default=32)
    ap.add_argument("--iters", type=int, default=2000)
    ap.add_argument("--decay-iters", type=int, default=None,
                    help="iterations over which the learning rates decay (default: --iters)")
    ap.add_argument("--max-seconds", type=float, default=540.0)
    ap.add_argument("--eval-every", type=float, default=30.0, help="seconds of training")
    ap.add_argument("--eval-every-iters", type=int, default=None,
                    help="evaluate every this many iterations instead (deterministic points)")
    ap.add_argument("--late-horizon", type=int, default=None,
                    help="the window length from --late-from iterations on")
    ap.add_argument("--late-from", type=int, default=0)
    ap.add_argument("--select", action="store_true",
                    help="keep the policy of the evaluation point that scores best on the "
                         "held-out SELECT_SEEDS (falls, then |v_err| + |heading_err|)")
    ap.add_argument("--actor-lr", type=float, default=2e-3)
    ap.add_argument("--critic-lr", type=float, default=2e-3)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--net", type=int, nargs="+", default=[64, 64])
    ap.add_argument("--noise", type=float, default=0.0, help="action noise while training")
    ap.add_argument("--grad-clip", type=float, default=1.0)
    ap.add_argument("--critic-epochs", type=int, default=8)
    ap.add_argument("--zero-past-caps", action="store_true",
                    help="Ride's capped terms without slope past the caps (the plain gradient)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stop-at", type=float, default=None,
                    help="stop when the evaluation on SELECT_SEEDS has no fall and, for Ride, "
                         "both errors at most this")
    ap.add_argument("--out", default="runs/ride_shac")
    args = ap.parse_args(argv)

    import torch

    from unicycle.learn.shac import SHAC, SHACConfig, export_sb3
    from unicycle.learn.sim import DiffEnv

    torch.set_num_threads(1)
    os.makedirs(args.out, exist_ok=True)
    task = "ride" if "Ride" in args.env else "balance"
    env = DiffEnv(args.envs, task=task, seed=args.seed)
    cfg = SHACConfig(horizon=args.horizon, gamma=args.gamma, actor_lr=args.actor_lr,
                     critic_lr=args.critic_lr, net=tuple(args.net), action_noise=args.noise,
                     grad_clip=args.grad_clip, critic_epochs=args.critic_epochs,
                     through_caps=not args.zero_past_caps,
                     late_horizon=args.late_horizon or 0, late_from=args.late_from,
                     seed=args.seed)
    learner = SHAC(env, cfg, total_iters=args.decay_iters or args.iters)
    rows, train_s = [], 0.0
    next_eval = 0.0

    def score():
        r = evaluate(args.env, learner.policy(), CURVE_SEEDS)
        row = (learner.iters, learner.env_steps, round(train_s, 2), r["falls"],
               r.get("v_err", float("nan")), r.get("heading_err", float("nan")),
               r["mean_return"])
        rows.append(row)
        print(f"iter {row[0]:5d} steps {row[1]:9d} wall {row[2]:7.1f} s  held-out falls "
              f"{row[3]:2d}  |v_err| {row[4]:.4f}  |heading_err| {row[5]:.4f}  return "
              f"{row[6]:.1f}", flush=True)
        return r

    best = {"key": None}

    def select():
        """Score the current policy on SELECT_SEEDS; keep it if it is the best so far (with
        --select); returns that evaluation (None without --select or --stop-at)."""
        if not args.select and args.stop_at is None:
            return None
        r = evaluate(args.env, learner.policy(), SELECT_SEEDS)
        key = (r["falls"], r.get("v_err", 0.0) + r.get("heading_err", 0.0), -r["mean_return"])
        print(f"    select: falls {r['falls']} score {key[1]:.4f}", flush=True)
        if best["key"] is None or key < best["key"]:
            best.update(key=key, iters=learner.iters, wall_s=train_s,
                        state=copy.deepcopy((learner.actor.state_dict(),
                                             learner.critic.state_dict(),
                                             learner.norm.mean, learner.norm.var,
                                             learner.norm.count)))
        return r

    score()
    while learner.iters < args.iters and train_s < args.max_seconds:
        t0 = time.perf_counter()
        stats = learner.iteration()
        train_s += time.perf_counter() - t0
        if learner.iters % 50 == 0:
            print(f"  iter {learner.iters} {stats}", flush=True)
        due = (learner.iters % args.eval_every_iters == 0 if args.eval_every_iters
               else train_s >= next_eval + args.eval_every)
        if due:
            next_eval = train_s
            score()
            rs = select()
            if args.stop_at is not None and rs["falls"] == 0 and (
                    task == "balance" or max(rs["v_err"], rs["heading_err"]) <= args.stop_at):
                break
    if rows[-1][0] != learner.iters:
        score()
        select()
    if args.select:
        actor, critic, mean, var, count = best["state"]
        learner.actor.load_state_dict(actor)
        learner.critic.load_state_dict(critic)
        learner.norm.mean, learner.norm.var, learner.norm.count = mean, var, count
        print(f"selected the policy of iteration {best['iters']} ({best['wall_s']:.1f} s)")
    path, vn = export_sb3(learner, args.env, os.path.join(args.out, "model.zip"),
                          os.path.join(args.out, "vecnormalize.pkl"))
    with open(os.path.join(args.out, "curve.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["iteration", "env_steps", "wall_s", "eval_falls", "eval_v_err",
                    "eval_heading_err", "eval_return"])
        w.writerows(rows)
    result = evaluate(args.env, learner.policy(), list(range(100)))
    result.update(train_wall_s=train_s, iterations=learner.iters, env_steps=learner.env_steps,
                  args=vars(args))
    if args.select:
        result.update(selected_iteration=best["iters"], selected_wall_s=best["wall_s"],
                      selected_score=list(best["key"]))
    with open(os.path.join(args.out, "result.json"), "w") as f:
        json.dump(result, f, indent=1)
    print(json.dumps({k: v for k, v in result.items() if k != "seeds"}, indent=1))


if __name__ == "__main__":
    main()
