"""The skill-extraction stage: dataset -> embeddings (cached) -> K-means -> smoothed labels -> skill segments.

:func:`extract_to_folder` writes an extraction folder (:mod:`sb3_extract.offline.extraction_io`); ``sb3-extract
extract`` (:mod:`sb3_extract.commands.extract`) and the demo (:mod:`sb3_extract.demo`) both run it.
:func:`open_dataset` loads a dataset spec for every stage (the CLI's default dataset is its own concern).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sb3_extract.offline.cluster import ClusterConfig

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExtractOptions:
    """Inputs and outputs of the extraction stage (``sb3-extract extract``); clustering options are :class:`ClusterConfig`."""

    out: str
    """Output folder (segments.csv, labels.npz, clustering.npz, stats.json, extraction.json)."""
    dataset: str | None = None
    """Dataset: .npz or .hdf5/.h5 file, or a local Minari id/folder (the CLI's default: the scripted kitchen dataset)."""
    dataset_kwargs: dict[str, Any] = field(default_factory=dict)
    """Options of the dataset loader, e.g. '{image_key: agentview_rgb}' for HDF5."""
    embedder: str = "state"
    """Embedder: 'r3m' (the paper's, needs checkpoint), 'clip', 'state', 'proprio' or 'action'."""
    embedder_kwargs: dict[str, Any] = field(default_factory=dict)
    """Embedder options, e.g. '{checkpoint: r3m/model.pt, device: cuda}'."""
    embed_batch_size: int = 256
    """Frames embedded at once."""
    cache_dir: str | None = "~/.cache/sb3-extract/embeddings"
    """Embedding cache (keyed by data and embedder content); 'none' disables it."""
    on_bad: str = "raise"
    """Bad trajectories (NaN/inf, shorter than the smoothing window, bad images): 'raise' or 'skip' (logged)."""
    overwrite: bool = False
    """Replace an existing output folder (only once the new extraction is complete)."""
    progress_bar: bool = True
    """Show progress bars."""


def open_dataset(spec: str, kwargs: dict[str, Any] | None = None) -> tuple[Any, str]:
    """Load a dataset (a file, a Minari folder or a local Minari id): (dataset, resolved spec: an existing path made
    absolute, so that later stages can reopen it from anywhere)."""
    from sb3_extract.offline.datasets import load_dataset

    path = Path(spec).expanduser()
    resolved = str(path.resolve()) if path.exists() else spec
    return load_dataset(resolved, **(kwargs or {})), resolved


def extract_to_folder(
    options: ExtractOptions, cluster_config: ClusterConfig, dataset: Any = None, spec: str | None = None
) -> tuple[Any, int]:
    """Embed, cluster and segment a dataset and write the extraction folder ``options.out``.

    :param dataset: an already loaded dataset (default: load ``options.dataset``)
    :param spec: how ``dataset`` was specified (recorded in the metadata so that later stages can reopen it)
    :return: the :class:`~sb3_extract.offline.cluster.ExtractionResult` and the number of trajectories kept
    """
    from sb3_extract.offline.cluster import extract_skills
    from sb3_extract.offline.datasets import validate
    from sb3_extract.offline.embed import embed_dataset, make_embedder
    from sb3_extract.offline.extraction_io import save_extraction

    out = Path(options.out).expanduser()
    if out.exists() and not options.overwrite:  # fail before any expensive step
        raise ValueError(f"Output folder {out} already exists: pass --overwrite or choose another folder.")
    embedder = make_embedder(options.embedder, **options.embedder_kwargs)
    if dataset is None:
        if options.dataset is None:
            raise ValueError("No dataset: set ExtractOptions.dataset or pass the loaded dataset")
        dataset, spec = open_dataset(options.dataset, options.dataset_kwargs)
    kept = validate(dataset, min_length=cluster_config.smoothing_window, on_bad=options.on_bad)
    kept_ids = {id(t) for t in kept}
    kept_indices = [i for i, t in enumerate(dataset) if id(t) in kept_ids]
    cache = None if options.cache_dir is None else Path(options.cache_dir).expanduser()
    embeddings = embed_dataset(kept, embedder, options.embed_batch_size, cache, options.progress_bar)
    result = extract_skills(embeddings, cluster_config)
    config_fn = getattr(embedder, "config", None)
    embedder_config = config_fn() if callable(config_fn) else {}
    metadata = {
        "dataset": {"spec": spec or options.dataset, "kwargs": options.dataset_kwargs, "metadata": dataset.metadata()},
        "kept_trajectories": kept_indices,
        "embedder": {
            "name": options.embedder,
            "kwargs": options.embedder_kwargs,
            "dim": int(embedder.dim),
            "config": embedder_config,
        },
        "cluster_config": cluster_config.to_dict(),
        "options": {k: v for k, v in vars(options).items()},
    }
    save_extraction(result, out, metadata, overwrite=options.overwrite)
    return result, len(kept)
