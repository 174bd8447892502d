"""Atomic, collision-free file writes: every file manualbot writes goes through here.

A write goes to a uniquely named temporary file in the destination's folder (so two writers
never share a temporary name and the final rename stays on one file system), is flushed and
fsync'ed, then renamed over the destination. A reader sees the old file or the new one, never a
torn one; a failed write (disk full, an exception while producing the data) leaves the old file
untouched and no temporary behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from manualbot.errors import FileFormatError, InvalidParameter


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on a clean exit it replaces ``path``.

    For writers that insist on a file name (``cv2.imwrite``, ``np.savez``, matplotlib):
    ``suffix`` keeps the extension they dispatch on. The temporary file is fsync'ed before the
    rename; on an exception it is removed and ``path`` is left as it was.
    """
    dest = Path(path)
    if dest.is_dir():
        raise FileFormatError(f"{dest} is a directory, not a file")
    folder = dest.parent if str(dest.parent) else Path(".")
    fd, tmp_name = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=f".tmp{suffix}", dir=folder)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a written file gets the usual mode
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", encoding: str | None = "utf-8") -> Iterator[IO]:  # type: ignore[type-arg]
    """``open(path, mode)`` that becomes visible only when the block exits cleanly."""
    if mode not in ("w", "wb"):
        raise InvalidParameter(f"atomic_open writes whole files: mode 'w' or 'wb', got {mode!r}")
    with atomic_path(path) as tmp:
        with open(tmp, mode, encoding=None if "b" in mode else encoding) as fh:
            yield fh
            fh.flush()


def write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path, "w", encoding) as fh:
        fh.write(text)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)


__all__ = ["atomic_path", "atomic_open", "write_text", "write_bytes"]
