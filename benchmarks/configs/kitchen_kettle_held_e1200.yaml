# Variant of kitchen_kettle_held.yaml with twice the episodes (1,200; its first 600 are that data's, episode for
# episode: one seed per episode). Why: the open-loop library of the picked row errs by 0.039 on its training windows
# and 0.053 on held-out ones (0.025 vs 0.045 at 48k steps), a generalisation gap, and [faithful]'s 80 % replay needs
# an error near 0.02 (experiments/open_loop_tolerance_2026-12-25). Does more data close the gap?
base_config: kitchen_kettle_held.yaml
dataset:
  episodes: 1200
variants:
  # the kettle-held table's picked open-loop row (motion-share skills, 18k steps, picked by replay) on this data
  extract_motion_parts3_18k_replay_picked_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 18000}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
  # the same at the authors' budget (48k steps)
  extract_motion_parts3_48k_replay_picked_auto_alpha_d_kl02_gamma095_single_arg_floor4: {base: extract, parts: 3, embedder: {name: state, indices: [20, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38]}, cluster: {n_skills: 7, diff: motion, motion_groups: [[0, 1], [2, 3], [4, 5], [6], [7, 8], [9], [10, 11, 12, 13, 14, 15, 16]]}, pretrain: {max_steps: 48000}, select_by: {replay_episodes: 10, every_epochs: 25}, algo: {alpha_d: auto_0.5, target_kl_d: 0.02, gamma: 0.95, per_skill_args: false, skill_ratio_floor: 1.0e-4}}
