"""The skill registry: plan skill names -> the code that carries a grounded step out (robot side).

Each entry is one class with ``run(step, target, env) -> SkillResult`` and, where a move can lead
up to it, ``pre_pose(step, target, env)`` (the TCP pose the skill starts from). Nothing here
branches on a part's name or on a task: what a skill does with its target follows from the
target's declared capabilities in the task folder — an object has a grasp; a part may have a
grasp (a handle), a press axis (a key), a hinge (a door or lid) or a place (a spout, an area).
A new skill is one class added to :data:`SKILLS`.

Where things are comes from :class:`Environment`: the robot's belief (appliances posed by ICP
from their models, hinged parts' angles, perceived objects), refreshed from a camera frame
before each step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Protocol

import numpy as np

from manualbot import plan
from manualbot.errors import ExecutionError, Unreachable
from manualbot.execute import skills as sk
from manualbot.execute.clear_view import move_out_of_view
from manualbot.execute.clearance import clear_joint_move, clear_lead_in
from manualbot.execute.grasps import carried, grasp_skill, hinged_grasp, hinged_sequence, swing_goal, swing_held
from manualbot.execute.grounding import Grounder, Grounding
from manualbot.execute.motions import object_frame
from manualbot.execute.online_reach import reach_for
from manualbot.execute.perceive import Detection, ObjectModel, locate_object
from manualbot.execute.suite_skills import Inserting, LiftingPart, Pouring, PressingAndHolding, skipped
from manualbot.execute.world_model import Frame, SceneModel
from manualbot.robot.camera import CameraInfo
from manualbot.task_folder import ObjectSpec, PartSpec, TaskSpec

PLACE_CLEARANCE = 0.004  # m above the table when an object is set down (it drops the rest)
LEVEL_TOLERANCE = math.radians(10.0)  # the fingers' closing axis this far off horizontal is levelled after a release
REACH_S = 2.5  # s a learned reach takes without a goal change
ON_TABLE_TOLERANCE = 0.01  # m: an object whose centre is this near half its height above the table stands on it
SET_BACK_GAP = 0.01  # m kept between an object set back where it was and another one standing near
CARRY_CLEARANCE = 0.03  # m a carried object's base keeps above the tops of the objects it may pass over


@dataclass
class Environment:
    """What skills know about the world: the task's models, the robot's belief, the robot."""

    task: TaskSpec
    ctx: sk.SkillContext
    scene: SceneModel
    objects: dict[str, ObjectModel]
    grounder: Grounder
    detections: dict[str, Detection] = field(default_factory=dict)
    grasp_R: dict[str, np.ndarray] = field(default_factory=dict)
    holding: str | None = None
    picked_from: dict[str, np.ndarray] = field(default_factory=dict)  # object -> its centre (m) when last picked off the table
    on_snapshot: Callable[[str], None] | None = None
    perception_log: list[dict[str, object]] = field(default_factory=list)

    def swing(self, target: Grounding, goal: float, tolerance: float = 0.0) -> sk.SkillResult:
        """Swing the held handle of hinged part ``target`` to ``goal`` (rad): :func:`~manualbot.execute.grasps.swing_held`."""
        return swing_held(target, self, goal, tolerance)

    def observe(self, grounded: list[Grounding]) -> None:
        """Re-observe before a step: a fresh frame, the appliances of the parts the step acts on
        re-located (pose and hinge angles), and the loose objects it acts on that are not in hand."""
        rgb, depth, cam = self.ctx.robot.capture()
        frame = Frame(rgb, depth, cam)
        apps = sorted({self.task.parts[g.name].appliance for g in grounded if g.kind == "part"})
        if apps:
            poses = self.scene.locate(frame, apps)
            for n, a in poses.items():
                self.perception_log.append({"t": self.ctx.robot.time, "appliance": n, "pose": list(a.pose), "joints": dict(a.joints),
                                            "fitness": a.fitness})
        for g in grounded:
            if g.kind == "object" and g.name != self.holding:
                try:
                    last = self.detections.get(g.name)
                    d = locate_object(rgb, depth, cam, self.objects[g.name], near=None if last is None else last.position)
                except ExecutionError as err:
                    if g.name not in self.detections:
                        self.detections[g.name] = self._look_past_arm(g.name, cam, err)
                        continue
                    # seen before and hidden now (the hand above it): the last sighting stands
                    self.perception_log.append({"t": self.ctx.robot.time, "object": g.name, "kept": str(err)})
                    continue
                self.detections[g.name] = d
                self.perception_log.append({"t": self.ctx.robot.time, "object": g.name, "position": d.position.tolist(),
                                            "score": d.score})

    def survey(self, frame: Frame) -> None:
        """Locate every loose object of the task in ``frame`` (the first one, the arm at rest):
        what a later step's frame shows hidden behind the arm is then known from this sighting.
        An object not found here is looked for when a step acts on it."""
        for name, model in self.objects.items():
            try:
                d = locate_object(frame.rgb, frame.depth, frame.camera, model)
            except ExecutionError as err:
                self.perception_log.append({"t": self.ctx.robot.time, "object": name, "survey": str(err)})
                continue
            self.detections[name] = d
            self.perception_log.append({"t": self.ctx.robot.time, "object": name, "position": d.position.tolist(),
                                        "score": d.score, "survey": True})

    def _look_past_arm(self, name: str, cam: CameraInfo, unseen: ExecutionError) -> Detection:
        """The object ``name``, not seen in the first frame (``unseen``), located in a frame taken
        with the arm moved out of the camera's view (:mod:`.clear_view`), the arm then back where
        it was; raises ``unseen`` when the empty hand cannot move away or the object stays unseen."""
        if self.holding is not None:
            raise unseen  # swinging a held thing about to look is worse than stopping
        q_back = move_out_of_view(self.ctx, cam)
        if q_back is None:
            raise unseen
        try:
            rgb, depth, cam = self.ctx.robot.capture()
            d = locate_object(rgb, depth, cam, self.objects[name])
        except ExecutionError as err:
            raise ExecutionError(f"{unseen}; with the arm out of view: {err}") from err
        finally:
            sk.MovingToConfiguration(q_back, 2.0, target="back from looking past the arm").run(self.ctx)
        self.perception_log.append({"t": self.ctx.robot.time, "object": name, "position": d.position.tolist(), "score": d.score,
                                    "looked_past_arm": True})
        return d

    def part(self, g: Grounding) -> PartSpec:
        if g.kind != "part":
            raise ExecutionError(f"{g.target!r} is the object {g.name}, not a part of an appliance")
        return self.task.parts[g.name]

    def obj(self, g: Grounding) -> ObjectSpec:
        if g.kind != "object":
            raise ExecutionError(f"{g.target!r} is the part {g.name}, not a loose object")
        return self.task.objects[g.name]

    def frame_of(self, g: Grounding) -> np.ndarray:
        """The 4x4 world frame, as perceived now, that motions on ``g`` were learned in: a part's
        site frame, or an object's frame at its grasp point (see :mod:`.motions`)."""
        if g.kind == "part":
            return self.scene.part_pose(g.name)
        return object_frame(self.grasp_point(g.name))

    def grasp_point(self, name: str) -> np.ndarray:
        """World position of an object's grasp point (on its axis, at its grasp height)."""
        if name not in self.detections:
            raise ExecutionError(f"the {name} was not perceived")
        o = self.task.objects[name]
        h = o.grasp.height if o.grasp.height is not None else 0.6 * o.height
        return self.detections[name].position + np.array([0.0, 0.0, h - o.height / 2])


