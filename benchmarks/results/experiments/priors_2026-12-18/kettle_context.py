"""In which context does the data do the kettle? Episodes by what was done before the kettle; the per-subtask replay's
kettle attempts (first 40 episodes) by the same split."""
import sys
from collections import Counter

import numpy as np

from sb3_extract.envs.kitchen import ALL_SUBTASKS
from sb3_extract.envs.kitchen_data import load_kitchen_dataset

dataset = load_kitchen_dataset(sys.argv[1])
before = Counter()
first40 = []
for index, ep in enumerate(dataset.iterate_episodes()):
    order = [ALL_SUBTASKS[s] for s in dict.fromkeys(np.asarray(ep.infos["subtask"]).tolist()) if s >= 0]
    if "kettle" in order:
        ctx = tuple(order[: order.index("kettle")])
        before[ctx] += 1
        if index < 40:
            first40.append(ctx)
print("episodes by subtasks done before the kettle:", dict(before.most_common()))
print("first 40 episodes:", dict(Counter(first40).most_common()))
