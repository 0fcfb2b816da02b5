# PPO hyperparameters of DiffDrive's two tasks for rl-baselines3-zoo (pip install -e ".[train,zoo]"):
#
#   python -m rl_zoo3.train --algo ppo --env DiffDrive-v0 --gym-packages diffdrive_env \
#       --conf-file baselines/zoo/ppo.yml --num-threads 1 --seed 0 --log-folder logs
#
# (--env DiffDriveNav-v0 for navigation; `--conf-file baselines.zoo` reads this file from an
# installed package, wherever it is run.) The values are those of diffdrive-train's PPOConfig
# (baselines/train.py), with which the shipped roam policy was trained
# (baselines/models/ppo_diffdrive.json: diffdrive-train --timesteps 1000000 --seed 0).
# diffdrive-train steps its 64 robots in one batched env; rl_zoo3 steps 64 single envs one by
# one in SB3's DummyVecEnv: 64 envs x 32 steps = 2,048 transitions per rollout.
# Not reproduced here: diffdrive-train's scene mix (3 clutter : 1 paper room from random start
# poses; rl_zoo3 gives every env the same env_kwargs, so all are clutter), its evaluation
# on seeds 1000 x SEED + 500 + k and its export to numpy (baselines.ppo.export_actor takes the
# saved model: PPO.load(".../DiffDrive-v0.zip")).

DiffDrive-v0:
  policy: 'MlpPolicy'                  # PPOConfig / make_ppo: SB3's MlpPolicy (tanh)
  n_timesteps: !!float 1e6             # docs/guides/train-ppo.md: the roam command's --timesteps
  n_envs: 64                           # PPOConfig.num_envs
  n_steps: 32                          # PPOConfig.n_steps: 64 x 32 = 2,048 per rollout
  batch_size: 1024                     # PPOConfig.batch_size
  n_epochs: 5                          # PPOConfig.n_epochs
  learning_rate: !!float 3e-4          # PPOConfig.learning_rate (constant, no schedule)
  gamma: 0.99                          # PPOConfig.gamma
  gae_lambda: 0.95                     # PPOConfig.gae_lambda
  clip_range: 0.2                      # PPOConfig.clip_range
  ent_coef: 0.0                        # PPOConfig.ent_coef
  normalize: false                     # diffdrive-train uses no VecNormalize (bounded obs)
  policy_kwargs: "dict(net_arch=[64, 64])"  # PPOConfig.net_arch
  env_kwargs:
    scene: clutter                     # PPOConfig.scenes: 3 of 4 training envs are clutter

# Navigation: the same PPO values. diffdrive-train --task nav first clones the scripted
# GoToGoal into the actor and then fine-tunes it (baselines.train.nav_config: learning rate
# 1e-4, exploration std 0.082, the reward normalised, the critic trained alone for its first 3
# rollouts, rollouts of 16,384 in 4 epochs of minibatches of 4,096, on 32 batched robots, with
# the geodesic progress and a drift term in the training reward); rl_zoo3 has no such
# warm start, so this entry is plain PPO with the roam values (version 0.3's roam values, 4 x
# 512 steps and 256 x 10 epochs, learned no navigation in 1.5 M steps: docs/guides/train-ppo.md):
# a starting point to tune, not the shipped nav policy's recipe.
# All envs use the default robot (diffdrive-train's nav envs are half realistic).
DiffDriveNav-v0:
  policy: 'MlpPolicy'                  # as DiffDrive-v0
  n_timesteps: !!float 1.6e6           # docs/guides/train-ppo.md: the nav command's --timesteps
  n_envs: 64                           # PPOConfig.num_envs
  n_steps: 32                          # PPOConfig.n_steps
  batch_size: 1024                     # PPOConfig.batch_size
  n_epochs: 5                          # PPOConfig.n_epochs
  learning_rate: !!float 3e-4          # PPOConfig.learning_rate (1e-4 only after the clone)
  gamma: 0.99                          # PPOConfig.gamma
  gae_lambda: 0.95                     # PPOConfig.gae_lambda
  clip_range: 0.2                      # PPOConfig.clip_range
  ent_coef: 0.0                        # PPOConfig.ent_coef
  normalize: false                     # as DiffDrive-v0
  policy_kwargs: "dict(net_arch=[64, 64])"  # PPOConfig.net_arch
  env_kwargs:
    scene: clutter                     # PPOConfig.scenes (DiffDriveNav-v0's default scene too)
