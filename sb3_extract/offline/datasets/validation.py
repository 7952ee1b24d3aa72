"""Checks of a dataset before extraction: NaN/inf values, trajectories shorter than the smoothing window, bad images;
``raise`` or ``skip`` (logged)."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from sb3_extract.offline.datasets.trajectory import Trajectory, TrajectoryDataset

logger = logging.getLogger(__name__)

__all__ = ["validate"]


@dataclass
class _Problem:
    index: int
    name: str
    message: str


def _check_trajectory(traj: Trajectory, min_length: int, check_images: bool) -> str | None:
    if len(traj) < min_length:
        return f"has {len(traj)} steps, fewer than min_length={min_length}"
    for key in ("observations", "actions", "rewards", "states"):
        value = getattr(traj, key)
        if value is not None and not np.all(np.isfinite(value)):
            bad = int(np.flatnonzero(~np.isfinite(np.asarray(value).reshape(len(value), -1)).all(axis=1))[0])
            return f"{key} contains NaN/inf (first at step {bad})"
    if check_images and traj.images is not None:
        images = traj.images
        shape, dtype = tuple(images.shape), np.dtype(images.dtype)
        if dtype != np.uint8:
            return f"images have dtype {dtype}, expected uint8 in 0..255"
        if len(shape) != 4 or shape[-1] != 3:
            return f"images have shape {shape}, expected (T, H, W, 3)"
    return None


def validate(
    dataset: TrajectoryDataset,
    min_length: int = 1,
    on_bad: str = "raise",
    check_images: bool = True,
) -> TrajectoryDataset:
    """Check a dataset before it is embedded or trained on.

    Raises ``ValueError`` on: an empty dataset; observation/action/image shapes that differ between trajectories.
    Per-trajectory problems (fewer than ``min_length`` steps, NaN/inf in observations/actions/rewards/states,
    images that are not ``(T, H, W, 3)`` uint8) raise with ``on_bad="raise"`` (default), or with
    ``on_bad="skip"`` are logged at WARNING level and the trajectory is left out of the returned dataset.

    :param dataset: the dataset to check
    :param min_length: shortest allowed trajectory (e.g. the median filter window)
    :param on_bad: ``"raise"`` or ``"skip"``
    :param check_images: check image dtype and shape (reads only metadata for lazy images)
    :return: the dataset (``on_bad="raise"``) or a subset without the bad trajectories
    """
    if on_bad not in ("raise", "skip"):
        raise ValueError(f"on_bad must be 'raise' or 'skip', got {on_bad!r}")
    if len(dataset) == 0:
        raise ValueError(f"Dataset {dataset.source!r} is empty: it has no trajectories.")
    problems: list[_Problem] = []
    for i, traj in enumerate(dataset):
        message = _check_trajectory(traj, min_length, check_images)
        if message is not None:
            problems.append(_Problem(i, traj.name, message))
    if problems and on_bad == "raise":
        listing = "; ".join(f"trajectory {p.index} ({p.name!r}) {p.message}" for p in problems[:5])
        more = f" (and {len(problems) - 5} more)" if len(problems) > 5 else ""
        raise ValueError(
            f"Dataset {dataset.source!r}: {listing}{more}. Fix the data or call validate(..., on_bad='skip') to drop them."
        )
    for p in problems:
        logger.warning("Skipping trajectory %d (%r): %s", p.index, p.name, p.message)
    bad = {p.index for p in problems}
    kept = [i for i in range(len(dataset)) if i not in bad]
    if not kept:
        raise ValueError(f"Dataset {dataset.source!r}: every trajectory was rejected ({problems[0].message}, ...).")
    result = dataset if not bad else dataset.subset(kept)
    # dataset-level consistency on what is kept
    first = result[0]
    for i, traj in zip(kept, result, strict=True):
        for key in ("observations", "actions"):
            if getattr(traj, key).shape[1:] != getattr(first, key).shape[1:]:
                raise ValueError(
                    f"Dataset {dataset.source!r}: trajectory {i} ({traj.name!r}) has {key} of shape "
                    f"{getattr(traj, key).shape[1:]} per step, trajectory {kept[0]} has {getattr(first, key).shape[1:]}."
                )
        if check_images and (traj.images is None) != (first.images is None):
            raise ValueError(f"Dataset {dataset.source!r}: trajectory {i} ({traj.name!r}) differs in having images.")
        if (
            check_images
            and traj.images is not None
            and first.images is not None
            and tuple(traj.images.shape[1:]) != tuple(first.images.shape[1:])
        ):
            raise ValueError(
                f"Dataset {dataset.source!r}: trajectory {i} ({traj.name!r}) has images of shape "
                f"{tuple(traj.images.shape[1:])}, trajectory {kept[0]} has {tuple(first.images.shape[1:])}."
            )
    return result
