#!/usr/bin/env python
"""Which decisions of a trained policy move the arm off the expert's posture? One deterministic episode per seed:
per decision, the skill and the skill prior's probability of it, the argument and its distance (max over dims)
from the argument prior's mean for that skill, the env steps it ran, the subtasks done after it and joints 3, 5, 6,
7 before and after it (the expert's stage-2 posture: 1.96, -2.01, 1.18, 2.25 rad).

    python trace_posture.py --library LIB --model RUN/model_90000.zip [--episodes 2]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(REPO))

JOINTS = [2, 4, 5, 6]  # joints 3, 5, 6, 7 (0-based qpos indices)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--library", required=True)
    parser.add_argument("--model", required=True)
    parser.add_argument("--episodes", type=int, default=2)
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch as th

    from sb3_extract.algos import PriorSAC
    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv
    from sb3_extract.library import SkillLibrary
    from sb3_extract.wrapper import SkillEnvWrapper

    library = SkillLibrary.load(args.library, device="cpu")
    env = SkillEnvWrapper(KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=280), library)
    model = PriorSAC.load(args.model, env=env, device="cpu")
    base = env.unwrapped
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=30_000 + episode)
        done, used = False, 0
        print(f"== episode {episode}")
        while not done:
            before = base.data.qpos[JOINTS].copy()
            action, _ = model.predict(obs, deterministic=True)
            obs_tensor, _ = model.policy.obs_to_tensor(obs[None])
            with th.no_grad():
                prior = model.policy.prior(obs_tensor)
                d = int(action[0])
                prior_z = prior.squash(prior.mean[0, d]).numpy()
                p_d = float(prior.probs[0, d])
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            used += int(info["skill_steps"])
            skill = int(info["skill"])
            after = base.data.qpos[JOINTS]
            z, off = np.round(action[1:], 2), np.abs(action[1:] - prior_z).max()
            print(f"  step {used:3d} skill {skill} (prior {p_d:.2f}) z {z} |z - prior mean| {off:.2f} "
                  f"ran {int(info['skill_steps']):2d} "
                  f"done {base.tasks_completed}  joints 3,5,6,7 {np.round(before, 2)} -> {np.round(after, 2)}")
    env.close()


if __name__ == "__main__":
    main()
