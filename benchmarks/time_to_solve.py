"""Time-to-solve Ride-v1 from scratch (not a test): how long the training command takes
until its policy first meets Ride-v1's targets on the held-out seeds, in seconds and in the
engine's own units.

    python -m benchmarks.time_to_solve [--seeds 0 1 2] [--snapshot-every 25]
                                       [--out runs/time-to-solve] [--json PATH]
                                       [--train-args '--late-from 300']

First the engine: `Batch(4096, threads=2).step`'s env-steps per second (medians of rounds of
10 steps), and from it the budget, the time this machine's engine takes for 2.5e8
env-steps. Then, per seed, docs/rl.md's Ride-v1 SHAC command (`python -m unicycle.learn
train`, nominal model) with `--snapshot-every K`: the policy every K iterations, and the
run's clock then (from before the learner is built, so the compilations count; the
snapshots' own writing does not; Python's and JAX's imports before it are not on that clock
and are reported apart). The snapshots are scored afterwards, off the clock, with
`unicycle.learn.evaluate` on seeds 0..99 (which the training never draws), coarse to fine:
every fourth snapshot until one meets the targets, then the ones between the last that did
not and it. The targets: at least 95 of 100 episodes without a fall, last-5-s mean |v_err|
<= 0.05 m/s and |heading_err| <= 0.05 rad. Time-to-solve is the clock of the first snapshot
found meeting them (a snapshot before an earlier coarse one that failed is not scored, so
an earlier solve that did not last is not looked for); the ratio is that time over the
budget (the target: <= 60 s on the quiet 2-core AVX-512 machine, and <= 1 budget).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

COMMAND = ["--env", "unicycle/Ride-v1", "--algo", "shac", "--iterations", "600", "--envs",
           "256", "--actor-lr", "5e-3", "--gamma", "0.995", "--late-horizon", "128",
           "--late-from", "450", "--critic-epochs", "4", "--critic-batch", "2048"]
TARGETS = {"no_fall": 95, "v_err": 0.05, "heading_err": 0.05}
BUDGET_STEPS = 2.5e8


def engine_rate(threads, rounds=7):
    """Batch(4096, threads).step's env-steps/s: the median of `rounds` rounds of 10 steps"""
    import unicycle

    b = unicycle.Batch(4096, dt=0.01, threads=threads)
    u0 = np.zeros((4096, b.nu))
    rates = []
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(10):
            b.step(u0)
        rates.append(10 * 4096 / (time.perf_counter() - t))
        b.reset()
    return statistics.median(rates)


def score(path):
    from unicycle.learn import evaluate as ev

    r = ev.evaluate("unicycle/Ride-v1", ev.SB3Policy.load(path), list(range(100)))
    r = {"no_fall": 100 - r["falls"], "v_err": r["v_err"], "heading_err": r["heading_err"],
         "return": r["mean_return"]}
    r["meets"] = (r["no_fall"] >= TARGETS["no_fall"] and r["v_err"] <= TARGETS["v_err"]
                  and r["heading_err"] <= TARGETS["heading_err"])
    return r


def first_solved(snapshots, scores):
    """the first snapshot meeting the targets by a coarse-to-fine scan (every fourth, then
    the ones between); scores: a dict iteration -> score, filled"""
    def meets(k):
        it = snapshots[k]["iteration"]
        if it not in scores:
            scores[it] = score(snapshots[k]["policy"])
            print(f"  iteration {it}: {scores[it]}", flush=True)
        return scores[it]["meets"]
    coarse = list(range(3, len(snapshots), 4))
    if not coarse or coarse[-1] != len(snapshots) - 1:
        coarse.append(len(snapshots) - 1)
    prev = -1
    for k in coarse:
        if meets(k):
            for j in range(prev + 1, k):
                if meets(j):
                    return snapshots[j]
            return snapshots[k]
        prev = k
    return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--snapshot-every", type=int, default=25)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default="runs/time-to-solve")
    ap.add_argument("--json", default=None, help="write the results here")
    ap.add_argument("--train-args", default="", metavar="ARGS",
                    help="flags after the command's, which override them (e.g. "
                         "'--late-from 300')")
    a = ap.parse_args(argv)
    from .__main__ import machine

    info = machine()
    rate = engine_rate(a.threads)
    budget = BUDGET_STEPS / rate
    print(f"{info['cpu']}, {info['cores']} cores, {info['simd']}; load "
          f"{os.getloadavg()[0]:.1f}; engine Batch(4096, threads={a.threads}).step "
          f"{rate:,.0f} env-steps/s: the budget (2.5e8 env-steps) is {budget:.1f} s", flush=True)
    runs = []
    for seed in a.seeds:
        out = os.path.join(a.out, f"seed{seed}")
        cmd = [sys.executable, "-m", "unicycle.learn", "train", *COMMAND, "--seed", str(seed),
               "--eval-every", "600", "--snapshot-every", str(a.snapshot_every),
               "--no-progress", "--out", out, *a.train_args.split()]
        load = os.getloadavg()[0]
        t = time.perf_counter()
        subprocess.run(cmd, check=True)
        wall = time.perf_counter() - t
        with open(os.path.join(out, "snapshots.csv")) as f:
            snaps = [dict(r, iteration=int(r["iteration"]), seconds=float(r["seconds"]))
                     for r in csv.DictReader(f)]
        with open(os.path.join(out, "result.json")) as f:
            clock = json.load(f)["seconds"]
        print(f"seed {seed}: trained in {wall:.1f} s of wall ({clock:.1f} s on the run's "
              f"clock), load {load:.1f} at its start; scoring the snapshots", flush=True)
        scores = {}
        hit = first_solved(snaps, scores)
        run = {"seed": seed, "wall": round(wall, 1), "clock": clock,
               "outside_clock": round(wall - clock, 1), "load_at_start": round(load, 2),
               "scores": {str(k): v for k, v in sorted(scores.items())}}
        if hit is None:
            run.update(solved=False)
            print(f"seed {seed}: not solved within the schedule", flush=True)
        else:
            s = scores[hit["iteration"]]
            run.update(solved=True, iteration=hit["iteration"], env_steps=int(hit["env_steps"]),
                       seconds=hit["seconds"], budgets=round(hit["seconds"] / budget, 3),
                       score=s)
            print(f"seed {seed}: solved at iteration {hit['iteration']} "
                  f"({int(hit['env_steps']) / 1e6:.2f} M env-steps), {hit['seconds']:.1f} s on "
                  f"the run's clock = {hit['seconds'] / budget:.2f} budgets: {s}", flush=True)
        runs.append(run)
    solved = [r["seconds"] for r in runs if r["solved"]]
    if solved:
        print(f"time-to-solve over {len(solved)} of {len(runs)} seeds: {min(solved):.1f} .. "
              f"{max(solved):.1f} s (median {statistics.median(solved):.1f}), "
              f"{min(solved) / budget:.2f} .. {max(solved) / budget:.2f} budgets")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"machine": info, "engine_env_steps_per_s": rate,
                       "budget_seconds": budget, "targets": TARGETS,
                       "command": COMMAND + a.train_args.split(),
                       "snapshot_every": a.snapshot_every, "runs": runs}, f, indent=1)


if __name__ == "__main__":
    main()
