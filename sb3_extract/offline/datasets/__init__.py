"""Offline trajectory datasets: one representation (:mod:`.trajectory`, with its ``.npz`` format) and one module per
external format, :mod:`.minari` and :mod:`.hdf5` (robomimic / LIBERO); :func:`load_dataset` picks the loader from the
spec, :func:`validate` checks a dataset before extraction.

Every loader returns a :class:`TrajectoryDataset` of :class:`Trajectory` records whose arrays are aligned step by
step: ``observations[t]`` (and ``images[t]``, ``states[t]``) is the state *before* ``actions[t]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sb3_extract.offline.datasets.hdf5 import load_hdf5
from sb3_extract.offline.datasets.minari import load_minari
from sb3_extract.offline.datasets.trajectory import LazyFrames, Trajectory, TrajectoryDataset
from sb3_extract.offline.datasets.validation import validate

__all__ = [
    "LazyFrames",
    "Trajectory",
    "TrajectoryDataset",
    "load_dataset",
    "load_hdf5",
    "load_minari",
    "validate",
]


def load_dataset(spec: str | Path, **kwargs: Any) -> TrajectoryDataset:
    """Load a dataset by its file suffix or Minari id.

    ``.npz`` -> :meth:`TrajectoryDataset.from_npz`; ``.hdf5``/``.h5`` -> :func:`load_hdf5`; a folder or any other
    string -> :func:`load_minari` (local Minari id or dataset folder). ``kwargs`` go to the loader.
    """
    path = Path(spec).expanduser()
    suffix = path.suffix.lower()
    if suffix == ".npz":
        if kwargs:
            raise ValueError(f"from_npz takes no options, got {sorted(kwargs)}")
        return TrajectoryDataset.from_npz(path)
    if suffix in (".hdf5", ".h5"):
        return load_hdf5(path, **kwargs)
    if path.is_file():
        raise ValueError(f"Unknown dataset file type {path.suffix!r} for {path}: use .npz, .hdf5/.h5 or a Minari dataset.")
    return load_minari(spec, **kwargs)
