"""Plots of extracted skills and of RL runs, written as PNG files (matplotlib, Agg, no pyplot state).

The paper's figures, from the artifacts the pipeline writes:

* :func:`plot_embedding_pca`: 2-D PCA of the embedding differences ``e_t = emb_t - emb_0`` of (at most) 100 random
  trajectories, each step coloured by its (smoothed) skill label;
* :func:`plot_skill_lengths`: histogram of segment lengths (stacked by skill) and a per-skill box plot;
* :func:`plot_filmstrips`: a few random segments per skill, each shown as frames evenly spaced from its first to
  its last step (from stored images, or re-rendered from recorded simulator states);
* :func:`plot_learning_curve`: episode return vs environment steps of one or more runs, from their ``Monitor``
  CSV files, rl-zoo3/``EvalCallback`` ``evaluations.npz`` files or tensorboard event files.

Every function writes its file through a temporary name and returns the final path.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

try:
    from matplotlib.figure import Figure
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("Plots need matplotlib: pip install 'sb3-extract[plots]'") from exc

from sb3_extract.atomic import atomic_file
from sb3_extract.offline.cluster import compute_differences
from sb3_extract.offline.segments import segments_to_array

__all__ = [
    "FrameSource",
    "LearningCurve",
    "dataset_frame_source",
    "kitchen_state_renderer",
    "load_learning_curve",
    "plot_embedding_pca",
    "plot_filmstrips",
    "plot_learning_curve",
    "plot_length_summary",
    "plot_skill_lengths",
    "skill_colors",
]

#: ``frames(trajectory_index, steps) -> (len(steps), H, W, 3) uint8``
FrameSource = Callable[[int, np.ndarray], np.ndarray]


# --------------------------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------------------------


def skill_colors(n_skills: int) -> np.ndarray:
    """``(n_skills, 4)`` RGBA colours, the same skill -> colour map in every plot."""
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n_skills <= 10 else "tab20" if n_skills <= 20 else "turbo"]
    if n_skills <= 20:
        return np.asarray([cmap(k) for k in range(n_skills)])
    return np.asarray(cmap(np.linspace(0.0, 1.0, n_skills)))


def _save(fig: Figure, path: str | os.PathLike, dpi: int = 110) -> Path:
    """Write ``fig`` as PNG to ``path`` via a temporary file in the same folder."""
    target = Path(path)
    if target.suffix.lower() != ".png":
        raise ValueError(f"Plots are written as PNG: give a path ending in .png, got {target}")
    with atomic_file(target) as handle:
        fig.savefig(handle, format="png", dpi=dpi, bbox_inches="tight")
    return target


def _n_skills(n_skills: int | None, *label_arrays: np.ndarray) -> int:
    top = max((int(a.max()) + 1 for a in label_arrays if a.size), default=1)
    if n_skills is None:
        return top
    if top > n_skills:
        raise ValueError(f"Labels go up to {top - 1} but n_skills={n_skills}")
    return int(n_skills)


def _pca_2d(features: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project onto the two leading principal axes: returns ``(coords (N, 2), mean (D,), axes (2, D))``."""
    from sklearn.decomposition import PCA

    n_components = min(2, features.shape[0], features.shape[1])
    pca = PCA(n_components=n_components, random_state=seed)
    coords = pca.fit_transform(features)
    axes = pca.components_
    if n_components < 2:  # 1-D data: pad with a zero second axis so the scatter still draws
        coords = np.concatenate([coords, np.zeros((len(coords), 2 - n_components))], axis=1)
        axes = np.concatenate([axes, np.zeros((2 - n_components, features.shape[1]))], axis=0)
    return coords, pca.mean_, axes


# --------------------------------------------------------------------------------------------------------------
# clusters
# --------------------------------------------------------------------------------------------------------------


