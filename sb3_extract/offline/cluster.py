"""Skill extraction: embedding differences -> K-means -> median filter -> segments (EXTRACT, phase 1).

For each trajectory ``i`` with per-step embeddings ``emb_t`` (``t = 0..T-1``):

1. differences to the first frame, ``e_t = emb_t - emb_0`` (``diff='first'``; ``diff='motion'`` clusters which
   groups of columns move around each step instead, :mod:`sb3_extract.offline.motion`). ``e_0`` is identically zero for
   every trajectory, so, as the paper's footnote says, the first step is *duplicated*: ``e_0 := e_1``. Step 0
   therefore always gets the same raw cluster label as step 1 (it belongs to whatever skill the trajectory
   starts with) instead of every trajectory's step 0 sharing the one cluster that contains the origin. The
   duplicated row is left out of the K-means fit so it does not count twice.
2. K-means over all ``e_t`` of the dataset (``MiniBatchKMeans`` for large N), seeded, ``n_init`` explicit.
3. a median filter of width ``smoothing_window`` over each trajectory's labels, edge padding by default
   (``padding='zero'`` reproduces ``scipy.signal.medfilt``, which biases the first/last labels toward 0).
4. segments: maximal runs of one smoothed label, as ``Segment(trajectory, start, end, skill)``, ``end``
   exclusive. Runs shorter than ``min_segment_length`` follow ``short_segment_rule``: ``'keep'`` (kept and
   counted in the stats), ``'drop'`` (no segment record; the steps keep their labels but belong to no
   segment) or ``'error'``. Short runs are never merged into a neighbour carrying another label.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from sb3_extract.atomic import atomic_write
from sb3_extract.offline.motion import find_motion_groups, groups_from_columns, groups_to_columns, motion_features

logger = logging.getLogger(__name__)

__all__ = [
    "ClusterConfig",
    "ExtractionResult",
    "Segment",
    "SkillClusterer",
    "compute_differences",
    "extract_skills",
    "kmeans_plusplus",
    "median_filter",
    "segment",
]

_FORMAT = "sb3_extract.clusterer/1"


@dataclass(frozen=True)
class Segment:
    """One skill segment: steps ``start <= t < end`` of trajectory ``trajectory`` carry skill ``skill``."""

    trajectory: int
    start: int
    end: int
    skill: int

    def __len__(self) -> int:
        return self.end - self.start


@dataclass(frozen=True)
class ClusterConfig:
    """Configuration of skill extraction (unknown keys raise in :meth:`from_dict`)."""

    n_skills: int = 8
    """K, the number of K-means clusters (skills)."""
    diff: str = "first"
    """``'first'``: ``e_t = emb_t - emb_0`` with ``e_0 := e_1``; ``'none'``: cluster the raw embeddings;
    ``'motion'``: each column group's share of the motion around step ``t`` (:mod:`sb3_extract.offline.motion`)."""
    smoothing_window: int = 7
    """Median filter width (odd); 1 disables smoothing."""
    padding: str = "edge"
    """``'edge'`` repeats the first/last label; ``'zero'`` pads with label 0 like ``scipy.signal.medfilt``."""
    min_segment_length: int = 1
    """Runs shorter than this are handled by ``short_segment_rule``; 1 keeps every maximal run."""
    short_segment_rule: str = "drop"
    """``'drop'`` (no segment record, logged), ``'keep'`` (kept, counted in stats) or ``'error'``."""
    seed: int = 0
    """Random seed of K-means and of the silhouette sample."""
    n_init: int = 3
    """Number of K-means initialisations (best inertia kept)."""
    minibatch: bool | None = None
    """``MiniBatchKMeans`` (True), full ``KMeans`` (False) or automatic: minibatch above ``minibatch_threshold`` rows."""
    minibatch_threshold: int = 20_000
    """Row count above which ``minibatch=None`` picks ``MiniBatchKMeans``."""
    batch_size: int = 4096
    """``MiniBatchKMeans`` batch size."""
    max_iter: int = 100
    """Maximum K-means iterations (epochs for ``MiniBatchKMeans``)."""
    silhouette_sample_size: int = 5000
    """Frames sampled for the silhouette score (exact O(n^2) cost is prohibitive on 10^5 frames); 0 skips it."""
    motion_past: int = 10
    """``diff='motion'``: steps before ``t`` in the window."""
    motion_future: int = 60
    """``diff='motion'``: steps from ``t`` on in the window (an approach takes the share of what it leads to)."""
    motion_groups: tuple[tuple[int, ...], ...] | str | None = None
    """``diff='motion'``: embedding columns summed into one feature (e.g. one object's joints); None: each column;
    ``'auto'``: the columns that move together, found when fitting (:func:`~sb3_extract.offline.motion.find_motion_groups`)
    and saved with the clusterer."""
    motion_floor: float = 0.05
    """``diff='motion'``: added to the shares' denominator, so steps around which nothing moves stay near 0."""

    def __post_init__(self) -> None:
        if self.n_skills < 1:
            raise ValueError(f"n_skills must be >= 1, got {self.n_skills}")
        if self.diff not in ("first", "none", "motion"):
            raise ValueError(f"diff must be 'first', 'none' or 'motion', got {self.diff!r}")
        if self.motion_past < 0 or self.motion_future < 1 or self.motion_floor < 0:
            raise ValueError(f"motion_past must be >= 0, motion_future >= 1 and motion_floor >= 0, got "
                             f"{self.motion_past}, {self.motion_future} and {self.motion_floor}")
        if isinstance(self.motion_groups, str):
            if self.motion_groups != "auto":
                raise ValueError(f"motion_groups must be lists of column indices, None or 'auto', got "
                                 f"{self.motion_groups!r}")
        elif self.motion_groups is not None:  # JSON gives lists: stored as tuples, so a config compares equal to its copy
            groups = tuple(tuple(int(j) for j in group) for group in self.motion_groups)
            if not groups or not all(groups):
                raise ValueError(f"motion_groups must be non-empty lists of column indices, got {self.motion_groups}")
            object.__setattr__(self, "motion_groups", groups)
        if self.smoothing_window < 1 or self.smoothing_window % 2 == 0:
            raise ValueError(f"smoothing_window must be a positive odd integer, got {self.smoothing_window}")
        if self.padding not in ("edge", "zero"):
            raise ValueError(f"padding must be 'edge' or 'zero', got {self.padding!r}")
        if self.min_segment_length < 1:
            raise ValueError(f"min_segment_length must be >= 1, got {self.min_segment_length}")
        if self.short_segment_rule not in ("drop", "keep", "error"):
            raise ValueError(f"short_segment_rule must be 'drop', 'keep' or 'error', got {self.short_segment_rule!r}")
        if self.n_init < 1 or self.batch_size < 1 or self.max_iter < 1:
            raise ValueError("n_init, batch_size and max_iter must be >= 1")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ClusterConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"Unknown ClusterConfig keys {sorted(unknown)}; known keys: {sorted(known)}")
        return cls(**data)


