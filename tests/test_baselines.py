"""Baselines: SPiRL as a one-skill fixed-length configuration, and behaviour cloning of an SB3 SAC actor."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_extract.algos import PriorSAC
from sb3_extract.baselines import (
    SPIRL_SAC_KWARGS,
    BCConfig,
    behaviour_clone_sac,
    dataset_pairs,
    fixed_length_extraction,
    fixed_length_segments,
    make_bc_sac,
    pretrain_spirl_library,
    spirl_pretrain_config,
)
from sb3_extract.offline.datasets import Trajectory, TrajectoryDataset
from sb3_extract.testing import PointGoalEnv
from sb3_extract.wrapper import SkillEnvWrapper


def _spans(segments):
    return [(s.trajectory, s.start, s.end, s.skill) for s in segments]


def test_fixed_length_segments_back_to_back_and_remainder():
    lengths = [25, 9, 10]
    assert _spans(fixed_length_segments(lengths, 10)) == [(0, 0, 10, 0), (0, 10, 20, 0), (2, 0, 10, 0)]
    kept = _spans(fixed_length_segments(lengths, 10, drop_remainder=False))
    assert kept == [(0, 0, 10, 0), (0, 10, 20, 0), (0, 20, 25, 0), (1, 0, 9, 0), (2, 0, 10, 0)]
    overlapping = _spans(fixed_length_segments([20], 10, stride=5))
    assert overlapping == [(0, 0, 10, 0), (0, 5, 15, 0), (0, 10, 20, 0)]


def test_fixed_length_segments_errors():
    with pytest.raises(ValueError, match="horizon"):
        fixed_length_segments([20], 0)
    with pytest.raises(ValueError, match="stride"):
        fixed_length_segments([20], 10, stride=0)
    with pytest.raises(ValueError, match="No trajectory has 10 steps"):
        fixed_length_segments([3, 9], 10)


def _toy_dataset(n_traj: int = 6, length: int = 33, seed: int = 0) -> TrajectoryDataset:
    """PointGoalEnv-shaped data: 4-d observations, 2-d actions in [-1, 1] that depend on the observation."""
    rng = np.random.default_rng(seed)
    trajectories = []
    for i in range(n_traj):
        obs = rng.uniform(-1, 1, size=(length, 4)).astype(np.float32)
        actions = np.tanh(obs[:, :2] - obs[:, 2:] + 0.05 * rng.standard_normal((length, 2))).astype(np.float32)
        trajectories.append(Trajectory(observations=obs, actions=actions, name=f"t{i}"))
    return TrajectoryDataset(trajectories, action_low=-np.ones(2), action_high=np.ones(2))


def test_fixed_length_extraction_is_one_skill():
    dataset = _toy_dataset(n_traj=3, length=33)
    result = fixed_length_extraction(dataset, horizon=10)
    assert len(result.segments) == 9  # 3 full chunks per trajectory, the 3-step remainders dropped
    assert {s.skill for s in result.segments} == {0}
    assert all(len(s) == 10 for s in result.segments)
    assert result.clusterer is None
    assert [len(lab) for lab in result.labels] == [33, 33, 33] and all((lab == 0).all() for lab in result.labels)
    assert result.stats["segments_per_skill"] == [9]


def test_spirl_library_and_prior_sac(tmp_path):
    th.manual_seed(0)
    dataset = _toy_dataset()
    config = spirl_pretrain_config(epochs=2, hidden_dim=16, prior_hidden_dim=16, prior_layers=2, batch_size=8,
                                   val_fraction=0.0, progress_bar=False, tensorboard=False)
    assert (config.model.z_dim, config.model.max_len, config.model.use_progress) == (10, 10, False)
    assert config.model.hidden_dim == 16 and config.to_dict()["hidden_dim"] == 16
    library = pretrain_spirl_library(dataset, tmp_path / "spirl", config, action_low=-np.ones(2), action_high=np.ones(2))
    assert library.n_skills == 1 and library.z_dim == 10 and library.max_skill_len == 10
    assert (tmp_path / "spirl" / "library").exists()

    # a fixed-length skill always runs H=10 steps (no progress head)
    wrapped = SkillEnvWrapper(PointGoalEnv(max_steps=100), library)
    wrapped.reset(seed=0)
    _, _, _, _, info = wrapped.step({"skill": 0, "arg": np.zeros(10, dtype=np.float32)})
    assert info["skill_steps"] == 10

    env = DummyVecEnv([lambda: SkillEnvWrapper(PointGoalEnv(max_steps=100), library)])
    model = PriorSAC("SkillPolicy", env, learning_starts=30, batch_size=8, seed=0, device="cpu",
                     policy_kwargs={"net_arch": [16, 16]}, **SPIRL_SAC_KWARGS)
    assert model.log_alpha_z is not None  # alpha is auto-tuned toward the target divergence
    start = float(model.log_alpha_z.detach())
    model.learn(150)
    assert model.num_timesteps >= 150 and model.num_timesteps % 10 == 0  # env steps, 10 per decision
    assert float(model.log_alpha_z.detach()) != start
    assert model.target_kl == 0.5 and model.kl_reduction == "mean"  # 5 summed over 10 dims


def test_spirl_rejects_progress_head(tmp_path):
    with pytest.raises(ValueError, match="use_progress=False"):
        pretrain_spirl_library(_toy_dataset(), tmp_path / "x", spirl_pretrain_config(use_progress=True))


def test_behaviour_cloning_fits_mean_and_std():
    dataset = _toy_dataset(n_traj=10, length=100)
    observations, actions = dataset_pairs(dataset)
    assert observations.shape == (1000, 4) and actions.shape == (1000, 2)
    env = PointGoalEnv()
    model, metrics = make_bc_sac(env, observations, actions, BCConfig(epochs=40, batch_size=100, lr=3e-3),
                                 seed=0, device="cpu", policy_kwargs={"net_arch": [64, 64]})
    assert metrics["mean_mse"] < 0.2 * metrics["mean_mse_before"]
    predicted, _ = model.predict(observations[:200], deterministic=True)
    assert np.abs(predicted - actions[:200]).mean() < 0.1
    with th.no_grad():
        _, log_std, _ = model.actor.get_action_dist_params(th.as_tensor(observations[:200]))
    # the demonstrations' spread around the mean is ~0.05 in pre-squash units: far below SAC's initial std ~1
    assert float(log_std.exp().mean()) < 0.3
    assert len(model.actor.optimizer.state) == 0  # SAC's own optimiser untouched
    model.learn(60)  # fine-tuning runs as plain SAC
    assert model.num_timesteps == 60


def test_behaviour_cloning_errors():
    model = SAC("MlpPolicy", PointGoalEnv(), device="cpu", policy_kwargs={"net_arch": [8]})
    with pytest.raises(ValueError, match="shapes"):
        behaviour_clone_sac(model, np.zeros((5, 3)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="as many observations"):
        behaviour_clone_sac(model, np.zeros((5, 4)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="Unknown BCConfig keys"):
        BCConfig.from_dict({"epochs": 1, "lr_typo": 1.0})
    with pytest.raises(ValueError, match="no trajectories"):
        dataset_pairs(TrajectoryDataset([]))
