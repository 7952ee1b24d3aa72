#!/usr/bin/env python
"""Build the cached extractions of benchmark variants (K, embedder) without pretraining their libraries, and print
each variant's folder (``harness.sweep.prepare_extraction``: the same cache key as a sweep's)::

    PYTHONPATH=.:benchmarks python benchmarks/results/experiments/linear_codes_2026-12-22/extractions.py \
        --config benchmarks/configs/ablations.yaml --dataset DATA --cache CACHE --methods extract,extract_k15
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from harness.config import load_config
from harness.sweep import prepare_extraction


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", required=True)
    parser.add_argument("--dataset", required=True, type=Path)
    parser.add_argument("--cache", required=True, type=Path)
    parser.add_argument("--methods", required=True, help="comma-separated extract variants")
    args = parser.parse_args()
    config = load_config(args.config)
    for method in args.methods.split(","):
        folder = prepare_extraction(args.cache, args.dataset, config, method)
        stats = json.loads((folder / "stats.json").read_text())
        print(json.dumps({"method": method, "extraction": str(folder), "segments": stats.get("n_segments"),
                          "steps_per_skill": stats.get("steps_per_skill")}), flush=True)


if __name__ == "__main__":
    main()
