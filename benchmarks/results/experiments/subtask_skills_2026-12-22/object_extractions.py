"""K-means extractions of the benchmark data on the objects' state alone (the arm's 18 dims left out): do their
segments follow the subtasks better than the default's? Writes one extraction folder per variant for
``linear_code_replay.py --extraction`` and prints how many of each segment's steps lie in its majority subtask.

    python object_extractions.py --dataset DATA --out DIR
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np

from sb3_extract.envs.kitchen_data import load_kitchen_dataset
from sb3_extract.offline.cluster import ClusterConfig, extract_skills
from sb3_extract.offline.datasets import load_minari
from sb3_extract.offline.embed import StateEmbedder, embed_dataset
from sb3_extract.offline.extraction_io import load_extraction, save_extraction

#: kitchen observation columns: 0-8 arm and finger positions, 9-17 their velocities, 18-38 object positions, 39-58
#: object velocities
VARIANTS = {"objects_qpos": range(18, 39), "objects_qpos_qvel": range(18, 59)}


def purity(extraction: Path, subtasks: list[np.ndarray]) -> tuple[float, float]:
    """(share of steps whose segment's majority subtask is theirs, median segment length)."""
    segments = load_extraction(extraction)[0].segments
    agree = sum(Counter(subtasks[s.trajectory][s.start : s.end].tolist()).most_common(1)[0][1] for s in segments)
    return agree / sum(len(s) for s in segments), float(np.median([len(s) for s in segments]))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--reference", nargs="*", default=[], help="other extraction folders to score the same way")
    args = parser.parse_args()
    episodes = load_kitchen_dataset(args.dataset).iterate_episodes()
    subtasks = [np.asarray(e.infos["subtask"])[: len(e.actions)] for e in episodes]
    dataset = load_minari(args.dataset)
    for folder in args.reference:
        share, median = purity(Path(folder), subtasks)
        print(f"{folder} purity {share:.3f}, median segment {median:.0f}", flush=True)
    for name, columns in VARIANTS.items():
        folder = Path(args.out) / f"extraction_{name}"
        if not (folder / "extraction.json").exists():
            embeddings = embed_dataset(dataset, StateEmbedder(indices=list(columns)), cache_dir=None, progress=False)
            save_extraction(extract_skills(embeddings, ClusterConfig(n_skills=8, seed=0)), folder,
                            {"dataset": args.dataset, "embedder": {"name": "state", "kwargs": {"indices": list(columns)}}})
        share, median = purity(folder, subtasks)
        print(f"{name} purity {share:.3f}, median segment {median:.0f}", flush=True)


if __name__ == "__main__":
    main()
