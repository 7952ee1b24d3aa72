# Variant of kitchen_long_pretrain.yaml: extract.algo.alpha_z 0.01 -> 0.001 (the continuous KL to the argument prior ten times
# weaker: the longer-pretrained argument prior is sharper, median std 0.29 vs 0.40).
# Settings of `python benchmarks/run.py` on the kitchen target task (microwave, kettle, bottom burner, light switch).
# Unknown keys raise. Sections: dataset, env, extract, spirl, sac, bc_sac.
# `algo` sections are keyword arguments of the algorithm's constructor (PriorSAC or SB3 SAC); `pretrain` sections are
# PretrainConfig fields; `cluster` is ClusterConfig; `bc` is BCConfig. extract and spirl share the same networks
# (PretrainConfig defaults: LSTM 128, priors 4 x 128) and the same PriorSAC settings except the skill-specific ones.
dataset:
  episodes: 300        # scripted episodes (kitchen-mixed has 621); ignored with --dataset PATH
  seed: 0
  workers: 2
  max_steps: 450
env:
  max_episode_steps: 280
  gamma: 0.99
extract:
  embedder: state
  cluster: {n_skills: 8, seed: 0}
  pretrain: {epochs: 1750, seed: 0}
  algo: {alpha_d: 0.1, alpha_z: 0.001, gradient_steps: 2, learning_starts: 2000, batch_size: 256, buffer_size: 50000}
spirl:
  horizon: 10
  # 12 epochs of ~8.5k H=10 chunks = about as many windows (~100k) and gradient steps (~800) as extract's 60 epochs
  # of ~1.65k segments
  pretrain: {epochs: 12, seed: 0, z_dim: 10, max_len: 10, use_progress: false}
  algo: {alpha_d: 0.0, alpha_z: auto, target_kl: 5.0, gradient_steps: 2, learning_starts: 2000, batch_size: 256, buffer_size: 50000}
sac:
  algo: {buffer_size: 300000}
bc_sac:
  bc: {epochs: 20, batch_size: 256, lr: 0.001}
  algo: {buffer_size: 300000}
