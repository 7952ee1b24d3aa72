"""Environments: the skill wrapper, the kitchen target task and pixel observations."""

from sb3_extract.envs.wrapper import SkillEnvWrapper, flatten_skill_action, unflatten_skill_action

__all__ = ["SkillEnvWrapper", "flatten_skill_action", "unflatten_skill_action"]
