"""Worlds: the kitchen target task, pixel observations, robosuite/LIBERO adapters, scripted experts and data generators.

The skill wrapper that runs a library in any of them is :class:`sb3_extract.wrapper.SkillEnvWrapper`.

The kitchen names are imported lazily: they need the ``kitchen`` extra (gymnasium-robotics, MuJoCo).
"""

from typing import Any

_LAZY = {
    "KitchenTaskEnv": "sb3_extract.envs.kitchen",
    "make_kitchen_env": "sb3_extract.envs.kitchen",
    "TARGET_TASKS": "sb3_extract.envs.kitchen",
    "ALL_SUBTASKS": "sb3_extract.envs.kitchen",
    "KitchenPixelObservation": "sb3_extract.envs.pixels",
    "render_states": "sb3_extract.envs.kitchen",
    "generate_kitchen_dataset": "sb3_extract.envs.kitchen_data",
    "load_kitchen_dataset": "sb3_extract.envs.kitchen_data",
    "default_dataset_path": "sb3_extract.envs.kitchen_data",
    "KitchenExpert": "sb3_extract.envs.experts",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sb3_extract.envs' has no attribute {name!r}")


__all__ = list(_LAZY)
