#!/usr/bin/env python
"""Does the skill prior pick the bottom burner after the kettle where the data's segments start, and where the expert
starts the burner? Section 3's story, checked on the data itself (no env steps).

In every dataset episode where the expert turns the bottom burner right after the kettle, with the microwave done
before: ``t_label``, the step where its subtask label turns to the burner (where ``stage_probe.py --stage 2`` starts),
and ``t_segment``, the start of the first segment of a burner skill that starts after 60 steps before the kettle's
reward (the clusters' boundaries can come before it). Reported: what the data does next from that context (every
episode where the kettle follows the microwave, whatever comes next), the offsets
``t_segment - t_label``, and the prior's probability of the burner's skills and its top skill at both, over all
these episodes and apart for those the library trained on and those it held out (the pretraining's split by
trajectory, read from the library run's ``train_config.json``): a prior sharp at its own training states only has
fitted those states, not learned what they share::

    python prior_at_starts.py --dataset DATASET --extraction EXTRACTION --library LIBRARY [--json out.json]
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np
import torch as th

from sb3_extract.envs.kitchen import ALL_SUBTASKS
from sb3_extract.envs.kitchen_data import load_kitchen_dataset
from sb3_extract.library import SkillLibrary
from sb3_extract.offline.extraction_io import load_extraction
from sb3_extract.offline.segments import segments_to_array
from sb3_extract.offline.training import split_segments

KETTLE, BURNER, MICROWAVE = (ALL_SUBTASKS.index(t) for t in ("kettle", "bottom burner", "microwave"))


def _held_out_trajectories(library: str, segments: list, n_trajectories: int) -> set[int]:
    """The trajectories the library's pretraining held out, split as it split them (its run's train_config.json)."""
    run = Path(library).resolve().parent
    config = json.loads((run / "train_config.json").read_text())["config"]
    _, val = split_segments(segments_to_array(segments), n_trajectories, config["val_fraction"], config["seed"])
    return {int(t) for t in val[:, 0]}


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
    next_subtask: Counter = Counter()
    episodes = load_kitchen_dataset(args.dataset)
    for index, episode in enumerate(episodes.iterate_episodes()):
        labels = np.asarray(episode.infos["subtask"])[: len(episode.actions)]
        for reward_step in np.flatnonzero(np.asarray(episode.rewards) > 0):
            if labels[reward_step] != KETTLE or MICROWAVE not in labels[:reward_step]:
                continue
            after = np.flatnonzero(labels[reward_step:] != KETTLE)
            following = labels[reward_step + after[0]] if len(after) else -1
            next_subtask[ALL_SUBTASKS[following] if following >= 0 else "none"] += 1
            if following != BURNER:
                continue
            t_label = int(reward_step + after[0])
            later = [s for s, k in starts[index] if s > reward_step - 60 and k in burner_skills]
            if not later:
                continue
            rows.append((index, t_label, int(later[0])))
            observations[index] = np.asarray(episode.observations)
    held_out = _held_out_trajectories(args.library, result.segments, episodes.total_episodes)
    out = {"episodes": len(rows), "held_out_episodes": sum(r[0] in held_out for r in rows),
           "burner_skills": burner_skills, "data_next_after_kettle_with_microwave_done": dict(next_subtask)}
    split = np.array([r[0] in held_out for r in rows])
    for name, column in (("at the label's start (the probe's states)", 1), ("at the segment's start", 2)):
        batch = th.as_tensor(np.stack([observations[r[0]][r[column]] for r in rows]), dtype=th.float32)
        with th.no_grad():
            probs = th.softmax(library.model.skill_prior(batch), dim=-1).numpy()
        p_burner = probs[:, burner_skills].sum(1)
        out[name] = {"p_burner_mean": round(float(p_burner.mean()), 3),
                     "top_skill": dict(Counter(int(k) for k in probs.argmax(1)).most_common(4))}
        for part, rows_in in (("trained_on", ~split), ("held_out", split)):
            if rows_in.any():
                out[name][f"p_burner_mean_{part}"] = round(float(p_burner[rows_in].mean()), 3)
    offsets = np.array([r[2] - r[1] for r in rows])
    out["offset_segment_minus_label"] = {"median": float(np.median(offsets)),
                                         "p10_p90": np.percentile(offsets, [10, 90]).tolist()}
    print(json.dumps(out, indent=1))
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(out, handle, indent=2)


if __name__ == "__main__":
    main()
