"""Point-cloud processing stages (PCL 1.13 semantics), each a function over ``(N, 3)`` arrays.

All lengths are metres. Every function accepts a :class:`PointCloud` or any ``(N, 3)`` array
(float32 is used as is, other dtypes are converted once); NaN/inf points are skipped. Long calls
run in Rust with the GIL released; ``parallel=False`` keeps a call on one thread.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from manualbot import _core, limits
from manualbot.errors import InvalidInput, InvalidParameter

from .cloud import PointCloud, as_points
from .scene import ConvexSplit, Workspace, scene_arguments

__all__ = [
    "voxel_down_sample", "segment_plane", "euclidean_clusters", "estimate_normals", "vfh", "crh",
    "chi_squared", "icp", "IcpResult", "Cluster", "Frame", "segment_frame", "segment_objects", "frame_arguments",
]

_MAX_SIZE = limits.MAX_SIZE


def _xyz(name: str, value: object) -> list[float]:
    """A point ``(x, y, z)`` in metres, finite."""
    a = limits.array(name, value, np.float64, finite=True).reshape(-1)
    if a.shape != (3,):
        raise InvalidInput(f"{name} must have 3 values, got {a.shape}")
    return [float(v) for v in a]


def voxel_down_sample(points: PointCloud | np.ndarray, voxel_size: float, return_inverse: bool = False):
    """One centroid per occupied voxel of edge ``voxel_size`` metres (PCL ``VoxelGrid``).

    Voxel indices use PCL's float32 ``floor(x * (1/leaf))`` with the grid at the origin, so the
    count equals PCL's. Voxels come in PCL's order (x fastest, then y, then z).

    Returns:
        ``(M, 3)`` float32 centroids; with ``return_inverse`` also ``(N,)`` int64: the voxel of
        every input point (-1 for non-finite points).
    """
    pts, inverse = _core._pc_voxel(as_points(points), limits.real("voxel_size", voxel_size, positive=True), bool(return_inverse))
    return (pts, inverse) if return_inverse else pts


def segment_plane(
    points: PointCloud | np.ndarray,
    distance_threshold: float,
    max_iterations: int = 1000,
    seed: int = 0,
    probability: float = 0.99,
    refine: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """The dominant plane by RANSAC (PCL ``SACSegmentation``, ``SACMODEL_PLANE``).

    Deterministic for a given ``seed``. With ``refine`` the plane is re-fitted to its inliers by
    least squares and the inliers re-selected (PCL ``setOptimizeCoefficients(true)``).

    Returns:
        ``coefficients`` ``(4,)`` float64 ``[a, b, c, d]`` of ``a x + b y + c z + d = 0`` with a unit
        normal oriented towards the origin's side (``d >= 0``), and ``inlier_indices`` int64
        ascending. With no plane to find (fewer than 3 points): NaN coefficients, no indices.
    """
    coef, inl = _core._pc_segment_plane(
        as_points(points), limits.real("distance_threshold", distance_threshold, positive=True),
        limits.count("max_iterations", max_iterations, limits.MAX_RANSAC_ITERATIONS, 1), limits.real("probability", probability),
        limits.integer("seed", seed, 0, limits.MAX_U64), bool(refine),
    )
    c = np.full(4, np.nan) if coef is None else np.asarray(coef, dtype=np.float64)
    return c, inl


def euclidean_clusters(
    points: PointCloud | np.ndarray, tolerance: float, min_size: int = 100, max_size: int | None = None
) -> list[np.ndarray]:
    """Euclidean clusters (PCL ``EuclideanClusterExtraction``): index arrays, largest first.

    Points closer than ``tolerance`` metres are connected; clusters of ``min_size`` to
    ``max_size`` points are returned, each index array ascending.
    """
    lo = limits.integer("min_size", min_size)
    hi = _MAX_SIZE if max_size is None else limits.integer("max_size", max_size)
    return list(_core._pc_clusters(as_points(points), limits.real("tolerance", tolerance, positive=True), lo, hi))


def estimate_normals(
    points: PointCloud | np.ndarray,
    radius: float | None = None,
    k: int | None = None,
    viewpoint: tuple[float, float, float] = (0.0, 0.0, 0.0),
    surface: PointCloud | np.ndarray | None = None,
    parallel: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Normals by PCA of each point's neighbourhood (PCL ``NormalEstimation``).

    Args:
        radius: neighbours closer than this, metres; ``k``: the k nearest; both: the k nearest
            within the radius. One of them is required.
        viewpoint: normals are flipped to face it, metres.
        surface: where neighbours are searched (default: ``points``).

    Returns:
        ``(N, 3)`` float32 unit normals and ``(N,)`` float32 curvature ``λ0/(λ0+λ1+λ2)``; NaN for
        points with fewer than 3 neighbours.
    """
    if radius is None and k is None:
        raise InvalidParameter("estimate_normals needs radius, k, or both")
    pts = as_points(points)
    surf = None if surface is None else as_points(surface, "surface")
    return _core._pc_normals(
        pts, limits.optional_real("radius", radius, positive=True),
        None if k is None else limits.count("k", k, limits.MAX_NEIGHBOURS, 3),
        _xyz("viewpoint", viewpoint), bool(parallel), surf,
    )


