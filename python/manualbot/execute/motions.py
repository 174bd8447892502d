"""Learned motions in the frame of what they act on, and their replay (robot side).

A demonstrated segment is learned as an 8-D DMP (position, axis-angle orientation, finger
distance) **in the frame of the target the hand acts on** in the demonstration
(:class:`TargetFrame`, found by :mod:`manualbot.execute.demo_scene`):

- ``object``: a loose object, frame at the object with x pointing horizontally away from the
  robot (the object's own yaw is not observable: the objects are turned at random);
- ``part``: an appliance part, its site's frame as the perceived model poses it;
- ``hinge``: a hinged part the hand turns (a door, a lid, a knob), about the hinge axis: the
  hand's turn about it, its distance from it and its height along it, so a demonstrated opening
  extends to another angle by changing the DMP's goal (thesis Exp. 3); the replayed hand stays
  on the circle the held handle allows;
- ``world``: nothing was near the hand (the plain world frame).

Replay (:class:`DmpMotion`) expresses the robot's start and goal in the target's frame *now*,
rolls the DMP out between them and maps the result back, so the demonstrated shape turns and moves
with the target. All eight dimensions are used:

- position: the DMP between the new start and goal;
- orientation: the robot turns from its start orientation to the one the skill needs at the goal
  along the shortest rotation, **with the demonstrated timing of the hand's turn**: the fraction
  of its start-to-end rotation the hand had made at each instant (the hand frame is mapped to the
  tool by :data:`~manualbot.robot.gripper.HAND_TO_TOOL`). The hand's wobble about that rotation is
  not replayed: in the bread-bin test's demonstration the wrist is 10-23 deg off it mid-reach,
  and replaying that put the gripper into the appliance on the way to the Start key (a hand and
  a gripper do not share a shape);
- finger distance: the demonstrated opening/closing profile sets the timing of the gripper
  command between the opening the skill starts with and the one it needs at the goal.

Units: metres, radians, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from manualbot.dmp import DMP
from manualbot.errors import InvalidInput
from manualbot.kinematics import matrix_to_quaternion, quaternion_to_matrix
from manualbot.robot.gripper import HAND_TO_TOOL
from manualbot.tracking.hand import axis_angle_to_matrix, quaternion_to_axis_angle, rotation_angle_between

FRAME_KINDS = ("world", "object", "part", "hinge")
FINGER_PROFILE_MIN = 0.005  # m of finger-distance change below which a segment has no profile
TURN_PROFILE_MIN = math.radians(5.0)  # hand rotation below which a segment has no turn profile


def min_jerk_profile(n: int) -> np.ndarray:
    """(n,) minimum-jerk progress from 0 to 1 (rest to rest)."""
    s = np.linspace(0.0, 1.0, n)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def min_jerk(start: np.ndarray, goal: np.ndarray, n: int) -> np.ndarray:
    """(n, d) minimum-jerk interpolation from ``start`` to ``goal`` (rest to rest)."""
    b = min_jerk_profile(n)
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    return start[None] + b[:, None] * (goal - start)[None]


def slerp_rotations(R0: np.ndarray, R1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations from R0 to R1 at fractions ``s`` (N,)."""
    q0, q1 = matrix_to_quaternion(np.stack([R0, R1]))
    if np.dot(q0, q1) < 0:
        q1 = -q1
    theta = math.acos(float(np.clip(np.dot(q0, q1), -1.0, 1.0)))
    s = np.asarray(s, float)
    if theta < 1e-6:
        return np.repeat(np.asarray(R0, float)[None], len(s), axis=0)
    qs = (np.sin((1 - s) * theta)[:, None] * q0 + np.sin(s * theta)[:, None] * q1) / math.sin(theta)
    return quaternion_to_matrix(qs)


