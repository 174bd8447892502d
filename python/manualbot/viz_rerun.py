"""Rerun recordings (``.rrd`` files, https://rerun.io) of what manualbot saw and did.

A recording is written to a file, no viewer needed (open it later with ``rerun run.rrd``). It
needs the ``viz`` extra (``pip install 'manualbot[viz]'``, the ``rerun-sdk`` package); without
it every function here raises :class:`~manualbot.errors.ModelNotFound`.

Entities (world frame, metres, z up; the camera's optical frame x right, y down, z forward):

A run's recording (:func:`manualbot.sim.rerun_run.record_run`, ``manualbot run --rerun``):

- ``world/camera``: the robot's camera pose, ``image`` (RGB, pinhole), ``depth`` (m) and
  ``cloud`` (the depth frame's points, coloured, in the camera frame under the camera's pose);
- ``world/perception/plane`` and ``world/perception/cluster_NN``: the segmentation of that frame
  (the support plane's points, each Euclidean cluster with its recognised label and score);
- ``world/perception/detections``: the posed objects (boxes at their model's extent, axes);
- ``world/demonstration/hand``: the tracked glove markers B, I, T over the ``demo_time``
  timeline, and the whole hand path;
- ``world/robot/plan/NN-skill``: the TCP path each skill planned (DMP rollouts, min-jerk
  motions), shown from the skill's start on ``sim_time``;
- ``world/robot/tcp`` (the TCP's path so far), ``world/robot/arm`` (the arm's joint frames as a
  line strip, from the joint angles by forward kinematics), ``robot/joints/<joint>`` (rad,
  measured and ``_cmd`` commanded) and ``robot/gripper`` (m), all over ``sim_time``.

A frame's (:func:`record_frame`, ``manualbot perceive/recognize --rerun``): ``world/cloud``,
``world/perception/plane``, ``world/perception/cluster_NN``, ``world/perception/detections``
(camera frame).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from manualbot.atomicio import atomic_path
from manualbot.errors import FileFormatError, InvalidInput, ModelNotFound
from manualbot.perception import from_depth

#: Timeline of a run (simulated seconds) and of the demonstration (its own seconds).
RUN_TIME = "sim_time"
DEMO_TIME = "demo_time"
#: Cluster colours (RGB, 0..255), cycled.
PALETTE = np.array([[230, 25, 75], [60, 180, 75], [0, 130, 200], [245, 130, 48], [145, 30, 180], [70, 240, 240],
                    [240, 50, 230], [210, 245, 60], [250, 190, 212], [0, 128, 128]], np.uint8)
#: Largest number of points logged for one cloud (a 640 x 480 frame has 307 200).
MAX_CLOUD_POINTS = 5_000_000


def rerun_module() -> ModuleType:
    """The ``rerun`` package, or a clear error naming the extra that installs it."""
    try:
        import rerun
    except ImportError as err:
        raise ModelNotFound("rerun recordings need the rerun-sdk package: pip install 'manualbot[viz]'") from err
    return rerun


class RerunRecording:
    """A rerun recording stream written to ``path`` (``.rrd``); the file appears under its name,
    complete, when the recording is closed without error (a context manager closes it).

    ``stream`` is the ``rerun.RecordingStream`` for logging anything else; ``camera_frame``: the
    ``world`` entity is a camera's optical frame (x right, y down, z forward), not z up."""

    def __init__(self, path: str | os.PathLike[str], application_id: str = "manualbot", recording_id: str | None = None,
                 camera_frame: bool = False) -> None:
        self.rr = rerun_module()
        self.path = Path(path)
        if self.path.is_dir():
            raise FileFormatError(f"{self.path} is a directory, not a file")
        if str(self.path.parent):
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._atomic = atomic_path(self.path, suffix=".rrd")
        self._tmp = self._atomic.__enter__()
        try:
            self.stream = self.rr.RecordingStream(application_id, recording_id=recording_id)
            self.stream.save(self._tmp)
        except BaseException as err:  # no temporary left behind
            self._atomic.__exit__(type(err), err, err.__traceback__)
            raise
        # the world is z up; a bare camera frame is x right, y down, z forward (RDF)
        view = self.rr.ViewCoordinates.RDF if camera_frame else self.rr.ViewCoordinates.RIGHT_HAND_Z_UP
        self.stream.log("world", view, static=True)

    def set_time(self, timeline: str, seconds: float) -> None:
        self.stream.set_time(timeline, duration=float(seconds))

    def close(self, keep: bool = True) -> Path | None:
        """Flush and finish the file: renamed to ``path`` when ``keep``, else removed."""
        self.stream.flush()
        self.stream.disconnect()
        if keep:
            self._atomic.__exit__(None, None, None)
            return self.path
        err = RuntimeError("recording discarded")
        self._atomic.__exit__(type(err), err, None)
        return None

    def __enter__(self) -> RerunRecording:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close(keep=exc_type is None)


