"""``sb3-extract report``: the paper's figures as PNG files from an extraction, a library and/or RL runs.

Each path given is recognised by what it holds:

* an **extraction** folder (``extraction.json``, written by ``sb3-extract extract``): ``pca.png`` (embedding
  differences of 100 random trajectories, coloured by skill), ``skill_lengths.png`` (histogram + box plot) and
  ``filmstrips.png`` (a few random segments per skill, when the dataset has images or simulator states);
* a **skill library** (``library.json``): ``library_lengths.png`` from the extraction statistics it carries;
* a **run** folder (``Monitor`` CSVs, ``evaluations.npz`` or tensorboard events with ``rollout/ep_rew_mean``; an
  rl-zoo3 log folder or the demo's ``rl/``): ``learning_curve.png``, all runs on shared axes;
* any other folder (e.g. ``runs/demo``) is searched for the above two levels down.

Example::

    sb3-extract report runs/demo                       # writes runs/demo/report/*.png
    sb3-extract report runs/skills logs/prior_sac/sb3_extract-KitchenMKBL-v0_1 logs/sac/sb3_extract-KitchenMKBL-v0_1 --out figs
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

NAME = "report"
HELP = "Plot skills and learning curves (PCA of embeddings, skill lengths, filmstrips, returns) as PNG files."

logger = logging.getLogger(__name__)

_LOG_PATTERNS = ("*monitor.csv", "evaluations.npz", "events.out.tfevents.*")


@dataclass
class Artifacts:
    """What a report is made from."""

    extractions: list[Path] = field(default_factory=list)
    libraries: list[Path] = field(default_factory=list)
    runs: list[Path] = field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.extractions or self.libraries or self.runs)


def _has_logs(folder: Path, recursive: bool) -> bool:
    search = folder.rglob if recursive else folder.glob
    return any(next(iter(search(pattern)), None) is not None for pattern in _LOG_PATTERNS)


def find_artifacts(paths: list[str | Path], depth: int = 2) -> Artifacts:
    """Sort folders into extractions, libraries and runs (see the module docstring).

    :raises FileNotFoundError: for a path that does not exist
    """
    found = Artifacts()

    def visit(folder: Path, level: int, explicit: bool) -> None:
        if (folder / "extraction.json").is_file():
            found.extractions.append(folder)
        elif (folder / "library.json").is_file():
            found.libraries.append(folder)
        elif _has_logs(folder, recursive=False):
            found.runs.append(folder)
        else:
            before = (len(found.extractions), len(found.libraries), len(found.runs))
            if level < depth:
                for child in sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")):
                    visit(child, level + 1, explicit=False)
            nothing_below = before == (len(found.extractions), len(found.libraries), len(found.runs))
            if explicit and nothing_below and _has_logs(folder, recursive=True):
                found.runs.append(folder)  # logs deeper than `depth`: the folder is one run

    for path in paths:
        folder = Path(path).expanduser()
        if not folder.exists():
            raise FileNotFoundError(f"{folder} does not exist")
        if folder.is_file():
            folder = folder.parent
        visit(folder, 0, explicit=True)
    return found


def open_extraction_dataset(meta: dict[str, Any], dataset: str | None = None, folder: str | Path | None = None) -> Any:
    """The trajectories an extraction labelled, in its order: the dataset it recorded (``sb3-extract extract`` writes
    ``{"spec", "kwargs"}``, the demo a plain path), less the trajectories it skipped (``kept_trajectories``).

    :param meta: the extraction's metadata (``extraction.json``)
    :param dataset: a dataset spec to use instead of the recorded one (e.g. after moving the file)
    :param folder: the extraction folder: a recorded relative path that does not exist from here is also looked
        for beside the folder's parents (it was relative to wherever the extraction ran)
    :raises FileNotFoundError: when no dataset is recorded or it cannot be found
    """
    from sb3_extract.offline.datasets import load_dataset

    info = meta.get("dataset")
    recorded, kwargs = (info.get("spec"), info.get("kwargs") or {}) if isinstance(info, dict) else (info, {})
    spec = dataset or recorded
    if not spec:
        raise FileNotFoundError("The extraction records no dataset: pass --dataset")
    path = Path(str(spec))
    if dataset is None and folder is not None and not path.is_absolute() and not path.exists():
        spec = next((str(p / path) for p in Path(folder).resolve().parents if (p / path).exists()), spec)
    loaded = load_dataset(str(spec), **kwargs)
    kept = meta.get("kept_trajectories")
    return loaded.subset(kept) if kept is not None else loaded


def extraction_embedder(meta: dict[str, Any]) -> Any:
    """The embedder an extraction recorded (``{"name", "kwargs"}`` in ``extraction.json``)."""
    from sb3_extract.offline.embed import make_embedder

    info = meta.get("embedder") or {}
    name = info.get("name") if isinstance(info, dict) else info
    if not name:
        raise ValueError("The extraction records no embedder")
    return make_embedder(str(name), **((info.get("kwargs") if isinstance(info, dict) else None) or {}))


def _sample_embeddings(dataset: Any, meta: dict[str, Any], indices: np.ndarray) -> list[np.ndarray]:
    """Embed only the sampled trajectories (the extraction's embedder, no cache writes)."""
    from sb3_extract.offline.embed import embed_dataset

    return embed_dataset(dataset.subset([int(i) for i in indices]), extraction_embedder(meta), cache_dir=None,
                         progress=False)


def report_extraction(folder: Path, out: Path, options: argparse.Namespace, notes: list[str]) -> dict[str, Path]:
    """PCA, skill lengths and filmstrips of one extraction folder."""
    from sb3_extract import viz
    from sb3_extract.offline.extraction_io import load_extraction

    result, meta = load_extraction(folder)
    n_skills = result.n_skills
    written = {"skill_lengths": viz.plot_skill_lengths(result.segments, out / "skill_lengths.png", n_skills,
                                                        title=f"Skill lengths ({folder})")}
    need_data = options.pca or options.filmstrips
    try:
        dataset = open_extraction_dataset(meta, options.dataset, folder) if need_data else None
    except (FileNotFoundError, ValueError) as error:
        notes.append(f"pca/filmstrips skipped: cannot open the extraction's dataset ({error})")
        return written
    if dataset is not None and len(dataset) != len(result.labels):
        raise ValueError(f"The dataset has {len(dataset)} trajectories but the extraction {folder} labelled "
                         f"{len(result.labels)}: pass the dataset it was made from (--dataset)")
    if options.pca and result.clusterer is None:
        notes.append("pca skipped: the extraction's skills come from given labels, not from clustered embeddings")
    elif options.pca:
        rng = np.random.default_rng(options.seed)
        chosen = np.sort(rng.choice(len(result.labels), size=min(options.n_trajectories, len(result.labels)), replace=False))
        try:
            embeddings = _sample_embeddings(dataset, meta, chosen)
        except (FileNotFoundError, ValueError, ImportError) as error:
            notes.append(f"pca skipped: cannot re-embed the trajectories ({error})")
        else:
            written["pca"] = viz.plot_embedding_pca(
                embeddings, [result.labels[i] for i in chosen], out / "pca.png", n_trajectories=len(chosen),
                n_skills=n_skills, centres=result.clusterer.centres, diff=result.clusterer.config.diff, seed=options.seed,
                features_of=result.clusterer.features,
            )
    if options.filmstrips and dataset is not None:
        has_frames = all(t.images is not None or t.states is not None for t in dataset)
        if not has_frames:
            notes.append("filmstrips skipped: the dataset has neither images nor simulator states")
        else:
            try:
                written["filmstrips"] = viz.plot_filmstrips(
                    result.segments, viz.dataset_frame_source(dataset), out / "filmstrips.png",
                    per_skill=options.per_skill, n_frames=options.frames, n_skills=n_skills, seed=options.seed,
                )
            except ImportError as error:
                notes.append(f"filmstrips skipped: cannot render the recorded states ({error})")
    return written


def report_library(folder: Path, out: Path, notes: list[str]) -> dict[str, Path]:
    from sb3_extract import viz

    meta = json.loads((folder / "library.json").read_text())
    stats = (meta.get("stats") or {}).get("extraction") or {}
    if not stats.get("length_histogram"):
        notes.append(f"{folder}: the library carries no extraction statistics; nothing to plot from it")
        return {}
    return {"library_lengths": viz.plot_length_summary(stats, out / "library_lengths.png",
                                                        title=f"Skill lengths of library {folder}")}


def build_report(
    paths: list[str | Path],
    out: str | Path | None = None,
    dataset: str | None = None,
    n_trajectories: int = 100,
    per_skill: int = 3,
    frames: int = 6,
    window: int = 10,
    seed: int = 0,
    pca: bool = True,
    filmstrips: bool = True,
) -> tuple[dict[str, Path], list[str]]:
    """Write the report's PNG files; returns ``({name: path}, notes on what was skipped and why)``.

    :param paths: extraction / library / run folders, or folders holding them (see the module docstring)
    :param out: output folder (default ``<first path>/report``)
    :param dataset: dataset to use instead of the one the extraction recorded (for PCA and filmstrips)
    :param n_trajectories: trajectories in the PCA plot
    :param per_skill: segments per skill in the filmstrips
    :param frames: frames per filmstrip row
    :param window: episodes in the learning curve's rolling mean
    :param seed: seed of every random sample
    :param pca: draw the PCA plot (re-embeds ``n_trajectories`` trajectories with the extraction's embedder)
    :param filmstrips: draw the filmstrips
    """
    from sb3_extract import viz

    if not paths:
        raise ValueError("Give at least one folder: an extraction, a skill library or a run")
    found = find_artifacts(list(paths))
    if not found:
        raise FileNotFoundError(
            f"Nothing to plot in {', '.join(map(str, paths))}: no extraction (extraction.json), skill library "
            "(library.json) or run logs (*monitor.csv, evaluations.npz, tensorboard events)"
        )
    target = Path(out).expanduser() if out is not None else Path(paths[0]).expanduser() / "report"
    options = argparse.Namespace(dataset=dataset, n_trajectories=n_trajectories, per_skill=per_skill, frames=frames,
                                 seed=seed, pca=pca, filmstrips=filmstrips)
    written: dict[str, Path] = {}
    notes: list[str] = []
    # several extractions or libraries: one subfolder (and name suffix) each
    for kind, folders in (("extraction", found.extractions), ("library", found.libraries)):
        multiple = len(folders) > 1
        for i, folder in enumerate(folders):
            sub = target / folder.name if multiple else target
            if kind == "extraction":
                plots = report_extraction(folder, sub, options, notes)
            else:
                plots = report_library(folder, sub, notes)
            written.update({f"{name}{i if multiple else ''}": path for name, path in plots.items()})
    curves: dict[str, Any] = {}
    for folder in found.runs:
        try:
            curve = viz.load_learning_curve(folder)
        except (FileNotFoundError, ValueError) as error:
            notes.append(f"{folder}: no learning curve ({error})")
            continue
        label = folder.name if folder.name not in curves else str(folder)
        curves[label] = curve
    if curves:
        written["learning_curve"] = viz.plot_learning_curve(curves, target / "learning_curve.png", window=window)
    if not written:
        raise ValueError("No plot could be made: " + "; ".join(notes))
    return written, notes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("paths", nargs="+", metavar="PATH",
                        help="extraction, library or run folders, or a folder holding them (e.g. runs/demo)")
    parser.add_argument("--out", default=None, help="output folder for the PNG files (default: <first PATH>/report)")
    parser.add_argument("--dataset", default=None, help="dataset to use instead of the one the extraction recorded")
    parser.add_argument("--n-trajectories", type=int, default=100, help="trajectories in the PCA plot (default: 100)")
    parser.add_argument("--per-skill", type=int, default=3, help="filmstrip segments per skill (default: 3)")
    parser.add_argument("--frames", type=int, default=6, help="frames per filmstrip segment (default: 6)")
    parser.add_argument("--window", type=int, default=10, help="episodes in the learning curve's rolling mean (default: 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random samples (default: 0)")
    parser.add_argument("--pca", action=argparse.BooleanOptionalAction, default=True,
                        help="draw the PCA plot (re-embeds --n-trajectories trajectories)")
    parser.add_argument("--filmstrips", action=argparse.BooleanOptionalAction, default=True, help="draw the filmstrips")


def run(args: argparse.Namespace) -> int:
    for name in ("n_trajectories", "per_skill", "frames", "window"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    written, notes = build_report(
        args.paths, args.out, args.dataset, args.n_trajectories, args.per_skill, args.frames, args.window, args.seed,
        args.pca, args.filmstrips,
    )
    for note in notes:
        print(f"note: {note}")
    for name, path in written.items():
        print(f"{name}: {path}")
    return 0
