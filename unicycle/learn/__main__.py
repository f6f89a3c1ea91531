"""python -m unicycle.learn train --env ID --algo shac|apg|ppo --seed K --max-seconds S --out DIR

Trains a policy on the functional JAX env (unicycle.learn.jax_shac: SHAC, or APG without its
critic; unicycle.learn.jax_ppo: PPO) for a schedule of `--iterations` (each `--envs` envs x
the window's steps: `--horizon`, SHAC's and APG's `--late-horizon` from `--late-from` on), and
writes DIR/policy.zip with DIR/policy.vecnormalize.pkl beside it (Stable-Baselines3's
`PPO.load`, scored by examples/evaluate.py), DIR/curve.csv and DIR/result.json. A progress
bar shows the iteration, env-steps/s and the held-out score (`--eval-every` iterations: the
mean return and the fraction of `--eval-episodes` fresh episodes without a fall, from keys
the training never draws, under the training's conditions). Robust training, inside the
compiled rollout (unicycle.learn.robust): `--delay D` (each episode's action delay drawn in
0..D control steps), `--obs-noise SIGMA`, `--randomize F` (the parameters scaled by
U(1-F, 1+F) per env at each reset), `--push-prob P --push-scale S` (roll and pitch rate
kicks of N(0, S^2) rad/s with probability P per step). `--env-kwargs JSON`: a JSON object
of the env's options, passed to the functional env (`unicycle.jax.make(env_id, **options)`,
as `gymnasium.make` takes them) for the training and its held-out evaluation, and recorded
in result.json; e.g. `--env-kwargs '{"task_kwargs": {"speed_scale": 0.5}}'` trains on a
reward whose speed term saturates at 0.5 m/s (the policy is still scored by
examples/evaluate.py on the env as registered). `--snapshot-every K` writes the policy every
K iterations (DIR/snapshots/, listed in DIR/snapshots.csv with the run's seconds then, the
snapshots' own writing not counted, nor in the guard or result.json): what
benchmarks/time_to_solve.py scores. `--max-seconds` is only a guard:
when it stops a run before its schedule ends, the run says so on stderr and in result.json
("partial": true) and exits 3, unless `--allow-partial` (then 0).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import sys
import time

ALGOS = ("shac", "apg", "ppo")


def _json_object(text):
    """--env-kwargs: a JSON object (argparse names the flag in its error)"""
    try:
        value = json.loads(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r} ({e})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got "
                                         f"{type(value).__name__} {text!r}")
    return value


def _parser():
    ap = argparse.ArgumentParser(prog="python -m unicycle.learn", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train a policy (see the module's help)")
    t.add_argument("--env", default="unicycle/Balance-v1")
    t.add_argument("--env-kwargs", type=_json_object, default={}, metavar="JSON",
                   help="a JSON object of the env's options (unicycle.jax.make's, e.g. "
                        "'{\"task_kwargs\": {\"speed_scale\": 0.5}}'), for the training "
                        "and its held-out evaluation")
    t.add_argument("--algo", choices=ALGOS, default="shac")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--max-seconds", type=float, default=None,
                   help="a guard on wall time; the schedule is --iterations")
    t.add_argument("--out", required=True)
    t.add_argument("--iterations", type=int, default=200)
    t.add_argument("--envs", type=int, default=64)
    t.add_argument("--horizon", type=int, default=32)
    t.add_argument("--late-horizon", type=int, default=0,
                   help="SHAC/APG: this window from iteration --late-from on (0: none)")
    t.add_argument("--late-from", type=int, default=0)
    t.add_argument("--actor-lr", type=float, default=None, help="default SHACConfig's")
    t.add_argument("--critic-lr", type=float, default=None, help="default SHACConfig's")
    t.add_argument("--gamma", type=float, default=None, help="default SHACConfig's")
    t.add_argument("--critic-epochs", type=int, default=None, help="default SHACConfig's")
    t.add_argument("--critic-minibatches", type=int, default=None,
                   help="default SHACConfig's")
    t.add_argument("--lr", type=float, default=None, help="PPO: default PPOConfig's")
    t.add_argument("--epochs", type=int, default=None, help="PPO: default PPOConfig's")
    t.add_argument("--minibatches", type=int, default=None, help="PPO: default PPOConfig's")
    t.add_argument("--critic-batch", type=int, default=None,
                   help="SHAC: samples per critic minibatch (default: the window's samples "
                        "over --critic-minibatches)")
    t.add_argument("--delay", type=int, default=0,
                   help="robust: each episode's action delay drawn uniformly in 0..D steps")
    t.add_argument("--obs-noise", type=float, default=0.0,
                   help="robust: N(0, SIGMA^2) on every observation component")
    t.add_argument("--randomize", type=float, default=0.0,
                   help="robust: parameters scaled by U(1-F, 1+F) per env at each reset")
    t.add_argument("--push-prob", type=float, default=0.0,
                   help="robust: probability per env and step of a push")
    t.add_argument("--push-scale", type=float, default=0.0,
                   help="robust: a push's std on the roll and pitch rates, rad/s")
    t.add_argument("--eval-every", type=int, default=20)
    t.add_argument("--snapshot-every", type=int, default=0, metavar="K",
                   help="every K iterations the policy as it is, DIR/snapshots/"
                        "iteration_NNNNN.zip (+ .vecnormalize.pkl), listed in "
                        "DIR/snapshots.csv with the run's seconds without the snapshots' "
                        "own (0: none)")
    t.add_argument("--eval-episodes", type=int, default=100)
    t.add_argument("--compile-cache", default=None, metavar="DIR",
                   help="JAX's persistent compilation cache here: a run that compiled the "
                        "same functions before skips their compilation")
    t.add_argument("--allow-partial", action="store_true")
    t.add_argument("--no-progress", action="store_true")
    return ap


def build_learner(a, robust):
    """the learner of the parsed train arguments `a` (JaxSHAC or JaxPPO, on `a.env` with the
    options `a.env_kwargs`) and its module's export_sb3"""
    if a.algo == "ppo":
        from .jax_ppo import JaxPPO, PPOConfig, export_sb3
        over = {k: getattr(a, k) for k in ("gamma", "lr", "epochs", "minibatches")
                if getattr(a, k) is not None}
        learner = JaxPPO(a.env, n=a.envs, config=PPOConfig(seed=a.seed, horizon=a.horizon,
                                                           **over),
                         total_iters=a.iterations, robust=robust, **a.env_kwargs)
    else:
        from .jax_shac import JaxSHAC, SHACConfig, export_sb3
        over = {k: getattr(a, k) for k in ("actor_lr", "critic_lr", "gamma", "critic_epochs",
                                           "critic_minibatches") if getattr(a, k) is not None}
        cfg = SHACConfig(seed=a.seed, horizon=a.horizon, late_horizon=a.late_horizon,
                         late_from=a.late_from, **over)
        learner = JaxSHAC(a.env, n=a.envs, config=cfg, total_iters=a.iterations,
                          critic=a.algo == "shac", critic_batch=a.critic_batch,
                          robust=robust, **a.env_kwargs)
    return learner, export_sb3


