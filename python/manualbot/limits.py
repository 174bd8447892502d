"""Limits on every size a caller or a file controls, and the checks that enforce them.

One place for the policy: each entry point converts its arguments through :func:`count`,
:func:`integer`, :func:`real` and :func:`array`, and each loader reads through
:func:`read_json` / :func:`read_npz`, so a value over a limit fails *before* anything is
allocated or looped over, with :class:`~manualbot.errors.InvalidParameter` (arguments) or
:class:`~manualbot.errors.FileFormatError` (files) naming the value and the limit. The numeric
crates check the same numbers in Rust (``crates/*/src/limits.rs``); ``manualbot._core.limits()``
returns theirs and a test keeps the two equal.

=========================== ============ ==========================================================
limit                       value        what it bounds
=========================== ============ ==========================================================
MAX_DMP_DIMS                1024         dimensions of one DMP
MAX_BASIS                   2000         basis functions of one DMP (its least squares is n²)
MAX_ROLLOUT_VALUES          10 000 000   samples × dimensions (× goals) of one rollout array
MAX_OBSTACLES               1000         point obstacles of one DMP coupling
MAX_NEIGHBOURS              1000         k of k-nearest normals
MAX_RANSAC_ITERATIONS       100 000      RANSAC iterations of one plane fit
MAX_ICP_ITERATIONS          10 000       iterations of one ICP
MAX_VIEWS                   10 000       camera poses of one virtual scan
MAX_SCAN_RAYS               2**26        views × width × height of one virtual scan
MAX_HYPOTHESES              100          k, per_label, per_object, refine of recognition
MAX_RECOGNITION_POINTS      100 000      rank/coarse/fine points of recognition
MAX_RECOGNITION_ITERATIONS  1000         coarse/fine ICP iterations of recognition
MAX_CLOUD_FILE_BYTES        1 GiB        one PCD or PLY file (a regular file: never a device)
MAX_DECODED_BYTES           512 MiB      decompressed records of one binary_compressed PCD
MAX_URDF_BYTES              16 MiB       one URDF text
MAX_URDF_DEPTH              64           element nesting of a URDF
MAX_MESH_SEGMENTS           4096         segments around a generated primitive mesh
MAX_MESH_FACES              4 000 000    triangles of a mesh file or generated mesh
MAX_MESH_BYTES              256 MiB      one mesh file (OBJ, STL, PLY)
MAX_JSON_BYTES              64 MiB       one JSON file (library, metadata)
MAX_JSON_DEPTH              64           nesting of a JSON document
MAX_CSV_BYTES               256 MiB      one demonstration CSV file
MAX_ARCHIVE_MEMBERS         4096         members of an ``.npz`` archive
MAX_MEMBER_BYTES            256 MiB      uncompressed size of one archive member
MAX_ARCHIVE_BYTES           512 MiB      uncompressed size of the members read from one archive
=========================== ============ ==========================================================
"""

from __future__ import annotations

import json
import math
import numbers
import tokenize
import zipfile
import zlib
from collections.abc import Iterable
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from manualbot.errors import FileFormatError, InvalidInput, InvalidParameter

MAX_DMP_DIMS = 1024
MAX_BASIS = 2000
MAX_ROLLOUT_VALUES = 10_000_000
MAX_OBSTACLES = 1000
MAX_NEIGHBOURS = 1000
MAX_RANSAC_ITERATIONS = 100_000
MAX_ICP_ITERATIONS = 10_000
MAX_VIEWS = 10_000
MAX_SCAN_RAYS = 1 << 26
MAX_HYPOTHESES = 100
MAX_RECOGNITION_POINTS = 100_000
MAX_RECOGNITION_ITERATIONS = 1000
MAX_CLOUD_FILE_BYTES = 1 << 30
MAX_DECODED_BYTES = 1 << 29
MAX_URDF_BYTES = 16 << 20
MAX_URDF_DEPTH = 64
MAX_MESH_SEGMENTS = 4096
MAX_MESH_FACES = 4_000_000
MAX_MESH_BYTES = 256 << 20
MAX_JSON_BYTES = 64 << 20
MAX_CSV_BYTES = 256 << 20
MAX_JSON_DEPTH = 64
MAX_ARCHIVE_MEMBERS = 4096
MAX_MEMBER_BYTES = 256 << 20
MAX_ARCHIVE_BYTES = 512 << 20

