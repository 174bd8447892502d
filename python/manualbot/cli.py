"""The ``manualbot`` command line: one subcommand module per stage in ``manualbot.commands``."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from manualbot import __version__
from manualbot.errors import ManualbotError

# Each module defines ``register(subparsers)``, adding its subcommands with ``set_defaults(run=...)``
# where ``run(args) -> int`` is the exit code.
COMMAND_MODULES: tuple[str, ...] = (
    "manualbot.commands.dmp",
    "manualbot.commands.instructions",
    "manualbot.commands.ik",
    "manualbot.commands.perceive",
    "manualbot.commands.execute",
    "manualbot.commands.tracking",
    "manualbot.commands.recognition",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="manualbot",
        description="Learn household tasks from an instruction manual and a human demonstration.",
    )
    parser.add_argument("--version", action="version", version=f"manualbot {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help()
        return 2
    try:
        return int(args.run(args))
    except ManualbotError as err:
        print(f"manualbot {args.command}: error: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    except FileNotFoundError as err:
        print(f"manualbot {args.command}: error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
