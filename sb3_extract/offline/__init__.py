"""Offline pipeline: trajectory datasets, frame/state embedders and skill extraction (EXTRACT phase 1)."""

from sb3_extract.offline.backbones import CLIPEmbedder, R3MEmbedder
from sb3_extract.offline.cluster import (
    ClusterConfig,
    ExtractionResult,
    Segment,
    SkillClusterer,
    compute_differences,
    extract_skills,
    median_filter,
    segment,
)
from sb3_extract.offline.datasets import (
    LazyFrames,
    Trajectory,
    TrajectoryDataset,
    load_dataset,
    load_hdf5,
    load_minari,
    validate,
)
from sb3_extract.offline.embed import (
    ActionEmbedder,
    Embedder,
    ProprioEmbedder,
    StateEmbedder,
    dataset_fingerprint,
    embed_dataset,
    make_embedder,
)

__all__ = [
    "ActionEmbedder",
    "CLIPEmbedder",
    "ClusterConfig",
    "Embedder",
    "ExtractionResult",
    "LazyFrames",
    "ProprioEmbedder",
    "R3MEmbedder",
    "Segment",
    "SkillClusterer",
    "StateEmbedder",
    "Trajectory",
    "TrajectoryDataset",
    "compute_differences",
    "dataset_fingerprint",
    "embed_dataset",
    "extract_skills",
    "load_dataset",
    "load_hdf5",
    "load_minari",
    "make_embedder",
    "median_filter",
    "segment",
    "validate",
]
