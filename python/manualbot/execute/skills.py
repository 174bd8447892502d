"""Primitive skills (thesis Sec. 3.5) on any :class:`~manualbot.robot.backend.RobotBackend`.

Every skill is a small dataclass with ``run(ctx) -> SkillResult``. Motion is planned as a
Cartesian TCP path (from a :class:`~manualbot.execute.motions.MotionSource`: a learned DMP in the
frame of what it acts on when the library holds one for the motion's label, else a minimum-jerk
profile), converted to joint angles by the context's IK solver and followed by the backend, the
gripper command along with it.

- :class:`FollowingTrajectory`: DMP rollout from the current TCP to a goal -> IK -> joint
  trajectory -> robot.
- :class:`MovingToPos`: a straight minimum-jerk move of the TCP to a pose.
- :class:`GraspingObject`: reach a pre-grasp pose, approach, close the fingers, check that they
  stopped on the object, lift.
- :class:`ReleasingObject`: open the fingers and withdraw along the approach direction.
- :class:`PressingButton`: close the fingers, approach a key face, push it in by ``depth``, hold
  for ``hold`` seconds, withdraw.
- :class:`RotatingObject`: turn a held hinged part about its hinge (the demonstrated swing in the
  hinge's frame, or an arc).

Frames: world; the TCP is the grasp centre between the fingers; the tool's z axis is the approach
direction and its y axis the finger motion direction. Units: metres, radians, seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manualbot.errors import ExecutionError, InvalidInput, Unreachable
from manualbot.execute.motions import DmpMotion, MinJerkMotion, MotionPlan, MotionSource, min_jerk, pose, slerp_rotations
from manualbot.robot.backend import RobotBackend
from manualbot.robot.gripper import FINGERTIP_OFFSET, TCP_OFFSET
from manualbot.robot.ik import IKSolver
from manualbot.robot.trajectory import JointTrajectory

ELBOW_TURNS = (0.4, -0.4, 0.8, -0.8)  # rad the shoulder's second joint is turned by in IK references (see elbow_placements)
WITHDRAW_TURNS_DEG = (0.0, 20.0, -20.0, 40.0, -40.0)  # the hand turned about its x axis while withdrawing, tried in turn
LIFT_FRACTIONS = (1.0, 0.7, 0.4)  # of a grasp's lift, tried in turn when the full one is out of reach
# rad a joint may travel over a grasp's approach and lift (a few cm): more is the wrist spun
# through its singularity, faster than the arm tracks, the fingers sweeping round the object
APPROACH_JOINT_TRAVEL = 1.0

# ---- pose helpers ---------------------------------------------------------------------------


def side_rotation(yaw: float = 0.0) -> np.ndarray:
    """Tool orientation approaching horizontally along heading ``yaw`` (rad about world z),
    fingers closing horizontally."""
    z = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    y = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    return np.column_stack([np.cross(y, z), y, z])


def straight_poses(T0: np.ndarray, T1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(N, 4, 4) TCP poses on the straight move from ``T0`` to ``T1`` at fractions ``s`` (N,):
    the position along the line, the orientation slerped."""
    s = np.asarray(s, float)
    Ts = np.tile(np.eye(4), (len(s), 1, 1))
    Ts[:, :3, 3] = T0[:3, 3] + s[:, None] * (T1[:3, 3] - T0[:3, 3])
    Ts[:, :3, :3] = slerp_rotations(T0[:3, :3], T1[:3, :3], s)
    return Ts


