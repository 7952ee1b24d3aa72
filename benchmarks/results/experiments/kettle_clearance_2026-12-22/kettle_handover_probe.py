#!/usr/bin/env python
"""At the decision after the skills' own kettle (``kettle_end_probe.skills_kettle_state``: the library's priors, mean z,
from where the expert begins the kettle, until it is rewarded): which skills do the priors choose, and what does the
kettle's last part (``--kettle-last-skill``, mean z), forced once there, leave (kettle error, finger opening, the
hand's distance from the kettle's handle)? Compared with the same skill from the expert's at-reward state.

    PYTHONPATH=.:benchmarks python kettle_handover_probe.py --library LIB [--kettle-last-skill 20]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[3] / "benchmarks"))
sys.path.insert(0, str(HERE.parents[3]))
sys.path.insert(0, str(HERE.parent / "closed_loop_subtasks_2026-12-22"))

import stage_probe  # noqa: E402
from kettle_end_probe import expert_kettle_states, skills_kettle_state  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--library", required=True)
    parser.add_argument("--kettle-last-skill", type=int, default=20)
    parser.add_argument("--seed", type=int, default=30_000)
    args = parser.parse_args(argv)

    import torch as th

    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv, subtask_distance
    from sb3_extract.library import SkillLibrary
    from sb3_extract.wrapper import SkillEnvWrapper

    th.set_num_threads(1)
    th.manual_seed(args.seed)
    library = SkillLibrary.load(args.library, device="cpu")
    env = SkillEnvWrapper(KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None), library)
    priors = stage_probe.prior_policy(env, library)
    base = env.unwrapped

    def shape() -> str:
        q = base.data.qpos
        hand = base.data.site_xpos[base.model.site("end_effector").id]
        return (f"kettle error {subtask_distance(q, 'kettle'):.3f}, fingers {q[7] + q[8]:.3f}, "
                f"hand to handle {np.linalg.norm(hand - base.data.site('kettle_site').xpos):.3f} m")

    for e, (begun, rewarded, _, _) in enumerate(expert_kettle_states(4, args.seed)):
        own = None
        for t in range(8):
            own = skills_kettle_state(env, priors, begun, args.seed + 100 * e + t)
            if own is not None:
                break
        for name, start in (("skills' kettle", own), ("expert at reward", rewarded)):
            if start is None:
                print(f"episode {e}, {name}: the priors never did the kettle in 8 tries")
                continue
            obs, _ = env.reset(seed=args.seed, options={"sim_state": start.state})
            env.last_low_action = start.last_action
            with th.no_grad():
                probs = priors.prior(priors.obs_to_tensor(obs[None])[0]).probs[0].numpy()
            top = ", prior's top skills " + ", ".join(f"{k}: {probs[k]:.2f}" for k in np.argsort(probs)[::-1][:3])
            print(f"episode {e}, {name}: {shape()}{top}")
            obs, _, _, _, info = env.step(stage_probe.prior_choice(priors, obs, args.kettle_last_skill, mean_arg=True))
            print(f"    after skill {args.kettle_last_skill} ({info['skill_steps']} steps): {shape()}", flush=True)
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
