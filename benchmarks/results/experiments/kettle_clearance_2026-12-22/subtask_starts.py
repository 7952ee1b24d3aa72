#!/usr/bin/env python
"""Where a dataset's subtasks begin: for each subtask (the expert's label), how many of its starts have the hand
within ``plans.CLEAR_RADIUS`` of a handle (the previous subtask's retreat cut), and of the bottom burner's starts,
how many follow the kettle with the hand beside it.

    PYTHONPATH=. python subtask_starts.py DATASET
"""

from __future__ import annotations

import sys
from collections import Counter

import numpy as np


def main(path: str) -> int:
    from sb3_extract.envs.experts.plans import CLEAR_RADIUS, HANDLE_SITES
    from sb3_extract.envs.kitchen import ALL_SUBTASKS, KitchenTaskEnv
    from sb3_extract.envs.kitchen_data import load_kitchen_dataset

    dataset = load_kitchen_dataset(path)
    env = KitchenTaskEnv(max_episode_steps=None)
    env.reset(seed=0)
    ee = env.model.site("end_effector").id
    starts, near, after_kettle_near = Counter(), Counter(), 0
    for episode in dataset.iterate_episodes():
        labels, states = episode.infos["subtask"], episode.infos["sim_state"]
        for t in range(1, len(labels)):
            if labels[t] == labels[t - 1] or labels[t] < 0:
                continue
            task = ALL_SUBTASKS[labels[t]]
            env.reset(options={"sim_state": states[t]})
            hand = env.data.site_xpos[ee]
            close = min(float(np.linalg.norm(hand - env.data.site(s).xpos)) for s in HANDLE_SITES) < CLEAR_RADIUS
            starts[task] += 1
            near[task] += close
            if task == "bottom burner" and close and ALL_SUBTASKS[labels[t - 1]] == "kettle":
                after_kettle_near += 1
    for task in ALL_SUBTASKS:
        print(f"{task}: {starts[task]} starts after another subtask, {near[task]} with the hand at a handle")
    print(f"bottom burner right after the kettle with the hand at a handle: {after_kettle_near}")
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