def _points(points: np.ndarray, name: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float32)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InvalidInput(f"{name} must be (N, 3) points, got shape {p.shape}")
    if len(p) > MAX_CLOUD_POINTS:
        raise InvalidInput(f"{name} has {len(p)} points, more than the {MAX_CLOUD_POINTS} a recording takes")
    return p


def log_cloud(rec: RerunRecording, entity: str, points: np.ndarray, colors: np.ndarray | None = None, radius: float = 0.002,
              static: bool = True) -> int:
    """A point cloud (``(N, 3)`` m; NaN points dropped; ``colors`` ``(N, 3)`` 0..255). Returns
    how many points were logged."""
    p = _points(points, entity)
    keep = np.all(np.isfinite(p), axis=1)
    c = None
    if colors is not None:
        c = np.asarray(colors)
        if c.shape[0] != len(p):
            raise InvalidInput(f"{entity}: {len(c)} colours for {len(p)} points")
        c = c[keep, :3].astype(np.uint8)
    rec.stream.log(entity, rec.rr.Points3D(p[keep], colors=c, radii=radius), static=static)
    return int(keep.sum())


def log_camera(rec: RerunRecording, entity: str, rgb: np.ndarray, depth: np.ndarray, camera: Any, T_world_camera: np.ndarray,
               depth_scale: float = 1.0, static: bool = True) -> int:
    """An RGB-D frame: the camera's pose ``T_world_camera`` (4x4, optical frame), its pinhole
    (``camera``: ``fx, fy, cx, cy, width, height`` in pixels), the images, depth in metres
    (raw x ``depth_scale``) and the frame's coloured cloud. Returns the number of cloud points."""
    rr = rec.rr
    if rgb.shape[:2] != depth.shape or depth.shape != (camera.height, camera.width):
        raise InvalidInput(f"rgb {rgb.shape[:2]} and depth {depth.shape} do not match the camera's {camera.height}x{camera.width}")
    T = np.asarray(T_world_camera, float)
    rec.stream.log(entity, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=static)
    K = np.array([[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy], [0.0, 0.0, 1.0]])
    rec.stream.log(f"{entity}/image", rr.Pinhole(image_from_camera=K, resolution=[camera.width, camera.height],
                                                 camera_xyz=rr.ViewCoordinates.RDF), static=static)
    rec.stream.log(f"{entity}/image", rr.Image(np.ascontiguousarray(rgb[:, :, :3])), static=static)
    metres = np.asarray(depth, np.float32) * np.float32(depth_scale)
    rec.stream.log(f"{entity}/image/depth", rr.DepthImage(metres, meter=1.0), static=static)
    cloud = from_depth(np.asarray(depth, np.float32), camera.fx, camera.fy, camera.cx, camera.cy, depth_scale=depth_scale)
    return log_cloud(rec, f"{entity}/cloud", cloud.points, rgb.reshape(-1, rgb.shape[-1]), static=static)


