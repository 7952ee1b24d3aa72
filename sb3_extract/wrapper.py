"""``SkillEnvWrapper``: run a skill library's frozen decoder inside a Gymnasium env.

The wrapped env's action is a skill id ``d`` and an argument ``z``. One ``step`` decodes the whole action sequence
of the skill once (open loop, one batched decoder call, as in the paper) and executes it until the predicted
progress reaches the library's threshold or the maximum skill length, or the episode ends. A closed-loop library
(``decoder="closed_loop"``) runs its decoder one step per env step instead, on the observation that step
returned (the LSTM state is kept between steps), with the same stop rule. A library trained with
``start_from_previous_action`` starts each skill from the low-level action executed last (zero after ``reset``),
as it was trained on the recorded action before each window. It returns the
undiscounted sum of rewards; ``info`` carries

* ``skill_steps``: the number ``tau`` of low-level steps executed,
* ``discounted_return``: ``sum_{t < tau} gamma^t r_t`` for the wrapper's ``gamma`` (semi-MDP returns),
* ``skill``: the executed skill id,
* every key of the last low-level ``info`` (so ``Monitor``'s ``episode`` and ``is_success`` survive).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_extract.library import SkillLibrary
from sb3_extract.nets import check_obs_spec


def flatten_skill_action(skill: int | np.ndarray, z: np.ndarray) -> np.ndarray:
    """``(skill, z)`` -> flat float32 array ``[skill, z_1..z_n]`` (batched if ``skill`` is an array)."""
    skill_arr = np.asarray(skill, dtype=np.float32)
    z_arr = np.asarray(z, dtype=np.float32)
    return np.concatenate([skill_arr[..., None], z_arr], axis=-1)


def unflatten_skill_action(flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat ``[skill, z_1..z_n]`` -> (skill ids as int64, z float32); works on batches along the first axis."""
    flat = np.asarray(flat, dtype=np.float32)
    return np.rint(flat[..., 0]).astype(np.int64), flat[..., 1:]


