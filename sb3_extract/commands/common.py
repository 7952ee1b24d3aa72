"""Helpers shared by the subcommands: the default dataset and the ``--config`` flag (dataset loading itself is
:func:`sb3_extract.offline.extract.open_dataset`)."""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

NO_DATASET_HINT = (
    "pass --dataset PATH (a .npz or .hdf5 file, or a local Minari dataset id/folder); the default scripted kitchen dataset"
)


def default_dataset_spec() -> str:
    """Path of the scripted kitchen dataset of :mod:`sb3_extract.envs.kitchen_data`, if it is installed and generated.

    :raises FileNotFoundError: telling the user to pass ``--dataset`` when it is not available
    """
    try:
        kitchen_data = importlib.import_module("sb3_extract.envs.kitchen_data")
    except ImportError as error:
        raise FileNotFoundError(f"No dataset given: {NO_DATASET_HINT} is unavailable ({error}).") from error
    path = Path(kitchen_data.default_dataset_path())
    if not path.exists():
        raise FileNotFoundError(
            f"No dataset given and the default scripted kitchen dataset {path} has not been generated: "
            f"{NO_DATASET_HINT.split(';')[0]}, or generate it with "
            f"`python -m sb3_extract.envs.kitchen_data --out {path}` (or `sb3-extract demo`)."
        )
    return str(path)


def dataset_spec(spec: str | None) -> str:
    """``spec``, or the default scripted kitchen dataset when it is None (see :func:`default_dataset_spec`)."""
    return spec or default_dataset_spec()


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        metavar="FILE.yaml",
        default=None,
        help="YAML file of options (keys are the option names below; unknown keys raise)",
    )
