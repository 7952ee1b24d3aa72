#!/usr/bin/env python
"""Generate a small kitchen dataset with the expert's variation sources switched off one at a time (action noise,
plan randomisation), to see which of them makes the data's windows need many dimensions
(``linear_code_replay.py`` on each)::

    python benchmarks/results/experiments/linear_codes_2026-12-22/variant_data.py --out DIR --episodes 240 \
        --action-noise 0.0 --variation 1.0
"""

from __future__ import annotations

import argparse

from sb3_extract.envs.kitchen_data import generate_kitchen_dataset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--episodes", type=int, default=240)
    parser.add_argument("--action-noise", type=float, default=0.03)
    parser.add_argument("--variation", type=float, default=1.0)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    path = generate_kitchen_dataset(args.out, episodes=args.episodes, seed=0, workers=args.workers,
                                    action_noise=args.action_noise, variation=args.variation, verbose=True)
    print(path)


if __name__ == "__main__":
    main()
