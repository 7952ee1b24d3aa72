"""Trace the priors' mode (skill_replay.PriorPlayer) from recorded subtask starts: per decision the skill and the
steps it ran, beside the data's segments over the same stretch. argv: DATA EXTRACTION LIBRARY SUBTASK [EPISODES]"""
import sys
from collections import defaultdict

import numpy as np

sys.path.insert(0, "benchmarks")
import skill_replay as replay  # noqa: E402

from sb3_extract.envs.kitchen import ALL_SUBTASKS, KitchenTaskEnv, subtask_done  # noqa: E402
from sb3_extract.envs.kitchen_data import load_kitchen_dataset  # noqa: E402
from sb3_extract.library import SkillLibrary  # noqa: E402
from sb3_extract.offline.extraction_io import load_extraction  # noqa: E402

data, extraction, lib_path, target = sys.argv[1:5]
episodes = int(sys.argv[5]) if len(sys.argv) > 5 else 12
library = SkillLibrary.load(lib_path)
import os  # noqa: E402

library.progress_threshold = float(os.environ.get("THRESHOLD", library.progress_threshold))
dataset = load_kitchen_dataset(data)
segs = defaultdict(list)
for s in load_extraction(extraction)[0].segments:
    segs[s.trajectory].append(s)
seeds = replay.episode_seeds(dataset)
tally = []
env = KitchenTaskEnv(tasks=[target], max_episode_steps=None, robot_noise_ratio=0.01)
for index, ep in enumerate(dataset.iterate_episodes()):
    if index == episodes:
        break
    sub = np.asarray(ep.infos["subtask"])[: len(ep.actions)]
    states = np.asarray(ep.infos["sim_state"])
    for begin, end, label in replay._runs(sub):
        if ALL_SUBTASKS[label] != target:
            continue
        data_segs = [(max(s.start, begin) - begin, min(s.end, end) - begin, s.skill)
                     for s in sorted(segs[index], key=lambda s: s.start) if s.end > begin and s.start < end]
        env.reset(seed=seeds[index] + begin)
        obs = env.set_sim_state(states[begin])
        player = replay.PriorPlayer(library, end - begin + library.max_skill_len)
        steps, starts = 0, []
        while (action := player(obs)) is not None:
            if len(player.skills) > len(starts):
                starts.append(steps)
            obs = env.step(action)[0]
            steps += 1
        runs = [(k, b - a) for k, a, b in zip(player.skills, starts, starts[1:] + [steps], strict=True)]
        tally.append(subtask_done(env.data.qpos, target))
        print(f"ep {index} {target} {end - begin} steps, done {subtask_done(env.data.qpos, target)}: "
              f"data {[(k, b - a) for a, b, k in data_segs]} priors {runs}")
print(f"{target}: priors' mode from the recorded starts, threshold {library.progress_threshold}: "
      f"{np.mean(tally):.2f} of {len(tally)}")
