"""RGB-D demonstration recordings: camera intrinsics, frames, time stamps and (for synthetic
demonstrations) ground truth.

Two on-disk formats hold the same :class:`Demonstration` (ROS bags:
:mod:`manualbot.tracking.rosbag`; any of them: :func:`manualbot.tracking.formats.load_recording`).

**The folder** (the Kinect / Open3D convention)::

    DEMO_DIR/demo.json          the header below
    DEMO_DIR/rgb/000000.png     8-bit colour frames (PNG or JPEG) - or one video file, "video"
    DEMO_DIR/depth/000000.png   16-bit depth PNGs in millimetres, registered to colour (0 = no reading)
    DEMO_DIR/truth.npz          (synthetic only) ground-truth marker centres B, I, T [m]

``demo.json`` keys (required: ``t`` and ``intrinsics``; all missing ones are named in one error)::

    t               [t0, t1, ...]  time stamp of every frame [s], strictly increasing (any origin);
                    optional with "video": then k / (the video's frame rate)
    intrinsics      {"fx", "fy", "cx", "cy": pixels, "width", "height": pixels} of the registered
                    colour/depth camera (cx, cy in array coordinates: the top-left pixel centre is 0, 0)
    T_robot_camera  4x4 row-major pose of the camera in the robot frame (camera: OpenCV axes,
                    x right, y down, z forward; metres); default identity (results in camera frame)
    rgb             colour file names: a pattern with one %d ("rgb/%06d.png", the default) or a
                    list with one name per time stamp; relative to the folder, never outside it
    video           instead of "rgb": a video file (any OpenCV/FFmpeg codec) with one frame per stamp
    depth           depth file names, like "rgb" (default "depth/%06d.png")
    format          "manualbot-demonstration" (optional; checked when present)
    version         1 (optional)
    n_frames        number of frames (optional; must equal len(t))
    time_unit       "s" (optional);  depth_unit: "mm" (optional)
    meta            free-form object (task, seed, noise ...) (optional)
    truth           (synthetic) {"segments": [...], "sub_actions": [...], "markers": "truth.npz"}

**One ``.npz`` file** with the arrays ``rgb`` (N, H, W, 3) uint8, ``depth`` (N, H, W) uint16,
``t`` (N,) float64, ``T_robot_camera`` (4, 4) float64, a JSON header ``header`` (the keys
above, without file names) and ``truth_B/I/T`` (N, 3) when the header has ``truth``; only these
members are read, each after its size was checked.

Depth is stored as ``uint16`` millimetres everywhere (in memory too); positions in the code are
metres.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from manualbot.atomicio import atomic_path, write_text
from manualbot.errors import FileFormatError, InvalidDemonstration, InvalidInput
from manualbot.tracking.recording_files import (
    DEFAULT_DEPTH_PATTERN,
    DEFAULT_RGB_PATTERN,
    FORMAT_NAME,
    FORMAT_VERSION,
    MAX_RECORDING_BYTES,
    Header,
    NpzMembers,
    check_size,
    parse_header,
    parse_json,
    read_image_frames,
    read_json_file,
    read_video,
)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera intrinsics in pixels; pixel (u, v) = (column, row) of the image array.

    ``cx, cy`` are in array-index coordinates (the centre of the top-left pixel is (0, 0)).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        vals = np.array([self.fx, self.fy, self.cx, self.cy], dtype=float)
        if not np.all(np.isfinite(vals)) or self.fx <= 0 or self.fy <= 0:
            raise InvalidInput(f"intrinsics need finite fx, fy > 0, got {self}")
        if self.width <= 0 or self.height <= 0:
            raise InvalidInput(f"image size must be positive, got {self.width}x{self.height}")

    @classmethod
    def kinect(cls) -> Intrinsics:
        """The nominal Kinect v1 colour/depth camera: 640x480, f = 525 px."""
        return cls(525.0, 525.0, 319.5, 239.5, 640, 480)

    @property
    def K(self) -> np.ndarray:
        """3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def deproject(self, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Pixels (u, v) with depth z [m] along the optical axis -> (N, 3) camera points [m]."""
        u, v, z = (np.asarray(a, dtype=float) for a in (u, v, z))
        return np.stack([(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z], axis=-1)

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) camera points [m] -> (N, 2) pixels (u, v)."""
        p = np.asarray(points, dtype=float)
        return np.stack([self.fx * p[..., 0] / p[..., 2] + self.cx,
                         self.fy * p[..., 1] / p[..., 2] + self.cy], axis=-1)

    def to_dict(self) -> dict[str, float | int]:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "width": self.width, "height": self.height}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Intrinsics:
        try:
            return cls(float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]),
                       int(d["width"]), int(d["height"]))
        except (KeyError, TypeError, ValueError) as err:
            raise FileFormatError(f"bad intrinsics {d!r}: {err}") from err


