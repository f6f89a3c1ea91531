"""Records a trajectory of each public stepping path, as sha256 digests of its arrays.

    python scripts/record_trajectories.py            # writes tests/data/trajectories.json
    python scripts/record_trajectories.py --check    # compares with it, exit 1 on a change

The paths: Model.step; Batch.step (dense and KLU, given torques and a C controller, per-env
parameters, a reset mask); simulate with each controller kind (Pattern1, Pattern2, Linear,
none, a Python callable, and a run that falls); the single and the vector gymnasium env
(Balance and Ride, fixed seeds, observation noise, randomized parameters, both autoreset
modes). tests/test_recorded.py asserts today's build reproduces the file bit for bit: it was
written before the refactor that made one env step in the core, and must hold after it.
"""

from __future__ import annotations

import hashlib
import json
import pathlib
import sys

import numpy as np

import unicycle

OUT = pathlib.Path(__file__).resolve().parents[1] / "tests" / "data" / "trajectories.json"


def digest(a) -> str:
    a = np.ascontiguousarray(np.asarray(a))
    h = hashlib.sha256()
    h.update(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def entry(arrays: dict, raw: dict | None = None) -> dict:
    out = {k: digest(v) for k, v in arrays.items()}
    for k, v in (raw or {}).items():
        out["raw:" + k] = v
    return out


def model_step():
    m = unicycle.Model()
    q, qd = m.assemble(alpha=0.02, beta=0.03, gamma=-0.02, psi=0.4), np.zeros(11)
    rng = np.random.default_rng(1)
    xs = []
    for k in range(300):
        Q = m.actuate(rng.normal(scale=2.0, size=4), "pattern2")
        q, qd = m.step(q, qd, Q, 2e-3, 1 + k % 3)
        xs.append(np.concatenate([q, qd]))
    xs = np.array(xs)
    return entry({"x": xs}, {"x_last": xs[-1].tolist()})


def batch(solver, with_controller):
    n = 5
    params = {"m_b": np.linspace(3.0, 4.0, n), "I_t": (0.1, 0.11, 0.2)}
    ctrl = unicycle.Pattern2() if with_controller else None
    b = unicycle.Batch(n, params=params, dt=2e-3, substeps=2, solver=solver, threads=1,
                       controller=ctrl, tilt_limit=(0.6, 0.7))
    m = unicycle.Model(b.params_of(0))
    x = np.zeros(22)
    x[:11] = m.assemble(alpha=0.01, beta=0.02, gamma=0.03)
    b.reset(state=np.tile(x, (n, 1)))
    rng = np.random.default_rng(2)
    states, times, status, last = [], [], [], []
    for k in range(250):
        u = None if with_controller else rng.normal(scale=3.0, size=(n, b.nu))
        mask = None
        if k == 120:
            mask = np.array([False, True, False, False, True])
        b.step(u, mask)
        states.append(b.state.copy())
        times.append(b.time.copy())
        status.append(b.status.copy())
        last.append(b.last_action.copy())
    return entry({"state": np.array(states), "time": np.array(times),
                  "status": np.array(status), "last_action": np.array(last)},
                 {"state_last_env0": states[-1][0].tolist(),
                  "status_last": status[-1].tolist()})


def trajectory(tr):
    return entry({"t": tr.t, "q": tr.q, "qd": tr.qd, "u": tr.u, "residual": tr.residual,
                  "energy": tr.energy},
                 {"status": tr.status, "len": len(tr.t), "q_last": tr.q[-1].tolist()})


def simulations():
    out = {}
    out["pattern1"] = trajectory(unicycle.simulate(unicycle.Pattern1(), 1.5, dt=2e-3,
                                                   progress=False))
    out["pattern2"] = trajectory(unicycle.simulate(unicycle.Pattern2(), 1.5, dt=2e-3,
                                                   substeps=2, progress=False))
    K = np.zeros((6, 22))
    K[0, 5], K[0, 16] = -40.0, -4.0
    K[5, 4], K[5, 15] = 30.0, 3.0
    out["linear"] = trajectory(unicycle.simulate(unicycle.Linear(K), 1.0, dt=2e-3,
                                                 progress=False))
    out["none"] = trajectory(unicycle.simulate(None, 0.5, dt=2e-3, progress=False))

    def fn(t, q, qd):
        return np.array([2.0 * np.sin(3 * t), -300.0 * q[5] - 20 * qd[5], -300.0 * q[5],
                         40.0 * q[4]])
    out["callable"] = trajectory(unicycle.simulate(fn, 1.0, dt=2e-3, actuation="pattern2",
                                                   progress=False))
    out["callable_fall"] = trajectory(unicycle.simulate(fn, 3.0, dt=5e-3, actuation="pattern2",
                                                        tilt_limit=0.05, progress=False))
    out["pattern2_fall"] = trajectory(unicycle.simulate(unicycle.Pattern2(kp1=10.0), 5.0,
                                                        dt=5e-3, tilt_limit=0.1,
                                                        progress=False))
    return out


def single_env(task, **options):
    from unicycle.envs import UnicycleEnv
    env = UnicycleEnv(task=task, max_episode_steps=150, **options)
    obs, info = env.reset(seed=7)
    rng = np.random.default_rng(3)
    rows, rew, flags = [obs], [], []
    for _ in range(400):
        a = rng.uniform(-1, 1, env.action_space.shape) * env.action_space.high
        obs, r, term, trunc, info = env.step(a.astype(np.float32))
        rows.append(obs)
        rew.append(r)
        flags.append((term, trunc, info["status"], info["time"]))
        if term or trunc:
            obs, info = env.reset()
            rows.append(obs)
    return entry({"obs": np.array(rows), "reward": np.array(rew),
                  "flags": np.array(flags, dtype=np.float64)},
                 {"reward_sum": float(np.sum(rew)), "obs_last": rows[-1].tolist()})


def vector_env(task, mode, **options):
    from gymnasium.vector import AutoresetMode

    from unicycle.envs import UnicycleVectorEnv
    env = UnicycleVectorEnv(num_envs=4, task=task, max_episode_steps=60,
                            autoreset_mode=getattr(AutoresetMode, mode), **options)
    obs, info = env.reset(seed=11)
    rng = np.random.default_rng(4)
    obs_l, rew, term_l, trunc_l, status, time = [obs], [], [], [], [], []
    for _ in range(200):
        a = rng.uniform(-1.2, 1.2, env.action_space.shape) * env.single_action_space.high
        obs, r, term, trunc, info = env.step(a)
        obs_l.append(obs)
        rew.append(r)
        term_l.append(term)
        trunc_l.append(trunc)
        status.append(info["status"])
        time.append(info["time"])
        if "final_obs" in info:
            obs_l.append(np.stack([o if o is not None else np.zeros_like(obs[0])
                                   for o in info["final_obs"]]))
    return entry({"obs": np.array(obs_l), "reward": np.array(rew), "terminated": np.array(term_l),
                  "truncated": np.array(trunc_l), "status": np.array(status),
                  "time": np.array(time)},
                 {"reward_sum": float(np.sum(rew))})


def record() -> dict:
    rec = {"model_step": model_step()}
    for solver in ("dense", "klu"):
        for ctrl in (False, True):
            rec[f"batch_{solver}_{'controller' if ctrl else 'torques'}"] = batch(solver, ctrl)
    for k, v in simulations().items():
        rec[f"simulate_{k}"] = v
    rec["env_balance"] = single_env("balance")
    rec["env_ride"] = single_env("ride", obs_noise=0.01, randomize=0.1, frame_skip=2, dt=5e-3)
    rec["env_balance_normalized"] = single_env("balance", normalized_actions=True,
                                               actuation="pattern1")
    rec["vector_balance_next"] = vector_env("balance", "NEXT_STEP")
    rec["vector_ride_same"] = vector_env("ride", "SAME_STEP", obs_noise=0.02, randomize=0.1)
    rec["vector_balance_disabled"] = vector_env("balance", "DISABLED", actuation="all")
    return rec


def main(argv):
    rec = record()
    if "--check" in argv:
        old = json.loads(OUT.read_text())
        bad = [k for k in old if old[k] != rec.get(k)]
        print("changed:", bad if bad else "nothing")
        return 1 if bad else 0
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(rec, indent=1, sort_keys=True) + "\n")
    print(f"wrote {OUT} ({len(rec)} paths)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
