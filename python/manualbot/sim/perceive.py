"""Find the cup in the robot's RGB-D frame: recognition + pose (thesis ch. 4 on the Kinect frame).

Pipeline (all point-cloud work in ``manualbot.perception``, the Rust ``pointcloud`` crate):

1. the depth image -> organised cloud (camera frame) -> voxel grid, RANSAC table plane,
   Euclidean clusters, normals, VFH (``segment_frame``);
2. candidates: clusters whose world-frame size fits the cup (height and width within 30 %);
3. recognition: the candidate whose VFH is closest (chi-squared) to the cup's reference VFH and
   whose colour (mean RGB over the cluster's pixels) matches the cup's - the scene has look-alike
   cups in other colours;
4. pose: the cup's axis is the centroid of its top-surface points in the world x-y plane (the
   camera looks down, so the whole top disc is visible); its height is the top surface's.

The cup is rotationally symmetric, so yaw is not estimated (the side grasp does not need it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manualbot.errors import ExecutionError, InvalidInput
from manualbot.sim.scene import CUP_HEIGHT, CUP_RADIUS, CameraInfo


@dataclass
class CupModel:
    """What recognition compares against: reference VFH and colour, nominal size (m)."""

    vfh: np.ndarray | None
    rgb: np.ndarray  # (3,) mean colour 0..255
    radius: float = CUP_RADIUS
    height: float = CUP_HEIGHT


@dataclass
class Detection:
    """The recognised cup.

    Attributes:
        position: (3,) world position of the cup's axis at half its measured height (m).
        top_z: measured height of the top surface (m).
        vfh_distance: chi-squared distance of its VFH to the reference (lower = more alike).
        colour_distance: RGB distance of its mean colour to the reference (0..441).
        candidates: number of cup-sized clusters considered.
        clusters: number of clusters in the frame.
        timings: seconds per perception stage.
    """

    position: np.ndarray
    top_z: float
    vfh_distance: float
    colour_distance: float
    candidates: int
    clusters: int
    n_points: int
    pixel_indices: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, np.int64))
    timings: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"position_m": self.position.tolist(), "top_z_m": self.top_z, "vfh_chi2": self.vfh_distance,
                "colour_distance": self.colour_distance, "candidates": self.candidates, "clusters": self.clusters,
                "points": self.n_points, "timings_s": self.timings}


TABLE_BAND = 0.025  # m: points this close to the table top are ignored (noise on the plane)


def _clusters(depth: np.ndarray, camera: CameraInfo, depth_scale: float) -> tuple[list[Any], dict[str, float]]:
    from manualbot.perception import from_depth, segment_frame

    if depth.shape != (camera.height, camera.width):
        raise InvalidInput(f"depth is {depth.shape}, the camera makes {(camera.height, camera.width)}")
    cloud = from_depth(depth, camera.fx, camera.fy, camera.cx, camera.cy, depth_scale=depth_scale)
    # 2 cm plane band: at 1.3 m the Kinect's depth noise (2.85e-3 z^2) is ~5 mm
    frame = segment_frame(cloud, voxel_size=0.005, plane_threshold=0.02, cluster_tolerance=0.015, min_cluster_size=30)
    return frame.clusters, dict(frame.timings)


def _to_world(points: np.ndarray, camera: CameraInfo) -> np.ndarray:
    T = camera.T_world_camera
    return np.asarray(points, dtype=float) @ T[:3, :3].T + T[:3, 3]


def _size_ok(pw: np.ndarray, model: CupModel) -> bool:
    # robust extents: sensor noise leaves a few flying pixels on a cluster's rim
    top = float(np.percentile(pw[:, 2], 98))
    ext = np.percentile(pw[:, :2], 98, axis=0) - np.percentile(pw[:, :2], 2, axis=0)
    width = float(ext.max())
    return abs(top - model.height) < 0.3 * model.height and abs(width - 2 * model.radius) < 0.3 * 2 * model.radius


def _mean_colour(rgb: np.ndarray, idx: np.ndarray) -> np.ndarray:
    flat = rgb.reshape(-1, 3)
    return flat[idx].astype(float).mean(axis=0) if len(idx) else np.zeros(3)


def _axis(pw: np.ndarray) -> tuple[np.ndarray, float]:
    top = float(np.percentile(pw[:, 2], 98))
    sel = pw[pw[:, 2] > top - 0.008]
    c = sel[:, :2].mean(axis=0)
    return np.array([c[0], c[1], top / 2.0]), top


def reference_model(rgb: np.ndarray, depth: np.ndarray, camera: CameraInfo, cup_position: np.ndarray,
                    depth_scale: float = 1.0) -> CupModel:
    """Learn the cup's VFH and colour from a frame where its position is known (the model
    database entry; built once from the nominal scene)."""
    clusters, _ = _clusters(depth, camera, depth_scale)
    best, best_d = None, np.inf
    for c in clusters:
        pw = _to_world(c.points, camera)
        d = float(np.linalg.norm(pw[:, :2].mean(0) - np.asarray(cup_position, float)[:2]))
        if d < best_d:
            best, best_d = c, d
    if best is None or best_d > 0.03:
        raise ExecutionError("the reference frame shows no cluster at the cup's position")
    return CupModel(np.asarray(best.vfh, dtype=float), _mean_colour(rgb, np.asarray(best.indices)))


def locate_cup(rgb: np.ndarray, depth: np.ndarray, camera: CameraInfo, model: CupModel, depth_scale: float = 1.0,
               max_colour_distance: float = 60.0) -> Detection:
    """Recognise the cup among the frame's objects and estimate its position (see module doc).

    Args:
        rgb: (H, W, 3) uint8 image aligned with ``depth``.
        depth: (H, W) depth image; metres = raw * ``depth_scale`` (1.0 for float metres, 0.001
            for uint16 millimetres); 0 = no reading.
        camera: intrinsics and ``T_world_camera``.
        model: the cup's reference (see :func:`reference_model`).

    Raises:
        ExecutionError: no cup-like object is visible (occluded, out of view, wrong colour).
    """
    import time

    if rgb.shape[:2] != depth.shape:
        raise InvalidInput(f"rgb {rgb.shape[:2]} and depth {depth.shape} are not aligned")
    t0 = time.perf_counter()
    clusters, timings = _clusters(depth, camera, depth_scale)
    from manualbot.perception import chi_squared

    scored = []
    for c in clusters:
        pw = _to_world(c.points, camera)
        pw = pw[pw[:, 2] > TABLE_BAND]
        if len(pw) < 20 or not _size_ok(pw, model):
            continue
        col = float(np.linalg.norm(_mean_colour(rgb, np.asarray(c.indices)) - model.rgb))
        vd = float(chi_squared(np.asarray(c.vfh, float), model.vfh)) if model.vfh is not None else 0.0
        scored.append((col, vd, c, pw))
    timings["recognition"] = time.perf_counter() - t0 - sum(timings.values())
    matching = [s for s in scored if s[0] <= max_colour_distance]
    if not matching:
        raise ExecutionError(
            f"the cup is not visible: {len(clusters)} objects in the frame, {len(scored)} cup-sized, "
            f"none of the cup's colour"
        )
    # Shape (VFH) ranks the colour-matching candidates.
    col, vd, c, pw = min(matching, key=lambda s: (s[1], s[0]))
    pos, top = _axis(pw)
    return Detection(pos, top, vd, col, len(scored), len(clusters), int(len(c.points)), np.asarray(c.indices), timings)


__all__ = ["CupModel", "Detection", "locate_cup", "reference_model"]