# --------------------------------------------------------------------------------------------------------------
# steps 1, 3, 4 as pure functions
# --------------------------------------------------------------------------------------------------------------


def _check_embeddings(embeddings: list[np.ndarray], min_length: int = 1) -> int:
    if len(embeddings) == 0:
        raise ValueError("No embeddings: the dataset is empty.")
    dim = None
    for i, emb in enumerate(embeddings):
        if emb.ndim != 2:
            raise ValueError(f"Embeddings of trajectory {i} have shape {emb.shape}, expected (T, D).")
        if dim is None:
            dim = emb.shape[1]
        elif emb.shape[1] != dim:
            raise ValueError(f"Embeddings of trajectory {i} have dimension {emb.shape[1]}, trajectory 0 has {dim}.")
        if len(emb) < min_length:
            raise ValueError(
                f"Trajectory {i} has {len(emb)} steps, shorter than the smoothing window {min_length}: drop it first "
                f"(validate(dataset, min_length={min_length}, on_bad='skip')) or use a smaller smoothing_window."
            )
    assert dim is not None
    return int(dim)


def compute_differences(
    embeddings: list[np.ndarray], diff: str = "first", out: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Stack the clustering features of all trajectories into one ``(N, D)`` float32 array.

    ``diff='first'``: ``e_t = emb_t - emb_0`` for ``t >= 1`` and ``e_0 := e_1`` (a trajectory of length 1 gets
    ``e_0 = 0``). ``diff='none'``: ``e_t = emb_t``.

    :param embeddings: per trajectory ``(T_i, D)``
    :param diff: ``'first'`` or ``'none'``
    :param out: optional preallocated ``(N, D)`` float32 output (avoids a second copy of a large dataset)
    :return: ``(features, is_duplicate)``: features ``(N, D)`` and a boolean mask of the duplicated rows
    """
    total = sum(len(e) for e in embeddings)
    dim = embeddings[0].shape[1]
    features = np.empty((total, dim), dtype=np.float32) if out is None else out
    if features.shape != (total, dim):
        raise ValueError(f"out has shape {features.shape}, expected {(total, dim)}")
    duplicate = np.zeros(total, dtype=bool)
    offset = 0
    for emb in embeddings:
        n = len(emb)
        block = features[offset : offset + n]
        if diff == "first":
            np.subtract(emb, emb[:1], out=block, casting="unsafe")
            if n > 1:
                block[0] = block[1]
                duplicate[offset] = True
        else:
            block[...] = emb
        offset += n
    return features, duplicate


def median_filter(labels: np.ndarray, window: int = 7, padding: str = "edge") -> np.ndarray:
    """Running median of integer labels over ``window`` steps.

    ``padding='edge'`` extends the sequence with its first/last label; ``padding='zero'`` pads with 0, which is
    exactly ``scipy.signal.medfilt(labels, window)``.

    :param labels: ``(T,)`` integer labels
    :param window: odd filter width
    :param padding: ``'edge'`` or ``'zero'``
    :return: ``(T,)`` int64 smoothed labels
    """
    labels = np.asarray(labels)
    if labels.ndim != 1:
        raise ValueError(f"labels must be 1-D, got shape {labels.shape}")
    if window % 2 == 0 or window < 1:
        raise ValueError(f"window must be a positive odd integer, got {window}")
    if window == 1 or len(labels) == 0:
        return labels.astype(np.int64)
    half = window // 2
    if padding == "edge":
        padded = np.pad(labels, half, mode="edge")
    elif padding == "zero":
        padded = np.pad(labels, half, mode="constant", constant_values=0)
    else:
        raise ValueError(f"padding must be 'edge' or 'zero', got {padding!r}")
    windows = np.lib.stride_tricks.sliding_window_view(padded, window)
    # the median of an odd count of integers is the middle order statistic, itself one of the labels
    return np.partition(windows, half, axis=1)[:, half].astype(np.int64)


def segment(labels: list[np.ndarray], config: ClusterConfig | None = None) -> list[Segment]:
    """Cut each trajectory's labels into maximal runs of one label.

    :param labels: per trajectory ``(T_i,)`` integer labels (smoothed)
    :param config: supplies ``min_segment_length`` and ``short_segment_rule`` (see the module docstring)
    :return: segments in trajectory order, then time order
    """
    config = config or ClusterConfig()
    segments: list[Segment] = []
    n_short = 0
    for i, lab in enumerate(labels):
        lab = np.asarray(lab)
        if lab.ndim != 1:
            raise ValueError(f"Labels of trajectory {i} have shape {lab.shape}, expected (T,).")
        if len(lab) == 0:
            continue
        cuts = np.flatnonzero(lab[1:] != lab[:-1]) + 1
        starts = np.r_[0, cuts]
        ends = np.r_[cuts, len(lab)]
        for start, end in zip(starts.tolist(), ends.tolist(), strict=True):
            if end - start < config.min_segment_length:
                n_short += 1
                if config.short_segment_rule == "error":
                    raise ValueError(
                        f"Trajectory {i}: segment [{start}, {end}) with skill {int(lab[start])} is shorter than "
                        f"min_segment_length={config.min_segment_length} (short_segment_rule='error')."
                    )
                if config.short_segment_rule == "drop":
                    continue
            segments.append(Segment(i, start, end, int(lab[start])))
    if n_short:
        verb = "dropped" if config.short_segment_rule == "drop" else "kept"
        logger.info("%d segments shorter than %d steps %s.", n_short, config.min_segment_length, verb)
    return segments


def _sq_distances(x: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """``||x_i - c_k||^2`` as ``(N, K)`` float32 via one matrix product (clipped at 0 against round-off)."""
    d = x @ centres.T
    d *= -2.0
    d += np.einsum("nd,nd->n", x, x)[:, None]
    d += np.einsum("kd,kd->k", centres, centres)[None, :]
    return np.maximum(d, 0.0, out=d)


def kmeans_plusplus(x: np.ndarray, k: int, rng: np.random.Generator, n_local_trials: int | None = None) -> np.ndarray:
    """Greedy k-means++ seeding (Arthur & Vassilvitskii 2007) in float32.

    Each new centre is the best of ``n_local_trials`` candidates drawn with probability proportional to
    ``D(x)^2``, the squared distance to the nearest centre chosen so far ("best" = lowest resulting potential).

    :param x: ``(N, D)`` data
    :param k: number of centres
    :param rng: random generator
    :param n_local_trials: candidates per step, default ``2 + floor(ln k)``
    :return: ``(k, D)`` float32 centres (rows of ``x``)
    """
    x = np.asarray(x, dtype=np.float32)
    trials = n_local_trials or 2 + int(np.log(k))
    centres = np.empty((k, x.shape[1]), dtype=np.float32)
    centres[0] = x[rng.integers(len(x))]
    closest = _sq_distances(x, centres[:1])[:, 0]
    for c in range(1, k):
        total = float(closest.sum(dtype=np.float64))
        if total <= 0.0:  # every point already coincides with a centre
            candidates = rng.integers(len(x), size=trials)
        else:
            candidates = rng.choice(len(x), size=trials, p=closest.astype(np.float64) / total)
        candidate_d = np.minimum(closest[:, None], _sq_distances(x, x[candidates]))
        best = int(candidate_d.sum(axis=0, dtype=np.float64).argmin())
        centres[c] = x[candidates[best]]
        closest = candidate_d[:, best]
    return centres


def _nearest_centre(features: np.ndarray, centres: np.ndarray, chunk: int = 16384) -> np.ndarray:
    """argmin_k ||x - c_k||^2 = argmin_k (||c_k||^2 - 2 x.c_k), chunked to bound memory."""
    c_sq = np.einsum("kd,kd->k", centres, centres)
    labels = np.empty(len(features), dtype=np.int64)
    for a in range(0, len(features), chunk):
        scores = features[a : a + chunk] @ centres.T
        scores *= -2.0
        scores += c_sq
        labels[a : a + chunk] = scores.argmin(axis=1)
    return labels


# --------------------------------------------------------------------------------------------------------------
# step 2: the fitted model
# --------------------------------------------------------------------------------------------------------------


class SkillClusterer:
    """K-means over embedding differences, plus the per-trajectory smoothing that turns assignments into labels.

    Fit once on the pretraining data, save, and later label new demonstrations with :meth:`predict` without
    refitting (the fine-tuning step).

    :param config: the extraction configuration
    """

    def __init__(self, config: ClusterConfig | None = None) -> None:
        self.config = config or ClusterConfig()
        self.centres: np.ndarray | None = None
        self.fit_info: dict[str, Any] = {}
        self.motion_scale: np.ndarray | None = None
        """``diff='motion'``: the per-group scale :math:`c_g` fitted with the centres (reused to label new data)."""
        self.motion_group_of_column: np.ndarray | None = None
        """``motion_groups='auto'``: each embedding column's group found when fitting, -1 for a still column (reused
        to label new data)."""

    @property
    def is_fitted(self) -> bool:
        return self.centres is not None

    @property
    def fitted_motion_groups(self) -> tuple[tuple[int, ...], ...] | None:
        """``motion_groups='auto'``: the column groups found when fitting (None before, or for given groups)."""
        return None if self.motion_group_of_column is None else groups_from_columns(self.motion_group_of_column)

    @property
    def dim(self) -> int | None:
        return None if self.centres is None else int(self.centres.shape[1])

    def _features(self, embeddings: list[np.ndarray], fitting: bool = False) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.config
        _check_embeddings(embeddings, cfg.smoothing_window)
        if cfg.diff == "motion":
            if not fitting and self.motion_scale is None:
                raise ValueError("This diff='motion' clusterer has no fitted motion scale: call fit() or load() first.")
            groups = cfg.motion_groups
            if groups == "auto":
                dim = embeddings[0].shape[1]
                if fitting:
                    found = find_motion_groups(embeddings, cfg.motion_past, cfg.motion_future)
                    self.motion_group_of_column = groups_to_columns(found, dim)
                elif self.motion_group_of_column is None or len(self.motion_group_of_column) != dim:
                    fitted = None if self.motion_group_of_column is None else len(self.motion_group_of_column)
                    raise ValueError(f"This motion_groups='auto' clusterer found its groups on {fitted}-d embeddings, "
                                     f"these are {dim}-d: use the embedder the clustering was fitted with")
                groups = self.fitted_motion_groups
            features, scale = motion_features(embeddings, groups, cfg.motion_past, cfg.motion_future,
                                              cfg.motion_floor, scale=None if fitting else self.motion_scale)
            if fitting:
                self.motion_scale = scale
            duplicate = np.zeros(len(features), dtype=bool)
        else:
            features, duplicate = compute_differences(embeddings, cfg.diff)
        # cheap test first (a sum is non-finite if any entry is, or on overflow); the exact scan decides
        if not np.isfinite(features.sum()) and not np.all(np.isfinite(features)):
            row = int(np.flatnonzero(~np.isfinite(features).all(axis=1))[0])
            raise ValueError(f"Embeddings contain NaN/inf (first at stacked row {row}); check the dataset and embedder.")
        return features, duplicate

    def features(self, embeddings: list[np.ndarray]) -> np.ndarray:
        """The stacked ``(N, D')`` features the centres live in, for the fitted clusterer (plots, diagnostics)."""
        return self._features(embeddings)[0]

    def fit(self, embeddings: list[np.ndarray]) -> SkillClusterer:
        """Fit the K cluster centres on all steps of all trajectories.

        :param embeddings: per trajectory ``(T_i, D)`` embeddings (not differences: they are taken here)
        """
        features, duplicate = self._features(embeddings, fitting=True)
        self._fit_features(features, duplicate)
        return self

    def _fit_features(self, features: np.ndarray, exclude: np.ndarray | None = None) -> None:
        """Fit on ``features`` rows not flagged in ``exclude`` (zero sample weight, so no copy of a large array)."""
        from sklearn.cluster import KMeans, MiniBatchKMeans

        cfg = self.config
        weight = None if exclude is None or not exclude.any() else (~exclude).astype(np.float32)
        n = len(features) if weight is None else int(weight.sum())
        if cfg.n_skills > n:
            raise ValueError(f"n_skills={cfg.n_skills} is larger than the number of frames to cluster ({n}).")
        # distinct rows are counted only for small data (sorting 10^5 x 2048 rows is not free)
        if n <= 20_000:
            n_distinct = len(np.unique(features if weight is None else features[weight > 0], axis=0))
        else:
            n_distinct = n
        if cfg.n_skills > n_distinct:
            raise ValueError(f"n_skills={cfg.n_skills} is larger than the number of distinct frames ({n_distinct}).")
        use_minibatch = cfg.minibatch if cfg.minibatch is not None else n > cfg.minibatch_threshold
        start = time.perf_counter()
        if use_minibatch:
            # MiniBatchKMeans semantics (n_init seedings scored on a subsample, one minibatch run from the best),
            # but seeded by our float32 k-means++: sklearn's upcasts 2048-d distances to float64 and took most
            # of the time at Kitchen scale
            rng = np.random.default_rng(cfg.seed)
            rows = np.arange(len(features)) if weight is None else np.flatnonzero(weight > 0)
            init_size = min(len(rows), max(3 * cfg.batch_size, 10 * cfg.n_skills))
            sample = features[np.sort(rng.choice(rows, size=init_size, replace=False))]
            seeds = [kmeans_plusplus(sample, cfg.n_skills, rng) for _ in range(cfg.n_init)]
            init = min(seeds, key=lambda c: float(_sq_distances(sample, c).min(axis=1).sum()))
            model: Any = MiniBatchKMeans(
                n_clusters=cfg.n_skills,
                init=init,
                n_init=1,
                random_state=cfg.seed,
                batch_size=min(cfg.batch_size, len(features)),
                max_iter=cfg.max_iter,
            )
        else:
            model = KMeans(n_clusters=cfg.n_skills, n_init=cfg.n_init, random_state=cfg.seed, max_iter=cfg.max_iter)
        model.fit(features, sample_weight=weight)
        self.centres = np.asarray(model.cluster_centers_, dtype=np.float32)
        self.fit_info = {
            "algorithm": "MiniBatchKMeans" if use_minibatch else "KMeans",
            "n_frames": int(n),
            "inertia": float(model.inertia_),
            "n_iter": int(model.n_iter_),
            "seconds": time.perf_counter() - start,
        }
        if self.motion_group_of_column is not None:  # motion_groups='auto': what was found, for the extraction's stats
            self.fit_info["motion_groups"] = [list(group) for group in self.fitted_motion_groups or ()]

    def predict_raw(self, embeddings: list[np.ndarray]) -> list[np.ndarray]:
        """Unsmoothed nearest-centre labels per trajectory."""
        if self.centres is None:
            raise ValueError("SkillClusterer is not fitted: call fit() or load() first.")
        features, _ = self._features(embeddings)
        if features.shape[1] != self.centres.shape[1]:
            raise ValueError(
                f"Embeddings have dimension {features.shape[1]} but the clusterer was fitted on {self.centres.shape[1]}-d "
                "embeddings: use the same embedder as for fitting."
            )
        flat = _nearest_centre(features, self.centres)
        return np.split(flat, np.cumsum([len(e) for e in embeddings])[:-1])

    def predict(self, embeddings: list[np.ndarray]) -> list[np.ndarray]:
        """Smoothed per-step skill labels, one ``(T_i,)`` int64 array per trajectory."""
        cfg = self.config
        return [median_filter(lab, cfg.smoothing_window, cfg.padding) for lab in self.predict_raw(embeddings)]

    # --- persistence (no pickle) ---
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays: ``centres`` ``(K, D)`` float32, ``config`` and ``fit_info`` as JSON strings, and for
        ``diff='motion'`` the fitted ``motion_scale``."""
        if self.centres is None:
            raise ValueError("SkillClusterer is not fitted: nothing to save.")
        arrays = {
            "centres": self.centres,
            "config": np.array(json.dumps(self.config.to_dict())),
            "fit_info": np.array(json.dumps(self.fit_info)),
            "format": np.array(_FORMAT),
        }
        if self.motion_scale is not None:
            arrays["motion_scale"] = np.asarray(self.motion_scale, dtype=np.float64)
        if self.motion_group_of_column is not None:
            arrays["motion_group_of_column"] = np.asarray(self.motion_group_of_column, dtype=np.int64)
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray] | Any) -> SkillClusterer:
        for key in ("centres", "config"):
            if key not in arrays:
                raise ValueError(f"Clusterer arrays lack {key!r}; got keys {sorted(arrays.keys())}.")
        config = ClusterConfig.from_dict(json.loads(str(arrays["config"])))
        centres = np.asarray(arrays["centres"], dtype=np.float32)
        if centres.ndim != 2 or centres.shape[0] != config.n_skills:
            raise ValueError(f"centres have shape {centres.shape}, expected ({config.n_skills}, D).")
        clusterer = cls(config)
        clusterer.centres = centres
        clusterer.fit_info = json.loads(str(arrays["fit_info"])) if "fit_info" in arrays else {}
        if config.diff == "motion":
            if "motion_scale" not in arrays:
                raise ValueError("A diff='motion' clusterer's arrays lack 'motion_scale' (saved by an incomplete writer).")
            clusterer.motion_scale = np.asarray(arrays["motion_scale"], dtype=np.float64)
            if config.motion_groups == "auto":
                if "motion_group_of_column" not in arrays:
                    raise ValueError("A motion_groups='auto' clusterer's arrays lack 'motion_group_of_column' (saved by "
                                     "an incomplete writer).")
                clusterer.motion_group_of_column = np.asarray(arrays["motion_group_of_column"], dtype=np.int64)
        return clusterer

    def save(self, path: str | Path) -> Path:
        """Write ``<path>.npz`` (centres) and ``<path>.json`` (config, fit info), each via a temporary name."""
        path = Path(path).with_suffix(".npz")
        arrays = self.to_arrays()
        meta = {"format": _FORMAT, "config": self.config.to_dict(), "fit_info": self.fit_info}
        atomic_write(path, lambda f: np.savez(f, **arrays))  # type: ignore[arg-type]
        atomic_write(path.with_suffix(".json"), lambda f: f.write(json.dumps(meta, indent=2).encode()))
        return path

    @classmethod
    def load(cls, path: str | Path) -> SkillClusterer:
        path = Path(path).with_suffix(".npz")
        if not path.is_file():
            raise FileNotFoundError(f"No saved clusterer at {path} (written by SkillClusterer.save).")
        with np.load(path, allow_pickle=False) as data:
            return cls.from_arrays({k: data[k] for k in data.keys()})


# --------------------------------------------------------------------------------------------------------------
# the whole phase
# --------------------------------------------------------------------------------------------------------------


@dataclass
class ExtractionResult:
    """Output of :func:`extract_skills`.

    :param labels: smoothed per-step labels per trajectory
    :param segments: skill segments (see :func:`segment`)
    :param clusterer: the fitted model (save it to label new demos later); ``None`` for an extraction from given
        labels (:func:`sb3_extract.offline.labelled.extraction_from_labels`)
    :param stats: JSON-serialisable summary: ``segments_per_skill``, ``steps_per_skill``,
        ``length_histogram`` (per skill: ``bin_edges``, ``counts``), ``mean_length_per_skill``, ``n_short_segments``,
        ``silhouette`` (on a sample), ``label_change_fraction`` (raw labels altered by smoothing), timings
    """

    labels: list[np.ndarray]
    segments: list[Segment]
    clusterer: SkillClusterer | None
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def n_skills(self) -> int:
        """K: the clusterer's, else the number an extraction from labels states (a last skill may have no segment),
        else one more than the largest skill id of the segments."""
        if self.clusterer is not None:
            return int(self.clusterer.config.n_skills)
        return int(self.stats.get("n_skills", max((s.skill for s in self.segments), default=-1) + 1))


def _length_histograms(segments: list[Segment], n_skills: int) -> dict[str, Any]:
    lengths = np.array([len(s) for s in segments], dtype=np.int64)
    skills = np.array([s.skill for s in segments], dtype=np.int64)
    top = int(lengths.max()) if len(lengths) else 1
    # power-of-two bins: 1, 2-3, 4-7, ... (segment lengths span orders of magnitude)
    edges = [1]
    while edges[-1] <= top:
        edges.append(edges[-1] * 2)
    hist = {}
    for k in range(n_skills):
        counts, _ = np.histogram(lengths[skills == k], bins=edges)
        hist[str(k)] = {"bin_edges": edges, "counts": counts.tolist()}
    return {
        "segments_per_skill": np.bincount(skills, minlength=n_skills).tolist(),
        "mean_length_per_skill": [float(lengths[skills == k].mean()) if np.any(skills == k) else 0.0 for k in range(n_skills)],
        "length_histogram": hist,
    }


def silhouette(features: np.ndarray, labels: np.ndarray, sample_size: int, seed: int) -> float | None:
    """Silhouette score on a random sample of at most ``sample_size`` rows (None if fewer than 2 labels)."""
    from sklearn.metrics import silhouette_score

    if sample_size <= 0 or len(np.unique(labels)) < 2:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(features), size=min(sample_size, len(features)), replace=False)
    if len(np.unique(labels[idx])) < 2:
        return None
    return float(silhouette_score(features[idx], labels[idx]))


def extract_skills(embeddings: list[np.ndarray], config: ClusterConfig | None = None) -> ExtractionResult:
    """Run phase 1 of EXTRACT: differences, K-means, median filter, segmentation, statistics.

    :param embeddings: per trajectory ``(T_i, D)`` embeddings from an :class:`~sb3_extract.offline.embed.Embedder`
    :param config: extraction configuration
    """
    config = config or ClusterConfig()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    clusterer = SkillClusterer(config)
    features, duplicate = clusterer._features(embeddings, fitting=True)
    timings["differences_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    clusterer._fit_features(features, duplicate)
    timings["kmeans_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    assert clusterer.centres is not None
    raw_flat = _nearest_centre(features, clusterer.centres)
    raw = np.split(raw_flat, np.cumsum([len(e) for e in embeddings])[:-1])
    labels = [median_filter(lab, config.smoothing_window, config.padding) for lab in raw]
    timings["assign_smooth_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    segments = segment(labels, config)
    timings["segment_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    flat_labels = np.concatenate(labels)
    score = silhouette(features, flat_labels, config.silhouette_sample_size, config.seed)
    timings["silhouette_s"] = time.perf_counter() - t0

    all_runs = segment(labels, ClusterConfig(n_skills=config.n_skills)) if config.min_segment_length > 1 else segments
    stats: dict[str, Any] = {
        "n_trajectories": len(embeddings),
        "n_frames": int(len(features)),
        "n_segments": len(segments),
        "n_short_segments": int(sum(len(s) < config.min_segment_length for s in all_runs)),
        "steps_per_skill": np.bincount(flat_labels, minlength=config.n_skills).tolist(),
        "label_change_fraction": float(np.mean(raw_flat != flat_labels)),
        "silhouette": score,
        "silhouette_sample_size": int(min(config.silhouette_sample_size, len(features))),
        "fit": clusterer.fit_info,
        "timings": timings,
        **_length_histograms(segments, config.n_skills),
    }
    return ExtractionResult(labels=labels, segments=segments, clusterer=clusterer, stats=stats)
