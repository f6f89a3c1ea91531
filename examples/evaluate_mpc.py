"""The MPC as a privileged-expert policy on `unicycle/Ride-v0` (docs/motion.md).

    python examples/evaluate_mpc.py [--episodes 100] [--out docs/figures/mpc_ride_result.json]
    # or in parts on several cores, then merged:
    python examples/evaluate_mpc.py --start 0 --episodes 50 --out a.json
    python examples/evaluate_mpc.py --start 50 --episodes 50 --out b.json
    python examples/evaluate_mpc.py --merge a.json b.json --out docs/figures/mpc_ride_result.json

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


def run_episode(env, policy, seed, last=500):
    obs, _ = env.reset(seed=seed)
    errs, fell, steps = [], False, 0
    while True:
        obs, _, term, trunc, _ = env.step(policy(obs))
        steps += 1
        if steps > last:                    # the last 5 s of the 10 s episode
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
    ap.add_argument("--start", type=int, default=0, help="first seed")
    ap.add_argument("--skip-pattern2", action="store_true")
    ap.add_argument("--merge", nargs="+", help="merge the JSON files of runs over parts")
    ap.add_argument("--max-episode-steps", type=int, default=1000, help="(a smoke test)")
    args = ap.parse_args(argv)
    if args.merge:
        return report(merge(args.merge), args.out)

    env = gym.make("unicycle/Ride-v0", max_episode_steps=args.max_episode_steps)
    last = args.max_episode_steps - 500
    mpc = unicycle.MPC(0.0, 0.0)
    policy = mpc.policy(env)
    t0 = time.perf_counter()
    rows = []
    for i in range(args.start, args.start + args.episodes):
        rows.append(run_episode(env, policy, i, last))
        r = rows[-1]
        print(f"episode {i}: fell={r['fell']} |heading_err| {r['heading_err']:.4f} "
              f"|v_err| {r['v_err']:.4f}", flush=True)
    wall = time.perf_counter() - t0
    result = {"mpc_episodes": rows, "wall_s": wall,
              "solve_ms_wall": 1e3 * np.array(mpc.solve_times),
              "solve_ms_cpu": 1e3 * np.array(mpc.solve_cpu_times)}
    if not args.skip_pattern2:
        result["pattern2_episodes"] = [run_episode(env, Pattern2Policy(env), i, last)
                                       for i in range(args.start, args.start + args.episodes)]
    return report(finish(result), args.out)


def distribution(ms):
    ms = np.asarray(ms)
    return {"median": float(np.median(ms)), "p90": float(np.percentile(ms, 90)),
            "p99": float(np.percentile(ms, 99)), "max": float(ms.max()),
            "within_10ms": float(np.mean(ms <= 10.0)), "calls": int(len(ms))}


def finish(result):
    result["mpc"] = summarize(result["mpc_episodes"])
    if result.get("pattern2_episodes"):
        result["pattern2"] = summarize(result["pattern2_episodes"])
    for key in ("solve_ms_wall", "solve_ms_cpu"):
        if not isinstance(result[key], dict):
            result[key] = distribution(result[key])
    # docs/rl.md, docs/figures/rl_ride_result.json: PPO, 4 M steps, the same 100 seeds
    # (its errors are over the second half of each episode, as here)
    result["ppo_docs_rl"] = {"episodes": 100, "no_fall": 98, "mean_abs_speed_error": 0.23,
                             "mean_abs_heading_error": 0.41}
    return result


def merge(paths):
    parts = [json.load(open(p)) for p in paths]
    out = {"mpc_episodes": [r for p in parts for r in p["mpc_episodes"]],
           "pattern2_episodes": [r for p in parts for r in p.get("pattern2_episodes", [])],
           "wall_s": sum(p["wall_s"] for p in parts)}
    for key in ("solve_ms_wall", "solve_ms_cpu"):
        # the parts' distributions weighted by their calls (medians and tails approximate)
        calls = np.array([p[key]["calls"] for p in parts], float)
        out[key] = {k: float(np.average([p[key][k] for p in parts], weights=calls))
                    for k in ("median", "p90", "p99", "within_10ms")}
        out[key]["max"] = max(p[key]["max"] for p in parts)
        out[key]["calls"] = int(calls.sum())
    return finish(out)


def report(result, out=None):
    print(f"{'policy':<12}{'no fall':>10}{'|heading err|':>16}{'|v err|':>10}{'both <= 0.05':>14}")
    for name in ("mpc", "pattern2", "ppo_docs_rl"):
        s = result.get(name)
        if s is None:
            continue
        h, v = s["mean_abs_heading_error"], s["mean_abs_speed_error"]
        print(f"{name:<12}{s['no_fall']:>6}/{s['episodes']:<3}"
              f"{'-' if h is None else f'{h:.3f}':>16}{'-' if v is None else f'{v:.3f}':>10}"
              f"{s.get('tracked', '-')!s:>14}")
    for key in ("solve_ms_wall", "solve_ms_cpu"):
        print(f"MPC {key}:", {k: round(v, 3) for k, v in result[key].items()})
    if out:
        with open(out, "w") as f:
            json.dump(result, f, indent=1)
    return result


if __name__ == "__main__":
    main()
