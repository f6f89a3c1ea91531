"""Train PPO with Ray RLlib (new API stack) on unicycle/Balance-v1, the env made from its id.

    pip install "ray[rllib]"          # ray 2.60 pins gymnasium==1.2.2 (unicycle needs >= 1.1)
    python examples/train_rllib.py [--iters 40] [--runners 1] [--actuation pattern2]

The id "unicycle:unicycle/Balance-v1" makes gymnasium import `unicycle` (which registers the
ids) inside each EnvRunner process; the driver's own `import unicycle` does not reach them, and
the plain id fails there with NamespaceNotFound (which the driver reports only as an
IndexError in EnvRunnerGroup.get_spaces). RLlib passes `env_config` as keyword arguments to
`gymnasium.make_vec(id, ...)`, hence to the env's constructor; `--vectorize-mode
vector_entry_point` gives each runner the native `UnicycleVectorEnv` instead of a
SyncVectorEnv of single envs.

Run from anywhere, the checkout's root included: Ray puts the driver's working directory at
the front of every worker's `sys.path`, so from a checkout whose `unicycle/` is the unbuilt
source tree (the package itself pip-installed) the workers would import that tree and fail
(`ImportError ... _core`, reported by the driver as an IndexError). `ray_runtime_env` sees
that case and gives the workers an empty `working_dir` instead (Ray then adds neither the
working directory nor the script's), so they import the same unicycle as the driver.
"""

import argparse
import os
import tempfile
import time


def ray_runtime_env():
    """The `runtime_env` for `ray.init`: an empty `working_dir` when the working directory
    holds a `unicycle/` package other than the one this process imports (see above), else
    nothing. Returns (runtime_env, reason or None)."""
    import unicycle

    cwd = os.path.realpath(os.getcwd())
    used = os.path.realpath(os.path.dirname(os.path.dirname(unicycle.__file__)))
    if cwd != used and os.path.isfile(os.path.join(cwd, "unicycle", "__init__.py")):
        empty = tempfile.mkdtemp(prefix="unicycle-rllib-")
        return {"working_dir": empty}, (f"{cwd}/unicycle shadows the unicycle in {used} on "
                                        f"Ray's workers: they start in {empty}")
    return {}, None


def probe(runner):
    """Inside an EnvRunner: what env did env_config build?"""
    vec = runner.env.unwrapped
    one = vec.envs[0].unwrapped if hasattr(vec, "envs") else vec  # SyncVectorEnv or native
    sim = one.sim
    return {"env": type(one).__name__, "actuation": sim.actuation,
            "normalized_actions": sim.normalized_actions,
            "action_space": str(runner.env.single_action_space),
            "obs_shape": runner.env.single_observation_space.shape}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iters", type=int, default=40)
    p.add_argument("--runners", type=int, default=1)
    p.add_argument("--envs-per-runner", type=int, default=8)
    p.add_argument("--actuation", default="pattern2")
    p.add_argument("--env-id", default="unicycle:unicycle/Balance-v1")
    # RLlib drops a sample that takes longer than this (60 s by default) and returns a result
    # without the runners' metrics: on a busy 2-core machine the first one can
    p.add_argument("--sample-timeout", type=float, default=600.0,
                   help="seconds an env runner may take for one iteration's samples")
    p.add_argument("--vectorize-mode", default="sync", choices=["sync", "vector_entry_point"])
    args = p.parse_args(argv)

    import ray
    import torch
    from ray.rllib.algorithms.ppo import PPOConfig

    # on 2 cores the learner's default 2 torch threads fight the env runner (3-37 s
    # iterations instead of 1.5 s were measured under other load)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    runtime_env, reason = ray_runtime_env()
    if reason:
        print(reason)
    ray.init(num_cpus=2, include_dashboard=False, runtime_env=runtime_env)
    config = (
        PPOConfig()
        .environment(args.env_id, env_config={"actuation": args.actuation})  # -v1: +-1 actions
        .env_runners(num_env_runners=args.runners, num_envs_per_env_runner=args.envs_per_runner,
                     gym_env_vectorize_mode=args.vectorize_mode,
                     sample_timeout_s=args.sample_timeout)
        .training(train_batch_size_per_learner=4000, minibatch_size=500, num_epochs=10,
                  lr=3e-4, gamma=0.99)
    )
    try:
        algo = config.build_algo()
    except IndexError as e:  # what RLlib's driver shows when no EnvRunner could build the env
        raise SystemExit(f"train_rllib.py: RLlib's env runners failed to create {args.env_id!r} "
                         f"(their traceback is printed above; RLlib reports it as {e!r})") from e
    for info in algo.env_runner_group.foreach_env_runner(probe, local_env_runner=False):
        print("runner env:", info)
    print(f"setup {time.perf_counter() - t0:.1f} s")
    for i in range(1, args.iters + 1):
        t = time.perf_counter()
        r = algo.train()
        er = r.get("env_runners")
        if not er:
            raise SystemExit(f"train_rllib.py: iteration {i} returned no samples: the env "
                             f"runners took longer than --sample-timeout "
                             f"({args.sample_timeout:g} s); raise it on a busy machine")
        print(f"iter {i}: return_mean {er.get('episode_return_mean', float('nan')):8.2f}  "
              f"len_mean {er.get('episode_len_mean', float('nan')):7.1f}  "
              f"env_steps {er['num_env_steps_sampled']}  "
              f"lifetime {r['num_env_steps_sampled_lifetime']}  {time.perf_counter() - t:.1f} s",
              flush=True)
    algo.stop()
    ray.shutdown()
    print(f"wall {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
