#!/usr/bin/env python
"""The default extraction's median segment on a kitchen dataset, per K-means seed and fitting algorithm, with each
fit's inertia per fitted row (lower: closer to the K-means optimum) and the last-segment statistics of
``kitchen_world.last_segment_stats``::

    python segment_medians.py --dataset DIR [--seeds 3] [--fits minibatch:3,kmeans:10] [--json OUT]

``minibatch:N`` is the default extraction above 20k rows (``MiniBatchKMeans``, N seedings), ``kmeans:N`` full
``KMeans`` with ``n_init`` N. Run from the repository root or anywhere: it finds ``benchmarks/`` beside this folder.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

BENCHMARKS = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(BENCHMARKS))

import kitchen_world  # noqa: E402


def parse_fits(text: str) -> list[tuple[bool, int]]:
    fits = []
    for item in text.split(","):
        name, _, n_init = item.partition(":")
        if name not in ("minibatch", "kmeans") or not n_init.isdigit():
            raise SystemExit(f"--fits: expected items like minibatch:3 or kmeans:10, got {item!r}")
        fits.append((name == "minibatch", int(n_init)))
    return fits


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", required=True, help="kitchen Minari dataset folder")
    parser.add_argument("--seeds", type=int, default=3, help="K-means seeds 0..N-1")
    parser.add_argument("--fits", default="minibatch:3,kmeans:10", help="comma-separated minibatch:N / kmeans:N")
    parser.add_argument("--json", default=None, help="write the rows here too")
    args = parser.parse_args()

    episodes = kitchen_world.load_episodes(args.dataset)
    rows = []
    for minibatch, n_init in parse_fits(args.fits):
        for seed in range(args.seeds):
            extraction = kitchen_world.default_extraction(episodes, seed=seed, minibatch=minibatch, n_init=n_init)
            fit = extraction.clusterer.fit_info  # both algorithms' inertia over the same rows (the fitted ones)
            row = {
                "fit": f"{'minibatch' if minibatch else 'kmeans'}:{n_init}",
                "seed": seed,
                "segments": len(extraction.segments),
                "median_segment": float(np.median([len(s) for s in extraction.segments])),
                "inertia_per_row": fit["inertia"] / fit["n_frames"],
                "epochs": fit["n_iter"],
                "fit_seconds": round(fit["seconds"], 2),
                **kitchen_world.last_segment_stats(episodes, extraction.segments),
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"dataset": str(Path(args.dataset).resolve()), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
