"""Reading the files of a demonstration folder or NPZ defensively.

Everything a file controls is checked before it is used: the header's keys (all problems are
reported in one error), every frame file name (it must stay inside the folder), the size of the
decoded frames (against ``max_bytes`` before anything is allocated), PNG dimensions (from the
PNG header, before decoding), and the NPZ's members (only the named ones are read, each after
its ``.npy`` header says dtype and shape fit). Every failure is a :mod:`manualbot.errors`
exception naming the file and the field.
"""

from __future__ import annotations

import json
import re
import struct
import tokenize
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from manualbot.errors import FileFormatError, InvalidDemonstration, InvalidInput, InvalidParameter

FORMAT_NAME = "manualbot-demonstration"
FORMAT_VERSION = 1

MAX_RECORDING_BYTES = 4 * 2**30
"""Default bound on the decoded frames of one recording (colour + depth) [bytes]."""
MAX_HEADER_BYTES = 64 * 2**20
"""Largest demo.json / NPZ header read [bytes]."""
MAX_FRAME_FILE_BYTES = 256 * 2**20
"""Largest single frame file read [bytes]."""
MAX_VIDEO_FRAMES = 1_000_000
"""Most frames counted in a video whose time stamps come from its frame rate."""

REQUIRED_KEYS = ("t", "intrinsics")
INTRINSICS_KEYS = ("fx", "fy", "cx", "cy", "width", "height")
DEFAULT_RGB_PATTERN = "rgb/%06d.png"
DEFAULT_DEPTH_PATTERN = "depth/%06d.png"
# a printf pattern with exactly one integer field: "rgb/%06d.png", "frame-%d.png"
_PATTERN = re.compile(r"^[^%]*%0?\d{0,2}d[^%]*$")
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class Header:
    """A demo.json (or NPZ header) after every key was checked."""

    t: np.ndarray
    intrinsics: dict[str, float | int]
    T_robot_camera: np.ndarray
    rgb: list[str] | None  # colour frame files, relative to the folder (None with a video)
    depth: list[str]
    video: str | None
    meta: dict[str, Any]
    truth: dict[str, Any] | None


def frame_bytes(n_frames: int, width: int, height: int) -> int:
    """Bytes of ``n_frames`` decoded frames: 3 colour + 2 depth bytes per pixel."""
    return int(n_frames) * int(width) * int(height) * 5


def check_size(n_frames: int, width: int, height: int, max_bytes: int, source: str) -> None:
    """Raise :class:`InvalidInput` when the decoded frames would exceed ``max_bytes``."""
    if max_bytes <= 0:
        raise InvalidParameter(f"max_bytes must be positive, got {max_bytes}")
    need = frame_bytes(n_frames, width, height)
    if need > max_bytes:
        raise InvalidInput(
            f"{source}: {n_frames} frames of {width}x{height} need {need / 2**30:.2f} GiB, above the "
            f"limit of {max_bytes / 2**30:.2f} GiB (pass max_bytes= to allow more)")


def parse_json(text: str | bytes, source: str) -> Any:
    """JSON with every decoding failure (syntax, encoding, nesting depth) as FileFormatError."""
    if len(text) > MAX_HEADER_BYTES:
        raise FileFormatError(f"{source}: {len(text)} bytes of header, above the {MAX_HEADER_BYTES} byte limit")
    try:
        return json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise FileFormatError(f"{source}: invalid JSON ({err})") from None
    except RecursionError:
        raise FileFormatError(f"{source}: JSON nested too deeply") from None


def read_json_file(path: Path) -> Any:
    """Read and parse a (bounded) JSON file."""
    try:
        size = path.stat().st_size
        if size > MAX_HEADER_BYTES:
            raise FileFormatError(f"{path}: {size} bytes, above the {MAX_HEADER_BYTES} byte limit for a header")
        return parse_json(path.read_bytes(), str(path))
    except IsADirectoryError:
        raise FileFormatError(f"{path} is a directory, expected a JSON file") from None
    except OSError as err:
        raise FileFormatError(f"{path}: cannot read ({err.strerror or err})") from None


def _file_list(value: Any, n: int, key: str, problems: list[str]) -> list[str] | None:
    """A printf pattern or an explicit list of ``n`` relative file names."""
    if isinstance(value, str):
        if not _PATTERN.match(value):
            problems.append(f"{key!r} must be a file-name pattern with one %d (e.g. {DEFAULT_RGB_PATTERN!r}) "
                            f"or a list of file names, got {value!r}")
            return None
        return [value % k for k in range(n)]
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        if len(value) != n:
            problems.append(f"{key!r} lists {len(value)} files for {n} time stamps")
            return None
        return list(value)
    problems.append(f"{key!r} must be a pattern string or a list of file names, got {type(value).__name__}")
    return None


