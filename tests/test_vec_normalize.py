"""VecNormalize and the priors: normalised observations are refused, reward normalisation alone works."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_extract.algos import PriorSAC
from sb3_extract.testing import PointGoalEnv, make_tiny_library
from sb3_extract.wrapper import SkillEnvWrapper

th.set_num_threads(1)

FAST = dict(learning_starts=40, batch_size=16, buffer_size=500, policy_kwargs=dict(net_arch=[32, 32]), seed=0)


@pytest.fixture
def library_path(tmp_path):
    base = PointGoalEnv(max_steps=30)
    return str(make_tiny_library(base.observation_space, base.action_space).save(tmp_path / "library"))


def make_venv(library_path: str) -> DummyVecEnv:
    return DummyVecEnv([lambda: SkillEnvWrapper(Monitor(PointGoalEnv(max_steps=30)), library_path)])


@pytest.mark.parametrize("norm_reward", [True, False])
def test_norm_obs_refused(library_path, norm_reward):
    with pytest.raises(ValueError, match=r"VecNormalize\(norm_obs=True\).*fitted on raw observations.*norm_obs=False"):
        PriorSAC("SkillPolicy", VecNormalize(make_venv(library_path), norm_reward=norm_reward), **FAST)


def test_norm_obs_refused_on_set_env_and_load(tmp_path, library_path):
    model = PriorSAC("SkillPolicy", make_venv(library_path), **FAST)
    env = model.get_env()
    with pytest.raises(ValueError, match="norm_obs=True"):
        model.set_env(VecNormalize(make_venv(library_path)))
    assert model.get_env() is env and model.get_vec_normalize_env() is None  # refused before anything was replaced
    model.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="norm_obs=True"):
        PriorSAC.load(tmp_path / "model.zip", env=VecNormalize(make_venv(library_path)), device="cpu")


def test_norm_reward_only(library_path):
    """``norm_obs=False``: the updates see the raw observations the priors were fitted on, and normalised rewards."""
    venv = VecNormalize(make_venv(library_path), norm_obs=False, norm_reward=True)
    model = PriorSAC("SkillPolicy", venv, **FAST).learn(300)
    assert model.get_vec_normalize_env() is venv and model._n_updates > 0
    buffer = model.replay_buffer
    indices = np.arange(buffer.size())
    samples = buffer._get_samples(indices, env=venv)  # what PriorSAC.train gets from buffer.sample(env=venv)
    raw_obs = buffer.observations[indices, 0]
    np.testing.assert_array_equal(samples.observations.cpu().numpy(), raw_obs)
    np.testing.assert_allclose(raw_obs[:, 2:], 0.8)  # the goal, unnormalised
    raw_rewards = buffer.rewards[indices, 0]
    assert venv.ret_rms.count > 1
    np.testing.assert_allclose(samples.rewards.cpu().numpy()[:, 0], venv.normalize_reward(raw_rewards), rtol=1e-5)
    assert not np.allclose(samples.rewards.cpu().numpy()[:, 0], raw_rewards)
    # and the policy acts on raw observations too
    obs = venv.reset()
    np.testing.assert_allclose(obs[:, 2:], 0.8)
    assert model.predict(obs, deterministic=True)[0].shape == (1, 1 + model.library.z_dim)