def plot_embedding_pca(
    embeddings: Sequence[np.ndarray],
    labels: Sequence[np.ndarray],
    path: str | os.PathLike,
    n_trajectories: int = 100,
    n_skills: int | None = None,
    centres: np.ndarray | None = None,
    diff: str = "first",
    seed: int = 0,
    title: str | None = None,
    features_of: Callable[[list[np.ndarray]], np.ndarray] | None = None,
) -> Path:
    """Scatter the 2-D PCA of embedding differences, one point per step, coloured by skill.

    The features are those the clustering saw: ``e_t = emb_t - emb_0`` with ``e_0 := e_1`` (``diff='first'``), or
    the raw embeddings (``diff='none'``), or what ``features_of`` gives (a fitted clusterer's
    :meth:`~sb3_extract.offline.cluster.SkillClusterer.features`, e.g. for ``diff='motion'``). PCA is fitted on the
    sampled trajectories only.

    :param embeddings: per trajectory ``(T_i, D)`` raw embeddings
    :param labels: per trajectory ``(T_i,)`` skill labels
    :param path: output ``.png``
    :param n_trajectories: number of trajectories drawn at random (all if there are fewer)
    :param n_skills: K (inferred from the labels when ``None``)
    :param centres: optional ``(K, D)`` K-means centres, drawn as crosses in the same projection
    :param diff: ``'first'`` or ``'none'``, as in :class:`~sb3_extract.offline.cluster.ClusterConfig`
    :param seed: seed of the trajectory sample
    :param title: figure title
    :param features_of: the stacked features of a list of trajectories' embeddings (default: from ``diff``)
    """
    if len(embeddings) == 0:
        raise ValueError("No embeddings to plot: the list is empty")
    if len(embeddings) != len(labels):
        raise ValueError(f"{len(embeddings)} embedding arrays but {len(labels)} label arrays: give one per trajectory")
    for i, (emb, lab) in enumerate(zip(embeddings, labels, strict=True)):
        if np.ndim(emb) != 2 or len(emb) != len(lab):
            raise ValueError(
                f"Trajectory {i}: embeddings of shape {np.shape(emb)} and labels of shape {np.shape(lab)} do not align "
                "(expected (T, D) and (T,))"
            )
    rng = np.random.default_rng(seed)
    chosen = np.sort(rng.choice(len(embeddings), size=min(n_trajectories, len(embeddings)), replace=False))
    sample = [np.asarray(embeddings[i], dtype=np.float32) for i in chosen]
    sample_labels = np.concatenate([np.asarray(labels[i], dtype=np.int64) for i in chosen])
    features = compute_differences(sample, diff)[0] if features_of is None else np.asarray(features_of(sample))
    k = _n_skills(n_skills, sample_labels)
    colors = skill_colors(k)
    coords, mean, axes = _pca_2d(features, seed)

    fig = Figure(figsize=(7.4, 5.2))
    ax = fig.add_subplot()
    order = rng.permutation(len(coords))  # shuffled draw order so no skill hides under the last one drawn
    ax.scatter(coords[order, 0], coords[order, 1], c=colors[sample_labels[order]], s=6, alpha=0.6, linewidths=0)
    if centres is not None:
        centres = np.asarray(centres, dtype=np.float64)
        if centres.ndim != 2 or centres.shape[1] != features.shape[1]:
            raise ValueError(f"centres must be (K, {features.shape[1]}), got {centres.shape}")
        projected = (centres - mean) @ axes.T
        ax.scatter(projected[:, 0], projected[:, 1], c=colors[: len(centres)], marker="X", s=140,
                   edgecolors="black", linewidths=1.2)
        ax.scatter([], [], c="white", marker="X", s=90, edgecolors="black", linewidths=1.2, label="K-means centres")
    present = np.unique(sample_labels)
    for skill in present:  # legend handles only
        ax.scatter([], [], color=colors[skill], s=30, label=f"skill {skill} ({int(np.sum(sample_labels == skill))} steps)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)  # outside: hides no point
    ax.set_xlabel("PC 1")
    ax.set_ylabel("PC 2")
    what = {"first": "embedding differences $e_t = \\phi(s_t) - \\phi(s_1)$", "motion": "motion shares"}.get(
        diff, "embeddings")
    ax.set_title(title or f"PCA of {what}\n{len(chosen)} random trajectories, {len(coords)} steps", fontsize=10)
    return _save(fig, path)


# --------------------------------------------------------------------------------------------------------------
# lengths
# --------------------------------------------------------------------------------------------------------------


def plot_skill_lengths(
    segments: Any,
    path: str | os.PathLike,
    n_skills: int | None = None,
    title: str | None = None,
) -> Path:
    """Segment-length histogram (stacked by skill) and a per-skill box plot, side by side.

    :param segments: ``Segment`` records or an ``(N, 4)`` array of ``(trajectory, start, end, skill)``
    :param path: output ``.png``
    :param n_skills: K (inferred from the segments when ``None``)
    :param title: figure title
    """
    records = segments_to_array(segments)
    if len(records) == 0:
        raise ValueError("No segments to plot: the extraction found none")
    lengths = records[:, 2] - records[:, 1]
    if np.any(lengths < 1):
        raise ValueError("Segments must have end > start")
    skills = records[:, 3]
    k = _n_skills(n_skills, skills)
    colors = skill_colors(k)
    per_skill = [lengths[skills == s] for s in range(k)]

    fig = Figure(figsize=(11.0, 4.2))
    ax_hist, ax_box = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.2, 1.0]})
    top = int(lengths.max())
    # one bin per length while that stays readable, else 40 equal bins
    bins = np.arange(0.5, top + 1.5) if top <= 60 else np.linspace(0.5, top + 0.5, 41)
    present = [s for s in range(k) if len(per_skill[s])]
    ax_hist.hist([per_skill[s] for s in present], bins=bins, stacked=True, color=[colors[s] for s in present],
                 label=[f"skill {s}" for s in present])
    ax_hist.axvline(float(np.median(lengths)), color="black", linestyle="--", linewidth=1,
                    label=f"median {np.median(lengths):.0f}")
    ax_hist.set_xlabel("segment length (steps)")
    ax_hist.set_ylabel("segments")
    ax_hist.set_title(f"{len(lengths)} segments, mean length {lengths.mean():.1f}", fontsize=10)
    ax_hist.legend(fontsize=7)

    positions = np.arange(k)
    boxes = ax_box.boxplot([per_skill[s] if len(per_skill[s]) else [np.nan] for s in range(k)], positions=positions,
                           widths=0.6, patch_artist=True, showfliers=True,
                           medianprops={"color": "black", "linewidth": 1.5})
    for s, patch in enumerate(boxes["boxes"]):
        patch.set_facecolor(colors[s])
        patch.set_alpha(0.8)
    ax_box.set_xticks(positions, [f"{s}\n(n={len(per_skill[s])})" for s in range(k)], fontsize=8)
    ax_box.set_xlabel("skill")
    ax_box.set_ylabel("segment length (steps)")
    ax_box.set_title("length per skill", fontsize=10)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_length_summary(stats: Mapping[str, Any], path: str | os.PathLike, title: str | None = None) -> Path:
    """Segment lengths from extraction statistics alone (e.g. a library's ``stats["extraction"]``), when the segments
    themselves are not at hand: the per-skill histogram over power-of-two length bins (stacked) and the mean length
    per skill.

    :param stats: a mapping with ``length_histogram`` (``{skill: {"bin_edges", "counts"}}``) and
        ``mean_length_per_skill``, as :func:`~sb3_extract.offline.cluster.extract_skills` writes
    :param path: output ``.png``
    :param title: figure title
    """
    histogram = stats.get("length_histogram")
    means = stats.get("mean_length_per_skill")
    if not histogram or means is None:
        raise ValueError("These statistics hold no 'length_histogram' / 'mean_length_per_skill' (extraction statistics)")
    k = len(means)
    colors = skill_colors(k)
    edges = np.asarray(next(iter(histogram.values()))["bin_edges"], dtype=np.int64)
    counts = np.zeros((k, len(edges) - 1), dtype=np.int64)
    for skill, entry in histogram.items():
        if list(entry["bin_edges"]) != edges.tolist():
            raise ValueError("The per-skill length histograms use different bins")
        counts[int(skill)] = entry["counts"]
    fig = Figure(figsize=(11.0, 4.2))
    ax_hist, ax_mean = fig.subplots(1, 2)
    x = np.arange(len(edges) - 1)
    bottom = np.zeros(len(x))
    for skill in range(k):
        if counts[skill].any():
            ax_hist.bar(x, counts[skill], bottom=bottom, color=colors[skill], label=f"skill {skill}")
            bottom += counts[skill]
    names = [f"{a}" if b - a == 1 else f"{a}-{b - 1}" for a, b in zip(edges[:-1], edges[1:], strict=True)]
    ax_hist.set_xticks(x, names, fontsize=8)
    ax_hist.set_xlabel("segment length (steps)")
    ax_hist.set_ylabel("segments")
    ax_hist.set_title(f"{int(counts.sum())} segments (from the extraction statistics)", fontsize=10)
    ax_hist.legend(fontsize=7)
    n_per_skill = counts.sum(axis=1)
    ax_mean.bar(np.arange(k), means, color=colors)
    ax_mean.set_xticks(np.arange(k), [f"{s}\n(n={n_per_skill[s]})" for s in range(k)], fontsize=8)
    ax_mean.set_xlabel("skill")
    ax_mean.set_ylabel("mean segment length (steps)")
    ax_mean.set_title("mean length per skill", fontsize=10)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


