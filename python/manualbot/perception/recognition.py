"""Object recognition and 6-DOF pose (thesis §4.4–4.5), composed of the existing stages.

For each cluster of :func:`~manualbot.perception.segment_objects`:

1. **match**: the ``k`` database views nearest by VFH (chi-squared), plus the
   ``per_label`` nearest views of every object, so that each label competes on geometry
   (views closer than ``min_view_angle`` to a chosen view of the same object are skipped);
2. **hypotheses**: per candidate view, the rolls about the view ray at the peaks of the CRH
   cross-correlation; the view is turned onto the cluster's ray, rolled, and its centroid moved
   onto the cluster's centroid, giving ``T_camera_object``;
3. **rank**: every hypothesis is scored cheaply on a subsample of the cluster (truncated
   quadratic kernel of the distance to the object's surface, looked up in a distance field
   built once per model);
4. **refine**: point-to-plane ICP of the cluster onto the object's surface model (coarse on a
   subsample, then fine on a larger one) — the best-ranked hypothesis first, the best-ranked of
   every object only when that one is not accepted;
5. **verify**: the score is the fraction of cluster points within ``inlier_distance`` of the
   model after ICP times the fraction of the model's visible points the cluster explains
   (z-buffered); the best hypothesis wins, and below ``min_score`` the label is ``"unknown"``.

Segmentation and steps 1-5 run in Rust (``pointcloud::pipeline``, ``pointcloud::recognize``):
:func:`recognize` is one call from a frame to its :class:`Detection` values (the clusters in
parallel, the GIL released); :meth:`ObjectDatabase.recognizer` prepares the models once. The
settings (``k``, ``rolls``, ..., ``min_score``) and their defaults are the Rust crate's
(:func:`recognition_defaults`); every function here shows them in its signature. Poses are
``T_camera_object`` (4x4, metres); with ``T_robot_camera`` also ``T_robot_object``.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable

import numpy as np

from manualbot import _core, limits
from manualbot.errors import InvalidInput, InvalidParameter

from .cloud import PointCloud
from .database import ObjectDatabase, describe_view
from .features import Frame, frame_arguments, segment_frame

__all__ = ["Detection", "recognize", "recognize_frame", "recognize_cluster", "recognition_defaults", "crh_rolls", "plot_matches",
           "UNKNOWN", "VARIANT_SEPARATOR"]

#: The label of a cluster that matches no object well enough.
UNKNOWN: str = _core.UNKNOWN
#: Separates an object's label from a variant (e.g. a size) in a database model name.
VARIANT_SEPARATOR: str = _core.VARIANT_SEPARATOR

#: A recognised (or unknown) object: a frozen value made in Rust, its arrays read-only.
#:
#: Attributes: ``label`` (``"unknown"`` when ``score < min_score``); ``pose`` ``(4, 4)``
#: ``T_camera_object`` of the best hypothesis, metres (NaN when none); ``score``: fraction of the
#: cluster's points within ``inlier_distance`` of the posed model times the fraction of the
#: model's visible points the cluster explains (``fitness`` × ``coverage``); ``cluster``: index
#: in the frame's clusters (-1 for a bare cluster); ``rmse`` of the inliers, metres;
#: ``best_label``: the best hypothesis's label even when ``label`` is unknown; ``view`` and
#: ``distance``: the database view that seeded it and its VFH distance; ``pose_robot``:
#: ``T_robot_object`` when ``T_robot_camera`` was given; ``points`` ``(M, 3)`` the cluster's
#: points (camera frame); ``indices``: its input-point indices (pixels ``v * width + u`` of an
#: organised frame); ``hypotheses``, ``icp_runs``: pose hypotheses ranked and ICP runs made;
#: ``model``: the database model (``LABEL@VARIANT`` gives label LABEL); ``position``: ``(3,)``
#: the object's origin; ``to_dict()``: a JSON-ready summary.
Detection = _core.Detection


def recognition_defaults() -> dict[str, object]:
    """``{setting: default}`` of every recognition setting, as the Rust crate defines them
    (``pointcloud::recognize::RecognitionParams``): ``k``, ``per_label`` (views taken by VFH,
    overall and per object), ``min_view_angle`` (radians), ``rolls`` (CRH peaks per view),
    ``rank_points``, ``per_object``, ``coarse_points``/``coarse_iterations``, ``refine``,
    ``fine_points``/``fine_iterations``/``fine_tolerance``, ``inlier_distance`` (metres),
    ``accept`` (a score that stops the search), ``coverage_radius`` (metres), ``focal`` and
    ``bin_pixels`` (pixels) and ``depth_tolerance`` (metres) of the coverage z-buffer,
    ``parallel``, and ``min_score`` (below it a detection is ``"unknown"``)."""
    return dict(_core.recognition_defaults())


def _with_settings(f: Callable) -> Callable:
    """Shows the recognition settings and their Rust defaults in ``f``'s signature (``f``
    takes them as ``**settings``, so they are written nowhere else)."""
    sig = inspect.signature(f)
    params = [p for p in sig.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
    rest = [p for p in sig.parameters.values() if p.kind is inspect.Parameter.VAR_KEYWORD]
    taken = {p.name for p in params}
    settings = [inspect.Parameter(k, inspect.Parameter.KEYWORD_ONLY, default=v) for k, v in recognition_defaults().items() if k not in taken]
    f.__signature__ = sig.replace(parameters=params + settings + rest)  # type: ignore[attr-defined]
    return f


def crh_rolls(scene_crh: np.ndarray, view_crh: np.ndarray, n: int = 2) -> np.ndarray:
    """Roll angles (radians, about the view ray) that best turn a view's CRH into the scene's:
    the ``n`` highest peaks of their circular cross-correlation (4° resolution)."""
    n = limits.count("n", n, 90)
    scene, view = (limits.array(name, h, np.float32, ndim=1, finite=True) for name, h in (("scene_crh", scene_crh), ("view_crh", view_crh)))
    if scene.shape != (90,) or view.shape != (90,):
        raise InvalidInput(f"CRHs must have 90 bins, got {scene.shape} and {view.shape}")
    return np.asarray(_core._pc_crh_rolls(scene, view, n), dtype=np.float64)


def _transform(name: str, T: object) -> list[list[float]] | None:
    """A finite (4, 4) transform (None stays None)."""
    if T is None:
        return None
    a = limits.array(name, T, np.float64, finite=True)
    if a.shape != (4, 4):
        raise InvalidInput(f"{name} must be a (4, 4) transform, got shape {a.shape}")
    return a.tolist()


def _plane(plane: np.ndarray | None) -> list[float] | None:
    """A support plane ``[a, b, c, d]`` (None, or NaN for none)."""
    if plane is None:
        return None
    pl = limits.array("plane", plane, np.float64).reshape(-1)
    if pl.shape != (4,):
        raise InvalidInput(f"plane must have 4 coefficients, got {pl.shape}")
    return [float(v) for v in pl] if np.isfinite(pl).all() else None


def _recognizer(db: ObjectDatabase, settings: dict[str, object]) -> _core.Recognizer:
    """The database's prepared recognizer, the settings checked first."""
    _core.check_recognition_settings(**settings)
    if not isinstance(db, ObjectDatabase):
        raise InvalidInput(f"db must be an ObjectDatabase, got {type(db).__name__}")
    if len(db) == 0:
        raise InvalidInput("the object database is empty")
    return db.recognizer()


