"""On-disk form of a skill extraction (the output folder of ``sb3-extract extract``)::

    extraction.json     metadata: format, dataset spec and kept trajectory indices, embedder, cluster config
    segments.csv        one row per segment: trajectory,start,end,skill (end exclusive; trajectory indices of
                        the dataset after bad trajectories were skipped, see ``kept_trajectories``)
    labels.npz          smoothed per-step labels: ``labels`` (all steps concatenated) and ``lengths``
    clustering.npz/json the fitted clustering model (:meth:`SkillClusterer.save`); absent for an extraction from
                        given labels (:mod:`sb3_extract.offline.labelled`)
    stats.json          extraction statistics (segments per skill, length histograms, silhouette, timings)

The folder is written under a temporary name and renamed into place, so an existing extraction is replaced only
by a complete new one (and only with ``overwrite=True``).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from sb3_extract.atomic import atomic_folder
from sb3_extract.offline.checkpoints import jsonable
from sb3_extract.offline.cluster import ExtractionResult, Segment, SkillClusterer

EXTRACTION_FORMAT = "sb3-extract-extraction"
EXTRACTION_VERSION = 1

__all__ = ["load_extraction", "read_segments_csv", "save_extraction", "write_segments_csv"]


def write_segments_csv(path: Path, segments: list[Segment]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["trajectory", "start", "end", "skill"])
        writer.writerows((s.trajectory, s.start, s.end, s.skill) for s in segments)


def read_segments_csv(path: Path) -> list[Segment]:
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header != ["trajectory", "start", "end", "skill"]:
            raise ValueError(f"{path} is not a segments file: expected the header trajectory,start,end,skill, got {header}")
        try:
            return [Segment(*(int(v) for v in row)) for row in reader if row]
        except (TypeError, ValueError) as error:
            raise ValueError(f"{path} has a malformed row: {error}") from error


def save_extraction(result: ExtractionResult, folder: str | Path, metadata: dict[str, Any], overwrite: bool = False) -> Path:
    """Write an extraction folder atomically (see the module docstring) and return its path."""
    with atomic_folder(folder, overwrite) as tmp:
        write_segments_csv(tmp / "segments.csv", result.segments)
        lengths = np.array([len(lab) for lab in result.labels], dtype=np.int64)
        flat = np.concatenate(result.labels).astype(np.int64) if result.labels else np.zeros(0, dtype=np.int64)
        with open(tmp / "labels.npz", "wb") as handle:
            np.savez(handle, labels=flat, lengths=lengths)
        if result.clusterer is not None:  # an extraction from given labels has none
            result.clusterer.save(tmp / "clustering.npz")
        (tmp / "stats.json").write_text(json.dumps(jsonable(result.stats), indent=2, sort_keys=True))
        meta = {"format": EXTRACTION_FORMAT, "format_version": EXTRACTION_VERSION, **jsonable(metadata)}
        (tmp / "extraction.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
    return Path(folder)


def load_extraction(folder: str | Path) -> tuple[ExtractionResult, dict[str, Any]]:
    """Read an extraction folder: the :class:`ExtractionResult` and its metadata."""
    folder = Path(folder)
    if not (folder / "extraction.json").is_file():
        raise FileNotFoundError(
            f"No extraction at {folder} (expected {folder / 'extraction.json'}); run `sb3-extract extract` first."
        )
    meta = json.loads((folder / "extraction.json").read_text())
    if meta.get("format") != EXTRACTION_FORMAT or int(meta.get("format_version", 0)) > EXTRACTION_VERSION:
        raise ValueError(
            f"{folder / 'extraction.json'} is not a readable sb3-extract extraction (format {meta.get('format')!r})"
        )
    segments = read_segments_csv(folder / "segments.csv")
    with np.load(folder / "labels.npz", allow_pickle=False) as data:
        flat, lengths = data["labels"], data["lengths"]
    labels = np.split(flat, np.cumsum(lengths)[:-1]) if len(lengths) else []
    clusterer = SkillClusterer.load(folder / "clustering.npz") if (folder / "clustering.npz").exists() else None
    stats = json.loads((folder / "stats.json").read_text())
    return ExtractionResult(labels=labels, segments=segments, clusterer=clusterer, stats=stats), meta