def matrix_to_axis_angle(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3, 3) rotations -> unit axes (N, 3) and angles (N,) [rad] (the thesis's orientation)."""
    return quaternion_to_axis_angle(matrix_to_quaternion(R))


def pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """4x4 pose from a rotation and a position."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def rotation_about(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations by ``angles`` (N,) rad about the unit ``axis``."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    return axis_angle_to_matrix(np.repeat(a[None], len(angles), axis=0), np.asarray(angles, float))


@dataclass(frozen=True)
class TargetFrame:
    """The frame a demonstrated segment is expressed in (see the module doc).

    ``T``: 4x4 world pose of the frame in the demonstration; for ``hinge`` its origin is on the
    hinge axis, its z axis the axis and its x axis the direction angles are measured from.
    ``name``: the part or object (empty for ``world``)."""

    kind: str
    name: str = ""
    T: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        if self.kind not in FRAME_KINDS:
            raise InvalidInput(f"frame kind must be one of {FRAME_KINDS}, got {self.kind!r}")
        T = np.asarray(self.T, float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InvalidInput(f"frame pose must be a finite 4x4 matrix, got shape {T.shape}")
        object.__setattr__(self, "T", T)

    def to_dict(self) -> dict[str, object]:
        return {"kind": self.kind, "name": self.name, "T": self.T.tolist()}


def object_frame(position: np.ndarray) -> np.ndarray:
    """4x4 frame at ``position`` with x horizontal from the robot frame's vertical axis (through
    its origin, above the arm's base) towards it, z up. Recordings are in the robot frame, so a
    demonstration and a run agree on it."""
    d = np.asarray(position, float)[:2]
    yaw = math.atan2(d[1], d[0]) if np.linalg.norm(d) > 1e-6 else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    return pose(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.asarray(position, float))


def hinge_frame(origin: np.ndarray, axis: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """4x4 frame on a hinge: z = ``axis``, x = the component of ``reference`` normal to it (a
    door's handle direction). A knob's handle lies on its axis: with no usable ``reference`` (under
    1 mm off the axis) x is the normal direction closest to world z, else to world x."""
    z = np.asarray(axis, float)
    if not np.all(np.isfinite(z)) or np.linalg.norm(z) < 1e-12:
        raise InvalidInput(f"the hinge axis must be a finite non-zero vector, got {axis}")
    z = z / np.linalg.norm(z)
    refs = [] if reference is None else [(np.asarray(reference, float), 1e-3)]
    for ref, least in refs + [(np.array([0.0, 0.0, 1.0]), 1e-6), (np.array([1.0, 0.0, 0.0]), 1e-6)]:
        x = ref - float(np.dot(ref, z)) * z
        if np.linalg.norm(x) > least:
            break
    x /= np.linalg.norm(x)
    return pose(np.column_stack([x, np.cross(z, x), z]), np.asarray(origin, float))


def to_cylindrical(p_local: np.ndarray) -> np.ndarray:
    """(N, 3) points in a hinge frame -> (N, 3) (angle about z [rad], unwrapped; radius; height)."""
    th = np.unwrap(np.arctan2(p_local[:, 1], p_local[:, 0]))
    return np.column_stack([th, np.hypot(p_local[:, 0], p_local[:, 1]), p_local[:, 2]])


def from_cylindrical(c: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_cylindrical`."""
    return np.column_stack([c[:, 1] * np.cos(c[:, 0]), c[:, 1] * np.sin(c[:, 0]), c[:, 2]])


def turn_about(R_rel: np.ndarray) -> np.ndarray:
    """(N,) unwrapped angle [rad] the rotations ``R_rel`` (N, 3, 3), in a hinge frame, have turned
    about its z axis since the first (the twist of ``R_rel[k] R_rel[0]^T``): for a hand holding a
    door handle or a knob, the part's angle."""
    q = matrix_to_quaternion(R_rel @ np.transpose(R_rel[:1], (0, 2, 1)))
    return np.unwrap(2.0 * np.arctan2(q[:, 3], q[:, 0]))


def segment_in_frame(Y: np.ndarray, frame: TargetFrame) -> np.ndarray:
    """(N, 8) thesis state (world position, axis-angle, finger distance) -> the same state in
    ``frame``. In a hinge frame the position becomes (the hand's turn about the axis since the
    segment's start [rad], its distance from the axis [m], its height along it [m]): the turn is
    read from the hand's orientation, which turns with a held handle exactly, also where the
    hand sits on the axis (a knob)."""
    Y = np.asarray(Y, float)
    if Y.ndim != 2 or Y.shape[1] != 8:
        raise InvalidInput(f"segment state must be (N, 8), got {Y.shape}")
    R, o = frame.T[:3, :3], frame.T[:3, 3]
    p = (Y[:, :3] - o) @ R  # R^T (p - o) per row
    Rh = R.T[None] @ axis_angle_to_matrix(Y[:, 3:6], Y[:, 6])
    axis, angle = matrix_to_axis_angle(Rh)
    if frame.kind == "hinge":
        c = to_cylindrical(p)
        p = np.column_stack([turn_about(Rh), c[:, 1], c[:, 2]])
    return np.column_stack([p, axis, angle, Y[:, 7]])


@dataclass
class LearnedMotion:
    """A demonstrated segment's DMP, fitted in its target's frame (:func:`segment_in_frame`)."""

    dmp: DMP
    frame: TargetFrame
    label: str = ""

    @classmethod
    def fit(cls, t: np.ndarray, Y_world: np.ndarray, frame: TargetFrame, label: str = "", n_basis: int = 50) -> LearnedMotion:
        Y = segment_in_frame(Y_world, frame)
        dmp = DMP(8, n_basis=n_basis, formulation="pastor")
        dmp.fit(np.asarray(t, float), Y)
        return cls(dmp, frame, label)


@dataclass
class MotionPlan:
    """A TCP path: positions (N, 3), tool rotations (N, 3, 3), an optional gripper command
    (N,) in metres per finger, and what generated it."""

    positions: np.ndarray
    rotations: np.ndarray
    gripper: np.ndarray | None
    source: str


class MotionSource(Protocol):
    """Generates TCP paths for labelled motions."""

    def plan(self, label: str, T0: np.ndarray, T1: np.ndarray, duration: float, dt: float, frame: np.ndarray | None = None,
             grip: tuple[float, float] | None = None, target: str = "", kind: str = "") -> MotionPlan:
        """A path from TCP pose ``T0`` to ``T1`` (4x4, world) sampled every ``dt`` s over about
        ``duration`` s. ``frame``: the 4x4 world pose of the motion's target now (its learned
        frame's counterpart); ``grip``: gripper opening at the start and at the goal (m);
        ``target``/``kind``: what the motion acts on (a part or object name; ``part``/``object``)."""
        ...

    def swing(self, part: str, hinge: np.ndarray, T0: np.ndarray, angle: float, duration: float, dt: float) -> MotionPlan:
        """A path that turns the held handle of ``part`` by ``angle`` rad about its hinge
        (``hinge``: 4x4 world frame, z = the axis), starting from TCP pose ``T0``."""
        ...


def _plain(T0: np.ndarray, T1: np.ndarray, n: int, grip: tuple[float, float] | None, source: str) -> MotionPlan:
    b = min_jerk_profile(n)
    pos = min_jerk(T0[:3, 3], T1[:3, 3], n)
    rot = slerp_rotations(T0[:3, :3], T1[:3, :3], b)
    g = None if grip is None else grip[0] + b * (grip[1] - grip[0])
    return MotionPlan(pos, rot, g, source)


def _arc(hinge: np.ndarray, T0: np.ndarray, th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and rotations of a TCP held rigidly to a part turning by ``th`` (N,) rad."""
    Rs = rotation_about(hinge[:3, 2], th)
    r0 = T0[:3, 3] - hinge[:3, 3]
    return hinge[:3, 3][None] + Rs @ r0, Rs @ T0[:3, :3]


class MinJerkMotion:
    """Straight minimum-jerk paths and circular swings (no learned shape)."""

    def plan(self, label: str, T0: np.ndarray, T1: np.ndarray, duration: float, dt: float, frame: np.ndarray | None = None,
             grip: tuple[float, float] | None = None, target: str = "", kind: str = "") -> MotionPlan:
        return _plain(T0, T1, max(2, int(round(duration / dt)) + 1), grip, "min-jerk")

    def swing(self, part: str, hinge: np.ndarray, T0: np.ndarray, angle: float, duration: float, dt: float) -> MotionPlan:
        n = max(2, int(round(duration / dt)) + 1)
        pos, rot = _arc(hinge, T0, angle * min_jerk_profile(n))
        return MotionPlan(pos, rot, None, "arc")


class DmpMotion:
    """Paths from learned motions (see the module doc); keys without one fall back to
    :class:`MinJerkMotion`. ``motions`` maps a motion key (``"reach:pick"``,
    ``"transport:place"``, ``"reach:press"``, ...; ``"<label>:"`` for any sub-action) to the
    demonstrated segments of that kind, in demonstration order."""

    def __init__(self, motions: dict[str, list[LearnedMotion]]) -> None:
        self.motions = {k: list(v) for k, v in motions.items()}
        self.fallback = MinJerkMotion()

    def select(self, label: str, target: str = "", kind: str = "") -> LearnedMotion | None:
        """The segment for ``label`` that acted on ``target`` in the demonstration, else one that
        acted on a thing of the same ``kind`` (``object``/``part``), else the first."""
        ms = [m for m in self.motions.get(label, []) if m.frame.kind != "hinge"]
        for ok in (lambda m: bool(target) and m.frame.name == target, lambda m: bool(kind) and m.frame.kind == kind,
                   lambda m: True):
            found = [m for m in ms if ok(m)]
            if found:
                return found[0]
        return None

    def plan(self, label: str, T0: np.ndarray, T1: np.ndarray, duration: float, dt: float, frame: np.ndarray | None = None,
             grip: tuple[float, float] | None = None, target: str = "", kind: str = "") -> MotionPlan:
        m = self.select(label, target, kind)
        if m is None:
            return self.fallback.plan(label, T0, T1, duration, dt, frame, grip)
        # the frame the motion was learned in, as it stands now (the world frame if unknown)
        F = np.asarray(frame, float) if frame is not None and m.frame.kind != "world" else np.eye(4)
        Rf, of = F[:3, :3], F[:3, 3]
        s, g = m.dmp.start.copy(), m.dmp.goal.copy()
        s[:3], g[:3] = (T0[:3, 3] - of) @ Rf, (T1[:3, 3] - of) @ Rf
        Y = np.asarray(m.dmp.rollout(start=s, goal=g, tau=float(duration), dt=float(dt)).y, float)
        if len(Y) < 2 or not np.all(np.isfinite(Y)):
            return self.fallback.plan(label, T0, T1, duration, dt, frame, grip)
        pos = Y[:, :3] @ Rf.T + of
        pos[0], pos[-1] = T0[:3, 3], T1[:3, 3]  # exact ends (the rollout settles on the goal)
        n = len(pos)
        b = min_jerk_profile(n)
        # the robot's start-to-goal rotation, timed as the demonstrated hand turned
        rot = slerp_rotations(T0[:3, :3], T1[:3, :3], self._turn_progress(axis_angle_to_matrix(Y[:, 3:6], Y[:, 6]), b))
        src = f"dmp:{label}" + (f" ({m.label}, learned on the {m.frame.name})" if m.frame.name else f" ({m.label})")
        return MotionPlan(pos, rot, self._gripper(Y[:, 7], b, grip), src)

    @staticmethod
    def _turn_progress(Rh: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(N,) fraction of the hand's start-to-end rotation made at each sample (monotone, 0 to
        1); ``b`` when the hand turned less than :data:`TURN_PROFILE_MIN`."""
        Rt = HAND_TO_TOOL.T[None] @ Rh @ HAND_TO_TOOL[None]  # the tool's orientations
        total = float(rotation_angle_between(Rt[0], Rt[-1]))
        if total < TURN_PROFILE_MIN:
            return b
        p = np.maximum.accumulate(np.clip(rotation_angle_between(Rt[0][None], Rt) / total, 0.0, 1.0))
        p[-1] = 1.0
        return p

    @staticmethod
    def _gripper(L: np.ndarray, b: np.ndarray, grip: tuple[float, float] | None) -> np.ndarray | None:
        """The gripper command between ``grip`` values, timed by the demonstrated finger
        distance ``L`` when it changes by more than :data:`FINGER_PROFILE_MIN`, else by ``b``."""
        if grip is None:
            return None
        g0, g1 = grip
        dL = float(L[-1] - L[0])
        frac = np.clip((L - L[0]) / dL, 0.0, 1.0) if abs(dL) > FINGER_PROFILE_MIN else b
        return g0 + frac * (g1 - g0)

    def swing(self, part: str, hinge: np.ndarray, T0: np.ndarray, angle: float, duration: float, dt: float) -> MotionPlan:
        # a swing of this part demonstrated in the same direction (a DMP pushed the other way
        # would first turn the part the wrong way)
        found = [(k, m) for k, ms in self.motions.items() for m in ms if m.frame.kind == "hinge" and m.frame.name == part
                 and (m.dmp.goal[0] - m.dmp.start[0]) * angle > 0]
        if not found:
            return self.fallback.swing(part, hinge, T0, angle, duration, dt)
        key, m = found[0]
        # the demonstrated turn, its goal angle moved to the one needed now (thesis Exp. 3)
        s, g = m.dmp.start.copy(), m.dmp.goal.copy()
        s[0], g[0] = 0.0, angle
        Y = np.asarray(m.dmp.rollout(start=s, goal=g, tau=float(duration), dt=float(dt)).y, float)
        if len(Y) < 2 or not np.all(np.isfinite(Y)):
            return self.fallback.swing(part, hinge, T0, angle, duration, dt)
        th = Y[:, 0].copy()
        th[-1] = angle
        # the handle is held rigidly: the hand turns with the part, on the circle it allows
        pos, rot = _arc(hinge, T0, th)
        return MotionPlan(pos, rot, None, f"dmp:{key} ({m.label}, hinge frame, goal angle {math.degrees(angle):.0f} deg)")


__all__ = [
    "FRAME_KINDS", "TargetFrame", "LearnedMotion", "MotionPlan", "MotionSource", "MinJerkMotion", "DmpMotion", "object_frame",
    "hinge_frame", "turn_about", "segment_in_frame", "to_cylindrical", "from_cylindrical", "min_jerk", "min_jerk_profile", "slerp_rotations",
    "matrix_to_axis_angle", "rotation_about", "pose",
]