@_with_settings
def recognize_cluster(
    points: np.ndarray,
    normals: np.ndarray | None,
    db: ObjectDatabase,
    T_robot_camera: np.ndarray | None = None,
    cluster: int = -1,
    plane: np.ndarray | None = None,
    plane_distance: float = 0.0,
    **settings: object,
) -> Detection:
    """Recognises one cluster (``points`` ``(N, 3)`` in the camera frame, sensor at the origin).

    Without ``normals`` the cluster is voxelized and its normals estimated as for the database.
    Runs in Rust (``pointcloud::recognize``, GIL released): every hypothesis (``rolls`` CRH rolls
    of each candidate view) is ranked on a subsample of the cluster against the object's
    distance field; the best-ranked one gets a coarse ICP (``coarse_points``, 3 ×
    ``inlier_distance``), the fine ICP (``fine_points``) and the verification, and is accepted alone when its score reaches
    ``accept`` (1.0: always go on). Otherwise the best-ranked hypotheses of every object
    (``per_object`` each) get a coarse ICP and the ``refine`` best the fine ICP and verification.
    ``plane`` / ``plane_distance``: the support plane removed by the segmentation and its inlier
    distance, so that the model's base is not expected in the cluster. A cluster too small for
    normals gives an ``"unknown"`` detection with score 0.
    """
    rec = _recognizer(db, settings)
    pts = limits.array("points", points, np.float32)
    if pts.size % 3:
        raise InvalidInput(f"points must have shape (N, 3), got {pts.shape}")
    pts = pts.reshape(-1, 3)
    try:
        d = describe_view(pts, db.settings, normals)
    except InvalidInput:
        return Detection(UNKNOWN, np.full((4, 4), np.nan), 0.0, limits.integer("cluster", cluster, -1), points=np.ascontiguousarray(pts))
    return rec.recognize_points(d["points"], d["vfh"], d["crh"], _plane(plane), limits.real("plane_distance", plane_distance, nonnegative=True),
                                _transform("T_robot_camera", T_robot_camera), limits.integer("cluster", cluster, -1), **settings)


