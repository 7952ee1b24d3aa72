"""Which extracted skills cover the data's bottom-burner frames, in the target's context (microwave and kettle done
before it) and elsewhere: ``python context_segments.py DATASET EXTRACTION``. Prints the skill sequences (segments
overlapping the burner's labelled frames, in order) and how many episodes follow each."""

import csv
import sys
from collections import Counter, defaultdict

import numpy as np


def main(dataset_path: str, extraction_path: str) -> None:
    from sb3_extract.envs.kitchen import ALL_SUBTASKS
    from sb3_extract.envs.kitchen_data import load_kitchen_dataset

    segments = defaultdict(list)
    with open(f"{extraction_path}/segments.csv", newline="") as handle:
        for row in csv.DictReader(handle):
            segments[int(row["trajectory"])].append((int(row["start"]), int(row["end"]), int(row["skill"])))
    burner, microwave, kettle = (ALL_SUBTASKS.index(n) for n in ("bottom burner", "microwave", "kettle"))
    sequences = {"context": Counter(), "elsewhere": Counter()}
    for index, episode in enumerate(load_kitchen_dataset(dataset_path).iterate_episodes()):
        labels = np.asarray(episode.infos["subtask"])
        order = [int(v) for k, v in enumerate(labels) if v >= 0 and (k == 0 or labels[k - 1] != v)]
        if burner not in order:
            continue
        frames = np.flatnonzero(labels == burner)
        start, end = frames[0], frames[-1] + 1
        before = order[: order.index(burner)]
        kind = "context" if microwave in before and kettle in before else "elsewhere"
        sequences[kind][tuple(k for s, e, k in segments[index] if e > start and s < end)] += 1
    for kind, counter in sequences.items():
        print(f"{kind}: {sum(counter.values())} episodes; skill sequences over the burner's frames:")
        for sequence, count in counter.most_common(6):
            print(f"  {sequence}: {count}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
