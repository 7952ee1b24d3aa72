"""``sb3-extract pretrain``: an extraction folder + its dataset -> a pretrained skill library."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_extract.commands.common import add_config_argument, dataset_spec
from sb3_extract.commands.config import add_dataclass_arguments, load_yaml_config, resolve
from sb3_extract.offline.extract import open_dataset
from sb3_extract.offline.pretrain import PretrainConfig

NAME = "pretrain"
HELP = "Pretrain the skill VAE and priors on an extraction; write <out>/library (resumable with --resume)."


@dataclass(frozen=True)
class PretrainOptions:
    """Inputs and outputs of ``sb3-extract pretrain`` (training options are :class:`PretrainConfig`'s)."""

    extraction: str
    """Folder written by `sb3-extract extract`."""
    out: str
    """Run folder: library/, checkpoints/, tensorboard/, history.json."""
    dataset: str | None = None
    """Dataset the extraction was made from (default: the one recorded in the extraction)."""
    dataset_kwargs: dict[str, Any] | None = None
    """Dataset loader options (default: the recorded ones)."""
    resume: bool = False
    """Continue an interrupted run from its last checkpoint in --out."""
    language_embeddings: str | None = None
    """.npy file of (n_trajectories, D) instruction embeddings for language-conditioned priors."""
    language_model: str | None = None
    """Embed each trajectory's instruction with this sentence-transformers model ('default': all-MiniLM-L6-v2)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    add_dataclass_arguments(parser, PretrainOptions)
    add_dataclass_arguments(parser, PretrainConfig)


def load_language(path: str | None, model: str | None = None, dataset: Any = None) -> np.ndarray | None:
    """Per-trajectory instruction embeddings from a ``.npy`` file or computed with a sentence-transformers model.

    :param path: ``.npy`` file of shape ``(n_trajectories, D)``
    :param model: ``'default'`` (bundled all-MiniLM-L6-v2) or a local sentence-transformers model folder
    :param dataset: the trajectories whose ``language`` instructions ``model`` embeds
    """
    if path is not None and model is not None:
        raise ValueError("Pass either --language-embeddings or --language-model, not both")
    if model is not None:
        try:
            from sb3_extract.language import default_embedder, instruction_embeddings

            return instruction_embeddings(dataset, default_embedder(None if model == "default" else model))
        except ImportError as error:
            raise ValueError(f"--language-model needs the language extra: {error}") from error
    if path is None:
        return None
    file = Path(path).expanduser()
    if not file.is_file():
        raise FileNotFoundError(f"No language embeddings file {file}")
    return np.load(file, allow_pickle=False)


def dataset_for_extraction(meta: dict[str, Any], spec: str | None, kwargs: dict[str, Any] | None, labels: list) -> Any:
    """Load the extraction's dataset and keep the trajectories the extraction kept (checked against its labels)."""
    recorded = meta.get("dataset", {})
    loader_kwargs = recorded.get("kwargs", {}) if kwargs is None else kwargs
    dataset, resolved = open_dataset(dataset_spec(spec or recorded.get("spec")), loader_kwargs)
    kept = meta.get("kept_trajectories", list(range(len(dataset))))
    if kept and max(kept) >= len(dataset):
        raise ValueError(
            f"Dataset {resolved} has {len(dataset)} trajectories, the extraction refers to trajectory {max(kept)}"
        )
    dataset = dataset.subset(kept) if len(kept) != len(dataset) else dataset
    lengths = [len(t) for t in dataset]
    if lengths != [len(lab) for lab in labels]:
        raise ValueError(
            f"Dataset {resolved} does not match the extraction (trajectory lengths differ): "
            "pass the --dataset the extraction was made from."
        )
    return dataset


def run(args: argparse.Namespace) -> int:
    from sb3_extract.offline.extraction_io import load_extraction
    from sb3_extract.offline.pretrain import LIBRARY_DIR, pretrain_library

    options, config = resolve(args, [PretrainOptions, PretrainConfig], load_yaml_config(args.config))
    extraction, meta = load_extraction(Path(options.extraction).expanduser())
    dataset = dataset_for_extraction(meta, options.dataset, options.dataset_kwargs, extraction.labels)
    library = pretrain_library(
        dataset,
        extraction,
        config,
        Path(options.out).expanduser(),
        language_embeddings=load_language(options.language_embeddings, options.language_model, dataset),
        embedder=meta.get("embedder"),
        resume=options.resume,
    )
    losses = library.stats["pretrain"]["final_losses"]
    print(f"Pretrained {library!r}; final losses " + ", ".join(f"{k}={v:.4f}" for k, v in sorted(losses.items())))
    print(f"Library: {Path(options.out).expanduser() / LIBRARY_DIR}")
    return 0