def _inside(folder: Path, names: list[str], key: str, problems: list[str]) -> None:
    """Every name must be relative and resolve to a path inside ``folder`` (no ../, no symlink out)."""
    root = folder.resolve()
    for name in names:
        p = Path(name)
        if p.is_absolute() or not (root / p).resolve().is_relative_to(root):
            problems.append(f"{key!r} names {name!r}, which lies outside the demonstration folder")
            return


def parse_header(head: Any, source: str, folder: Path | None) -> Header:
    """Check a demonstration header; one :class:`FileFormatError` lists every problem found.

    ``folder`` is the demonstration folder (file names are checked against it) or None for an
    NPZ (whose frames are members, not files).
    """
    if not isinstance(head, dict):
        raise FileFormatError(f"{source}: the header must be a JSON object, got {type(head).__name__}")
    problems: list[str] = []
    video = head.get("video")
    if video is not None and not isinstance(video, str):
        problems.append(f"'video' must be a file name, got {type(video).__name__}")
        video = None
    # a video's own frame rate may stand in for the time stamps
    required = [k for k in REQUIRED_KEYS if not (k == "t" and video is not None)]
    missing = [k for k in required if k not in head]
    intr_raw = head.get("intrinsics")
    if isinstance(intr_raw, dict):
        missing += [f"intrinsics.{k}" for k in INTRINSICS_KEYS if k not in intr_raw]
    elif intr_raw is not None:
        problems.append(f"'intrinsics' must be an object with keys {', '.join(INTRINSICS_KEYS)}")
    if missing:
        problems.append("missing key(s): " + ", ".join(repr(k) for k in missing))
    fmt = head.get("format", FORMAT_NAME)
    if fmt != FORMAT_NAME:
        problems.append(f"'format' is {fmt!r}, expected {FORMAT_NAME!r}")
    version = head.get("version", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        problems.append(f"'version' {version!r} is not supported (this manualbot reads {FORMAT_VERSION})")
    for key, want in (("depth_unit", "mm"), ("time_unit", "s")):
        if head.get(key, want) != want:
            problems.append(f"{key!r} is {head.get(key)!r}, only {want!r} is supported")
    t = _float_array(head.get("t"), "t", problems, ndim=1) if "t" in head else None
    if video is not None and folder is not None:
        _inside(folder, [video], "video", problems)
        if t is None and not problems:
            t = video_times(folder / video, MAX_VIDEO_FRAMES)
    n = int(t.shape[0]) if t is not None else 0
    if t is not None and (n == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0)):
        problems.append("'t' must be a non-empty list of finite, strictly increasing seconds")
    if "n_frames" in head and t is not None and head["n_frames"] != n:
        problems.append(f"'n_frames' is {head['n_frames']!r} but 't' has {n} time stamps")
    intr: dict[str, float | int] = {}
    if isinstance(intr_raw, dict) and all(k in intr_raw for k in INTRINSICS_KEYS):
        for k in INTRINSICS_KEYS:
            v = intr_raw[k]
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and bool(np.isfinite(v))
            if k in ("width", "height"):
                ok = ok and float(v).is_integer() and 0 < v <= 2**16
            if not ok:
                problems.append(f"'intrinsics.{k}' must be a finite number{' (whole, 1..65536)' if k in ('width', 'height') else ''}, got {v!r}")
            else:
                intr[k] = int(v) if k in ("width", "height") else float(v)
    T = np.eye(4)
    if "T_robot_camera" in head:
        T_arr = _float_array(head["T_robot_camera"], "T_robot_camera", problems, ndim=2)
        if T_arr is not None and (T_arr.shape != (4, 4) or not np.all(np.isfinite(T_arr))):
            problems.append(f"'T_robot_camera' must be a finite 4x4 matrix, got shape {T_arr.shape}")
        elif T_arr is not None:
            T = T_arr
    meta = head.get("meta", {})
    if not isinstance(meta, dict):
        problems.append(f"'meta' must be an object, got {type(meta).__name__}")
        meta = {}
    truth = head.get("truth")
    if truth is not None and not (isinstance(truth, dict) and isinstance(truth.get("segments", []), list)
                                  and isinstance(truth.get("sub_actions", []), list)
                                  and isinstance(truth.get("markers", "truth.npz"), str)):
        problems.append("'truth' must be an object with lists 'segments', 'sub_actions' and a file name 'markers'")
        truth = None
    rgb: list[str] | None = None
    depth: list[str] = []
    if video is not None and "rgb" in head:
        problems.append("give the colour frames as 'rgb' (images) or 'video', not both")
    if folder is not None and t is not None and n > 0:
        if video is None:
            rgb = _file_list(head.get("rgb", DEFAULT_RGB_PATTERN), n, "rgb", problems)
            if rgb is not None:
                _inside(folder, rgb, "rgb", problems)
        depth = _file_list(head.get("depth", DEFAULT_DEPTH_PATTERN), n, "depth", problems) or []
        _inside(folder, depth, "depth", problems)
        if truth is not None:
            _inside(folder, [truth.get("markers", "truth.npz")], "truth.markers", problems)
    if problems:
        raise FileFormatError(f"{source}: " + "; ".join(problems) + _FORMAT_HINT)
    assert t is not None
    return Header(t, intr, T, rgb, depth, video, meta, truth)


