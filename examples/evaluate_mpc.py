"""Scenario B of issue 11: the MPC as a privileged-expert policy on `unicycle/Ride-v0`.

    python examples/evaluate_mpc.py [--episodes 100] [--out docs/figures/mpc_ride_result.json]

Episode i is `gymnasium.make("unicycle/Ride-v0").reset(seed=i)` (the seeds of
examples/train_ppo.py's evaluation). The MPC reads the env's full state and command
(`MPC.policy(env)`); PATTERN 2 (the paper's gains, eqs. (21)-(23)) runs on the same
episodes through the same adapter idea. Per episode: a fall, and over the last 5 s the
mean |heading_err| and |v_err| from the observation. Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")


def run_episode(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    errs, fell, steps = [], False, 0
    while True:
        obs, _, term, trunc, _ = env.step(policy(obs))
        steps += 1
        if steps > 500:                     # the last 5 s of the 10 s episode
            errs.append((abs(obs[11]), abs(obs[12])))
        if term or trunc:
            fell = bool(term)
            break
    e = np.mean(errs, axis=0) if errs else (np.nan, np.nan)
    return {"seed": seed, "fell": fell, "steps": steps, "v_err": float(e[0]),
            "heading_err": float(e[1])}


class Pattern2Policy:
    """The paper's PATTERN 2 controller on the env's full state (time from its step count)."""

    def __init__(self, env):
        import unicycle
        self.ctrl, self.sim = unicycle.Pattern2(), env.unwrapped.sim

    def __call__(self, obs):
        x = self.sim.batch.state[0]
        t = float(self.sim.steps[0]) * self.sim.control_dt
        u = self.ctrl(t, x[:11], x[11:])
        return np.clip(u, -self.sim.torque_limit, self.sim.torque_limit).astype(np.float32)


def summarize(rows):
    ok = [r for r in rows if not r["fell"]]
    h = float(np.mean([r["heading_err"] for r in ok])) if ok else None
    v = float(np.mean([r["v_err"] for r in ok])) if ok else None
    return {"episodes": len(rows), "no_fall": len(ok),
            "mean_abs_heading_error": h, "mean_abs_speed_error": v,
            "tracked": sum(r["heading_err"] <= 0.05 and r["v_err"] <= 0.05 for r in ok)}


def main(argv=None):
    import gymnasium as gym

    import unicycle

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--out", default=None, help="JSON file for the results")
    ap.add_argument("--skip-pattern2", action="store_true")
    args = ap.parse_args(argv)

    env = gym.make("unicycle/Ride-v0")
    mpc = unicycle.MPC(0.0, 0.0)
    policy = mpc.policy(env)
    t0 = time.perf_counter()
    rows = []
    for i in range(args.episodes):
        rows.append(run_episode(env, policy, i))
        r = rows[-1]
        print(f"episode {i}: fell={r['fell']} |heading_err| {r['heading_err']:.4f} "
              f"|v_err| {r['v_err']:.4f}", flush=True)
    wall = time.perf_counter() - t0
    times = np.array(mpc.solve_times) * 1e3
    result = {"mpc": summarize(rows), "mpc_episodes": rows, "wall_s": wall,
              "solve_ms": {"median": float(np.median(times)),
                           "p90": float(np.percentile(times, 90)),
                           "p99": float(np.percentile(times, 99)), "max": float(times.max()),
                           "within_10ms": float(np.mean(times <= 10.0)), "calls": int(len(times))}}
    if not args.skip_pattern2:
        rows2 = [run_episode(env, Pattern2Policy(env), i) for i in range(args.episodes)]
        result["pattern2"] = summarize(rows2)
    # docs/rl.md, docs/figures/rl_ride_result.json: PPO, 4 M steps, the same 100 seeds
    # (its errors are over the second half of each episode, as here)
    result["ppo_docs_rl"] = {"episodes": 100, "no_fall": 100, "mean_abs_speed_error": 0.23,
                             "mean_abs_heading_error": 0.41}
    print(f"{'policy':<12}{'no fall':>10}{'|heading err|':>16}{'|v err|':>10}{'both <= 0.05':>14}")
    for name in ("mpc", "pattern2", "ppo_docs_rl"):
        s = result.get(name)
        if s is None:
            continue
        h, v = s["mean_abs_heading_error"], s["mean_abs_speed_error"]
        print(f"{name:<12}{s['no_fall']:>6}/{s['episodes']:<3}"
              f"{'-' if h is None else f'{h:.3f}':>16}{'-' if v is None else f'{v:.3f}':>10}"
              f"{s.get('tracked', '-')!s:>14}")
    print("MPC solve ms:", {k: round(v, 2) for k, v in result["solve_ms"].items()})
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    return result


if __name__ == "__main__":
    main()
