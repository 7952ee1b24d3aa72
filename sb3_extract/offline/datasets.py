"""Offline trajectory datasets: one representation, loaders for Minari, robomimic/LIBERO HDF5 and ``.npz``.

Every loader returns a :class:`TrajectoryDataset` of :class:`Trajectory` records whose arrays are aligned
step by step: ``observations[t]`` (and ``images[t]``, ``states[t]``) is the state *before* ``actions[t]``.
Formats that store ``T + 1`` observations per episode (Minari) lose the final observation.

Images may stay on disk: the HDF5 loader keeps the file open and hands out :class:`LazyFrames`, which read
(and flip) only the slice asked for, so a dataset never has to sit in memory twice.
"""

from __future__ import annotations

import json
import logging
import os
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, overload

import numpy as np

from sb3_extract.atomic import atomic_file

logger = logging.getLogger(__name__)

__all__ = [
    "LazyFrames",
    "Trajectory",
    "TrajectoryDataset",
    "load_dataset",
    "load_hdf5",
    "load_minari",
    "validate",
]

_NPZ_FORMAT = "sb3_extract.trajectories/1"
_ARRAY_FIELDS = ("observations", "actions", "rewards", "terminations", "truncations", "images", "states")


class LazyFrames:
    """Array-like view of an on-disk image stack ``(T, H, W, 3)`` that reads only the frames indexed.

    :param source: an indexable array-like (``h5py.Dataset``, ``np.memmap``...) of shape ``(T, H, W, C)``
    :param flip_vertical: flip every frame upside down on read (LIBERO/robosuite store images flipped)
    """

    def __init__(self, source: Any, flip_vertical: bool = False) -> None:
        self.source = source
        self.flip_vertical = flip_vertical

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.source.shape)

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(self.source.dtype)

    @property
    def ndim(self) -> int:
        return len(self.shape)

    def __len__(self) -> int:
        return int(self.shape[0])

    def __getitem__(self, index: Any) -> np.ndarray:
        # h5py only accepts increasing indices / plain slices; normalise ints and slices, read, then flip
        if isinstance(index, (int, np.integer)):
            frames = np.asarray(self.source[int(index)])
            return frames[::-1].copy() if self.flip_vertical else frames
        if isinstance(index, slice):
            start, stop, step = index.indices(len(self))
            if step != 1:
                frames = np.asarray(self.source[start:stop])[::step]
            else:
                frames = np.asarray(self.source[start:stop])
        else:
            idx = np.asarray(index)
            if idx.dtype == bool:
                idx = np.flatnonzero(idx)
            order = np.argsort(idx, kind="stable")
            uniq, inverse = np.unique(idx[order], return_inverse=True)
            read = np.asarray(self.source[uniq.tolist()])
            frames = np.empty((len(idx), *read.shape[1:]), dtype=read.dtype)
            frames[order] = read[inverse]
        return np.ascontiguousarray(frames[:, ::-1]) if self.flip_vertical else frames

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        frames = self[:]
        return frames.astype(dtype) if dtype is not None else frames

    def __repr__(self) -> str:
        return f"LazyFrames(shape={self.shape}, dtype={self.dtype}, flip_vertical={self.flip_vertical})"


