"""Evaluate a policy on N seeded episodes of a registered unicycle id.

    python examples/evaluate.py examples/policies/ride_v1_dagger.zip --env unicycle/Ride-v1
    python examples/evaluate.py ride-lqr --env unicycle/Ride-v1 --episodes 100
    python -m unicycle.learn.evaluate pattern2 --env unicycle/Balance-v1

(examples/evaluate.py is this module's `main`.)

POLICY is a Stable-Baselines3 zip (`<name>.vecnormalize.pkl` or `vecnormalize.pkl` beside
`<name>.zip`, or --vecnormalize, gives the observation normalization it was trained with; --algo
names its class) or a built-in
expert: pattern2 (the paper's controller), lqr (`unicycle.linearize.lqr_controller`: rides at
1 m/s, heading free), ride-lqr (`unicycle.tracking.RideLQR`), mpc (`unicycle.MPC`, one per env).
Experts that read the full state (pattern2, lqr, mpc: docs/motion.md) are privileged: a real
robot's sensors do not give them everything they read. Episode i uses seed seeds[i] (default
0..N-1): the episode of
`gymnasium.make(id).reset(seed=seeds[i])`, run side by side in the native vector env.

Prints: episodes without a fall; mean |v_err| (m/s) and mean |heading_err| (rad) over the last
5 s of each episode (Ride; the noiseless values, from the state; an episode that fell counts
with the last 5 s before its fall), averaged over the episodes, and the same over the episodes
that did not fall; mean return; the policy's time
per step; the seed list; Path: the mean |cross-track| over each episode and over its last
5 s, averaged over the episodes. --json writes the same numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from .. import MPC, Pattern2

#: the tracking window: the last 5 s = 500 control steps of 10 ms
LAST_STEPS = 500


class SB3Policy:
    """A Stable-Baselines3 model (deterministic actions) behind the observation normalization
    it was trained with (`obs_rms`, a RunningMeanStd, or None)."""

    def __init__(self, model, obs_rms=None, clip_obs=10.0):
        self.model, self.obs_rms, self.clip_obs = model, obs_rms, clip_obs

    @classmethod
    def load(cls, path, algo="PPO", vecnormalize=None):
        import pickle

        import stable_baselines3

        model = getattr(stable_baselines3, algo).load(path, device="cpu")
        if vecnormalize is None:  # <name>.vecnormalize.pkl beside <name>.zip, else vecnormalize.pkl
            vecnormalize = path[:-4] + ".vecnormalize.pkl" if path.endswith(".zip") else path
            if not os.path.exists(vecnormalize):
                vecnormalize = os.path.join(os.path.dirname(path), "vecnormalize.pkl")
        obs_rms = clip = None
        if os.path.exists(vecnormalize):
            with open(vecnormalize, "rb") as f:
                vn = pickle.load(f)
            obs_rms, clip = vn.obs_rms, vn.clip_obs
        return cls(model, obs_rms, clip or 10.0)

    def check(self, env_id, env):
        """A ValueError naming both sides when the policy was trained on other spaces (e.g.
        a Balance policy, 10 observations, on a Ride id, 13), instead of NumPy's broadcast
        error from the first step."""
        for what, mine, theirs in (("observation", self.model.observation_space,
                                    env.single_observation_space),
                                   ("action", self.model.action_space, env.single_action_space)):
            if mine.shape != theirs.shape:
                raise ValueError(f"policy: trained on {what}s of shape {mine.shape}, but {env_id} "
                                 f"(with its options) has {theirs.shape}: evaluate it on the id "
                                 f"it was trained on (its actuation and task)")

    def __call__(self, obs, env=None):
        if self.obs_rms is not None:
            obs = np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + 1e-8),
                          -self.clip_obs, self.clip_obs)
        action, _ = self.model.predict(obs.astype(np.float32), deterministic=True)
        if env is not None and not env.sim.normalized_actions and np.all(
                self.model.action_space.high == 1):  # a +-1 policy on a -v0 (N m) env
            action = action * env.sim.torque_limit
        return action


class StateExpert:
    """Controllers `(t, q, qd) -> torques (N m)` reading each env's full state (privileged),
    one per env, made at the first step of an episode by `make(v_cmd, alpha_cmd)` from the
    env's command (zeros for Balance)."""

    def __init__(self, make):
        self.make, self.controllers = make, None

    def __call__(self, obs, env):
        sim = env.sim
        pathed = sim.task_config.name == "Path"
        if self.controllers is None:
            self.controllers = [self.make(*sim.command[i], **(
                {"path": sim.task_config.paths[i]} if pathed else {})) for i in range(sim.n)]
            self.done = np.zeros(sim.n, dtype=bool)
        x, t = sim.batch.state, sim.batch.time
        nq = x.shape[1] // 2
        # an env that fell stays frozen (autoreset off) and its torques are ignored: the
        # controller is not asked again (the MPC refuses a start past its tilt bound)
        self.done |= np.asarray(sim.fallen(), dtype=bool)
        u = np.zeros((sim.n, len(sim.torque_limit)))
        for i, c in enumerate(self.controllers):
            if self.done[i]:
                continue
            if hasattr(c, "set_command"):     # commands that change during the episode
                c.set_command(*(float(v) for v in sim.command[i][:1 if pathed else 2]))
            u[i] = c(t[i], x[i, :nq], x[i, nq:])
        return u / sim.torque_limit if sim.normalized_actions else u


