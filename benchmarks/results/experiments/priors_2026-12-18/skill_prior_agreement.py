"""Does the skill prior pick the data's skill where the data starts a window? Per subtask, on the recorded states
(the first 40 episodes, as skill_replay), top-1 agreement of argmax p_d(d|s_start) with the extraction's label."""
import sys
from collections import defaultdict

import numpy as np
import torch as th

from sb3_extract.envs.kitchen import ALL_SUBTASKS
from sb3_extract.envs.kitchen_data import load_kitchen_dataset
from sb3_extract.library import SkillLibrary
from sb3_extract.offline.extraction_io import load_extraction

data, extraction, episodes = sys.argv[1], sys.argv[2], 40
dataset = load_kitchen_dataset(data)
segs = defaultdict(list)
for s in load_extraction(extraction)[0].segments:
    segs[s.trajectory].append(s)
for lib_path in sys.argv[3:]:
    lib = SkillLibrary.load(lib_path)
    tally = defaultdict(lambda: [0, 0])
    for index, ep in enumerate(dataset.iterate_episodes()):
        if index == episodes:
            break
        obs = np.asarray(ep.observations, dtype=np.float32)
        sub = np.asarray(ep.infos["subtask"])
        starts = [(st, s.skill) for s in sorted(segs[index], key=lambda s: s.start)
                  for st in range(s.start, s.end, lib.max_skill_len)]
        with th.no_grad():
            logits = lib.model.skill_prior(th.as_tensor(obs[[st for st, _ in starts]]))
        picked = logits.argmax(-1).numpy()
        for (st, label), p in zip(starts, picked, strict=True):
            name = ALL_SUBTASKS[sub[st]] if sub[st] >= 0 else "none"
            if name in ("kettle", "microwave"):  # split by context: what the episode did before
                before = [ALL_SUBTASKS[s] for s in dict.fromkeys(sub[:st].tolist()) if s >= 0 and ALL_SUBTASKS[s] != name]
                name = f"{name} after {'+'.join(before) or '-'}"
            tally[name][0] += int(p == label)
            tally[name][1] += 1
    total = sum(v[0] for v in tally.values()) / sum(v[1] for v in tally.values())
    print(lib_path.split("/")[-2], f"all {total:.2f}", {k: f"{v[0] / v[1]:.2f} of {v[1]}" for k, v in sorted(tally.items())})
