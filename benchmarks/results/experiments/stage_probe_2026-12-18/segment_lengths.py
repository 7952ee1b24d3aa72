"""Extracted segments grouped by (skill, the data's subtask that fills most of the segment): count, median and mean
length; then each subtask's median run length in the data: ``python segment_lengths.py DATASET EXTRACTION``."""

import csv
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np


def main(dataset_path: str, extraction_path: str) -> None:
    from sb3_extract.envs.kitchen import ALL_SUBTASKS
    from sb3_extract.envs.kitchen_data import load_kitchen_dataset

    sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # benchmarks/, for skill_replay._runs
    from skill_replay import _runs

    labels = [np.asarray(e.infos["subtask"]) for e in load_kitchen_dataset(dataset_path).iterate_episodes()]
    lengths = defaultdict(list)
    with open(Path(extraction_path) / "segments.csv", newline="") as handle:
        for s in csv.DictReader(handle):
            values, counts = np.unique(labels[int(s["trajectory"])][int(s["start"]):int(s["end"])], return_counts=True)
            main_label = int(values[counts.argmax()])
            name = ALL_SUBTASKS[main_label] if main_label >= 0 else "none"
            lengths[(int(s["skill"]), name)].append(int(s["end"]) - int(s["start"]))
    for key, values in sorted(lengths.items()):
        if len(values) > 50:
            print(key, len(values), int(np.median(values)), round(float(np.mean(values)), 1))
    runs = defaultdict(list)
    for episode in labels:
        for start, end, label in _runs(episode):
            runs[ALL_SUBTASKS[label]].append(end - start)
    print({name: int(np.median(v)) for name, v in runs.items()})


if __name__ == "__main__":
    main(*sys.argv[1:3])