#: Largest unsigned 64-bit value (seeds).
MAX_U64 = (1 << 64) - 1
#: Largest size the Rust side takes (``usize``/``i64`` on 64-bit machines).
MAX_SIZE = (1 << 63) - 1


def integer(name: str, value: object, minimum: int = 0, maximum: int = MAX_SIZE) -> int:
    """``value`` as an ``int`` in ``minimum..=maximum``.

    Accepts Python and NumPy integers and integral floats (``50.0`` from a JSON file); refuses
    booleans, fractions (``1.5``), NaN, strings and anything else with ``InvalidParameter``.
    """
    if isinstance(value, bool | np.bool_):
        raise InvalidParameter(f"{name} must be an integer, got {value!r}")
    if isinstance(value, numbers.Integral):
        v = int(value)
    elif isinstance(value, numbers.Real) and math.isfinite(float(value)) and float(value).is_integer():
        v = int(value)
    else:
        raise InvalidParameter(f"{name} must be an integer, got {value!r}")
    if v < minimum or v > maximum:
        raise InvalidParameter(f"{name} = {v} is outside {minimum}..{maximum}")
    return v


def count(name: str, value: object, limit: int, minimum: int = 0) -> int:
    """A size or count: :func:`integer` with the documented ``limit`` as maximum."""
    v = integer(name, value, minimum, MAX_SIZE)
    if v > limit:
        raise InvalidParameter(f"{name} = {v} is over the limit of {limit}")
    return v


