"""The skill prior's mean probabilities at the stage-2 start states of ``stage_probe.py`` (the expert's, and with a
model the policy's own): ``python prior_probs.py LIB [MODEL.zip]``, run from the repository root."""

import sys
from pathlib import Path

import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # benchmarks/, for stage_probe


def main(library_path: str, model_path: str | None = None) -> None:
    import stage_probe

    from sb3_extract.algos import PriorSAC
    from sb3_extract.algos.prior_sac.policies import SkillPolicy, skill_storage_space
    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv
    from sb3_extract.library import SkillLibrary
    from sb3_extract.wrapper import SkillEnvWrapper

    th.set_num_threads(1)
    library = SkillLibrary.load(library_path, device="cpu")
    env = SkillEnvWrapper(KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None), library)
    policy = SkillPolicy(env.observation_space, skill_storage_space(library), lambda _: 0.0, library=library)
    sources = {"expert": stage_probe.expert_starts(2, 8, 30_000)}
    if model_path:
        sources["policy"] = stage_probe.model_starts(PriorSAC.load(model_path, env=env, device="cpu"), env, 2, 1, 30_000)
    for name, states in sources.items():
        probs = []
        for state, _ in states:
            obs, _ = env.reset(options={"sim_state": state})
            with th.no_grad():
                probs.append(policy.prior(policy.obs_to_tensor(obs[None])[0]).probs[0].numpy())
        print(name, np.round(np.mean(probs, 0), 3))


if __name__ == "__main__":
    main(*sys.argv[1:3])
