# Ablations of `python benchmarks/run.py` (issue [bench-v2]): the kitchen settings with one change each.
#   python benchmarks/run.py --config benchmarks/configs/ablations.yaml --table ablations \
#       --methods extract_kl_sum,extract_smdp,extract_critic_01 --seeds 0 --env-steps 150000 --out benchmarks/results
# Each variant is its base's section with the keys below merged over it; variants that keep the base's pretrain,
# cluster and embedder reuse its cached library (same --out). The baseline row is `extract` in kitchen.csv.
base_config: kitchen.yaml
variants:
  # each [faithful] change switched back alone (the 0.1 behaviour)
  extract_kl_sum: {base: extract, algo: {kl_reduction: sum}}                  # KLs summed: 8x / 5x stronger
  extract_smdp: {base: extract, algo: {smdp: true}}                           # 0.99 per env step, not per decision
  extract_critic_01: {base: extract, algo: {policy_kwargs: {net_arch: [256, 256], arg_layer: 1}}}  # 0.1's critic
  extract_threshold_09: {base: extract, wrapper: {progress_threshold: 0.9}}   # stop a skill at progress 0.9
  extract_teacher_forcing: {base: extract, pretrain: {decoder_training: teacher_forcing}}  # new library
  extract_short_pretrain: {base: extract, pretrain: {max_steps: 800}}         # 0.1's budget: new library
  # a lever for the third subtask: nearer the authors' ~50k gradient steps (the 24k library was still improving)
  extract_long_pretrain: {base: extract, pretrain: {max_steps: 44000}}        # new library
  extract_long_pretrain_alpha_d_001: {base: extract, pretrain: {max_steps: 44000}, algo: {alpha_d: 0.01}}  # + weaker skill KL
  # [closed-loop]'s copycat test: the closed-loop decoder without the robot's joint velocities (obs[9:18]), which
  # under velocity control reveal the previous action (row extract_cl in kitchen.csv is the same with them)
  extract_cl_no_qvel: {base: extract_cl, pretrain: {decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  # both with half the pretraining (12k steps), to fit RL to 150k into one session on 2 CPU cores
  extract_cl_12k: {base: extract_cl, pretrain: {max_steps: 12000}}
  extract_cl_no_qvel_12k: {base: extract_cl, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  # arguments a state-conditioned prior can predict? (a 10x stronger VAE KL, or a 2-d z), short 6k-step libraries
  extract_cl_no_qvel_beta_001_6k: {base: extract_cl, pretrain: {max_steps: 6000, beta: 0.01, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  extract_cl_no_qvel_z2_6k: {base: extract_cl, pretrain: {max_steps: 6000, z_dim: 2, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  # arguments pulled toward what the prior predicts (prior_kl_weight gamma = 10 x beta), 12k steps as extract_cl_no_qvel_12k
  extract_cl_no_qvel_prior_kl_12k: {base: extract_cl, pretrain: {max_steps: 12000, prior_kl_weight: 0.01, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  # the closed-loop priors cannot sequence the skills in the target's context (docs/benchmarks.md item 9): a 10x weaker
  # skill KL lets the policy overrule the skill prior (same 12k library as extract_cl_no_qvel_12k)
  extract_cl_no_qvel_12k_alpha_d_001: {base: extract_cl, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: 0.01}}
  # the argument prior reads the joint velocities (docs/benchmarks.md item 10): priors without them, decoder too
  extract_cl_no_qvel_prior_no_qvel_12k: {base: extract_cl, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17], prior_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  # z spends itself on the skill's first action (docs/benchmarks.md item 11): start each skill from the action executed
  # before it (start_from_previous_action), otherwise as extract_cl_no_qvel_12k
  extract_cl_no_qvel_prev_action_12k: {base: extract_cl, pretrain: {max_steps: 12000, start_from_previous_action: true, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  # arguments a prior blind to the joint velocities can propose (prior_kl_weight toward it, so it cannot propose "keep
  # moving as now"), the motion's continuity carried by the previous action instead of z
  extract_cl_prev_action_blind_prior_kl_12k: {base: extract_cl, pretrain: {max_steps: 12000, start_from_previous_action: true, prior_kl_weight: 0.01, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17], prior_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  # the same for the paper's open-loop decoder (12k: half the benchmark library's pretraining)
  extract_prev_action_12k: {base: extract, pretrain: {max_steps: 12000, start_from_previous_action: true}}
  # a 3x stronger skill KL (alpha_d 0.3, averaged): keeps RL's kettle on the prior's skills, whose finish leaves the
  # arm in the data's posture (docs/benchmarks.md item 12: the policy finishes the kettle with a skill of prior 0.02)
  extract_alpha_d_03: {base: extract, algo: {alpha_d: 0.3}}
  # the paper's appendix ablation: what the clustering embeds (state is the default)
  extract_embed_proprio: {base: extract, embedder: proprio}
  extract_embed_action: {base: extract, embedder: action}
  # the paper's K ablation (K = 8 is the default)
  extract_k3: {base: extract, cluster: {n_skills: 3}}
  extract_k5: {base: extract, cluster: {n_skills: 5}}
  extract_k15: {base: extract, cluster: {n_skills: 15}}
  # an upper bound for the extraction (docs/benchmarks.md item 15): skills from the data's subtask labels instead
  # of clusters, each subtask's 30-step windows as 3 skills (its first, second, and third and later windows)
  extract_subtasks_parts3: {base: extract, skills_from: subtasks, parts: 3}
  # the same with a stronger skill KL: averaged over 21 skills, alpha_d 0.1 pulls toward the prior 21/8 times less
  # than over the default's 8 (0.26 is the default's strength); 0.5 is about twice it, so the policy keeps the data's
  # three-part kettle instead of its own shortcut (item 15)
  extract_subtasks_parts3_alpha_d_05: {base: extract, skills_from: subtasks, parts: 3, algo: {alpha_d: 0.5}}
  # closed-loop skills on the subtask skills (item 15's lever 2): the decoder sees the state without the joint
  # velocities (the copycat test's decoder), so a skill can correct from postures its open-loop code never saw
  extract_cl_subtasks_parts3_no_qvel_12k: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  # the same with the labels cut at the rewards (skills_from: rewards): the expert's steps after a reward (putting
  # the object down, backing off) start the next subtask's skill, so the burner's skills start where RL's kettle
  # reward leaves the arm, not 22 steps later where the expert begins the burner (closed_loop_subtasks_2026-12-22)
  extract_cl_rewards_parts3_no_qvel_12k: {base: extract_cl, skills_from: rewards, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  # RL on the closed-loop subtask skills with alpha_d 0.1 collapses onto one skill of prior 0.006 (flat Q ~1.5, return
  # 0 from 110k): alpha_d 0.5 as extract_subtasks_parts3_alpha_d_05, on the reward-cut library above
  extract_cl_rewards_parts3_no_qvel_12k_alpha_d_05: {base: extract_cl, skills_from: rewards, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: 0.5}}
  # the collapse's lever on the subtask-label library itself (same library as extract_cl_subtasks_parts3_no_qvel_12k)
  extract_cl_subtasks_parts3_no_qvel_12k_alpha_d_05: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: 0.5}}
  # the steps after each reward as skills of their own ("finish k", skills_from: finishes): the motions the next
  # subtask needs and nothing rewards (closed_loop_subtasks_2026-12-22, section 6); 6k steps to fit one session
  extract_cl_finishes_parts3_no_qvel_6k: {base: extract_cl, skills_from: finishes, parts: 3, pretrain: {max_steps: 6000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  # the subtask skills pretrained 36k steps (the authors' budget is ~50-60k): both continue their shorter runs'
  # checkpoints (max_steps is not part of a checkpoint's fingerprint), for [closed-loop]'s replay at equal budgets
  extract_cl_subtasks_parts3_no_qvel_36k: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 36000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  extract_subtasks_parts3_36k: {base: extract, skills_from: subtasks, parts: 3, pretrain: {max_steps: 36000}}
