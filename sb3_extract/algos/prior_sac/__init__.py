from sb3_extract.algos.prior_sac.policies import CnnSkillPolicy, MultiInputSkillPolicy, SkillPolicy
from sb3_extract.algos.prior_sac.prior_sac import PriorSAC

__all__ = ["CnnSkillPolicy", "MultiInputSkillPolicy", "PriorSAC", "SkillPolicy"]
