#!/usr/bin/env python
"""In which phase of the expert's plan does the env reward each target subtask, and how many env steps does the
expert go on with that subtask after its reward?  (The expert's target-order runs from the env's fixed start.)

    python reward_phases.py [--episodes 4] [--seed 30000]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--seed", type=int, default=30_000)
    args = parser.parse_args(argv)

    from sb3_extract.envs.experts import KitchenExpert
    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv

    env = KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None)
    try:
        for episode in range(args.episodes):
            env.reset(seed=args.seed + episode)
            expert = KitchenExpert(env, TARGET_TASKS, rng=np.random.default_rng(args.seed + episode))
            rows: list[dict] = []
            for step in range(400):
                before = env.tasks_completed
                action = expert.act()
                task, phase = expert.current_task, expert.current_phase  # where this action belongs
                env.step(action)
                if env.tasks_completed > before:
                    rows.append({"subtask": task, "phase": phase, "step": step, "steps_after": None})
                if rows and rows[-1]["steps_after"] is None and expert.current_task != rows[-1]["subtask"]:
                    rows[-1]["steps_after"] = step - rows[-1]["step"]
                if expert.finished:
                    break
            print(json.dumps({"episode": episode, "rewards": rows}), flush=True)
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
