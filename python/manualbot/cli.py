"""The ``manualbot`` command line: one subcommand module per stage in ``manualbot.commands``.

Conventions (``manualbot.commands.common``): every error is one line on stderr and exit code 1
(2 for a usage error); a closed stdout (``manualbot ... --json | head``) ends quietly with 141 like
a program killed by SIGPIPE; ``-v``/``-q`` set the log level before or after the subcommand.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Iterator, Sequence

from manualbot import __version__
from manualbot.commands.common import ManualbotArgumentParser, add_verbosity, configure_logging, log
from manualbot.errors import ManualbotError

# Each module defines ``register(subparsers)``, adding its subcommands with ``set_defaults(run=...)``
# where ``run(args) -> int`` is the exit code.
COMMAND_MODULES: tuple[str, ...] = (
    "manualbot.commands.dmp",
    "manualbot.commands.instructions",
    "manualbot.commands.ik",
    "manualbot.commands.perceive",
    "manualbot.commands.model",
    "manualbot.commands.execute",
    "manualbot.commands.tracking",
    "manualbot.commands.recognition",
    "manualbot.commands.trajectory",
)

EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a writer whose reader went away


def build_parser() -> argparse.ArgumentParser:
    parser = ManualbotArgumentParser(
        prog="manualbot",
        description="Learn household tasks from an instruction manual and a human demonstration.",
    )
    parser.add_argument("--version", action="version", version=f"manualbot {__version__}")
    add_verbosity(parser, top_level=True)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    for sub in subcommand_parsers(parser):
        add_verbosity(sub, top_level=False)
    return parser


def subcommand_parsers(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """Every parser below ``parser`` (``db`` and ``db build`` alike), each once."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            seen: set[int] = set()
            for sub in action.choices.values():
                if id(sub) not in seen:
                    seen.add(id(sub))
                    yield sub
                    yield from subcommand_parsers(sub)


def one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return _main(argv)
    except BrokenPipeError:
        # The reader closed stdout (``| head``): say nothing, and keep the interpreter's final
        # flush quiet too.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(args.verbose, args.quiet)
    if not hasattr(args, "run"):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    prog = " ".join(["manualbot", args.command, *([args.db_command] if vars(args).get("db_command") else [])])
    try:
        code = int(args.run(args))
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        raise
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except ManualbotError as err:
        log.debug("traceback", exc_info=True)
        print(f"{prog}: error: {type(err).__name__}: {one_line(err)}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as err:
        log.debug("traceback", exc_info=True)
        where = f"{err.filename}: " if err.filename else ""
        text = f"{where}{err.strerror}" if err.strerror else one_line(err)
        print(f"{prog}: error: {text}", file=sys.stderr)
        return EXIT_ERROR
    except Exception as err:  # noqa: BLE001 - the CLI promises one line per error, bugs included
        log.debug("traceback", exc_info=True)
        print(f"{prog}: internal error: {type(err).__name__}: {one_line(err)} "
              "(please report it; -vv shows the traceback)", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
