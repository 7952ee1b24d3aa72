# Variant of kitchen.yaml (and of kitchen_short_retreats.yaml): a quarter of the subtasks end without the retreat, another quarter without
# the release as well (dataset.held_handovers), the hand still holding what it set down; the next plan lets go and
# backs off first. Why (benchmarks/results/experiments/kettle_clearance_2026-12-22, section 5): the skills' own
# kettle hands over with the kettle set down but still grasped, a state no subtask of the short-retreat data begins
# from. Everything else as kitchen.yaml.
base_config: kitchen.yaml
dataset:
  short_retreats: 0.25
  held_handovers: 0.25
variants:
  extract_cl_subtasks_parts3_no_qvel_12k: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  extract_cl_subtasks_parts3_no_qvel_12k_alpha_d_05: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: 0.5}}
