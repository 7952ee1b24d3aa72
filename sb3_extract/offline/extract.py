"""The skill-extraction stage: dataset -> embeddings (cached) -> K-means -> smoothed labels -> skill segments.

:func:`extract_to_folder` writes an extraction folder (:mod:`sb3_extract.offline.extraction_io`); ``sb3-extract
extract`` (:mod:`sb3_extract.commands.extract`) and the demo (:mod:`sb3_extract.demo`) both run it.
:func:`open_dataset` resolves a dataset spec (default: the scripted kitchen dataset) for every stage.
"""

from __future__ import annotations

import importlib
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
    """Dataset: .npz or .hdf5/.h5 file, or a local Minari id/folder (default: the scripted kitchen dataset)."""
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


NO_DATASET_HINT = (
    "pass --dataset PATH (a .npz or .hdf5 file, or a local Minari dataset id/folder); the default scripted kitchen dataset"
)


def default_dataset_spec() -> str:
    """Path of the scripted kitchen dataset of :mod:`sb3_extract.envs.kitchen_data`, if it is installed and generated.

    :raises FileNotFoundError: telling the user to pass ``--dataset`` when it is not available
    """
    try:
        kitchen_data = importlib.import_module("sb3_extract.envs.kitchen_data")
    except ImportError as error:
        raise FileNotFoundError(f"No dataset given: {NO_DATASET_HINT} is unavailable ({error}).") from error
    path = Path(kitchen_data.default_dataset_path())
    if not path.exists():
        raise FileNotFoundError(
            f"No dataset given and the default scripted kitchen dataset {path} has not been generated: "
            f"{NO_DATASET_HINT.split(';')[0]}, or generate it with "
            f"`python -m sb3_extract.envs.kitchen_data --out {path}` (or `sb3-extract demo`)."
        )
    return str(path)


def open_dataset(spec: str | None, kwargs: dict[str, Any] | None = None) -> tuple[Any, str]:
    """Load a dataset (the default kitchen dataset when ``spec`` is None): (dataset, resolved spec)."""
    from sb3_extract.offline.datasets import load_dataset

    spec = spec or default_dataset_spec()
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
