"""The task's lanes (csrc/lanes/task.inl): the vector env's observations, rewards and end
flags are computed W envs at a time on the batch's path; every path gives the bits of the
scalar one (which is also the single env's), and a NaN env changes nothing in the others.

Each ISA this machine has is forced in a subprocess (UNICYCLE_ISA), as in test_lanes.py."""

import numpy as np
import pytest
from isa_support import run_per_isa_once

from unicycle.envs import EnvBatch, UnicycleEnv, UnicycleVectorEnv

SCRIPT = r"""
import hashlib, json
import numpy as np
from unicycle.envs import UnicycleVectorEnv

def run(n, threads, poison=None, steps=30, **kw):
    v = UnicycleVectorEnv(num_envs=n, threads=threads, **kw)
    v.reset(seed=5)
    rng = np.random.default_rng(5)
    h = hashlib.sha256()
    outs = []
    for k in range(steps):
        if poison is not None and k == 8:
            v.sim.batch.state[poison, 14] = np.nan  # a NaN rate: that env fails and ends
        a = (rng.uniform(-1.2, 1.2, (n, v.sim.nu)) * v.sim.torque_limit).astype(np.float32)
        obs, rew, term, trunc, info = v.step(a)
        outs.append((obs, rew, term, trunc))
        for z in (obs, rew, term, trunc, info["status"]):
            h.update(np.ascontiguousarray(z).tobytes())
    return h.hexdigest(), outs

out = {}
# 517: two workers, full groups and a remainder of 5 on every path; falls and autoresets
for kw in (dict(task="balance", init_noise=0.15, max_episode_steps=20),
           dict(task="ride", obs_noise=0.01, randomize=0.1, random_crank=True),
           dict(task="ride", actuation="all", normalized_actions=True, init_noise=0.1)):
    for n in (1, 37, 517):
        for threads in (1, 2):
            out[f"{kw['task']}/{kw.get('actuation', '')}/{n}/{threads}"] = run(n, threads, **kw)[0]
_, bad = run(37, 2, poison=13, task="ride", randomize=0.1)
_, clean = run(37, 2, task="ride", randomize=0.1)
keep = np.ones(37, bool)
keep[13] = False
out["poison_others_equal"] = all(
    b[0][keep].tobytes() == c[0][keep].tobytes() and b[1][keep].tobytes() == c[1][keep].tobytes()
    and (b[2][keep] == c[2][keep]).all() and (b[3][keep] == c[3][keep]).all()
    for b, c in zip(bad, clean))
out["poison_env_ended"] = bool(bad[8][2][13])
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory, worker_id):
    return run_per_isa_once(tmp_path_factory, worker_id, "task_lanes_runs", SCRIPT)


def test_every_isa_gives_the_same_env_outputs(runs):
    """Observations, rewards, terminated, truncated and statuses over 30 steps with falls,
    time-outs and autoresets (Balance, Ride with observation noise, per-env parameters and a
    random crank, normalized actions on all actuators), n = 1, 37, 517, 1 and 2 threads: one
    set of bits on scalar, avx2 and avx512."""
    ref = runs["scalar"]
    for isa, r in runs.items():
        assert r.keys() == ref.keys()
        for key in ref:
            assert r[key] == ref[key], f"{isa} differs from scalar in {key}"


def test_threads_do_not_change_the_env_outputs(runs):
    for r in runs.values():
        for key in r:
            if key.endswith("/1"):
                assert r[key] == r[key[:-2] + "/2"]


def test_a_nan_env_leaves_the_others_alone(runs):
    """A NaN in env 13's state (it fails, is frozen, ends): every other env of its lane
    group and of the batch sees, earns and ends exactly as in a clean run."""
    for isa, r in runs.items():
        assert r["poison_env_ended"], isa
        assert r["poison_others_equal"], isa


@pytest.mark.parametrize("task", ["balance", "ride"])
def test_vector_env_lanes_equal_single_envs(task):
    """Env i of a vector env of 19 (two full groups of 8 and a remainder of 3 at AVX-512)
    against a single env driven to the same state with the same torques: the lane kernel
    and the one-env kernel give the same bits (observations, rewards, flags)."""
    n = 19
    v = UnicycleVectorEnv(num_envs=n, task=task, init_noise=0.1, threads=1)
    v.reset(seed=1)
    rng = np.random.default_rng(1)
    singles = [UnicycleEnv(task=task, init_noise=0.1) for _ in range(n)]
    for i, e in enumerate(singles):
        e.reset(seed=i)
        e.unwrapped.sim.batch.state[:] = v.sim.batch.state[i]
        e.unwrapped.sim.command[:] = v.sim.command[i]
    for _ in range(5):
        a = (rng.uniform(-1, 1, (n, v.sim.nu)) * v.sim.torque_limit).astype(np.float32)
        obs, rew, term, trunc, _ = v.step(a)
        for i, e in enumerate(singles):
            o, r, te, tr, _ = e.step(a[i])
            assert o.tobytes() == obs[i].tobytes() and r == rew[i]
            assert te == term[i] and tr == trunc[i]
        if (term | trunc).any():
            break


def test_a_refused_action_past_the_first_block_moves_nothing():
    """The finiteness check runs in blocks of 1024 elements before anything is written: a
    NaN in a later block and in the last, partial one is named by env and element, and the
    torques, states and steps stay as they were."""
    n = 700
    sim = EnvBatch(n, threads=2)
    sim.reset_all()
    good = np.full((n, sim.nu), 0.25)
    sim.step(good)
    x, steps, u = sim.batch.state.copy(), sim.steps.copy(), sim.task_kernel.torques.copy()
    for env, k in [(400, 1), (n - 1, sim.nu - 1)]:
        bad = np.zeros((n, sim.nu))
        bad[env, k] = np.inf if env == 400 else np.nan
        with pytest.raises(ValueError, match=f"env {env} element {k} is NaN or inf"):
            sim.step(bad)
        assert np.array_equal(sim.batch.state, x) and np.array_equal(sim.steps, steps)
        assert np.array_equal(sim.task_kernel.torques, u)
    # and the clip: every element to its actuator's limit, whatever its place in the block
    wild = np.random.default_rng(0).uniform(-3, 3, (n, sim.nu)) * sim.torque_limit
    loaded = sim.check_actions(wild)
    assert np.array_equal(sim.task_kernel.torques,
                          np.minimum(np.maximum(loaded, -sim.torque_limit), sim.torque_limit))


@pytest.mark.parametrize("obs_noise", [0.0, 0.01])
def test_float32_actions_step_as_their_float64_casts(obs_noise):
    """Task.step reads float32 actions as they are (uc_task_load_f32, no cast): the same
    torques, observations, rewards and states as the float64 cast, and as float32 actions
    that are not C-contiguous or not native-endian (converted on the way in)."""
    n = 37
    rng = np.random.default_rng(3)
    acts = [(rng.uniform(-1.5, 1.5, (n, 4)) * [15, 15, 40, 40]).astype(np.float32)
            for _ in range(6)]
    results = []
    for form in (lambda a: a, lambda a: a.astype(np.float64), lambda a: np.asfortranarray(a),
                 lambda a: a.astype(">f4")):
        sim = EnvBatch(n, task="ride", obs_noise=obs_noise, threads=2)
        sim.seed([np.random.default_rng(i) for i in range(n)], np.random.default_rng(99))
        sim.reset_all()
        out = []
        for a in acts:
            obs, rew, term, trunc = sim.step(form(a))
            out += [obs.tobytes(), rew.tobytes(), term.tobytes(), trunc.tobytes(),
                    sim.task_kernel.torques.tobytes(), sim.batch.state.tobytes()]
        results.append(out)
    for r in results[1:]:
        assert r == results[0]
    bad = acts[0].copy()
    bad[30, 2] = np.nan
    sim = EnvBatch(n, threads=2)
    sim.reset_all()
    x = sim.batch.state.copy()
    with pytest.raises(ValueError, match="env 30 element 2 is NaN or inf"):
        sim.step(bad)
    assert np.array_equal(sim.batch.state, x)