class ObsExpert:
    """A controller of the observation, `act(obs) -> torques (N m)`, batched."""

    def __init__(self, controller):
        self.controller = controller

    def __call__(self, obs, env):
        u = self.controller.act(obs)
        return u / env.sim.torque_limit if env.sim.normalized_actions else u


def _pattern2(v_cmd, alpha_cmd, path=None):
    return Pattern2()


_LQR = []  # the one lqr_controller (its design takes a while; it ignores the command)


def _lqr(v_cmd, alpha_cmd, path=None):
    if not _LQR:
        from ..linearize import lqr_controller

        _LQR.append(lqr_controller()[0])
    return _LQR[0]


def _mpc(v_cmd, alpha_cmd, path=None):
    if path is not None:     # Path-v1: the episode's path
        return MPC(path=path, speed=float(v_cmd), actuation="pattern2")
    return MPC(float(v_cmd), float(alpha_cmd), actuation="pattern2")


def _ride_lqr():
    from ..tracking import RideLQR

    return ObsExpert(RideLQR())


#: built-in experts: name -> a function of no arguments returning a policy (obs, env) -> actions
EXPERTS = {
    "pattern2": lambda: StateExpert(_pattern2),
    "lqr": lambda: StateExpert(_lqr),
    "ride-lqr": _ride_lqr,
    "mpc": lambda: StateExpert(_mpc),
}


def evaluate(env_id, policy, seeds, **env_kwargs):
    """Run len(seeds) episodes of `env_id` (options of its id, updated by env_kwargs) with
    `policy(obs, env) -> actions`; the numbers of the module docstring, as a dict."""
    import gymnasium
    from gymnasium.vector import AutoresetMode

    from ..envs import UnicycleVectorEnv  # (and the ids registered)

    spec = gymnasium.spec(env_id)
    opts = dict(spec.kwargs)
    opts.update(env_kwargs)
    n, steps = len(seeds), spec.max_episode_steps
    env = UnicycleVectorEnv(num_envs=n, autoreset_mode=AutoresetMode.DISABLED,
                            max_episode_steps=steps, **opts)
    if hasattr(policy, "check"):
        policy.check(env_id, env)
    obs, _ = env.reset(seed=[int(s) for s in seeds])
    ride = env.sim.task_config.ncommand > 0
    alive = np.ones(n, dtype=bool)
    length = np.zeros(n, dtype=int)
    ret = np.zeros(n)
    err = np.full((steps, n, 2), np.nan)  # |v_err|, |heading_err| after each step, while alive
    xtrack = np.full((steps, n), np.nan)  # Path: |lateral error| (m)
    t_policy = 0.0
    for k in range(steps):
        t = time.perf_counter()
        action = policy(obs, env)
        t_policy += time.perf_counter() - t
        obs, reward, terminated, _truncated, _ = env.step(action)
        ret += np.where(alive, reward, 0.0)
        length += alive
        if ride:
            err[k, alive] = np.abs(env.sim.task_kernel.observe()[alive, 11:13])  # noiseless
            if env.sim.task_config.name == "Path":
                xtrack[k, alive] = np.abs(env.sim.task_config.lateral[alive])
        alive &= ~terminated
    out = {"env": env_id, "episodes": n, "falls": int(n - alive.sum()),
           "mean_return": float(ret.mean()), "mean_length": float(length.mean()),
           "policy_us_per_env_step": 1e6 * t_policy / (steps * n),
           "policy_ms_per_batched_call": 1e3 * t_policy / steps}
    if ride:
        last = np.array([np.nanmean(err[max(0, length[i] - LAST_STEPS):length[i], i], axis=0)
                         for i in range(n)])
        up = last[alive] if alive.any() else np.full((1, 2), np.nan)
        out.update(v_err=float(last[:, 0].mean()), heading_err=float(last[:, 1].mean()),
                   v_err_max=float(last[:, 0].max()), heading_err_max=float(last[:, 1].max()),
                   v_err_upright=float(up[:, 0].mean()),
                   heading_err_upright=float(up[:, 1].mean()))
    if env.sim.task_config.name == "Path":
        ct = np.array([np.nanmean(xtrack[:length[i], i]) for i in range(n)])
        ct5 = np.array([np.nanmean(xtrack[max(0, length[i] - LAST_STEPS):length[i], i])
                        for i in range(n)])
        out.update(cross_track_mean=float(ct.mean()), cross_track_max_episode=float(ct.max()),
                   cross_track_mean_upright=float(ct[alive].mean()) if alive.any() else None,
                   cross_track_last5=float(ct5.mean()), cross_track_last5_max=float(ct5.max()))
    out["fallen_seeds"] = [int(s) for s, a in zip(seeds, alive) if not a]
    out["seeds"] = [int(s) for s in seeds]
    env.close()
    return out


