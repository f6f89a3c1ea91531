"""Score policies under conditions they were not trained on: observation noise, parameter
randomization and a one-step action delay (each alone), on seeds 0..99.

    python examples/robustness.py examples/policies/ride_v1_shac.zip \
        examples/policies/ride_v1_dagger.zip --env unicycle/Ride-v1 --json robustness.json

Conditions: nominal; ``obs_noise=0.01`` (N(0, 0.01^2) on every observation component, in
its unit); ``randomize=0.05`` (masses, inertias, geometry, radius and frictions scaled by
U(0.95, 1.05) per env); a one-step delay (the action computed from the observation of step k
is applied at step k + 1; zero torque at the first step). Path-v1 adds the mean |cross-track|
(m) over the last 5 s of each episode and over the whole episode.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from unicycle.learn.evaluate import EXPERTS, SB3Policy, evaluate


class Delayed:
    """`policy` with its actions applied one control step late."""

    def __init__(self, policy):
        self.policy, self.prev = policy, None

    def __call__(self, obs, env):
        a = self.policy(obs, env)
        prev = np.zeros_like(a) if self.prev is None else self.prev
        self.prev = a
        return prev


CONDITIONS = {"nominal": {}, "obs_noise 0.01": {"obs_noise": 0.01},
              "randomize 0.05": {"randomize": 0.05}, "1-step delay": "delay"}


def load(name):
    return EXPERTS[name]() if name in EXPERTS else SB3Policy.load(name)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policies", nargs="+")
    ap.add_argument("--env", default="unicycle/Ride-v1")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    seeds = list(range(args.episodes))
    out = {}
    for name in args.policies:
        out[name] = {}
        for cond, kw in CONDITIONS.items():
            pol = load(name)
            if kw == "delay":
                r = evaluate(args.env, Delayed(pol), seeds)
            else:
                r = evaluate(args.env, pol, seeds, **kw)
            keep = {k: r[k] for k in ("falls", "mean_return", "v_err", "heading_err",
                                      "cross_track_mean", "cross_track_last5") if k in r}
            out[name][cond] = keep
            msg = f"{name:45s} {cond:15s} falls {r['falls']:3d}/{len(seeds)}"
            if "v_err" in r:
                msg += f"  |v_err| {r['v_err']:.4f}  |heading_err| {r['heading_err']:.4f}"
            if "cross_track_last5" in r:   # Path: |lateral error| (m), last 5 s and episode
                msg += (f"  |cross-track| last 5 s {r['cross_track_last5']:.4f} "
                        f"(episode {r['cross_track_mean']:.4f})")
            print(msg + f"  return {r['mean_return']:.1f}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
