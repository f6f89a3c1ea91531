# PPO hyperparameters for the unicycle ids in rl-zoo3's format (docs/rl.md "rl-zoo3").
# The recipe of examples/train_ppo.py, which balanced 100/100 held-out episodes of Balance-v1
# (mean episode length 1000 from ~164 k steps on) and gave the Ride-v1 row of docs/rl.md:
# 16 envs, n_steps 256 (rollouts of 4096 steps), minibatches of 1024, 10 epochs, lr 3e-4,
# gamma 0.99, GAE 0.95, clip 0.2, no entropy bonus, VecNormalize of observations and rewards,
# a 64-64 MLP with initial log-std -0.5. Every registered id has an entry (rl-zoo3 would
# otherwise train an id it does not know on 1 env without normalization, silently). The -v0
# ids (actions in N m) get gymnasium's RescaleAction to a +-1 Box, which PPO's Gaussian policy
# assumes: the same env as -v1 to the policy. RideCommands-v1 and Path-v1 take Ride-v1's budget
# (commands that change, a path to follow: no tuned runs of their own yet).
unicycle/Balance-v1: &unicycle-ppo
  n_envs: 16
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.99}"
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"

unicycle/Ride-v1:
  <<: *unicycle-ppo
  n_timesteps: !!float 4e6

unicycle/RideCommands-v1:
  <<: *unicycle-ppo
  n_timesteps: !!float 4e6

unicycle/Path-v1:
  <<: *unicycle-ppo
  n_timesteps: !!float 4e6

unicycle/Balance-v0:
  <<: *unicycle-ppo
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

unicycle/Ride-v0:
  <<: *unicycle-ppo
  n_timesteps: !!float 4e6
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0