_FORMAT_HINT = " (the folder format is described in manualbot.tracking.recording and README 'Demonstrations')"


def _float_array(value: Any, key: str, problems: list[str], ndim: int) -> np.ndarray | None:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        problems.append(f"{key!r} must hold numbers only")
        return None
    if arr.ndim != ndim:
        problems.append(f"{key!r} must be a {ndim}-D list of numbers, got shape {arr.shape}")
        return None
    return arr


def _read_bounded(path: Path, what: str) -> bytes | None:
    try:
        size = path.stat().st_size
        if size > MAX_FRAME_FILE_BYTES:
            raise FileFormatError(f"{path}: {what} of {size} bytes, above the {MAX_FRAME_FILE_BYTES} byte limit")
        return path.read_bytes()
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
        return None
    except OSError as err:
        raise FileFormatError(f"{path}: cannot read {what} ({err.strerror or err})") from None


def png_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR chunk, None when ``data`` is not a PNG."""
    if len(data) < 24 or not data.startswith(_PNG_MAGIC) or data[12:16] != b"IHDR":
        return None
    w, h = struct.unpack(">II", data[16:24])
    return int(w), int(h)


def decode_frame(data: bytes, flags: int, shape: tuple[int, int], source: str) -> np.ndarray | None:
    """Decode one image after checking a PNG's declared size; None when OpenCV cannot read it."""
    declared = png_size(data)
    if declared is not None and declared != (shape[1], shape[0]):
        raise InvalidDemonstration(f"{source} is {declared[0]}x{declared[1]}, the intrinsics say {shape[1]}x{shape[0]}")
    try:
        return cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    except cv2.error as err:
        raise FileFormatError(f"{source}: cannot decode ({err.msg.strip() if err.msg else err})") from None


def read_image_frames(folder: Path, head: Header, width: int, height: int) -> tuple[np.ndarray | None, np.ndarray]:
    """Colour (unless a video holds it) and depth frames named by the header."""
    n = head.t.shape[0]
    rgb = np.empty((n, height, width, 3), np.uint8) if head.rgb is not None else None
    depth = np.empty((n, height, width), np.uint16)
    for k in range(n):
        if rgb is not None and head.rgb is not None:
            name = head.rgb[k]
            data = _read_bounded(folder / name, "colour frame")
            c = None if data is None else decode_frame(data, cv2.IMREAD_COLOR, (height, width), f"{folder}: colour frame {k} ({name})")
            if c is None:
                raise FileFormatError(f"{folder}: colour frame {k} ({name}) is missing or unreadable")
            if c.shape[:2] != (height, width):
                raise InvalidDemonstration(f"{folder}: colour frame {k} ({name}) is {c.shape[1]}x{c.shape[0]}, "
                                           f"the intrinsics say {width}x{height}")
            rgb[k] = cv2.cvtColor(c, cv2.COLOR_BGR2RGB)
        name = head.depth[k]
        data = _read_bounded(folder / name, "depth frame")
        d = None if data is None else decode_frame(data, cv2.IMREAD_UNCHANGED, (height, width), f"{folder}: depth frame {k} ({name})")
        if d is None:
            raise InvalidDemonstration(f"{folder}: depth frame {k} ({name}) is missing or unreadable: every colour "
                                       "frame needs an aligned 16-bit depth PNG")
        if d.dtype != np.uint16 or d.shape != (height, width):
            raise InvalidDemonstration(f"{folder}: depth frame {k} ({name}) is {d.dtype} of shape {d.shape}, "
                                       f"expected 16-bit millimetres of {width}x{height}")
        depth[k] = d
    return rgb, depth


