"""How much smaller must an open-loop library's action error be to do what the recorded actions do?

An open-loop skill plan is a fixed action sequence: ``skill_replay.py --per-subtask`` runs the decoder's
reconstruction ``a_hat`` of each subtask's stretch from the state where the expert started it. Here the same
stretches run with the error scaled, ``a_s = a + s (a_hat - a)`` (``s = 1``: the library's own ``skills`` column,
``s = 0``: the raw replay), so the success rate as a function of ``s`` says how far the decoder's error has to shrink
for a target rate. ``--white`` adds a control: the same stretches with white Gaussian noise in place of the decoder's
error, per window and action dimension of the same root mean square, scaled alike. Where white noise of the decoder's
size costs little and the decoder's error costs much, what fails is the error's structure (a drift that the joint-
velocity commands integrate), not its size::

    python error_scale_replay.py --library LIB --dataset DATASET --extraction EXTRACTION --episodes 20 \
        [--scales 0,0.25,0.5,0.75,1] [--white] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[4]
for _path in (REPO, REPO / "benchmarks"):  # the package from a checkout without an install; skill_replay.py there
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

from skill_replay import (  # noqa: E402
    SubtaskEnvs,
    _segments_by_episode,
    encode_windows,
    episode_seeds,
    load_open_loop_library,
    skill_plan,
    subtask_stretches,
)


def white_error(library: Any, actions: np.ndarray, segments: list[Any], plan: np.ndarray,
                rng: np.random.Generator) -> np.ndarray:
    """White Gaussian noise with the root mean square of ``plan - actions`` per window and action dimension."""
    windows, _ = encode_windows(library, actions, segments)
    noise = np.zeros_like(actions)
    for start, end, _ in windows:
        rms = np.sqrt(np.mean((plan[start:end] - actions[start:end]) ** 2, axis=0))
        noise[start:end] = rng.normal(size=(end - start, actions.shape[1])) * rms
    return noise


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--library", required=True, help="an open-loop skill library folder")
    parser.add_argument("--dataset", required=True, help="kitchen Minari dataset folder")
    parser.add_argument("--extraction", required=True, help="extraction folder of that dataset")
    parser.add_argument("--episodes", type=int, default=20, help="episodes whose subtasks are replayed")
    parser.add_argument("--scales", default="0,0.25,0.5,0.75,1", help="comma-separated error scales s")
    parser.add_argument("--white", action="store_true", help="also replay white noise of the decoder error's size")
    parser.add_argument("--robot-noise", type=float, default=0.01, help="the kitchen's robot_noise_ratio")
    parser.add_argument("--seed", type=int, default=0, help="seed of the white noise")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()

    import torch as th

    from sb3_extract.envs.kitchen_data import load_kitchen_dataset

    th.set_num_threads(1)
    library = load_open_loop_library(args.library)
    scales = [float(s) for s in args.scales.split(",")]
    dataset = load_kitchen_dataset(args.dataset)
    by_episode = _segments_by_episode(args.extraction)
    seeds = episode_seeds(dataset)
    rng = np.random.default_rng(args.seed)
    envs = SubtaskEnvs(args.robot_noise)
    run = envs.run

    modes = ["decoder", "white"] if args.white else ["decoder"]
    attempts = []
    indices = list(range(min(args.episodes, dataset.total_episodes)))
    for index, episode in zip(indices, dataset.iterate_episodes(episode_indices=indices), strict=True):
        actions = np.asarray(episode.actions, dtype=np.float32)
        segments = sorted(by_episode[index], key=lambda s: s.start)
        plan, _ = skill_plan(library, actions, segments)
        if len(plan) != len(actions):  # the mix needs one planned action per recorded one
            raise SystemExit(f"episode {index}: the extraction's segments cover {len(plan)} of its {len(actions)} "
                             "steps; pass an extraction made with short_segment_rule 'keep'")
        errors = {"decoder": plan - actions}
        if args.white:
            errors["white"] = white_error(library, actions, segments, plan, rng)
        states = np.asarray(episode.infos["sim_state"])
        for name, begin, end, _ in subtask_stretches(envs, episode):
            seed = seeds[index] + begin
            raw = run(name, states[begin], actions[begin:end], seed)
            attempt = {"episode": index, "subtask": name, "raw": raw}
            for mode in modes:
                for s in scales:
                    mixed = np.clip(actions[begin:end] + s * errors[mode][begin:end], library.action_low,
                                    library.action_high)
                    attempt[f"{mode} {s:g}"] = run(name, states[begin], mixed, seed)
            attempts.append(attempt)
            print(json.dumps(attempt), flush=True)
    envs.close()

    keys = [f"{mode} {s:g}" for mode in modes for s in scales]
    tally: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for attempt in attempts:
        for key in ["raw", *keys]:
            tally[attempt["subtask"]][key] += attempt[key]
            tally["all"][key] += attempt[key]
        tally[attempt["subtask"]]["attempts"] += 1
        tally["all"]["attempts"] += 1
    print(f"{'subtask':<15} {'attempts':>8} {'raw':>5} " + " ".join(f"{k:>12}" for k in keys))
    for name, t in sorted(tally.items(), key=lambda kv: kv[0] == "all"):
        print(f"{name:<15} {t['attempts']:>8} {t['raw']:>5} " + " ".join(f"{t[k]:>12}" for k in keys))
    print("share of raw:  " + "  ".join(f"{k} {tally['all'][k] / max(tally['all']['raw'], 1):.0%}" for k in keys))
    if args.json:
        Path(args.json).write_text(json.dumps({"library": args.library, "episodes": len(indices), "scales": scales,
                                               "tally": tally, "attempts": attempts}, indent=1))


if __name__ == "__main__":
    main()
