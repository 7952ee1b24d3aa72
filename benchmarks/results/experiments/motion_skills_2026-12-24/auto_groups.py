#!/usr/bin/env python
"""Motion skills with the column groups found from the data (``ClusterConfig(motion_groups='auto')``) instead of the
kitchen's layout (``kitchen.subtask_object_columns()``). Per set of observation columns: the groups found, the
extraction's agreement with the data's subtask labels (``agreement.py``'s measures), and the share of steps whose
cluster equals, after matching the clusters one to one, that of the layout's groups on the subtasks' columns::

    python auto_groups.py --dataset DATASET [--n-skills 7] [--json out.json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from agreement import agreement
from scipy.optimize import linear_sum_assignment

from sb3_extract.envs.kitchen import subtask_object_columns
from sb3_extract.envs.kitchen_data import load_kitchen_dataset
from sb3_extract.offline import ClusterConfig, extract_skills

#: the observation's object positions (the robot's 9 positions and 9 velocities come first)
OBJECT_COLUMNS = list(range(18, 39))


def matched_share(reference: np.ndarray, other: np.ndarray) -> float:
    """Share of steps with the same cluster once ``other``'s clusters are matched one to one to ``reference``'s."""
    counts = np.zeros((reference.max() + 1, other.max() + 1))
    np.add.at(counts, (reference, other), 1)
    rows, cols = linear_sum_assignment(-counts)
    return float(counts[rows, cols].sum() / len(reference))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--n-skills", type=int, default=7)
    parser.add_argument("--json")
    args = parser.parse_args()
    episodes = list(load_kitchen_dataset(args.dataset).iterate_episodes())
    observations = [np.asarray(ep.observations, dtype=np.float32)[: len(ep.actions)] for ep in episodes]
    subtasks = [np.asarray(ep.infos["subtask"])[: len(ep.actions)].astype(np.int64) for ep in episodes]
    task_columns, layout_groups = subtask_object_columns()
    runs = {
        "subtask objects, layout groups": (task_columns, layout_groups),
        "subtask objects, auto": (task_columns, "auto"),
        "all object columns, auto": (OBJECT_COLUMNS, "auto"),
        "robot positions and all object columns, auto": (list(range(9)) + OBJECT_COLUMNS, "auto"),
        "the whole observation, auto": (list(range(observations[0].shape[1])), "auto"),
    }
    out, reference = {}, None
    for name, (columns, groups) in runs.items():
        config = ClusterConfig(n_skills=args.n_skills, diff="motion", motion_groups=groups)
        result = extract_skills([obs[:, columns] for obs in observations], config)
        flat = np.concatenate(result.labels)
        reference = flat if reference is None else reference
        lengths = [len(seg) for seg in result.segments]
        found = result.clusterer.fitted_motion_groups or groups
        out[name] = {"columns": columns, "groups": [[columns[j] for j in group] for group in found],
                     "scale": [round(float(c), 4) for c in result.clusterer.motion_scale],
                     "same_clusters_as_layout": round(matched_share(reference, flat), 5),
                     "steps_differing_from_layout": int(round((1 - matched_share(reference, flat)) * len(flat))),
                     **agreement(subtasks, result.labels, lengths)}
        print(name, json.dumps({k: v for k, v in out[name].items() if k != "columns"}), flush=True)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(out, handle, indent=2)


if __name__ == "__main__":
    main()