class SkillEnvWrapper(gym.Wrapper):
    """Turn an env with continuous low-level actions into one whose actions are skills of a ``SkillLibrary``.

    :param env: the low-level env; its action space must be the ``Box`` the library was trained on
    :param library: a ``SkillLibrary`` or the path of one (a path keeps the wrapper picklable for ``SubprocVecEnv``)
    :param gamma: discount used for ``info["discounted_return"]`` (use the RL algorithm's gamma)
    :param progress_threshold: override of the library's progress threshold
    :param max_skill_len: override of the library's maximum skill length (at most the decoder's ``max_len``)
    :param cond_key: for libraries conditioned on a vector (``cond_dim > 0``), the Dict observation key holding it
    :param device: device of the decoder when ``library`` is a path
    """

    def __init__(
        self,
        env: gym.Env,
        library: SkillLibrary | str | os.PathLike,
        gamma: float = 0.99,
        progress_threshold: float | None = None,
        max_skill_len: int | None = None,
        cond_key: str = "language",
        device: str = "cpu",
    ) -> None:
        super().__init__(env)
        if not isinstance(library, SkillLibrary):
            library = SkillLibrary.load(library, device=device)
        self.library = library
        self.gamma = float(gamma)
        self.progress_threshold = library.progress_threshold if progress_threshold is None else float(progress_threshold)
        self.max_skill_len = library.max_skill_len if max_skill_len is None else int(max_skill_len)
        if not 1 <= self.max_skill_len <= library.config.max_len:
            raise ValueError(f"max_skill_len must be in [1, {library.config.max_len}], got {self.max_skill_len}")
        self.cond_key = cond_key

        low_space = env.action_space
        if not isinstance(low_space, spaces.Box) or low_space.shape != (library.config.action_dim,):
            raise ValueError(
                f"The env's action space {low_space} does not match the skill library, which decodes "
                f"{library.config.action_dim}-d Box actions. Wrap the env the library was trained on."
            )
        if not (np.allclose(low_space.low, library.action_low) and np.allclose(low_space.high, library.action_high)):
            raise ValueError(
                f"The env's action bounds [{low_space.low}, {low_space.high}] differ from the library's "
                f"[{library.action_low}, {library.action_high}]: the decoder's actions would mean something else."
            )
        check_obs_spec(library.obs_spec, env.observation_space)
        has_cond = isinstance(env.observation_space, spaces.Dict) and cond_key in env.observation_space.spaces
        if library.config.cond_dim and not has_cond:
            raise ValueError(f"This library is conditioned on a {library.config.cond_dim}-d vector: the env needs a Dict "
                             f"observation with key {cond_key!r}")

        self.action_space = spaces.Dict(
            {
                "skill": spaces.Discrete(library.n_skills),
                "arg": spaces.Box(-library.z_max, library.z_max, (library.z_dim,), dtype=np.float32),
            }
        )
        self._low_action_space = low_space
        self._last_obs: Any = None
        # the low-level action last executed (zero after reset): where a start_from_previous_action skill starts
        self._last_low_action = np.zeros(self._low_action_space.shape, dtype=np.float32)

    # ------------------------------------------------------------------ action parsing
    def parse_action(self, action: Any) -> tuple[int, np.ndarray]:
        """Validate a Dict or flat action; raises ``ValueError`` before anything is executed."""
        n_skills, z_dim = self.library.n_skills, self.library.z_dim
        if isinstance(action, dict):
            if set(action) != {"skill", "arg"}:
                raise ValueError(f"A skill action is a dict with keys 'skill' and 'arg', got keys {sorted(action)}")
            skill_raw = np.asarray(action["skill"])
            z = np.asarray(action["arg"], dtype=np.float32)
            if skill_raw.size != 1:
                raise ValueError(f"action['skill'] must be one integer, got shape {skill_raw.shape}")
            skill_value = float(skill_raw.reshape(()))
        else:
            flat = np.asarray(action, dtype=np.float32)
            if flat.shape != (1 + z_dim,):
                raise ValueError(
                    f"A flat skill action has shape ({1 + z_dim},) = [skill, z_1..z_{z_dim}], got shape {flat.shape}"
                )
            skill_value, z = float(flat[0]), flat[1:]
        if z.shape != (z_dim,):
            raise ValueError(f"The skill argument must have shape ({z_dim},), got {z.shape}")
        if not np.isfinite(z).all():
            raise ValueError(f"The skill argument contains NaN or inf: {z}")
        if not np.isfinite(skill_value) or abs(skill_value - round(skill_value)) > 1e-3:
            raise ValueError(f"The skill id must be an integer, got {skill_value}")
        skill = int(round(skill_value))
        if not 0 <= skill < n_skills:
            raise ValueError(f"Skill id {skill} out of range: this library has skills 0..{n_skills - 1}")
        return skill, np.clip(z, -self.library.z_max, self.library.z_max)

    @property
    def last_low_action(self) -> np.ndarray:
        """The low-level action executed last (zero after ``reset``), where a ``start_from_previous_action`` skill
        starts. After restoring a simulator state mid-episode, set it to the action that led there."""
        return self._last_low_action.copy()

    @last_low_action.setter
    def last_low_action(self, action: np.ndarray) -> None:
        value = np.asarray(action, dtype=np.float32)
        if value.shape != self._last_low_action.shape or not np.isfinite(value).all():
            raise ValueError(f"last_low_action must be a finite array of shape {self._last_low_action.shape}, "
                             f"got {value.shape}")
        self._last_low_action[:] = value

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs = obs
        self._last_low_action[:] = 0.0
        return obs, info

    def _cond(self) -> np.ndarray | None:
        if not self.library.config.cond_dim:
            return None
        return np.asarray(self._last_obs[self.cond_key], dtype=np.float32)[None]

    def decode(self, skill: int, z: np.ndarray) -> np.ndarray:
        """The low-level actions this skill will execute from the current state (clipped to the action space).

        Open-loop libraries only: a closed-loop skill's actions depend on the states it will meet.
        """
        if self.library.closed_loop:
            raise ValueError("A closed-loop library's skills cannot be decoded ahead: they react to every state")
        actions, progress = self.library.decode(skill, z[None], self._cond(), self._last_low_action[None])
        length = self.library.skill_length(progress[0], self.progress_threshold, self.max_skill_len)
        return np.clip(actions[0, :length], self._low_action_space.low, self._low_action_space.high)

    def _closed_loop_actions(self, skill: int, z: np.ndarray) -> Iterator[np.ndarray]:
        """One action per env step from the current observation (``self._last_obs``, updated by ``step``)."""
        state = self.library.begin(skill, z[None], self._cond(), self._last_low_action[None])
        low, high = self._low_action_space.low, self._low_action_space.high
        for _ in range(self.max_skill_len):
            obs = self._last_obs
            batched = {k: np.asarray(v)[None] for k, v in obs.items()} if isinstance(obs, dict) else np.asarray(obs)[None]
            action, progress = self.library.advance(state, batched)
            yield np.clip(action[0], low, high)
            if self.library.config.use_progress and progress[0] >= self.progress_threshold:
                return

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._last_obs is None:
            raise RuntimeError("Call reset() before step()")
        skill, z = self.parse_action(action)
        low_actions = self._closed_loop_actions(skill, z) if self.library.closed_loop else iter(self.decode(skill, z))
        total, discounted, steps = 0.0, 0.0, 0
        terminated = truncated = False
        info: dict[str, Any] = {}
        dtype = self._low_action_space.dtype
        for low_action in low_actions:
            self._last_obs, reward, terminated, truncated, info = self.env.step(low_action.astype(dtype))
            total += float(reward)
            discounted += self.gamma**steps * float(reward)
            steps += 1
            if terminated or truncated:
                break
        if steps:
            self._last_low_action[:] = low_action  # where the next skill starts (start_from_previous_action)
        obs = self._last_obs
        info = dict(info)
        info.update(skill_steps=steps, discounted_return=discounted, skill=skill)
        return obs, total, terminated, truncated, info
