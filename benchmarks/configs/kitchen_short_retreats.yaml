# Variant of kitchen.yaml: half of the scripted expert's subtasks end without its retreat (dataset.short_retreats),
# the hand left at the handle it has let go, and the next subtask's plan then backs it off first (plans.CLEAR_RADIUS).
# Why (benchmarks/results/experiments/kettle_clearance_2026-12-22): from the expert's state beside the put-down kettle
# the burner fails because its first move sweeps the kettle (expert's plan 0.44, cleared first 0.97), and the skills,
# which only ever saw the burner begun from the retreated arm, get 0.00 from there. Do skills learnt from data that
# also begins subtasks where a release leaves the arm chain the kettle and the burner? Everything else as kitchen.yaml.
base_config: kitchen.yaml
dataset:
  short_retreats: 0.5
variants:
  # the closed-loop subtask skills of ablations.yaml (same names, keyed apart by the dataset)
  extract_cl_subtasks_parts3_no_qvel_12k: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}}
  extract_cl_subtasks_parts3_no_qvel_12k_alpha_d_05: {base: extract_cl, skills_from: subtasks, parts: 3, pretrain: {max_steps: 12000, decoder_obs_exclude: [9, 10, 11, 12, 13, 14, 15, 16, 17]}, algo: {alpha_d: 0.5}}