class Skill(Protocol):
    """One registered skill: ``run`` carries a grounded plan step out; ``reach=False`` when a
    MovingToPos already brought the hand to where the skill starts."""

    def run(self, step: plan.Skill, target: Grounding, env: Environment, reach: bool = True) -> sk.SkillResult: ...


class LeadsIn(Skill, Protocol):
    """A skill a MovingToPos can lead up to: the TCP pose it starts from."""

    def pre_pose(self, step: plan.Skill, target: Grounding, env: Environment) -> np.ndarray: ...


def _press_skill(target: Grounding, env: Environment, reach: bool) -> sk.PressingButton:
    p = env.part(target)
    if p.press is None:
        raise ExecutionError(f"the {target.name} cannot be pressed (it is a {p.kind})")
    T = env.scene.part_pose(target.name)
    d = T[:3, :3] @ np.asarray(p.press.axis)
    held = f"{target.name} (held)"
    snap = (lambda: env.on_snapshot(held)) if env.on_snapshot is not None and p.press.hold > 1.0 else None  # noqa: E731
    return sk.PressingButton(target.name, T[:3, 3], d, depth=p.press.depth, hold=p.press.hold, reach=reach, while_held=snap,
                             frame=T)


class Grasping:
    """GraspingObject: close the fingers on an object (from its grasp) or a part's handle."""

    def pre_pose(self, step: plan.Skill, target: Grounding, env: Environment) -> np.ndarray:
        """The pre-grasp TCP pose; for a hinged part's handle whose front pre-grasp is out of
        reach (a lid standing far open), the grasp chosen to swing it (:func:`hinged_grasp`)."""
        g = grasp_skill(target, env, True)
        R = g.approach_rotation(env.ctx)
        if target.kind == "part" and env.part(target).hinge is not None:
            try:
                env.ctx.ik.solve_pose(sk.pose(R, g._pregrasp_position(R)), env.ctx.robot.joint_positions())
            except Unreachable:
                found = hinged_grasp(target, env, g, R, swing_goal(target, env))
                R = R if found is None else found[0]
        env.grasp_R[target.name] = R
        return sk.pose(R, g._pregrasp_position(R))

    def prepare(self, step: plan.Skill, target: Grounding, env: Environment) -> sk.SkillResult | None:
        """At the pre-grasp of a hinged part: move the arm in joint space to a configuration that
        carries through the swing that follows (:func:`swing_goal`), when the reach ended in one
        that does not (:func:`hinged_grasp`)."""
        if target.kind != "part" or env.part(target).hinge is None:
            return None
        g = grasp_skill(target, env, False)
        R0 = env.grasp_R.get(target.name, g.approach_rotation(env.ctx))
        goal = swing_goal(target, env)
        seq = hinged_sequence(target, env, g, R0, goal)
        if carried(seq, env, env.ctx.robot.joint_positions()) == len(seq):
            return None  # the arm is already in a configuration that works
        found = hinged_grasp(target, env, g, R0, goal)
        if found is None:
            return None  # nothing better: the skill will report what fails
        R, q0, what = found
        env.grasp_R[target.name] = R
        return clear_joint_move(env, q0, 2.0, f"{target.name} {what}")

    def run(self, step: plan.Skill, target: Grounding, env: Environment, reach: bool = True) -> sk.SkillResult:
        R = env.grasp_R.get(target.name) if target.kind == "part" else None  # as prepare() placed the hand
        r = grasp_skill(target, env, reach, R).run(env.ctx)
        if r.ok:
            env.holding = target.name
            d = env.detections.get(target.name) if target.kind == "object" else None
            if d is not None and abs(d.position[2] - env.obj(target).height / 2) < ON_TABLE_TOLERANCE:
                env.picked_from[target.name] = d.position.copy()  # where a put-down with no destination sets it back
        return r


