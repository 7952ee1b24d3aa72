"""Resuming a killed run the SB3 way (docs/prior_sac.md, "Resume"): CheckpointCallback(save_replay_buffer=True),
then PriorSAC.load + load_replay_buffer + learn(reset_num_timesteps=False), with the skill replay buffers."""

import re

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.monitor import Monitor

from sb3_extract.algos import DictSkillReplayBuffer, PriorSAC, SkillReplayBuffer
from sb3_extract.testing import PointGoalEnv, make_tiny_library
from sb3_extract.wrapper import SkillEnvWrapper

th.set_num_threads(1)

FAST = dict(learning_starts=40, batch_size=16, buffer_size=500, policy_kwargs=dict(net_arch=[32, 32]))


class DictPointEnv(gym.ObservationWrapper):
    """PointGoalEnv with a Dict observation (state + a constant instruction embedding)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = spaces.Dict({"state": env.observation_space, "language": spaces.Box(-1, 1, (3,))})

    def observation(self, obs):
        return {"state": obs, "language": np.ones(3, dtype=np.float32)}


def make_env(obs_kind: str, library_path: str, gamma: float) -> SkillEnvWrapper:
    env = Monitor(PointGoalEnv(max_steps=30))
    return SkillEnvWrapper(DictPointEnv(env) if obs_kind == "dict" else env, library_path, gamma=gamma)


def checkpoint_steps(folder) -> list[int]:
    names = (path.stem for path in folder.glob("rl_model_*_steps.zip"))
    return sorted(int(re.fullmatch(r"rl_model_(\d+)_steps", name).group(1)) for name in names)


def buffer_rows(buffer, n: int) -> dict[str, np.ndarray]:
    rows = {"actions": buffer.actions[:n], "rewards": buffer.rewards[:n], "dones": buffer.dones[:n],
            "discounts": buffer.discounts[:n]}
    if isinstance(buffer.observations, dict):
        rows.update({f"obs/{key}": value[:n] for key, value in buffer.observations.items()})
    else:
        rows["obs"] = buffer.observations[:n]
    return rows


@pytest.mark.parametrize(
    "obs_kind, policy, buffer_class, smdp",
    [("vector", "SkillPolicy", SkillReplayBuffer, True), ("dict", "MultiInputSkillPolicy", DictSkillReplayBuffer, False)],
)
def test_resume_from_checkpoint(tmp_path, obs_kind, policy, buffer_class, smdp):
    gamma = 0.98
    point = DictPointEnv(PointGoalEnv()) if obs_kind == "dict" else PointGoalEnv()
    library_path = str(make_tiny_library(point.observation_space, PointGoalEnv().action_space).save(tmp_path / "library"))
    folder = tmp_path / "checkpoints"
    # a checkpoint every 16 decisions (callbacks are called once per decision), with the replay buffer
    checkpoints = CheckpointCallback(save_freq=16, save_path=str(folder), save_replay_buffer=True)
    model = PriorSAC(policy, make_env(obs_kind, library_path, gamma), seed=0, gamma=gamma, smdp=smdp, **FAST)
    model.learn(300, callback=checkpoints)  # ... and the process is killed here
    steps = checkpoint_steps(folder)[-1]  # the file names count environment steps
    assert steps < model.num_timesteps

    # a new process: a fresh env, the last checkpoint and its replay buffer
    resumed = PriorSAC.load(folder / f"rl_model_{steps}_steps.zip", env=make_env(obs_kind, library_path, gamma), device="cpu")
    resumed.load_replay_buffer(folder / f"rl_model_replay_buffer_{steps}_steps.pkl")
    buffer = resumed.replay_buffer
    assert isinstance(buffer, buffer_class) and buffer.smdp == smdp and buffer.gamma == gamma
    assert resumed.num_timesteps == steps
    # as in SB3, the checkpoint is written before the decision it was called for is stored
    n = buffer.size()
    assert n == resumed.num_decisions - 1 and n > resumed.batch_size
    for key, value in buffer_rows(model.replay_buffer, n).items():
        np.testing.assert_array_equal(buffer_rows(buffer, n)[key], value, err_msg=key)
    if smdp:
        assert not np.allclose(buffer.discounts[:n], gamma)  # gamma ** tau, skill lengths included

    decisions, updates = resumed.num_decisions, resumed._n_updates
    assert updates > 0
    checkpoints = CheckpointCallback(save_freq=16, save_path=str(folder), save_replay_buffer=True)
    resumed.learn(100, callback=checkpoints, reset_num_timesteps=False)
    # the step counter goes on (100 more env steps, not 100 from 0), past the warm-up: one update per decision
    assert steps + 100 <= resumed.num_timesteps < steps + 100 + resumed.library.max_skill_len
    assert resumed._n_updates - updates == resumed.num_decisions - decisions > 0
    assert buffer.size() == n + resumed.num_decisions - decisions
    for key, value in buffer_rows(model.replay_buffer, n).items():
        np.testing.assert_array_equal(buffer_rows(buffer, n)[key], value, err_msg=key)  # appended, not overwritten
    assert checkpoint_steps(folder)[-1] > steps  # the callback's new checkpoints continue the numbering
