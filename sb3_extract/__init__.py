"""sb3-extract: EXTRACT (Zhang et al., CoRL 2024) skills, skill priors and hybrid skill SAC for Stable-Baselines3."""

import gymnasium as gym

from sb3_extract.envs.libero_env import register_libero_envs
from sb3_extract.envs.robosuite_env import register_robosuite_envs
from sb3_extract.library import SkillLibrary
from sb3_extract.skill_model import SkillModel, SkillModelConfig
from sb3_extract.wrapper import SkillEnvWrapper

__version__ = "0.1.0"

KITCHEN_TARGET_ENV_ID = "sb3_extract/KitchenMKBL-v0"


def _register_envs() -> None:
    # a string entry point keeps `import sb3_extract` free of the kitchen extra until the env is made;
    # gym.make's TimeLimit does the 280-step truncation, so `gym.make(id, max_episode_steps=n)` works
    if KITCHEN_TARGET_ENV_ID not in gym.registry:
        gym.register(
            id=KITCHEN_TARGET_ENV_ID,
            entry_point="sb3_extract.envs.kitchen:KitchenTaskEnv",
            max_episode_steps=280,
            kwargs={"max_episode_steps": None},
        )
    register_robosuite_envs()
    register_libero_envs()


_register_envs()


def __getattr__(name: str):
    # the RL algorithm is imported lazily so that offline tools load without it
    if name in {"PriorSAC", "SkillPolicy", "CnnSkillPolicy", "MultiInputSkillPolicy"}:
        from sb3_extract import algos

        return getattr(algos, name)
    raise AttributeError(f"module 'sb3_extract' has no attribute {name!r}")


__all__ = [
    "KITCHEN_TARGET_ENV_ID",
    "PriorSAC",
    "SkillPolicy",
    "CnnSkillPolicy",
    "MultiInputSkillPolicy",
    "SkillEnvWrapper",
    "SkillLibrary",
    "SkillModel",
    "SkillModelConfig",
]
