"""Speed of the offline pipeline's phase 1 (issue 3, "Speed"): not a timed test, a measurement.

1. Embedding overhead: frames/s of :func:`embed_dataset` with the R3M embedder (random weights in R3M's
   checkpoint format) against the bare ``convnet`` forward on the same, already normalised batch.
   Overhead = bare_fps / pipeline_fps - 1 (target <= 10%).
2. Skill extraction at Kitchen-mixed scale: differences + K-means + median filter + segmentation (+ the sampled
   silhouette) on 156,560 x 2048 float32 embeddings in ~600 trajectories (target < 60 s on 2 cores).
   The embeddings are "random-ish": each trajectory walks through a few of 8 random skill directions with noise.

Usage::

    python benchmarks/offline_speed.py [--threads 2] [--arch resnet50] [--image-size 64] [--frames 512]
        [--n-frames 156560] [--skip-embed] [--skip-cluster] [--device cpu]

The last line printed is one JSON object with every number.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from sb3_extract.offline import ClusterConfig, Trajectory, TrajectoryDataset, embed_dataset, extract_skills
from sb3_extract.offline.backbones import R3MEmbedder, resnet, save_r3m_checkpoint


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def bench_embedding(arch: str, image_size: int, n_frames: int, batch_size: int, repeats: int, device: str) -> dict:
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, size=(n_frames, image_size, image_size, 3), dtype=np.uint8)
    # the same frames as a dataset of trajectories of batch_size steps, so that the pipeline runs the very
    # batches the bare forward runs (embedded through the whole pipeline, no cache)
    dataset = TrajectoryDataset(
        [
            Trajectory(np.zeros((len(chunk), 1)), np.zeros((len(chunk), 1)), images=chunk, name=f"t{i}")
            for i, chunk in enumerate(frames[a : a + batch_size] for a in range(0, n_frames, batch_size))
        ]
    )
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = save_r3m_checkpoint(resnet(arch), Path(tmp) / "model.pt")
        embedder = R3MEmbedder(ckpt, device=device, batch_size=batch_size)
    dev = embedder.device
    normalised = [
        embedder.preprocess(torch.from_numpy(frames[a : a + batch_size]).to(dev).permute(0, 3, 1, 2).float())
        for a in range(0, n_frames, batch_size)
    ]

    def bare() -> tuple[float, float]:
        start, cpu = time.perf_counter(), time.process_time()
        with torch.no_grad():
            for x in normalised:
                embedder.convnet(x)
        _sync(dev)
        return time.perf_counter() - start, time.process_time() - cpu

    def pipeline() -> tuple[float, float]:
        start, cpu = time.perf_counter(), time.process_time()
        embed_dataset(dataset, embedder, batch_size=batch_size, progress=False)
        _sync(dev)
        return time.perf_counter() - start, time.process_time() - cpu

    bare(), pipeline()  # warm-up
    bare_times, pipe_times = [], []
    for _ in range(repeats):  # interleaved, so that load from other processes hits both alike
        bare_times.append(bare())
        pipe_times.append(pipeline())
    # the fastest repeat is the one least disturbed by other processes on a shared machine
    bare_fps = n_frames / min(t for t, _ in bare_times)
    pipe_fps = n_frames / min(t for t, _ in pipe_times)
    bare_cpu_fps = n_frames / min(c for _, c in bare_times)
    pipe_cpu_fps = n_frames / min(c for _, c in pipe_times)
    return {
        "arch": arch,
        "image_size": image_size,
        "frames": n_frames,
        "batch_size": batch_size,
        "device": str(dev),
        "dim": embedder.dim,
        "bare_forward_fps": round(bare_fps, 1),
        "embed_dataset_fps": round(pipe_fps, 1),
        "overhead": round(bare_fps / pipe_fps - 1.0, 4),
        # frames per CPU second (user + sys): insensitive to other processes' load when --threads 1
        "bare_forward_cpu_fps": round(bare_cpu_fps, 1),
        "embed_dataset_cpu_fps": round(pipe_cpu_fps, 1),
        "overhead_cpu": round(bare_cpu_fps / pipe_cpu_fps - 1.0, 4),
        "bare_wall_cpu_s": [[round(t, 3), round(c, 3)] for t, c in bare_times],
        "pipeline_wall_cpu_s": [[round(t, 3), round(c, 3)] for t, c in pipe_times],
    }


def make_embeddings(n_frames: int, n_traj: int, dim: int, n_skills: int = 8, seed: int = 0) -> list[np.ndarray]:
    """Per-trajectory embeddings: a random first frame plus, per phase, one of ``n_skills`` directions and noise."""
    rng = np.random.default_rng(seed)
    lengths = rng.integers(150, 370, size=n_traj)
    lengths = np.maximum((lengths * (n_frames / lengths.sum())).astype(np.int64), 8)
    lengths[-1] += n_frames - lengths.sum()
    directions = rng.standard_normal((n_skills, dim), dtype=np.float32) * 2.0
    out = []
    for T in lengths:
        n_phases = int(rng.integers(3, 6))
        cuts = np.sort(rng.choice(np.arange(1, T), size=n_phases - 1, replace=False))
        phase = np.searchsorted(cuts, np.arange(T), side="right")
        skills = rng.integers(0, n_skills, size=n_phases)
        emb = rng.standard_normal((T, dim), dtype=np.float32)
        emb += directions[skills[phase]]
        emb += rng.standard_normal(dim, dtype=np.float32)  # the trajectory's own first-frame offset
        out.append(emb)
    return out


def bench_cluster(n_frames: int, n_traj: int, dim: int) -> dict:
    start = time.perf_counter()
    embeddings = make_embeddings(n_frames, n_traj, dim)
    gen_s = time.perf_counter() - start
    config = ClusterConfig(n_skills=8)
    start, cpu_start = time.perf_counter(), time.process_time()
    result = extract_skills(embeddings, config)
    total, cpu_total = time.perf_counter() - start, time.process_time() - cpu_start
    stats = result.stats
    return {
        "n_frames": int(sum(len(e) for e in embeddings)),
        "n_trajectories": len(embeddings),
        "dim": dim,
        "config": config.to_dict(),
        "generate_s": round(gen_s, 2),
        "extract_total_s": round(total, 2),
        # CPU seconds of this process (user + sys, all threads): on an otherwise idle 2-core machine the wall time
        # is at most this, whatever other processes do to the wall time here
        "extract_cpu_s": round(cpu_total, 2),
        "extract_without_silhouette_s": round(total - stats["timings"]["silhouette_s"], 2),
        "timings_s": {k: round(v, 2) for k, v in stats["timings"].items()},
        "algorithm": stats["fit"]["algorithm"],
        "kmeans_iters": stats["fit"]["n_iter"],
        "n_segments": stats["n_segments"],
        "silhouette": None if stats["silhouette"] is None else round(stats["silhouette"], 4),
        "peak_rss_gb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--arch", default="resnet50")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--frames", type=int, default=512, help="frames for the embedding benchmark")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--n-frames", type=int, default=156_560, help="frames for the clustering benchmark")
    parser.add_argument("--n-traj", type=int, default=600)
    parser.add_argument("--dim", type=int, default=2048)
    parser.add_argument("--skip-embed", action="store_true")
    parser.add_argument("--skip-cluster", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    try:  # sklearn/numpy BLAS threads as well, when threadpoolctl is there (it comes with scikit-learn)
        from threadpoolctl import threadpool_limits

        threadpool_limits(args.threads)
    except ImportError:
        pass
    report: dict = {"machine": platform.processor() or platform.machine(), "threads": args.threads, "torch": torch.__version__}
    if not args.skip_embed:
        report["embedding"] = bench_embedding(
            args.arch, args.image_size, args.frames, args.batch_size, args.repeats, args.device
        )
        print("embedding:", report["embedding"], flush=True)
    if not args.skip_cluster:
        report["clustering"] = bench_cluster(args.n_frames, args.n_traj, args.dim)
        print("clustering:", report["clustering"], flush=True)
    print(json.dumps(report))


if __name__ == "__main__":
    main()
