#!/usr/bin/env python
"""Does the expert of this checkout still make the default dataset's episodes (short_retreats = held_handovers = 0)?
Regenerates the first N episodes (the same draws as ``generate_kitchen_dataset``) and compares their actions with a
dataset made by an older checkout, bit for bit.

    PYTHONPATH=. python default_data_check.py DATASET [N]
"""

from __future__ import annotations

import sys

import numpy as np

from sb3_extract.envs.kitchen_data import DATASET_ORDERS, _episode_job, load_kitchen_dataset

if __name__ == "__main__":
    path, n = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 8
    recorded = {e.id: e.actions for e in load_kitchen_dataset(path).iterate_episodes(episode_indices=list(range(n)))}
    settings = dict(max_steps=450, action_noise=0.03, variation=1.0, keep_failures=False, retreat_turn=0.0,
                    short_retreats=0.0, held_handovers=0.0)
    same = 0
    for i in range(n):
        actions = _episode_job((i, 0, tuple(DATASET_ORDERS[i % len(DATASET_ORDERS)]), settings))["actions"]
        same += recorded[i].shape == actions.shape and np.array_equal(recorded[i], actions.astype(recorded[i].dtype))
    print(f"{same} of {n} episodes identical to {path}")