# --------------------------------------------------------------------------------------------------------------
# filmstrips
# --------------------------------------------------------------------------------------------------------------


def kitchen_state_renderer(size: int = 96) -> Callable[[np.ndarray], np.ndarray]:
    """``states -> frames`` for recorded Franka Kitchen simulator states, with one kitchen model shared by all calls
    (:func:`sb3_extract.envs.kitchen.render_states`, the pixel observations' render settings).

    :param size: frame height and width
    """
    model: list[Any] = []

    def render(states: np.ndarray) -> np.ndarray:
        from sb3_extract.envs.kitchen import KitchenTaskEnv, render_states

        if not model:
            model.append(KitchenTaskEnv().model)  # built once: making the kitchen takes about a second
        return render_states(states, width=size, height=size, model=model[0])

    return render


def dataset_frame_source(dataset: Any, render: Callable[[np.ndarray], np.ndarray] | None = None) -> FrameSource:
    """Frames of a :class:`~sb3_extract.offline.datasets.TrajectoryDataset`: its stored ``images``, or, where a
    trajectory has none, ``render(states)`` of its recorded simulator ``states``.

    :param dataset: the trajectories
    :param render: ``(n, S) states -> (n, H, W, 3) uint8`` (default: :func:`kitchen_state_renderer`)
    """
    renderers: list[Callable[[np.ndarray], np.ndarray]] = [] if render is None else [render]

    def frames(index: int, steps: np.ndarray) -> np.ndarray:
        traj = dataset[index]
        if traj.images is not None:
            return np.stack([np.asarray(traj.images[int(t)]) for t in steps])
        if traj.states is None:
            raise ValueError(
                f"Trajectory {index} ({traj.name!r}) has neither images nor simulator states: no frames to show. "
                "Load the dataset with its image key, or record states when generating it."
            )
        if not renderers:
            renderers.append(kitchen_state_renderer())
        return np.asarray(renderers[0](np.asarray(traj.states)[np.asarray(steps)]))

    return frames