class Pressing:
    """PressingButton: press a key or button along its declared axis, hold it as declared."""

    def pre_pose(self, step: plan.Skill, target: Grounding, env: Environment) -> np.ndarray:
        return _press_skill(target, env, True).pre_pose()

    def run(self, step: plan.Skill, target: Grounding, env: Environment, reach: bool = True) -> sk.SkillResult:
        return _press_skill(target, env, reach).run(env.ctx)


class Releasing:
    """ReleasingObject: open the fingers and withdraw."""

    def run(self, step: plan.Skill, target: Grounding, env: Environment, reach: bool = True) -> sk.SkillResult:
        held = env.holding
        r = sk.ReleasingObject(target.name).run(env.ctx)
        if held in env.task.parts:
            env.grasp_R.pop(held, None)  # a handle is grasped afresh from its front next time
            T = env.ctx.robot.tcp_pose()
            if r.ok and abs(T[2, 1]) > math.sin(LEVEL_TOLERANCE):
                # the fingers' closing axis tilted (a handle grasped turned with its part): level the
                # hand where it withdrew to, so the next reach starts as the demonstrated ones did
                z = T[:3, 2]
                sk.MovingToPos(sk.pose(sk.side_rotation(math.atan2(z[1], z[0])), T[:3, 3]), 1.0,
                               target=f"hand level after the {held}").run(env.ctx)
        env.holding = None
        return r


