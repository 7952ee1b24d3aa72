#!/usr/bin/env python
"""A library's priors (mean z, 5 decisions) try the bottom burner from the expert's states with the kettle let go and
after its retreat (``kettle_end_probe.expert_kettle_states``, 4 episodes x 8 tries): the burner's rate, and how far the
kettle moved during the try (did the skills sweep it?).

    PYTHONPATH=.:benchmarks python skills_sweep_probe.py LIBRARY
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[3] / "benchmarks"))
sys.path.insert(0, str(HERE.parents[3]))
sys.path.insert(0, str(HERE.parent / "closed_loop_subtasks_2026-12-22"))

import stage_probe  # noqa: E402
from kettle_end_probe import expert_kettle_states  # noqa: E402

KETTLE = slice(23, 26)


def main(library_path: str) -> int:
    import torch as th

    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv
    from sb3_extract.library import SkillLibrary
    from sb3_extract.wrapper import SkillEnvWrapper

    th.set_num_threads(1)
    th.manual_seed(0)
    library = SkillLibrary.load(library_path, device="cpu")
    env = SkillEnvWrapper(KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None), library)
    priors = stage_probe.prior_policy(env, library)
    episodes = expert_kettle_states(4, 30_000)
    for index, kind in ((2, "let go"), (3, "retreated")):
        hits, moved = [], []
        for s, episode in enumerate(episodes):
            start = episode[index]
            for t in range(8):
                env.reset(options={"sim_state": start.state})
                kettle = env.unwrapped.data.qpos[KETTLE].copy()
                hits.append(stage_probe.run_probe(
                    env, start.state, 30_000 + 1000 * s + t,
                    lambda obs, k: stage_probe.prior_choice(priors, obs, mean_arg=True),
                    5, max(280 - start.used, 1), start.last_action)[0])
                moved.append(float(np.linalg.norm(env.unwrapped.data.qpos[KETTLE] - kettle)))
        hit, far = np.array(hits), np.array(moved) > 0.05
        print(f"{kind}: burner {hit.mean():.2f}, kettle moved {np.mean(moved):.3f} m on average, more than 5 cm in "
              f"{far.mean():.2f} of tries (burner among those: {hit[far].mean() if far.any() else float('nan'):.2f})",
              flush=True)
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
