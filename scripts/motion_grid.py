"""The MPC's command grid, pushes and noise (docs/motion.md's tables).

    python scripts/motion_grid.py [--only grid,push,noise]
                                  [--out benchmarks/results/motion_grid.json]

grid: speeds 0, 0.2, 0.5, 0.8, 1.0, 1.5 m/s x heading changes 0, +-0.5, +-1, +-2, pi rad from
the paper's initial state, `simulate(MPC(v, h), t_final=10)`: fall or not, the settling time
(after which |heading - target| <= 0.05 rad and |speed - v| <= 0.05 m/s to the end), the
largest errors over the last 2 s (8..10 s) and the solve's CPU time per call.
push: at 0.5 m/s, after 3 s, a jump of +-2 rad/s in roll or pitch rate; recovered = no fall
and |roll| < 0.05 rad 4 s later.
noise: Gaussian noise of standard deviation sigma on every angle (rad) and rate (rad/s) of the
state the MPC reads (not the plant's): 5 seeds x 10 s at 0.2 and 0.5 m/s, heading 0.5 rad,
without and with the MPC's observer (filter_gain=0.2).
laps: `lap_runs` (a circle and a figure-eight, cross-track RMS per lap).
Single process; about 5 min on a quiet machine.
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import time

import numpy as np

import unicycle
from unicycle import MPC, simulate
from unicycle.model import FREE, IDX

SPEEDS = (0.0, 0.2, 0.5, 0.8, 1.0, 1.5)
TURNS = (0.0, 0.5, -0.5, 1.0, -1.0, 2.0, -2.0, math.pi)
TOL = 0.05


def grid_run(v, h, t_final=10.0):
    m = MPC(v, h)
    t0 = time.perf_counter()
    try:
        tr = simulate(m, t_final=t_final)
    except unicycle.PlanError as e:
        tr = e.trajectory
    wall = time.perf_counter() - t0
    he = np.abs(tr.coord("alpha") - m.target_heading)
    ve = np.abs(tr.speed() - v)
    bad = np.nonzero((he > TOL) | (ve > TOL))[0]
    settled = None
    if tr.upright:
        settled = 0.0 if len(bad) == 0 else (float(tr.t[bad[-1] + 1]) if bad[-1] + 1 < len(tr.t)
                                             else None)
    last = tr.t >= t_final - 2.0
    cpu = np.array(m.solve_cpu_times[1:]) * 1e3
    up = tr.upright
    return {"speed": v, "heading": h, "status": tr.status, "fell": not up,
            "settle_s": settled, "heading_err_last2s": float(he[last].max()) if up else None,
            "speed_err_last2s": float(ve[last].max()) if up else None,
            "solve_ms_median": float(np.median(cpu)),
            "solve_ms_p99": float(np.percentile(cpu, 99)),
            "solve_ms_max": float(cpu.max()), "cold_start_ms": 1e3 * m.solve_cpu_times[0],
            "wall_s": wall}


def push_runs():
    base = MPC(0.5, 0.0)
    tr0 = simulate(base, t_final=3.0)
    blob = pickle.dumps(base)
    out = []
    for name in ("gamma", "beta"):
        for d in (2.0, -2.0):
            m = pickle.loads(blob)
            m.solve_cpu_times.clear()
            q, qd = tr0.q[-1], tr0.qd[-1]
            rates = [qd[IDX[n]] + (d if n == name else 0.0) for n in FREE]
            qd2 = m.planner.model.consistent_velocity(q, *rates)
            try:
                tr = simulate(m, t_final=4.0, q0=q, qd0=qd2)
                ok = tr.upright and abs(tr.coord("gamma")[-1]) < 0.05
                status = tr.status
            except unicycle.PlanError:
                ok, status = False, "PlanError"
            cpu = np.array(m.solve_cpu_times) * 1e3
            out.append({"rate": name + "_dot", "jump": d, "status": status, "recovered": bool(ok),
                        "solve_ms_p99": float(np.percentile(cpu, 99)),
                        "solve_ms_max": float(cpu.max())})
    return out


class Noisy:
    """The MPC reading a noisy measurement: sigma on the free angles (not psi) and the five
    free rates, as the sensors give them, and the state the MPC reads rebuilt from them (the
    leg loops closed at the noisy angles, the dependent rates completed), as a robot's
    estimator would: noise added to every coordinate would open the loops, which the planner
    refuses."""

    def __init__(self, mpc, sigma, seed):
        self.mpc, self.sigma = mpc, sigma
        self.rng = np.random.default_rng(seed)
        self.actuation, self.dt, self.tilt_limit = mpc.actuation, mpc.dt, mpc.tilt_limit
        self.idx = [IDX[n] for n in FREE if n != "psi"]
        self.model = mpc.planner.model

    def __call__(self, t, q, qd):
        q, qd = q.copy(), qd.copy()
        q[self.idx] += self.sigma * self.rng.standard_normal(len(self.idx))
        qd[self.idx] += self.sigma * self.rng.standard_normal(len(self.idx))
        qd[IDX["psi"]] += self.sigma * self.rng.standard_normal()
        qm = self.model.assemble(**{n: float(q[IDX[n]]) for n in FREE},
                                 x0=float(q[IDX["x0"]]), y0=float(q[IDX["y0"]]))
        qdm = self.model.consistent_velocity(qm, *(float(qd[IDX[n]]) for n in FREE))
        return self.mpc(t, qm, qdm)


def noise_runs(sigmas=(0.002, 0.005, 0.01, 0.02), speeds=(0.2, 0.5), seeds=5):
    out = []
    for v, s, gain in [(v, s, g) for g in (None, 0.2) for v in speeds for s in sigmas]:
        if True:
            up, herr, verr = 0, [], []
            for seed in range(seeds):
                m = MPC(v, 0.5, filter_gain=gain)
                try:
                    tr = simulate(Noisy(m, s, seed), t_final=10.0)
                except unicycle.PlanError as e:
                    tr = e.trajectory
                if tr.upright:
                    up += 1
                    last = tr.t >= 5.0
                    herr.append(np.mean(np.abs(tr.coord("alpha")[last] - 0.5)))
                    verr.append(np.mean(np.abs(tr.speed()[last] - v)))
            out.append({"speed": v, "sigma": s, "filter_gain": gain, "upright": up, "runs": seeds,
                        "heading_err_mean": float(np.mean(herr)) if herr else None,
                        "speed_err_mean": float(np.mean(verr)) if verr else None})
            print(out[-1], flush=True)
    return out


def lap_runs():
    """A 1.5 m circle at 0.8 m/s (two laps) and a figure-eight of 2 m lobes at 0.5 m/s (one
    lap), from the paper's initial state at rest: cross-track RMS per lap (the first lap
    includes the start), solve-time percentiles."""
    from unicycle import paths

    out = []
    for name, path, v, laps in (("circle 1.5 m at 0.8 m/s", paths.Circle(1.5), 0.8, 2),
                                ("figure-eight 2 m lobes at 0.5 m/s", paths.FigureEight(2.0),
                                 0.5, 1)):
        m = MPC(path=path, speed=v)
        lap_t = path.length / v
        tr = simulate(m, t_final=laps * lap_t + 0.5)
        ct = paths.cross_track(tr, path)
        rms = [float(np.sqrt(np.mean(ct[(tr.t >= i * lap_t) & (tr.t < (i + 1) * lap_t)] ** 2)))
               for i in range(laps)]
        cpu = np.array(m.solve_cpu_times[1:]) * 1e3
        out.append({"path": name, "status": tr.status, "fell": not tr.upright, "lap_s": lap_t,
                    "rms_cross_track_per_lap": rms, "max_cross_track": float(ct.max()),
                    "speed_err_last_lap_max": float(np.max(np.abs(
                        tr.speed()[tr.t >= (laps - 1) * lap_t + 2.0] - v))),
                    "solve_ms_p50_p90_p99_max": [float(x) for x in np.percentile(
                        cpu, [50, 90, 99])] + [float(cpu.max())],
                    "within_10ms": float(np.mean(cpu <= 10.0))})
        print(out[-1], flush=True)
    return out


def table(grid):
    head = "| v (m/s) \\ turn (rad) | " + " | ".join(f"{h:+.2g}" if h != math.pi else "π"
                                                    for h in TURNS) + " |"
    lines = [head, "|---|" + "---:|" * len(TURNS)]
    for v in SPEEDS:
        cells = []
        for h in TURNS:
            r = next(r for r in grid if r["speed"] == v and r["heading"] == h)
            cells.append("**fell**" if r["fell"] else
                         (f"{r['settle_s']:.1f} s" if r["settle_s"] is not None else "not settled"))
        lines.append(f"| {v:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="grid,push,laps,noise")
    ap.add_argument("--out", default="benchmarks/results/motion_grid.json")
    args = ap.parse_args(argv)
    parts = args.only.split(",")
    res = {}
    try:
        with open(args.out) as f:
            res = json.load(f)
    except (OSError, ValueError):
        pass
    if "grid" in parts:
        grid = []
        for v in SPEEDS:
            for h in TURNS:
                grid.append(grid_run(v, h))
                print(grid[-1], flush=True)
        res["grid"] = grid
        print(table(grid))
        cpu = [r["solve_ms_p99"] for r in grid]
        print("worst errors over 8..10 s:",
              max(r["heading_err_last2s"] or np.inf for r in grid),
              max(r["speed_err_last2s"] or np.inf for r in grid), "solve p99 max", max(cpu))
    if "push" in parts:
        res["push"] = push_runs()
        print(res["push"])
    if "laps" in parts:
        res["laps"] = lap_runs()
    if "noise" in parts:
        res["noise"] = noise_runs()
    with open(args.out, "w") as f:
        json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
