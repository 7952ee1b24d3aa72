#!/usr/bin/env python
"""The scripted expert on the dataset's orders, one draw per episode (no redraws), with ``short_retreats`` P:
completion, subtasks done and episode length.

    PYTHONPATH=. python expert_check.py P EPISODES
"""

from __future__ import annotations

import sys
import time

import numpy as np

from sb3_extract.envs.kitchen_data import DATASET_ORDERS, generate_episode

if __name__ == "__main__":
    p, n = float(sys.argv[1]), int(sys.argv[2])
    start, rows = time.time(), []
    for i in range(n):
        episode = generate_episode(i, 0, DATASET_ORDERS[i % len(DATASET_ORDERS)], max_steps=450, action_noise=0.03,
                                   short_retreats=p)
        rows.append((episode["terminations"].any(), len(episode["actions"]), episode["infos"]["tasks_completed"][-1]))
    r = np.array(rows, dtype=float)
    print(f"short_retreats {p}: complete {r[:, 0].mean():.2f}, subtasks {r[:, 2].mean():.2f}, steps {r[:, 1].mean():.0f}"
          f" ({time.time() - start:.0f} s)")