def record_demonstration(path: str | os.PathLike[str], demo: Any, hand: Any, truth: Any | None = None,
                         jpeg_quality: int = 75) -> Path:
    """The rerun recording of a tracked demonstration (``manualbot track --rerun``): its first
    RGB-D frame as a camera in the robot frame (``demo.T_robot_camera``; depth in mm) with its
    cloud, every colour frame (JPEG) over ``demo_time``, the tracked hand (``hand``) and, when
    given, the ground truth ``truth`` (a hand trajectory) beside it."""
    if not 1 <= jpeg_quality <= 100:
        raise InvalidInput(f"jpeg_quality must be 1..100, got {jpeg_quality}")
    with RerunRecording(path) as rec:
        rr = rec.rr
        if len(demo):
            log_camera(rec, "world/camera", demo.rgb[0], demo.depth[0], demo.intrinsics, demo.T_robot_camera, depth_scale=0.001)
        for k in range(len(demo)):
            rec.set_time(DEMO_TIME, demo.t[k])
            rec.stream.log("world/camera/image", rr.Image(np.ascontiguousarray(demo.rgb[k][:, :, :3])).compress(jpeg_quality))
        log_hand(rec, "world/demonstration/hand", hand)
        if truth is not None:
            log_hand(rec, "world/demonstration/truth", truth, colour_path=(150, 150, 150), series="truth_finger_distance")
    return Path(path)


def _transform_points(T: np.ndarray | None, p: np.ndarray) -> np.ndarray:
    if T is None:
        return np.asarray(p, float)
    return np.asarray(p, float) @ T[:3, :3].T + T[:3, 3]


def log_segmentation(rec: RerunRecording, entity: str, cloud_points: np.ndarray, clusters: Sequence[Any],
                     labels: Sequence[str] | None = None, plane: np.ndarray | None = None, plane_threshold: float = 0.01,
                     T: np.ndarray | None = None, static: bool = True) -> int:
    """Clusters (``.points`` (M, 3) m, in the frame of ``cloud_points``) coloured one by one, with
    their ``labels``, and the cloud's points within ``plane_threshold`` of ``plane`` ``[a, b, c, d]``
    as ``plane``; ``T`` maps that frame to the world. Returns the number of clusters."""
    rr = rec.rr
    if labels is not None and len(labels) != len(clusters):
        raise InvalidInput(f"{len(labels)} labels for {len(clusters)} clusters")
    if plane is not None and np.all(np.isfinite(plane)):
        p = _points(cloud_points, "cloud")
        ok = np.all(np.isfinite(p), axis=1)
        p = p[ok]
        on = np.abs(p @ np.asarray(plane[:3], np.float32) + np.float32(plane[3])) <= plane_threshold
        rec.stream.log(f"{entity}/plane", rr.Points3D(_transform_points(T, p[on]), colors=[150, 150, 150], radii=0.002),
                       static=static)
    for k, c in enumerate(clusters):
        pts = _transform_points(T, _points(c.points, f"cluster {k}"))
        if not len(pts):
            continue
        label = labels[k] if labels is not None else f"cluster {k}"
        colour = PALETTE[k % len(PALETTE)]
        rec.stream.log(f"{entity}/cluster_{k:02d}", rr.Points3D(pts, colors=colour, radii=0.003), static=static)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        rec.stream.log(f"{entity}/cluster_{k:02d}/box", rr.Boxes3D(centers=(lo + hi) / 2, half_sizes=(hi - lo) / 2,
                                                                   colors=colour, labels=label), static=static)
    return len(clusters)


@dataclass
class PosedObject:
    """A detection as the recording shows it: ``label``, ``pose`` (4x4 in the world or camera
    frame the caller logs it in), the ``half_size`` of its box (m) and the ``score``."""

    label: str
    pose: np.ndarray
    half_size: np.ndarray
    score: float

    @classmethod
    def around(cls, label: str, pose: np.ndarray, points: np.ndarray, score: float) -> PosedObject:
        """The box about ``pose`` (4x4) that holds ``points`` ((M, 3), the frame ``pose`` is in)."""
        T = np.asarray(pose, float)
        local = (_points(points, label).astype(float) - T[:3, 3]) @ T[:3, :3]
        half = np.max(np.abs(local), axis=0) if len(local) else np.zeros(3)
        return cls(label, T, half, float(score))


