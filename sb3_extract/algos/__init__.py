"""Online skill-based RL: PriorSAC, its policies and semi-MDP replay buffers."""

from sb3_extract.algos.buffers import DictSkillReplayBuffer, SkillReplayBuffer
from sb3_extract.algos.prior_sac import CnnSkillPolicy, MultiInputSkillPolicy, PriorSAC, SkillPolicy

__all__ = [
    "CnnSkillPolicy",
    "DictSkillReplayBuffer",
    "MultiInputSkillPolicy",
    "PriorSAC",
    "SkillPolicy",
    "SkillReplayBuffer",
]
