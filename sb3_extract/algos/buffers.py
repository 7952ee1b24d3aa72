"""Replay buffers for skill (semi-MDP) transitions.

A skill that runs for ``tau`` low-level steps is one semi-MDP transition. By default (``smdp=False``, as PriorSAC and
the reference EXTRACT code) the buffer stores the undiscounted reward sum and ``discount = gamma`` per decision.
With ``smdp=True`` it stores

* ``reward = sum_{t<tau} gamma^t r_t`` (``info["discounted_return"]`` from :class:`~sb3_extract.wrapper.SkillEnvWrapper`)
* ``discount = gamma ** tau`` (``tau = info["skill_steps"]``)

so that the critic target ``y = r + discount * (1 - done) * V(s')`` is the exact low-level Bellman backup. Samples
carry the discounts in SB3's ``ReplayBufferSamples.discounts`` field, which the SAC-family ``train()`` already reads.
Timeouts (``info["TimeLimit.truncated"]``) are honoured as in SB3.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples, ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

SKILL_STEPS_KEY = "skill_steps"
DISCOUNTED_RETURN_KEY = "discounted_return"


class _SMDPDiscounts:
    """Storage of per-transition discounts shared by the flat and dict buffers."""

    buffer_size: int
    n_envs: int
    pos: int
    discounts: np.ndarray

    def __init__(self, *args: Any, gamma: float = 0.99, smdp: bool = False, **kwargs: Any) -> None:
        # one constructor for both buffers: SB3's own arguments go through unchanged
        super().__init__(*args, **kwargs)
        self._setup_discounts(gamma, smdp)

    def _setup_discounts(self, gamma: float, smdp: bool) -> None:
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
        self.gamma = float(gamma)
        self.smdp = bool(smdp)
        self.discounts = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)

    def _smdp_reward_and_discount(self, reward: np.ndarray, infos: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
        """Return the reward to store and ``gamma ** tau`` (or ``gamma`` when ``smdp=False``) for each env."""
        if len(infos) != self.n_envs:
            raise ValueError(f"Expected {self.n_envs} info dicts (one per env), got {len(infos)}")
        if not self.smdp:
            return np.asarray(reward, dtype=np.float32), np.full(self.n_envs, self.gamma, dtype=np.float32)
        rewards = np.empty(self.n_envs, dtype=np.float32)
        discounts = np.empty(self.n_envs, dtype=np.float32)
        for i, info in enumerate(infos):
            if SKILL_STEPS_KEY not in info or DISCOUNTED_RETURN_KEY not in info:
                raise ValueError(
                    f"Semi-MDP replay needs info['{SKILL_STEPS_KEY}'] and info['{DISCOUNTED_RETURN_KEY}'] from "
                    "SkillEnvWrapper; wrap the env with sb3_extract.SkillEnvWrapper or pass smdp=False."
                )
            tau = int(info[SKILL_STEPS_KEY])
            if tau < 1:
                raise ValueError(f"info['{SKILL_STEPS_KEY}'] must be >= 1, got {tau}")
            rewards[i] = float(info[DISCOUNTED_RETURN_KEY])
            discounts[i] = self.gamma**tau
        return rewards, discounts

    def _sample_discounts(self, batch_inds: np.ndarray, env_indices: np.ndarray) -> np.ndarray:
        return self.discounts[batch_inds, env_indices].reshape(-1, 1)


class SkillReplayBuffer(_SMDPDiscounts, ReplayBuffer):
    """
    SB3 ``ReplayBuffer`` for skill transitions that also stores one discount per transition (see module docstring).

    :param buffer_size: max number of (high-level) transitions
    :param observation_space: observation space
    :param action_space: flat storage action space ``Box(1 + z_dim)`` (skill id in column 0)
    :param device: PyTorch device
    :param n_envs: number of parallel environments
    :param optimize_memory_usage: memory-efficient variant (see SB3's ``ReplayBuffer``)
    :param handle_timeout_termination: treat ``TimeLimit.truncated`` as not terminal
    :param gamma: low-level discount factor
    :param smdp: store ``gamma ** tau`` and the discounted in-skill return (True) or ``gamma`` and the plain sum
    """


    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        reward, discounts = self._smdp_reward_and_discount(reward, infos)
        self.discounts[self.pos] = discounts  # before super().add() moves pos
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> ReplayBufferSamples:
        # Same as SB3's, but the env indices are drawn here so that the discounts come from the same transitions
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        if self.optimize_memory_usage:
            next_obs = self.observations[(batch_inds + 1) % self.buffer_size, env_indices, :]
        else:
            next_obs = self.next_observations[batch_inds, env_indices, :]
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(next_obs, env),
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env),
            self._sample_discounts(batch_inds, env_indices),
        )
        return ReplayBufferSamples(*tuple(map(self.to_torch, data)))  # type: ignore[arg-type]


class DictSkillReplayBuffer(_SMDPDiscounts, DictReplayBuffer):
    """
    SB3 ``DictReplayBuffer`` (dict observations) for skill transitions with per-transition discounts.

    Parameters as in :class:`SkillReplayBuffer`.
    """


    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        reward, discounts = self._smdp_reward_and_discount(reward, infos)
        self.discounts[self.pos] = discounts
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> DictReplayBufferSamples:
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        obs_ = self._normalize_obs({key: obs[batch_inds, env_indices, :] for key, obs in self.observations.items()}, env)
        next_obs_ = self._normalize_obs(
            {key: obs[batch_inds, env_indices, :] for key, obs in self.next_observations.items()}, env
        )
        assert isinstance(obs_, dict) and isinstance(next_obs_, dict)
        return DictReplayBufferSamples(
            observations={key: self.to_torch(obs) for key, obs in obs_.items()},
            actions=self.to_torch(self.actions[batch_inds, env_indices]),
            next_observations={key: self.to_torch(obs) for key, obs in next_obs_.items()},
            dones=self.to_torch(self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(
                -1, 1
            ),
            rewards=self.to_torch(self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env)),
            discounts=self.to_torch(self._sample_discounts(batch_inds, env_indices)),
        )