def log_detections(rec: RerunRecording, entity: str, objects: Sequence[PosedObject], static: bool = True) -> int:
    """Each posed object as an oriented box (centred on its pose, half its extent each way) with
    axes and its label and score. Returns how many."""
    rr = rec.rr
    for k, o in enumerate(objects):
        T = np.asarray(o.pose, float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InvalidInput(f"detection {k} ({o.label}): the pose must be a finite 4x4 matrix")
        path = f"{entity}/{k:02d}_{rr.escape_entity_path_part(o.label)}"
        rec.stream.log(path, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=static)
        rec.stream.log(path, rr.TransformAxes3D(0.05), static=static)
        rec.stream.log(f"{path}/box", rr.Boxes3D(half_sizes=np.asarray(o.half_size, float), colors=PALETTE[k % len(PALETTE)],
                                                 labels=f"{o.label} {o.score:.2f}"), static=static)
    return len(objects)


def log_hand(rec: RerunRecording, entity: str, hand: Any, colour_path: tuple[int, int, int] = (240, 200, 0),
             series: str = "finger_distance") -> int:
    """A tracked hand (``t`` s; ``B``, ``I``, ``T`` (N, 3) m, NaN where lost): the whole path of B
    (static), and the three markers and the finger distance (``demonstration/<series>``, m) over
    ``demo_time``. Returns frames."""
    rr = rec.rr
    t = np.asarray(hand.t, float)
    markers = {"B": np.asarray(hand.B, float), "I": np.asarray(hand.I, float), "T": np.asarray(hand.T, float)}
    path = markers["B"][np.all(np.isfinite(markers["B"]), axis=1)]
    if len(path) >= 2:
        rec.stream.log(f"{entity}/path", rr.LineStrips3D([path], colors=colour_path, radii=0.002, labels="hand B"), static=True)
    colours = {"B": [240, 200, 0], "I": [0, 90, 255], "T": [230, 20, 20]}
    n = len(t)
    pts = np.stack([markers[m] for m in "BIT"], axis=1)  # (N, 3 markers, 3)
    ok = np.all(np.isfinite(pts), axis=(1, 2))
    idx = np.flatnonzero(ok)
    if len(idx):
        rec.stream.send_columns(
            f"{entity}/markers",
            indexes=[rr.TimeColumn(DEMO_TIME, duration=t[idx])],
            columns=rr.Points3D.columns(positions=pts[idx].reshape(-1, 3),
                                        colors=np.tile(np.array([colours[m] for m in "BIT"], np.uint8), (len(idx), 1))).partition([3] * len(idx)),
        )
        L = np.linalg.norm(markers["I"] - markers["T"], axis=1)
        rec.stream.send_columns(f"demonstration/{series}", indexes=[rr.TimeColumn(DEMO_TIME, duration=t[idx])],
                                columns=rr.Scalars.columns(scalars=L[idx]))
    return n


def log_plan_paths(rec: RerunRecording, entity: str, paths: Sequence[tuple[str, str, float, np.ndarray]]) -> int:
    """Each skill's planned TCP path ``(skill, motion, t_start s, (N, 3) m)`` as a line strip
    from its start on ``sim_time`` (red: DMP, blue: minimum jerk, green: arc)."""
    rr = rec.rr
    for k, (skill, motion, t0, xyz) in enumerate(paths):
        p = _points(xyz, f"path {k}")
        p = p[np.all(np.isfinite(p), axis=1)]
        if len(p) < 2:
            continue
        kind = "DMP" if motion.startswith("dmp") else ("arc" if motion == "arc" else "min-jerk")
        colour = {"DMP": [220, 30, 30], "min-jerk": [30, 90, 220], "arc": [30, 160, 60]}[kind]
        rec.set_time(RUN_TIME, t0)
        rec.stream.log(f"{entity}/{k:02d}-{rr.escape_entity_path_part(skill)}",
                       rr.LineStrips3D([p], colors=colour, radii=0.003, labels=f"{skill} ({motion})"))
    return len(paths)


def arm_frames(T_world_base: np.ndarray, chain: Any, q: np.ndarray) -> np.ndarray:
    """World positions (m) of the base, every joint frame and the flange at joint angles ``q``
    (rad) of an :class:`~manualbot.sim.scene.ArmChain` (``origins``, ``axes``, ``T_last_flange``):
    ``(n + 2, 3)``."""
    T = np.asarray(T_world_base, float).copy()
    out = [T[:3, 3].copy()]
    for origin, axis, angle in zip(chain.origins, chain.axes, np.asarray(q, float), strict=True):
        T = T @ origin @ _rotation(axis, angle)
        out.append(T[:3, 3].copy())
    out.append((T @ chain.T_last_flange)[:3, 3])
    return np.array(out)


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    R = np.eye(4)
    R[:3, :3] = np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)
    return R


