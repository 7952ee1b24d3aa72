"""Pretraining throughput and peak memory on kitchen-sized synthetic data (issue [offline], "Speed").

Kitchen-mixed has 621 trajectories, 156,560 steps, 59-d observations and 9-d actions. The segments here have
random lengths (geometric, mean ``--mean-segment``) and random skills; speed does not depend on the labels.
The run goes through :func:`pretrain_library` (the real loop: windows, padding, masks, AdamW, validation,
checkpoints) with the paper's model sizes (LSTM 128, z 5, batch 128, max_len 30).

Prints one JSON object on the last line: windows/s and action steps/s of training, batch-building rate alone,
peak resident memory (and peak GPU memory on CUDA).

    python benchmarks/pretrain_speed.py                       # vector priors, CPU, 1 thread
    python benchmarks/pretrain_speed.py --obs-type image --trajectories 60   # 64x64 frames, 4 stacked
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from types import SimpleNamespace

import numpy as np
import torch as th

from sb3_extract.offline.cluster import Segment
from sb3_extract.offline.datasets import Trajectory, TrajectoryDataset
from sb3_extract.offline.pretrain import PretrainConfig, pretrain_library


def make_data(n_traj: int, total_steps: int, mean_segment: float, image: bool, seed: int = 0):
    rng = np.random.default_rng(seed)
    lengths = np.full(n_traj, total_steps // n_traj)
    lengths[: total_steps - lengths.sum()] += 1
    trajectories, segments = [], []
    for i, length in enumerate(lengths.tolist()):
        images = rng.integers(0, 256, (length, 64, 64, 3), dtype=np.uint8) if image else None
        trajectories.append(
            Trajectory(
                rng.normal(size=(length, 59)).astype(np.float32),
                rng.uniform(-1, 1, (length, 9)).astype(np.float32),
                images=images,
            )
        )
        start = 0
        while start < length:
            end = min(length, start + int(rng.geometric(1.0 / mean_segment)))
            segments.append(Segment(i, start, end, int(rng.integers(8))))
            start = end
    dataset = TrajectoryDataset(trajectories, action_low=-np.ones(9), action_high=np.ones(9), source="synthetic-kitchen")
    return dataset, segments


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trajectories", type=int, default=621)
    parser.add_argument("--steps-total", type=int, default=156_560, help="dataset steps (kitchen-mixed: 156,560)")
    parser.add_argument("--mean-segment", type=float, default=25.0)
    parser.add_argument("--obs-type", choices=["vector", "image"], default="vector")
    parser.add_argument("--train-steps", type=int, default=60, help="gradient steps measured (after 5 warm-up steps)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    total = args.steps_total
    dataset, segments = make_data(args.trajectories, total, args.mean_segment, args.obs_type == "image")
    extraction = SimpleNamespace(segments=segments, clusterer=None, stats={})
    rss_data = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    common = dict(
        batch_size=128,
        tensorboard=False,
        progress_bar=False,
        val_fraction=0.0,
        device=args.device,
        obs_type=args.obs_type,
        frame_stack=4,
    )
    with tempfile.TemporaryDirectory() as tmp:
        # batch building alone (windows, padding, masks, frame stacks)
        from sb3_extract.offline.pretrain import build_windows

        config = PretrainConfig(epochs=1, **common)
        lib_warm = pretrain_library(dataset, extraction, PretrainConfig(max_steps=5, **common), f"{tmp}/warm")
        windows, _ = build_windows(
            dataset, np.array([(s.trajectory, s.start, s.end, s.skill) for s in segments]), lib_warm.config, config, None
        )
        order = np.random.default_rng(0).permutation(len(windows))
        n_batches = min(50, len(windows) // 128)
        t0 = time.perf_counter()
        valid = 0
        for b in range(n_batches):
            batch = windows[order[b * 128 : (b + 1) * 128]]
            valid += int(batch["mask"].sum())
        build_s = time.perf_counter() - t0

        if args.device.startswith("cuda"):
            th.cuda.reset_peak_memory_stats()
        t0 = time.perf_counter()
        library = pretrain_library(
            dataset, extraction, PretrainConfig(epochs=1000, max_steps=args.train_steps, **common), f"{tmp}/run"
        )
        wall = time.perf_counter() - t0
    stats = library.stats["pretrain"]
    result = {
        "benchmark": "pretrain_speed",
        "obs_type": args.obs_type,
        "device": args.device,
        "threads": args.threads,
        "trajectories": len(dataset),
        "dataset_steps": dataset.total_steps,
        "segments": len(segments),
        "train_steps": stats["steps"],
        "train_samples_per_s": round(stats["samples_per_s"], 1),
        "train_action_steps_per_s": round(stats["samples_per_s"] * valid / max(n_batches * 128, 1), 1),
        "batch_build_batches_per_s": round(n_batches / build_s, 1),
        "batch_build_samples_per_s": round(n_batches * 128 / build_s, 1),
        "wall_s_incl_setup_and_checkpoints": round(wall, 2),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "rss_after_data_mb": round(rss_data, 1),
    }
    if args.device.startswith("cuda"):
        result["peak_gpu_mb"] = round(th.cuda.max_memory_allocated() / 2**20, 1)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
