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
   (:func:`model_coverage`); the best hypothesis wins, and below ``min_score`` the label is
   ``"unknown"``.

Steps 1-5 run in Rust (``pointcloud::recognize``), one call per frame with the clusters in
parallel and the GIL released; :meth:`ObjectDatabase.recognizer` prepares the models once.
Poses are ``T_camera_object`` (4x4, metres); with ``T_robot_camera`` also ``T_robot_object``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from manualbot import limits
from manualbot.errors import InvalidInput, InvalidParameter

from .cloud import PointCloud
from .database import ObjectDatabase, describe_view
from .features import Frame, estimate_normals, segment_frame

__all__ = ["Detection", "recognize", "recognize_frame", "recognize_cluster", "crh_rolls", "model_coverage", "plot_matches",
           "UNKNOWN"]

#: The label of a cluster that matches no object well enough.
UNKNOWN = "unknown"
#: Separates an object's label from a variant (e.g. a size) in a database model name.
VARIANT_SEPARATOR = "@"


@dataclass
class Detection:
    """A recognised (or unknown) object.

    Attributes:
        label: the object's label, or ``"unknown"`` when ``score < min_score``.
        pose: ``(4, 4)`` ``T_camera_object`` of the best hypothesis, metres.
        score: fraction of the cluster's points within ``inlier_distance`` of the posed model
            times the fraction of the model's visible points the cluster explains.
        cluster: index of the cluster in ``segment_objects``'s list (-1 for a bare cluster).
        rmse: RMS distance of those inliers, metres.
        best_label: the best hypothesis's label even when ``label`` is ``"unknown"``.
        view: database view that seeded the best hypothesis.
        distance: its VFH distance.
        pose_robot: ``T_robot_object`` when ``T_robot_camera`` was given.
        points: ``(M, 3)`` the cluster's points (camera frame), for plots.
        indices: the cluster's input-point indices (pixels ``v * width + u`` of an organised
            frame) when it came from :func:`recognize`.
        fitness, coverage: the two factors of ``score``.
        hypotheses, icp_runs: pose hypotheses ranked and ICP runs made for this cluster.
        model: the database model of the best hypothesis; a model named ``LABEL@VARIANT``
            (one object at several sizes, ``manualbot db build --variant``) gives ``label`` and
            ``best_label`` LABEL.
    """

    label: str
    pose: np.ndarray
    score: float
    cluster: int = -1
    rmse: float = float("nan")
    best_label: str = UNKNOWN
    view: int = -1
    distance: float = float("nan")
    pose_robot: np.ndarray | None = None
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32), repr=False)
    indices: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False)
    fitness: float = float("nan")
    coverage: float = float("nan")
    hypotheses: int = 0
    icp_runs: int = 0
    model: str = ""

    @property
    def position(self) -> np.ndarray:
        """``(3,)`` the object's origin in the camera frame, metres."""
        return self.pose[:3, 3].copy()

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        d = {"label": self.label, "best_label": self.best_label, "model": self.model, "score": round(self.score, 4),
             "rmse": None if not np.isfinite(self.rmse) else round(self.rmse, 6), "cluster": self.cluster,
             "view": self.view, "pose": np.round(self.pose, 6).tolist()}
        if self.pose_robot is not None:
            d["pose_robot"] = np.round(self.pose_robot, 6).tolist()
        return d


def _spectrum(h: np.ndarray) -> np.ndarray:
    h = np.asarray(h, dtype=np.float64)
    x = np.zeros(46, complex)
    x[0], x[45] = h[0], h[89]
    x[1:45] = h[1:89:2] + 1j * h[2:89:2]
    return x


def crh_rolls(scene_crh: np.ndarray, view_crh: np.ndarray, n: int = 2) -> np.ndarray:
    """Roll angles (radians, about the view ray) that best turn a view's CRH into the scene's:
    the ``n`` highest peaks of their circular cross-correlation (4° resolution)."""
    n = limits.count("n", n, 90)
    scene, view = (limits.array(name, h, np.float64, ndim=1, finite=True) for name, h in (("scene_crh", scene_crh), ("view_crh", view_crh)))
    if scene.shape != (90,) or view.shape != (90,):
        raise InvalidInput(f"CRHs must have 90 bins, got {scene.shape} and {view.shape}")
    corr = np.fft.irfft(_spectrum(scene) * np.conj(_spectrum(view)), 90)
    peaks = np.flatnonzero((corr >= np.roll(corr, 1)) & (corr >= np.roll(corr, -1)))
    peaks = peaks[np.argsort(-corr[peaks], kind="stable")][:n]
    return np.radians(peaks * 4.0)


