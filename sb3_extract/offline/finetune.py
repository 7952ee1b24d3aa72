"""Fine-tuning a pretrained skill library on a small set of target-task demonstrations (the paper's LIBERO step).

The target demos are labelled with the library's *saved* clustering model (no refitting: the skill ids keep
their meaning), cut into segments with the same smoothing and segment rules, and the whole skill model
(decoder, encoder and both priors) continues training from the library's weights with the loss of
:mod:`sb3_extract.skill_model`. The result is a new library in ``<out_dir>/library``; the source library is
never modified. Checkpoints and ``resume`` work as in :mod:`sb3_extract.offline.pretrain`.
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_extract.library import SkillLibrary
from sb3_extract.offline.checkpoints import check_output_dir, jsonable, run_fingerprint, write_json
from sb3_extract.offline.pretrain import LIBRARY_DIR, _check_dataset, _language_array, _segment_stats, build_windows
from sb3_extract.offline.segments import check_segments, segments_to_array
from sb3_extract.offline.training import TrainConfig, train_skill_model, trainable_copy

logger = logging.getLogger(__name__)

__all__ = ["FinetuneConfig", "finetune_library", "label_with_library"]


@dataclass(frozen=True)
class FinetuneConfig(TrainConfig):
    """Fine-tuning settings (optimisation as :class:`~sb3_extract.offline.training.TrainConfig`, fewer epochs)."""

    epochs: int = 20
    """Number of passes over the target demos' segments."""
    embed_batch_size: int = 256
    """Frames embedded at once when labelling the target demos."""
    cache_dir: str | None = None
    """Folder caching the target demos' embeddings (None: no cache)."""


def _embedder_from_library(library: SkillLibrary, overrides: dict[str, Any] | None) -> Any:
    from sb3_extract.offline.embed import make_embedder

    info = library.embedder or {}
    if "name" not in info:
        raise ValueError(
            "The library does not record which embedder its skills were extracted with, so the target demos cannot "
            "be labelled: pass embeddings=... (or segments=...) explicitly."
        )
    kwargs = {**info.get("kwargs", {}), **(overrides or {})}
    return make_embedder(info["name"], **kwargs)


def label_with_library(
    library: SkillLibrary,
    dataset: Any,
    embeddings: list[np.ndarray] | None = None,
    embedder: Any = None,
    embedder_kwargs: dict[str, Any] | None = None,
    batch_size: int = 256,
    cache_dir: str | os.PathLike | None = None,
    progress: bool = True,
) -> tuple[list[np.ndarray], list[Any]]:
    """Label a dataset with the library's saved clustering model: (per-step labels, segments).

    :param embeddings: per-trajectory embeddings made with the library's embedder (computed if None)
    :param embedder: an embedder object to use instead of re-creating the library's
    :param embedder_kwargs: overrides of the recorded embedder arguments (e.g. a moved checkpoint path)
    """
    from sb3_extract.offline.cluster import SkillClusterer, segment
    from sb3_extract.offline.embed import embed_dataset

    if library.clustering is None:
        raise ValueError(
            f"Library {library.path or ''} has no saved clustering model, so new demos cannot be labelled with its "
            "skills; pretrain it from an extraction (sb3-extract pretrain) to store one."
        )
    clusterer = SkillClusterer.from_arrays(library.clustering)
    if clusterer.config.n_skills != library.n_skills:
        raise ValueError(f"The library's clustering has {clusterer.config.n_skills} skills but its model {library.n_skills}")
    if embeddings is None:
        embedder = embedder if embedder is not None else _embedder_from_library(library, embedder_kwargs)
        cache = None if cache_dir is None else Path(cache_dir)
        embeddings = embed_dataset(dataset, embedder, batch_size=batch_size, cache_dir=cache, progress=progress)
    if len(embeddings) != len(dataset):
        raise ValueError(f"Got embeddings of {len(embeddings)} trajectories for a dataset of {len(dataset)}")
    labels = clusterer.predict(embeddings)
    return labels, segment(labels, clusterer.config)


