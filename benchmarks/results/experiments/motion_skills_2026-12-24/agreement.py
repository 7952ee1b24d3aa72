#!/usr/bin/env python
"""How well does an extraction's skills follow the scripted data's subtask labels? Per extraction folder: the
normalised mutual information and adjusted Rand index of its per-step clusters (skill // parts) with the subtask
labels, the share of steps in their cluster's majority subtask (purity), each cluster's majority subtask, the
segments' median length, and the share of the labels' boundaries with a cluster boundary within 5 steps::

    python agreement.py --dataset DATASET EXTRACTION [EXTRACTION ...] [--json out.json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

from sb3_extract.envs.kitchen import ALL_SUBTASKS
from sb3_extract.envs.kitchen_data import load_kitchen_dataset
from sb3_extract.offline.extraction_io import load_extraction


def agreement(subtasks: list[np.ndarray], clusters: list[np.ndarray], segment_lengths: list[int]) -> dict:
    y, c = np.concatenate(subtasks), np.concatenate(clusters)
    majority = {int(k): (ALL_SUBTASKS[int(np.bincount(y[c == k]).argmax())], round(float(np.bincount(y[c == k]).max()
                                                                                     / np.sum(c == k)), 3))
                for k in np.unique(c)}
    hits = total = 0
    for lab, clu in zip(subtasks, clusters, strict=True):
        mine = np.flatnonzero(clu[1:] != clu[:-1]) + 1
        for boundary in np.flatnonzero(lab[1:] != lab[:-1]) + 1:
            total += 1
            hits += bool(len(mine)) and int(np.abs(mine - boundary).min()) <= 5
    return {"nmi": round(float(normalized_mutual_info_score(y, c)), 3), "ari": round(float(adjusted_rand_score(y, c)), 3),
            "purity": round(float(sum(np.bincount(y[c == k]).max() for k in np.unique(c)) / len(y)), 3),
            "median_segment": float(np.median(segment_lengths)), "boundaries_within_5": round(hits / max(total, 1), 3),
            "clusters": majority}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", required=True)
    parser.add_argument("extractions", nargs="+")
    parser.add_argument("--json")
    args = parser.parse_args()
    subtasks = [np.asarray(ep.infos["subtask"])[: len(ep.actions)].astype(np.int64)
                for ep in load_kitchen_dataset(args.dataset).iterate_episodes()]
    out = {}
    for folder in args.extractions:
        result, meta = load_extraction(folder)
        parts = int(meta.get("parts", 1))
        clusters = [np.asarray(lab) // parts for lab in result.labels]
        # lengths of the segments before the split into parts: runs of one cluster
        lengths = [int(n) for clu in clusters for n in np.diff(np.r_[0, np.flatnonzero(clu[1:] != clu[:-1]) + 1, len(clu)])]
        out[folder] = {"parts": parts, **agreement(subtasks, clusters, lengths)}
        print(folder, json.dumps(out[folder]), flush=True)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(out, handle, indent=2)


if __name__ == "__main__":
    main()