def log_robot(rec: RerunRecording, log: Mapping[str, np.ndarray], joint_names: Sequence[str] = (),
              arm: tuple[np.ndarray, Any] | None = None) -> int:
    """The robot over ``sim_time`` from its joint log (``t`` s, ``q`` / ``q_des`` (N, n) rad,
    ``tcp`` (N, 3) m, ``gripper`` (N,) m): joint angles measured and commanded, finger opening,
    the TCP's path so far and, with ``arm = (T_world_base, chain)``, the arm as a line strip
    through its joint frames. Returns the number of samples."""
    rr = rec.rr
    t = np.asarray(log["t"], float)
    n = len(t)
    if n == 0:
        return 0
    q, q_des = np.asarray(log["q"], float), np.asarray(log["q_des"], float)
    names = list(joint_names) or [f"q{j + 1}" for j in range(q.shape[1])]
    if len(names) != q.shape[1]:
        raise InvalidInput(f"{len(names)} joint names for {q.shape[1]} joints")
    times = [rr.TimeColumn(RUN_TIME, duration=t)]
    for j, name in enumerate(names):
        rec.stream.send_columns(f"robot/joints/{name}", indexes=times, columns=rr.Scalars.columns(scalars=q[:, j]))
        rec.stream.send_columns(f"robot/joints/{name}_cmd", indexes=times, columns=rr.Scalars.columns(scalars=q_des[:, j]))
    rec.stream.send_columns("robot/gripper", indexes=times, columns=rr.Scalars.columns(scalars=np.asarray(log["gripper"], float)))
    tcp = np.asarray(log["tcp"], float)
    rec.stream.send_columns("world/robot/tcp/now", indexes=times,
                            columns=rr.Points3D.columns(positions=tcp, colors=np.tile([255, 255, 255], (n, 1))).partition([1] * n))
    step = max(1, n // 400)  # the path so far, at most ~400 strips
    for i in range(step - 1, n, step):
        rec.set_time(RUN_TIME, t[i])
        rec.stream.log("world/robot/tcp/path", rr.LineStrips3D([tcp[: i + 1]], colors=[255, 255, 255], radii=0.0015))
    if arm is not None:
        T_world_base, chain = arm
        for i in range(n):
            rec.set_time(RUN_TIME, t[i])
            rec.stream.log("world/robot/arm", rr.LineStrips3D([arm_frames(T_world_base, chain, q[i])], colors=[255, 140, 0],
                                                              radii=0.02))
    return n


def record_frame(path: str | os.PathLike[str], cloud: Any, clusters: Sequence[Any], labels: Sequence[str] | None = None,
                 plane: np.ndarray | None = None, plane_threshold: float = 0.01,
                 detections: Sequence[PosedObject] = ()) -> Path:
    """The rerun recording of one point-cloud frame (camera frame, m): the cloud (with its
    colours when it has them), the plane's points, the clusters with ``labels`` and the posed
    ``detections`` (``manualbot perceive/recognize --rerun``)."""
    with RerunRecording(path, camera_frame=True) as rec:
        pts = np.asarray(cloud.points)
        log_cloud(rec, "world/cloud", pts, cloud.colors)
        log_segmentation(rec, "world/perception", pts, clusters, labels, plane, plane_threshold)
        log_detections(rec, "world/perception/detections", detections)
    return Path(path)


__all__ = ["RerunRecording", "PosedObject", "rerun_module", "log_cloud", "log_camera", "log_segmentation", "log_detections",
           "log_hand", "log_plan_paths", "log_robot", "arm_frames", "record_frame", "record_demonstration", "RUN_TIME", "DEMO_TIME"]