def vfh(
    points: PointCloud | np.ndarray,
    normals: np.ndarray,
    size_component: bool = False,
    viewpoint: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Viewpoint Feature Histogram, ``(308,)`` float32, PCL 1.13 layout and defaults.

    Bins: f1 ``[0:45]``, f2 ``[45:90]``, f3 ``[90:135]``, size ``[135:180]`` (zero unless
    ``size_component``, which fills it with normalized centroid distances), viewpoint
    ``[180:308]``. Matches PCL's ``VFHEstimation`` to float rounding.
    """
    return _core._pc_vfh(as_points(points), as_points(normals, "normals"), bool(size_component), _xyz("viewpoint", viewpoint))


def crh(points: PointCloud | np.ndarray, normals: np.ndarray, centroid: np.ndarray | None = None) -> np.ndarray:
    """Camera Roll Histogram, ``(90,)`` float32: the normalized real FFT of the 90-bin (4°)
    histogram of normal directions about the view ray through ``centroid`` (default: mean)."""
    c = None if centroid is None else _xyz("centroid", centroid)
    return _core._pc_crh(as_points(points), as_points(normals, "normals"), c)


def chi_squared(a: np.ndarray, b: np.ndarray) -> float:
    """Chi-squared distance ``Σ (a-b)²/(a+b)`` between histograms (FLANN's VFH metric)."""
    return float(_core._pc_chi_squared(limits.array("a", a, np.float32).reshape(-1), limits.array("b", b, np.float32).reshape(-1)))


#: Outcome of :func:`icp` (a frozen value made in Rust). Attributes: ``transform`` ``(4, 4)``
#: float64 ``T_target_source`` (maps source points onto the target; a read-only array), metres;
#: ``fitness`` the fraction of source points with a correspondence at the end; ``inlier_rmse``
#: the RMSE of those correspondences, metres; ``iterations`` run; ``converged`` whether a
#: convergence criterion was met before ``max_iterations``.
IcpResult = _core.IcpResult


class IcpTarget:
    """An ICP target prepared once — points, normals and kd-tree — for many :func:`icp` calls
    against the same model (e.g. one per pose hypothesis). ``normals`` are used for
    point-to-plane and generalized ICP; without them they are estimated (30 nearest neighbours)
    unless ``with_normals=False`` (point-to-point only)."""

    def __init__(self, points: PointCloud | np.ndarray, normals: np.ndarray | None = None, with_normals: bool = True) -> None:
        if normals is None and isinstance(points, PointCloud) and points.normals is not None:
            normals = points.normals
        self._core = _core.IcpTarget(as_points(points, "points"), None if normals is None else as_points(normals, "normals"), bool(with_normals))

    def __len__(self) -> int:
        return len(self._core)


def icp(
    source: PointCloud | np.ndarray,
    target: PointCloud | np.ndarray | IcpTarget,
    max_correspondence_distance: float,
    method: Literal["point_to_plane", "point_to_point", "generalized"] = "point_to_plane",
    max_iterations: int = 50,
    init: np.ndarray | None = None,
    target_normals: np.ndarray | None = None,
    transformation_epsilon: float = 1e-8,
    relative_rmse: float = 1e-7,
) -> IcpResult:
    """Iterative Closest Point aligning ``source`` onto ``target`` (points, or an
    :class:`IcpTarget` prepared once for many calls).

    Point-to-plane and ``"generalized"`` (GICP, Segal et al. 2009: each pair weighted by the
    inverse of the sum of the two points' surface covariances, flat along their normals; the
    source's normals come from its 20 nearest neighbours) use ``target_normals`` (or the target
    cloud's normals, or 30-NN normals it estimates). Stops when the increment is below
    ``transformation_epsilon`` (rad and m) or the inlier RMSE changes by less than
    ``relative_rmse`` (relative).

    Correspondences are exact nearest neighbours (reused while a point moves by less than half
    the gap to the next candidate). A source of more than 512 points is first aligned by an
    evenly strided subset of ~256 (at most half the iterations, until the increment is below
    1e-3 rad / 0.1 mm or the RMSE changes by < 0.1 %), then by all points under the criteria
    above, so the result is the full-resolution fixed point; ``iterations`` counts both phases.
    """
    if method not in ("point_to_plane", "point_to_point", "generalized"):
        raise InvalidParameter(f"method must be 'point_to_plane', 'point_to_point' or 'generalized', got {method!r}")
    if init is None:
        init_l = None
    else:
        init_a = limits.array("init", init, np.float64, finite=True)
        if init_a.shape != (4, 4):
            raise InvalidInput(f"init must be a (4, 4) transform, got shape {init_a.shape}")
        init_l = init_a.tolist()
    settings = (limits.real("max_correspondence_distance", max_correspondence_distance, positive=True), method,
                limits.count("max_iterations", max_iterations, limits.MAX_ICP_ITERATIONS, 1),
                limits.real("transformation_epsilon", transformation_epsilon, nonnegative=True),
                limits.real("relative_rmse", relative_rmse, nonnegative=True))
    if isinstance(target, IcpTarget):
        if target_normals is not None:
            raise InvalidInput("target_normals go into IcpTarget(points, normals), not into icp()")
        return _core._pc_icp_prepared(as_points(source, "source"), target._core, (init_l, *settings))
    else:
        if target_normals is None and isinstance(target, PointCloud) and target.normals is not None:
            target_normals = target.normals
    return _core._pc_icp(
        as_points(source, "source"), as_points(target, "target"),
        None if target_normals is None else as_points(target_normals, "target_normals"), (init_l, *settings),
    )


#: One object found by :func:`segment_frame` (a frozen value made in Rust; its arrays are
#: read-only views). Attributes: ``points`` ``(M, 3)`` float32 voxel centroids, metres;
#: ``normals`` ``(M, 3)`` float32 (radius search inside the cluster, facing the sensor);
#: ``curvature`` ``(M,)``; ``centroid``, ``bbox_min``, ``bbox_max`` ``(3,)`` metres; ``vfh``
#: ``(308,)``; ``crh`` ``(90,)``; ``indices`` int64 indices of the *input* points in this object
#: (for an organized frame: pixel ``v * width + u``). ``summary()`` is a JSON-ready summary.
Cluster = _core.Cluster


@dataclass
class Frame:
    """Everything :func:`segment_frame` found in one frame.

    Attributes:
        clusters: objects, largest first.
        plane: ``(4,)`` support plane ``[a, b, c, d]`` (NaN when none).
        plane_inliers: voxels on the plane.
        voxels: voxels after downsampling.
        timings: seconds per stage: ``voxel``, ``plane``, ``cluster``, ``features`` (and
            ``split``, the part of ``cluster`` the convexity split took, when asked for).
        workspace_points: input points inside the workspace box (None without one).
    """

    clusters: list[Cluster]
    plane: np.ndarray
    plane_inliers: int
    voxels: int
    timings: dict[str, float] = field(default_factory=dict)
    workspace_points: int | None = None


def segment_frame(
    cloud: PointCloud | np.ndarray,
    voxel_size: float = 0.005,
    plane_threshold: float = 0.01,
    cluster_tolerance: float = 0.02,
    min_cluster_size: int = 100,
    max_cluster_size: int | None = None,
    normal_radius: float = 0.03,
    viewpoint: tuple[float, float, float] = (0.0, 0.0, 0.0),
    plane_max_iterations: int = 1000,
    seed: int = 0,
    vfh_size_component: bool = False,
    parallel: bool = True,
    up: np.ndarray | tuple[float, float, float] | None = None,
    up_eps: float = float(np.radians(15.0)),
    workspace: Workspace | None = None,
    split: bool | ConvexSplit = False,
    T_robot_camera: np.ndarray | None = None,
) -> Frame:
    """Voxel grid → RANSAC support plane → Euclidean clusters → per-cluster normals, VFH, CRH.

    The same stages as :func:`voxel_down_sample`, :func:`segment_plane`,
    :func:`euclidean_clusters`, :func:`estimate_normals`, :func:`vfh` and :func:`crh` (thesis
    ch. 4, PCL reference parameters by default). ``min_cluster_size`` counts voxels.

    Scene priors (all off by default, which keeps the pipeline PCL's):

    - ``up``: gravity's up in the camera frame (default: the robot's +z when ``T_robot_camera``
      is given). The support plane is then RANSAC's best plane whose normal is within
      ``up_eps`` radians of it (PCL ``SACMODEL_PERPENDICULAR_PLANE``), and only points above it
      are objects — a wall or the floor beside the table can no longer be "the plane".
    - ``workspace``: a :class:`~manualbot.perception.scene.Workspace` box; points outside are
      ignored (in the robot frame when ``T_robot_camera`` is given).
    - ``split``: ``True`` or a :class:`~manualbot.perception.scene.ConvexSplit`: every
      Euclidean cluster is cut into convex segments (supervoxels joined by LCCP's convex
      connections), separating touching and stacked objects. Its ``colour_weight`` uses
      the cloud's colours.
    """
    args = _binding_arguments(**locals())
    clusters, plane, inliers, voxels, times, inside = _core._pc_segment_scene(args)
    split_asked = args[6] is not None
    names = ("voxel", "plane", "cluster", "features") + (("split",) if split_asked else ())
    timings = dict(zip(names, times[: len(names)], strict=True))
    return Frame(list(clusters), np.full(4, np.nan) if plane is None else np.asarray(plane), int(inliers), int(voxels), timings,
                 None if args[5] is None else int(inside))


def frame_arguments(cloud: PointCloud | np.ndarray, **segment_kwargs: object) -> tuple:
    """The checked positional arguments of the frame pipeline's binding (``points, rgba,
    segment, up, up_eps, workspace, split``) for :func:`segment_frame`'s keywords (its defaults
    for the rest)."""
    bound = inspect.signature(segment_frame).bind(cloud, **segment_kwargs)
    bound.apply_defaults()
    return _binding_arguments(**bound.arguments)


def _binding_arguments(*, cloud: PointCloud | np.ndarray, voxel_size: float, plane_threshold: float, cluster_tolerance: float,
                       min_cluster_size: int, max_cluster_size: int | None, normal_radius: float, viewpoint: tuple[float, float, float],
                       plane_max_iterations: int, seed: int, vfh_size_component: bool, parallel: bool, up: np.ndarray | tuple[float, float, float] | None,
                       up_eps: float, workspace: Workspace | None, split: bool | ConvexSplit, T_robot_camera: np.ndarray | None) -> tuple:
    pts = as_points(cloud)
    segment = (limits.real("voxel_size", voxel_size, positive=True), limits.real("plane_threshold", plane_threshold, positive=True),
               limits.count("plane_max_iterations", plane_max_iterations, limits.MAX_RANSAC_ITERATIONS, 1),
               limits.integer("seed", seed, 0, limits.MAX_U64),
               limits.real("cluster_tolerance", cluster_tolerance, positive=True), limits.integer("min_cluster_size", min_cluster_size),
               _MAX_SIZE if max_cluster_size is None else limits.integer("max_cluster_size", max_cluster_size),
               limits.real("normal_radius", normal_radius, positive=True), _xyz("viewpoint", viewpoint), bool(vfh_size_component),
               bool(parallel))
    scene = scene_arguments(up, up_eps, workspace, split, T_robot_camera)
    if scene is None:
        return pts, None, segment, None, float(up_eps), None, None
    rgba = None
    if isinstance(cloud, PointCloud) and cloud.colors is not None and scene[3] is not None and scene[3][4] > 0:
        c = cloud.colors.astype(np.uint32)
        rgba = np.ascontiguousarray((c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2], dtype=np.uint32)
    return (pts, rgba, segment, *scene)


def segment_objects(cloud: PointCloud | np.ndarray, **kwargs: object) -> list[Cluster]:
    """The objects on the support plane of a frame, largest first (see :func:`segment_frame`,
    whose keywords — ``up``, ``workspace``, ``split``, ``T_robot_camera`` among them — it takes)."""
    return segment_frame(cloud, **kwargs).clusters  # type: ignore[arg-type]


# segment_frame's defaults, written once, shown in segment_objects' signature too
segment_objects.__signature__ = inspect.signature(segment_frame).replace(return_annotation="list[Cluster]")  # type: ignore[attr-defined]
