#!/usr/bin/env python
"""Does the skill prior pick the bottom burner after the kettle where the data's segments start, and where the expert
starts the burner? Section 3's story, checked on the data itself (no env steps).

In every dataset episode where the expert turns the bottom burner right after the kettle, with the microwave done
before: ``t_label``, the step where its subtask label turns to the burner (where ``stage_probe.py --stage 2`` starts),
and ``t_segment``, the start of the first segment of a burner skill that starts after 60 steps before the kettle's
reward (the clusters' boundaries can come before it). Reported: the offsets
``t_segment - t_label``, and the prior's probability of the burner's skills and its top skill at both::

    python prior_at_starts.py --dataset DATASET --extraction EXTRACTION --library LIBRARY [--json out.json]
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

import numpy as np
import torch as th

from sb3_extract.envs.kitchen import ALL_SUBTASKS
from sb3_extract.envs.kitchen_data import load_kitchen_dataset
from sb3_extract.library import SkillLibrary
from sb3_extract.offline.extraction_io import load_extraction

KETTLE, BURNER, MICROWAVE = (ALL_SUBTASKS.index(t) for t in ("kettle", "bottom burner", "microwave"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--extraction", required=True)
    parser.add_argument("--library", required=True)
    parser.add_argument("--burner-cluster", type=int, default=1, help="the burner's cluster (agreement.py)")
    parser.add_argument("--json")
    args = parser.parse_args()
    result, meta = load_extraction(args.extraction)
    parts = int(meta.get("parts", 1))
    burner_skills = list(range(args.burner_cluster * parts, (args.burner_cluster + 1) * parts))
    library = SkillLibrary.load(args.library, device="cpu")
    starts = {}
    for seg in result.segments:
        starts.setdefault(seg.trajectory, []).append((seg.start, seg.skill))
    rows, observations = [], {}
    for index, episode in enumerate(load_kitchen_dataset(args.dataset).iterate_episodes()):
        labels = np.asarray(episode.infos["subtask"])[: len(episode.actions)]
        for reward_step in np.flatnonzero(np.asarray(episode.rewards) > 0):
            if labels[reward_step] != KETTLE or MICROWAVE not in labels[:reward_step]:
                continue
            after = np.flatnonzero(labels[reward_step:] != KETTLE)
            if not len(after) or labels[reward_step + after[0]] != BURNER:
                continue
            t_label = int(reward_step + after[0])
            later = [s for s, k in starts[index] if s > reward_step - 60 and k in burner_skills]
            if not later:
                continue
            rows.append((index, t_label, int(later[0])))
            observations[index] = np.asarray(episode.observations)
    out = {"episodes": len(rows), "burner_skills": burner_skills}
    for name, column in (("at the label's start (the probe's states)", 1), ("at the segment's start", 2)):
        batch = th.as_tensor(np.stack([observations[r[0]][r[column]] for r in rows]), dtype=th.float32)
        with th.no_grad():
            probs = th.softmax(library.model.skill_prior(batch), dim=-1).numpy()
        out[name] = {"p_burner_mean": round(float(probs[:, burner_skills].sum(1).mean()), 3),
                     "top_skill": dict(Counter(int(k) for k in probs.argmax(1)).most_common(4))}
    offsets = np.array([r[2] - r[1] for r in rows])
    out["offset_segment_minus_label"] = {"median": float(np.median(offsets)),
                                         "p10_p90": np.percentile(offsets, [10, 90]).tolist()}
    print(json.dumps(out, indent=1))
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(out, handle, indent=2)


if __name__ == "__main__":
    main()