def real(name: str, value: object, *, positive: bool = False, nonnegative: bool = False, finite: bool = True) -> float:
    """``value`` as a ``float``; ``finite`` (default) refuses NaN/inf, ``positive`` needs > 0,
    ``nonnegative`` >= 0. Strings, ``None`` and arrays are refused with ``InvalidParameter``."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise InvalidParameter(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:
        raise InvalidParameter(f"{name} = {value} is too large for a float") from None
    if finite and not math.isfinite(v):
        raise InvalidParameter(f"{name} must be finite, got {v}")
    if positive and not v > 0:
        raise InvalidParameter(f"{name} must be > 0, got {v}")
    if nonnegative and not v >= 0:
        raise InvalidParameter(f"{name} must be >= 0, got {v}")
    return v


def optional_real(name: str, value: object, **kw: bool) -> float | None:
    """:func:`real`, or None for None."""
    return None if value is None else real(name, value, **kw)


def array(name: str, value: object, dtype: Any, ndim: int | None = None, finite: bool = False) -> np.ndarray:
    """``value`` as a C-contiguous array of ``dtype``; a value NumPy cannot convert (strings,
    ragged lists, objects) is an ``InvalidInput`` naming ``name``, as is the wrong ``ndim`` or
    (with ``finite``) a NaN/inf entry. Values beyond the range of ``dtype`` are refused too."""
    if isinstance(value, str | bytes):
        raise InvalidInput(f"{name} must be numeric, got a string")
    try:
        src = np.asarray(value)
        if src.dtype.kind not in "biuf":
            raise InvalidInput(f"{name} must be numeric, got dtype {src.dtype}")
        if np.dtype(dtype).kind in "iu" and src.dtype.kind == "f":
            raise InvalidInput(f"{name} must hold integers, got dtype {src.dtype}")
        if np.dtype(dtype).kind in "iu" and src.size and src.dtype.kind in "iu":
            info = np.iinfo(dtype)
            if int(src.min()) < info.min or int(src.max()) > info.max:
                raise InvalidInput(f"{name} has values outside {info.min}..{info.max}")
        with np.errstate(over="ignore"):
            arr = np.ascontiguousarray(src, dtype=dtype)
        if arr.dtype.kind == "f" and src.dtype.kind == "f" and src.dtype.itemsize > arr.dtype.itemsize and src.size:
            if (np.isinf(arr) & np.isfinite(src)).any():
                raise InvalidInput(f"{name} has values beyond the range of {arr.dtype.name}")
    except (TypeError, ValueError, OverflowError) as err:
        if isinstance(err, InvalidInput):
            raise
        raise InvalidInput(f"{name} must be a numeric array: {err}") from None
    if ndim is not None and arr.ndim != ndim:
        raise InvalidInput(f"{name} must be a {ndim}-D array, got shape {arr.shape}")
    if finite and arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise InvalidInput(f"{name} holds NaN or infinite values")
    return arr


# -- files ----------------------------------------------------------------------------------


def read_bytes(path: str | PathLike[str], limit: int, what: str = "file", error: type[FileFormatError] = FileFormatError) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (a device, FIFO or directory is a
    ``FileFormatError``; a missing file stays ``FileNotFoundError``)."""
    p = Path(path)
    if p.is_dir():
        raise error(f"{p}: is a directory, expected a {what}")
    if p.exists() and not p.is_file():
        raise error(f"{p}: not a regular file")
    with p.open("rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise error(f"{p}: larger than the limit of {limit} bytes for a {what}")
    return data


def json_depth(text: str) -> int:
    """Deepest bracket nesting of a JSON text (strings skipped), without parsing it."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def parse_json(text: str, source: str, error: type[FileFormatError] = FileFormatError) -> Any:
    """``json.loads`` with the size and nesting limits; every failure is ``error`` naming
    ``source``. NaN/Infinity literals are refused (not JSON)."""
    if len(text) > MAX_JSON_BYTES:
        raise error(f"{source}: {len(text)} characters, over the limit of {MAX_JSON_BYTES}")
    # a cheap scan first: only texts with many brackets can be too deep
    if text.count("[") + text.count("{") > MAX_JSON_DEPTH and json_depth(text) > MAX_JSON_DEPTH:
        raise error(f"{source}: JSON nests deeper than {MAX_JSON_DEPTH} levels")

    def refuse(constant: str) -> None:
        raise ValueError(f"{constant} is not a JSON number")

    try:
        return json.loads(text, parse_constant=refuse)
    except (ValueError, RecursionError) as err:
        raise error(f"{source}: not valid JSON (truncated?): {err}") from None


def read_json(path: str | PathLike[str], error: type[FileFormatError] = FileFormatError) -> Any:
    """A JSON file, read through :func:`read_bytes` and :func:`parse_json`."""
    p = Path(path)
    data = read_bytes(p, MAX_JSON_BYTES, "JSON file", error)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{p}: not a UTF-8 text file") from None
    return parse_json(text, str(p), error)


def read_npz(
    source: str | PathLike[str],
    required: Iterable[str],
    optional: Iterable[str] = (),
    error: type[FileFormatError] = FileFormatError,
) -> dict[str, np.ndarray]:
    """The named members of an ``.npz`` archive — and only those: other members are never
    decompressed. Member count, each member's uncompressed size and the total read are bounded
    (:data:`MAX_ARCHIVE_MEMBERS`, :data:`MAX_MEMBER_BYTES`, :data:`MAX_ARCHIVE_BYTES`), each
    array's header is checked against its member's size before its data is read, and pickled
    (object) arrays are refused. A missing required member or any decoding failure is
    ``error`` naming the file and the member."""
    p = Path(source)
    if p.is_dir():
        raise error(f"{p}: is a directory, expected an archive")
    if p.exists() and not p.is_file():
        raise error(f"{p}: not a regular file")
    wanted = list(dict.fromkeys([*required, *optional]))
    out: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(p) as zf:
            infos = zf.infolist()
            if len(infos) > MAX_ARCHIVE_MEMBERS:
                raise error(f"{p}: {len(infos)} archive members, over the limit of {MAX_ARCHIVE_MEMBERS}")
            by_name = {i.filename: i for i in infos}
            total = 0
            for name in wanted:
                info = by_name.get(f"{name}.npy")
                if info is None:
                    if name in required:
                        raise error(f"{p}: no member {name!r}")
                    continue
                if info.file_size > MAX_MEMBER_BYTES:
                    raise error(f"{p}: member {name!r} holds {info.file_size} bytes, over the limit of {MAX_MEMBER_BYTES}")
                total += info.file_size
                if total > MAX_ARCHIVE_BYTES:
                    raise error(f"{p}: the members read hold over {MAX_ARCHIVE_BYTES} bytes")
                with zf.open(info) as fh:
                    out[name] = _read_npy(fh, info.file_size, f"{p}: member {name!r}", error)
    except FileFormatError:
        raise
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, NotImplementedError, RuntimeError) as err:
        if isinstance(err, FileNotFoundError | PermissionError):
            raise
        raise error(f"{p}: not a readable archive ({type(err).__name__}: {err})") from None
    return out


def _read_npy(fh: Any, size: int, where: str, error: type[FileFormatError]) -> np.ndarray:
    """One ``.npy`` member whose header promises no more data than the member holds."""
    try:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
        else:
            raise error(f"{where}: unsupported .npy version {version}")
    except (ValueError, SyntaxError, TypeError, KeyError, tokenize.TokenError, MemoryError, RecursionError) as err:
        if isinstance(err, FileFormatError):
            raise
        raise error(f"{where}: bad .npy header ({type(err).__name__}: {err})") from None
    if dtype.hasobject:
        raise error(f"{where}: holds Python objects (pickles are never loaded)")
    if not all(isinstance(d, int) and d >= 0 for d in shape):
        raise error(f"{where}: bad array shape {shape}")
    n = math.prod(shape)
    if n * dtype.itemsize > size:
        raise error(f"{where}: header promises {shape} x {dtype} but the member holds {size} bytes")
    # read into a writable buffer the array then owns (no second copy)
    buf = bytearray(n * dtype.itemsize)
    view, got = memoryview(buf), 0
    while got < len(buf):
        k = fh.readinto(view[got:])
        if not k:
            raise error(f"{where}: truncated ({got} of {len(buf)} bytes)")
        got += k
    return np.frombuffer(buf, dtype=dtype, count=n).reshape(shape, order="F" if fortran else "C")


__all__ = [
    "MAX_DMP_DIMS", "MAX_BASIS", "MAX_ROLLOUT_VALUES", "MAX_OBSTACLES", "MAX_NEIGHBOURS",
    "MAX_RANSAC_ITERATIONS", "MAX_ICP_ITERATIONS", "MAX_VIEWS", "MAX_SCAN_RAYS", "MAX_HYPOTHESES",
    "MAX_RECOGNITION_POINTS", "MAX_RECOGNITION_ITERATIONS", "MAX_CLOUD_FILE_BYTES", "MAX_DECODED_BYTES", "MAX_URDF_BYTES", "MAX_URDF_DEPTH",
    "MAX_MESH_SEGMENTS", "MAX_MESH_FACES", "MAX_MESH_BYTES", "MAX_JSON_BYTES", "MAX_CSV_BYTES", "MAX_JSON_DEPTH", "MAX_ARCHIVE_MEMBERS",
    "MAX_MEMBER_BYTES", "MAX_ARCHIVE_BYTES", "MAX_U64", "MAX_SIZE",
    "integer", "count", "real", "optional_real", "array", "read_bytes", "json_depth", "parse_json", "read_json", "read_npz",
]
