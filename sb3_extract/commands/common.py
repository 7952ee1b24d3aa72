"""Helpers shared by the subcommands (dataset loading lives in :mod:`sb3_extract.offline.extract`)."""

from __future__ import annotations

import argparse


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        metavar="FILE.yaml",
        default=None,
        help="YAML file of options (keys are the option names below; unknown keys raise)",
    )
