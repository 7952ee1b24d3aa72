# Default hyperparameters. This file ships inside the package (sb3_extract/zoo_configs/) and
# `python -m sb3_extract.zoo` uses it when no -conf is given; zoo_configs/ of the repository holds the same file
# to copy, edit and pass with -conf FILE.yml.
#
# rl-zoo3 hyperparameters of the flat SAC baseline on the same kitchen target task (no skills, 9-d joint
# velocity actions at every step). n_timesteps and all step counts are environment steps here.
#
#   python -m sb3_extract.zoo train --algo sac --env sb3_extract/KitchenMKBL-v0 -n 100000 -f logs
#   python -m sb3_extract.zoo enjoy --algo sac --env sb3_extract/KitchenMKBL-v0 -f logs --no-render
#
# (the launcher picks this file for `--algo sac` when no -conf is given; plain rl-zoo3 works as well:
#  python -m rl_zoo3.train --algo sac --env sb3_extract/KitchenMKBL-v0 --gym-packages sb3_extract -conf zoo_configs/sac.yml)

sb3_extract/KitchenMKBL-v0:
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  gamma: 0.99
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 1
  tau: 0.005
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[256, 256])"
