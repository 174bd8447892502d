"""How far the hand keeps from the perceived appliances, and a reach that backs out first when
its learned path would run the hand into one (robot side).

The robot has each appliance's model (its MJCF, read as data: :class:`manualbot.mjcf.MjcfModel`)
and believes where it stands and how far its hinged parts are open
(:class:`~manualbot.execute.world_model.SceneModel`). Posed that way, the model's solids give the
signed distance from any point to the appliance: exact for boxes, spheres, capsules and
cylinders, an ellipsoid's scaled by its smallest radius, a mesh's bounding box (both err on the
side of caution). The hand is a set of spheres covering the palm and the two fingers at their
opening (:func:`hand_spheres`, from :mod:`manualbot.robot.gripper`).

A learned reach starts wherever the last skill left the hand. After an object was let go in a
well under a lifted lid, the reach to the lid's handle could not follow its learned path from
there (the IK path broke off), and the joint-space move the arm fell back on swept the open
fingers through the lid and pushed it open further, out of the arm's reach.
:func:`clear_lead_in` checks the path the hand will really take first; when it comes closer to
an appliance than the hand is at its start (and than :data:`HAND_CLEARANCE`), the hand first
backs out level, away from the appliance, as far as the reach from there is clear; when on the reach the arm's elbow or forearm would sweep the table
(:func:`arm_clear_of_table`), the elbow is turned first with the hand held still
(:func:`self_motion`). A joint-space move to a chosen configuration near an appliance (the grasp
of a handle) goes round it the same way (:func:`clear_joint_move`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np

from manualbot.errors import Unreachable
from manualbot.execute import skills as sk
from manualbot.mjcf import Geom
from manualbot.robot.gripper import FINGER_HALF, FINGER_LENGTH, PALM_LENGTH, TCP_OFFSET
from manualbot.robot.ik import IKSolver

if TYPE_CHECKING:
    from manualbot.execute.registry import Environment

HAND_CLEARANCE = 0.01  # m a free hand's path keeps from an appliance
ARM_TABLE_CLEARANCE = 0.06  # m the arm's skeleton from the elbow on keeps above the table top (the links' radius and more)
BACK_OUT_M = (0.04, 0.08, 0.12, 0.16, 0.20)  # m tried in turn, level, away from the appliance
BACK_OUT_S = 1.2  # s the backing-out move takes
ELBOW_S = 2.0  # s turning the elbow before a reach takes
SELF_MOTION_STEP = 0.2  # rad a joint may move between samples of the elbow's turn (more: the IK jumped)
JOINT_MOVE_STRAY = 0.05  # m a joint-space move's hand may stray from the straight line between its ends
# (back, up) m: where a joint-space move's goal pose is first made from, backed off along its approach and raised
VIA_OFFSETS_M = ((0.04, 0.0), (0.08, 0.0), (0.12, 0.0), (0.08, 0.06), (0.12, 0.10))
SEGMENT_STEP_M = 0.01  # m between the poses a straight move is checked and planned by
SEGMENT_STEP_RAD = math.radians(2.0)  # rad of turn between them
VIA_IN_S = 1.0  # s a route along straight lines takes longer than the joint-space move
_PALM_HALF = (0.03, 0.045)  # m the palm's half width (tool x) and half depth (tool y), as built


def hand_spheres(opening: float) -> tuple[np.ndarray, np.ndarray]:
    """Spheres covering the gripper in the tool frame (z = approach, origin = the grasp centre):
    (M, 3) centres and (M,) radii, m, with each finger ``opening`` (m) from the centre line."""
    zs_palm = -TCP_OFFSET + PALM_LENGTH * np.array([0.3, 0.75])
    r_palm = float(np.hypot(*_PALM_HALF)) / 2 + 0.005
    palm = [(0.0, s * _PALM_HALF[1] / 2, z) for z in zs_palm for s in (-1.0, 1.0)]
    finger_r = float(np.hypot(FINGER_HALF[0], FINGER_HALF[1]))
    y = opening + FINGER_HALF[1]
    zf = -TCP_OFFSET + PALM_LENGTH + FINGER_LENGTH * np.array([0.2, 0.5, 0.8])
    fingers = [(0.0, s * y, z) for z in zf for s in (-1.0, 1.0)]
    centres = np.array(palm + fingers, float)
    radii = np.array([r_palm] * len(palm) + [finger_r] * len(fingers))
    return centres, radii


def geom_distance(g: Geom, T_world_geom: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N,) signed distance (m, negative inside) from world ``points`` (N, 3) to solid ``g`` at
    world pose ``T_world_geom``."""
    p = (np.asarray(points, float) - T_world_geom[:3, 3]) @ T_world_geom[:3, :3]
    if g.kind == "sphere":
        return np.linalg.norm(p, axis=1) - g.params[0]
    if g.kind == "capsule":
        r, h = g.params[:2]
        q = np.zeros_like(p)
        q[:, 2] = np.clip(p[:, 2], -h, h)  # the nearest point of the capsule's axis segment
        return np.linalg.norm(p - q, axis=1) - r
    if g.kind == "cylinder":
        r, h = g.params[:2]
        d = np.stack([np.hypot(p[:, 0], p[:, 1]) - r, np.abs(p[:, 2]) - h], axis=1)
        return np.minimum(d.max(axis=1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=1)
    if g.kind == "ellipsoid":
        r = np.asarray(g.params[:3])
        return (np.linalg.norm(p / r, axis=1) - 1.0) * float(r.min())
    if g.kind == "box":
        half, centre = np.asarray(g.params[:3]), np.zeros(3)
    else:  # a mesh: its bounding box
        assert g.mesh is not None
        lo, hi = g.mesh.vertices.min(axis=0), g.mesh.vertices.max(axis=0)
        half, centre = (hi - lo) / 2, (hi + lo) / 2
    d = np.abs(p - centre) - half
    return np.minimum(d.max(axis=1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=1)


def appliance_distance(env: Environment, points: np.ndarray) -> np.ndarray:
    """(N,) signed distance (m) from world ``points`` to the nearest solid of any appliance, as
    the robot believes the appliances stand (pose and hinged parts' angles)."""
    points = np.asarray(points, float).reshape(-1, 3)
    out = np.full(len(points), np.inf)
    for name, model in env.scene.models.items():
        belief = env.scene.appliances[name]
        body = model.body_poses(belief.pose, belief.joints)
        for g, T in zip(model.mjcf.geoms, model.mjcf.geom_poses(body)):
            out = np.minimum(out, geom_distance(g, T, points))
    return out


def hand_distance(env: Environment, Ts: np.ndarray, opening: float) -> np.ndarray:
    """(N,) least distance (m) between the hand at TCP poses ``Ts`` (N, 4, 4), each finger
    ``opening`` (m) from the centre line, and the perceived appliances (negative: the hand would
    be inside one)."""
    Ts = np.asarray(Ts, float).reshape(-1, 4, 4)
    c, r = hand_spheres(opening)
    world = np.einsum("nij,mj->nmi", Ts[:, :3, :3], c) + Ts[:, None, :3, 3]
    d = appliance_distance(env, world.reshape(-1, 3)).reshape(len(Ts), len(c)) - r[None]
    return d.min(axis=1)


def _blocked(d: np.ndarray) -> bool:
    """A path (its distances ``d`` from the start on) runs the hand into an appliance: it comes
    closer than it starts and than :data:`HAND_CLEARANCE`."""
    return bool(d.min() < min(HAND_CLEARANCE, float(d[0])) - 1e-3)


def _reach_path(env: Environment, label: str, T0: np.ndarray, T1: np.ndarray, duration: float, frame: np.ndarray | None,
                target: str, kind: str) -> np.ndarray:
    """(N, 4, 4) TCP poses of the learned reach ``label`` from ``T0`` to ``T1``, as planned."""
    m = env.ctx.motion.plan(label, T0, T1, duration, env.ctx.path_dt, frame=frame, target=target, kind=kind)
    Ts = np.tile(np.eye(4), (len(m.positions), 1, 1))
    Ts[:, :3, :3], Ts[:, :3, 3] = m.rotations, m.positions
    return Ts


def arm_heights(q: np.ndarray, env: Environment) -> np.ndarray:
    """(N,) height (m) above the table top (world z = 0) of the lowest point of the arm from its
    elbow to its wrist at each joint configuration of ``q`` (N, n): its skeleton
    (:meth:`~manualbot.robot.ik.IKSolver.arm_points`) without the first two points (base,
    shoulder) and the last three (flange, hand), and the links' midpoints between."""
    out = np.empty(len(q))
    for i, qi in enumerate(q):
        fore = env.ctx.ik.arm_points(qi)[2:-3]
        out[i] = min(float(fore[:, 2].min()), float((0.5 * (fore[:-1] + fore[1:]))[:, 2].min()))
    return out


def arm_clear_of_table(q: np.ndarray, env: Environment) -> int:
    """How many leading joint configurations of ``q`` (N, n) keep the arm from its elbow to its
    wrist :data:`ARM_TABLE_CLEARANCE` above the table top (:func:`arm_heights`). IK may carry
    the hand where it is sent while the elbow or forearm sweeps the table."""
    low = np.flatnonzero(arm_heights(q, env) < ARM_TABLE_CLEARANCE)
    return int(low[0]) if len(low) else len(q)


def executed_path(env: Environment, Ts: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The TCP poses the hand passes through when the arm is sent along ``Ts`` from joint angles
    ``q0`` (the planned path, or the joint-space detour the skills fall back on:
    :func:`~manualbot.execute.skills.joint_path`), and the joint angles on the way (N, n); None
    when the arm cannot get there."""
    try:
        q, detour = sk.joint_path(env.ctx, Ts, q0)
    except Unreachable:
        return None
    return (_hand_poses(env, q) if detour else Ts), q


def clear_lead_in(env: Environment, label: str, goal: np.ndarray, duration: float, frame: np.ndarray | None,
                  target: str, kind: str, grip: float | None = None) -> sk.SkillResult | None:
    """Before the learned reach ``label`` to TCP pose ``goal``: when the hand, moved as the arm
    will move it (:func:`executed_path`), would run into an appliance, back it out level first,
    away from the appliance (the horizontal direction the distance grows fastest in, else
    towards the arm's base), by the first of :data:`BACK_OUT_M` from where the reach is clear.
    The fingers are taken as open as they are or as the reach opens them to (``grip``, m per
    finger), whichever is wider. When the arm, on that path, would sweep the table with its
    elbow or forearm (:func:`arm_clear_of_table`), the elbow is placed first
    (:func:`_place_elbow`). Returns the move's result, or None when the reach is clear as it is
    (or nothing clears it: the reach then runs as planned)."""
    robot = env.ctx.robot
    opening = max(float(robot.gripper_opening()), grip or 0.0)
    T0, q0 = robot.tcp_pose(), robot.joint_positions()
    reach = executed_path(env, _reach_path(env, label, T0, goal, duration, frame, target, kind), q0)
    if reach is None:
        return None
    hand_blocked = _blocked(hand_distance(env, reach[0], opening))
    if arm_clear_of_table(reach[1], env) < len(reach[1]):
        placed = _place_elbow(env, label, goal, duration, frame, target, kind, opening)
        if placed is not None or not hand_blocked:
            return placed
    if not hand_blocked:
        return None
    for away in _away_directions(env, T0, opening):
        for d in BACK_OUT_M:
            T1 = sk.pose(T0[:3, :3], T0[:3, 3] + d * away)
            out = executed_path(env, _segment(T0, T1), q0)
            if out is None or _blocked(hand_distance(env, out[0], opening)):
                break  # this way runs into something too (or out of reach)
            on = executed_path(env, _reach_path(env, label, T1, goal, duration, frame, target, kind), out[1][-1])
            if on is None or _blocked(hand_distance(env, on[0], opening)):
                continue
            return sk.MovingToPos(T1, BACK_OUT_S, target=f"hand backed out {100 * d:.0f} cm before the reach to the {target}").run(env.ctx)
    return None


def _place_elbow(env: Environment, label: str, goal: np.ndarray, duration: float, frame: np.ndarray | None,
                 target: str, kind: str, opening: float) -> sk.SkillResult | None:
    """Turn the elbow, the hand staying where it is, to the first placement
    (:func:`~manualbot.execute.skills.elbow_placements`) from which the learned reach keeps the
    arm off the table and the hand clear, the elbow turning with the hand held still
    (:func:`self_motion`) and the arm no nearer the table on the way (:func:`_arm_dips`); None
    when none does."""
    robot, ik = env.ctx.robot, env.ctx.ik
    T0, q0 = robot.tcp_pose(), robot.joint_positions()
    for q1 in sk.elbow_placements(ik, T0, q0):
        if float(np.abs(q1 - q0).max()) < 1e-3:
            continue  # where it is
        move = self_motion(ik, q0, q1)
        if move is None or _arm_dips(move, env):
            continue
        on = executed_path(env, _reach_path(env, label, T0, goal, duration, frame, target, kind), q1)
        if on is None or arm_clear_of_table(on[1], env) < len(on[1]) or _blocked(hand_distance(env, on[0], opening)):
            continue
        return sk.FollowingJointPath(move, ELBOW_S, target=f"elbow placed for the reach to the {target}").run(env.ctx)
    return None


def self_motion(ik: IKSolver, q0: np.ndarray, q1: np.ndarray) -> np.ndarray | None:
    """(N, n_joints) joint angles from ``q0`` to ``q1``, two solutions for one TCP pose, that keep
    the hand at that pose all the way (the redundant arm's elbow turning alone): the IK of the
    pose from references eased from one to the other (the arm-angle IK takes the elbow from its
    reference), at least 12 and enough that the eased references step less than half
    :data:`SELF_MOTION_STEP`. None when the IK jumps on the way (by more than
    :data:`SELF_MOTION_STEP` rad in a joint between samples). A joint-space move between the
    two would swing the hand about: one had put the fingers on the table."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    n = max(12, math.ceil(1.875 * float(np.abs(q1 - q0).max()) / (0.5 * SELF_MOTION_STEP)) + 1)  # 1.875: min-jerk's peak rate
    T = ik.fk(q0)
    q = [np.asarray(q0, float)]
    try:
        q += [ik.solve_pose(T, ref) for ref in _joint_move(q0, q1, n)[1:-1]]
    except Unreachable:
        return None
    q.append(np.asarray(q1, float))
    path = np.stack(q)
    if float(np.abs(np.diff(path, axis=0)).max()) > SELF_MOTION_STEP:
        return None
    return path


def _joint_move(q0: np.ndarray, q1: np.ndarray, n: int = 24) -> np.ndarray:
    """(n, n_joints) joint angles of a minimum-jerk joint-space move, as samples to check it by."""
    return sk.min_jerk(np.asarray(q0, float), np.asarray(q1, float), n)


def _strays(p: np.ndarray) -> bool:
    """The hand's positions ``p`` (N, 3) on a move stray more than :data:`JOINT_MOVE_STRAY` from
    the straight line between its ends (near an appliance, where loose objects the model does
    not hold may stand too, a wide swing is not taken)."""
    a, b = p[0], p[-1]
    ab = b - a
    s = np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return bool(np.linalg.norm(p - (a + s[:, None] * ab), axis=1).max() > JOINT_MOVE_STRAY)


def _hand_poses(env: Environment, q: np.ndarray) -> np.ndarray:
    """(N, 4, 4) TCP poses at joint angles ``q`` (N, n)."""
    return np.stack([env.ctx.ik.fk(qi) for qi in q])


def clear_joint_move(env: Environment, q_goal: np.ndarray, duration: float, target: str) -> sk.SkillResult:
    """Move the arm to joint angles ``q_goal`` (e.g. the configuration chosen to grasp a handle
    from) with the hand, at its present opening, clear of the perceived appliances and the arm
    no nearer the table than it is (:func:`_arm_dips`): in joint space when that path is clear
    and keeps the hand near the straight line between its ends (:func:`_strays`); else the hand
    along straight lines, to the goal's pose or first to it backed off along its approach and
    raised (:data:`VIA_OFFSETS_M`), and the elbow turned to ``q_goal`` there with the hand held
    still (:func:`self_motion`), the first such route that is clear, from the arm as it stands or
    with its elbow turned first (an elbow low by the table may leave no straight line the IK
    follows). A joint-space move between
    two hand poses near a handle swings the hand wide; one had swept the fingers through a lid's
    handle and nudged the lid off where it was perceived, another had put them on the table.
    When nothing is clear, the joint-space move (it reports what stops it)."""
    robot, ik = env.ctx.robot, env.ctx.ik
    opening = float(robot.gripper_opening())
    q0 = robot.joint_positions()

    def clear(q: np.ndarray, joint_space: bool) -> bool:
        poses = _hand_poses(env, q)
        return (not _arm_dips(q, env) and not (joint_space and _strays(poses[:, :3, 3]))
                and not _blocked(hand_distance(env, poses, opening)))

    if clear(_joint_move(q0, q_goal), True):
        return sk.MovingToConfiguration(q_goal, duration, target=target).run(env.ctx)
    T0, T_goal = robot.tcp_pose(), ik.fk(q_goal)
    def starts() -> Iterator[tuple[np.ndarray, np.ndarray, str]]:
        """Where a route starts: as the arm stands, then (worked out only when needed) with its
        elbow turned first."""
        yield q0, q0[None], ""
        for qs in sk.elbow_placements(ik, T0, q0):
            turn = self_motion(ik, q0, qs) if float(np.abs(qs - q0).max()) > 1e-3 else None
            if turn is not None:
                yield qs, turn, ", the elbow turned first"

    for qs, turn, first in starts():
        for d, up in ((0.0, 0.0), *VIA_OFFSETS_M):
            T_via = sk.pose(T_goal[:3, :3], T_goal[:3, 3] - d * T_goal[:3, 2] + np.array([0.0, 0.0, up]))
            route = _cartesian_route(ik, [T0, T_via, T_goal] if d or up else [T0, T_goal], qs, q_goal)
            if route is None:
                continue
            route = np.concatenate([turn, route[1:]])
            if not clear(route, False):
                continue
            how = "straight" if not (d or up) else f"{100 * d:.0f} cm back and {100 * up:.0f} cm up first"
            return sk.FollowingJointPath(route, duration + VIA_IN_S * (2 if first else 1), target=f"{target}, {how}{first}").run(env.ctx)
    return sk.MovingToConfiguration(q_goal, duration, target=target).run(env.ctx)


def _segment(T0: np.ndarray, T1: np.ndarray) -> np.ndarray:
    """(N, 4, 4) TCP poses of a straight minimum-jerk move from ``T0`` to ``T1``, turning on the
    way: at least 12, and one per :data:`SEGMENT_STEP_M` and per :data:`SEGMENT_STEP_RAD` (the IK
    path takes joint steps of at most 0.2 rad between poses)."""
    turn = math.acos(float(np.clip((np.trace(T0[:3, :3].T @ T1[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
    n = max(12, math.ceil(float(np.linalg.norm(T1[:3, 3] - T0[:3, 3])) / SEGMENT_STEP_M), math.ceil(turn / SEGMENT_STEP_RAD)) + 1
    return sk.straight_poses(T0, T1, sk.min_jerk(np.zeros(1), np.ones(1), n)[:, 0])


def _cartesian_route(ik: IKSolver, poses: list[np.ndarray], q0: np.ndarray, q_goal: np.ndarray) -> np.ndarray | None:
    """Joint angles carrying the hand along straight lines through ``poses`` from joint angles
    ``q0`` (at ``poses[0]``), then turning the elbow to ``q_goal`` (at ``poses[-1]``) with the
    hand held still; None when the arm cannot."""
    q = [np.asarray(q0, float)[None]]
    try:
        for A, B in zip(poses[:-1], poses[1:]):
            q.append(ik.ik_path(_segment(A, B), q[-1][-1])[1:])
    except Unreachable:
        return None
    turn = self_motion(ik, q[-1][-1], q_goal)
    if turn is None:
        return None
    q.append(turn[1:])
    return np.concatenate(q)


def _arm_dips(q: np.ndarray, env: Environment) -> bool:
    """On joint path ``q`` the arm's elbow or forearm comes nearer the table top than
    :data:`ARM_TABLE_CLEARANCE` and than it starts (an arm that stands low may stay so)."""
    h = arm_heights(q, env)
    return bool(h.min() < min(ARM_TABLE_CLEARANCE, float(h[0])) - 1e-3)


def _away_directions(env: Environment, T0: np.ndarray, opening: float) -> list[np.ndarray]:
    """Level unit directions to back out in: along the horizontal gradient of the hand's distance
    from the appliances (where it grows fastest), then towards the arm's base."""
    out = []
    e = 0.005
    g = np.array([hand_distance(env, sk.pose(T0[:3, :3], T0[:3, 3] + e * u)[None], opening)[0]
                  - hand_distance(env, sk.pose(T0[:3, :3], T0[:3, 3] - e * u)[None], opening)[0]
                  for u in np.eye(3)[:2]])
    if np.linalg.norm(g) > 1e-6:
        out.append(np.append(g / np.linalg.norm(g), 0.0))
    base = env.ctx.robot.T_world_base[:3, 3] - T0[:3, 3]
    base[2] = 0.0
    if np.linalg.norm(base) > 1e-6:
        u = base / np.linalg.norm(base)
        if not out or float(out[0] @ u) < math.cos(math.radians(10.0)):
            out.append(u)
    return out


__all__ = ["HAND_CLEARANCE", "ARM_TABLE_CLEARANCE", "arm_heights", "arm_clear_of_table", "hand_spheres", "geom_distance", "appliance_distance", "hand_distance", "executed_path", "clear_lead_in", "clear_joint_move", "self_motion"]
