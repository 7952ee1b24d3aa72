"""Per-subtask replay of a closed-loop library (``benchmarks/skill_replay.py``'s attempts), split two ways: by the
subtask's place in its episode (the last one's stretch ends at the step the episode terminates) and by whether the
episode was in the library's training or held-out (validation) trajectories.

    python subtask_replay_split.py --library LIB --dataset DATA --extraction EXTRACTION --episodes 40 \
        [--held-out 40] [--json out.json]

``--held-out N`` replays the first N validation and the first N training episodes (the split of
``sb3_extract.offline.training.split_segments`` with the library's ``val_fraction`` and ``seed``) instead of the
first ``--episodes``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # benchmarks/
from skill_replay import _segments_by_episode, subtask_attempts  # noqa: E402


def tally(attempts: list[dict], key) -> dict[str, list[float]]:
    """``{group: [raw successes, skill successes among them, share]}``."""
    out: dict[str, list[float]] = defaultdict(lambda: [0, 0, 0.0])
    for attempt in attempts:
        if attempt["raw"]:
            group = out[key(attempt)]
            group[0] += 1
            group[1] += bool(attempt["skills"])
    for group in out.values():
        group[2] = round(group[1] / group[0], 3)
    return dict(sorted(out.items()))


def main() -> None:
    import torch as th

    from sb3_extract.envs.kitchen_data import load_kitchen_dataset
    from sb3_extract.library import SkillLibrary
    from sb3_extract.offline.training import split_segments

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--library", required=True)
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--extraction", required=True)
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--held-out", type=int, default=0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    th.set_num_threads(1)
    library = SkillLibrary.load(args.library)
    dataset = load_kitchen_dataset(args.dataset)
    by_episode = _segments_by_episode(args.extraction)
    groups = {"first": list(range(args.episodes))}
    if args.held_out:
        train = json.loads((Path(args.library).parent / "train_config.json").read_text())["config"]
        segments = np.loadtxt(Path(args.extraction) / "segments.csv", delimiter=",", skiprows=1, dtype=np.int64)
        val = sorted(set(split_segments(segments, dataset.total_episodes, train["val_fraction"], train["seed"])[1][:, 0]))
        groups = {"held_out": val[: args.held_out],
                  "training": [i for i in range(dataset.total_episodes) if i not in set(val)][: args.held_out]}
    result = {"library": args.library, "dataset": args.dataset}
    for name, episodes in groups.items():
        attempts = subtask_attempts(library, dataset, by_episode, episodes, 0.01, priors=False)
        result[name] = {
            "episodes": [int(i) for i in episodes],
            "all": tally(attempts, lambda a: "all"),
            "by_place": tally(attempts, lambda a: "last" if len(a["after"]) == 3 else "earlier"),
            "by_subtask_and_place": tally(attempts, lambda a: f"{a['subtask']} / "
                                          + ("last" if len(a["after"]) == 3 else "earlier")),
            "attempts": attempts,
        }
        print(name, {k: v for k, v in result[name].items() if k not in ("episodes", "attempts")}, flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