@dataclass
class Trajectory:
    """One demonstration, aligned per step.

    :param observations: ``(T, obs_dim)`` float32, ``observations[t]`` is the observation before ``actions[t]``
    :param actions: ``(T, act_dim)`` float32
    :param rewards: ``(T,)`` rewards, optional
    :param terminations: ``(T,)`` bool, optional
    :param truncations: ``(T,)`` bool, optional
    :param images: ``(T, H, W, 3)`` uint8 frames, optional; may be a lazy array-like (:class:`LazyFrames`)
    :param states: ``(T, S)`` simulator states (for exact re-rendering), optional
    :param language: the task instruction, optional
    :param name: identifier used in error messages (e.g. ``demo_3`` or the Minari episode id)
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray | None = None
    terminations: np.ndarray | None = None
    truncations: np.ndarray | None = None
    images: Any | None = None
    states: np.ndarray | None = None
    language: str | None = None
    name: str = ""

    def __post_init__(self) -> None:
        self.observations = np.asarray(self.observations, dtype=np.float32)
        self.actions = np.asarray(self.actions, dtype=np.float32)
        if self.actions.ndim == 1:
            self.actions = self.actions[:, None]
        if self.observations.ndim == 1:
            self.observations = self.observations[:, None]
        for key in ("rewards", "terminations", "truncations", "states"):
            value = getattr(self, key)
            if value is not None:
                value = np.asarray(value)
                setattr(self, key, value.astype(np.float32) if key in ("rewards", "states") else value.astype(bool))
        length = len(self.actions)
        for key in ("observations", "rewards", "terminations", "truncations", "images", "states"):
            value = getattr(self, key)
            if value is not None and len(value) != length:
                raise ValueError(
                    f"Trajectory {self.name!r}: {key} has {len(value)} steps but actions has {length}; "
                    "arrays must be aligned per step (observation s_t before action a_t)."
                )

    def __len__(self) -> int:
        return int(len(self.actions))


class TrajectoryDataset(Sequence[Trajectory]):
    """A list of :class:`Trajectory` with dataset-level metadata.

    :param trajectories: the trajectories
    :param env_id: Gymnasium id of the environment that produced the data, if known
    :param action_low: lower action bound ``(act_dim,)``, if known
    :param action_high: upper action bound ``(act_dim,)``, if known
    :param source: where the data came from (path or dataset id)
    :param extra: further JSON-serialisable metadata (e.g. which HDF5 keys were read)
    """

    def __init__(
        self,
        trajectories: Sequence[Trajectory],
        env_id: str | None = None,
        action_low: np.ndarray | None = None,
        action_high: np.ndarray | None = None,
        source: str = "",
        extra: dict[str, Any] | None = None,
    ) -> None:
        self.trajectories = list(trajectories)
        self.env_id = env_id
        self.action_low = None if action_low is None else np.asarray(action_low, dtype=np.float32)
        self.action_high = None if action_high is None else np.asarray(action_high, dtype=np.float32)
        self.source = str(source)
        self.extra = dict(extra or {})
        self._closers: list[Any] = []

    # --- Sequence protocol ---
    @overload
    def __getitem__(self, index: int) -> Trajectory: ...

    @overload
    def __getitem__(self, index: slice) -> TrajectoryDataset: ...

    def __getitem__(self, index: int | slice) -> Trajectory | TrajectoryDataset:
        if isinstance(index, slice):
            return self.subset(range(len(self))[index])
        return self.trajectories[index]

    def __len__(self) -> int:
        return len(self.trajectories)

    def __iter__(self) -> Iterator[Trajectory]:
        return iter(self.trajectories)

    def __repr__(self) -> str:
        return (
            f"TrajectoryDataset(n={len(self)}, steps={self.total_steps}, obs_dim={self.obs_dim}, "
            f"act_dim={self.act_dim}, images={self.has_images}, env_id={self.env_id!r}, source={self.source!r})"
        )

    # --- metadata ---
    @property
    def obs_dim(self) -> int | None:
        return int(self.trajectories[0].observations.shape[1]) if self.trajectories else None

    @property
    def act_dim(self) -> int | None:
        return int(self.trajectories[0].actions.shape[1]) if self.trajectories else None

    @property
    def total_steps(self) -> int:
        return int(sum(len(t) for t in self.trajectories))

    @property
    def lengths(self) -> np.ndarray:
        return np.array([len(t) for t in self.trajectories], dtype=np.int64)

    @property
    def has_images(self) -> bool:
        return bool(self.trajectories) and all(t.images is not None for t in self.trajectories)

    def metadata(self) -> dict[str, Any]:
        """JSON-serialisable dataset metadata."""
        return {
            "env_id": self.env_id,
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "action_low": None if self.action_low is None else self.action_low.tolist(),
            "action_high": None if self.action_high is None else self.action_high.tolist(),
            "source": self.source,
            "n_trajectories": len(self),
            "total_steps": self.total_steps,
            "extra": self.extra,
        }

    def subset(self, indices: Sequence[int]) -> TrajectoryDataset:
        """A dataset over some trajectories (shares arrays and open files with this one)."""
        sub = TrajectoryDataset(
            [self.trajectories[i] for i in indices],
            env_id=self.env_id,
            action_low=self.action_low,
            action_high=self.action_high,
            source=self.source,
            extra=self.extra,
        )
        sub._closers = self._closers
        return sub

    def close(self) -> None:
        """Close files backing lazy images (HDF5)."""
        for closer in self._closers:
            closer.close()
        self._closers.clear()

    def __enter__(self) -> TrajectoryDataset:
        return self

    def __exit__(self, *args: Any) -> None:
        self.close()

    # --- npz ---
    def to_npz(self, path: str | Path, compress: bool = False) -> Path:
        """Write the dataset to one ``.npz`` file (no pickle; images are read into memory one trajectory at a time
        by ``np.savez``). Written to a temporary name first, then renamed.

        Layout: ``__meta__`` (JSON string), and per trajectory ``i``: ``traj_{i:06d}/<field>`` arrays plus
        ``traj_{i:06d}/language`` and ``traj_{i:06d}/name`` strings.
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = self.metadata()
        meta["format"] = _NPZ_FORMAT
        arrays: dict[str, Any] = {"__meta__": np.array(json.dumps(meta))}
        for i, traj in enumerate(self.trajectories):
            prefix = f"traj_{i:06d}/"
            for key in _ARRAY_FIELDS:
                value = getattr(traj, key)
                if value is not None:
                    arrays[prefix + key] = np.asarray(value)
            if traj.language is not None:
                arrays[prefix + "language"] = np.array(traj.language)
            arrays[prefix + "name"] = np.array(traj.name)
        with atomic_file(path) as handle:
            (np.savez_compressed if compress else np.savez)(handle, **arrays)
        return path

    @classmethod
    def from_npz(cls, path: str | Path) -> TrajectoryDataset:
        """Read a ``.npz`` written by :meth:`to_npz`, or a flat D4RL-style file with top-level ``observations``,
        ``actions`` and episode boundaries (``episode_lengths``, or ``terminals``/``timeouts``)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"No such .npz dataset: {path}")
        with np.load(path, allow_pickle=False) as data:
            keys = list(data.keys())
            if "__meta__" not in keys:
                return _from_flat_npz(data, path)
            meta = json.loads(str(data["__meta__"]))
            groups: dict[str, dict[str, Any]] = {}
            for key in keys:
                if key == "__meta__":
                    continue
                group, _, name = key.partition("/")
                groups.setdefault(group, {})[name] = data[key]
        trajectories = []
        for group in sorted(groups):
            fields = groups[group]
            kwargs = {k: fields[k] for k in _ARRAY_FIELDS if k in fields}
            if "observations" not in kwargs or "actions" not in kwargs:
                raise ValueError(f"{path}: trajectory {group} lacks 'observations' or 'actions'.")
            language = str(fields["language"]) if "language" in fields else None
            trajectories.append(Trajectory(**kwargs, language=language, name=str(fields.get("name", group))))
        return cls(
            trajectories,
            env_id=meta.get("env_id"),
            action_low=meta.get("action_low"),
            action_high=meta.get("action_high"),
            source=str(path),
            extra=meta.get("extra") or {},
        )


def _from_flat_npz(data: Any, path: Path) -> TrajectoryDataset:
    if "observations" not in data or "actions" not in data:
        raise ValueError(
            f"{path} is neither an sb3-extract trajectory file (no '__meta__') nor a flat file with "
            f"'observations' and 'actions' arrays; keys found: {sorted(data.keys())}"
        )
    obs, actions = data["observations"], data["actions"]
    if len(obs) != len(actions):
        raise ValueError(f"{path}: 'observations' has {len(obs)} rows but 'actions' has {len(actions)}.")
    if "episode_lengths" in data:
        lengths = np.asarray(data["episode_lengths"], dtype=np.int64)
    else:
        ends = np.zeros(len(actions), dtype=bool)
        for key in ("terminals", "timeouts", "terminations", "truncations"):
            if key in data:
                ends |= np.asarray(data[key], dtype=bool)
        if len(ends):
            ends[-1] = True
        lengths = np.diff(np.r_[0, np.flatnonzero(ends) + 1])
    if lengths.sum() != len(actions) or np.any(lengths <= 0):
        raise ValueError(f"{path}: episode lengths sum to {lengths.sum()} but there are {len(actions)} steps.")
    offsets = np.r_[0, np.cumsum(lengths)]
    optional = {
        "rewards": data["rewards"] if "rewards" in data else None,
        "terminations": data["terminals"] if "terminals" in data else None,
        "truncations": data["timeouts"] if "timeouts" in data else None,
        "images": data["images"] if "images" in data else None,
        "states": data["states"] if "states" in data else None,
    }
    trajectories = []
    for i in range(len(lengths)):
        a, b = offsets[i], offsets[i + 1]
        kwargs = {k: v[a:b] for k, v in optional.items() if v is not None}
        trajectories.append(Trajectory(obs[a:b], actions[a:b], **kwargs, name=f"episode_{i}"))
    return TrajectoryDataset(trajectories, source=str(path))


# --------------------------------------------------------------------------------------------------------------
# Minari
# --------------------------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------------------------
# robomimic / LIBERO HDF5
# --------------------------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------------------------
# dispatch and validation
# --------------------------------------------------------------------------------------------------------------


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
