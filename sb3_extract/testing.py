"""Small fixtures for tests and examples: a random-initialised skill library and a toy point-goal env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces

from sb3_extract.library import SkillLibrary
from sb3_extract.nets import obs_spec_from_space
from sb3_extract.skill_model import SkillModel, SkillModelConfig


def make_tiny_library(
    obs_space: spaces.Space,
    action_space: spaces.Box,
    n_skills: int = 3,
    z_dim: int = 2,
    max_len: int = 5,
    seed: int = 0,
    hidden_dim: int = 16,
    use_progress: bool = True,
    progress_threshold: float = 1.0,
    **config_kwargs: Any,
) -> SkillLibrary:
    """A library with random-initialised small networks matching the given spaces."""
    th.manual_seed(seed)
    config = SkillModelConfig(
        action_dim=int(np.prod(action_space.shape)),
        obs_spec=obs_spec_from_space(obs_space),
        n_skills=n_skills,
        z_dim=z_dim,
        hidden_dim=hidden_dim,
        prior_hidden_dim=hidden_dim,
        prior_layers=2,
        image_features_dim=hidden_dim,
        max_len=max_len,
        use_progress=use_progress,
        **config_kwargs,
    )
    return SkillLibrary(SkillModel(config), action_space.low, action_space.high, progress_threshold=progress_threshold)


class PointGoalEnv(gym.Env):
    """A point in the unit square that must reach a fixed goal; dense reward, ``is_success`` in ``info``.

    Observation ``[x, y, goal_x, goal_y]``, action a 2-D velocity in ``[-1, 1]`` (step size ``0.05``).
    Reward ``-|p - g|`` per step and ``+10`` on reaching the goal (within ``0.05``), which ends the episode.
    """

    metadata = {"render_modes": []}

    def __init__(self, goal: tuple[float, float] = (0.8, 0.8), max_steps: int = 100) -> None:
        self.observation_space = spaces.Box(-2.0, 2.0, (4,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.goal = np.asarray(goal, dtype=np.float32)
        self.max_steps = max_steps
        self._pos = np.zeros(2, dtype=np.float32)
        self._steps = 0

    def _obs(self) -> np.ndarray:
        return np.concatenate([self._pos, self.goal]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._pos = self.np_random.uniform(0.0, 0.2, size=2).astype(np.float32)
        self._steps = 0
        return self._obs(), {"is_success": False}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
        self._pos = np.clip(self._pos + 0.05 * action, -1.0, 1.5).astype(np.float32)
        self._steps += 1
        distance = float(np.linalg.norm(self._pos - self.goal))
        success = distance < 0.05
        reward = -distance + (10.0 if success else 0.0)
        truncated = self._steps >= self.max_steps and not success
        return self._obs(), reward, success, truncated, {"is_success": success}