def read_video(path: Path, n_frames: int, width: int, height: int) -> np.ndarray:
    """The first ``n_frames`` colour frames of a video file as (N, H, W, 3) RGB; the video must
    hold exactly ``n_frames`` frames of ``width`` x ``height``."""
    if not path.is_file():
        raise FileFormatError(f"{path}: the video named by demo.json is missing")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise FileFormatError(f"{path}: OpenCV cannot open this video")
        rgb = np.empty((n_frames, height, width, 3), np.uint8)
        for k in range(n_frames):
            ok, frame = cap.read()
            if not ok or frame is None:
                raise InvalidDemonstration(f"{path}: the video ends after {k} frames, demo.json has {n_frames} time stamps")
            if frame.shape != (height, width, 3):
                raise InvalidDemonstration(f"{path}: video frames are {frame.shape[1]}x{frame.shape[0]}, "
                                           f"the intrinsics say {width}x{height}")
            rgb[k] = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
        ok, _ = cap.read()
        if ok:
            raise InvalidDemonstration(f"{path}: the video has more than the {n_frames} frames demo.json has time stamps for")
        return rgb
    except cv2.error as err:
        raise FileFormatError(f"{path}: cannot decode the video ({err.msg.strip() if err.msg else err})") from None
    finally:
        cap.release()


def video_times(path: Path, limit: int) -> np.ndarray:
    """Time stamps k / fps of a video's frames (counted by decoding, at most ``limit``)."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise FileFormatError(f"{path}: OpenCV cannot open this video")
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        if not np.isfinite(fps) or fps <= 0:
            raise FileFormatError(f"{path}: the video states no frame rate; give time stamps 't' in demo.json")
        n = 0
        while cap.grab():
            n += 1
            if n > limit:
                raise InvalidInput(f"{path}: more than {limit} frames")
        return np.arange(n) / fps
    finally:
        cap.release()


class NpzMembers:
    """Read named arrays from an NPZ without touching the others, each bounded in size."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self._zip = zipfile.ZipFile(path)
        except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError, NotImplementedError, RuntimeError) as err:
            raise FileFormatError(f"{path}: not a manualbot demonstration NPZ ({err})") from None
        self.names = {i.filename[:-4] for i in self._zip.infolist() if i.filename.endswith(".npy")}

    def __enter__(self) -> NpzMembers:
        return self

    def __exit__(self, *exc: object) -> None:
        self._zip.close()

    def read_text(self, name: str) -> str:
        """A 0-d unicode member (the JSON header), at most :data:`MAX_HEADER_BYTES`."""
        return str(self.read(name, "U", MAX_HEADER_BYTES, ()))

    def read(self, name: str, dtype: np.dtype | str | None, max_bytes: int, shape: tuple[int, ...] | None = None) -> np.ndarray:
        """Member ``name``; its .npy header must say ``dtype`` (None: any number type, "U":
        text) and, when
        given, ``shape``; it must decode to at most ``max_bytes``."""
        if name not in self.names:
            raise FileFormatError(f"{self.path}: no array {name!r} (has {', '.join(sorted(self.names)) or 'none'})")
        try:
            with self._zip.open(name + ".npy") as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    hshape, fortran, hdtype = np.lib.format.read_array_header_1_0(fh)
                else:
                    hshape, fortran, hdtype = np.lib.format.read_array_header_2_0(fh)
            if hdtype.hasobject:
                raise FileFormatError(f"{self.path}: array {name!r} holds Python objects, which are never loaded")
            if dtype == "U":
                if hdtype.kind != "U":
                    raise FileFormatError(f"{self.path}: array {name!r} is {hdtype}, expected text")
            elif dtype is not None and hdtype != dtype:
                raise FileFormatError(f"{self.path}: array {name!r} is {hdtype}, expected {dtype}")
            if dtype is None and hdtype.kind not in "fiu":
                raise FileFormatError(f"{self.path}: array {name!r} is {hdtype}, expected numbers")
            if shape is not None and tuple(hshape) != shape:
                raise InvalidDemonstration(f"{self.path}: array {name!r} has shape {tuple(hshape)}, expected {shape}")
            nbytes = int(np.prod(hshape, dtype=object)) * hdtype.itemsize
            if nbytes > max_bytes:
                raise InvalidInput(f"{self.path}: array {name!r} would take {nbytes} bytes, above the limit of {max_bytes}")
            with self._zip.open(name + ".npy") as fh:
                return np.lib.format.read_array(fh, allow_pickle=False)
        except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, KeyError, NotImplementedError,
                RuntimeError, TypeError, OverflowError, SyntaxError, tokenize.TokenError) as err:
            # RuntimeError: an encrypted member; NotImplementedError: an unknown compression;
            # SyntaxError / TokenError / TypeError: a garbled .npy header dictionary
            if isinstance(err, (FileFormatError, InvalidInput)):
                raise
            raise FileFormatError(f"{self.path}: array {name!r} is damaged ({type(err).__name__}: {err})") from None


__all__ = [
    "DEFAULT_DEPTH_PATTERN", "DEFAULT_RGB_PATTERN", "FORMAT_NAME", "FORMAT_VERSION", "Header",
    "INTRINSICS_KEYS", "MAX_RECORDING_BYTES", "NpzMembers", "REQUIRED_KEYS", "check_size",
    "parse_header", "parse_json", "read_image_frames", "read_json_file", "read_video", "video_times",
]
