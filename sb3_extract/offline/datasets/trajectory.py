"""The one representation of offline data: :class:`Trajectory` records in a :class:`TrajectoryDataset`, with its own
``.npz`` file format (:meth:`TrajectoryDataset.to_npz` / :meth:`~TrajectoryDataset.from_npz`, also flat
``observations``/``actions``/``episode_ends`` files).

The arrays of a trajectory are aligned step by step: ``observations[t]`` (and ``images[t]``, ``states[t]``) is the
state *before* ``actions[t]``. Images may stay on disk as :class:`LazyFrames`, which read (and flip) only the slice
asked for, so a dataset never has to sit in memory twice.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, overload

import numpy as np

from sb3_extract.atomic import atomic_file

__all__ = ["LazyFrames", "Trajectory", "TrajectoryDataset"]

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
