# Variant of kitchen_kettle_held.yaml: each episode recorded on to the end of its last subtask's plan
# (`finish_last_plan`). Why (benchmarks/results/experiments/finished_plans_2026-12-23): the episodes end at the step
# their order counts done, so every episode's last subtask (the light switch in 20 of its 28 attempts in the first 40
# episodes) stops just inside the completion threshold and its last skill window is cut short there; replayed from
# their recorded starts the closed-loop skills complete 81 % of the earlier subtasks and 26 % of the last ones.
# Measured on it (same experiment, sections 5-6): the 12k held-out-picked library replays 81 % on 20 episodes
# (kettle-held data: 67 %; 73 % strict on 40), the 18k replay-picked one 60 % (71 %); one run each. Everything else as kitchen_kettle_held.yaml.
base_config: kitchen_kettle_held.yaml
dataset:
  finish_last_plan: true
variants:
  # the best replay recipe on the kettle-held data (its ..._18k_replay_picked): 18k steps, the epoch whose skills
  # miss the fewest subtasks of the dataset's last 10 episodes, checked every 25 epochs
  extract_cl_subtasks_parts3_no_qvel_18k_replay_picked: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 18000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}}
  # the kettle-held table's best RL setting (its ..._12k_auto_alpha_d_gamma095) on this data
  extract_cl_subtasks_parts3_no_qvel_12k_auto_alpha_d_gamma095: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95}}
  # the same over the replay-picked library above
  extract_cl_subtasks_parts3_no_qvel_18k_replay_picked_auto_alpha_d_gamma095: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 18000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95}}
  # the kettle-held table's 3-of-4 row (its ..._gamma095_single_arg) on this data: one argument sample for all heads
  extract_cl_subtasks_parts3_no_qvel_12k_auto_alpha_d_gamma095_single_arg: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95, per_skill_args: false}}
  # the kettle-held table's unsupervised motion-share row (its ..._motion_..._kl02_..._floor4, same groups, extraction
  # settings, budget and RL) on this data: is its light switch's replay (0/9 as an episode's last subtask) the cut window?
  extract_cl_motion_parts3_no_qvel_12k_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the same with pretraining seed 1: a second library draw (seed 0 replays the kettle in 2 of 16 attempts, where the
  # same recipe on the cut data did 13 of 16)
  extract_cl_motion_parts3_no_qvel_12k_pretrain_seed1_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000, seed: 1, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the kettle-held table's replay-picked motion row (18k steps, select_by) on this data: on the cut data it replays
  # 89 % of the earlier subtasks and 29 % of the last ones (40 episodes), and this data is what the last ones need
  extract_cl_motion_parts3_no_qvel_18k_replay_picked_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 18000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the same picked on 20 validation episodes instead of 10: a pick less at the mercy of its sample (a miss rate
  # near 0.3 on 10 episodes, about 40 attempts, has a standard error of 0.07, as large as the epochs' differences)
  extract_cl_motion_parts3_no_qvel_18k_replay_picked20_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 18000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 20, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
