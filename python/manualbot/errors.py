"""Exceptions raised by manualbot.

Every error a user can cause (bad input, a file that lies, an unreachable pose) is a subclass of
:class:`ManualbotError` and of ``ValueError`` or ``RuntimeError``, so callers can catch the broad
Python category or the precise manualbot one. The Rust bindings import these same classes once
when ``manualbot._core`` loads (a missing one fails the import) and map every crate error variant
to one of them at compile time (see ``crates/manualbot-py/src/errors.rs``).
"""

from __future__ import annotations


class ManualbotError(Exception):
    """Base class of every manualbot error."""


class InvalidInput(ManualbotError, ValueError):
    """An argument has the wrong shape, type, range, or holds NaN/inf."""


class InvalidParameter(InvalidInput):
    """A configuration parameter (n_basis, tau, dt, voxel size ...) is out of range."""


class InvalidDemonstration(InvalidInput):
    """A demonstration cannot be learned from (too few samples, non-increasing time ...)."""


class NotFound(ManualbotError, KeyError):
    """A name (a primitive's label, an object's label ...) is not in the collection asked."""

    def __str__(self) -> str:  # KeyError would show the message in quotes
        return str(self.args[0]) if self.args else ""


class FileFormatError(ManualbotError, ValueError):
    """A file is malformed, truncated, or of an unsupported version."""


class LibraryFormatError(FileFormatError):
    """A primitive-library file is malformed, truncated, or of another version."""


class TaskFormatError(FileFormatError):
    """A task folder (task.json, its manual or models) is malformed; the message names the file
    and the field."""


class NotFitted(ManualbotError, RuntimeError):
    """A primitive was used before it was fitted to a demonstration."""


class Unreachable(ManualbotError, RuntimeError):
    """A pose lies outside the arm's workspace or joint limits."""


class ModelNotFound(ManualbotError, RuntimeError):
    """A required model or optional dependency is not installed."""


class ExecutionError(ManualbotError, RuntimeError):
    """A task could not be carried out (a skill failed, a check did not pass)."""


class InternalError(ManualbotError, RuntimeError):
    """A bug in manualbot: please report it with the message."""


__all__ = [
    "ManualbotError",
    "InvalidInput",
    "InvalidParameter",
    "InvalidDemonstration",
    "NotFound",
    "FileFormatError",
    "LibraryFormatError",
    "TaskFormatError",
    "NotFitted",
    "Unreachable",
    "ModelNotFound",
    "ExecutionError",
    "InternalError",
]
