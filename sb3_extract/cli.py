"""The ``sb3-extract`` console script: ``extract``, ``pretrain``, ``finetune``, ``inspect`` (and more, see
:mod:`sb3_extract.commands`).

Typical use::

    sb3-extract extract --dataset data/kitchen.npz --embedder r3m --embedder-kwargs '{checkpoint: r3m.pt}' --out runs/skills
    sb3-extract pretrain --extraction runs/skills --out runs/pretrain        # writes runs/pretrain/library
    sb3-extract pretrain --extraction runs/skills --out runs/pretrain --resume   # after an interruption
    sb3-extract finetune --library runs/pretrain/library --dataset target.npz --out runs/finetune
    sb3-extract inspect runs/pretrain/library

Every option can also come from ``--config file.yaml`` (keys are the option names; unknown keys raise).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from sb3_extract._notices import quiet_entry_point
from sb3_extract.commands import load_commands


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sb3-extract",
        description="EXTRACT skills for Stable-Baselines3: extract skills from offline data, pretrain and fine-tune them.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="debug log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    commands, errors = load_commands()
    for command in commands.values():
        command_parser = sub.add_parser(command.name, help=command.help, description=command.help)
        command.add_arguments(command_parser)
        command_parser.set_defaults(_run=command.run)
    for module, error in errors.items():
        name = module.rsplit(".", 1)[-1]
        broken = sub.add_parser(name, help=f"(unavailable: {error})")
        broken.set_defaults(_run=None, _error=f"`sb3-extract {name}` is unavailable: {error}")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (0 success, 2 bad input or usage)."""
    quiet_entry_point()
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose == 0 else logging.DEBUG, format="%(levelname)s %(name)s: %(message)s"
    )
    if args.command is None:
        parser.print_help()
        return 2
    if getattr(args, "_run", None) is None:
        print(f"error: {args._error}", file=sys.stderr)
        return 2
    try:
        return int(args._run(args) or 0)
    except (ValueError, FileNotFoundError) as error:
        # bad input: one clear line, no traceback (use -v to see where it came from)
        logging.getLogger("sb3_extract").debug("command failed", exc_info=True)
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