def _as_rgb_uint8(frame: np.ndarray) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.ndim == 3 and frame.shape[0] in (1, 3) and frame.shape[-1] not in (1, 3):
        frame = np.moveaxis(frame, 0, -1)  # channels first -> last
    if frame.ndim == 2:
        frame = frame[..., None]
    if frame.ndim != 3 or frame.shape[-1] not in (1, 3):
        raise ValueError(f"A frame must be (H, W, 3), (3, H, W) or (H, W), got shape {frame.shape}")
    if frame.shape[-1] == 1:
        frame = np.repeat(frame, 3, axis=-1)
    if frame.dtype != np.uint8:
        frame = np.clip(frame * (255.0 if frame.max() <= 1.0 else 1.0), 0, 255).astype(np.uint8)
    return frame


def plot_filmstrips(
    segments: Any,
    frames: FrameSource,
    path: str | os.PathLike,
    per_skill: int = 3,
    n_frames: int = 6,
    n_skills: int | None = None,
    seed: int = 0,
    title: str | None = None,
) -> Path:
    """One row per shown segment, ``per_skill`` random segments for each skill, ``n_frames`` frames per row evenly
    spaced from the segment's first to its last step.

    :param segments: ``Segment`` records or an ``(N, 4)`` array of ``(trajectory, start, end, skill)``
    :param frames: ``frames(trajectory, steps) -> (len(steps), H, W, 3)`` (see :func:`dataset_frame_source`)
    :param path: output ``.png``
    :param per_skill: segments drawn per skill (fewer when a skill has fewer)
    :param n_frames: frames per segment
    :param n_skills: K (inferred from the segments when ``None``)
    :param seed: seed of the segment sample
    :param title: figure title
    """
    records = segments_to_array(segments)
    if len(records) == 0:
        raise ValueError("No segments to show: the extraction found none")
    if per_skill < 1 or n_frames < 1:
        raise ValueError(f"per_skill and n_frames must be >= 1, got {per_skill} and {n_frames}")
    k = _n_skills(n_skills, records[:, 3])
    colors = skill_colors(k)
    rng = np.random.default_rng(seed)
    rows: list[np.ndarray] = []
    for skill in range(k):
        ids = np.flatnonzero(records[:, 3] == skill)
        rows.extend(records[np.sort(rng.choice(ids, size=min(per_skill, len(ids)), replace=False))])

    fig = Figure(figsize=(1.1 * n_frames + 1.0, 1.15 * len(rows) + 0.5), layout="constrained")
    grid = fig.subplots(len(rows), n_frames, squeeze=False)
    for r, (traj, start, end, skill) in enumerate(rows):
        steps = np.unique(np.linspace(start, end - 1, n_frames).round().astype(np.int64))
        images = frames(int(traj), steps)
        if len(images) != len(steps):
            raise ValueError(f"The frame source returned {len(images)} frames for {len(steps)} steps")
        for c in range(n_frames):
            ax = grid[r, c]
            ax.set_xticks([])
            ax.set_yticks([])
            if c < len(steps):
                ax.imshow(_as_rgb_uint8(images[c]))
                ax.set_xlabel(f"t={int(steps[c])}", fontsize=7, labelpad=1)
                for spine in ax.spines.values():
                    spine.set_edgecolor(colors[skill])
                    spine.set_linewidth(2.5)
            else:
                ax.axis("off")
        grid[r, 0].set_ylabel(f"skill {skill}\ntraj {traj}\n[{start}, {end})", fontsize=7, rotation=0,
                              ha="right", va="center", labelpad=4)
    fig.suptitle(title or f"Skill filmstrips: {per_skill} random segments per skill, first to last step", fontsize=10)
    return _save(fig, path, dpi=90)


