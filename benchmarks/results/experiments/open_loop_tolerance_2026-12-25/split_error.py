"""An open-loop library's action error on the episodes it trained on vs the ones its pretraining held out.

The plan is ``skill_replay.skill_plan``'s (the encoder's mean argument per window, the decoder run free), the error
the mean ``|a_hat - a|`` per action dimension over each episode's windows, averaged over episodes. The split is the
pretraining's own (``split_segments``: a seeded ``val_fraction`` of the trajectories), recomputed from the library's
training settings, so no episode is counted on the wrong side::

    python split_error.py --library LIB --dataset DATASET --extraction EXTRACTION [--train-episodes 60] \
        [--val-episodes 40]

``--train-episodes N``: the first N episodes (those of them that are held out count as held out); ``--val-episodes
M``: M more held-out episodes (the first M of the held-out set).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[4]
for _path in (REPO, REPO / "benchmarks"):  # the package from a checkout without an install; skill_replay.py there
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

from skill_replay import _segments_by_episode, load_open_loop_library, skill_plan  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--library", required=True, help="an open-loop skill library folder (final_library)")
    parser.add_argument("--dataset", required=True, help="the kitchen dataset it was pretrained on")
    parser.add_argument("--extraction", required=True, help="the extraction it was pretrained on")
    parser.add_argument("--train-episodes", type=int, default=60)
    parser.add_argument("--val-episodes", type=int, default=40)
    args = parser.parse_args()

    import torch as th

    from sb3_extract.envs.kitchen_data import load_kitchen_dataset
    from sb3_extract.offline.training import split_segments

    th.set_num_threads(1)
    library = load_open_loop_library(args.library)
    train_config = json.loads((Path(args.library).parent / "train_config.json").read_text())["config"]
    dataset = load_kitchen_dataset(args.dataset)
    by_episode = _segments_by_episode(args.extraction)
    segments = np.array([[s.trajectory, s.start, s.end, s.skill] for parts in by_episode.values() for s in parts])
    _, val_segments = split_segments(segments, dataset.total_episodes, train_config["val_fraction"],
                                     train_config["seed"])
    held_out = sorted({int(t) for t in val_segments[:, 0]})
    indices = sorted(set(range(args.train_episodes)) | set(held_out[: args.val_episodes]))
    errors: dict[str, list[float]] = {"trained on": [], "held out": []}
    for index, episode in zip(indices, dataset.iterate_episodes(episode_indices=indices), strict=True):
        _, stats = skill_plan(library, np.asarray(episode.actions, dtype=np.float32),
                              sorted(by_episode[index], key=lambda s: s.start))
        lengths = np.array([s["length"] for s in stats])
        error = float((np.array([s["abs_error"] for s in stats]) * lengths).sum() / lengths.sum())
        errors["held out" if index in set(held_out) else "trained on"].append(error)
    for side, values in errors.items():
        print(f"{side}: {len(values)} episodes, mean |a_hat - a| per action dim {np.mean(values):.4f}")


if __name__ == "__main__":
    main()
