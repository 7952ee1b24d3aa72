"""Minari datasets (the Farama standard; D4RL's kitchen is ``D4RL/kitchen/mixed-v2``), read locally, never downloaded.

Minari stores ``T + 1`` observations per episode: the final one is dropped so that arrays align step by step.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from sb3_extract.offline.datasets.trajectory import Trajectory, TrajectoryDataset

logger = logging.getLogger(__name__)

__all__ = ["load_minari"]


def _minari_data_path(dataset_id_or_path: str | Path) -> Path | None:
    """Folder holding Minari's ``metadata.json`` for a path, or ``None`` when the argument is not a path."""
    path = Path(dataset_id_or_path).expanduser()
    if not path.exists():
        return None
    for candidate in (path, path / "data"):
        if (candidate / "metadata.json").is_file():
            return candidate
    raise ValueError(
        f"{path} exists but is not a Minari dataset: expected '{path}/data/metadata.json' (dataset folder) or "
        f"'{path}/metadata.json' (its data folder). Pass a Minari dataset folder, or a dataset id to look up "
        "under MINARI_DATASETS_PATH."
    )


def _flatten_array(value: Any, length: int) -> np.ndarray | None:
    """Per-step array from an info entry (nested dicts are concatenated in sorted key order)."""
    if isinstance(value, dict):
        parts = [_flatten_array(value[k], length) for k in sorted(value)]
        if any(p is None for p in parts):
            return None
        return np.concatenate([p for p in parts if p is not None], axis=1)
    array = np.asarray(value)
    if array.dtype == object or len(array) != length:
        return None
    return array.reshape(length, -1).astype(np.float32)


def load_minari(
    dataset_id_or_path: str | Path,
    observation_key: str = "observation",
    image_key: str | None = None,
    state_info_key: str = "sim_state",
    max_episodes: int | None = None,
) -> TrajectoryDataset:
    """Load a local Minari dataset (never downloads).

    Minari stores ``T + 1`` observations and infos per episode (the reset one first); the last one is
    dropped so that ``observations[t]`` is the observation before ``actions[t]``.

    :param dataset_id_or_path: a dataset id (looked up under ``MINARI_DATASETS_PATH``, default
        ``~/.minari/datasets``) or the path of a dataset folder
    :param observation_key: for ``Dict`` observations, the key holding the vector observation
    :param image_key: for ``Dict`` observations, a key holding ``(H, W, 3)`` uint8 frames, if any
    :param state_info_key: info key with simulator states; copied to ``states`` when present
    :param max_episodes: read only the first episodes (handy for quick looks)
    """
    import minari
    from minari.dataset.minari_dataset import MinariDataset

    data_path = _minari_data_path(dataset_id_or_path)
    if data_path is not None:
        mds = MinariDataset(data_path)
        source = str(data_path.parent if data_path.name == "data" else data_path)
    else:
        dataset_id = str(dataset_id_or_path)
        try:
            mds = minari.load_dataset(dataset_id, download=False)
        except FileNotFoundError as exc:
            root = os.environ.get("MINARI_DATASETS_PATH", str(Path("~/.minari/datasets").expanduser()))
            raise FileNotFoundError(
                f"Minari dataset {dataset_id!r} is not available locally under {root}. Download it on a machine "
                f"with internet (`minari download {dataset_id}`), copy the folder there or set "
                "MINARI_DATASETS_PATH, or pass the dataset folder's path."
            ) from exc
        source = dataset_id

    trajectories = []
    for n, episode in enumerate(mds.iterate_episodes()):
        if max_episodes is not None and n >= max_episodes:
            break
        length = len(episode.actions)
        obs = episode.observations
        images = None
        if isinstance(obs, dict):
            if observation_key not in obs:
                raise ValueError(
                    f"Minari dataset {source}: Dict observations have keys {sorted(obs)}, not "
                    f"observation_key={observation_key!r}."
                )
            if image_key is not None:
                if image_key not in obs:
                    raise ValueError(f"Minari dataset {source}: no image key {image_key!r} in {sorted(obs)}.")
                images = np.asarray(obs[image_key])[:length]
            vector = np.asarray(obs[observation_key])
        else:
            vector = np.asarray(obs)
        if len(vector) != length + 1:
            raise ValueError(
                f"Minari dataset {source}, episode {episode.id}: {len(vector)} observations for {length} actions "
                "(expected actions + 1)."
            )
        states = None
        if state_info_key in episode.infos:
            states = _flatten_array(episode.infos[state_info_key], length + 1)
            if states is None:
                logger.warning("Episode %s: info %r is not a per-step array; ignored.", episode.id, state_info_key)
            else:
                states = states[:length]
        trajectories.append(
            Trajectory(
                observations=vector.reshape(length + 1, -1)[:length],
                actions=np.asarray(episode.actions).reshape(length, -1),
                rewards=episode.rewards,
                terminations=episode.terminations,
                truncations=episode.truncations,
                images=images,
                states=states,
                name=f"episode_{episode.id}",
            )
        )

    action_space = mds.action_space
    low = getattr(action_space, "low", None)
    high = getattr(action_space, "high", None)
    env_spec = mds.env_spec
    return TrajectoryDataset(
        trajectories,
        env_id=None if env_spec is None else env_spec.id,
        action_low=low,
        action_high=high,
        source=source,
        extra={"format": "minari", "dataset_id": mds.id, "observation_key": observation_key},
    )