# --------------------------------------------------------------------------------------------------------------
# learning curves
# --------------------------------------------------------------------------------------------------------------


class LearningCurve:
    """Episode returns of one run against environment steps.

    :param steps: ``(N,)`` environment steps at the end of each episode (training) or evaluation point
    :param returns: ``(N,)`` episode return (training) or mean evaluation return
    :param source: where the numbers came from (``'monitor'``, ``'evaluations'`` or ``'tensorboard'``)
    :param spread: optional ``(N,)`` standard deviation (evaluations)
    """

    def __init__(self, steps: np.ndarray, returns: np.ndarray, source: str, spread: np.ndarray | None = None) -> None:
        self.steps = np.asarray(steps, dtype=np.float64)
        self.returns = np.asarray(returns, dtype=np.float64)
        self.source = source
        self.spread = None if spread is None else np.asarray(spread, dtype=np.float64)

    def __len__(self) -> int:
        return len(self.steps)


def _read_monitor_csvs(files: Sequence[Path]) -> LearningCurve | None:
    """Merge ``Monitor`` files (one per env) by wall time; x = cumulative episode lengths (env steps)."""
    ends, returns, lengths = [], [], []
    for file in files:
        with open(file) as handle:
            header = handle.readline()
            if not header.startswith("#"):
                raise ValueError(f"{file} is not a Monitor CSV: its first line is not the '#{{...}}' header")
            t_start = float(json.loads(header[1:]).get("t_start", 0.0))
            columns = handle.readline().strip().split(",")
            if not {"r", "l", "t"} <= set(columns):
                raise ValueError(f"{file} lacks the Monitor columns r, l, t (has {columns})")
            data = np.genfromtxt(handle, delimiter=",", ndmin=2)
        if data.size == 0:
            continue
        col = {name: i for i, name in enumerate(columns)}
        returns.append(data[:, col["r"]])
        lengths.append(data[:, col["l"]])
        ends.append(t_start + data[:, col["t"]])
    if not returns:
        return None
    order = np.argsort(np.concatenate(ends), kind="stable")
    steps = np.cumsum(np.concatenate(lengths)[order])
    return LearningCurve(steps, np.concatenate(returns)[order], "monitor")


