"""Training checkpoints and atomic output files for skill-model training.

A checkpoint ``<out_dir>/checkpoints/epoch_00012.pt`` holds the model and optimizer state, the number of finished
epochs and gradient steps, the torch RNG state, the per-epoch history and a *fingerprint* of the data and
settings. It is written to a temporary name and renamed (a crash never leaves a half-written checkpoint under
its final name) and loads with ``torch.load(weights_only=True)``. Resuming refuses a checkpoint whose
fingerprint differs from the current run's (other data, model or optimisation settings), so an output
folder is never silently mixed between runs.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sb3_extract.atomic import atomic_write

logger = logging.getLogger(__name__)

__all__ = [
    "CHECKPOINT_DIR",
    "check_output_dir",
    "jsonable",
    "list_checkpoints",
    "load_latest_checkpoint",
    "run_fingerprint",
    "save_checkpoint",
    "write_json",
]

CHECKPOINT_FORMAT = "sb3-extract-train-checkpoint"
CHECKPOINT_DIR = "checkpoints"
_CHECKPOINT_RE = re.compile(r"^epoch_(\d+)\.pt$")
# settings added after runs were checkpointed, with their defaults: left out of the fingerprint at those values, so
# that a run checkpointed before they existed still resumes
_ADDED_AFTER_FINGERPRINTS: dict[str, Any] = {"decoder_obs_noise": 0.0}
# fields that may change between an interrupted run and its resumption
_RESUMABLE_FIELDS = {
    "epochs",
    "max_steps",
    "device",
    "num_workers",
    "progress_bar",
    "tensorboard",
    "checkpoint_interval",
    "keep_checkpoints",
    "log_interval",
}


# ------------------------------------------------------------------------------------------------ JSON
def write_json(path: Path, data: Any) -> None:
    """Write JSON to ``path`` atomically (temporary file, then rename)."""
    text = json.dumps(jsonable(data), indent=2, sort_keys=True).encode()
    atomic_write(path, lambda handle: handle.write(text))


def jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays (nested in dicts/lists) into plain JSON data."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


# ------------------------------------------------------------------------------------------------ checkpoints
def list_checkpoints(out_dir: str | os.PathLike) -> list[Path]:
    """Checkpoints in ``<out_dir>/checkpoints``, oldest first."""
    folder = Path(out_dir) / CHECKPOINT_DIR
    if not folder.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := _CHECKPOINT_RE.match(p.name))]
    return [p for _, p in sorted(found)]


def save_checkpoint(out_dir: Path, state: dict[str, Any], keep: int) -> Path:
    path = out_dir / CHECKPOINT_DIR / f"epoch_{state['epoch']:05d}.pt"
    atomic_write(path, lambda handle: th.save(state, handle))
    for old in list_checkpoints(out_dir)[:-keep]:
        old.unlink(missing_ok=True)
    return path


def load_latest_checkpoint(out_dir: Path, fingerprint: str) -> dict[str, Any] | None:
    for path in reversed(list_checkpoints(out_dir)):
        try:
            state = th.load(path, map_location="cpu", weights_only=True)
        except Exception as error:  # a checkpoint that cannot be read is skipped for the one before it
            logger.warning("Cannot read checkpoint %s (%s); trying an older one.", path, error)
            continue
        if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
            logger.warning("%s is not an sb3-extract training checkpoint; skipped.", path)
            continue
        if state.get("fingerprint") != fingerprint:
            raise ValueError(
                f"Checkpoint {path} was written for different data or settings than this run (fingerprint mismatch). "
                "Resume with the same dataset, segments and configuration, or use a new output folder."
            )
        logger.info("Resuming from %s (epoch %d, step %d)", path, state["epoch"], state["step"])
        return state
    return None


def without_defaults(data: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
    """``data`` less the keys of ``defaults`` whose value equals their default there (settings added later stay out
    of stored forms, keys and fingerprints until they are set)."""
    return {k: v for k, v in data.items() if k not in defaults or v != defaults[k]}


def run_fingerprint(segments: np.ndarray, model_config: Any, config: Any, extra: Any = None) -> str:
    """Hash of everything a resumed run must share with the interrupted one (data, model, optimisation)."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(segments, dtype=np.int64).tobytes())
    train = {k: v for k, v in config.to_dict().items() if k not in _RESUMABLE_FIELDS}
    model = without_defaults(model_config.to_dict(), _ADDED_AFTER_FINGERPRINTS)
    payload = {"model": model, "train": train, "extra": jsonable(extra)}
    digest.update(json.dumps(payload, sort_keys=True, default=str).encode())
    return digest.hexdigest()


def check_output_dir(out_dir: str | os.PathLike, resume: bool) -> Path:
    """Refuse to mix a new run into a folder holding another run's checkpoints (earlier outputs stay intact)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"Output path {out} exists and is not a folder")
    if not resume and list_checkpoints(out):
        raise ValueError(
            f"{out} already holds training checkpoints. Pass resume=True (--resume) to continue that run, "
            "or choose a new output folder."
        )
    return out