@_with_settings
def recognize(
    cloud: PointCloud | np.ndarray,
    db: ObjectDatabase,
    T_robot_camera: np.ndarray | None = None,
    search: dict | None = None,
    gravity: bool = False,
    **keywords: object,
) -> list[Detection]:
    """Segments a frame (camera frame, sensor at the origin) and recognises every cluster, in
    one Rust call (the clusters in parallel, the GIL released).

    Clusters come from :func:`~manualbot.perception.segment_frame` with the database's voxel size and normal
    radius (its other keywords — ``up``, ``up_eps``, ``workspace``, ``split`` among them — are
    taken here too; ``gravity=True`` also hands it ``T_robot_camera``, so that the plane is the
    one under the robot's +z and a ``workspace`` is in the robot frame). The recognition
    settings (see :func:`recognize_cluster`) come as keywords or in the dict ``search``. Returns
    one :class:`Detection` per cluster, in cluster order (largest first). ``parallel=False``
    keeps segmentation and recognition on one thread.
    """
    if not isinstance(db, ObjectDatabase):
        raise InvalidInput(f"db must be an ObjectDatabase, got {type(db).__name__}")
    if search is not None and not isinstance(search, dict):
        raise InvalidParameter(f"search must be a dict of recognition settings, got {type(search).__name__}")
    names = recognition_defaults()
    settings = {k: v for k, v in keywords.items() if k in names} | (search or {})
    segment_kwargs = {k: v for k, v in keywords.items() if k not in names or k == "parallel"}  # parallel: both stages
    unknown = set(segment_kwargs) - set(inspect.signature(segment_frame).parameters)
    if unknown:
        raise InvalidParameter(f"unknown recognition parameters {sorted(unknown)} (neither segmentation nor recognition settings)")
    _core.check_recognition_settings(**settings)  # settings fail before the frame is segmented
    s = db.settings
    threshold = limits.real("plane_threshold", segment_kwargs.pop("plane_threshold", 0.01), positive=True)
    if gravity:
        if T_robot_camera is None:
            raise InvalidParameter("gravity=True needs T_robot_camera")
        segment_kwargs["T_robot_camera"] = T_robot_camera
    args = frame_arguments(cloud, voxel_size=s.voxel_size, normal_radius=s.normal_radius, plane_threshold=threshold,
                           vfh_size_component=s.vfh_size_component, **segment_kwargs)
    rec = _recognizer(db, settings)
    return list(_core._pc_recognize_scene(args, rec, 1.5 * threshold, _transform("T_robot_camera", T_robot_camera), **settings))


@_with_settings
def recognize_frame(
    frame: Frame,
    db: ObjectDatabase,
    T_robot_camera: np.ndarray | None = None,
    plane_distance: float = 0.015,
    **settings: object,
) -> list[Detection]:
    """Recognises the clusters of an already segmented :class:`~manualbot.perception.Frame` (one
    Rust call for all of them; ``plane_distance``: how far from the frame's support plane model
    points are not expected in a cluster, metres). See :func:`recognize_cluster`."""
    rec = _recognizer(db, settings)
    return list(rec.recognize_clusters(frame.clusters, _plane(frame.plane), limits.real("plane_distance", plane_distance, nonnegative=True),
                                       _transform("T_robot_camera", T_robot_camera), **settings))


def plot_matches(detections: list[Detection], db: ObjectDatabase, path: str | None = None):  # noqa: ANN201
    """Each detection's cluster with the posed model over it (camera x–y, metres), and the
    cluster's VFH against the matched view's (thesis Fig. 4.15). Returns the figure."""
    from manualbot.plots.figure import new_figure, save_figure

    n = max(len(detections), 1)
    fig = new_figure((3.2 * n, 6.0))
    axes = fig.subplots(2, n, squeeze=False)
    for i, d in enumerate(detections):
        top, bottom = axes[0, i], axes[1, i]
        top.scatter(d.points[:, 0], -d.points[:, 1], s=1, c="0.5", label="cluster")
        if d.view >= 0 and np.isfinite(d.pose).all():
            mp = db.models[db.labels[d.view]][0]
            w = mp @ d.pose[:3, :3].T + d.pose[:3, 3]
            w = w[(w[:, 2] < d.points[:, 2].max() + 0.01)]
            top.scatter(w[:, 0], -w[:, 1], s=0.3, c="tab:red", alpha=0.4, label="model")
            bottom.plot(db.vfh[d.view], color="tab:red", lw=0.8, label=f"view {d.view}")
        if len(d.points) >= 10:
            try:
                bottom.plot(describe_view(d.points, db.settings)["vfh"], color="0.3", lw=0.8, label="cluster")
            except InvalidInput:
                pass
        top.set_title(f"#{d.cluster} {d.label} ({d.score:.2f})", fontsize=9)
        top.set_aspect("equal")
        top.set_xlabel("camera x [m]", fontsize=7)
        top.set_ylabel("camera -y (up) [m]", fontsize=7)
        top.tick_params(labelsize=6)
        bottom.set_xlabel("VFH bin [index]", fontsize=7)
        bottom.set_ylabel("points in bin [%]", fontsize=7)
        bottom.tick_params(labelsize=6)
        bottom.legend(fontsize=6)
    if path is not None:
        save_figure(fig, path)  # atomic, exactly this name; closed like before
    return fig