def _rot_x(a: float) -> np.ndarray:
    """Rotation by ``a`` rad about x."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


# ---- results and context --------------------------------------------------------------------


@dataclass
class SkillResult:
    """Outcome of one primitive skill."""

    skill: str
    target: str
    ok: bool
    reason: str = ""
    t_start: float = 0.0
    t_end: float = 0.0
    max_tracking_error: float = 0.0  # rad
    motion: str = ""  # what generated the path ("dmp:reaching", "min-jerk", ...)
    details: dict[str, Any] = field(default_factory=dict)
    trajectory: JointTrajectory | None = None
    cartesian: np.ndarray | None = None  # (N, 3) planned TCP positions

    def to_dict(self) -> dict[str, Any]:
        return {"skill": self.skill, "target": self.target, "ok": self.ok, "reason": self.reason,
                "t_start_s": self.t_start, "t_end_s": self.t_end, "max_tracking_error_rad": self.max_tracking_error,
                "motion": self.motion, "details": self.details}


@dataclass
class SkillContext:
    """What skills share: the robot, the IK, the motion source, and the results so far."""

    robot: RobotBackend
    ik: IKSolver
    motion: MotionSource = field(default_factory=MinJerkMotion)
    path_dt: float = 0.04  # s between Cartesian path samples
    max_tracking_error: float = 0.08  # rad; beyond it a move counts as failed (collision/stall)
    joint_space_fallback: bool = True  # move in joint space when a Cartesian path is unreachable
    results: list[SkillResult] = field(default_factory=list)


def joint_path(ctx: SkillContext, Ts: np.ndarray, q_now: np.ndarray) -> tuple[np.ndarray, str]:
    """(N, n) joint angles that carry the TCP along poses ``Ts`` (N, 4, 4) from ``q_now``, and why
    they leave the path ("" when they follow it): when the Cartesian path is not one continuous
    joint path (e.g. it cuts through the region too close to the shoulder) and
    ``ctx.joint_space_fallback`` allows, a joint-space move to the goal's IK solution. Raises
    ``Unreachable`` when neither is possible."""
    try:
        return ctx.ik.ik_path(Ts, q_now), ""
    except Unreachable as err:
        if not ctx.joint_space_fallback:
            raise
        q_goal = ctx.ik.solve_pose(Ts[-1], q_now)
        return min_jerk(q_now, q_goal, len(Ts)), f"Cartesian path unreachable: {err}"


def elbow_placements(ik: IKSolver, T: np.ndarray, q_ref: np.ndarray) -> list[np.ndarray]:
    """Distinct joint angles reaching TCP pose ``T`` with the redundant arm's elbow placed
    differently: the solution nearest ``q_ref`` first, then the solver's preferred posture
    (elbow up), then from references with the shoulder's second joint turned by
    :data:`ELBOW_TURNS` (the arm-angle IK takes the elbow's placement from the reference's elbow,
    which the shoulder joints place; the upper arm's roll does not move it). The ones IK finds."""
    q_ref = np.asarray(q_ref, float)
    refs: list[np.ndarray | None] = [q_ref, None]
    for turn in ELBOW_TURNS:
        ref = q_ref.copy()
        ref[1] += turn
        refs.append(ref)
    out: list[np.ndarray] = []
    for ref in refs:
        try:
            q = ik.solve_pose(T, ref)
        except Unreachable:
            continue
        if all(float(np.abs(q - o).max()) > 1e-3 for o in out):
            out.append(q)
    return out


def _plan_and_follow(ctx: SkillContext, name: str, target: str, positions: np.ndarray, rotations: np.ndarray, motion: str,
                     details: dict[str, Any] | None = None, gripper: np.ndarray | None = None) -> SkillResult:
    robot = ctx.robot
    t0 = robot.time
    Ts = np.zeros((len(positions), 4, 4))
    Ts[:, :3, :3] = rotations
    Ts[:, :3, 3] = positions
    Ts[:, 3, 3] = 1.0
    try:
        q, detour = joint_path(ctx, Ts, robot.joint_positions())
    except Unreachable as err:
        return SkillResult(name, target, False, f"unreachable: {err}", t0, robot.time, motion=motion, cartesian=positions, details=details or {})
    if detour:
        motion = f"{motion}+joint-space ({detour})"
    t = np.arange(len(q)) * ctx.path_dt
    traj = JointTrajectory(t, q, tuple(robot.joint_names), label=f"{name}:{target}", gripper=gripper)
    try:
        fr = robot.follow(traj)
    except ExecutionError as err:
        return SkillResult(name, target, False, str(err), t0, robot.time, motion=motion, trajectory=traj, cartesian=positions, details=details or {})
    ok = fr.max_error < ctx.max_tracking_error
    reason = "" if ok else f"tracking error {fr.max_error:.3f} rad (blocked or collision)"
    return SkillResult(name, target, ok, reason, t0, robot.time, fr.max_error, motion, details or {}, traj, positions)


def _record(ctx: SkillContext, r: SkillResult) -> SkillResult:
    ctx.results.append(r)
    return r


# ---- skills ---------------------------------------------------------------------------------


@dataclass
class FollowingTrajectory:
    """Follow a learned motion (labelled ``label``) from the current TCP to ``goal`` (4x4).

    ``acts_on``/``kind``: the part or object the motion acts on (``"part"``/``"object"``): the
    demonstrated segment on it is preferred; ``frame``: its 4x4 world pose as perceived now (the
    motion was learned in its frame); ``grip``: the gripper opening to end with (m per finger),
    reached on the way with the demonstrated timing of the fingers."""

    label: str
    goal: np.ndarray
    duration: float = 2.5
    target: str = ""
    frame: np.ndarray | None = None
    grip: float | None = None
    acts_on: str = ""
    kind: str = ""

    def run(self, ctx: SkillContext) -> SkillResult:
        if self.duration <= 0:
            raise InvalidInput("duration must be positive")
        T0, T1 = ctx.robot.tcp_pose(), np.asarray(self.goal, float)
        grip = None if self.grip is None else (ctx.robot.gripper_opening(), float(self.grip))
        m = ctx.motion.plan(self.label, T0, T1, self.duration, ctx.path_dt, self.frame, grip, target=self.acts_on, kind=self.kind)
        return _record(ctx, _plan_and_follow(ctx, "FollowingTrajectory", self.target or self.label, m.positions, m.rotations,
                                             m.source, {"label": self.label}, m.gripper))


@dataclass
class MovingToPos:
    """Straight minimum-jerk TCP move to ``goal`` (4x4)."""

    goal: np.ndarray
    duration: float = 1.0
    target: str = ""

    def run(self, ctx: SkillContext) -> SkillResult:
        T0 = ctx.robot.tcp_pose()
        n = max(2, int(round(self.duration / ctx.path_dt)) + 1)
        pos = min_jerk(T0[:3, 3], self.goal[:3, 3], n)
        s = np.linspace(0, 1, n)
        R = slerp_rotations(T0[:3, :3], self.goal[:3, :3], 10 * s**3 - 15 * s**4 + 6 * s**5)
        return _record(ctx, _plan_and_follow(ctx, "MovingToPos", self.target, pos, R, "min-jerk"))


@dataclass
class MovingToConfiguration:
    """A minimum-jerk joint-space move to joint angles ``q`` (rad), e.g. to place the elbow."""

    q: np.ndarray
    duration: float = 2.0
    target: str = ""

    def run(self, ctx: SkillContext) -> SkillResult:
        n = max(2, int(round(self.duration / ctx.path_dt)) + 1)
        q = min_jerk(ctx.robot.joint_positions(), np.asarray(self.q, float), n)
        return _follow_joints(ctx, "MovingToConfiguration", self.target, q, np.arange(n) * ctx.path_dt)


@dataclass
class FollowingJointPath:
    """Follow joint angles ``q`` (N, n), the first the arm's present ones, evenly in time over
    ``duration`` s: e.g. the redundant arm's elbow turned while the hand holds still."""

    q: np.ndarray
    duration: float = 2.0
    target: str = ""

    def run(self, ctx: SkillContext) -> SkillResult:
        q = np.asarray(self.q, float)
        return _follow_joints(ctx, "FollowingJointPath", self.target, q, np.linspace(0.0, self.duration, len(q)))


def _follow_joints(ctx: SkillContext, name: str, target: str, q: np.ndarray, t: np.ndarray) -> SkillResult:
    """Send joint samples ``q`` (N, n) at times ``t`` (s) to the robot; failed when it cannot
    follow them (tracking error beyond ``ctx.max_tracking_error``)."""
    robot = ctx.robot
    t0 = robot.time
    traj = JointTrajectory(t, q, tuple(robot.joint_names), label=f"{name}:{target}")
    try:
        fr = robot.follow(traj)
    except ExecutionError as err:
        return _record(ctx, SkillResult(name, target, False, str(err), t0, robot.time, trajectory=traj))
    ok = fr.max_error < ctx.max_tracking_error
    reason = "" if ok else f"tracking error {fr.max_error:.3f} rad (blocked or collision)"
    return _record(ctx, SkillResult(name, target, ok, reason, t0, robot.time, fr.max_error, "joint-space", trajectory=traj))


@dataclass
class GraspingObject:
    """Grasp an object from the side.

    Args:
        target: object name (for reports).
        position: world position of the grasp point (m), e.g. the cup's axis at grasp height.
        R: tool orientation (default: approach along +x).
        radius: the object's radius at the grasp (m); the fingers must stop within
            [0.6, 1.25] x radius of the centre line, else the grasp failed (missed/empty).
        pregrasp: stand-off of the pre-grasp pose (m): straight above the grasp point when
            ``from_above`` (the open fingers straddle the object while descending), else back
            along the approach direction; lift: lift height after closing (m).
    """

    target: str
    position: np.ndarray
    radius: float
    R: np.ndarray | None = None
    pregrasp: float = 0.08
    lift: float = 0.05
    reach_label: str = "reaching"
    reach_duration: float = 2.5
    yaw_offsets_deg: tuple[float, ...] = (0.0, 15.0, -15.0, 30.0, -30.0, 45.0, -45.0)
    from_above: bool = True
    reach: bool = True  # False: the hand is already at the pre-grasp pose (a MovingToPos did it)
    frame: np.ndarray | None = None  # the target's frame now (the reach was learned in its frame)
    kind: str = "object"  # what is grasped: a loose "object" or an appliance "part" (a handle)
    open_to: float | None = None  # finger opening before closing (m per finger); None: fully open

    def _pregrasp_position(self, R: np.ndarray) -> np.ndarray:
        p = np.asarray(self.position, float)
        if self.from_above:  # open fingers straddle the object: descend onto it vertically
            return p + np.array([0.0, 0.0, self.pregrasp])
        return p - self.pregrasp * R[:, 2]

    def opening(self, ctx: SkillContext) -> float:
        """The finger opening (m per finger) the approach is made with."""
        mx = ctx.robot.gripper_max
        return mx if self.open_to is None else min(self.open_to, mx)

    def approach_rotation(self, ctx: SkillContext) -> np.ndarray:
        """The side-approach orientation to use: ``R`` if given, else the heading closest to
        radial (from the robot base towards the object) from which the straight approach
        (pre-grasp -> grasp -> lift) is one continuous joint path (the object is rotationally
        symmetric about z; a path that flips the wrist half-way would swing through it). With the
        hand already above the object (``reach`` False, ``from_above``) the path is checked as it
        will run, from the hand's pose and the joints the arm stands in, ``R``'s heading first:
        the reach may have ended on a wrist branch from which that descent is cut by a joint's
        limit, or spins the wrist through its singularity (a joint travelling more than
        :data:`APPROACH_JOINT_TRAVEL`), sweeping the fingers round the object; the nearest
        heading the joints carry is taken then."""
        here = self.from_above and not self.reach
        if self.R is not None and not here:
            return self.R
        p = np.asarray(self.position, float)
        base = ctx.robot.T_world_base[:3, 3]
        radial = math.atan2(p[1] - base[1], p[0] - base[0])
        headings = [side_rotation(radial + math.radians(off)) for off in self.yaw_offsets_deg]
        q_now = ctx.robot.joint_positions()
        s = np.linspace(0.0, 1.0, 12)[:, None]
        lift = p + np.array([0.0, 0.0, self.lift])

        def descent(R: np.ndarray) -> np.ndarray:
            pre = self._pregrasp_position(R)
            line = np.vstack([pre + s * (p - pre), p + s[1:] * (lift - p)])
            Ts = np.repeat(pose(R, p)[None], len(line), axis=0)
            Ts[:, :3, 3] = line
            return Ts

        def carries(Ts: np.ndarray, q0: np.ndarray, travel: float) -> bool:
            try:
                q = ctx.ik.ik_path(Ts, q0)
            except Unreachable:
                return False
            return float(np.abs(np.diff(q, axis=0)).sum(axis=0).max(initial=0.0)) <= travel

        if here:  # the approach MovingToPos from where the hand stands, then the lift
            T_now = ctx.robot.tcp_pose()
            for R in ([self.R] if self.R is not None else []) + headings:
                if carries(np.concatenate([straight_poses(T_now, pose(R, p), s[:, 0]), descent(R)[len(s):]]), q_now,
                           APPROACH_JOINT_TRAVEL):
                    return R
            if self.R is not None:
                return self.R  # nothing carries better: the move says what stops it
        # a fresh solution's descent, without a spin first, then with one (the move says what stops it)
        for travel in (APPROACH_JOINT_TRAVEL, math.inf):
            for R in headings:
                Ts = descent(R)
                try:
                    q0 = ctx.ik.solve_pose(Ts[0], q_now)
                except Unreachable:
                    continue
                if carries(Ts, q0, travel):
                    return R
        raise Unreachable(f"no side approach reaches {self.target} at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m")

    def _lift_pose(self, ctx: SkillContext, R: np.ndarray) -> np.ndarray:
        """The pose the closed hand lifts to: ``lift`` straight up, else the highest of
        :data:`LIFT_FRACTIONS` of it the arm reaches from the joints it stands in (the approach
        was checked from the pre-grasp's IK solution; the reach before it may have placed the
        redundant elbow elsewhere, and near a joint's limit a milliradian decides)."""
        p = np.asarray(self.position, float)
        T0, q = ctx.robot.tcp_pose(), ctx.robot.joint_positions()
        for f in LIFT_FRACTIONS:
            goal = pose(R, p + np.array([0.0, 0.0, f * self.lift]))
            Ts = straight_poses(pose(R, T0[:3, 3]), goal, np.linspace(0.0, 1.0, 8))
            try:
                ctx.ik.ik_path(Ts, q)
            except Unreachable:
                continue
            return Ts[-1]
        return pose(R, p + np.array([0.0, 0.0, self.lift]))  # the move then says what stops it

    def run(self, ctx: SkillContext) -> SkillResult:
        robot = ctx.robot
        t0 = robot.time
        try:
            R = self.approach_rotation(ctx)
        except Unreachable as err:
            return _record(ctx, SkillResult("GraspingObject", self.target, False, f"unreachable: {err}", t0, robot.time))
        a = R[:, 2]
        pre = pose(R, self._pregrasp_position(R))
        steps: list[FollowingTrajectory | MovingToPos] = []
        wide = self.opening(ctx)
        if self.reach:  # the fingers open on the way, as the demonstrated hand did
            steps.append(FollowingTrajectory(self.reach_label, pre, self.reach_duration, target=f"{self.target} pre-grasp",
                                             frame=self.frame, grip=wide, acts_on=self.target, kind=self.kind))
        else:
            robot.set_gripper(wide, timeout=0.5)
        steps.append(MovingToPos(pose(R, np.asarray(self.position, float)), 1.2, target=f"{self.target} approach"))
        for s in steps:
            r = s.run(ctx)
            if not r.ok:
                return _record(ctx, SkillResult("GraspingObject", self.target, False, f"{r.target}: {r.reason}", t0, robot.time))
        opening = robot.set_gripper(0.0, timeout=1.5)
        ok = 0.6 * self.radius <= opening <= 1.25 * self.radius
        details = {"finger_opening_m": opening, "expected_m": self.radius}
        if not ok:
            why = "fingers closed on nothing (object missed)" if opening < 0.6 * self.radius else "fingers blocked before the object"
            return _record(ctx, SkillResult("GraspingObject", self.target, False, why, t0, robot.time, details=details))
        details["approach_yaw_rad"] = math.atan2(a[1], a[0])
        lift = self._lift_pose(ctx, R)
        details["lift_m"] = float(lift[2, 3] - self.position[2])
        r = MovingToPos(lift, 0.8, target=f"{self.target} lift").run(ctx)
        opening = robot.gripper_opening()
        held = 0.6 * self.radius <= opening <= 1.25 * self.radius
        details["finger_opening_after_lift_m"] = opening
        ok = r.ok and held
        reason = "" if ok else (r.reason or "object slipped out while lifting")
        return _record(ctx, SkillResult("GraspingObject", self.target, ok, reason, t0, robot.time, details=details))


@dataclass
class ReleasingObject:
    """Open the fingers and withdraw ``retreat`` metres against the approach direction, then up."""

    target: str
    retreat: float = 0.10
    up: float = 0.03

    def run(self, ctx: SkillContext) -> SkillResult:
        robot = ctx.robot
        t0 = robot.time
        opening = robot.set_gripper(robot.gripper_max, timeout=0.8)
        T, q = robot.tcp_pose(), robot.joint_positions()
        # the full withdrawal if the arm can reach it, else shorter ones that still clear the
        # fingers (opened 2 cm past a handle, 3 cm back frees it; a stretched arm reaches little),
        # then the same with the hand turned about its x axis (along a handle the fingers
        # straddle), pivoting round the handle as it backs off, towards where the arm reaches; a
        # turned one must follow its line (a joint-space detour would swing the fingers about)
        goal = None
        for turn in WITHDRAW_TURNS_DEG:
            R = T[:3, :3] @ _rot_x(math.radians(turn))
            for back_d, up in ((self.retreat, self.up), (0.05, 0.05), (0.04, 0.08), (0.03, 0.02), (0.03, 0.0)):
                cand = pose(R, T[:3, 3] - back_d * R[:, 2] + np.array([0, 0, up]))
                try:
                    if turn:
                        ctx.ik.ik_path(straight_poses(T, cand, np.linspace(0.0, 1.0, 6)), q)
                    else:
                        ctx.ik.solve_pose(cand, q)
                except Unreachable:
                    continue
                goal = cand
                break
            if goal is not None:
                break
        if goal is None:
            return _record(ctx, SkillResult("ReleasingObject", self.target, False, "unreachable: no withdrawal pose within reach",
                                            t0, robot.time, details={"finger_opening_m": opening}))
        r = MovingToPos(goal, 1.0, target=f"{self.target} withdraw").run(ctx)
        return _record(ctx, SkillResult("ReleasingObject", self.target, r.ok, r.reason, t0, robot.time, details={"finger_opening_m": opening}))


@dataclass
class PressingButton:
    """Press a key with the closed finger tips.

    Args:
        target: key name.
        face: world position of the centre of the key's outer face (m).
        direction: unit pressing direction (into the key).
        depth: how far past the face the finger tips go (m).
        hold: seconds to hold the key down.
        standoff: finger-tip distance before/after pressing (m).
    """

    target: str
    face: np.ndarray
    direction: np.ndarray
    depth: float = 0.012
    hold: float = 0.3
    standoff: float = 0.06
    reach_label: str = "pressing"
    reach_duration: float = 2.5
    reach: bool = True  # False: the hand is already at the pre-press pose (a MovingToPos did it)
    while_held: Any = None  # optional callback f() run once mid-hold (e.g. a snapshot)
    frame: np.ndarray | None = None  # the key's frame now (the reach was learned in its frame)

    def _frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        d = np.asarray(self.direction, float)
        d = d / np.linalg.norm(d)
        R = side_rotation(math.atan2(d[1], d[0]))
        tip_to_tcp = (FINGERTIP_OFFSET - TCP_OFFSET) * d
        return d, R, tip_to_tcp, np.asarray(self.face, float)

    def pre_pose(self) -> np.ndarray:
        """TCP pose with the finger tips ``standoff`` in front of the key face."""
        d, R, tip_to_tcp, face = self._frames()
        return pose(R, face - self.standoff * d - tip_to_tcp)

    def run(self, ctx: SkillContext) -> SkillResult:
        robot = ctx.robot
        t0 = robot.time
        d, R, tip_to_tcp, face = self._frames()
        pre = self.pre_pose()
        pushed = pose(R, face + self.depth * d - tip_to_tcp)
        if self.reach:  # the fingers close on the way, as the demonstrated hand did
            r = FollowingTrajectory(self.reach_label, pre, self.reach_duration, target=f"{self.target} pre-press", frame=self.frame,
                                    grip=0.0, acts_on=self.target, kind="part").run(ctx)
        else:
            robot.set_gripper(0.0, timeout=0.5)
            r = MovingToPos(pre, 0.6, target=f"{self.target} pre-press").run(ctx)
        if not r.ok:
            return _record(ctx, SkillResult("PressingButton", self.target, False, f"{r.target}: {r.reason}", t0, robot.time))
        # The key stops the fingers: a tracking error here is the press itself, not a fault.
        saved = ctx.max_tracking_error
        ctx.max_tracking_error = math.inf
        try:
            push = MovingToPos(pushed, 0.8, target=f"{self.target} push").run(ctx)
            if not push.ok:  # out of reach: nothing was pressed (blocked by the key is fine: no limit here)
                return _record(ctx, SkillResult("PressingButton", self.target, False, f"{push.target}: {push.reason}", t0, robot.time))
            robot.wait(self.hold / 2)
            if self.while_held is not None:
                self.while_held()
            robot.wait(self.hold / 2)
            pressed_tcp = robot.tcp_pose()[:3, 3]
        finally:
            ctx.max_tracking_error = saved
        r = MovingToPos(pre, 0.8, target=f"{self.target} release").run(ctx)
        reached = float(np.dot(pressed_tcp + tip_to_tcp - face, d))
        return _record(ctx, SkillResult("PressingButton", self.target, r.ok, r.reason, t0, robot.time,
                                        details={"tip_travel_past_face_m": reached, "hold_s": self.hold}))


@dataclass
class RotatingObject:
    """Turn the held part (and the TCP with it) by ``angle`` rad about its hinge: ``hinge`` is the
    hinge's 4x4 world frame as perceived now (z = the axis). The swing learned in the part's hinge
    frame is replayed with its goal angle moved to ``angle``; without one, a circular arc.
    ``target``: the part's name.

    With ``watch`` (a callback that perceives the part's hinge angle, rad, from a fresh frame) the
    part is followed while it turns: the swing runs in pieces of at most ``watch_every`` rad, and
    after each the part's angle is perceived; when it lags the hand by more than ``max_lag``
    (the grip slipped, the part is blocked) the skill stops there and says so. ``start`` is the
    part's angle when the swing begins."""

    target: str
    hinge: np.ndarray
    angle: float
    duration: float = 3.0
    watch: Callable[[], float] | None = None
    start: float = 0.0
    watch_every: float = math.radians(20.0)
    max_lag: float = math.radians(12.0)

    def run(self, ctx: SkillContext) -> SkillResult:
        H = np.asarray(self.hinge, float)
        m = ctx.motion.swing(self.target, H, ctx.robot.tcp_pose(), self.angle, self.duration, ctx.path_dt)
        details: dict[str, Any] = {"angle_rad": self.angle}
        if self.watch is None:
            return _record(ctx, _plan_and_follow(ctx, "RotatingObject", self.target, m.positions, m.rotations, m.source, details))
        turned = turned_about(m.rotations, H[:3, 2])  # the planned turn so far, per sample
        n_pieces = max(1, math.ceil(abs(self.angle) / self.watch_every))
        ends = [int(np.searchsorted(np.abs(turned), abs(self.angle) * k / n_pieces)) for k in range(1, n_pieces)] + [len(turned) - 1]
        watched: list[dict[str, float]] = []
        details["watched"] = watched
        t0, lo, pieces = ctx.robot.time, 0, []
        for hi in sorted(set(e for e in ends if e > lo)):
            r = _plan_and_follow(ctx, "RotatingObject", self.target, m.positions[lo:hi + 1], m.rotations[lo:hi + 1], m.source, details)
            pieces.append(r)
            if not r.ok:
                break
            seen, planned = self.watch(), self.start + float(turned[hi])
            watched.append({"t": ctx.robot.time, "planned_rad": planned, "perceived_rad": seen})
            if abs(seen - planned) > self.max_lag:
                r.ok = False
                r.reason = (f"the {self.target} does not follow the hand: perceived at {math.degrees(seen):.0f} deg, "
                            f"the hand has turned it to {math.degrees(planned):.0f} deg")
                break
            lo = hi
        last = pieces[-1]
        trajs = [p.trajectory for p in pieces if p.trajectory is not None]
        traj = JointTrajectory.concatenate(trajs, label=f"RotatingObject:{self.target}") if trajs else None
        return _record(ctx, SkillResult("RotatingObject", self.target, last.ok, last.reason, t0, ctx.robot.time,
                                        max(p.max_tracking_error for p in pieces), last.motion, details, traj,
                                        np.concatenate([p.cartesian for p in pieces if p.cartesian is not None])))


def turned_about(rotations: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(N,) signed turn (rad) of each rotation from the first, about ``axis``, unwrapped."""
    rel = rotations @ rotations[0].T
    # the rotation's angle about the axis: atan2 of the skew part along it over the trace part
    sin = 0.5 * np.einsum("nij,ij->n", rel, np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]))
    cos = 0.5 * (np.trace(rel, axis1=1, axis2=2) - np.einsum("nij,i,j->n", rel, axis, axis))
    return np.unwrap(np.arctan2(sin, cos))


__all__ = [
    "MotionSource", "MotionPlan", "MinJerkMotion", "DmpMotion", "min_jerk", "side_rotation", "pose", "slerp_rotations",
    "SkillResult", "SkillContext", "FollowingTrajectory", "MovingToPos", "MovingToConfiguration", "FollowingJointPath", "GraspingObject", "ReleasingObject",
    "PressingButton", "RotatingObject", "joint_path", "turned_about", "elbow_placements", "straight_poses",
]
