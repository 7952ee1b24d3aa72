# Settings of `python benchmarks/run.py` on the kitchen target task (microwave, kettle, bottom burner, light switch).
# Unknown keys raise. Sections: dataset, env, extract, spirl, sac, bc_sac (and extract_cl, spirl_cl: by default the
# extract / spirl sections with a closed-loop decoder, `pretrain: {decoder: closed_loop}`).
# `algo` sections are keyword arguments of the algorithm's constructor (PriorSAC or SB3 SAC); `pretrain` sections are
# PretrainConfig fields; `cluster` is ClusterConfig; `bc` is BCConfig. extract and spirl share the same networks
# (PretrainConfig defaults: LSTM 128, priors 4 x 128) and the same PriorSAC settings except the skill-specific ones.
dataset:
  episodes: 600        # scripted episodes (kitchen-mixed has 621); ignored with --dataset PATH
  seed: 0
  workers: 2
  max_steps: 450
env:
  max_episode_steps: 280
  gamma: 0.99
# PriorSAC's defaults are the authors' (KLs averaged over skills / argument dims, gamma 0.99 per decision, critics
# 5 x 256 with the argument at the input, one update per decision); pretraining keeps the epoch with the best
# held-out open-loop reconstruction (PretrainConfig.best_metric) within the authors' budget of ~50k gradient steps
# (200 epochs x 10 cycles, batch 128), here capped at 24k.
# Two exceptions: the harness runs PriorSAC with per_skill_args: true (one argument per skill) and skill_ratio_floor:
# null (no floor) unless a section says otherwise, because every row measured before PriorSAC's defaults became the
# paper's single sample and a floor of 1e-4 ran so, and a run's identity hashes this file's sections, not the
# algorithm's defaults (HARNESS_PRIOR_SAC_DEFAULTS, benchmarks/harness/evaluation.py).
extract:
  embedder: state
  cluster: {n_skills: 8, seed: 0}
  pretrain: {epochs: 100000, max_steps: 24000, checkpoint_interval: 25, seed: 0}
  algo: {alpha_d: 0.1, alpha_z: 0.01, gradient_steps: 1, learning_starts: 1000, batch_size: 256, buffer_size: 50000}
spirl:
  horizon: 10
  # 12 epochs of ~8.5k H=10 chunks = about as many windows (~100k) and gradient steps (~800) as extract's 60 epochs
  # of ~1.65k segments
  # the same gradient-step budget as extract; target_kl 0.5 per latent dim (kl_reduction: mean) = SPiRL's 5 summed
  # over its 10 dims
  pretrain: {epochs: 100000, max_steps: 24000, checkpoint_interval: 25, seed: 0, z_dim: 10, max_len: 10, use_progress: false}
  algo: {alpha_d: 0.0, alpha_z: auto, target_kl: 0.5, gradient_steps: 1, learning_starts: 1000, batch_size: 256, buffer_size: 50000}
sac:
  algo: {buffer_size: 300000}
bc_sac:
  bc: {epochs: 20, batch_size: 256, lr: 0.001}
  algo: {buffer_size: 300000}
