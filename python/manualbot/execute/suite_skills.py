"""Skills beyond the thesis's six (robot side): inserting, pouring, lifting a lid, pressing and holding.

Each class is one entry of the skill registry (:data:`manualbot.execute.registry.SKILLS`), keyed
by the plan's skill name (:data:`manualbot.plan.SUITE_SKILLS`). Like every skill they act on
what the task folder declares and the robot perceives, never on a task's or part's name:

- :class:`Inserting` (``InsertingObject``): the held object is carried above a ``slot`` part,
  turned so that a box's long side runs along the slot (the site's x axis), and lowered straight
  down until its base is the slot's ``insert.depth_m`` below the opening; the plan's
  ``ReleasingObject`` lets go.
- :class:`Pouring` (``PouringObject``): the held vessel is lifted, carried beside a container
  part's opening (its ``fill``) so that, tilted by :data:`POUR_TILT` about the hand's approach
  axis (a wrist roll), its lip is :data:`LIP_ABOVE` above the opening (:data:`LIP_ABOVE_LOW`
  when the arm does not reach that); it is held tilted for :data:`POUR_SECONDS` and set upright
  again. Which side it tips to is the one the arm reaches and where the vessel, as it tips, keeps
  :data:`VESSEL_CLEARANCE` from the perceived appliance (an opened lid stands beside the
  opening); a round vessel may be carried turned about the vertical (:data:`POUR_HEADINGS_DEG`)
  when no tipping is reachable as it is held.
- :class:`LiftingPart` (``LiftingPart``): the grasped handle of a hinged lid swings about the
  perceived hinge to the lid's open angle (``lower``/``close``: to 0), in strokes with the handle
  grasped again between them when one grasp cannot carry the whole swing
  (:func:`manualbot.execute.grasps.swing_held`; it may stop half of :data:`LID_TOLERANCE`
  short where the arm reaches no further); the lid's angle is then perceived again and must be
  within :data:`LID_TOLERANCE` of the goal.
- :class:`PressingAndHolding` (``PressingAndHolding``): a pressed part (a lever pushed down
  along its slide, or a key held) is pushed ``press.depth_m`` past its face along its press axis
  and held ``press.hold_s``; a downward press is made with the lower edge of the closed fingers
  of a horizontal hand (the arm's strong pose), a horizontal one with the finger tips.

:func:`skip_reason` reads the task folder's ``skips``: plan steps on things the robot is not
meant to handle (what the arm cannot reach) are skipped, with the folder's reason.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from manualbot import plan
from manualbot.errors import ExecutionError, Unreachable
from manualbot.execute import skills as sk
from manualbot.execute.clearance import appliance_distance
from manualbot.execute.grounding import Grounding, tokens
from manualbot.execute.motions import hinge_frame
from manualbot.robot.gripper import FINGER_HALF
from manualbot.task_folder import TaskSpec

if TYPE_CHECKING:
    from manualbot.execute.registry import Environment

INSERT_CLEARANCE = 0.02  # m: the object's base this high above the slot's opening before it goes down
INSERT_RELEASE_GAP = 0.004  # m: let go this high above the slot's floor (it drops the rest)
POUR_TILT = math.radians(80.0)  # how far the vessel is tipped to pour
POUR_SECONDS = 3.0  # s held tipped
LIP_ABOVE = 0.05  # m: the vessel's lip above the opening while it pours
LIP_ABOVE_LOW = 0.03  # m: ... when the arm does not reach the tipping with the lip higher
POUR_CARRY_CLEARANCE = 0.03  # m: the vessel is carried this much above where it pours from
VESSEL_CLEARANCE = 0.005  # m the tipping vessel's wall keeps from the perceived appliance
POUR_HEADINGS_DEG = (0.0, 20.0, -20.0, 40.0, -40.0)  # a round vessel's carry turned about the vertical, tried in turn
PRESS_MIN_TRAVEL = 0.5  # of a press's declared depth the fingers must go past the face
LID_TOLERANCE = math.radians(20.0)  # perceived lid angle within this of the goal
LID_CLOSING_VERBS = frozenset({"lower", "close", "shut", "push"})
EDGE_CONTACT = 0.015  # m: a downward press touches this far along the fingers from the grasp centre
PRESS_STANDOFF = 0.04  # m before and after a press
PRESS_HEADINGS_DEG = (0.0, 15.0, -15.0, 30.0, -30.0)  # tried in turn for a downward press, from radial


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


def _held(step: plan.Skill, target: Grounding, env: Environment) -> None:
    env.obj(target)
    if env.holding != target.name:
        raise ExecutionError(f"cannot {step.action or 'move'} the {target.name}: the hand holds {env.holding or 'nothing'}")
    if not step.destination:
        raise ExecutionError(f"'{step.action} {step.target}' says where to, but the plan has no destination")


def _done(env: Environment, r: sk.SkillResult) -> sk.SkillResult:
    """Record a suite skill's outcome with the motions it made (the run's skill log)."""
    env.ctx.results.append(r)
    return r


def _fail(name: str, target: str, r: sk.SkillResult, t0: float, env: Environment) -> sk.SkillResult:
    return _done(env, sk.SkillResult(name, target, False, f"{r.target}: {r.reason}", t0, env.ctx.robot.time))


class Inserting:
    """InsertingObject: the held object into a slot, straight down (see module doc)."""

    def pre_pose(self, step: plan.Skill, target: Grounding, env: Environment) -> np.ndarray:
        """The TCP pose above the slot the object goes down from."""
        o = env.obj(target)
        dest = env.grounder.ground(step.destination)
        slot = env.part(dest)
        if slot.insert is None:
            raise ExecutionError(f"nothing can be inserted into the {dest.name} (a {slot.kind}; task.json parts.{dest.name}.insert)")
        T = env.scene.part_pose(dest.name)
        R = env.ctx.robot.tcp_pose()[:3, :3]
        heading = math.atan2(R[1, 2], R[0, 2])
        if o.shape.type == "cylinder":
            # round: any heading holds it alike; the radial one (from the arm's base) reaches furthest
            base = env.ctx.robot.T_world_base[:3, 3]
            turn = math.atan2(T[1, 3] - base[1], T[0, 3] - base[0]) - heading
        else:
            # the fingers closed across the box's narrow side: its long side runs along the
            # approach; turn the hand about the vertical so it runs along the slot (x of the site)
            turn = (math.atan2(T[1, 0], T[0, 0]) - heading + math.pi / 2) % math.pi - math.pi / 2  # a box is the same turned by pi
        R = _rotation(np.array([0.0, 0.0, 1.0]), turn) @ R
        h = o.grasp.height if o.grasp.height is not None else 0.6 * o.height
        return sk.pose(R, T[:3, 3] + np.array([0.0, 0.0, INSERT_CLEARANCE + h]))

    def run(self, step: plan.Skill, target: Grounding, env: Environment, reach: bool = True) -> sk.SkillResult:
        _held(step, target, env)
        t0 = env.ctx.robot.time
        above = self.pre_pose(step, target, env)
        dest = env.grounder.ground(step.destination)
        slot = env.part(dest)
        assert slot.insert is not None  # pre_pose checked it
        o = env.obj(target)
        h = o.grasp.height if o.grasp.height is not None else 0.6 * o.height
        site = env.scene.part_pose(dest.name)[:3, 3]
        down = sk.pose(above[:3, :3], site + np.array([0.0, 0.0, h - slot.insert.depth + INSERT_RELEASE_GAP]))
        T = env.ctx.robot.tcp_pose()
        lift = sk.MovingToPos(sk.pose(T[:3, :3], np.array([T[0, 3], T[1, 3], max(T[2, 3], above[2, 3])])), 1.0,
                              target=f"{target.name} up to the {dest.name}'s height")
        for s in (lift, sk.FollowingTrajectory("transport:place", above, 2.5, target=f"{target.name} above the {dest.name}"),
                  sk.MovingToPos(down, 1.5, target=f"{target.name} into the {dest.name}")):
            r = s.run(env.ctx)
            if not r.ok:
                return _fail("InsertingObject", target.name, r, t0, env)
        return _done(env, sk.SkillResult("InsertingObject", target.name, True, "", t0, env.ctx.robot.time, motion=r.motion,
                              details={"slot": dest.name, "depth_m": slot.insert.depth}))


class Pouring:
    """PouringObject: tip the held vessel over a container part's opening (see module doc)."""

    tilt: float = POUR_TILT
    seconds: float = POUR_SECONDS

    def _plan(self, step: plan.Skill, target: Grounding, env: Environment) -> tuple[np.ndarray, np.ndarray, float]:
        """(TCP pose before tipping, the approach axis, the signed tilt) that reaches."""
        o = env.obj(target)
        dest = env.grounder.ground(step.destination)
        if dest.kind == "part" and env.part(dest).fill is None:
            raise ExecutionError(f"the {dest.name} takes no liquid (a {env.part(dest).kind}; task.json parts.{dest.name}.fill)")
        opening = env.scene.part_pose(dest.name)[:3, 3] if dest.kind == "part" else env.grasp_point(dest.name)
        R_held = env.ctx.robot.tcp_pose()[:3, :3]
        up = np.array([0.0, 0.0, 1.0])
        h = o.grasp.height if o.grasp.height is not None else 0.6 * o.height
        ik, q = env.ctx.ik, env.ctx.robot.joint_positions()
        # the vessel stands beside the opening, on the side away from the appliance's hinged parts
        # (an opened lid stands up on the other side)
        app = env.task.parts[dest.name].appliance if dest.kind == "part" else ""
        moving = [env.scene.part_pose(n, site=site)[:3, 3] for n, p in env.task.parts.items() if p.appliance == app and p.hinge is not None
                  for site in (p.site, p.hinge.site)]

        def start(R: np.ndarray, sign: float, above: float = LIP_ABOVE) -> np.ndarray:
            a = R[:, 2]
            side = np.cross(a, up)
            side /= np.linalg.norm(side)
            lip = (o.height - h) * up + o.radius * sign * side  # from the grasp centre, upright
            return opening + np.array([0.0, 0.0, above]) - _rotation(a, sign * self.tilt) @ lip

        def clearance(R: np.ndarray, sign: float) -> float:
            return min((float(np.linalg.norm((start(R, sign) - m)[:2])) for m in moving), default=0.0)

        ring = np.linspace(0.0, 2.0 * math.pi, 12, endpoint=False)
        wall = np.array([[o.radius * math.cos(t), o.radius * math.sin(t), z] for z in np.linspace(-h, o.height - h, 4) for t in ring])
        problems = []
        for above in (LIP_ABOVE, LIP_ABOVE_LOW):
            for turn in POUR_HEADINGS_DEG:
                # a round vessel held from its side may be carried turned about the vertical: the
                # tipping then stands elsewhere around the opening, where the wrist may reach
                if turn and o.shape.type != "cylinder":
                    continue
                R = _rotation(up, math.radians(turn)) @ R_held
                a = R[:, 2]
                for sign in sorted((1.0, -1.0), key=lambda sg: clearance(R, sg), reverse=True):
                    phi = sign * self.tilt
                    P0 = start(R, sign, above)
                    fs = np.linspace(0.0, 1.0, 9)
                    Ts = np.stack([sk.pose(_rotation(a, f * phi) @ R, P0) for f in fs])
                    # the vessel's wall, carried in above the pouring pose and tipped from half the
                    # tilt on (upright at the pouring pose its base is level with the opening,
                    # beside it, and rises off the appliance's top as it tips): kept off the
                    # appliance (an opened lid, a panel beside the opening) by a margin
                    carried_in = P0 + np.array([0.0, 0.0, POUR_CARRY_CLEARANCE]) + wall
                    body = np.concatenate([carried_in] + [P0 + wall @ _rotation(a, f * phi).T for f in fs if f >= 0.5])
                    gap = float(appliance_distance(env, body).min())
                    if gap < VESSEL_CLEARANCE:
                        problems.append(f"the {target.name} would touch the appliance tipped on that side ({gap * 1000:.0f} mm)")
                        continue
                    try:
                        ik.solve_pose(sk.pose(R, P0 + np.array([0.0, 0.0, POUR_CARRY_CLEARANCE])), q)  # carried in from above
                        ik.ik_path(Ts, ik.solve_pose(Ts[0], q))
                    except Unreachable as err:
                        problems.append(str(err))
                        continue
                    return sk.pose(R, P0), a, phi
        distinct = list(dict.fromkeys(problems))
        raise Unreachable(f"no tipping of the {target.name} over the {dest.name} is reachable: {'; '.join(distinct[:4])}"
                          + (f" (and {len(distinct) - 4} more)" if len(distinct) > 4 else ""))

    def run(self, step: plan.Skill, target: Grounding, env: Environment, reach: bool = True) -> sk.SkillResult:
        _held(step, target, env)
        robot = env.ctx.robot
        t0 = robot.time
        try:
            start, axis, phi = self._plan(step, target, env)
        except Unreachable as err:
            return _done(env, sk.SkillResult("PouringObject", target.name, False, f"unreachable: {err}", t0, robot.time))
        T = robot.tcp_pose()
        high = start[2, 3] + POUR_CARRY_CLEARANCE
        over = sk.pose(start[:3, :3], np.array([start[0, 3], start[1, 3], high]))
        moves = [sk.MovingToPos(sk.pose(T[:3, :3], np.array([T[0, 3], T[1, 3], max(high, T[2, 3])])), 1.2, target=f"{target.name} up"),
                 sk.FollowingTrajectory("transport:place", over, 2.5, target=f"{target.name} over the {step.destination}"),
                 sk.MovingToPos(start, 0.8, target=f"{target.name} to the pouring pose"),
                 sk.RotatingObject(target.name, hinge_frame(start[:3, 3], axis), phi, duration=2.0)]
        for m in moves:
            r = m.run(env.ctx)
            if not r.ok:
                return _fail("PouringObject", target.name, r, t0, env)
        robot.wait(self.seconds)
        r = sk.RotatingObject(target.name, hinge_frame(start[:3, 3], axis), -phi, duration=1.5).run(env.ctx)
        if not r.ok:
            return _fail("PouringObject", target.name, r, t0, env)
        return _done(env, sk.SkillResult("PouringObject", target.name, True, "", t0, robot.time, motion="arc",
                              details={"tilt_deg": math.degrees(phi), "held_s": self.seconds, "into": step.destination}))


