"""SPiRL (Pertsch et al., CoRL 2020, https://arxiv.org/abs/2010.11944) as a configuration of our own machinery.

SPiRL differs from EXTRACT only in how skills are cut from the data: there is ONE skill, every trajectory is cut
into fixed-length chunks of ``H = 10`` steps, the continuous latent has 10 dimensions and there is no progress head
(a skill always runs ``H`` steps). Everything else is shared, so a comparison isolates the skill extraction:

* offline: the same :func:`~sb3_extract.offline.pretrain.pretrain_library` trains the same LSTM VAE and priors on
  the chunks; with ``K = 1`` the skill prior ``p_d`` is trivial and ``p_z(z | s, d=0)`` is SPiRL's prior ``p(z | s)``;
* online: the same :class:`~sb3_extract.algos.PriorSAC`, whose loss with ``K = 1`` is SPiRL's

  .. math::

      J_\\pi = E_s [ -Q(s, z) + \\alpha KL(\\pi(z|s) \\| p(z|s)) ],
      \\qquad J_\\alpha = -\\log\\alpha\\, (KL(\\pi \\| p) - \\delta), \\quad \\delta = 5

  (``alpha_z="auto"``, ``target_kl=0.5`` per latent dim, i.e. 5 summed; ``alpha_d`` multiplies ``KL(pi_d || p_d) = 0``
  and does not matter).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_extract.offline.cluster import ExtractionResult, Segment

__all__ = [
    "SPIRL_HORIZON",
    "SPIRL_PRETRAIN_KWARGS",
    "SPIRL_SAC_KWARGS",
    "fixed_length_extraction",
    "fixed_length_segments",
    "pretrain_spirl_library",
    "spirl_pretrain_config",
]

#: SPiRL's skill horizon H
SPIRL_HORIZON = 10
#: the skill-model fields (:class:`~sb3_extract.skill_model.SkillArchitecture`) that make it SPiRL's (10-d latent,
#: H=10, no progress head)
SPIRL_PRETRAIN_KWARGS: dict[str, Any] = {"z_dim": 10, "max_len": SPIRL_HORIZON, "use_progress": False}
#: PriorSAC arguments of SPiRL's KL-regularised SAC: alpha auto-tuned toward a target divergence of 5 summed over the
#: 10 latent dims, i.e. 0.5 on PriorSAC's default mean scale (``kl_reduction="mean"``)
SPIRL_SAC_KWARGS: dict[str, Any] = {"alpha_z": "auto", "target_kl": 0.5, "alpha_d": 0.0}


def fixed_length_segments(
    lengths: Sequence[int] | np.ndarray, horizon: int = SPIRL_HORIZON, stride: int | None = None, drop_remainder: bool = True
) -> list[Segment]:
    """
    Cut every trajectory into chunks ``[o, o + H)`` for offsets ``o = 0, stride, 2 stride, ...``, all of skill 0.

    :param lengths: number of steps of each trajectory
    :param horizon: chunk length ``H``
    :param stride: offset between chunks (default ``H``: back-to-back chunks; smaller values overlap them)
    :param drop_remainder: drop a final chunk shorter than ``H`` (SPiRL trains only on full-length skills);
        when False it is kept (a shorter, masked window)
    :return: the segments, trajectory by trajectory
    :raises ValueError: for a non-positive horizon or stride, or when no trajectory is long enough for one chunk
    """
    if int(horizon) < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    stride = int(horizon if stride is None else stride)
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    segments = []
    for traj, length in enumerate(np.asarray(lengths, dtype=np.int64).tolist()):
        for start in range(0, length, stride):
            end = min(start + horizon, length)
            if end - start < horizon and drop_remainder:
                break
            segments.append(Segment(trajectory=traj, start=start, end=end, skill=0))
            if end == length:
                break
    if not segments:
        raise ValueError(
            f"No trajectory has {horizon} steps, so there is no full skill chunk: use a shorter horizon or "
            "drop_remainder=False"
        )
    return segments


def fixed_length_extraction(
    dataset: Any, horizon: int = SPIRL_HORIZON, stride: int | None = None, drop_remainder: bool = True
) -> ExtractionResult:
    """
    SPiRL's "extraction": one skill, fixed-length chunks (see :func:`fixed_length_segments`).

    The result has the fields :func:`~sb3_extract.offline.pretrain.pretrain_library` reads: ``labels`` (all 0),
    ``segments``, ``stats``, and ``clusterer=None`` (there is no clustering model, so the library stores none and
    the number of skills, 1, comes from the segments).

    :param dataset: a ``TrajectoryDataset`` (anything with ``lengths``)
    :param horizon: chunk length ``H``
    :param stride: offset between chunks (default ``H``)
    :param drop_remainder: drop final chunks shorter than ``H``
    """
    lengths = np.asarray(dataset.lengths, dtype=np.int64)
    segments = fixed_length_segments(lengths, horizon, stride, drop_remainder)
    covered = int(sum(len(s) for s in segments))
    stats = {
        "method": "spirl_fixed_length",
        "horizon": int(horizon),
        "stride": int(horizon if stride is None else stride),
        "n_trajectories": int(len(lengths)),
        "n_frames": int(lengths.sum()),
        "n_segments": len(segments),
        "segments_per_skill": [len(segments)],
        "mean_length_per_skill": [covered / len(segments)],
        "steps_per_skill": [int(lengths.sum())],
    }
    labels = [np.zeros(int(n), dtype=np.int64) for n in lengths]
    return ExtractionResult(labels=labels, segments=segments, clusterer=None, stats=stats)  # type: ignore[arg-type]


def spirl_pretrain_config(**overrides: Any) -> Any:
    """
    A :class:`~sb3_extract.offline.pretrain.PretrainConfig` with SPiRL's skill model (``SPIRL_PRETRAIN_KWARGS``).

    :param overrides: any other ``PretrainConfig`` field in its flat form (epochs, widths, seed, ...; see
        ``PretrainConfig.from_dict``); the SPiRL fields may be overridden too (e.g. another horizon), at the caller's risk
    """
    from sb3_extract.offline.pretrain import PretrainConfig

    return PretrainConfig.from_dict({**SPIRL_PRETRAIN_KWARGS, **overrides})


def pretrain_spirl_library(
    dataset: Any,
    out_dir: str | os.PathLike,
    config: Any = None,
    stride: int | None = None,
    resume: bool = False,
    **kwargs: Any,
) -> Any:
    """
    Train SPiRL's skill model and prior and save them as a one-skill library in ``<out_dir>/library``.

    :param dataset: the ``TrajectoryDataset`` (the same one EXTRACT uses)
    :param out_dir: pretraining run folder (see :func:`~sb3_extract.offline.pretrain.pretrain_library`)
    :param config: a ``PretrainConfig`` (default :func:`spirl_pretrain_config`); its ``model.max_len`` is the horizon
    :param stride: chunk stride (default: the horizon)
    :param resume: continue an interrupted pretraining run
    :param kwargs: passed to ``pretrain_library`` (``action_low``, ``action_high``, ``embedder``, ...)
    :return: the trained :class:`~sb3_extract.library.SkillLibrary` (``n_skills == 1``)
    :raises ValueError: if ``config.model.use_progress`` is True (fixed-length skills have no progress to predict)
    """
    from sb3_extract.offline.pretrain import pretrain_library

    config = config if config is not None else spirl_pretrain_config()
    if config.model.use_progress:
        raise ValueError("SPiRL skills have a fixed length: use a PretrainConfig with use_progress=False")
    extraction = fixed_length_extraction(dataset, horizon=config.model.max_len, stride=stride)
    kwargs.setdefault("embedder", {"name": "none", "method": "spirl_fixed_length"})
    return pretrain_library(dataset, extraction, config, out_dir=out_dir, resume=resume, **kwargs)
