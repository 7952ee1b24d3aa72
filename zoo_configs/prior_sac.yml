# Default hyperparameters. This file ships inside the package (sb3_extract/zoo_configs/) and
# `python -m sb3_extract.zoo` uses it when no -conf is given; zoo_configs/ of the repository holds the same file
# to copy, edit and pass with -conf FILE.yml.
#
# rl-zoo3 hyperparameters of PriorSAC (EXTRACT's skill-based SAC). Run with the launcher, which registers
# `prior_sac` in rl-zoo3 and checks the skill library before training:
#
#   python -m sb3_extract.zoo train --env sb3_extract/KitchenMKBL-v0 -n 100000 -f logs
#   python -m sb3_extract.zoo enjoy --env sb3_extract/KitchenMKBL-v0 -f logs --no-render
#
# n_timesteps counts ENVIRONMENT steps (the sum of the executed skills' lengths), as in the paper's plots;
# learning_starts and --eval-freq count environment steps too; buffer_size, train_freq and gradient_steps count
# skill decisions.
# rl-zoo3 builds each env as SkillEnvWrapper(Monitor(gym.make(env_id))): Monitor sees the low-level steps, so
# the logged episode returns and lengths are in environment steps. `enjoy` rebuilds the same wrapped env from the
# run's saved config.yml, so the library path below must still point at the library (relative paths are read
# from the folder you run the command in).

# The paper's kitchen target task (microwave -> kettle -> bottom burner -> light switch, 280 steps), on the
# 59-d state observation, with the library `sb3-extract demo` writes.
sb3_extract/KitchenMKBL-v0:
  n_timesteps: !!float 3e6          # the paper's budget; pass -n for a shorter run
  policy: SkillPolicy
  env_wrapper:
    - sb3_extract.SkillEnvWrapper:
        library: runs/demo/library
        gamma: 0.99                 # only for info["discounted_return"]; must equal `gamma` below with smdp: true
  gamma: 0.99                       # per skill decision (the authors' code); with smdp: true it is per env step
  learning_rate: !!float 3e-4
  buffer_size: 50000                # decisions
  batch_size: 256
  learning_starts: 1000             # environment steps (PriorSAC counts env steps)
  train_freq: 1
  gradient_steps: 1
  tau: 0.005
  alpha_d: 0.1                      # weight of KL(pi_d || p_d), the skill prior (paper, kitchen)
  alpha_z: 0.01                     # weight of KL(pi_z || p_z), the argument prior (paper, kitchen)
  kl_reduction: mean                # the KLs averaged over skills / argument dims: the scale of the paper's alphas
  smdp: false                       # plain reward sum, gamma per decision (authors); true: gamma^tau, gamma per env step (~0.9996)
  skill_ratio_floor: !!float 1e-4   # every skill keeps >= 1e-4 x its prior probability: a saturated skill choice can come back (null: the authors')
  policy_kwargs: "dict(net_arch=[256, 256, 256, 256, 256], arg_layer=0)"   # the authors' critic: 5 x 256, z at the input

# Images instead of states (64x64, 4 stacked frames, the paper's setting) would add the pixel wrapper first and
# use a library pretrained on frames, e.g.
#   env_wrapper:
#     - sb3_extract.envs.pixels.KitchenPixelObservation: {width: 64, height: 64, frame_stack: 4}
#     - sb3_extract.SkillEnvWrapper: {library: runs/demo-pixels/library, gamma: 0.99}
#   policy: CnnSkillPolicy