def single_obs_time(policy, env_id, repeats=300, **env_kwargs):
    """Median time (us) of the policy on one observation (what one robot would run)."""
    import gymnasium
    from gymnasium.vector import AutoresetMode

    from ..envs import UnicycleVectorEnv

    spec = gymnasium.spec(env_id)
    opts = dict(spec.kwargs)
    opts.update(env_kwargs)
    env = UnicycleVectorEnv(num_envs=1, autoreset_mode=AutoresetMode.DISABLED, **opts)
    obs, _ = env.reset(seed=0)
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        policy(obs, env)
        ts.append(time.perf_counter() - t)
    return 1e6 * float(np.median(ts))


def load_policy(name, algo="PPO", vecnormalize=None):
    if name in EXPERTS:
        return EXPERTS[name]()
    if not os.path.exists(name):
        raise SystemExit(f"policy: {name!r} is neither a file nor one of {sorted(EXPERTS)}")
    return SB3Policy.load(name, algo, vecnormalize)


def report(r):
    ended = "fall or 1 m off the path" if "cross_track_mean" in r else "fall"
    lines = [f"{r['env']}: {r['episodes'] - r['falls']} of {r['episodes']} episodes without a "
             f"{ended} ({r['falls']} {'ended' if 'cross_track_mean' in r else 'falls'}"
             + (f": seeds {r['fallen_seeds']})" if r["falls"] else ")")]
    if "v_err" in r:
        lines.append(f"last 5 s: mean |v_err| {r['v_err']:.4f} m/s (worst episode "
                     f"{r['v_err_max']:.4f}), mean |heading_err| {r['heading_err']:.4f} rad "
                     f"(worst {r['heading_err_max']:.4f}); over the episodes without a fall "
                     f"{r['v_err_upright']:.4f} m/s, {r['heading_err_upright']:.4f} rad")
    if "cross_track_mean" in r:
        lines.append(f"mean |cross-track| over each episode {r['cross_track_mean']:.4f} m "
                     f"(worst episode {r['cross_track_max_episode']:.4f} m), over its last 5 s "
                     f"{r['cross_track_last5']:.4f} m (worst {r['cross_track_last5_max']:.4f})")
    lines.append(f"mean return {r['mean_return']:.2f}, mean length {r['mean_length']:.1f} steps")
    lines.append(f"policy time: {r['policy_us_per_env_step']:.2f} us per env-step "
                 f"({r['policy_ms_per_batched_call']:.3f} ms per call on {r['episodes']} envs)"
                 + (f", {r['policy_us_single_obs']:.1f} us on one observation"
                    if "policy_us_single_obs" in r else ""))
    s = r["seeds"]
    contiguous = s == list(range(s[0], s[0] + len(s)))
    lines.append(f"seeds: {s[0]}..{s[-1]}" if contiguous else f"seeds: {s}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", help=f"an SB3 zip path or one of {sorted(EXPERTS)}")
    ap.add_argument("--env", default="unicycle/Ride-v1", help="a registered unicycle id")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=0, help="seeds first..first+episodes-1")
    ap.add_argument("--algo", default="PPO", help="the stable_baselines3 class of the zip")
    ap.add_argument("--vecnormalize", default=None, help="VecNormalize pickle of the zip")
    ap.add_argument("--json", default=None, help="write the numbers to this file")
    args = ap.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    policy = load_policy(args.policy, args.algo, args.vecnormalize)
    seeds = list(range(args.first_seed, args.first_seed + args.episodes))
    try:
        r = evaluate(args.env, policy, seeds)
    except ValueError as e:
        raise SystemExit(f"evaluate: {e}") from None
    r["policy"] = args.policy
    if not isinstance(policy, StateExpert):  # a StateExpert makes its controllers per episode
        r["policy_us_single_obs"] = single_obs_time(policy, args.env)
    print(report(r))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(r, f, indent=1)
    return r


if __name__ == "__main__":
    main()