def _ray_to_z(c: np.ndarray) -> np.ndarray:
    """The rotation CRH uses: the view ray through ``c`` onto +z (minimal rotation)."""
    c = np.asarray(c, dtype=np.float64)
    pn = -c / max(np.linalg.norm(c), 1e-30)
    axis = np.array([pn[1], -pn[0], 0.0])
    an = np.linalg.norm(axis)
    if an == 0:
        return np.eye(3)
    k = axis / an
    ang = -np.arcsin(min(an, 1.0))
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K


def _rz(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def model_coverage(
    model_points: np.ndarray, pose: np.ndarray, cluster_points: np.ndarray, radius: float = 0.012,
    focal: float = 525.0, bin_pixels: int = 4, depth_tolerance: float = 0.01,
    plane: np.ndarray | None = None, plane_distance: float = 0.0,
) -> float:
    """Fraction of the posed model's *visible* points that the cluster explains.

    The model (object frame) is moved by ``pose`` (``T_camera_object``) and z-buffered in bins of
    ``bin_pixels`` pixels of a ``focal``-pixel camera; points within ``depth_tolerance`` metres
    of their bin's nearest one are visible. A visible point is explained when at least 3 cluster
    points lie within ``radius`` metres (the radius search of :func:`estimate_normals`). A wrong
    object that merely contains the cluster (a ball on a box face) leaves much of itself
    unexplained. Model points closer than ``plane_distance`` to ``plane`` (``[a, b, c, d]``,
    the support plane the segmentation removed) are not counted.
    """
    pose = _transform("pose", pose)
    radius = limits.real("radius", radius, positive=True)
    focal, bins = limits.real("focal", focal, positive=True), limits.real("bin_pixels", bin_pixels, positive=True)
    depth_tolerance = limits.real("depth_tolerance", depth_tolerance, nonnegative=True)
    plane_distance = limits.real("plane_distance", plane_distance, nonnegative=True)
    pl = _plane(plane)
    model = limits.array("model_points", model_points, np.float64, finite=True)
    cluster = limits.array("cluster_points", cluster_points, np.float32)
    if model.ndim != 2 or model.shape[1] != 3 or cluster.ndim != 2 or cluster.shape[1] != 3:
        raise InvalidInput(f"model and cluster points must have shape (N, 3), got {model.shape} and {cluster.shape}")
    bin_pixels = bins
    with np.errstate(over="ignore", invalid="ignore"):
        P = (model @ pose[:3, :3].T + pose[:3, 3]).astype(np.float32)
    P = P[np.isfinite(P).all(axis=1)]
    P = P[P[:, 2] > 1e-3]
    if pl is not None and plane_distance > 0:
        P = P[np.abs(P @ np.asarray(pl[:3], np.float32) + np.float32(pl[3])) > plane_distance]
    if len(P) == 0:
        return 0.0
    u = np.floor(focal * P[:, 0] / P[:, 2] / bin_pixels).astype(np.int64)
    v = np.floor(focal * P[:, 1] / P[:, 2] / bin_pixels).astype(np.int64)
    key = (u - u.min()) * (v.max() - v.min() + 1) + (v - v.min())
    order = np.lexsort((P[:, 2], key))
    ks = key[order]
    first = np.r_[True, ks[1:] != ks[:-1]]
    zmin = np.empty(len(P), np.float32)
    zmin[order] = P[order[first], 2][np.cumsum(first) - 1]
    visible = np.ascontiguousarray(P[P[:, 2] <= zmin + depth_tolerance])
    nrm, _ = estimate_normals(visible, radius=radius, surface=cluster)
    return float(np.isfinite(nrm[:, 0]).mean())


def _detection(r: dict | None, db: ObjectDatabase, pts: np.ndarray, cluster: int, min_score: float,
               T_robot_camera: np.ndarray | None, indices: np.ndarray | None = None) -> Detection:
    if r is None:
        return Detection(UNKNOWN, np.full((4, 4), np.nan), 0.0, cluster, points=pts,
                         indices=np.zeros(0, np.int64) if indices is None else indices)
    model = list(db.models)[r["object"]]
    lab = model.split(VARIANT_SEPARATOR)[0]
    pose = np.asarray(r["pose"], dtype=np.float64)
    score = float(r["score"])
    pose_robot = None if T_robot_camera is None else _transform("T_robot_camera", T_robot_camera) @ pose
    return Detection(lab if score >= min_score else UNKNOWN, pose, score, cluster, float(r["rmse"]), lab, int(r["view"]),
                     float(r["distance"]), pose_robot, pts, np.zeros(0, np.int64) if indices is None else indices,
                     float(r["fitness"]), float(r["coverage"]), int(r["hypotheses"]), int(r["icp_runs"]), model)


_COUNT_LIMITS = {
    "k": limits.MAX_HYPOTHESES, "per_label": limits.MAX_HYPOTHESES, "refine": limits.MAX_HYPOTHESES,
    "per_object": limits.MAX_HYPOTHESES, "rolls": 90, "rank_points": limits.MAX_RECOGNITION_POINTS,
    "coarse_points": limits.MAX_RECOGNITION_POINTS, "fine_points": limits.MAX_RECOGNITION_POINTS,
    "coarse_iterations": limits.MAX_RECOGNITION_ITERATIONS, "fine_iterations": limits.MAX_RECOGNITION_ITERATIONS,
}
_REALS = ("min_view_angle", "accept", "inlier_distance", "fine_tolerance", "coverage_radius", "focal", "bin_pixels",
          "depth_tolerance")


def _search_params(k: int, rolls: int, refine: int, per_label: int, min_view_angle: float, accept: float,
                   inlier_distance: float, search: dict) -> dict:
    """The recognition settings checked for type and against :mod:`manualbot.limits`."""
    # the named settings may come in ``search`` too (it overrides them: recognize() passes it on)
    unknown = set(search) - {"rank_points", "coarse_points", "fine_points", "per_object", "coarse_iterations", "fine_iterations", "fine_tolerance",
                             "coverage_radius", "focal", "bin_pixels", "depth_tolerance", "parallel",
                             "rolls", "refine", "per_label", "min_view_angle", "accept", "inlier_distance"}
    if unknown:
        raise InvalidParameter(f"unknown recognition parameters {sorted(unknown)}")
    given = {"k": k, "rolls": rolls, "refine": refine, "per_label": per_label, "min_view_angle": min_view_angle,
             "accept": accept, "inlier_distance": inlier_distance, **search}
    out: dict[str, object] = {}
    for name, v in given.items():
        if name in _COUNT_LIMITS:
            out[name] = limits.count(name, v, _COUNT_LIMITS[name])
        elif name in _REALS:
            out[name] = limits.real(name, v)
        elif not isinstance(v, bool | np.bool_):
            raise InvalidParameter(f"parallel must be true or false, got {v!r}")
        else:
            out[name] = bool(v)
    return out


def recognize_cluster(
    points: np.ndarray,
    normals: np.ndarray | None,
    db: ObjectDatabase,
    k: int = 5,
    rolls: int = 4,
    refine: int = 3,
    per_label: int = 3,
    min_view_angle: float = np.radians(20.0),
    accept: float = 0.9,
    inlier_distance: float = 0.008,
    min_score: float = 0.9,
    vfh: np.ndarray | None = None,
    crh: np.ndarray | None = None,
    T_robot_camera: np.ndarray | None = None,
    cluster: int = -1,
    plane: np.ndarray | None = None,
    plane_distance: float = 0.0,
    **search: object,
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
    distance, so that the model's base is not expected in the cluster. Further keywords
    (``rank_points``, ``coarse_points``, ``fine_points``, ``per_object``, ``coarse_iterations``,
    ``fine_iterations``, ``fine_tolerance``, ``coverage_radius``, ``focal``, ``bin_pixels``, ``depth_tolerance``,
    ``parallel``) tune the search. A cluster too small for normals gives an ``"unknown"``
    detection with score 0.
    """
    params = _search_params(k, rolls, refine, per_label, min_view_angle, accept, inlier_distance, search)
    if len(db) == 0:
        raise InvalidInput("the object database is empty")
    min_score = limits.real("min_score", min_score)
    pts = limits.array("points", points, np.float32)
    if pts.size % 3:
        raise InvalidInput(f"points must have shape (N, 3), got {pts.shape}")
    pts = pts.reshape(-1, 3)
    try:
        if vfh is None or crh is None or normals is None:
            d = describe_view(pts, db.settings, normals)
            pts, vfh, crh = d["points"], d["vfh"], d["crh"]
        else:
            nrm = limits.array("normals", normals, np.float32)
            if nrm.shape != pts.shape:
                raise InvalidParameter(f"normals must have the shape of points {pts.shape}, got {nrm.shape}")
            ok = np.isfinite(nrm).all(axis=1) & np.isfinite(pts).all(axis=1)
            pts = pts[ok]
            if len(pts) < 10:
                raise InvalidInput("cluster too small")
    except InvalidInput:
        return Detection(UNKNOWN, np.full((4, 4), np.nan), 0.0, cluster, points=pts)
    pl = _plane(plane)
    (r,) = db.recognizer().recognize([(np.ascontiguousarray(pts), _f32(vfh, "vfh"), _f32(crh, "crh"))], pl,
                                     limits.real("plane_distance", plane_distance, nonnegative=True), **params)
    return _detection(r, db, pts, cluster, min_score, T_robot_camera)


def _f32(a: np.ndarray, name: str = "histogram") -> np.ndarray:
    return limits.array(name, a, np.float32).reshape(-1)


def _transform(name: str, T: object) -> np.ndarray:
    """A finite (4, 4) transform."""
    a = limits.array(name, T, np.float64, finite=True)
    if a.shape != (4, 4):
        raise InvalidInput(f"{name} must be a (4, 4) transform, got shape {a.shape}")
    return a


def _plane(plane: np.ndarray | None) -> list[float] | None:
    """A support plane ``[a, b, c, d]`` (None, or NaN for none)."""
    if plane is None:
        return None
    pl = limits.array("plane", plane, np.float64).reshape(-1)
    if pl.shape != (4,):
        raise InvalidInput(f"plane must have 4 coefficients, got {pl.shape}")
    return [float(v) for v in pl] if np.isfinite(pl).all() else None


def recognize(
    cloud: PointCloud | np.ndarray,
    db: ObjectDatabase,
    k: int = 5,
    T_robot_camera: np.ndarray | None = None,
    min_score: float = 0.9,
    search: dict | None = None,
    gravity: bool = False,
    **segment_kwargs: object,
) -> list[Detection]:
    """Segments a frame (camera frame, sensor at the origin) and recognises every cluster.

    Clusters come from :func:`~manualbot.perception.segment_frame` with the database's voxel size and normal
    radius (other keywords — ``up``, ``up_eps``, ``workspace``, ``split`` among them — are passed
    on; ``gravity=True`` also hands it ``T_robot_camera``, so that the plane is the one under the
    robot's +z and a ``workspace`` is in the robot frame); all clusters are then recognised in one
    Rust call, in parallel (see :func:`recognize_cluster`; ``search`` holds its tuning
    keywords). Returns one :class:`Detection` per cluster, in cluster order (largest first).
    """
    if not isinstance(db, ObjectDatabase):
        raise InvalidInput(f"db must be an ObjectDatabase, got {type(db).__name__}")
    if search is not None and not isinstance(search, dict):
        raise InvalidParameter(f"search must be a dict of recognition settings, got {type(search).__name__}")
    _search_params(k, 4, 3, 3, 0.0, 0.9, 0.008, search or {})  # settings fail before the frame is segmented
    s = db.settings
    threshold = limits.real("plane_threshold", segment_kwargs.pop("plane_threshold", 0.01), positive=True)
    if gravity:
        if T_robot_camera is None:
            raise InvalidParameter("gravity=True needs T_robot_camera")
        segment_kwargs["T_robot_camera"] = T_robot_camera
    frame = segment_frame(cloud, voxel_size=s.voxel_size, normal_radius=s.normal_radius, plane_threshold=threshold,
                          vfh_size_component=s.vfh_size_component, **segment_kwargs)  # type: ignore[arg-type]
    return recognize_frame(frame, db, k=k, T_robot_camera=T_robot_camera, min_score=min_score, plane_distance=1.5 * threshold,
                           **(search or {}))


def recognize_frame(
    frame: Frame,
    db: ObjectDatabase,
    k: int = 5,
    T_robot_camera: np.ndarray | None = None,
    min_score: float = 0.9,
    plane_distance: float = 0.015,
    rolls: int = 4,
    refine: int = 3,
    per_label: int = 3,
    min_view_angle: float = np.radians(20.0),
    accept: float = 0.9,
    inlier_distance: float = 0.008,
    **search: object,
) -> list[Detection]:
    """Recognises the clusters of an already segmented :class:`~manualbot.perception.Frame` (one
    Rust call for all of them; ``plane_distance``: how far from the frame's support plane model
    points are not expected in a cluster, metres). See :func:`recognize_cluster`."""
    params = _search_params(k, rolls, refine, per_label, min_view_angle, accept, inlier_distance, search)
    if len(db) == 0:
        raise InvalidInput("the object database is empty")
    min_score = limits.real("min_score", min_score)
    plane_distance = limits.real("plane_distance", plane_distance, nonnegative=True)
    kept, queries = [], []
    for c in frame.clusters:
        ok = np.isfinite(c.normals).all(axis=1) & np.isfinite(c.points).all(axis=1)
        pts = np.ascontiguousarray(c.points[ok], np.float32)
        kept.append(pts)
        queries.append((pts, _f32(c.vfh), _f32(c.crh)))
    pl = _plane(frame.plane)
    out = db.recognizer().recognize(queries, pl, plane_distance, **params) if queries else []
    return [_detection(r if len(kept[i]) >= 10 else None, db, kept[i], i, min_score, T_robot_camera, np.asarray(c.indices))
            for i, (r, c) in enumerate(zip(out, frame.clusters, strict=True))]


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