@dataclass
class GroundTruth:
    """What a synthetic demonstration really did (robot frame, metres).

    ``segments`` are dicts ``{"label", "start", "end", "sub_action"}`` with inclusive frame
    indices; ``sub_actions`` are dicts ``{"label", "start", "end"}``.
    """

    B: np.ndarray
    I: np.ndarray  # noqa: E741 - the thesis's marker name
    T: np.ndarray
    segments: list[dict[str, Any]] = field(default_factory=list)
    sub_actions: list[dict[str, Any]] = field(default_factory=list)


@dataclass
class Demonstration:
    """An RGB-D recording of a human demonstration.

    Attributes:
        rgb: (N, H, W, 3) uint8 colour frames (RGB order).
        depth: (N, H, W) uint16 depth frames [mm], 0 where the sensor gave no reading.
        t: (N,) strictly increasing time stamps [s].
        intrinsics: the (registered) camera intrinsics shared by colour and depth.
        T_robot_camera: 4x4 transform from the (OpenCV: x right, y down, z forward) camera frame
            to the robot frame.
        truth: ground truth for synthetic demonstrations, else None.
        meta: free-form JSON-serialisable information (task, seed, noise model ...).
    """

    rgb: np.ndarray
    depth: np.ndarray
    t: np.ndarray
    intrinsics: Intrinsics
    T_robot_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    truth: GroundTruth | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.rgb = np.asarray(self.rgb)
        self.depth = np.asarray(self.depth)
        self.t = np.asarray(self.t, dtype=np.float64)
        self.T_robot_camera = np.asarray(self.T_robot_camera, dtype=np.float64)
        self.validate()

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def validate(self) -> None:
        """Raise :class:`InvalidDemonstration` when the frames, depth and stamps disagree."""
        n = self.t.shape[0] if self.t.ndim == 1 else -1
        if n < 1:
            raise InvalidDemonstration(f"t must be a non-empty 1-D array, got shape {self.t.shape}")
        if not np.all(np.isfinite(self.t)) or np.any(np.diff(self.t) <= 0):
            raise InvalidDemonstration("time stamps must be finite and strictly increasing")
        h, w = self.intrinsics.height, self.intrinsics.width
        if self.rgb.dtype != np.uint8 or self.rgb.shape != (n, h, w, 3):
            raise InvalidDemonstration(
                f"rgb must be uint8 of shape {(n, h, w, 3)} (frames, height, width, 3), "
                f"got {self.rgb.dtype} {self.rgb.shape}")
        if self.depth.size == 0 or self.depth.shape[0] != n:
            raise InvalidDemonstration(
                f"depth has {self.depth.shape[0] if self.depth.ndim else 0} frames, rgb has {n}: "
                "every colour frame needs an aligned depth frame")
        if self.depth.dtype != np.uint16 or self.depth.shape != (n, h, w):
            raise InvalidDemonstration(
                f"depth must be uint16 millimetres of shape {(n, h, w)} aligned with rgb, "
                f"got {self.depth.dtype} {self.depth.shape}")
        if self.T_robot_camera.shape != (4, 4) or not np.all(np.isfinite(self.T_robot_camera)):
            raise InvalidDemonstration("T_robot_camera must be a finite 4x4 matrix")
        if self.truth is not None:
            for name in ("B", "I", "T"):
                arr = np.asarray(getattr(self.truth, name), dtype=float)
                if arr.shape != (n, 3):
                    raise InvalidDemonstration(f"truth.{name} must have shape {(n, 3)}, got {arr.shape}")
                setattr(self.truth, name, arr)

    # ------------------------------------------------------------------ saving / loading
    def _header(self) -> dict[str, Any]:
        head: dict[str, Any] = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "n_frames": len(self),
            "t": [float(x) for x in self.t],
            "time_unit": "s",
            "depth_unit": "mm",
            "intrinsics": self.intrinsics.to_dict(),
            "T_robot_camera": self.T_robot_camera.tolist(),
            "rgb": DEFAULT_RGB_PATTERN,
            "depth": DEFAULT_DEPTH_PATTERN,
            "meta": self.meta,
        }
        if self.truth is not None:
            head["truth"] = {"segments": self.truth.segments, "sub_actions": self.truth.sub_actions,
                             "markers": "truth.npz", "marker_unit": "m", "frame": "robot"}
        return head

    def save(self, path: str | Path, png_compression: int = 1) -> Path:
        """Write the demonstration; a path ending in ``.npz`` gives one NPZ file, else a folder.

        Every file is written atomically; in a folder ``demo.json`` comes last, so a folder with
        a header is complete."""
        path = Path(path)
        if path.suffix == ".npz":
            arrays: dict[str, np.ndarray] = {
                "rgb": self.rgb, "depth": self.depth, "t": self.t,
                "T_robot_camera": self.T_robot_camera,
                "header": np.array(json.dumps(self._header())),
            }
            if self.truth is not None:
                arrays.update(truth_B=self.truth.B, truth_I=self.truth.I, truth_T=self.truth.T)
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(path, suffix=".npz") as tmp:
                np.savez_compressed(tmp, **arrays)
            return path
        (path / "rgb").mkdir(parents=True, exist_ok=True)
        (path / "depth").mkdir(parents=True, exist_ok=True)
        params = [cv2.IMWRITE_PNG_COMPRESSION, int(png_compression)]
        for k in range(len(self)):
            for name, image in ((DEFAULT_RGB_PATTERN % k, cv2.cvtColor(self.rgb[k], cv2.COLOR_RGB2BGR)),
                                (DEFAULT_DEPTH_PATTERN % k, self.depth[k])):
                with atomic_path(path / name, suffix=".png") as tmp:
                    if not cv2.imwrite(str(tmp), image, params):
                        raise OSError(f"could not write frame {k} into {path / name}")
        if self.truth is not None:
            with atomic_path(path / "truth.npz", suffix=".npz") as tmp:
                np.savez(tmp, B=self.truth.B, I=self.truth.I, T=self.truth.T)
        write_text(path / "demo.json", json.dumps(self._header(), indent=1))
        return path

    @classmethod
    def load(cls, path: str | Path, *, max_bytes: int = MAX_RECORDING_BYTES) -> Demonstration:
        """Read a demonstration folder (the format in the module docstring) or ``.npz`` file.

        ``max_bytes`` bounds the decoded frames; it is checked before anything is allocated.
        ROS bags and other recordings: :func:`manualbot.tracking.formats.load_recording`."""
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no demonstration at {path}")
        if path.is_file():
            return cls._load_npz(path, max_bytes)
        json_path = path / "demo.json"
        if not json_path.exists():
            raise FileFormatError(f"{path}: no demo.json (not a demonstration folder)")
        head = parse_header(read_json_file(json_path), str(json_path), path)
        intr = Intrinsics.from_dict(head.intrinsics)
        check_size(head.t.shape[0], intr.width, intr.height, max_bytes, str(path))
        rgb, depth = read_image_frames(path, head, intr.width, intr.height)
        if head.video is not None:
            rgb = read_video(path / head.video, head.t.shape[0], intr.width, intr.height)
        assert rgb is not None
        truth = None
        if head.truth is not None:
            truth = _load_truth(path / head.truth.get("markers", "truth.npz"), head, max_bytes)
        return cls(rgb, depth, head.t, intr, head.T_robot_camera, truth, head.meta)

    @classmethod
    def _load_npz(cls, path: Path, max_bytes: int) -> Demonstration:
        with NpzMembers(path) as z:
            head = parse_header(parse_json(z.read_text("header"), f"{path}: header"), f"{path}: header", None)
            intr = Intrinsics.from_dict(head.intrinsics)
            n, h, w = head.t.shape[0], intr.height, intr.width
            check_size(n, w, h, max_bytes, str(path))
            rgb = z.read("rgb", np.dtype(np.uint8), max_bytes, (n, h, w, 3))
            depth = z.read("depth", np.dtype(np.uint16), max_bytes, (n, h, w))
            t = z.read("t", np.dtype(np.float64), 8 * n, (n,))
            T = z.read("T_robot_camera", np.dtype(np.float64), 128, (4, 4))
            truth = None
            if head.truth is not None:
                B, I, T_ = (z.read(f"truth_{m}", np.dtype(np.float64), 24 * n, (n, 3)) for m in "BIT")  # noqa: E741
                truth = GroundTruth(B, I, T_, head.truth.get("segments", []), head.truth.get("sub_actions", []))
        return cls(rgb, depth, t, intr, T, truth, head.meta)


def _load_truth(path: Path, head: Header, max_bytes: int) -> GroundTruth:
    n = head.t.shape[0]
    if not path.exists():
        raise FileFormatError(f"{path.parent}: demo.json names ground truth {path.name}, which is missing")
    assert head.truth is not None
    with NpzMembers(path) as z:
        B, I, T = (z.read(m, np.dtype(np.float64), min(24 * n, max_bytes), (n, 3)) for m in "BIT")  # noqa: E741
    return GroundTruth(B, I, T, head.truth.get("segments", []), head.truth.get("sub_actions", []))
