"""RGB-D demonstration recordings: camera intrinsics, frames, time stamps and (for synthetic
demonstrations) ground truth.

Two on-disk formats hold the same :class:`Demonstration`:

* a folder (the Kinect / Open3D convention)::

      DEMO_DIR/demo.json          format, version, time stamps [s], intrinsics, T_robot_camera,
                                  depth unit, meta, ground-truth segments
      DEMO_DIR/rgb/000000.png     8-bit RGB colour frames
      DEMO_DIR/depth/000000.png   16-bit depth frames in millimetres (0 = no reading)
      DEMO_DIR/truth.npz          (synthetic only) ground-truth marker centres B, I, T [m]

* one ``.npz`` file with the arrays ``rgb``, ``depth``, ``t``, ``T_robot_camera`` and a JSON
  header ``header`` (intrinsics, meta, truth segments) plus ``truth_B/I/T`` when present.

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

from manualbot.errors import FileFormatError, InvalidDemonstration, InvalidInput

FORMAT_NAME = "manualbot-demonstration"
FORMAT_VERSION = 1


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
            "meta": self.meta,
        }
        if self.truth is not None:
            head["truth"] = {"segments": self.truth.segments, "sub_actions": self.truth.sub_actions,
                             "markers": "truth.npz", "marker_unit": "m", "frame": "robot"}
        return head

    def save(self, path: str | Path, png_compression: int = 1) -> Path:
        """Write the demonstration; a path ending in ``.npz`` gives one NPZ file, else a folder."""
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
            np.savez_compressed(path, **arrays)
            return path
        (path / "rgb").mkdir(parents=True, exist_ok=True)
        (path / "depth").mkdir(parents=True, exist_ok=True)
        params = [cv2.IMWRITE_PNG_COMPRESSION, int(png_compression)]
        for k in range(len(self)):
            ok_c = cv2.imwrite(str(path / "rgb" / f"{k:06d}.png"),
                               cv2.cvtColor(self.rgb[k], cv2.COLOR_RGB2BGR), params)
            ok_d = cv2.imwrite(str(path / "depth" / f"{k:06d}.png"), self.depth[k], params)
            if not (ok_c and ok_d):
                raise OSError(f"could not write frame {k} into {path}")
        if self.truth is not None:
            np.savez(path / "truth.npz", B=self.truth.B, I=self.truth.I, T=self.truth.T)
        (path / "demo.json").write_text(json.dumps(self._header(), indent=1))
        return path

    @classmethod
    def load(cls, path: str | Path) -> Demonstration:
        """Read a demonstration folder or ``.npz`` file written by :meth:`save`."""
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no demonstration at {path}")
        if path.is_file():
            return cls._load_npz(path)
        head = _read_header(path / "demo.json")
        n = head["n_frames"]
        intr = Intrinsics.from_dict(head["intrinsics"])
        rgb = np.empty((n, intr.height, intr.width, 3), np.uint8)
        depth = np.empty((n, intr.height, intr.width), np.uint16)
        for k in range(n):
            c = cv2.imread(str(path / "rgb" / f"{k:06d}.png"), cv2.IMREAD_COLOR)
            d = cv2.imread(str(path / "depth" / f"{k:06d}.png"), cv2.IMREAD_UNCHANGED)
            if c is None:
                raise FileFormatError(f"{path}: colour frame {k} (rgb/{k:06d}.png) is missing or unreadable")
            if d is None:
                raise InvalidDemonstration(
                    f"{path}: depth frame {k} (depth/{k:06d}.png) is missing: every colour frame "
                    "needs an aligned depth frame")
            if c.shape[:2] != (intr.height, intr.width) or d.shape != (intr.height, intr.width):
                raise InvalidDemonstration(
                    f"{path}: frame {k} has colour {c.shape[1]}x{c.shape[0]} / depth "
                    f"{d.shape[1] if d.ndim > 1 else '?'}x{d.shape[0]}, intrinsics say "
                    f"{intr.width}x{intr.height}")
            if d.dtype != np.uint16:
                raise InvalidDemonstration(f"{path}: depth frame {k} is {d.dtype}, expected 16-bit millimetres")
            rgb[k] = cv2.cvtColor(c, cv2.COLOR_BGR2RGB)
            depth[k] = d
        truth = None
        if "truth" in head:
            tfile = path / head["truth"].get("markers", "truth.npz")
            if not tfile.exists():
                raise FileFormatError(f"{path}: demo.json names ground truth {tfile.name}, which is missing")
            with np.load(tfile) as z:
                truth = GroundTruth(z["B"], z["I"], z["T"], head["truth"].get("segments", []),
                                    head["truth"].get("sub_actions", []))
        return cls(rgb, depth, np.asarray(head["t"], float), intr,
                   np.asarray(head["T_robot_camera"], float), truth, head.get("meta", {}))

    @classmethod
    def _load_npz(cls, path: Path) -> Demonstration:
        try:
            with np.load(path, allow_pickle=False) as z:
                head = json.loads(str(z["header"]))
                _check_header(head, path)
                truth = None
                if "truth" in head:
                    truth = GroundTruth(z["truth_B"], z["truth_I"], z["truth_T"],
                                        head["truth"].get("segments", []),
                                        head["truth"].get("sub_actions", []))
                return cls(z["rgb"], z["depth"], z["t"], Intrinsics.from_dict(head["intrinsics"]),
                           z["T_robot_camera"], truth, head.get("meta", {}))
        except (KeyError, ValueError, OSError) as err:
            if isinstance(err, (InvalidDemonstration, FileFormatError)):
                raise
            raise FileFormatError(f"{path}: not a manualbot demonstration NPZ ({err})") from err


def _check_header(head: Any, path: Path) -> None:
    if not isinstance(head, dict) or head.get("format") != FORMAT_NAME:
        raise FileFormatError(f"{path}: not a {FORMAT_NAME} file")
    if head.get("version") != FORMAT_VERSION:
        raise FileFormatError(f"{path}: version {head.get('version')} unsupported (want {FORMAT_VERSION})")
    if head.get("depth_unit", "mm") != "mm":
        raise FileFormatError(f"{path}: depth unit {head.get('depth_unit')!r} unsupported (want 'mm')")
    for key in ("n_frames", "t", "intrinsics"):
        if key not in head:
            raise FileFormatError(f"{path}: header lacks {key!r}")
    if len(head["t"]) != head["n_frames"]:
        raise FileFormatError(f"{path}: {len(head['t'])} time stamps for {head['n_frames']} frames")


def _read_header(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise FileFormatError(f"{path.parent}: no demo.json (not a demonstration folder)")
    try:
        head = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise FileFormatError(f"{path}: invalid JSON ({err})") from err
    _check_header(head, path)
    head.setdefault("T_robot_camera", np.eye(4).tolist())
    return head