def _read_evaluations(file: Path) -> LearningCurve | None:
    with np.load(file, allow_pickle=False) as data:
        if "timesteps" not in data or "results" not in data:
            raise ValueError(f"{file} is not an EvalCallback evaluations.npz (needs 'timesteps' and 'results')")
        steps, results = data["timesteps"], np.asarray(data["results"], dtype=np.float64)
    if len(steps) == 0:
        return None
    results = results.reshape(len(steps), -1)
    return LearningCurve(steps, results.mean(axis=1), "evaluations", results.std(axis=1))


def _read_tensorboard(folder: Path, tag: str) -> LearningCurve | None:
    files = sorted(folder.rglob("events.out.tfevents.*"))
    if not files:
        return None
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    steps: list[float] = []
    values: list[float] = []
    for file in files:
        accumulator = EventAccumulator(str(file), size_guidance={"scalars": 0})
        accumulator.Reload()
        if tag in accumulator.Tags().get("scalars", []):
            for event in accumulator.Scalars(tag):
                steps.append(event.step)
                values.append(event.value)
    if not steps:
        return None
    order = np.argsort(steps, kind="stable")
    return LearningCurve(np.asarray(steps)[order], np.asarray(values)[order], "tensorboard")


def load_learning_curve(run: str | os.PathLike, source: str = "auto", tag: str = "rollout/ep_rew_mean") -> LearningCurve:
    """Read a run folder's returns.

    ``source='auto'`` takes the first that exists of: ``Monitor`` CSVs (``*monitor.csv``; every training episode,
    x = cumulative episode lengths, i.e. environment steps when ``Monitor`` wraps the low-level env as rl-zoo3 and
    ``make_vec_env`` do), ``evaluations.npz`` (``EvalCallback``: mean and std of the evaluation returns at
    ``num_timesteps``), tensorboard events (``tag`` against the logged step).

    :param run: a run folder (searched recursively), or one monitor / evaluations / event file
    :param source: ``'auto'``, ``'monitor'``, ``'evaluations'`` or ``'tensorboard'``
    :param tag: the tensorboard scalar to read
    :raises FileNotFoundError: when the folder holds no log of the requested kind
    """
    folder = Path(run)
    if not folder.exists():
        raise FileNotFoundError(f"No run folder or log file at {folder}")
    if source not in ("auto", "monitor", "evaluations", "tensorboard"):
        raise ValueError(f"source must be 'auto', 'monitor', 'evaluations' or 'tensorboard', got {source!r}")
    if folder.is_file():
        name = folder.name
        if name.endswith("monitor.csv"):
            curve = _read_monitor_csvs([folder])
        elif name.endswith(".npz"):
            curve = _read_evaluations(folder)
        elif name.startswith("events.out.tfevents"):
            curve = _read_tensorboard(folder.parent, tag)
        else:
            raise ValueError(f"{folder} is neither a Monitor CSV, an evaluations.npz nor a tensorboard event file")
        if curve is None:
            raise FileNotFoundError(f"{folder} holds no finished episode yet")
        return curve
    readers: dict[str, Callable[[], LearningCurve | None]] = {
        "monitor": lambda: _read_monitor_csvs(sorted(folder.rglob("*monitor.csv"))),
        "evaluations": lambda: next(
            (c for c in (_read_evaluations(f) for f in sorted(folder.rglob("evaluations.npz"))) if c is not None), None
        ),
        "tensorboard": lambda: _read_tensorboard(folder, tag),
    }
    for name in readers if source == "auto" else [source]:
        curve = readers[name]()
        if curve is not None and len(curve):
            return curve
    wanted = "Monitor CSVs, evaluations.npz or tensorboard events" if source == "auto" else source + " logs"
    raise FileNotFoundError(
        f"No {wanted} with finished episodes under {folder}. Train with a Monitor-wrapped env "
        "(rl-zoo3 and make_vec_env add one), an EvalCallback, or tensorboard_log=..."
    )