class LiftingPart:
    """LiftingPart: swing a grasped lid about its perceived hinge up (or down), then check the
    lid's perceived angle (see module doc)."""

    def run(self, step: plan.Skill, target: Grounding, env: Environment, reach: bool = True) -> sk.SkillResult:
        p = env.part(target)
        if p.hinge is None:
            raise ExecutionError(f"the {target.name} has no hinge to lift it about (a {p.kind})")
        robot = env.ctx.robot
        t0 = robot.time
        lowering = step.action.split(" ")[0].lower() in LID_CLOSING_VERBS
        goal = 0.0 if lowering else p.hinge.open_angle
        r = env.swing(target, goal, LID_TOLERANCE / 2)  # in strokes when one grasp cannot carry it all
        if not r.ok:
            return _fail("LiftingPart", target.name, r, t0, env)
        env.observe([target])
        seen = env.scene.joint(target.name)
        ok = abs(seen - goal) <= LID_TOLERANCE
        why = "" if ok else f"the {target.name} is seen at {math.degrees(seen):.0f} deg, not {math.degrees(goal):.0f} deg"
        return _done(env, sk.SkillResult("LiftingPart", target.name, ok, why, t0, robot.time, motion="arc",
                              details={"goal_deg": math.degrees(goal), "perceived_deg": math.degrees(seen)}))


