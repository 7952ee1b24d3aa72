"""``sb3-extract finetune``: a library + target-task demos (labelled with the library's saved clustering) -> a new library."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sb3_extract.commands.common import add_config_argument, dataset_spec
from sb3_extract.commands.config import add_dataclass_arguments, load_yaml_config, resolve
from sb3_extract.commands.pretrain import load_language
from sb3_extract.offline.extract import open_dataset
from sb3_extract.offline.finetune import FinetuneConfig

NAME = "finetune"
HELP = "Fine-tune a skill library on target-task demos labelled with its saved clustering model; write <out>/library."


@dataclass(frozen=True)
class FinetuneOptions:
    """Inputs and outputs of ``sb3-extract finetune`` (training options are :class:`FinetuneConfig`'s)."""

    library: str
    """Folder of the pretrained library (left unchanged)."""
    dataset: str
    """Target-task demos: .npz or .hdf5/.h5 file, or a local Minari id/folder."""
    out: str
    """Run folder: library/, checkpoints/, segments.csv (target labels), history.json."""
    dataset_kwargs: dict[str, Any] | None = None
    """Dataset loader options."""
    embedder_kwargs: dict[str, Any] | None = None
    """Overrides of the library's recorded embedder options (e.g. a moved checkpoint path)."""
    resume: bool = False
    """Continue an interrupted run from its last checkpoint in --out."""
    language_embeddings: str | None = None
    """.npy file of (n_trajectories, D) instruction embeddings if the library's priors take language."""
    language_model: str | None = None
    """Embed each trajectory's instruction with this sentence-transformers model ('default': all-MiniLM-L6-v2)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    add_dataclass_arguments(parser, FinetuneOptions)
    add_dataclass_arguments(parser, FinetuneConfig)


def run(args: argparse.Namespace) -> int:
    from sb3_extract.offline.finetune import finetune_library
    from sb3_extract.offline.pretrain import LIBRARY_DIR

    options, config = resolve(args, [FinetuneOptions, FinetuneConfig], load_yaml_config(args.config))
    dataset, _ = open_dataset(dataset_spec(options.dataset), options.dataset_kwargs)
    library = finetune_library(
        Path(options.library).expanduser(),
        dataset,
        config,
        Path(options.out).expanduser(),
        embedder_kwargs=options.embedder_kwargs,
        language_embeddings=load_language(options.language_embeddings, options.language_model, dataset),
        resume=options.resume,
    )
    losses = library.stats["finetune"]["final_losses"]
    print(f"Fine-tuned {library!r}; final losses " + ", ".join(f"{k}={v:.4f}" for k, v in sorted(losses.items())))
    print(f"Library: {Path(options.out).expanduser() / LIBRARY_DIR}")
    return 0
