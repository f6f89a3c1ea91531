"""Learning through the simulator's exact gradients, and the policies' SB3 export (needs
PyTorch: `unicycle[torch]`).

`import unicycle` does not import this package (nor torch). Pieces, each importable alone:

- `unicycle.learn.jax_shac`, `unicycle.learn.jax_ppo`: SHAC (Xu et al., ICLR 2022; APG
  without its critic) and PPO in JAX on the functional env, one jitted iteration each
  (`python -m unicycle.learn train`); `SHACConfig`, SHAC's hyperparameters;
- `unicycle.learn.robust`: the training conditions inside their rollouts (action delay,
  observation noise, parameter randomization, pushes);
- `unicycle.learn.export`: `export_sb3`, which writes a policy as a Stable-Baselines3 PPO zip
  and its VecNormalize pickle, the JAX layers loaded into SB3's MlpPolicy;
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