class PressingAndHolding:
    """PressingAndHolding: push a pressed part along its press axis and hold it (see module doc)."""

    def _poses(self, target: Grounding, env: Environment) -> tuple[np.ndarray, np.ndarray, float]:
        """(TCP pose before the press, TCP pose pressed, hold seconds)."""
        p = env.part(target)
        if p.press is None or p.joint is None:
            raise ExecutionError(f"the {target.name} cannot be pressed (a {p.kind} without 'press')")
        T = env.scene.part_pose(target.name)
        d = T[:3, :3] @ np.asarray(p.press.axis)
        d /= np.linalg.norm(d)
        face = T[:3, 3]
        if abs(d[2]) < 0.7:  # sideways: the finger tips lead, as PressingButton does
            b = sk.PressingButton(target.name, face, d, depth=p.press.depth, standoff=PRESS_STANDOFF)
            pre = b.pre_pose()
            return pre, sk.pose(pre[:3, :3], pre[:3, 3] + (PRESS_STANDOFF + p.press.depth) * d), p.press.hold
        base = env.ctx.robot.T_world_base[:3, 3]
        radial = math.atan2(face[1] - base[1], face[0] - base[0])
        ik, q = env.ctx.ik, env.ctx.robot.joint_positions()
        problems = []
        for off in PRESS_HEADINGS_DEG:  # the heading nearest radial from which the press is reachable
            R = sk.side_rotation(radial + math.radians(off))
            # the contact is the fingers' lower (or upper) edge: the tool x axis points down
            edge = FINGER_HALF[0] * np.sign(np.dot(R[:, 0], d)) * R[:, 0] + EDGE_CONTACT * R[:, 2]
            pre = sk.pose(R, face - PRESS_STANDOFF * d - edge)
            pushed = sk.pose(R, face + p.press.depth * d - edge)
            try:
                ik.ik_path(np.stack([pre, pushed]), ik.solve_pose(pre, q))
            except Unreachable as err:
                problems.append(str(err))
                continue
            return pre, pushed, p.press.hold
        raise Unreachable(f"no heading reaches the {target.name} to press it: {problems[0]}")

    def pre_pose(self, step: plan.Skill, target: Grounding, env: Environment) -> np.ndarray:
        return self._poses(target, env)[0]

    def run(self, step: plan.Skill, target: Grounding, env: Environment, reach: bool = True) -> sk.SkillResult:
        robot = env.ctx.robot
        t0 = robot.time
        try:
            pre, pushed, hold = self._poses(target, env)
        except Unreachable as err:
            return _done(env, sk.SkillResult("PressingAndHolding", target.name, False, f"unreachable: {err}", t0, robot.time))
        robot.set_gripper(0.0, timeout=0.5)
        r = (sk.FollowingTrajectory("reach:press", pre, 2.5, target=f"{target.name} pre-press") if reach
             else sk.MovingToPos(pre, 0.6, target=f"{target.name} pre-press")).run(env.ctx)
        if not r.ok:
            return _fail("PressingAndHolding", target.name, r, t0, env)
        saved = env.ctx.max_tracking_error
        env.ctx.max_tracking_error = math.inf  # the part stops the fingers: that is the press, not a fault
        try:
            sk.MovingToPos(pushed, 0.8, target=f"{target.name} push").run(env.ctx)
            robot.wait(hold)
            reached = robot.tcp_pose()[:3, 3]
        finally:
            env.ctx.max_tracking_error = saved
        r = sk.MovingToPos(pre, 0.8, target=f"{target.name} let go").run(env.ctx)
        travel = float(np.linalg.norm(reached - pre[:3, 3]) - PRESS_STANDOFF)
        ok, why = r.ok, r.reason
        depth = env.part(target).press.depth  # type: ignore[union-attr]  (_poses checked it)
        if ok and travel < PRESS_MIN_TRAVEL * depth:  # the fingers stopped short: something is in the way
            ok, why = False, (f"the press stopped {1000 * travel:.0f} mm past the {target.name}'s face, short of its "
                              f"{1000 * depth:.0f} mm travel (blocked)")
        return _done(env, sk.SkillResult("PressingAndHolding", target.name, ok, why, t0, robot.time,
                              details={"travel_past_face_m": travel, "hold_s": hold}))


def skip_reason(step: plan.Skill, task: TaskSpec) -> str | None:
    """The task folder's reason to skip ``step`` (its target or destination is among a skip's
    words), or None."""
    for skip in task.skips:
        phrases = [set(tokens(w)) for w in skip.words]
        for t in (step.target, step.destination):
            words = set(tokens(t))
            if words and any(words <= ph for ph in phrases):
                return skip.reason
    return None


def skipped(step: plan.Skill, task: TaskSpec, t: float) -> sk.SkillResult | None:
    """A successful, empty result recording the skip of ``step`` (see :func:`skip_reason`)."""
    why = skip_reason(step, task)
    if why is None:
        return None
    return sk.SkillResult(step.name, step.target, True, "", t, t, motion="skipped", details={"skipped": why})


__all__ = ["Inserting", "Pouring", "LiftingPart", "PressingAndHolding", "skip_reason", "skipped"]
