"""robomimic / LIBERO HDF5 files: ``data/demo_i/{actions, obs/<key>, states, rewards, dones}``, images kept on disk.

The file stays open while the dataset's :class:`~sb3_extract.offline.datasets.trajectory.LazyFrames` read from it
(until :meth:`TrajectoryDataset.close`).
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_extract.offline.datasets.trajectory import LazyFrames, Trajectory, TrajectoryDataset

logger = logging.getLogger(__name__)

__all__ = ["load_hdf5"]


def _demo_sort_key(name: str) -> tuple[int, str]:
    match = re.search(r"(\d+)$", name)
    return (int(match.group(1)) if match else -1, name)


def _language_from_attrs(attrs: Any) -> str | None:
    raw = attrs.get("problem_info")
    if raw is None:
        return None
    if isinstance(raw, bytes):
        raw = raw.decode()
    try:
        info = json.loads(str(raw))
    except json.JSONDecodeError:
        logger.warning("data.attrs['problem_info'] is not JSON; no language instruction read.")
        return None
    instruction = info.get("language_instruction") if isinstance(info, dict) else None
    if isinstance(instruction, list):  # some LIBERO files store it as a list of words
        instruction = " ".join(map(str, instruction))
    return None if instruction is None else str(instruction).strip().strip('"')


def load_hdf5(
    path: str | Path,
    image_key: str | None = "agentview_rgb",
    flip_images: bool = True,
    obs_keys: Sequence[str] | None = None,
    load_images: bool = True,
) -> TrajectoryDataset:
    """Load a robomimic/LIBERO-style HDF5 file: ``data/demo_i/{actions, obs/<key>, states, rewards, dones}``.

    Vector observations are the per-step 1-D ``obs`` keys concatenated in ``obs_keys`` order. Images stay on
    disk (:class:`LazyFrames`); the file stays open until :meth:`TrajectoryDataset.close`.

    :param path: the ``.hdf5`` file
    :param image_key: ``obs`` key of the camera frames, ``None`` for no images
    :param flip_images: flip frames vertically on read (LIBERO's ``agentview_rgb`` is stored upside down)
    :param obs_keys: ``obs`` keys forming the vector observation; default: every key with 1-D per-step data,
        in sorted order (recorded in ``dataset.extra['obs_keys']``)
    :param load_images: set ``False`` to ignore ``image_key`` entirely
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No such HDF5 file: {path}")
    file = h5py.File(path, "r")
    try:
        if "data" not in file:
            raise ValueError(f"{path}: no 'data' group; expected the robomimic/LIBERO layout data/demo_i/...")
        data = file["data"]
        demos = sorted((k for k in data.keys() if isinstance(data[k], h5py.Group)), key=_demo_sort_key)
        language = _language_from_attrs(data.attrs)
        chosen_keys: list[str] | None = list(obs_keys) if obs_keys is not None else None
        trajectories = []
        for demo in demos:
            group = data[demo]
            if "actions" not in group:
                raise ValueError(f"{path}: demo {demo!r} has no 'actions' dataset.")
            actions = np.asarray(group["actions"], dtype=np.float32)
            length = len(actions)
            obs_group = group.get("obs")
            if obs_group is None:
                raise ValueError(f"{path}: demo {demo!r} has no 'obs' group.")
            if chosen_keys is None:
                chosen_keys = sorted(
                    k for k in obs_group.keys() if k != image_key and obs_group[k].ndim <= 2 and obs_group[k].dtype.kind == "f"
                )
                if not chosen_keys:
                    raise ValueError(f"{path}: demo {demo!r} has no 1-D float obs keys; pass obs_keys explicitly.")
            parts = []
            for key in chosen_keys:
                if key not in obs_group:
                    raise ValueError(f"{path}: demo {demo!r} lacks obs key {key!r} (has {sorted(obs_group.keys())}).")
                value = np.asarray(obs_group[key], dtype=np.float32)
                if len(value) != length:
                    raise ValueError(
                        f"{path}: demo {demo!r}, obs key {key!r} has {len(value)} steps but 'actions' has {length}."
                    )
                parts.append(value.reshape(length, -1))
            images = None
            if load_images and image_key is not None:
                if image_key not in obs_group:
                    raise ValueError(
                        f"{path}: demo {demo!r} lacks image key {image_key!r} (has {sorted(obs_group.keys())}); "
                        "pass image_key=None to load without images."
                    )
                images = LazyFrames(obs_group[image_key], flip_vertical=flip_images)
                if len(images) != length:
                    raise ValueError(
                        f"{path}: demo {demo!r}, image key {image_key!r} has {len(images)} frames but 'actions' has {length}."
                    )
            optional: dict[str, Any] = {}
            for src, dst in (("states", "states"), ("rewards", "rewards"), ("dones", "terminations")):
                if src in group:
                    value = np.asarray(group[src])
                    if len(value) != length:
                        raise ValueError(f"{path}: demo {demo!r}, {src!r} has {len(value)} steps but 'actions' has {length}.")
                    optional[dst] = value.reshape(length, -1) if dst == "states" else value.reshape(length)
            trajectories.append(
                Trajectory(
                    observations=np.concatenate(parts, axis=1),
                    actions=actions,
                    images=images,
                    language=language,
                    name=demo,
                    **optional,
                )
            )
    except BaseException:
        file.close()
        raise
    dataset = TrajectoryDataset(
        trajectories,
        env_id=data.attrs.get("env") if isinstance(data.attrs.get("env"), str) else None,
        source=str(path),
        extra={"format": "hdf5", "obs_keys": chosen_keys or [], "image_key": image_key, "flip_images": flip_images},
        # optional attributes written by sb3_extract.envs.robosuite_data (robomimic files do not carry them)
        action_low=data.attrs.get("action_low"),
        action_high=data.attrs.get("action_high"),
    )
    if images_in_use := any(t.images is not None for t in trajectories):
        dataset._closers.append(file)
    else:
        file.close()
    logger.debug("Loaded %d demos from %s (lazy images: %s)", len(trajectories), path, images_in_use)
    return dataset
