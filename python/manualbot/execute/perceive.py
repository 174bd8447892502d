"""Find a loose object in the robot's RGB-D frame: recognition + 6-DOF pose (thesis ch. 4, robot side).

Pipeline (all point-cloud work in ``manualbot.perception``, the Rust ``pointcloud`` crate):

1. the object database is built once per run (:func:`object_database`) from the object's model
   in the task folder — a cylinder or a box of its declared size, as the camera sees it —
   virtually scanned from the hemisphere the Kinect looks from, labelled with the object's name;
2. the depth image -> organised cloud (camera frame) -> voxel grid, RANSAC table plane,
   Euclidean clusters, normals, VFH, CRH -> VFH matching, CRH-roll hypotheses, ICP and
   verification against the database (:func:`manualbot.perception.recognition.recognize`);
3. among the clusters recognised as the object, the ones of the object's declared colour (the
   scene may hold look-alikes of other colours; the nearest colour wins) and of its size — the cluster, in the recognised
   pose's frame, within the model's height and radius (+ :data:`SIZE_TOLERANCE`, robust
   percentiles): a taller, wider or longer look-alike of its colour is fitted by the model in part
   only —, posed with its base no lower than :data:`SINK_TOLERANCE` below the table (a shorter
   look-alike is fitted sunk into it), the best-scoring: its ``pose_robot`` is ``T_world_object``
   (position and orientation).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manualbot.errors import ExecutionError, InvalidInput
from manualbot.perception import from_depth
from manualbot.perception.database import ObjectDatabase, build_database
from manualbot.perception.meshes import box, can, read_mesh
from manualbot.perception.recognition import Detection as Recognition, recognize
from manualbot.robot.camera import CameraInfo
from manualbot.task_folder import ObjectSpec

#: Views per database object; the Kinect looks down on the table (elevations 0.35..1.45 rad).
DB_VIEWS = 40
#: Recognition score a cluster needs to be called the object. Seen from 1.3 m, nearly straight
#: down, a cup shows its top and a sliver of its side; depth noise and mixed pixels at the rim
#: leave ~15 % of the posed model's visible points unexplained even at the right pose.
MIN_SCORE = 0.6
#: m: how far beyond the model a recognised cluster may reach: the object itself reaches 4-8 mm
#: beyond (depth noise ~5 mm at 1.3 m, mixed pixels at its rim); a look-alike whose longest side is
#: 4 cm longer (what a task folder's same-coloured distractor must be) reaches 15-30 mm
SIZE_TOLERANCE = 0.012
SIZE_PERCENTILE = 95.0  # the cluster's top and radius: this percentile of its points (flying pixels do not count)
BASE_PERCENTILE = 1.0  # its bottom: the object's own points never lie below its base (the table band is cut away)
COLOUR_TIE = 10.0  # RGB distance within which candidates count as equally near the declared colour
#: m: how far below the table top (world z = 0) a recognised pose may put the object's base. A
#: shorter look-alike of the object's colour is fitted by the model sunk into the table (the
#: cluster lies inside the model, so its size does not tell them apart); the object itself
#: stands on the table or on something.
SINK_TOLERANCE = 0.015
# 2 cm plane band: at 1.3 m the Kinect's depth noise (2.85e-3 z^2) is ~5 mm
SEGMENT = {"plane_threshold": 0.02, "cluster_tolerance": 0.015, "min_cluster_size": 30}


@dataclass
class ObjectModel:
    """What recognition compares against: the object's database, its declared colour (0..255)
    and size (m)."""

    label: str
    db: ObjectDatabase
    rgb: np.ndarray
    height: float
    extent: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the model's z range and radius about its z axis (m)


@dataclass
class Detection:
    """A recognised object.

    Attributes:
        pose: ``(4, 4)`` ``T_world_object`` (origin at the centre of its base, z up), m.
        position: ``(3,)`` world position of the object's centre (half its height up), m.
        top_z: height of the object's top surface, m.
        score: recognition score (inlier fraction x model coverage, 0..1).
        colour_distance: RGB distance of its mean colour to the reference (0..441).
        candidates: clusters recognised as the object (any colour).
        clusters: clusters in the frame.
        n_points: voxels of its cluster.
        pixel_indices: its cluster's pixels ``v * width + u``.
        timings: seconds per perception stage.
    """

    pose: np.ndarray
    position: np.ndarray
    top_z: float
    score: float
    colour_distance: float
    candidates: int
    clusters: int
    n_points: int
    pixel_indices: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, np.int64))
    timings: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"pose_world": np.round(self.pose, 6).tolist(), "position_m": self.position.tolist(), "top_z_m": self.top_z,
                "score": self.score, "colour_distance": self.colour_distance, "candidates": self.candidates,
                "clusters": self.clusters, "points": self.n_points, "timings_s": self.timings}


def object_database(obj: ObjectSpec, views: int = DB_VIEWS) -> ObjectModel:
    """The object's database (see the module doc), built in a fraction of a second."""
    s = obj.shape
    if s.type == "cylinder":
        mesh = can(radius=s.radius, height=s.height)
    elif s.type == "box":
        mesh = box(s.size)
    else:
        assert s.mesh is not None
        mesh = read_mesh(s.mesh, scale=s.scale)
    db = build_database({obj.name: mesh}, views=views, min_elevation=0.35, max_elevation=np.pi / 2, distance=1.3)
    db.recognizer()  # prepared once for every frame of the run
    v = np.asarray(mesh.vertices, float)
    extent = (float(v[:, 2].min()), float(v[:, 2].max()), float(np.hypot(v[:, 0], v[:, 1]).max()))
    return ObjectModel(obj.name, db, np.asarray(obj.rgba[:3], float) * 255.0, obj.height, extent)


