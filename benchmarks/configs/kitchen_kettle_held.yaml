# Variant of kitchen.yaml (and of kitchen_short_retreats.yaml): half of the subtasks end without the retreat, as in
# kitchen_short_retreats.yaml, and a quarter of the kettle's plans (the kettle's only) end without the release as
# well, the kettle set down and still held; the next plan lets go and backs off first. Why
# (benchmarks/results/experiments/kettle_clearance_2026-12-22, sections 5 and 7): the skills' own kettle hands over
# set down but still held; held handovers of every subtask made that state work but cost the library accuracy
# everywhere (held-out error 0.0305 -> 0.0374). Cut only where the skills need it. Everything else as kitchen.yaml.
base_config: kitchen.yaml
dataset:
  short_retreats: 0.5
  held_handovers: {kettle: 0.25}
variants:
  extract_cl_subtasks_parts3_no_qvel_12k: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  extract_cl_subtasks_parts3_no_qvel_12k_alpha_d_05: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: 0.5}}
  # the actor stays the priors' copy for the first 30k env steps while the critics learn its values: the priors' mode
  # does 2.0-2.4 at 0 env steps, and every run so far fell to 0-1.0 within 10k
  extract_cl_subtasks_parts3_no_qvel_12k_alpha_d_05_actor_30k: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: 0.5, actor_learning_starts: 30000}}
  # alpha_d tuned toward a skill KL of 0.05 per skill (about 1 nat of true KL over the 21 skills): at 60k the
  # actor_30k run had collapsed onto one skill (pi 1.0 on a skill of prior 0.004 at every decision, return 0.0)
  extract_cl_subtasks_parts3_no_qvel_12k_auto_alpha_d: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05}}
  # as ..._auto_alpha_d with 0.95 per decision: a skill that does nothing costs (1 - gamma) V, 0.02 at gamma 0.99
  # (V ~ 2 after two subtasks), less than the critics' errors, which let seed 2 fall from 4.0 at 150k to 2.0 at 300k
  extract_cl_subtasks_parts3_no_qvel_12k_auto_alpha_d_gamma095: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95}}
  # the same with a lower skill-KL target: seed 1 of the 0.05 run stayed at 2.0 through 150k, looping on a skill of
  # prior 0.01-0.02 that its critics overvalued; a target of 0.02 holds the policy closer to the priors
  extract_cl_subtasks_parts3_no_qvel_12k_auto_alpha_d_kl02: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02}}
  # the same library (same seed and budget), its epoch picked by replay instead of by the held-out reconstruction
  # error: the closed-loop skills' replay fell from 12k to 36k steps while that error fell by a third
  # (kettle_clearance_2026-12-22 section 4); every 25 epochs (~1.1k steps) the skills replay each subtask of the
  # dataset's last 10 episodes from its recorded start
  extract_cl_subtasks_parts3_no_qvel_12k_replay_picked: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}}
  # picked by replay over 18k steps: at 12k the replay was still improving (its last validation was its best); this
  # one continues the 12k run's checkpoints (copied into its run folder: max_steps is not in their fingerprint)
  extract_cl_subtasks_parts3_no_qvel_18k_replay_picked: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 18000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}}
  # the same run continued to 36k steps (the 18k run's checkpoints copied into its folder), still picked by replay
  extract_cl_subtasks_parts3_no_qvel_36k_replay_picked: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 36000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}}
  # as ..._18k_replay_picked, each check replaying the dataset's last 40 episodes instead of 10: with 10 (~38
  # subtasks) the validation's standard error (~7 points) is as large as the differences between the checked epochs
  extract_cl_subtasks_parts3_no_qvel_18k_replay_picked_val40: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 18000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 40, every_epochs: 25}}
  # as ..._12k_replay_picked, the decoder trained on states with Gaussian noise of std 0.02 (the replay's states
  # leave the recorded ones by 0.01-0.03 per robot joint within a skill)
  extract_cl_subtasks_parts3_no_qvel_12k_replay_picked_obs_noise: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_noise: 0.02, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}}
  # as ..._12k_replay_picked, validating and saving a moving average of the weights (decay 0.999: ~1,000 steps)
  extract_cl_subtasks_parts3_no_qvel_12k_replay_picked_ema: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, ema_decay: 0.999, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}}
  # RL on that library, as ..._auto_alpha_d
  extract_cl_subtasks_parts3_no_qvel_18k_replay_picked_auto_alpha_d: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 18000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05}}
  # SPiRL on this world, for the comparison with the gamma-0.95 rows: the closed-loop decoder with the same inputs (no
  # joint velocities) and pretraining budget as their library; SPiRL's own RL settings (one skill, alpha tuned toward
  # 0.5 nats per argument dim, 0.99 per decision as its authors ran it)
  spirl_cl_no_qvel_12k: {base: spirl_cl, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  # as ..._gamma095, the actor's and the target's values from one sampled skill's argument for all heads (the paper's
  # single sample, per_skill_args: false) instead of one argument per skill: with K = 21 skills and the authors'
  # critic (argument at the input) every update runs its four 256-wide layers after the input 21 times, and the
  # gamma-0.95 rows trained at 37-42 env steps/s (2,400-2,700 s per 100k, more than 1/3 of SAC's 2,991)
  extract_cl_subtasks_parts3_no_qvel_12k_auto_alpha_d_gamma095_single_arg: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95, per_skill_args: false}}
  # as ..._single_arg with every skill kept within a ratio 1e-4 of its prior (PriorSAC's skill_ratio_floor): seed 3
  # of that row sat on a skill of prior 0.005 with pi 1.000000 from 70k to 300k while alpha_d climbed to 11.3, the
  # gradients through its saturated softmax ~e^-50 (experiments/single_sample_default_2026-12-24 section 4); continued
  # from its 300k checkpoint with the floor it was back on the prior's skill within 10k (experiments/skill_floor_2026-12-24)
  extract_cl_subtasks_parts3_no_qvel_12k_auto_alpha_d_gamma095_single_arg_floor4: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # EXTRACT's own skills on this world with the RL settings of the row above: the default extraction (state
  # embedder, K-means, K = 8 clusters) instead of the data's subtask labels, the same decoder inputs, budget and RL
  extract_cl_no_qvel_12k_auto_alpha_d_gamma095_single_arg: {base: extract_cl, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95, per_skill_args: false}}
  # as ..._single_arg_floor4 with skills EXTRACT finds without labels: K-means (K = 7) over which object moves around
  # each step (ClusterConfig diff: motion, sb3_extract.offline.motion) of the state embedder's object columns
  # (sb3_extract.envs.kitchen.subtask_object_columns()), each cluster cut into 3 parts as the labelled row's subtasks.
  # The default extraction's K = 8 clusters of state differences stayed at 1.0 (NMI with the subtask labels 0.45);
  # these follow the subtasks (NMI 0.80, each object its own cluster; experiments/motion_skills_2026-12-24)
  extract_cl_motion_parts3_no_qvel_12k_auto_alpha_d_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the same library and settings with a skill-KL target of 0.02 instead of 0.05 (the policy held closer to the priors):
  # of the row above's five seeds, seed 0 never had the burner rewarded (greedy, pi 0.85, on skills worth nothing after
  # the kettle, prior 0.45) and seed 4 lost it to an over-valued skill of prior 0.17 (experiments/motion_skills_2026-12-24
  # section 4); both are choices far from the priors, which give the burner 1/4-1/3 there
  extract_cl_motion_parts3_no_qvel_12k_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the open-loop decoder on the same extraction, pretraining budget and RL settings as the row above (the paper's
  # decoder, no state input): [closed-loop]'s like-for-like pair (replay, throughput, RL)
  extract_motion_parts3_12k_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # [bench-v2]'s ablations on this world (experiments/ablations_2026-12-24): the paper's embedder ablation (state vs
  # proprio vs action differences) and K in {3, 5, 8, 15} on EXTRACT's own extraction (the row ..._single_arg above:
  # state embedder, K-means, K = 8), and K on the motion-share row (K = 7 there: one cluster per object group)
  extract_cl_no_qvel_12k_auto_alpha_d_gamma095_single_arg_embed_proprio: {base: extract_cl, embedder: proprio, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95, per_skill_args: false}}
  extract_cl_no_qvel_12k_auto_alpha_d_gamma095_single_arg_embed_action: {base: extract_cl, embedder: action, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95, per_skill_args: false}}
  extract_cl_no_qvel_12k_auto_alpha_d_gamma095_single_arg_k3: {base: extract_cl, cluster: {n_skills: 3, seed: 0}, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95, per_skill_args: false}}
  extract_cl_no_qvel_12k_auto_alpha_d_gamma095_single_arg_k5: {base: extract_cl, cluster: {n_skills: 5, seed: 0}, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95, per_skill_args: false}}
  extract_cl_no_qvel_12k_auto_alpha_d_gamma095_single_arg_k15: {base: extract_cl, cluster: {n_skills: 15, seed: 0}, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.05, gamma: 0.95, per_skill_args: false}}
  extract_cl_motion_parts3_no_qvel_12k_auto_alpha_d_kl02_gamma095_single_arg_floor4_k3: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 3, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  extract_cl_motion_parts3_no_qvel_12k_auto_alpha_d_kl02_gamma095_single_arg_floor4_k5: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 5, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  extract_cl_motion_parts3_no_qvel_12k_auto_alpha_d_kl02_gamma095_single_arg_floor4_k9: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 9, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  extract_cl_motion_parts3_no_qvel_12k_auto_alpha_d_kl02_gamma095_single_arg_floor4_k15: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 15, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the motion row with pretraining seed 1: a second library draw on this data (seed 0, `_06d883c135`, replays 71 %;
  # on the finished-plans data two draws replay 63 % and 59 %, experiments/motion_skills_2026-12-24 section 9)
  extract_cl_motion_parts3_no_qvel_12k_pretrain_seed1_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 12000, seed: 1, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the motion row's library picked by replay (select_by, as the labelled rows' 77 %) over 18k steps: [closed-loop]'s
  # 80 % replay target on skills found without labels (experiments/motion_skills_2026-12-24 section 10)
  extract_cl_motion_parts3_no_qvel_18k_replay_picked_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 18000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the same with pretraining seed 1: a second draw of the replay pick (seed 0 replays 83 %)
  extract_cl_motion_parts3_no_qvel_18k_replay_picked_pretrain_seed1_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract_cl, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 18000, seed: 1, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the open-loop twin of the replay-picked row (same extraction, 18k steps, pick and seed): [closed-loop]'s
  # open loop beside the closed loop at the same pretraining budget (experiments/motion_skills_2026-12-24 section 13)
  extract_motion_parts3_18k_replay_picked_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 18000}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the open-loop twin with a 10-d argument, with VAE beta 1e-4, and pretrained 48k steps (the authors' budget): is it the
  # argument's size or the training that holds the open loop at 54 %? (experiments/open_loop_tolerance_2026-12-25)
  extract_motion_parts3_18k_replay_picked_auto_alpha_d_kl02_gamma095_single_arg_floor4_z10: {base: extract, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {z_dim: 10, max_steps: 18000}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  extract_motion_parts3_18k_replay_picked_auto_alpha_d_kl02_gamma095_single_arg_floor4_beta1e4: {base: extract, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {beta: 1.0e-4, max_steps: 18000}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  extract_motion_parts3_48k_replay_picked_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 48000}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the open-loop twin with a twice as wide decoder LSTM (hidden 256): is it the decoder's capacity? (same experiment)
  extract_motion_parts3_18k_replay_picked_auto_alpha_d_kl02_gamma095_single_arg_floor4_h256: {base: extract, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {hidden_dim: 256, max_steps: 18000}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
