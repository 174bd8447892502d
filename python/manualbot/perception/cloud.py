"""Point clouds: the :class:`PointCloud` container, PCD/PLY files and clouds from depth images.

Units are metres in the camera frame (x right, y down, z forward). Organized clouds keep invalid
pixels as NaN points, so ``points[v * width + u]`` is pixel ``(u, v)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from os import PathLike
from typing import Any, Literal

import numpy as np

from manualbot import _core, atomicio, limits
from manualbot.errors import InvalidInput, ModelNotFound

__all__ = ["PointCloud", "read_pcd", "write_pcd", "read_ply", "write_ply", "from_depth", "as_points"]


@dataclass
class PointCloud:
    """A point cloud with optional per-point attributes.

    Attributes:
        points: ``(N, 3)`` float32 positions, metres (NaN rows = invalid pixels).
        colors: ``(N, 3)`` uint8 RGB, or None.
        normals: ``(N, 3)`` float32 unit normals, or None.
        curvature: ``(N,)`` float32 surface curvature, or None.
        labels: ``(N,)`` uint32 labels (PCD ``label`` field), or None.
        width: columns of an organized cloud (N when unorganized).
        height: rows of an organized cloud (1 when unorganized).
        viewpoint: sensor pose ``tx ty tz qw qx qy qz`` (PCD ``VIEWPOINT``).
    """

    points: np.ndarray
    colors: np.ndarray | None = None
    normals: np.ndarray | None = None
    curvature: np.ndarray | None = None
    labels: np.ndarray | None = None
    width: int = -1
    height: int = 1
    viewpoint: np.ndarray = field(default_factory=lambda: np.array([0, 0, 0, 1, 0, 0, 0], dtype=np.float64))

    def __post_init__(self) -> None:
        self.points = as_points(self.points)
        n = len(self.points)
        self.width = limits.integer("width", self.width, -1)
        self.height = limits.integer("height", self.height, 0)
        if self.width < 0:
            self.width, self.height = n, 1
        if self.width * self.height != n:
            raise InvalidInput(f"width {self.width} x height {self.height} does not match {n} points")
        if self.colors is not None:
            self.colors = limits.array("colors", self.colors, np.uint8)
            if self.colors.shape != (n, 3):
                raise InvalidInput(f"colors must have shape ({n}, 3), got {self.colors.shape}")
        if self.normals is not None:
            self.normals = as_points(self.normals, "normals")
            if len(self.normals) != n:
                raise InvalidInput(f"normals has {len(self.normals)} rows for {n} points")
        for name in ("curvature", "labels"):
            value = getattr(self, name)
            if value is not None:
                arr = limits.array(name, value, np.float32 if name == "curvature" else np.uint32)
                if arr.shape != (n,):
                    raise InvalidInput(f"{name} must have shape ({n},), got {arr.shape}")
                setattr(self, name, arr)
        self.viewpoint = limits.array("viewpoint", self.viewpoint, np.float64, finite=True).reshape(-1)
        if self.viewpoint.shape != (7,):
            raise InvalidInput(f"viewpoint must have 7 values (tx ty tz qw qx qy qz), got {self.viewpoint.shape}")

    def __len__(self) -> int:
        return len(self.points)

    @property
    def is_organized(self) -> bool:
        """True for an image-shaped cloud (height > 1)."""
        return self.height > 1

    @property
    def finite_mask(self) -> np.ndarray:
        """``(N,)`` bool: rows whose x, y and z are all finite."""
        return np.isfinite(self.points).all(axis=1)

    def select(self, indices: np.ndarray) -> PointCloud:
        """An unorganized cloud of the given rows (all attributes kept)."""
        idx = np.asarray(indices)

        def take(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[idx]

        return PointCloud(
            self.points[idx], take(self.colors), take(self.normals), take(self.curvature), take(self.labels),
            viewpoint=self.viewpoint.copy(),
        )

    def to_open3d(self) -> Any:
        """This cloud as an ``open3d.geometry.PointCloud`` (``pip install open3d``).

        Points (m) and normals become float64, colours RGB in [0, 1]; every row is kept (NaN rows
        too, so indices still match; ``remove_non_finite_points()`` drops them). Open3D has no
        organized layout, curvature, labels or viewpoint: those stay behind.
        """
        o3d = _open3d()
        out = o3d.geometry.PointCloud()
        out.points = o3d.utility.Vector3dVector(self.points.astype(np.float64))
        if self.colors is not None:
            out.colors = o3d.utility.Vector3dVector(self.colors.astype(np.float64) / 255.0)
        if self.normals is not None:
            out.normals = o3d.utility.Vector3dVector(self.normals.astype(np.float64))
        return out

    @classmethod
    def from_open3d(cls, cloud: Any) -> PointCloud:
        """An unorganized PointCloud from an ``open3d.geometry.PointCloud`` (points in metres;
        colours in [0, 1] are rounded to uint8; normals kept)."""
        o3d = _open3d()
        if not isinstance(cloud, o3d.geometry.PointCloud):
            raise InvalidInput(f"expected an open3d.geometry.PointCloud, got {type(cloud).__name__}")
        points = np.asarray(cloud.points)
        colors = None
        if cloud.has_colors():
            rgb = np.asarray(cloud.colors)
            if not np.all(np.isfinite(rgb)) or rgb.min(initial=0.0) < 0.0 or rgb.max(initial=0.0) > 1.0:
                raise InvalidInput("open3d colours must be finite and within [0, 1]")
            colors = np.round(rgb * 255.0).astype(np.uint8)
        normals = np.asarray(cloud.normals) if cloud.has_normals() else None
        return cls(points, colors, normals)


def _open3d() -> Any:
    try:
        import open3d
    except ImportError as err:  # also an Open3D wheel whose system libraries are missing
        raise ModelNotFound(f"Open3D is not usable here ({err}): pip install open3d") from err
    return open3d


def as_points(points: object, name: str = "points") -> np.ndarray:
    """``points`` (a PointCloud or array-like ``(N, 3)``) as C-contiguous float32, copying only if needed."""
    if isinstance(points, PointCloud):
        return points.points
    arr = limits.array(name, points, np.float32)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidInput(f"{name} must have shape (N, 3), got {arr.shape}")
    return arr


def _from_file(f: _core.CloudFile) -> PointCloud:
    colors = None
    if f.rgba is not None:
        colors = np.stack([(f.rgba >> 16) & 0xFF, (f.rgba >> 8) & 0xFF, f.rgba & 0xFF], axis=1).astype(np.uint8)
    return PointCloud(f.points, colors, f.normals, f.curvature, f.labels, width=f.width, height=f.height,
                      viewpoint=np.asarray(f.viewpoint))


def _write(path: str | PathLike[str], cloud: PointCloud | np.ndarray, data: str, ply: bool) -> None:
    if not isinstance(cloud, PointCloud):
        cloud = PointCloud(cloud)
    rgba = None
    if cloud.colors is not None:
        c = cloud.colors.astype(np.uint32)
        rgba = np.ascontiguousarray((0xFF << 24) | (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2], dtype=np.uint32)
    if not isinstance(data, str):
        raise InvalidInput(f"data must be a format name, got {data!r}")
    # the Rust writer fills a fresh temporary beside the file; the rename publishes it whole
    with atomicio.atomic_path(path) as tmp:
        _core._pc_write(
            str(tmp), cloud.points, rgba, cloud.normals, cloud.curvature, cloud.labels,
            cloud.width, cloud.height, [float(v) for v in cloud.viewpoint], data, ply,
        )


def read_pcd(path: str | PathLike[str]) -> PointCloud:
    """Reads a PCD v0.7 file (``ascii``, ``binary`` or ``binary_compressed``).

    Fields read: ``x y z``, ``rgb``/``rgba``, ``normal_x normal_y normal_z``, ``curvature``,
    ``label``. Raises :class:`manualbot.errors.FileFormatError` (naming the file and the header
    field or byte offset) for a malformed or truncated file, ``FileNotFoundError`` if missing.
    """
    return _from_file(_core._pc_read(str(path), False))


def write_pcd(
    path: str | PathLike[str],
    cloud: PointCloud | np.ndarray,
    data: Literal["ascii", "binary", "binary_compressed"] = "binary_compressed",
) -> None:
    """Writes ``cloud`` (or an ``(N, 3)`` array) as PCD v0.7, PCL-readable; colours as packed ``rgba``."""
    _write(path, cloud, data, ply=False)


def read_ply(path: str | PathLike[str]) -> PointCloud:
    """Reads the vertices of a PLY file (``ascii`` or ``binary_little_endian``).

    Properties read: ``x y z``, ``nx ny nz``, ``red green blue [alpha]``, ``curvature``, ``label``;
    faces and other elements are skipped. Errors as :func:`read_pcd`.
    """
    return _from_file(_core._pc_read(str(path), True))


def write_ply(path: str | PathLike[str], cloud: PointCloud | np.ndarray, data: Literal["ascii", "binary"] = "binary") -> None:
    """Writes ``cloud`` (or an ``(N, 3)`` array) as PLY (organized clouds are written flat)."""
    _write(path, cloud, data, ply=True)


def from_depth(
    depth: np.ndarray, fx: float, fy: float, cx: float, cy: float, depth_scale: float = 0.001
) -> PointCloud:
    """An organized cloud from a depth image.

    Args:
        depth: ``(H, W)`` depth image in raw units (e.g. uint16 millimetres); 0, negative or
            non-finite pixels become NaN points.
        fx, fy: focal lengths, pixels.
        cx, cy: principal point, pixels.
        depth_scale: metres per raw unit (0.001 for millimetres).

    Returns:
        A ``H x W`` organized :class:`PointCloud` in the camera frame, metres.
    """
    d32 = limits.array("depth", depth, np.float32, ndim=2)
    d = d32
    pts = _core._pc_from_depth(d32, limits.real("fx", fx, positive=True), limits.real("fy", fy, positive=True),
                               limits.real("cx", cx), limits.real("cy", cy), limits.real("depth_scale", depth_scale, positive=True))
    return PointCloud(pts, width=d.shape[1], height=d.shape[0])