class Turning:
    """RotatingObject (and FollowingTrajectory on a hinged part): swing the held handle to the
    part's open angle (``close``/``shut`` verbs: to 0), following it by perception
    (:func:`turn_to`)."""

    def run(self, step: plan.Skill, target: Grounding, env: Environment, reach: bool = True) -> sk.SkillResult:
        p = env.part(target)
        if p.hinge is None:
            raise ExecutionError(f"the {target.name} has no hinge to turn about")
        closing = step.action.split(" ")[0].lower() in ("close", "shut", "lower", "push")
        return swing_held(target, env, 0.0 if closing else p.hinge.open_angle)


class Transporting:
    """FollowingTrajectory: carry the held object to the destination part's place (a learned
    transport motion), then set it down; with no destination, back where it was picked up
    (:func:`_set_back`); on a hinged part, turn it (see :class:`Turning`)."""

    def run(self, step: plan.Skill, target: Grounding, env: Environment, reach: bool = True) -> sk.SkillResult:
        if target.kind == "part" and env.part(target).hinge is not None:
            return Turning().run(step, target, env)
        o = env.obj(target)
        if env.holding != target.name:
            raise ExecutionError(f"cannot carry the {target.name}: the hand holds {env.holding or 'nothing'}")
        if not step.destination:
            return _set_back(step, target, env)
        dest = env.grounder.ground(step.destination)
        dp = env.part(dest)
        if dp.place is None:
            raise ExecutionError(f"nothing can be placed at the {dest.name} (a {dp.kind})")
        site = env.scene.part_pose(dest.name)[:3, 3] + np.asarray(dp.place.offset)
        h = o.grasp.height if o.grasp.height is not None else 0.6 * o.height
        floor = site[2] if dp.place.surface else 0.0  # on the part's surface, else on the table under it
        place = np.array([site[0], site[1], floor + h + PLACE_CLEARANCE])
        R = sk.side_rotation(0.0)  # carried facing away from the robot (the orientation the evaluations measured)
        pre = place - dp.place.approach * R[:, 2] + np.array([0, 0, 0.02])
        r = sk.FollowingTrajectory("transport:place", sk.pose(R, pre), 2.5, target=f"{step.target} to {step.destination}",
                                   frame=env.frame_of(dest), acts_on=dest.name, kind=dest.kind).run(env.ctx)
        if r.ok:
            r2 = sk.MovingToPos(sk.pose(R, place), 1.2, target=f"{step.target} set down").run(env.ctx)
            r = r if r2.ok else r2
        return r


def _destination(step: plan.Skill, env: Environment) -> list[Grounding]:
    """The step's destination grounded, or nothing (none, or not groundable: the skill says so)."""
    if not step.destination:
        return []
    try:
        return [env.grounder.ground(step.destination)]
    except ExecutionError:
        return []


def _set_back(step: plan.Skill, target: Grounding, env: Environment) -> sk.SkillResult:
    """A carry with no destination (the planner's put-down before a step that needs the hand
    free): the held object goes back to the table where it was picked up, with the learned
    transport, when no other perceived object stands there now."""
    o = env.obj(target)
    spot = env.picked_from.get(target.name)
    if spot is None:
        raise ExecutionError(f"'{step.action} {step.target}' puts the {target.name} down, but it was not picked off the table "
                             "and the plan names no place for it")
    for name, d in env.detections.items():
        if name != target.name and name != env.holding and \
                float(np.linalg.norm(d.position[:2] - spot[:2])) < o.radius + env.task.objects[name].radius + SET_BACK_GAP:
            raise ExecutionError(f"the place the {target.name} was taken from is taken by the {name}")
    h = o.grasp.height if o.grasp.height is not None else 0.6 * o.height
    place = np.array([spot[0], spot[1], h + PLACE_CLEARANCE])
    T = env.ctx.robot.tcp_pose()
    R = T[:3, :3]  # set down as it is held (upright: it was carried so)
    # carried with its base above the tops of the objects the robot has seen (the way back may cross them)
    tops = [d.top_z for n, d in env.detections.items() if n != target.name]
    carry = max(T[2, 3], h + max(tops, default=0.0) + CARRY_CLEARANCE)
    moves = [sk.MovingToPos(sk.pose(R, np.array([T[0, 3], T[1, 3], carry])), 1.0, target=f"{step.target} up to carry"),
             sk.FollowingTrajectory("transport:place", sk.pose(R, np.array([spot[0], spot[1], carry])), 2.5,
                                    target=f"{step.target} back where it was", frame=object_frame(spot), acts_on=target.name,
                                    kind="object"),
             sk.MovingToPos(sk.pose(R, place), 1.5, target=f"{step.target} set down")]
    r = moves[0].run(env.ctx)
    for m in moves[1:]:
        if not r.ok:
            break
        r = m.run(env.ctx)
    return r


