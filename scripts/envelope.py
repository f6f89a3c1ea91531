"""The envelope, searched: where each controller stops riding (docs/motion.md).

    python scripts/envelope.py [--controllers mpc,ride-lqr,...] [--only speed,radius,...] \
        [--out benchmarks/results/envelope.json] [--figure docs/figures/motion_delay.png]

Controllers: mpc (`unicycle.MPC`, privileged full state; on the circles `MPC(path=Circle(r),
speed=v)`), ride-lqr (`unicycle.tracking.RideLQR`, the Ride observation), the committed
policies examples/policies/ride_v1_dagger.zip, ride_v1_shac.zip (trained under delay, noise
and parameter errors; the Ride observation), ridecommands_v1_shac.zip (SHAC on
RideCommands-v1, the Ride observation), path_v1_dagger.zip and path_v1_shac.zip (the
Path-v1 observation: only the circle, noise and delay limits, on Path-v1's own tasks). A Ride
controller on a circle reads the first 13 numbers of the Path-v1 observation, whose heading
error is to the path's tangent at the closest point: it follows the tangent, with no lateral
feedback.

Every run is an episode of the vector env (`UnicycleVectorEnv`, K envs side by side, seeds
0..K-1; their random starts: tilt up to 0.05 rad, rates up to 0.1 rad/s, crank phase) of
T = 8 s; "the window" is its last 4 s. A condition is *tolerated* when none of the K runs
falls (|roll| or |pitch| > 0.5 rad) or leaves a path by more than 1 m, and:

- speed: Ride at v m/s, heading 0; mean over the runs of the window's mean |v_err| <= 0.10
  m/s and |heading_err| <= 0.10 rad. Limit: the largest v (bisection).
- radius: a circle of radius r (turning left) at 0.5 m/s: no fall and never 1 m off it (the
  mean |cross-track| is reported, not judged: a tangent follower keeps an offset on any
  circle). Limit: the smallest r.
- rate: the same at 0.8 m/s; the limit is the heading rate 0.8 / r_min (rad/s) of the
  tightest circle tolerated.
- push_pitch, push_roll: Ride at 0.5 m/s, heading 0; at 3 s the pitch (or roll) rate jumps by
  +d in K runs and -d in K others (rad/s; the dependent rates made consistent); no fall.
  Limit: the largest d.
- noise: N(0, sigma^2) on every observation component (for the MPC: on every angle and
  rate of the state it reads); Ride-v1's commands (0.2-1 m/s, +-0.5 rad) or Path-v1's paths,
  tracking as for speed (Path: mean |cross-track| <= 0.10 m). Limit: the largest sigma.
- delay: the action computed from step k's observation applied at step k + d (zero torque
  for the first d steps), d = 0, 1, 2, ... (10 ms each) on the tasks of noise. Limit: the
  largest d tolerated; the sweep gives the figure (falls and errors against d).

The bisections are geometric to 4 % (two significant figures; K = 10 seeds, the MPC 2)
between a bracket that is checked first; a limit outside its bracket is reported as such.
Each limit found is then re-run on K seeds more (K..2K-1); `confirmed` says whether it held
(for the MPC, whose searches use narrower brackets, 2 seeds and one push per sign, only with
--confirm-only, afterwards).
Single process; all of it took about 45 min on a loaded 2-core machine (RideLQR and the
Ride-v1 policies 18 min, the MPC 17, the Path-v1 policy 9). An --out that exists is added
to (--controllers, --only redo parts of it); --table prints docs/motion.md's table from it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

T_STEPS, WINDOW = 800, 400
POLICIES = os.path.join(ROOT, "examples", "policies")
LEARNED = {"ride_v1_dagger": "ride_v1_dagger.zip", "ride_v1_shac": "ride_v1_shac.zip",
           "path_v1_dagger": "path_v1_dagger.zip", "path_v1_shac": "path_v1_shac.zip",
           "ridecommands_v1_shac": "ridecommands_v1_shac.zip"}
#: which limits each controller is searched for (the Path-v1 policy reads the path observation)
LIMITS = ("speed", "radius", "rate", "push_pitch", "push_roll", "noise", "delay")
ONLY = {"path_v1_dagger": ("radius", "rate", "noise", "delay"),
        "path_v1_shac": ("radius", "rate", "noise", "delay")}
#: seeds per point (the MPC costs a solve per env and step)
SEEDS = {"mpc": 2}
DEFAULT_SEEDS = 10


class Controller:
    """One controller over a vector env: `act(obs, env) -> normalized actions`, with the
    state noise (MPC) and the delay of the condition."""

    def __init__(self, name, sigma=0.0, delay=0, seed=0):
        self.name, self.sigma, self.delay = name, sigma, delay
        self.rng = np.random.default_rng(seed)
        self.queue = []
        self.experts = None
        if name == "ride-lqr":
            from unicycle.tracking import RideLQR
            self.lqr = RideLQR()
        elif name in LEARNED:
            from unicycle.learn.evaluate import SB3Policy
            self.policy = SB3Policy.load(os.path.join(POLICIES, LEARNED[name]))
            self.nobs = self.policy.model.observation_space.shape[0]

    def _act(self, obs, env):
        sim = env.sim
        if self.name == "mpc":
            return self._mpc(sim)
        if self.name == "ride-lqr":
            return np.clip(self.lqr.act(obs[:, :13]) / sim.torque_limit, -1, 1)
        return self.policy(obs[:, :self.nobs])

    def _mpc(self, sim):
        import unicycle
        from unicycle.model import FREE, IDX

        n, pathed = sim.n, sim.task_config.name == "Path"
        if self.experts is None:
            self.experts = [unicycle.MPC(path=sim.task_config.paths[i],
                                         speed=float(sim.command[i, 0]))
                            if pathed else unicycle.MPC(*(float(c) for c in sim.command[i]))
                            for i in range(n)]
            self.done = np.zeros(n, dtype=bool)
        self.done |= np.asarray(sim.fallen(), dtype=bool)
        x = sim.batch.state
        nq = x.shape[1] // 2
        if self.sigma > 0:   # noise on the free angles (not psi) and rates, loops kept closed
            free = np.column_stack([x[:, IDX[f]] for f in FREE]
                                   + [x[:, nq + IDX[f]] for f in FREE])
            noise = self.sigma * self.rng.standard_normal(free.shape)
            noise[:, 0] = 0.0
            noisy = sim.batch.assemble(None, free + noise)
            noisy[:, IDX["x0"]], noisy[:, IDX["y0"]] = x[:, IDX["x0"]], x[:, IDX["y0"]]
            x = noisy
        u = np.zeros((n, len(sim.torque_limit)))
        for i, m in enumerate(self.experts):
            if self.done[i]:
                continue
            q, qd = x[i, :nq].copy(), x[i, nq:].copy()
            if not pathed:
                m.set_command(*(float(c) for c in sim.command[i]))
            try:
                u[i] = m(0.0, q, qd)
            except unicycle.PlanError:      # a start past its tilt bound: it has fallen
                self.done[i] = True
        return u / sim.torque_limit

    def __call__(self, obs, env):
        a = self._act(obs, env)
        if self.delay == 0:
            return a
        self.queue.append(a)
        if len(self.queue) <= self.delay:
            return np.zeros_like(a)
        return self.queue.pop(0)


def make_env(n, task, speed=None, path=None, obs_noise=0.0):
    from gymnasium.vector import AutoresetMode

    from unicycle.envs import UnicycleVectorEnv

    kw = {}
    if speed is not None:
        kw["speed_range"] = (speed, speed)
        if task == "ride":
            kw["heading_range"] = (0.0, 0.0)
    env = UnicycleVectorEnv(num_envs=n, task=task, normalized_actions=True,
                            autoreset_mode=AutoresetMode.DISABLED, max_episode_steps=T_STEPS,
                            obs_noise=obs_noise, task_kwargs=kw)
    env.circle = path
    return env


def set_circle(env):
    """every env's path the circle of `make_env(path=Circle(r, direction))`, set in the C task
    kernel after the reset (whose draw picks among the task's kinds); the closest points at
    the start (arc 0, no lateral error), and the observation of the state on it"""
    c = env.circle
    k = env.sim.task_config.kernel
    k.set_paths(np.tile([0.0, c.radius, float(c.direction), 0.0, 0.0], (env.sim.n, 1)))
    k.arc[:], k.lateral[:] = 0.0, 0.0
    return env.sim.observe()


def push(sim, rate, jumps):
    """Add jumps (n,) to the rate of `rate` ('gamma' or 'beta') of every env, the dependent
    rates made consistent (the envs keep their step counts and commands)."""
    from unicycle.model import FREE, IDX

    x = sim.batch.state
    nq = x.shape[1] // 2
    free = np.column_stack([x[:, IDX[f]] for f in FREE] + [x[:, nq + IDX[f]] for f in FREE])
    free[:, len(FREE) + FREE.index(rate)] += jumps
    new = sim.batch.assemble(None, free)
    new[:, IDX["x0"]], new[:, IDX["y0"]] = x[:, IDX["x0"]], x[:, IDX["y0"]]
    status = sim.batch.status.copy()
    sim.batch.reset(None, new)
    if np.any(status):       # an env already fallen stays so
        sim.batch.status[:] = status


def run(name, kind, value, seeds):
    """Run the condition on `seeds`; a dict with `ok` and what it was judged by."""
    pathed_policy = name in ("path_v1_dagger", "path_v1_shac")
    sigma = value if kind == "noise" else 0.0
    delay = int(value) if kind == "delay" else 0
    n = len(seeds)
    jumps = None
    if kind == "speed":
        env = make_env(n, "ride", speed=value)
    elif kind in ("radius", "rate"):
        from unicycle.paths import Circle
        env = make_env(n, "path", speed=0.5 if kind == "radius" else 0.8,
                       path=Circle(float(value), 1))
    elif kind.startswith("push"):
        if name == "mpc":    # one run per sign
            n, seeds = 1, seeds[:1]
        env = make_env(2 * n, "ride", speed=0.5)
        jumps = np.concatenate([np.full(n, value), np.full(n, -value)])
        seeds = list(seeds) + list(seeds)
    else:   # noise, delay: the policy's own task
        env = make_env(n, "path" if pathed_policy else "ride",
                       obs_noise=sigma if name != "mpc" else 0.0)
    ctl = Controller(name, sigma=sigma if name == "mpc" else 0.0, delay=delay, seed=seeds[0])
    obs, _ = env.reset(seed=[int(s) for s in seeds])
    if env.circle is not None:
        obs = set_circle(env)
    sim = env.sim
    m = sim.n
    alive = np.ones(m, dtype=bool)
    err = np.full((T_STEPS, m, 2), np.nan)
    xt = np.full((T_STEPS, m), np.nan)
    for k in range(T_STEPS):
        if jumps is not None and k == 300:
            push(sim, "beta" if kind == "push_pitch" else "gamma", jumps)
            obs = sim.observe()
        obs, _, term, _, _ = env.step(ctl(obs, env).astype(np.float32))
        err[k, alive] = np.abs(sim.task_kernel.observe()[alive, 11:13])
        if sim.task_config.name == "Path":
            xt[k, alive] = np.abs(sim.task_config.lateral[alive])
        alive &= ~term
        if not alive.any():
            break
    fell = int(np.sum(np.asarray(sim.fallen(), dtype=bool)))
    env.close()
    w = np.nanmean(err[T_STEPS - WINDOW:], axis=0) if alive.all() else None
    # falls: runs that ended (a fall, or 1 m off a path); of them `fell` fell
    out = {"falls": int(m - alive.sum()), "fell": fell, "runs": m}
    ok = out["falls"] == 0
    if ok and sim.task_config.name == "Path":
        out["cross_track"] = float(np.nanmean(xt))
        ok = kind in ("radius", "rate") or out["cross_track"] <= 0.10
    elif ok and kind != "radius" and not kind.startswith("push"):
        out["v_err"], out["heading_err"] = float(w[:, 0].mean()), float(w[:, 1].mean())
        ok = out["v_err"] <= 0.10 and out["heading_err"] <= 0.10
    if not alive.all():   # the errors of the runs that did not fall, for the delay figure
        if sim.task_config.name == "Path":
            out["cross_track"] = float(np.nanmean(xt[:, alive])) if alive.any() else None
        elif alive.any():
            w = np.nanmean(err[T_STEPS - WINDOW:, alive], axis=0)
            out["v_err"], out["heading_err"] = float(w[:, 0].mean()), float(w[:, 1].mean())
    out["ok"] = bool(ok)
    return out


#: the bisections stop when the bracket's ratio is below this (two significant figures)
REL = 1.04
#: (bracket lo, hi, larger is better) of each bisection
BRACKETS = {"speed": (0.5, 4.0, True), "radius": (0.1, 20.0, False), "rate": (0.1, 20.0, False),
            "push_pitch": (0.5, 16.0, True), "push_roll": (0.5, 16.0, True),
            "noise": (0.001, 0.2, True)}


#: the MPC's brackets, narrower (each point costs it a solve per env and step)
MPC_BRACKETS = {"speed": (1.0, 4.0, True), "radius": (0.05, 2.0, False),
                "rate": (0.2, 2.0, False), "push_pitch": (2.0, 16.0, True),
                "push_roll": (2.0, 16.0, True), "noise": (0.0005, 0.05, True)}


def bisect(name, kind, seeds, log):
    lo, hi, up = (MPC_BRACKETS if name == "mpc" else BRACKETS)[kind]
    good, bad = (lo, hi) if up else (hi, lo)
    points = []

    def check(v):
        t = time.perf_counter()
        r = run(name, kind, v, seeds)
        points.append({"value": v, **r, "wall_s": time.perf_counter() - t})
        log(f"  {name:15s} {kind:10s} {v:9.4g}: {r}")
        return r["ok"]

    if not check(good):
        return {"limit": None, "beyond": "below" if up else "above", "bracket": [lo, hi],
                "points": points}
    if check(bad):
        return {"limit": bad, "beyond": "above" if up else "below", "bracket": [lo, hi],
                "points": points}
    while max(good, bad) / min(good, bad) > REL:
        mid = math.sqrt(good * bad)
        if check(mid):
            good = mid
        else:
            bad = mid
    return {"limit": good, "failed_at": bad, "points": points}


def delay_sweep(name, seeds, log, dmax=12):
    points, fails = [], 0
    for d in range(dmax + 1):
        t = time.perf_counter()
        r = run(name, "delay", d, seeds)
        points.append({"value": d, **r, "wall_s": time.perf_counter() - t})
        log(f"  {name:15s} delay      {d:9d}: {r}")
        fails = 0 if r["ok"] else fails + 1
        if fails >= 2 or (r["falls"] == r["runs"]):
            break
    ok = [p["value"] for p in points if p["ok"]]
    # the largest d with every d up to it tolerated
    lim = None
    for p in points:
        if not p["ok"]:
            break
        lim = p["value"]
    return {"limit": lim, "any_tolerated": ok, "points": points}


def plot_delay(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10.5, 3.8))
    for j, (name, res) in enumerate(results.items()):
        if "delay" not in res:
            continue
        pts = res["delay"]["points"]
        d = np.array([p["value"] for p in pts], dtype=float)
        fr = np.array([p["falls"] / p["runs"] for p in pts])
        ax[0].plot(d * 10, 100 * fr, "o-", ms=4, color=f"C{j}",
                   label=f"{name} ({pts[0]['runs']} runs)")
        key = "cross_track" if name in ("path_v1_dagger", "path_v1_shac") else "v_err"
        e = np.array([np.nan if p.get(key) is None else p[key] for p in pts])
        ax[1].plot(d * 10, e, "o-", ms=4, color=f"C{j}", label=name + (
            " (cross-track, m)" if key == "cross_track" else " (|v_err|, m/s)"))
    ax[0].set(xlabel="action delay (ms; 10 ms control steps)",
              ylabel="runs ended (%): a fall, or 1 m off the path",
              title="8-s runs ended early")
    ax[1].axhline(0.10, color="gray", lw=0.8, ls="--", label="tolerated (0.10)")
    ax[1].set(xlabel="action delay (ms)", ylabel="tracking error of the runs that stood",
              yscale="log", title="|v_err|, last 4 s (Path-v1 policy: |cross-track|)")
    ax[0].legend(fontsize=7)
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _cell(kind, r):
    """A table cell: the limit (two significant figures) and what was seen there."""
    unit = {"speed": " m/s", "radius": " m", "rate": " rad/s", "push_pitch": " rad/s",
            "push_roll": " rad/s", "noise": "", "delay": ""}[kind]
    up = BRACKETS.get(kind, (0, 0, True))[2]
    def conv(v):     # rate: the heading rate of the tightest circle at 0.8 m/s
        return 0.8 / v if kind == "rate" else v

    if r["limit"] is None:
        if kind == "delay":
            return "not even 0"
        edge = conv(BRACKETS[kind][0 if up else 1])
        return f"none (fails at {edge:.2g}{unit})"
    if r.get("beyond"):
        return f"≥ {conv(r['limit']):.2g}{unit} (the bracket's end)"
    if kind == "delay":
        d = r["limit"]
        text = f"{d} step{'s' if d != 1 else ''} ({10 * d} ms)"
    else:
        text = f"{conv(r['limit']):.2g}{unit}"
        if kind == "noise":
            text = "σ = " + text
        if kind == "rate":
            text += f" (r = {r['limit']:.2g} m)"
    at = [p for p in r["points"] if p["value"] == r["limit"]]
    if at and at[0].get("cross_track") is not None and kind in ("radius", "rate"):
        text += f", cross-track {at[0]['cross_track']:.2f} m"
    if "confirmed" in r and not r["confirmed"]:
        text += " (not confirmed on K more seeds)"
    return text


NAMES = {"mpc": "MPC (privileged)", "ride-lqr": "RideLQR", "ride_v1_dagger": "DAgger of "
         "RideLQR (Ride-v1)", "ride_v1_shac": "SHAC trained robust (Ride-v1)",
         "path_v1_dagger": "DAgger of the path MPC "
         "(Path-v1)", "path_v1_shac": "SHAC (Path-v1)", "ridecommands_v1_shac": "SHAC "
         "(RideCommands-v1)"}
ROWS = {"speed": "top steady speed", "radius": "smallest circle at 0.5 m/s",
        "rate": "heading rate, tightest circle at 0.8 m/s", "push_pitch": "pitch-rate push at "
        "0.5 m/s", "push_roll": "roll-rate push at 0.5 m/s", "noise": "observation noise",
        "delay": "action delay"}


def table(results):
    """The markdown table of docs/motion.md from the results."""
    names = [n for n in NAMES if n in results]
    lines = ["| limit | " + " | ".join(NAMES[n] for n in names) + " |",
             "|---|" + "---|" * len(names)]
    for kind in LIMITS:
        cells = [_cell(kind, results[n][kind]) if kind in results[n] else "—" for n in names]
        lines.append(f"| {ROWS[kind]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default="ride-lqr,ride_v1_dagger,ride_v1_shac,"
                    "path_v1_dagger,mpc")
    ap.add_argument("--only", default=",".join(LIMITS))
    ap.add_argument("--out", default=os.path.join(ROOT, "benchmarks", "results",
                                                  "envelope.json"))
    ap.add_argument("--figure", default=None, help="the delay figure (PNG)")
    ap.add_argument("--no-confirm", action="store_true")
    ap.add_argument("--table", action="store_true", help="print the table of --out and stop")
    ap.add_argument("--confirm-only", action="store_true",
                    help="re-run the limits already in --out on K more seeds (the MPC too)")
    args = ap.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    results = {}
    if os.path.exists(args.out):     # add to (or redo parts of) an earlier run
        with open(args.out) as f:
            results = json.load(f)
    if args.table:
        print(table(results))
        if args.figure:
            plot_delay(results, args.figure)
        return
    t_all = time.perf_counter()
    for name in args.controllers.split(","):
        k = SEEDS.get(name, DEFAULT_SEEDS)
        seeds, confirm = list(range(k)), list(range(k, 2 * k))
        res = results.setdefault(name, {})
        for kind in args.only.split(","):
            if kind not in ONLY.get(name, LIMITS):
                continue
            if args.confirm_only:
                r = res.get(kind)
                if r is not None and r["limit"] is not None:
                    c = run(name, kind, r["limit"], confirm)
                    r["confirmed"], r["confirm"] = c["ok"], c
                    print(f"  {name:15s} {kind:10s} confirm {r['limit']:.4g}: {c}", flush=True)
                    with open(args.out, "w") as f:
                        json.dump(results, f, indent=1)
                continue
            t = time.perf_counter()
            r = delay_sweep(name, seeds, print) if kind == "delay" else bisect(
                name, kind, seeds, print)
            if r["limit"] is not None and not args.no_confirm and name != "mpc":
                c = run(name, kind, r["limit"], confirm)
                r["confirmed"], r["confirm"] = c["ok"], c
                print(f"  {name:15s} {kind:10s} confirm {r['limit']:.4g} on seeds {confirm[0]}.."
                      f"{confirm[-1]}: {c}")
            r["seeds"], r["wall_s"] = k, time.perf_counter() - t
            res[kind] = r
            print(f"{name} {kind}: limit {r['limit']} ({r['wall_s']:.0f} s)", flush=True)
            with open(args.out, "w") as f:
                json.dump(results, f, indent=1)
    print(f"total {time.perf_counter() - t_all:.0f} s")
    print(table(results))
    if args.figure:
        plot_delay(results, args.figure)


if __name__ == "__main__":
    main()
