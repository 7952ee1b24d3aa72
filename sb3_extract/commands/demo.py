"""``sb3-extract demo``: the whole method on the scripted kitchen world (see :mod:`sb3_extract.demo`)."""

from __future__ import annotations

import argparse
import dataclasses

from sb3_extract.commands.common import add_config_argument
from sb3_extract.commands.config import add_dataclass_arguments, load_yaml_config
from sb3_extract.demo import DEFAULT_OUT, FULL_DEMO, DemoConfig, run_demo

NAME = "demo"
HELP = "run the whole method (data, skills, library, PriorSAC) on the scripted kitchen world"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default=DEFAULT_OUT,
                        help=f"output folder (default: {DEFAULT_OUT}); the library is OUT/library")
    parser.add_argument("--full", action="store_true",
                        help="the paper's sizes (600 episodes, 3M env steps) instead of ~10 min")
    parser.add_argument("--force", action="store_true", help="retrain the library and the policy even if they exist")
    add_config_argument(parser)
    add_dataclass_arguments(parser, DemoConfig)


def run(args: argparse.Namespace) -> int:
    base = FULL_DEMO if args.full else DemoConfig()
    names = {field.name for field in dataclasses.fields(DemoConfig)}
    values = load_yaml_config(args.config)
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"Unknown demo config keys {unknown}; valid keys are {sorted(names)}")
    values.update({key: value for key, value in vars(args).items() if key in names})
    summary = run_demo(args.out, dataclasses.replace(base, **values), force=args.force)
    return 0 if summary["return_after"]["mean"] >= 0 else 1
