# Variant of kitchen_kettle_held.yaml: the expert's Gaussian action noise at 0.1 instead of 0.03 (x 0.2 in its precise
# phases), executed and recorded, so the raw replay still reproduces the data exactly. Why: replayed from recorded
# starts, the closed-loop skills err by about 0.11 per action (abs), 4x the expert's noise (0.024 where it is free, 0.005
# where it is precise), so they leave the states the data shows. Noisier data shows the decoder the expert's own
# corrections from further off its path (as DART, whose clean labels the mean-squared loss makes unnecessary: the
# noise is zero-mean). Probed on 12 first draws: complete 0.67 at 0.03 and at 0.1, 0.08 at 0.2. Everything else as
# kitchen_kettle_held.yaml (experiments/motion_skills_2026-12-24 section 11).
base_config: kitchen_kettle_held.yaml
dataset:
  action_noise: 0.1
variants:
  # the kettle-held table's unsupervised motion-share row (same groups, extraction settings, budget and RL) on this data
  extract_cl_motion_parts3_no_qvel_12k_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the same with pretraining seed 1: a second library draw
  extract_cl_motion_parts3_no_qvel_12k_pretrain_seed1_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000, seed: 1, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the kettle-held table's replay-picked row (18k steps, select_by) on this data, two pretraining seeds
  # (experiments/motion_skills_2026-12-24 section 13)
  extract_cl_motion_parts3_no_qvel_18k_replay_picked_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 18000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  extract_cl_motion_parts3_no_qvel_18k_replay_picked_pretrain_seed1_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 18000, seed: 1, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