def train(a):
    for name in ("iterations", "envs", "horizon", "eval_every", "eval_episodes"):
        if getattr(a, name) < 1:
            print(f"train: --{name.replace('_', '-')}: expected an int >= 1, got "
                  f"{getattr(a, name)}", file=sys.stderr)
            return 2
    if a.snapshot_every < 0:
        print(f"train: --snapshot-every: expected an int >= 0, got {a.snapshot_every}",
              file=sys.stderr)
        return 2
    from .robust import RobustOptions
    try:
        robust = RobustOptions(delay=a.delay, obs_noise=a.obs_noise, randomize=a.randomize,
                               push_prob=a.push_prob, push_scale=a.push_scale)
    except ValueError as e:
        name, rest = str(e).split(":", 1)
        print(f"train: --{name.replace('_', '-')}:{rest}", file=sys.stderr)
        return 2
    import jax

    jax.config.update("jax_enable_x64", True)
    if a.compile_cache:
        jax.config.update("jax_compilation_cache_dir", a.compile_cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    if a.env_kwargs:
        from .. import jax as uj
        for flag, kwargs in (("--env", {}), ("--env-kwargs", a.env_kwargs)):
            try:
                uj.make(a.env, **kwargs)
            except (TypeError, ValueError) as e:
                print(f"train: {flag}: {e}", file=sys.stderr)
                return 2
    os.makedirs(a.out, exist_ok=True)
    t0 = time.perf_counter()
    learner, export_sb3 = build_learner(a, robust)
    held_out = jax.random.fold_in(jax.random.PRNGKey(a.seed), 0x5EED)  # never a training key
    ts = learner.init(a.seed)
    try:
        from tqdm import tqdm
        bar = None if a.no_progress else tqdm(total=a.iterations, unit="it", file=sys.stderr)
    except ImportError:
        bar = None
    rows, score, stopped, it, env_steps = [], (float("nan"), float("nan")), False, 0, 0
    snapshots, paused = [], 0.0  # paused: the seconds spent writing snapshots, not counted
    for it in range(1, a.iterations + 1):
        if a.max_seconds is not None and time.perf_counter() - t0 - paused > a.max_seconds:
            stopped, it = True, it - 1
            break
        h = learner.window(it)
        ts, stats = learner.iteration_for(h)(ts)
        env_steps += a.envs * h
        if it % a.eval_every == 0 or it == a.iterations:
            score = learner.evaluate(ts, held_out, n=a.eval_episodes)
        seconds = time.perf_counter() - t0 - paused
        if a.snapshot_every and it % a.snapshot_every == 0:
            jax.block_until_ready(ts)
            seconds, start = time.perf_counter() - t0 - paused, time.perf_counter()
            path = os.path.join(a.out, "snapshots", f"iteration_{it:05d}.zip")
            os.makedirs(os.path.dirname(path), exist_ok=True)
            export_sb3(learner, ts, a.env, path)
            snapshots.append({"iteration": it, "env_steps": env_steps,
                              "seconds": round(seconds, 3), "policy": path})
            paused += time.perf_counter() - start
        rows.append({"iteration": it, "env_steps": env_steps, "seconds": round(seconds, 3),
                     "mean_reward": float(stats["mean_reward"]), "falls": int(stats["falls"]),
                     "eval_return": score[0], "eval_no_fall": score[1]})
        if bar is not None:
            bar.update(1)
            bar.set_postfix({"env-steps/s": f"{env_steps / seconds:,.0f}",
                             "held-out": f"{score[0]:.1f} ({score[1]:.0%} up)"})
    if bar is not None:
        bar.close()
    if not rows or rows[-1]["iteration"] % a.eval_every:
        score = learner.evaluate(ts, held_out, n=a.eval_episodes)
    policy, vecnorm = export_sb3(learner, ts, a.env, os.path.join(a.out, "policy.zip"))
    with open(os.path.join(a.out, "curve.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["iteration"])
        w.writeheader()
        w.writerows(rows)
    if snapshots:
        with open(os.path.join(a.out, "snapshots.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(snapshots[0]))
            w.writeheader()
            w.writerows(snapshots)
    seconds = time.perf_counter() - t0 - paused
    result = {"env": a.env, "env_kwargs": a.env_kwargs, "algo": a.algo, "seed": a.seed,
              "iterations": it,
              "iterations_planned": a.iterations, "envs": a.envs, "horizon": a.horizon,
              "late_horizon": a.late_horizon, "late_from": a.late_from,
              "robust": dataclasses.asdict(robust),
              "env_steps": env_steps, "seconds": round(seconds, 3),
              "partial": stopped, "stopped_by": "max-seconds" if stopped else None,
              "eval_return": score[0], "eval_no_fall": score[1],
              "eval_episodes": a.eval_episodes, "policy": policy, "vecnormalize": vecnorm}
    with open(os.path.join(a.out, "result.json"), "w") as f:
        json.dump(result, f, indent=1)
    if stopped:
        print(f"train: --max-seconds {a.max_seconds:g} stopped the run at iteration {it} of "
              f"{a.iterations} (a partial policy was written; result.json says partial)",
              file=sys.stderr)
        return 0 if a.allow_partial else 3
    return 0


def main(argv=None):
    a = _parser().parse_args(argv)
    return train(a)


if __name__ == "__main__":
    sys.exit(main())
