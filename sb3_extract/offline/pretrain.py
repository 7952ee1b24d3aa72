"""Skill-model pretraining (EXTRACT phase 2): skill segments -> a trained :class:`~sb3_extract.library.SkillLibrary`.

:func:`pretrain_library` builds a :class:`~sb3_extract.skill_model.SkillModel` for the dataset and the extracted
skills and trains it with :func:`train_skill_model` on padded, masked windows (:mod:`sb3_extract.offline.segments`),
minimising the model's single loss (see :mod:`sb3_extract.skill_model`)

.. math::

    L = \\|a - \\hat a\\|^2 + (l - \\hat l)^2 + \\beta\\,KL(q(z|a,d)\\,\\|\\,N(0,I))
        - \\sum_k \\tilde y_k \\log p_d(k|s_1) - \\log p_z(\\bar z|s_1,d),
    \\qquad \\tilde y = (1 - \\epsilon)\\,\\mathrm{onehot}(d) + \\epsilon / K

with AdamW. The output folder holds::

    library/            the final SkillLibrary (SkillLibrary.load reads it)
    checkpoints/        epoch_00005.pt ... (model, optimizer, epoch, step, RNG state; see offline.checkpoints)
    tensorboard/        scalars train/*, val/*, time/samples_per_s
    history.json        per-epoch train and validation losses
    train_config.json   the configuration used

The training loop itself (resumable checkpoints, validation, DDP under ``torchrun``) is
:func:`sb3_extract.offline.training.train_skill_model`; under DDP only rank 0 writes the library.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch as th

from sb3_extract.library import SkillLibrary
from sb3_extract.nets import ObsSpec
from sb3_extract.offline.checkpoints import (
    check_output_dir,
    jsonable,
    run_fingerprint,
    without_defaults,
    write_json,
)
from sb3_extract.offline.segments import SkillWindows, check_segments, obs_spec_for, segments_to_array
from sb3_extract.offline.training import TrainConfig, _dist_info, split_segments, train_skill_model
from sb3_extract.skill_model import SkillArchitecture, SkillModel, SkillModelConfig

#: architecture fields added after the 0.1 flat form, with their defaults (left out of :meth:`PretrainConfig.to_dict`
#: at those values)
ADDED_AFTER_0_1: dict[str, Any] = {"decoder_obs_exclude": (), "decoder_obs_noise": 0.0, "prior_kl_weight": 0.0,
                                   "prior_obs_exclude": (), "start_from_previous_action": False}

logger = logging.getLogger(__name__)

__all__ = ["LIBRARY_DIR", "PretrainConfig", "build_windows", "pretrain_library"]

LIBRARY_DIR = "library"


@dataclass(frozen=True)
class PretrainConfig(TrainConfig):
    """Pretraining settings: optimisation (:class:`TrainConfig`), the skill model's architecture (``model``, a
    :class:`~sb3_extract.skill_model.SkillArchitecture`) and skill execution.

    The defaults are the paper's (kitchen): LSTM width 128, z_dim 5, beta 1e-3, max length 30, batch 128, AdamW 1e-3.
    :meth:`to_dict` and :meth:`from_dict` use the flat form of the YAML files and flags, the architecture's fields at
    the top level beside the others (``{"epochs": 10, "hidden_dim": 64}``); :meth:`from_dict` also takes them nested
    under ``model``. ``PretrainConfig.from_dict({"hidden_dim": 64})`` equals
    ``PretrainConfig(model=SkillArchitecture(hidden_dim=64))``.
    """

    model: SkillArchitecture = field(default_factory=SkillArchitecture)
    """Architecture and loss weights of the skill model (its fields are spelled at the top level in YAML and flags)."""
    squash_args: bool = True
    """Decode ``z = z_max tanh(u / z_max)`` of the encoder's sample ``u``, the squashing the RL policy applies, so
    that pretraining and RL share one argument space (False: the raw sample, as 0.1 did)."""
    obs_type: str = "vector"
    """Prior input: 'vector' (observations), 'image' (stacked frames) or 'both' (a dict with 'state' and 'image')."""
    frame_stack: int = 4
    """Frames stacked for image observations (padded at a trajectory's start by repeating its first frame)."""
    language_cond: bool = False
    """Also feed the per-trajectory language embedding to encoder and decoder (needs language embeddings)."""
    progress_threshold: float = 1.0
    """A skill stops once its predicted progress reaches this value (stored in the library; the authors' 1.0)."""
    z_max: float = 2.0
    """Skill arguments are squashed to [-z_max, z_max] by the RL policy (stored in the library)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.model, SkillArchitecture):
            raise TypeError(f"PretrainConfig.model must be a SkillArchitecture, got {type(self.model).__name__}")
        if self.obs_type not in ("vector", "image", "both"):
            raise ValueError(f"obs_type must be 'vector', 'image' or 'both', got {self.obs_type!r}")
        if self.frame_stack < 1:
            raise ValueError(f"frame_stack must be >= 1, got {self.frame_stack}")
        if not 0.0 < self.progress_threshold <= 1.0:
            raise ValueError(f"progress_threshold must be in (0, 1], got {self.progress_threshold}")

    def to_dict(self) -> dict[str, Any]:
        """The flat form: every field, the architecture's at the top level (as YAML files, flags and runs store it).
        Fields added after 0.1 (:data:`ADDED_AFTER_0_1`, :data:`~sb3_extract.offline.training.TRAIN_FIELDS_ADDED_LATER`)
        appear only when they differ from their default, so an
        unchanged config keeps its stored form and the cache keys made from it."""
        data = {k: v for k, v in TrainConfig.to_dict(self).items() if k != "model"}
        arch = without_defaults(dataclasses.asdict(self.model), ADDED_AFTER_0_1)
        return {**arch, **data}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Any:
        """Config from the flat form (see :meth:`to_dict`) or with the architecture nested under ``model``."""
        data = dict(data)
        arch_names = {f.name for f in dataclasses.fields(SkillArchitecture)}
        nested = data.pop("model", None) or {}
        if isinstance(nested, SkillArchitecture):
            nested = dataclasses.asdict(nested)
        if not isinstance(nested, dict):
            raise ValueError(f"PretrainConfig 'model' must be a mapping of architecture fields, got {nested!r}")
        arch = {**{k: data.pop(k) for k in list(data) if k in arch_names}, **nested}
        unknown = sorted(set(arch) - arch_names)
        if unknown:
            raise ValueError(f"Unknown SkillArchitecture keys {unknown}; known keys are {sorted(arch_names)}")
        return super().from_dict({**data, "model": SkillArchitecture(**arch)})

    def model_config(self, action_dim: int, obs_spec: ObsSpec, n_skills: int, cond_dim: int = 0) -> SkillModelConfig:
        """The skill model's full config: the architecture plus the data's sizes and the argument squashing."""
        return SkillModelConfig(
            **dataclasses.asdict(self.model),
            action_dim=action_dim,
            obs_spec=obs_spec,
            n_skills=n_skills,
            arg_bound=self.z_max if self.squash_args else None,
            cond_dim=cond_dim,
        )


def _segment_stats(segments: np.ndarray, n_skills: int) -> dict[str, Any]:
    lengths = segments[:, 2] - segments[:, 1]
    skills = segments[:, 3]
    return {
        "n_segments": int(len(segments)),
        "segments_per_skill": np.bincount(skills, minlength=n_skills).tolist(),
        "mean_length_per_skill": [float(lengths[skills == k].mean()) if np.any(skills == k) else 0.0 for k in range(n_skills)],
        "mean_length": float(lengths.mean()) if len(lengths) else 0.0,
    }


def _check_dataset(dataset: Any) -> None:
    from sb3_extract.offline.datasets import validate

    if len(dataset) == 0:
        raise ValueError(f"Dataset {getattr(dataset, 'source', '')!r} is empty: there is nothing to pretrain on.")
    # bad trajectories raise here: skipping them would shift the trajectory indices the segments refer to
    validate(dataset, min_length=1, on_bad="raise")


def _action_bounds(dataset: Any, action_low: Any, action_high: Any) -> tuple[np.ndarray, np.ndarray]:
    low = action_low if action_low is not None else dataset.action_low
    high = action_high if action_high is not None else dataset.action_high
    if low is None or high is None:
        actions = np.concatenate([t.actions for t in dataset])
        logger.warning(
            "Dataset %r records no action bounds: using the data's min/max. Pass action_low/action_high to match the env.",
            dataset.source,
        )
        low, high = actions.min(axis=0), actions.max(axis=0)
    low_arr, high_arr = np.asarray(low, dtype=np.float32).reshape(-1), np.asarray(high, dtype=np.float32).reshape(-1)
    if low_arr.shape != (dataset.act_dim,) or high_arr.shape != (dataset.act_dim,):
        raise ValueError(f"Action bounds must have shape ({dataset.act_dim},), got {low_arr.shape} and {high_arr.shape}")
    return low_arr, high_arr


def _language_array(dataset: Any, language_embeddings: Any) -> np.ndarray | None:
    if language_embeddings is None:
        return None
    array = np.asarray(language_embeddings, dtype=np.float32)
    if array.ndim != 2 or len(array) != len(dataset):
        raise ValueError(f"language_embeddings must be (n_trajectories={len(dataset)}, D), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError("language_embeddings contain NaN/inf")
    return array


def build_windows(
    dataset: Any,
    segments: np.ndarray,
    model_config: SkillModelConfig,
    config: TrainConfig,
    language: np.ndarray | None,
) -> tuple[SkillWindows, SkillWindows | None]:
    """Train/validation windows of a dataset's segments for a given model (split by trajectory)."""
    train_seg, val_seg = split_segments(segments, len(dataset), config.val_fraction, config.seed)
    kwargs: dict[str, Any] = {
        "n_skills": model_config.n_skills,
        "max_len": model_config.max_len,
        "obs_spec": model_config.obs_spec,
        "language": language,
        "cond_dim": model_config.cond_dim,
        "step_obs": model_config.decoder == "closed_loop",
    }
    train = SkillWindows(dataset, train_seg, seed=config.seed, **kwargs)
    val = SkillWindows(dataset, val_seg, seed=config.seed + 1, **kwargs) if len(val_seg) else None
    return train, val


def pretrain_library(
    dataset: Any,
    extraction: Any,
    config: PretrainConfig | None = None,
    out_dir: str | os.PathLike = "pretrain_out",
    obs_spec: ObsSpec | None = None,
    language_embeddings: np.ndarray | Sequence[Sequence[float]] | None = None,
    embedder: dict[str, Any] | None = None,
    action_low: np.ndarray | Sequence[float] | None = None,
    action_high: np.ndarray | Sequence[float] | None = None,
    resume: bool = False,
    callback: Callable[[int, dict[str, float]], None] | None = None,
    validator: Callable[[SkillLibrary], Mapping[str, float]] | None = None,
    validate_every: int = 1,
) -> SkillLibrary:
    """Pretrain the skill model on extracted skills and save it as a :class:`SkillLibrary` in ``<out_dir>/library``.

    :param dataset: the ``TrajectoryDataset`` the skills were extracted from
    :param extraction: an :class:`~sb3_extract.offline.cluster.ExtractionResult` (``segments``, ``clusterer``, ``stats``)
    :param config: pretraining settings (defaults: the paper's)
    :param out_dir: run folder (library, checkpoints, tensorboard, history); nothing is written before inputs check out
    :param obs_spec: observation spec of the priors (default: from ``config.obs_type`` / ``frame_stack``)
    :param language_embeddings: optional ``(n_trajectories, D)`` instruction embeddings, added to the priors'
        observation as the ``"language"`` key (and to encoder/decoder with ``config.language_cond``)
    :param embedder: description of the embedder used for extraction, stored in the library (e.g. ``{"name": "r3m"}``)
    :param action_low: action bounds of the env (default: the dataset's, else the data's min/max)
    :param action_high: see ``action_low``
    :param resume: continue from the last checkpoint in ``out_dir``
    :param callback: ``callback(epoch, metrics)`` after each epoch (raise in it to stop training)
    :param validator: ``validator(library) -> {name: value}`` on a library of the model as it is at the end of every
        ``validate_every``-th epoch (and the last), e.g. the share of a held-out set of subtasks its skills miss when
        run in the environment; logged as ``val/<name>``, and ``config.best_metric="val/<name>"`` keeps the epoch
        where it was lowest. It does not change the training itself (:mod:`sb3_extract.offline.training`).
    :param validate_every: epochs between two validations
    :return: the trained library (also saved)
    """
    config = config or PretrainConfig()
    _check_dataset(dataset)
    if validate_every < 1:
        raise ValueError(f"validate_every must be >= 1 (epochs), got {validate_every}")
    segments = segments_to_array(extraction.segments)
    clusterer = getattr(extraction, "clusterer", None)
    n_skills = extraction.n_skills if hasattr(extraction, "n_skills") else int(segments[:, 3].max(initial=-1)) + 1
    check_segments(segments, dataset.lengths, max(n_skills, 1))
    language = _language_array(dataset, language_embeddings)
    if config.language_cond and language is None:
        raise ValueError("config.language_cond=True needs language_embeddings (one vector per trajectory)")
    if obs_spec is None:
        obs_spec = obs_spec_for(dataset, config.obs_type, config.frame_stack, 0 if language is None else language.shape[1])
    cond_dim = language.shape[1] if (config.language_cond and language is not None) else 0
    model_config = config.model_config(int(dataset.act_dim), obs_spec, n_skills, cond_dim)
    low, high = _action_bounds(dataset, action_low, action_high)
    train_windows, val_windows = build_windows(dataset, segments, model_config, config, language)
    out = check_output_dir(out_dir, resume)

    th.manual_seed(config.seed)
    model = SkillModel(model_config)
    fingerprint = run_fingerprint(segments, model_config, config)
    rank, _, _ = _dist_info()
    if rank == 0:
        write_json(
            out / "train_config.json", {"kind": "pretrain", "config": config.to_dict(), "model": model_config.to_dict()}
        )

    def as_library(skill_model: SkillModel, stats: dict[str, Any] | None = None) -> SkillLibrary:
        return SkillLibrary(
            skill_model,
            low,
            high,
            progress_threshold=config.progress_threshold,
            z_max=config.z_max,
            embedder=embedder,
            env_id=getattr(dataset, "env_id", None),
            clustering=None if clusterer is None else clusterer.to_arrays(),
            stats=stats,
        )

    def validate(skill_model: SkillModel) -> Mapping[str, float]:
        assert validator is not None
        # the library freezes its model: validate a copy, on the CPU where environments run
        return validator(as_library(copy.deepcopy(skill_model).cpu()))

    result = train_skill_model(model, train_windows, val_windows, config, out, fingerprint, resume, callback,
                               validator=None if validator is None else validate, validate_every=validate_every)

    final = result.history[-1] if result.history else {}
    stats = {
        "pretrain": {
            **_segment_stats(segments, n_skills),
            "n_train_segments": len(train_windows),
            "n_val_segments": 0 if val_windows is None else len(val_windows),
            "epochs": result.epochs,
            "steps": result.steps,
            "final_losses": {k: v for k, v in final.items() if "/" in k},
            "samples_per_s": result.samples_per_s,
            "best_metric": config.best_metric if result.best_epoch is not None else None,
            "best_epoch": result.best_epoch,
            "best_value": result.best_value,
            "seconds": result.seconds,
        },
        "extraction": jsonable(getattr(extraction, "stats", {}) or {}),
        "dataset": {
            "source": getattr(dataset, "source", ""),
            "n_trajectories": len(dataset),
            "total_steps": dataset.total_steps,
        },
    }
    library = as_library(model.cpu(), jsonable(stats))
    if rank == 0:
        library.save(out / LIBRARY_DIR)
    return library
