"""Frame and state embedders behind one interface, and dataset-wide embedding with an on-disk cache.

An :class:`Embedder` maps a batch of per-step inputs to ``(N, D)`` float32 features. Which trajectory field it
reads is its ``input_key`` (``'images'``, ``'observations'``, ``'states'`` or ``'actions'``). Embedders return
raw features; the skill extraction (:mod:`sb3_extract.offline.cluster`) takes the differences
``e_t = emb_t - emb_0``, so ``state``/``proprio``/``action`` give the paper's ablations.

This module is the driver (the interface, the weight-free embedders, :func:`make_embedder` and :func:`embed_dataset`
with its content-keyed, shardable cache); the image backbones (R3M's ResNet, CLIP) are in
:mod:`sb3_extract.offline.backbones`.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from sb3_extract.atomic import atomic_file
from sb3_extract.offline.backbones import CLIPEmbedder, R3MEmbedder
from sb3_extract.offline.datasets import Trajectory, TrajectoryDataset

logger = logging.getLogger(__name__)

__all__ = [
    "ActionEmbedder",
    "Embedder",
    "ProprioEmbedder",
    "StateEmbedder",
    "dataset_fingerprint",
    "embed_dataset",
    "make_embedder",
]

_CACHE_FORMAT = "sb3_extract.embeddings/1"


@runtime_checkable
class Embedder(Protocol):
    """Anything with a ``name``, an output ``dim`` and ``embed(batch) -> (N, dim) float32``.

    Optional members used when present: ``input_key`` (trajectory field to read, default ``'images'``),
    ``config()`` (JSON dict identifying the embedder in cache keys) and ``spec()`` (``{'name', 'kwargs'}`` that
    :func:`make_embedder` rebuilds it from). The built-in embedders have all three. For ``state`` and ``action``
    without ``indices``, ``dim`` is 0 until the first call (it is the data's width).
    """

    name: str
    dim: int

    def embed(self, frames_or_batch: Any) -> np.ndarray: ...


# --------------------------------------------------------------------------------------------------------------
# weight-free embedders (the paper's ablations)
# --------------------------------------------------------------------------------------------------------------


class _VectorEmbedder:
    """Selects columns of a per-step vector field; no weights."""

    name = "vector"
    input_key = "observations"

    def __init__(self, indices: Sequence[int] | None = None) -> None:
        self.indices = None if indices is None else np.asarray(list(indices), dtype=np.int64)
        self.dim: int = 0 if self.indices is None else len(self.indices)
        """Output width; for embedders that keep every column it is set on first use."""

    def config(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "input_key": self.input_key,
            "indices": None if self.indices is None else self.indices.tolist(),
        }

    def spec(self) -> dict[str, Any]:
        """``{'name', 'kwargs'}`` such that ``make_embedder(spec['name'], **spec['kwargs'])`` rebuilds this embedder."""
        return {"name": self.name, "kwargs": {"indices": None if self.indices is None else self.indices.tolist()}}

    def embed(self, frames_or_batch: Any) -> np.ndarray:
        batch = np.asarray(frames_or_batch, dtype=np.float32)
        if batch.ndim == 1:
            batch = batch[None]
        batch = batch.reshape(len(batch), -1)
        if self.indices is not None:
            if self.indices.max(initial=-1) >= batch.shape[1]:
                raise ValueError(
                    f"{self.name} embedder selects column {int(self.indices.max())} but the {self.input_key} have "
                    f"{batch.shape[1]} columns."
                )
            batch = batch[:, self.indices]
        self.dim = int(batch.shape[1])
        return np.ascontiguousarray(batch, dtype=np.float32)


class StateEmbedder(_VectorEmbedder):
    """Ground-truth state as the embedding (ablation). ``key='observations'`` (e.g. Kitchen's 59-d state) or
    ``'states'`` (recorded simulator states).

    :param key: trajectory field to read
    :param indices: optional column subset
    """

    name = "state"

    def __init__(self, key: str = "observations", indices: Sequence[int] | None = None) -> None:
        if key not in ("observations", "states"):
            raise ValueError(f"state embedder key must be 'observations' or 'states', got {key!r}")
        super().__init__(indices)
        self.input_key = key

    def spec(self) -> dict[str, Any]:
        spec = super().spec()
        spec["kwargs"]["key"] = self.input_key
        return spec


class ProprioEmbedder(_VectorEmbedder):
    """Robot joint positions as the embedding (ablation): the first ``n_dims`` observation columns (Kitchen: 9,
    the 7 arm joints and 2 gripper fingers), or explicit ``indices``.

    :param n_dims: number of leading observation columns
    :param indices: explicit columns (overrides ``n_dims``)
    """

    name = "proprio"

    def __init__(self, n_dims: int = 9, indices: Sequence[int] | None = None) -> None:
        if indices is None:
            if n_dims < 1:
                raise ValueError(f"n_dims must be >= 1, got {n_dims}")
            indices = range(n_dims)
        super().__init__(indices)


class ActionEmbedder(_VectorEmbedder):
    """Actions as the embedding (ablation)."""

    name = "action"
    input_key = "actions"

    def __init__(self, indices: Sequence[int] | None = None) -> None:
        super().__init__(indices)


# --------------------------------------------------------------------------------------------------------------
# factory, dataset embedding, cache
# --------------------------------------------------------------------------------------------------------------


def make_embedder(name: str, **kwargs: Any) -> Embedder:
    """Build an embedder by name: ``'r3m'`` (``checkpoint=...``), ``'clip'``, ``'state'``, ``'proprio'``, ``'action'``.

    :param name: embedder name
    :param kwargs: constructor arguments of :class:`R3MEmbedder`, :class:`CLIPEmbedder`, :class:`StateEmbedder`,
        :class:`ProprioEmbedder` or :class:`ActionEmbedder`
    """
    factories: dict[str, Any] = {
        "r3m": R3MEmbedder,
        "clip": CLIPEmbedder,
        "state": StateEmbedder,
        "proprio": ProprioEmbedder,
        "action": ActionEmbedder,
    }
    if name not in factories:
        raise ValueError(f"Unknown embedder {name!r}; choose from {sorted(factories)}")
    if name == "r3m" and "checkpoint" not in kwargs:
        raise ValueError("The 'r3m' embedder needs checkpoint=<path to R3M's model.pt> (no download happens at run time).")
    return factories[name](**kwargs)


def _embedder_config(embedder: Embedder) -> dict[str, Any]:
    config = getattr(embedder, "config", None)
    if callable(config):
        return dict(config())
    return {"name": embedder.name, "dim": embedder.dim, "class": type(embedder).__qualname__}


def _source(traj: Trajectory, index: int, embedder: Embedder) -> Any:
    key = getattr(embedder, "input_key", "images")
    value = getattr(traj, key, None)
    if value is None:
        hint = " (load the dataset with an image key)" if key == "images" else ""
        raise ValueError(f"Embedder {embedder.name!r} reads {key!r} but trajectory {index} ({traj.name!r}) has none{hint}.")
    return value


def dataset_fingerprint(dataset: TrajectoryDataset, embedder: Embedder, chunk: int = 1024) -> str:
    """SHA-256 over the embedder config and the content of the field it reads (streamed in chunks, so lazy
    images are read once more but never held in memory together)."""
    digest = hashlib.sha256()
    digest.update(json.dumps(_embedder_config(embedder), sort_keys=True).encode())
    for i, traj in enumerate(dataset):
        source = _source(traj, i, embedder)
        digest.update(f"|{i}:{len(traj)}:{tuple(np.shape(source))}:{np.dtype(source.dtype).str}|".encode())
        for a in range(0, len(traj), chunk):
            digest.update(np.ascontiguousarray(source[a : a + chunk]).tobytes())
    return digest.hexdigest()


def _split(flat: np.ndarray, lengths: Sequence[int]) -> list[np.ndarray]:
    return np.split(flat, np.cumsum(lengths)[:-1]) if len(lengths) else []


def _write_cache(path: Path, flat: np.ndarray, lengths: Sequence[int], indices: Sequence[int], key: str, config: dict) -> None:
    with atomic_file(path) as handle:
        np.savez(
            handle,
            embeddings=flat,
            lengths=np.asarray(lengths, dtype=np.int64),
            indices=np.asarray(indices, dtype=np.int64),
            key=np.array(key),
            embedder=np.array(json.dumps(config, sort_keys=True)),
            format=np.array(_CACHE_FORMAT),
        )


def _read_cache(path: Path, key: str, lengths: Sequence[int]) -> np.ndarray | None:
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as data:
        if str(data["key"]) == key and data["lengths"].tolist() == list(lengths):
            return data["embeddings"]
    logger.warning("Cache %s does not match the dataset; recomputing.", path)
    return None


def _merge_shards(cache_dir: Path, prefix: str, key: str, lengths: Sequence[int]) -> np.ndarray | None:
    """Assemble the full embedding array from a complete set of shard caches ``<prefix>-shard<r>of<W>.npz``."""
    by_world: dict[int, dict[int, Path]] = {}
    for path in cache_dir.glob(f"{prefix}-shard*of*.npz"):
        rank_s, _, world_s = path.stem.rsplit("-shard", 1)[1].partition("of")
        if rank_s.isdigit() and world_s.isdigit():
            by_world.setdefault(int(world_s), {})[int(rank_s)] = path
    for world, shards in sorted(by_world.items()):
        if sorted(shards) != list(range(world)):
            continue
        offsets = np.r_[0, np.cumsum(lengths)]
        flat: np.ndarray | None = None
        for rank in range(world):
            indices = list(range(rank, len(lengths), world))
            part = _read_cache(shards[rank], key, [lengths[i] for i in indices])
            if part is None:
                flat = None
                break
            if flat is None:
                flat = np.empty((int(offsets[-1]), part.shape[1]), dtype=np.float32)
            pieces = _split(part, [lengths[i] for i in indices])
            for i, piece in zip(indices, pieces, strict=True):
                flat[offsets[i] : offsets[i + 1]] = piece
        if flat is not None:
            logger.info("Embeddings merged from %d shard caches", world)
            return flat
    return None


def embed_dataset(
    dataset: TrajectoryDataset,
    embedder: Embedder,
    batch_size: int = 256,
    cache_dir: str | Path | None = None,
    progress: bool = True,
    shard: tuple[int, int] | None = None,
) -> list[np.ndarray]:
    """Embed every step of every trajectory.

    With ``cache_dir``, results are stored as ``<cache_dir>/<embedder>-<hash>.npz`` keyed by
    :func:`dataset_fingerprint` (dataset content + embedder config), so a second run on the same data and
    embedder loads them instead of embedding again.

    Sharding (one process per GPU or machine): ``shard=(rank, world)`` embeds only trajectories
    ``rank, rank + world, ...``, caches them as ``<embedder>-<hash>-shard<rank>of<world>.npz`` and returns
    those trajectories' embeddings. A later unsharded call with the same ``cache_dir`` merges a complete set
    of shard caches instead of recomputing.

    :param dataset: the trajectories
    :param embedder: any :class:`Embedder`; its ``input_key`` chooses the trajectory field
    :param batch_size: steps read and embedded at once
    :param cache_dir: folder for the cache, or ``None``
    :param progress: show a tqdm progress bar (frames)
    :param shard: ``(rank, world)`` to embed one shard, or ``None`` for the whole dataset
    :return: one ``(T_i, D)`` float32 array per trajectory (of the shard, if sharded), views into one array
    """
    if len(dataset) == 0:
        raise ValueError("Cannot embed an empty dataset.")
    all_lengths = [len(t) for t in dataset]
    if shard is None:
        indices = list(range(len(dataset)))
    else:
        rank, world = shard
        if not 0 <= rank < world:
            raise ValueError(f"shard must be (rank, world) with 0 <= rank < world, got {shard}")
        indices = list(range(rank, len(dataset), world))
    lengths = [all_lengths[i] for i in indices]
    cache_path: Path | None = None
    key = ""
    if cache_dir is not None:
        cache_dir = Path(cache_dir)
        key = dataset_fingerprint(dataset, embedder)
        prefix = f"{embedder.name}-{key[:24]}"
        cache_path = cache_dir / (f"{prefix}.npz" if shard is None else f"{prefix}-shard{shard[0]}of{shard[1]}.npz")
        cached = _read_cache(cache_path, key, lengths)
        if cached is None and shard is None:
            cached = _merge_shards(cache_dir, prefix, key, lengths)
            if cached is not None:
                _write_cache(cache_path, cached, lengths, indices, key, _embedder_config(embedder))
        if cached is not None:
            logger.info("Embeddings loaded from cache %s", cache_path)
            return _split(cached, lengths)

    from tqdm.auto import tqdm

    flat: np.ndarray | None = None
    offset = 0
    with tqdm(total=sum(lengths), unit="frame", desc=f"embed[{embedder.name}]", disable=not progress) as bar:
        for i in indices:
            traj = dataset[i]
            source = _source(traj, i, embedder)
            for a in range(0, len(traj), batch_size):
                out = embedder.embed(source[a : a + batch_size])
                if flat is None:
                    flat = np.empty((sum(lengths), out.shape[1]), dtype=np.float32)
                flat[offset : offset + len(out)] = out
                offset += len(out)
                bar.update(len(out))
    if flat is None:  # an empty shard
        return []
    assert offset == len(flat)
    if cache_path is not None:
        _write_cache(cache_path, flat, lengths, indices, key, _embedder_config(embedder))
    return _split(flat, lengths)
