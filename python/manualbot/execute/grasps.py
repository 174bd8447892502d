"""How the robot grasps what it acts on (robot side): the grasp of a loose object (from its
declared grasp) or of an appliance part's handle, and for a hinged part's handle the grasp that
carries its swing, and the swing made in strokes when no one grasp carries it.

A handle is grasped from the part's front as when the part is shut, turned with the part's
perceived angle about its hinge (:func:`front_rotation`). Before a hinged part is swung, the
swing is checked as it will run (:func:`hinged_sequence`: the approach, the swing as
:func:`~manualbot.execute.turning.turn_to` makes it, the withdrawal) for the arm's reach and the
forearm's clearance from the table (:func:`carried`); :func:`hinged_grasp` picks the grasp
(elbow placement, or the grasp turned about the hinge) that carries all of it, else most of it,
and :func:`swing_held` makes the rest in further strokes, grasping the handle again between them.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from manualbot.errors import ExecutionError, Unreachable
from manualbot.execute import skills as sk
from manualbot.execute.clearance import arm_clear_of_table, clear_joint_move
from manualbot.execute.grounding import Grounding
from manualbot.execute.motions import rotation_about
from manualbot.execute.turning import hinge_of, swing_path, turn_to

if TYPE_CHECKING:
    from manualbot.execute.registry import Environment

PART_GRASP_CLEARANCE = 0.02  # m each finger stays clear of a handle or knob before closing on it
# fractions of a swing a handle's grasp is turned against it (negative: with it) when no elbow carries it
HINGE_PRETURN = (0.5, 0.25, -0.25, -0.5)
APPROACH_POSES = 8  # poses the check of a handle's approach samples
MAX_STROKES = 4  # a hinged part's swing is made in at most this many grasps
STROKE_MARGIN = math.radians(3.0)  # a stroke stops this short of where the arm's reach ends
STROKE_MIN = math.radians(5.0)  # a stroke that turns the part less than this gets nowhere
WENT_ON = math.radians(2.0)  # a part let go between strokes that turns on more than this went on by itself
STROKE_MIN_POSES = 5  # swing poses a grasp must carry to count (see hinged_grasp)
PART_PREGRASP = 0.05  # m the hand stands off a handle or knob before approaching it (the fingers are open only a little)


def front_rotation(target: Grounding, env: Environment) -> np.ndarray:
    """Tool orientation grasping a part's handle from its front: horizontal, along the site's +x
    (into the face it looks out of) as the part stands closed, and turned with a hinged part's
    perceived angle about its hinge, so the fingers meet the handle as they do when it is shut."""
    p = env.part(target)
    T = env.scene.part_pose(target.name)
    if p.hinge is None:
        return sk.side_rotation(math.atan2(T[1, 0], T[0, 0]))
    angle = env.scene.joint(target.name)
    a = _turned_about_hinge(target, env, T[:3, :3], -angle)[:, 0]  # the site's +x with the part shut
    return _turned_about_hinge(target, env, sk.side_rotation(math.atan2(a[1], a[0])), angle)


def grasp_skill(target: Grounding, env: Environment, reach: bool, R: np.ndarray | None = None) -> sk.GraspingObject:
    """The grasp of an object (from its declared grasp) or of a part's handle (from its front, or
    with tool orientation ``R``)."""
    if target.kind == "object":
        o = env.obj(target)
        return sk.GraspingObject(target.name, env.grasp_point(target.name), o.grasp.radius, R=env.grasp_R.get(target.name),
                                 reach=reach, from_above=o.grasp.approach == "top", frame=env.frame_of(target))
    p = env.part(target)
    if p.grasp is None:
        raise ExecutionError(f"the {target.name} declares no grasp (task.json parts.{target.name}.grasp)")
    T = env.scene.part_pose(target.name)
    if R is None:
        R = front_rotation(target, env)
    # a handle or knob sits among other parts: the fingers open only as far as it needs
    return sk.GraspingObject(target.name, T[:3, 3], p.grasp.radius, R=R, from_above=False, lift=0.0, pregrasp=PART_PREGRASP,
                             reach=reach, frame=T, kind="part", open_to=p.grasp.radius + PART_GRASP_CLEARANCE)


def hinged_sequence(target: Grounding, env: Environment, g: sk.GraspingObject, R: np.ndarray, goal: float) -> np.ndarray:
    """(N, 4, 4) TCP poses of what follows the pre-grasp of a hinged part's handle held with tool
    orientation ``R``: the approach (:data:`APPROACH_POSES`), the swing to angle ``goal`` (rad)
    about the perceived hinge as :func:`turn_to` will make it, the withdrawal."""
    p = env.part(target)
    assert p.hinge is not None
    pre, at = g._pregrasp_position(R), np.asarray(g.position, float)
    s = np.linspace(0.0, 1.0, APPROACH_POSES)[:, None]
    poses = [sk.pose(R, x) for x in pre + s * (at - pre)]
    swing = swing_path(target, env, sk.pose(R, at), goal)
    end = swing[-1]
    withdraw = sk.pose(end[:3, :3], end[:3, 3] - 0.05 * end[:3, 2] + np.array([0.0, 0.0, 0.05]))
    return np.concatenate([np.stack(poses), swing[1:], withdraw[None]])


def swing_goal(target: Grounding, env: Environment) -> float:
    """The angle (rad) a hinged part is grasped to be turned to: shut when it stands more than half
    open, else open."""
    p = env.part(target)
    assert p.hinge is not None
    return 0.0 if env.scene.joint(target.name) > 0.5 * p.hinge.open_angle else p.hinge.open_angle


def _turned_about_hinge(target: Grounding, env: Environment, R: np.ndarray, angle: float) -> np.ndarray:
    """Tool orientation ``R`` turned by ``angle`` rad about the part's perceived hinge axis. The
    swing itself turns the hand this way about the handle, so the fingers hold the handle as they
    do part-way through a swing."""
    p = env.part(target)
    assert p.hinge is not None
    hinge = env.scene.part_pose(target.name, site=p.hinge.site)
    return rotation_about(hinge[:3, :3] @ np.asarray(p.hinge.axis), np.array([angle]))[0] @ R


def _reachable_prefix(Ts: np.ndarray, env: Environment, q0: np.ndarray) -> int:
    """How many leading poses of ``Ts`` (N, 4, 4) the arm follows as one continuous joint path
    from joint angles ``q0`` (bisection over prefixes; a path's prefix is planned as its start)."""
    ik = env.ctx.ik
    lo, hi = 0, len(Ts) + 1  # lo poses are reachable, hi are not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        try:
            ik.ik_path(Ts[:mid], q0)
            lo = mid
        except Unreachable:
            hi = mid
    return lo


def carried(Ts: np.ndarray, env: Environment, q0: np.ndarray) -> int:
    """How many leading poses of ``Ts`` the arm carries from ``q0``: one continuous joint path
    (:func:`_reachable_prefix`) with the forearm clear of the table
    (:func:`~manualbot.execute.clearance.arm_clear_of_table`)."""
    n = _reachable_prefix(Ts, env, q0)
    return arm_clear_of_table(env.ctx.ik.ik_path(Ts[:n], q0), env) if n else 0


def _configuration_for(Ts: np.ndarray, env: Environment) -> tuple[np.ndarray, int] | None:
    """Joint angles at ``Ts[0]`` from which the pose sequence is one continuous, reachable joint
    path, and how many of its poses that carries (all, when any elbow placement carries them;
    else the most any does): the redundant arm's elbow is placed before a long constrained
    motion, since the configuration a reach happens to end in may not carry through it."""
    ik = env.ctx.ik
    starts: list[np.ndarray] = []
    for q0 in sk.elbow_placements(ik, Ts[0], env.ctx.robot.joint_positions()):
        try:
            if arm_clear_of_table(ik.ik_path(Ts, q0), env) == len(Ts):
                return q0, len(Ts)
        except Unreachable:
            pass
        starts.append(q0)
    return max(((q0, carried(Ts, env, q0)) for q0 in starts), key=lambda t: t[1], default=None)


def hinged_grasp(target: Grounding, env: Environment, g: sk.GraspingObject, R0: np.ndarray,
                  goal: float) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(tool orientation, joint angles at the pre-grasp, what was chosen) to grasp hinged part
    ``target``'s handle (grasp ``g``) with, to swing it to ``goal`` (rad): ``R0`` with the elbow
    placed to carry the whole swing, else ``R0`` turned about the hinge axis against (or with)
    the swing by the fractions :data:`HINGE_PRETURN` of it (the swing's ends, where a lid's handle
    is often at the edge of the arm's reach, then leave the hand less turned); for a part standing
    part-way open, also as the hand would hold it shut, and from there a quarter or half of the
    swing against it (a grasp again after a stroke: the hand's reachable pitch stays where it
    was, the handle has turned). When none carries all of it, the one that carries most
    (:func:`swing_held` makes the rest in further strokes); None when none carries the approach
    and a few degrees of swing."""
    now = env.scene.joint(target.name)
    swing = goal - now
    turns = [-f * swing for f in (0.0, *HINGE_PRETURN)]
    if abs(now) > STROKE_MIN:  # a part part-way open: also as the hand held it shut, and turned on from there
        turns += [t for t in (-now - f * swing for f in (0.0, 0.25, 0.5)) if min(abs(t - u) for u in turns) > STROKE_MIN]
    best: tuple[np.ndarray, np.ndarray, str, int] | None = None
    for turn in turns:
        R = _turned_about_hinge(target, env, R0, turn)
        Ts = hinged_sequence(target, env, g, R, goal)
        found = _configuration_for(Ts, env)
        if found is None:
            continue
        q0, n = found
        what = "elbow placement" if turn == 0.0 else f"pre-grasp turned {math.degrees(turn):+.0f} deg about the hinge"
        if n >= len(Ts) - 1:  # all of it (a withdrawal out of reach has shorter ones)
            return R, q0, what
        if best is None or n > best[3]:
            best = (R, q0, what, n)
    if best is None or best[3] < APPROACH_POSES + STROKE_MIN_POSES:
        return None
    return best[0], best[1], f"{best[2]} (carries part of the swing)"


def swing_held(target: Grounding, env: Environment, goal: float, tolerance: float = 0.0) -> sk.SkillResult:
    """Swing the held handle of hinged part ``target`` to angle ``goal`` (rad) about its perceived
    hinge (:func:`turn_to`): in one swing when the arm carries it from the grasp it holds, else in
    strokes, as a person re-grips a lid their wrist cannot turn all the way: as far as the arm
    reaches (less :data:`STROKE_MARGIN`), let go, grasp again to carry the rest
    (:func:`_regrasp`), at most :data:`MAX_STROKES` strokes. The swing may end up to
    ``tolerance`` (rad) short of ``goal`` when the arm reaches no further; a grasp that carries
    less than a stroke then turns the part as far as it reaches less :data:`STROKE_MARGIN` (or
    less half of it, when that is smaller), when this brings it within ``tolerance``."""
    strokes = 0
    while True:
        robot = env.ctx.robot
        now, T = env.scene.joint(target.name), robot.tcp_pose()
        path = swing_path(target, env, T, goal)
        n = carried(path, env, robot.joint_positions())
        sign = 1.0 if goal >= now else -1.0
        turned = sk.turned_about(path[:, :3, :3], hinge_of(target, env, T[:3, 3])[:3, 2])
        reach = float(turned[max(n - 1, 0)])  # rad the arm carries the part on from here
        stroke_goal = now + reach - sign * STROKE_MARGIN
        if n < len(path) and sign * (stroke_goal - now) < STROKE_MIN:  # this grasp carries no full stroke
            last = now + reach - sign * min(STROKE_MARGIN, 0.5 * abs(reach))  # as far as it reaches, a margin kept
            if sign * (goal - now) <= tolerance:
                t = env.ctx.robot.time
                r = sk.SkillResult("RotatingObject", target.name, True, f"stopped {math.degrees(abs(goal - now)):.0f} deg short of "
                                   f"{math.degrees(goal):.0f} deg: the arm reaches no further", t, t)
                break
            if sign * (goal - last) <= tolerance:  # that last bit brings it close enough
                strokes += 1
                r = turn_to(target, env, last)
                break
        strokes += 1
        if n >= len(path) or strokes >= MAX_STROKES or sign * (stroke_goal - now) < STROKE_MIN:
            r = turn_to(target, env, goal)  # all of it, or the swing reports what stops it
            break
        r = turn_to(target, env, stroke_goal)
        if not r.ok:
            break
        r = _regrasp(target, env, goal, tolerance)
        if not r.ok or env.holding != target.name:  # failed, or the part went on by itself
            break
    r.details["strokes"] = strokes
    return r


def _regrasp(target: Grounding, env: Environment, goal: float, tolerance: float) -> sk.SkillResult:
    """Let go of hinged part ``target``'s handle and grasp it again, chosen (:func:`hinged_grasp`)
    to carry its swing on to ``goal`` (rad) from the angle it is perceived at now; not when, let
    go, it went on by itself (:data:`WENT_ON`) to within ``tolerance`` (rad) of ``goal`` (a lid
    that falls shut by its weight, a door that swings on): the hand stays off it."""
    name = target.name
    left_at = env.scene.joint(name)  # as last perceived, at the stroke's end
    r = sk.ReleasingObject(name).run(env.ctx)
    env.holding = None
    if not r.ok:
        return r
    env.observe([target])
    seen = env.scene.joint(name)
    if abs(goal - seen) <= tolerance and abs(goal - seen) < abs(goal - left_at) - WENT_ON:
        t = env.ctx.robot.time
        return sk.SkillResult("RotatingObject", name, True, f"the {name} went on to {math.degrees(seen):.0f} deg by itself when let go",
                              t, t, details={"perceived_deg": math.degrees(seen)})
    g = grasp_skill(target, env, False)
    found = hinged_grasp(target, env, g, front_rotation(target, env), goal)
    if found is None:
        t = env.ctx.robot.time
        return sk.SkillResult("GraspingObject", name, False, f"unreachable: no grasp of the {name} at "
                              f"{math.degrees(env.scene.joint(name)):.0f} deg carries its swing on", t, t)
    R, q0, what = found
    env.ctx.robot.set_gripper(g.opening(env.ctx), timeout=0.5)  # as open as the approach will be, not wider
    r = clear_joint_move(env, q0, 2.0, f"{name} grasped again: {what}")
    if not r.ok:
        return r
    env.observe([target])  # where the handle is now, before the fingers go round it
    env.grasp_R[name] = R
    r = grasp_skill(target, env, False, R).run(env.ctx)
    if r.ok:
        env.holding = name
    return r


__all__ = [
    "front_rotation", "grasp_skill", "hinged_sequence", "swing_goal", "hinged_grasp", "carried", "swing_held",
    "HINGE_PRETURN", "PART_PREGRASP", "PART_GRASP_CLEARANCE", "MAX_STROKES",
]