def size_excess(points_camera: np.ndarray, T_world_camera: np.ndarray, pose: np.ndarray, extent: tuple[float, float, float]) -> float:
    """How far (m) a cluster reaches beyond the posed model: below its base (at the
    :data:`BASE_PERCENTILE` of the cluster's points; a taller look-alike fitted at its top shows
    little side), above its top or out from its axis (at the :data:`SIZE_PERCENTILE`); 0 when inside."""
    pts = np.asarray(points_camera, float)
    if len(pts) == 0:
        return 0.0
    T = np.linalg.inv(np.asarray(pose, float)) @ np.asarray(T_world_camera, float)
    local = pts @ T[:3, :3].T + T[:3, 3]
    lo, hi, r = extent
    q = SIZE_PERCENTILE
    return max(0.0, lo - float(np.percentile(local[:, 2], BASE_PERCENTILE)), float(np.percentile(local[:, 2], q)) - hi,
               float(np.percentile(np.hypot(local[:, 0], local[:, 1]), q)) - r)


def _detections(depth: np.ndarray, camera: CameraInfo, depth_scale: float,
                db: ObjectDatabase) -> tuple[list[Recognition], dict[str, float]]:
    if depth.shape != (camera.height, camera.width):
        raise InvalidInput(f"depth is {depth.shape}, the camera makes {(camera.height, camera.width)}")
    t0 = time.perf_counter()
    cloud = from_depth(depth, camera.fx, camera.fy, camera.cx, camera.cy, depth_scale=depth_scale)
    t1 = time.perf_counter()
    dets = recognize(cloud, db, T_robot_camera=camera.T_world_camera, min_score=MIN_SCORE, **SEGMENT)  # type: ignore[arg-type]
    return dets, {"cloud": t1 - t0, "recognition": time.perf_counter() - t1}


def _mean_colour(rgb: np.ndarray, idx: np.ndarray) -> np.ndarray:
    flat = rgb.reshape(-1, 3)
    return flat[idx].astype(float).mean(axis=0) if len(idx) else np.zeros(3)


def colour_distance(seen: np.ndarray, declared: np.ndarray) -> float:
    """RGB distance (0..441) of a cluster's mean colour to an object's declared colour, after
    scaling the declared colour to the brightness it is seen at (within [0.6, 1.8]): a face lit
    from above looks brighter than its paint, a face turned away darker, with the same hue."""
    ref = np.asarray(declared, float)
    s = float(np.clip(np.dot(seen, ref) / max(float(np.dot(ref, ref)), 1e-9), 0.6, 1.8))
    return float(np.linalg.norm(np.asarray(seen, float) - np.clip(s * ref, 0.0, 255.0)))


def _centre(pose: np.ndarray, height: float) -> np.ndarray:
    return (pose @ np.array([0.0, 0.0, height / 2, 1.0]))[:3]


def locate_object(rgb: np.ndarray, depth: np.ndarray, camera: CameraInfo, model: ObjectModel, depth_scale: float = 1.0,
                  max_colour_distance: float = 50.0, near: np.ndarray | None = None, track_radius: float = 0.05) -> Detection:
    """Recognise the object among the frame's clusters and estimate its pose (see module doc).

    Args:
        rgb: (H, W, 3) uint8 image aligned with ``depth``.
        depth: (H, W) depth image; metres = raw * ``depth_scale`` (1.0 for float metres, 0.001
            for uint16 millimetres); 0 = no reading.
        camera: intrinsics and ``T_world_camera``.
        model: the object's database and colour (see :func:`object_database`).
        near: where the object was last seen (world, m): a candidate within ``track_radius`` of
            it is preferred to a better-scoring one elsewhere (the object is tracked).

    Raises:
        ExecutionError: the object is not visible (occluded, out of view, none of its colour).
    """
    if rgb.shape[:2] != depth.shape:
        raise InvalidInput(f"rgb {rgb.shape[:2]} and depth {depth.shape} are not aligned")
    dets, timings = _detections(depth, camera, depth_scale, model.db)
    cands = [(colour_distance(_mean_colour(rgb, d.indices), model.rgb), d) for d in dets if d.label == model.label]
    coloured = [c for c in cands if c[0] <= max_colour_distance]
    matching = [c for c in coloured if size_excess(c[1].points, camera.T_world_camera, c[1].pose_robot, model.extent) <= SIZE_TOLERANCE
                and float(np.asarray(c[1].pose_robot)[2, 3]) >= -SINK_TOLERANCE]
    if not matching:
        raise ExecutionError(
            f"the {model.label} is not visible: {len(dets)} objects in the frame, {len(cands)} recognised as "
            f"{model.label}, {len(coloured)} of its colour, none of its size standing on the table or on something"
        )
    def centre(d: Recognition) -> np.ndarray:
        return _centre(np.asarray(d.pose_robot, dtype=float), model.height)

    tracked = [] if near is None else [c for c in matching if np.linalg.norm(centre(c[1])[:2] - np.asarray(near)[:2]) < track_radius]
    pool = tracked or matching
    nearest = min(c[0] for c in pool)  # the nearest colour first: a look-alike of a near colour scores as well
    col, d = max((c for c in pool if c[0] <= nearest + COLOUR_TIE), key=lambda c: c[1].score)
    pose = np.asarray(d.pose_robot, dtype=float)
    top = float((pose @ np.array([0.0, 0.0, model.height, 1.0]))[2])
    return Detection(pose, _centre(pose, model.height), top, float(d.score), col, len(cands), len(dets), int(len(d.points)),
                     np.asarray(d.indices), timings)


__all__ = ["ObjectModel", "Detection", "object_database", "locate_object", "size_excess", "SIZE_TOLERANCE"]