#: Plan skill name -> its implementation.
SKILLS: dict[str, Skill] = {
    "GraspingObject": Grasping(),
    "PressingButton": Pressing(),
    "ReleasingObject": Releasing(),
    "RotatingObject": Turning(),
    "FollowingTrajectory": Transporting(),
    "InsertingObject": Inserting(),
    "PouringObject": Pouring(),
    "LiftingPart": LiftingPart(),
    "PressingAndHolding": PressingAndHolding(),
}

#: The learned reach that leads up to a skill (a library motion key).
REACH_MOTION: dict[str, str] = {"GraspingObject": "reach:pick", "PressingButton": "reach:press"}


def run_steps(steps: list[plan.Skill], env: Environment) -> list[tuple[plan.Skill, sk.SkillResult]]:
    """Run the planner's skills in order, each grounded in the scene; stops at the first failure
    with an ExecutionError."""
    done: list[tuple[plan.Skill, sk.SkillResult]] = []
    for i, s in enumerate(steps):
        skip = skipped(s, env.task, env.ctx.robot.time)  # the task folder says the robot does not do this
        if skip is not None:
            done.append((s, skip))
            env.ctx.results.append(skip)
            continue
        try:
            target = env.grounder.ground(s.target)
        except ExecutionError as err:
            raise ExecutionError(f"step {i + 1} {s.name} {s.target!r}: {err}; executed {i} of {len(steps)} plan skills") from err
        nxt = steps[i + 1] if i + 1 < len(steps) else None
        prev_move = i > 0 and steps[i - 1].name == "MovingToPos"
        env.observe([target, *_destination(s, env)])  # where a held thing goes is looked at too (a lid may have opened)
        if s.name == "MovingToPos":
            # the move that brings the hand to where the next skill starts: a learned reach
            if nxt is None or nxt.name not in REACH_MOTION or env.grounder.ground(nxt.target) != target:
                raise ExecutionError(f"step {i + 1} MovingToPos {s.target!r}: no following skill on it gives the goal")
            impl = SKILLS[nxt.name]
            if not isinstance(impl, (Grasping, Pressing)):  # REACH_MOTION names only skills that lead in
                raise ExecutionError(f"step {i + 1}: {nxt.name} has no start pose to move to")
            goal = impl.pre_pose(nxt, target, env)
            # the fingers end the reach open to grasp, closed to press
            grip = grasp_skill(target, env, False).opening(env.ctx) if isinstance(impl, Grasping) else 0.0
            # out from under what the last skill left the hand below, before the learned reach rises
            back = clear_lead_in(env, REACH_MOTION[nxt.name], goal, REACH_S, env.frame_of(target), target.name, target.kind, grip)
            r = back if back is not None and not back.ok else reach_for(
                env, target, REACH_MOTION[nxt.name], goal, partial(impl.pre_pose, nxt, target, env),
                f"{s.target} pre-{nxt.name}", duration=REACH_S, grip=grip).run(env.ctx)
            if r.ok and isinstance(impl, Grasping):
                r = impl.prepare(nxt, target, env) or r
        elif s.name in SKILLS:
            r = SKILLS[s.name].run(s, target, env, reach=not prev_move)
        else:
            raise ExecutionError(f"step {i + 1}: no skill {s.name!r} in the registry ({', '.join(sorted(SKILLS))}, MovingToPos)")
        done.append((s, r))
        if env.on_snapshot is not None:
            env.on_snapshot(f"{i + 1}. {s.name} {s.target}")
        if not r.ok:
            raise ExecutionError(f"step {i + 1} {s.name} {s.target!r} failed: {r.reason}")
    return done


__all__ = ["Environment", "Skill", "LeadsIn", "SKILLS", "REACH_MOTION", "run_steps"]
