"""Subcommands of the ``sb3-extract`` console script.

Each subcommand is a module exposing ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
To add one (e.g. ``demo`` or ``report``), write ``sb3_extract/commands/<name>.py`` and list it in
:data:`COMMAND_MODULES`; :func:`sb3_extract.cli.main` picks it up. Modules are imported only when the parser
is built, and a module that fails to import (a missing optional extra) is listed with its error instead of
breaking the other commands.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType

COMMAND_MODULES: list[str] = [
    "sb3_extract.commands.extract",
    "sb3_extract.commands.pretrain",
    "sb3_extract.commands.finetune",
    "sb3_extract.commands.inspect",
    "sb3_extract.commands.demo",
    "sb3_extract.commands.report",
]
"""Modules implementing subcommands, in the order ``--help`` lists them."""


@dataclass(frozen=True)
class Command:
    name: str
    help: str
    add_arguments: Callable
    run: Callable


def load_commands(modules: list[str] | None = None) -> tuple[dict[str, Command], dict[str, str]]:
    """Import the command modules: (commands by name, import errors by module)."""
    commands: dict[str, Command] = {}
    errors: dict[str, str] = {}
    for module_name in modules or COMMAND_MODULES:
        try:
            module: ModuleType = importlib.import_module(module_name)
        except ImportError as error:
            errors[module_name] = str(error)
            continue
        commands[module.NAME] = Command(module.NAME, module.HELP, module.add_arguments, module.run)
    return commands, errors