def _weights_digest(library: SkillLibrary) -> str:
    digest = hashlib.sha256()
    for key, value in sorted(library.model.state_dict().items()):
        digest.update(key.encode())
        digest.update(value.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def finetune_library(
    library: SkillLibrary | str | os.PathLike,
    dataset: Any,
    config: FinetuneConfig | None = None,
    out_dir: str | os.PathLike = "finetune_out",
    embeddings: list[np.ndarray] | None = None,
    segments: Sequence[Any] | np.ndarray | None = None,
    embedder: Any = None,
    embedder_kwargs: dict[str, Any] | None = None,
    language_embeddings: np.ndarray | None = None,
    resume: bool = False,
    callback: Callable[[int, dict[str, float]], None] | None = None,
) -> SkillLibrary:
    """Continue training a library on target demos and save the result as a new library in ``<out_dir>/library``.

    :param library: the pretrained library (or its folder); left unchanged
    :param dataset: the target-task ``TrajectoryDataset``; its action dimension must equal the library's
    :param config: fine-tuning settings
    :param out_dir: run folder (library, checkpoints, history, ``segments.csv`` of the target labels)
    :param embeddings: target embeddings made with the library's embedder (default: computed)
    :param segments: ready-made ``(trajectory, start, end, skill)`` segments (skips labelling)
    :param embedder: embedder object for labelling (default: re-created from ``library.embedder``)
    :param embedder_kwargs: overrides of the recorded embedder arguments
    :param language_embeddings: ``(n_trajectories, D)`` instruction embeddings if the library's priors take language
    :param resume: continue from the last checkpoint in ``out_dir``
    :param callback: ``callback(epoch, metrics)`` after each epoch
    :return: the fine-tuned library
    """
    config = config or FinetuneConfig()
    if not isinstance(library, SkillLibrary):
        library = SkillLibrary.load(library, device="cpu")
    _check_dataset(dataset)
    if int(dataset.act_dim) != library.config.action_dim:
        raise ValueError(
            f"Dataset {dataset.source!r} has {dataset.act_dim}-d actions but the library decodes "
            f"{library.config.action_dim}-d actions: fine-tune on demos of the robot/action space the library was "
            "pretrained on."
        )
    if (
        dataset.action_low is not None
        and dataset.action_high is not None
        and not (np.allclose(dataset.action_low, library.action_low) and np.allclose(dataset.action_high, library.action_high))
    ):
        logger.warning("The dataset's action bounds differ from the library's; the library's bounds are kept.")
    if segments is None:
        _, segments = label_with_library(
            library,
            dataset,
            embeddings,
            embedder,
            embedder_kwargs,
            config.embed_batch_size,
            config.cache_dir,
            config.progress_bar,
        )
    seg_array = segments_to_array(segments)
    check_segments(seg_array, dataset.lengths, library.n_skills)
    language = _language_array(dataset, language_embeddings)
    train_windows, val_windows = build_windows(dataset, seg_array, library.config, config, language)
    out = check_output_dir(out_dir, resume)

    model = trainable_copy(library.model).cpu()
    fingerprint = run_fingerprint(seg_array, library.config, config, extra={"base_weights": _weights_digest(library)})
    rank = int(os.environ.get("RANK", "0"))
    if rank == 0:
        write_json(out / "train_config.json", {"kind": "finetune", "config": config.to_dict(), "base_library": library.path})
        _write_segments(out / "segments.csv", seg_array)
    result = train_skill_model(model, train_windows, val_windows, config, out, fingerprint, resume, callback, desc="finetune")

    final = result.history[-1] if result.history else {}
    stats = dict(library.stats)
    stats["finetune"] = jsonable(
        {
            **_segment_stats(seg_array, library.n_skills),
            "base_library": library.path,
            "dataset": {"source": dataset.source, "n_trajectories": len(dataset), "total_steps": dataset.total_steps},
            "epochs": result.epochs,
            "steps": result.steps,
            "final_losses": {k: v for k, v in final.items() if "/" in k},
        }
    )
    tuned = SkillLibrary(
        model.cpu(),
        library.action_low,
        library.action_high,
        progress_threshold=library.progress_threshold,
        max_skill_len=library.max_skill_len,
        z_max=library.z_max,
        embedder=library.embedder,
        env_id=dataset.env_id or library.env_id,
        clustering=library.clustering,
        stats=stats,
    )
    if rank == 0:
        tuned.save(out / LIBRARY_DIR)
    return tuned


def _write_segments(path: Path, segments: np.ndarray) -> None:
    from sb3_extract.offline.cluster import Segment
    from sb3_extract.offline.extraction_io import write_segments_csv

    tmp = path.with_name(f".{path.name}.tmp")
    write_segments_csv(tmp, [Segment(*map(int, row)) for row in segments])
    os.replace(tmp, path)