def _rolling_mean(values: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or len(values) < 2:
        return values
    window = min(window, len(values))
    cumulative = np.cumsum(np.insert(values, 0, 0.0))
    out = np.empty_like(values)
    out[window - 1 :] = (cumulative[window:] - cumulative[:-window]) / window
    out[: window - 1] = cumulative[1:window] / np.arange(1, window)  # growing window at the start
    return out


def plot_learning_curve(
    runs: Mapping[str, str | os.PathLike | LearningCurve] | Sequence[str | os.PathLike] | str | os.PathLike,
    path: str | os.PathLike,
    window: int = 10,
    source: str = "auto",
    title: str | None = None,
) -> Path:
    """Episode return vs environment steps for one or more runs on shared axes.

    Training episodes from ``Monitor`` logs are drawn as faint points with a rolling mean over ``window`` episodes;
    evaluation curves as mean +- std bands; tensorboard curves as lines.

    :param runs: a run folder, a list of them, or ``{label: folder or LearningCurve}``
    :param path: output ``.png``
    :param window: episodes in the rolling mean of monitor curves
    :param source: passed to :func:`load_learning_curve`
    :param title: figure title
    """
    if isinstance(runs, (str, os.PathLike)):
        runs = [runs]
    items = list(runs.items()) if isinstance(runs, Mapping) else [(Path(r).name or str(r), r) for r in runs]
    if not items:
        raise ValueError("No runs to plot")
    fig = Figure(figsize=(7.0, 4.4))
    ax = fig.add_subplot()
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    for i, (label, run) in enumerate(items):
        curve = run if isinstance(run, LearningCurve) else load_learning_curve(run, source)
        color = cmap(i % 10)
        if curve.source == "monitor":
            ax.scatter(curve.steps, curve.returns, s=10, color=color, alpha=0.4, linewidths=0)
            ax.plot(curve.steps, _rolling_mean(curve.returns, window), color=color, linewidth=2,
                    label=f"{label} (training episodes, mean of {min(window, len(curve))})")
        elif curve.source == "evaluations":
            ax.plot(curve.steps, curve.returns, color=color, marker="o", markersize=3, linewidth=2,
                    label=f"{label} (evaluation)")
            if curve.spread is not None:
                ax.fill_between(curve.steps, curve.returns - curve.spread, curve.returns + curve.spread,
                                color=color, alpha=0.2)
        else:
            ax.plot(curve.steps, curve.returns, color=color, linewidth=2, label=f"{label} (tensorboard)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "Learning curve", fontsize=10)
    return _save(fig, path)
