"""Settings of the kitchen benchmark harness: methods, the YAML config (``benchmarks/configs/kitchen.yaml``), budgets,
evaluation milestones and the hash that names cached artifacts and runs."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

METHODS = ("extract", "spirl", "sac", "bc_sac", "extract_cl", "spirl_cl", "oracle")
SKILL_METHODS = ("extract", "spirl", "extract_cl", "spirl_cl")
#: closed-loop variants: the base method's section with a closed-loop decoder (a section of their own overrides it)
CLOSED_LOOP = {"extract_cl": "extract", "spirl_cl": "spirl"}
TASK = "kitchen"
DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "kitchen.yaml"
#: the keys each config section may have (sub-dicts are checked by their own dataclasses / constructors)
SECTION_KEYS: dict[str, set[str]] = {
    "dataset": {"episodes", "seed", "workers", "max_steps"},
    "env": {"max_episode_steps", "gamma"},
    "extract": {"embedder", "cluster", "pretrain", "algo"},
    "spirl": {"horizon", "pretrain", "algo"},
    "sac": {"algo"},
    "bc_sac": {"bc", "algo"},
    "extract_cl": {"embedder", "cluster", "pretrain", "algo"},
    "spirl_cl": {"horizon", "pretrain", "algo"},
}

REPORT_STEPS = (100_000, 300_000, 1_000_000)
REPORT_RETURNS = (1.0, 2.0, 3.0)
STATE_FORMAT = "sb3-extract-bench-run/1"


def load_config(path: str | os.PathLike) -> dict[str, Any]:
    """Read the YAML settings; unknown sections or keys raise ``ValueError``."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No benchmark config at {path}; see {DEFAULT_CONFIG} for the format")
    config = yaml.safe_load(path.read_text()) or {}
    unknown = sorted(set(config) - set(SECTION_KEYS))
    if unknown:
        raise ValueError(f"{path}: unknown sections {unknown}; known: {sorted(SECTION_KEYS)}")
    for section, keys in SECTION_KEYS.items():
        config.setdefault(section, {})
        bad = sorted(set(config[section]) - keys)
        if bad:
            raise ValueError(f"{path}: unknown keys {bad} in section {section!r}; known: {sorted(keys)}")
    for variant, base in CLOSED_LOOP.items():
        if not config[variant]:
            section = json.loads(json.dumps(config[base]))  # a deep copy
            section["pretrain"] = {**section.get("pretrain", {}), "decoder": "closed_loop"}
            config[variant] = section
    config["dataset"] = {"episodes": 600, "seed": 0, "workers": 2, "max_steps": 450, **config["dataset"]}
    config["env"] = {"max_episode_steps": 280, "gamma": 0.99, **config["env"]}
    return config


def short_hash(obj: Any) -> str:
    """Stable 10-hex-digit hash of a JSON-serialisable object (cache keys, run identity)."""
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:10]


def parse_budgets(default: int, overrides: list[str], methods: list[str]) -> dict[str, int]:
    """``--env-steps N`` for every method, ``--budget method=N`` (repeatable) for some."""
    budgets = {m: int(default) for m in methods}
    for item in overrides:
        name, sep, value = item.partition("=")
        if not sep or name not in METHODS:
            raise ValueError(f"--budget takes METHOD=ENV_STEPS with METHOD in {METHODS}, got {item!r}")
        budgets[name] = int(value)
    if any(b <= 0 for b in budgets.values()):
        raise ValueError(f"env-step budgets must be positive, got {budgets}")
    return budgets


def milestones(budget: int, every: int) -> list[int]:
    """Evaluation points ``0, E, 2E, ...`` and the budget itself."""
    points = list(range(0, budget + 1, every))
    if points[-1] != budget:
        points.append(budget)
    return points
