"""Scene priors of the frame pipeline: which way is up, where the workspace is, and the convexity
split of touching objects (options of :func:`~manualbot.perception.segment_frame`).

Units: metres, radians. ``up`` is a direction in the camera frame (x right, y down, z forward);
``T_robot_camera`` (4x4, metres) gives it as the robot's +z and puts the workspace box in the
robot's frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from manualbot.errors import InvalidParameter

__all__ = ["Workspace", "ConvexSplit", "up_from_transform", "scene_arguments"]


@dataclass(frozen=True)
class Workspace:
    """An axis-aligned box (PCL ``CropBox`` / pass-through on each axis), metres.

    Points outside it are dropped before the voxel grid (they keep their index, so the pixel
    masks of an organized frame stay valid). The box is in the robot's frame when
    ``T_robot_camera`` is given, else in the camera frame. ``±inf`` leaves an axis open.
    """

    min: tuple[float, float, float]
    max: tuple[float, float, float]

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.min, float).reshape(-1), np.asarray(self.max, float).reshape(-1)
        if lo.shape != (3,) or hi.shape != (3,):
            raise InvalidParameter(f"workspace min and max need 3 values each, got {lo.size} and {hi.size}")
        if np.isnan(lo).any() or np.isnan(hi).any() or (lo > hi).any():
            raise InvalidParameter(f"workspace needs min <= max on every axis, got min {lo.tolist()} max {hi.tolist()}")
        object.__setattr__(self, "min", tuple(float(v) for v in lo))
        object.__setattr__(self, "max", tuple(float(v) for v in hi))

    @classmethod
    def from_limits(cls, limits: Sequence[float]) -> Workspace:
        """From ``(xmin, xmax, ymin, ymax, zmin, zmax)`` (the CLI's ``--workspace``)."""
        v = [float(x) for x in limits]
        if len(v) != 6:
            raise InvalidParameter(f"workspace needs 6 limits xmin xmax ymin ymax zmin zmax, got {len(v)}")
        return cls((v[0], v[2], v[4]), (v[1], v[3], v[5]))


@dataclass(frozen=True)
class ConvexSplit:
    """Splitting touching objects by local convexity (supervoxels + LCCP's convex connections,
    Stein et al. 2014; see the Rust module ``pointcloud::convexity``).

    Attributes:
        normal_radius: radius of the split's normals, metres.
        adjacency: points closer than this are neighbours, metres (about two voxel edges).
        seed_resolution: supervoxel seed spacing, metres.
        normal_weight: weight of ``1 - cos`` of the normal angle in the supervoxel distance.
        colour_weight: weight of the RGB distance / 255 (0: geometry only; needs colours).
        iterations: supervoxel growth passes.
        concavity_tolerance: normals closer than this join whatever the sign, radians.
        sanity: LCCP's sanity criterion (cut surfaces that only touch edge-on).
        min_segment_size: segments with fewer voxels join their largest neighbour.
    """

    normal_radius: float = 0.015
    adjacency: float = 0.0101
    seed_resolution: float = 0.03
    normal_weight: float = 4.0
    colour_weight: float = 0.0
    iterations: int = 2
    concavity_tolerance: float = float(np.radians(10.0))
    sanity: bool = True
    min_segment_size: int = 60

    def __post_init__(self) -> None:
        if self.iterations < 1 or self.min_segment_size < 0:
            raise InvalidParameter(f"iterations must be >= 1 and min_segment_size >= 0, got {self.iterations}, {self.min_segment_size}")

    def as_tuple(self) -> tuple:
        """The fields in the order the Rust binding takes them."""
        return (float(self.normal_radius), float(self.adjacency), float(self.seed_resolution), float(self.normal_weight),
                float(self.colour_weight), int(self.iterations), float(self.concavity_tolerance), bool(self.sanity),
                int(self.min_segment_size))


def up_from_transform(T_robot_camera: np.ndarray) -> np.ndarray:
    """The robot's +z (gravity up) in the camera frame: the third row of ``R_robot_camera``."""
    T = np.asarray(T_robot_camera, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise InvalidParameter(f"T_robot_camera must be a finite 4x4 matrix, got shape {T.shape}")
    return T[2, :3].copy()


def scene_arguments(
    up: Sequence[float] | np.ndarray | None,
    up_eps: float,
    workspace: Workspace | None,
    split: bool | ConvexSplit,
    T_robot_camera: np.ndarray | None,
) -> tuple | None:
    """``(up, up_eps, workspace, split)`` for the binding, or None when no prior is asked for
    (then the pipeline is PCL's)."""
    if up is None and T_robot_camera is not None:
        up = up_from_transform(T_robot_camera)
    u = None
    if up is not None:
        a = np.asarray(up, dtype=np.float64).reshape(-1)
        if a.shape != (3,) or not np.isfinite(a).all() or np.linalg.norm(a) == 0:
            raise InvalidParameter(f"up must be 3 finite numbers, not all zero, got {a.tolist()}")
        u = [float(v) for v in a]
    if not (np.isfinite(up_eps) and 0 < up_eps <= np.pi / 2):
        raise InvalidParameter(f"up_eps must be in (0, pi/2] radians, got {up_eps}")
    box = None
    if workspace is not None:
        tr = None if T_robot_camera is None else np.asarray(T_robot_camera, dtype=np.float64).reshape(4, 4).tolist()
        box = (list(workspace.min), list(workspace.max), tr)
    cs = ConvexSplit() if split is True else (split or None)
    if u is None and box is None and cs is None:
        return None
    return u, float(up_eps), box, None if cs is None else cs.as_tuple()
