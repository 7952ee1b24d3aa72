#!/usr/bin/env python
"""Mean steps per expert plan phase over passes of the dataset's orders (perturbed starts, action noise 0.03)::

    python phase_steps.py --passes 2 --max-steps 600
"""

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # benchmarks/
from kitchen_world import profile_episode  # noqa: E402

from sb3_extract.envs.kitchen_data import DATASET_ORDERS  # noqa: E402

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--passes", type=int, default=2)
parser.add_argument("--max-steps", type=int, default=600)
args = parser.parse_args()
steps: dict[str, list[int]] = defaultdict(list)
lengths = []
for i, order in enumerate(list(DATASET_ORDERS) * args.passes):
    row = profile_episode(tuple(order), 30_000 + i, args.max_steps, 0.03)
    lengths.append(row["steps"])
    for phase, n in row["phase_steps"].items():
        steps[phase].append(n)
print(f"{len(lengths)} episodes, mean {np.mean(lengths):.1f} steps")
for phase in sorted(steps):
    print(f"{phase:32s} n={len(steps[phase]):3d} mean {np.mean(steps[phase]):5.1f}")
