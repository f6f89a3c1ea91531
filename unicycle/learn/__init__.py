"""Learning through the simulator's exact gradients (needs PyTorch: `unicycle[torch]`).

`import unicycle` does not import this package (nor torch). Pieces, each importable alone:

- `unicycle.learn.task`: the Balance/Ride observation, reward, torque mapping and fall test of
  `csrc/lanes/task.inl`, restated in torch so they can be differentiated (tested against the C
  kernel to rounding: tests/test_learn.py);
- `unicycle.learn.sim`: `DiffEnv`, many envs in one `EnvBatch` whose step is a
  `torch.autograd.Function` (exact backward through the step: `unicycle.torch.step`'s VJP when
  it exists, else the core's forward-mode step Jacobians `Batch.step_jacobians`);
- `unicycle.learn.shac`: SHAC (Xu et al., ICLR 2022), short-horizon actor-critic through that
  step, and `export_sb3`, which writes the actor as a Stable-Baselines3 PPO zip;
- `unicycle.learn.jax_shac`, `unicycle.learn.jax_ppo`: SHAC (APG) and PPO in JAX on the
  functional env, one jitted iteration each (`python -m unicycle.learn train`);
- `unicycle.learn.evaluate`: a policy (an SB3 zip or a built-in expert) scored on seeded
  episodes of a registered id, the numbers docs/rl.md reports (`examples/evaluate.py` is its
  command line);
- `unicycle.learn.dagger`: the DAgger loop of the imitation examples
  (`examples/train_ride_dagger.py`, `examples/train_path_dagger.py`).
"""

try:
    import torch  # noqa: F401
except ImportError as e:  # pragma: no cover - exercised only without torch
    raise ImportError("unicycle.learn needs PyTorch: pip install 'unicycle[torch]'") from e
