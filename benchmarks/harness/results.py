"""The results CSV of the harness (``<out>/<table>.csv``): one row per evaluation, appended under a lock by every
run and read back by the sweep (to skip finished milestones) and the report."""

from __future__ import annotations

import csv
import fcntl
import os
from pathlib import Path
from typing import Any

CSV_COLUMNS = [
    "method", "seed", "env_steps", "return", "return_stochastic", "return_std", "return_stochastic_std",
    "actual_env_steps", "train_wall_s", "train_env_steps_per_s", "eval_wall_s", "config",
]
#: ``<table>_final.csv`` (``run.py --final-episodes N``): one row per finished run, its last checkpoint evaluated with
#: ``episodes`` episodes per policy mode on starts of their own
FINAL_COLUMNS = [
    "method", "seed", "env_steps", "return", "return_stochastic", "return_std", "return_stochastic_std", "episodes",
    "eval_wall_s", "config",
]


def read_rows(path: Path) -> list[dict[str, str]]:
    """Rows of the results CSV (complete rows only: a line cut by a crash is ignored)."""
    if not path.exists():
        return []
    with open(path, newline="") as handle:
        reader = csv.DictReader(handle)
        if reader.fieldnames is None:
            return []
        missing = [c for c in CSV_COLUMNS[:4] if c not in reader.fieldnames]
        if missing:
            raise ValueError(f"{path} lacks the columns {missing}: it is not a results file of this harness")
        return [row for row in reader if all(row.get(c) not in (None, "") for c in CSV_COLUMNS[:4])]


def finished(path: Path, method: str, seed: int) -> set[int]:
    """Milestones already evaluated for ``(method, seed)``."""
    return {int(r["env_steps"]) for r in read_rows(path) if r["method"] == method and int(r["seed"]) == seed}


def final_path(csv_path: Path) -> Path:
    """The final evaluations' table beside a results table: ``<table>_final.csv``."""
    return csv_path.with_name(f"{csv_path.stem}_final.csv")


def finished_final(path: Path, method: str, seed: int, env_steps: int, episodes: int) -> bool:
    """Whether ``(method, seed)`` has a final evaluation at ``env_steps`` with ``episodes`` episodes per mode."""
    return any(r["method"] == method and int(r["seed"]) == seed and int(r["env_steps"]) == env_steps
               and int(r.get("episodes") or 0) == episodes for r in read_rows(path))


def append_row(path: Path, row: dict[str, Any], columns: list[str] = CSV_COLUMNS) -> None:
    """Append one row under an exclusive lock (two runs share the file); writes the header into a new file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        new = not path.exists() or path.stat().st_size == 0
        if not new:
            with open(path, "rb") as handle:  # a line cut by a crash must not swallow this row
                handle.seek(-1, os.SEEK_END)
                needs_newline = handle.read(1) != b"\n"
        with open(path, "a", newline="") as handle:
            if not new and needs_newline:
                handle.write("\n")
            writer = csv.DictWriter(handle, fieldnames=columns)
            if new:
                writer.writeheader()
            writer.writerow(row)
            handle.flush()
            os.fsync(handle.fileno())
