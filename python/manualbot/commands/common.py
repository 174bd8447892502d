"""Conventions shared by every ``manualbot`` subcommand.

One spelling per flag (``-o/--out``, ``--plot PATH``, ``--json``, ``--seed``; older spellings stay
as hidden aliases), numeric flags checked by argparse, strict JSON on stdout (``null`` for NaN and
infinities, never ``NaN``), progress bars on stderr (tqdm; off with ``-q`` or when stderr is not a
terminal), log lines through :mod:`logging` (``-v``/``-q``), and Ray connections that fail in one
line.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import socket
import sys
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from tqdm import tqdm

from manualbot.errors import FileFormatError, InvalidInput, InvalidParameter, ModelNotFound
from manualbot.viz_rerun import rerun_module

LOGGER_NAME = "manualbot"
log = logging.getLogger(LOGGER_NAME)

# Seeds go to numpy's SeedSequence and to Rust u64 seeds: non-negative and below 2**63.
SEED_MAX = 2**63 - 1


class ManualbotArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr and exit code 2."""

    def error(self, message: str) -> NoReturn:
        one_line = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {one_line} (see '{self.prog} --help')\n")


# ------------------------------------------------------------------------------------- flag types
def _number(kind: type, text: str) -> Any:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def int_range(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in [lo, hi] (either end open when None)."""

    def parse(text: str) -> int:
        v = _number(int, text)
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"{v} is out of range {_range_text(lo, hi)}")
        return int(v)

    parse.__name__ = "integer"
    return parse


def float_range(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number in [lo, hi] (``(lo, hi]`` with ``lo_open``)."""

    def parse(text: str) -> float:
        v = _number(float, text)
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise argparse.ArgumentTypeError(f"{v:g} must be {'>' if lo_open else '>='} {lo:g}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"{v:g} must be <= {hi:g}")
        return float(v)

    parse.__name__ = "number"
    return parse


def odd_int(lo: int = 1, hi: int | None = None) -> Callable[[str], int]:
    """An argparse type: an odd integer in [lo, hi] (smoothing windows)."""
    base = int_range(lo, hi)

    def parse(text: str) -> int:
        v = base(text)
        if v % 2 == 0:
            raise argparse.ArgumentTypeError(f"{v} is even; the window must be odd")
        return v

    parse.__name__ = "odd integer"
    return parse


def _range_text(lo: float | None, hi: float | None) -> str:
    return f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"


positive_int = int_range(1)
positive_float = float_range(0.0, lo_open=True)
fraction = float_range(0.0, 1.0)
seed_int = int_range(0, SEED_MAX)


# ------------------------------------------------------------------------------- shared flags
def add_out(p: argparse.ArgumentParser, help_text: str, *, required: bool = False, default: Path | None = None) -> None:
    """``-o/--out PATH`` (the hidden alias ``--output`` keeps older scripts working)."""
    group = p.add_mutually_exclusive_group(required=required)
    group.add_argument("-o", "--out", type=Path, default=default, help=help_text)
    group.add_argument("--output", dest="out", type=Path, help=argparse.SUPPRESS)


def add_json(p: argparse.ArgumentParser, what: str = "the result") -> None:
    p.add_argument("--json", action="store_true", help=f"print {what} as one strict JSON object on stdout")


def add_seed(p: argparse.ArgumentParser, help_text: str, default: int = 0) -> None:
    p.add_argument("--seed", type=seed_int, default=default, help=f"{help_text} (0 <= SEED < 2**63; default {default})")


def add_human_demo(p: argparse.ArgumentParser) -> None:
    """``--human-demo`` and ``--demo-appliance-shift M``: the human-like demonstrator in its own layout."""
    p.add_argument("--human-demo", action="store_true",
                   help="render the demonstration with a human-like demonstrator (its style drawn from the seed: "
                        "uneven speed, curved paths, pauses, overshoot, tremor, wrist turning) in a layout of its own")
    p.add_argument("--demo-appliance-shift", type=float_range(0.0, 0.2), default=0.03, metavar="M",
                   help="with --human-demo: the demonstrator's appliances stand up to M metres (and M/0.03 x 5 deg) "
                        "from where the folder puts them, 0..0.2 (default 0.03)")


def human_demo(args: argparse.Namespace) -> Any:
    """The :class:`~manualbot.sim.trials.HumanDemo` the flags of :func:`add_human_demo` ask for, or None."""
    from manualbot.sim.trials import HumanDemo

    if not args.human_demo:
        return None
    return HumanDemo(args.demo_appliance_shift, min(45.0, 5.0 * args.demo_appliance_shift / 0.03))


def add_plot(p: argparse.ArgumentParser, help_text: str, *, const: str | None = None) -> None:
    """``--plot PATH``. ``const`` lets the older bare switch ``--plot`` pick a default path."""
    if const is None:
        p.add_argument("--plot", type=Path, metavar="PATH", help=help_text)
    else:
        p.add_argument("--plot", type=Path, metavar="PATH", nargs="?", const=Path(const), help=help_text)


def add_rerun(p: argparse.ArgumentParser, what: str) -> None:
    """``--rerun PATH``: a rerun recording (.rrd) of ``what`` (the ``viz`` extra)."""
    p.add_argument("--rerun", type=Path, metavar="PATH", help=f"write a rerun recording (.rrd) of {what} to PATH "
                   "(open it with `rerun PATH`; needs manualbot[viz])")


def rerun_target(path: Path | None) -> Path | None:
    """Check a ``--rerun`` path and the extra before any work is done."""
    if path is None:
        return None
    output_file(path, "rerun recording")
    rerun_module()
    return path


def add_verbosity(p: argparse.ArgumentParser, *, top_level: bool) -> None:
    """``-v/--verbose`` (repeatable) and ``-q/--quiet``, accepted before or after the subcommand."""
    default = 0 if top_level else argparse.SUPPRESS
    p.add_argument("-v", "--verbose", action="count", default=default,
                   help="more log lines on stderr (-v: each step, -vv: debug and tracebacks)")
    p.add_argument("-q", "--quiet", action="store_true", default=False if top_level else argparse.SUPPRESS,
                   help="no progress bars, only errors on stderr")


class TqdmHandler(logging.Handler):
    """Log records on stderr through ``tqdm.write``, so they never tear a progress bar."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:  # noqa: BLE001 - logging must not raise; the standard handlers do the same
            self.handleError(record)


def configure_logging(verbose: int, quiet: bool) -> None:
    """Route the ``manualbot`` loggers to stderr at the level -v/-q ask for (idempotent)."""
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    handler = TqdmHandler()
    handler.setFormatter(logging.Formatter("%(message)s" if verbose < 2 else "%(levelname)s %(name)s: %(message)s"))
    log.handlers[:] = [handler]
    log.setLevel(level)
    log.propagate = False


# ----------------------------------------------------------------------------------- files
def input_file(path: Path, what: str = "file") -> Path:
    """``path`` as an existing regular file, or a one-line error naming it."""
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such {what}")
    if path.is_dir():
        raise FileFormatError(f"{path}: is a folder, not a {what}")
    return path


def output_file(path: Path, what: str = "file") -> Path:
    """``path`` as a file we may write: not a folder, its folder existing."""
    if path.is_dir():
        raise FileFormatError(f"{path}: is a folder; cannot write a {what} there")
    if not path.parent.exists() and str(path.parent):
        raise FileNotFoundError(f"{path}: folder {path.parent} does not exist")
    return path


# ------------------------------------------------------------------------------ strict JSON
def jsonable(obj: Any) -> Any:
    """``obj`` with numpy values as Python ones, paths as text and NaN/inf as ``None``."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    raise InvalidInput(f"cannot write a {type(obj).__name__} as JSON")


def dumps(obj: Any, indent: int | None = None) -> str:
    """Strict JSON text (RFC 8259: no NaN/Infinity tokens)."""
    return json.dumps(jsonable(obj), indent=indent, allow_nan=False)


def print_json(obj: Any, indent: int | None = None) -> None:
    print(dumps(obj, indent))


# ---------------------------------------------------------------------------------- progress
@dataclass
class ProgressSettings:
    """Whether bars are drawn: not with -q, and not when stderr is not a terminal."""

    enabled: bool

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> ProgressSettings:
        return cls(enabled=not args.quiet and sys.stderr.isatty())


@contextmanager
def progress_bar(args: argparse.Namespace, total: int | None, desc: str, unit: str) -> Iterator[tqdm]:
    """A tqdm bar on stderr (disabled with -q or off a terminal); log lines still go through logging."""
    # Without a total the bar is a status line: what runs now and for how long.
    fmt = None if total is not None else "{desc}: {elapsed} {postfix}"
    bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False, dynamic_ncols=True,
               bar_format=fmt, disable=not ProgressSettings.from_args(args).enabled)
    try:
        yield bar
    finally:
        bar.close()


def counter(bar: tqdm) -> Callable[[int, int], None]:
    """A ``progress(done, total)`` callback that moves ``bar``."""

    def update(done: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
        bar.n = done
        bar.refresh()

    return update


def status(bar: tqdm) -> Callable[[str], None]:
    """A ``progress(message)`` callback: the message on the bar and as an INFO log line."""

    def update(message: str) -> None:
        bar.set_postfix_str(message[:80], refresh=False)
        bar.update(1)
        log.info(message)

    return update


# --------------------------------------------------------------------------------------- Ray
# How long a Ray head may take to accept a TCP connection before it counts as unreachable.
RAY_CONNECT_TIMEOUT_S = 5.0


def _ray_current_cluster() -> str:
    """The address a running local Ray wrote for ``address="auto"`` (empty when none)."""
    marker = Path(os.environ.get("RAY_TMPDIR", "/tmp")) / "ray" / "ray_current_cluster"
    return marker.read_text(encoding="utf-8", errors="replace").strip() if marker.is_file() else ""


def ray_endpoint(address: str) -> tuple[str, int] | None:
    """The host and port that must answer for ``address`` (HOST:PORT, ray://HOST:PORT or
    ``auto``); None for ``auto`` with no cluster recorded (Ray then says so at once)."""
    target = address
    if address == "auto":
        target = os.environ.get("RAY_ADDRESS", "").strip() or _ray_current_cluster()
        if not target or target == "auto":
            return None
    host, sep, port = target.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        raise InvalidParameter(f"Ray address {address!r} is not HOST:PORT, ray://HOST:PORT, 'auto' or 'local'")
    return host or "127.0.0.1", int(port)


def connect_ray(address: str) -> Any:
    """Connect to Ray: ``local`` starts a local instance, anything else must answer now.

    Ray itself retries an unreachable head for minutes; here the head's port must accept a TCP
    connection within :data:`RAY_CONNECT_TIMEOUT_S`. Returns the ``ray`` module, initialised; the
    caller shuts it down. A missing Ray or an address that cannot be reached is a one-line
    :class:`ModelNotFound` / :class:`InvalidParameter`.
    """
    try:
        import ray
    except ImportError as err:
        raise ModelNotFound("Ray is not installed: pip install 'manualbot[distributed]'") from err
    if ray.is_initialized():
        return ray
    hint = "use --ray local to start one on this machine"
    endpoint = None if address == "local" else ray_endpoint(address)
    if endpoint is not None:
        try:
            with socket.create_connection(endpoint, timeout=RAY_CONNECT_TIMEOUT_S):
                pass
        except OSError as err:
            raise InvalidParameter(f"cannot reach a Ray cluster at {address!r}: {endpoint[0]}:{endpoint[1]} does not "
                                   f"answer ({err.strerror or type(err).__name__}); {hint}") from err
    try:
        ray.init(address=None if address == "local" else address, include_dashboard=False, log_to_driver=False,
                 logging_level=logging.ERROR, configure_logging=False)
    except Exception as err:  # noqa: BLE001 - Ray raises ConnectionError, RuntimeError, ValueError ... here
        reason = " ".join(str(err).split()) or type(err).__name__
        raise InvalidParameter(f"cannot reach a Ray cluster at {address!r} ({reason[:300]}); {hint}") from err
    return ray


__all__ = [
    "ManualbotArgumentParser", "int_range", "float_range", "odd_int", "positive_int", "positive_float", "fraction",
    "seed_int", "add_out", "add_json", "add_seed", "add_plot", "add_verbosity", "configure_logging", "input_file",
    "output_file", "jsonable", "dumps", "print_json", "progress_bar", "counter", "status", "connect_ray", "ray_endpoint", "log",
]
