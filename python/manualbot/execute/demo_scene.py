"""The demonstration's scene as the robot perceives it, and each segment's target (robot side).

The robot sees the demonstration only as its recording (RGB-D frames, intrinsics, camera pose).
From the recording's first frame it perceives the scene the person acted in, with the same
perception it uses when acting (:mod:`manualbot.execute.world_model` for the appliances and their
parts, :mod:`manualbot.execute.perceive` for the loose objects). Each segment of the tracked hand
is then tied to what it acts on: the part or object nearest to where the finger tips are at the
segment's end (its start for a withdrawal), within :data:`ASSOCIATE_RADIUS`; a transport that
starts at a hinged part's handle swings that part, so it is expressed about the part's hinge.
Each segment is then learned as a DMP in that target's frame
(:class:`~manualbot.execute.motions.LearnedMotion`); with several demonstrations each one's
segment is expressed in the frame of its target in that demonstration's own scene, and they are
fitted together (:func:`learn_motions_many`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from manualbot.dmp import PrimitiveLibrary
from manualbot.errors import ExecutionError
from manualbot.execute.motions import LearnedMotion, TargetFrame, hinge_frame, object_frame, segment_in_frame
from manualbot.execute.perceive import ObjectModel, locate_object
from manualbot.execute.world_model import Frame, SceneModel
from manualbot.robot.camera import CameraInfo
from manualbot.multi_demo import SegmentGroup, weight_spread
from manualbot.segmentation import Segment, segment_data
from manualbot.task_folder import TaskSpec
from manualbot.tracking.hand import HandTrajectory
from manualbot.tracking.recording import Demonstration

ASSOCIATE_RADIUS = 0.15  # m: a segment acts on a target whose point is this close to the finger tips


@dataclass(frozen=True)
class Candidate:
    """Something a segment may act on, as perceived in the demonstration: its point (a part's
    site, an object's grasp point) and the frame a segment on it is learned in."""

    name: str
    point: np.ndarray
    frame: TargetFrame
    hinge: TargetFrame | None = None  # hinged parts: the frame a swing of it is learned in


def demonstration_camera(demo: Demonstration) -> CameraInfo:
    """The recording's camera as a :class:`CameraInfo` (its intrinsics and pose)."""
    k = demo.intrinsics
    return CameraInfo("demonstration", int(k.width), int(k.height), float(k.fx), float(k.fy), float(k.cx), float(k.cy),
                      np.asarray(demo.T_robot_camera, float))


def perceive_demonstration(task: TaskSpec, demo: Demonstration, objects: dict[str, ObjectModel],
                           frame_index: int = 0) -> tuple[list[Candidate], list[str]]:
    """The targets the robot finds in the recording's frame ``frame_index``, and notes on what
    it could not find (those segments are learned in the world frame)."""
    if not 0 <= frame_index < len(demo.t):
        raise ExecutionError(f"the recording has {len(demo.t)} frames, no frame {frame_index}")
    cam = demonstration_camera(demo)
    rgb = np.asarray(demo.rgb[frame_index])
    depth = np.asarray(demo.depth[frame_index]).astype(np.float32) * np.float32(0.001)  # recordings hold mm
    cands: list[Candidate] = []
    notes: list[str] = []
    scene = SceneModel(task, cam)
    try:
        for app in task.appliances:
            try:
                scene.locate(Frame(rgb, depth, cam), [app])
            except ExecutionError as err:
                notes.append(f"{app}: {err}")
                continue
            for name, p in task.parts.items():
                if p.appliance != app:
                    continue
                T = scene.part_pose(name)
                hinge = None
                if p.hinge is not None:
                    H = scene.part_pose(name, site=p.hinge.site)
                    hinge = TargetFrame("hinge", name, hinge_frame(H[:3, 3], H[:3, :3] @ np.asarray(p.hinge.axis), T[:3, 3] - H[:3, 3]))
                cands.append(Candidate(name, T[:3, 3], TargetFrame("part", name, T), hinge))
    finally:
        scene.close()
    for name, model in objects.items():
        try:
            d = locate_object(rgb, depth, cam, model)
        except ExecutionError as err:
            notes.append(f"{name}: {err}")
            continue
        o = task.objects[name]
        h = o.grasp.height if o.grasp.height is not None else 0.6 * o.height
        point = d.position + np.array([0.0, 0.0, h - o.height / 2])
        cands.append(Candidate(name, point, TargetFrame("object", name, object_frame(point))))
    return cands, notes


def segment_target(seg: Segment, tips: np.ndarray, cands: list[Candidate]) -> TargetFrame:
    """The frame segment ``seg`` is learned in (see the module doc); ``tips``: (N, 3) finger-tip
    midpoints of the tracked hand."""
    start, end = tips[seg.start], tips[seg.end]
    if seg.label == "transport":
        held = [c for c in cands if c.hinge is not None and np.linalg.norm(start - c.point) < ASSOCIATE_RADIUS]
        if held:
            return min(held, key=lambda c: float(np.linalg.norm(start - c.point))).hinge  # type: ignore[return-value]
    anchor = start if seg.label == "withdraw" else end
    near = [c for c in cands if np.linalg.norm(anchor - c.point) < ASSOCIATE_RADIUS]
    if not near:
        return TargetFrame("world")
    return min(near, key=lambda c: float(np.linalg.norm(anchor - c.point))).frame


def learn_motions(lib: PrimitiveLibrary, hand: HandTrajectory, segments: list[Segment], cands: list[Candidate],
                  n_basis: int = 50) -> dict[str, list[LearnedMotion]]:
    """Motion key (``"<label>:<sub-action>"`` and ``"<label>:"``) -> every segment of that kind
    in demonstration order, each a DMP in its target's frame (one demonstration: segment i is
    library primitive i)."""
    groups = [SegmentGroup(i, s.label, s.sub_action, [(0, s)]) for i, s in enumerate(segments)]
    return learn_motions_many(lib, [hand], groups, [cands], n_basis)[0]


def learn_motions_many(lib: PrimitiveLibrary, hands: list[HandTrajectory], groups: list[SegmentGroup],
                       cands: list[list[Candidate]], n_basis: int = 50) -> tuple[dict[str, list[LearnedMotion]], list[str]]:
    """As :func:`learn_motions` from several demonstrations: ``groups[i]`` (its members are
    (demonstration, segment)) is library primitive i, ``cands[d]`` what the robot saw in
    demonstration d's scene. Each member is expressed in the frame of what it acts on in *its*
    demonstration, then all are fitted together (:meth:`~manualbot.dmp.DMP.fit_many`: the
    typical motion). Members acting on another target than most do are left out. Each
    primitive's ``meta`` gains ``frame``, ``frame_demos`` (the demonstrations fitted in it) and
    ``frame_weight_var`` (each basis weight's variance over them). Returns the motions and notes
    on the members left out."""
    if len(cands) != len(hands):
        raise ExecutionError(f"{len(cands)} perceived demonstration scenes for {len(hands)} demonstrations")
    tips = [0.5 * (h.I + h.T) for h in hands]
    motions: dict[str, list[LearnedMotion]] = {}
    notes: list[str] = []
    for name, g in zip(lib.labels, groups, strict=True):
        meta = lib.meta(name)
        framed = [(d, s, segment_target(s, tips[d], cands[d])) for d, s in g.members]
        keys = [(f.kind, f.name) for _, _, f in framed]
        common = max(keys, key=keys.count)  # the first of equally common targets
        used = [(d, s, f) for (d, s, f), k in zip(framed, keys, strict=True) if k == common]
        notes += [f"{name}: demo {d} acted on {f.kind} {f.name}".rstrip() for (d, _, f), k in zip(framed, keys, strict=True)
                  if k != common]
        data = []
        for d, s, f in used:
            t, Y = segment_data(hands[d], s)
            data.append((t, segment_in_frame(Y, f)))
        dmp, singles = weight_spread(data, n_basis, "pastor")
        m = LearnedMotion(dmp, used[0][2], name)
        meta.update({"frame": f"{common[0]} {common[1]}".rstrip(), "frame_demos": [d for d, _, _ in used],
                     "frame_weight_var": singles.var(axis=0).tolist()})
        for k in (f"{meta.get('label', '')}:{meta.get('sub_action') or ''}", f"{meta.get('label', '')}:"):
            motions.setdefault(k, []).append(m)
    return motions, notes


__all__ = ["ASSOCIATE_RADIUS", "Candidate", "demonstration_camera", "perceive_demonstration", "segment_target", "learn_motions",
           "learn_motions_many"]
