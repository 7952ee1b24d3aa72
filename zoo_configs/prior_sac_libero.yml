# Default hyperparameters. This file ships inside the package (sb3_extract/zoo_configs/) and
# `python -m sb3_extract.zoo` uses it when no -conf is given; zoo_configs/ of the repository holds the same file
# to copy, edit and pass with -conf FILE.yml.
#
# rl-zoo3 hyperparameters of PriorSAC on the LIBERO-style, language-conditioned robosuite tasks (EXTRACT's second
# benchmark, run on robosuite scenes that need no downloaded assets). See docs/libero.md for making the library:
#
#   python -m sb3_extract.zoo train --env sb3_extract/RobosuiteLiftLanguage-v0 -n 100000 -f logs
#   python -m sb3_extract.zoo enjoy --env sb3_extract/RobosuiteLiftLanguage-v0 -f logs --no-render
#
# Observations are {"image": (6, 84, 84) uint8 agentview, 2 stacked frames; "state": 19-d; "language": 384-d
# all-MiniLM-L6-v2 embedding of the task instruction}; the library's priors, encoder and decoder all take the
# instruction (pretrained with obs_type=both, frame_stack=2, language_cond=true), and SkillEnvWrapper hands the
# "language" key to the decoder. The paper's LIBERO settings: alpha_d = alpha_z = 0.1, skills up to 40 steps.
# n_timesteps counts ENVIRONMENT steps; buffer_size, learning_starts, train_freq, gradient_steps count decisions.
# With the camera, robosuite Lift runs about 20-45 steps/s on 2 CPU cores: 100k steps take about an hour of
# simulation alone.

sb3_extract/RobosuiteLiftLanguage-v0:
  n_timesteps: !!float 1e6
  policy: MultiInputSkillPolicy
  env_wrapper:
    - sb3_extract.SkillEnvWrapper:
        library: runs/robosuite-lift/finetune/library
        gamma: 0.99                 # must equal `gamma` below (semi-MDP discounting)
        cond_key: language          # the Dict observation key holding the instruction embedding
  gamma: 0.99
  learning_rate: !!float 3e-4
  buffer_size: 50000                # decisions
  batch_size: 256
  learning_starts: 500              # decisions
  train_freq: 1
  gradient_steps: 1
  tau: 0.005
  alpha_d: 0.1                      # weight of KL(pi_d || p_d) (paper, LIBERO)
  alpha_z: 0.1                      # weight of KL(pi_z || p_z) (paper, LIBERO)
  smdp: true
  policy_kwargs: "dict(net_arch=[256, 256])"

sb3_extract/RobosuiteStackLanguage-v0:
  n_timesteps: !!float 1e6
  policy: MultiInputSkillPolicy
  env_wrapper:
    - sb3_extract.SkillEnvWrapper:
        library: runs/robosuite-stack/finetune/library
        gamma: 0.99
        cond_key: language
  gamma: 0.99
  learning_rate: !!float 3e-4
  buffer_size: 50000
  batch_size: 256
  learning_starts: 500
  train_freq: 1
  gradient_steps: 1
  tau: 0.005
  alpha_d: 0.1
  alpha_z: 0.1
  smdp: true
  policy_kwargs: "dict(net_arch=[256, 256])"
