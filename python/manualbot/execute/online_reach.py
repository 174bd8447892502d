"""Adapting while moving (thesis 3.3.1): a reach that follows its target when the target moves (robot side).

While the arm reaches for a loose object, the robot re-perceives the object from its own camera at
``rate_hz`` (5 Hz by default) and steers the running DMP to the goal the new sighting gives
(``DMP.start_execution()`` ... ``step(goal=...)``). The reach is played chunk by chunk, one chunk
per perception period, without stopping: each chunk's TCP positions come from the DMP's state, its
orientation from the start-to-goal interpolation, its joint angles from IK seeded with the last
commanded joints. A sighting is used one period after its frame was taken (perception latency).
Sightings farther than ``max_jump`` from the last one are ignored (the arm in front of the
object, a look-alike), so is an object that is not visible: the last goal stands. After
``freeze_after`` of the reach's duration the goal stays (the hand is over the object and hides
it); the skill that follows (the grasp) re-perceives anyway. A belief that went stale — the
object was still moving in its last sighting (more than ``moving`` between the last two) and the
arm hid it from then on — is not grasped at: the arm goes back to where the reach started (from
where the robot saw the object), looks again and reaches anew for where the object is now (at most
``relooks`` times). When the unsteered reach is not one
continuous joint path, the reach is the planned one (which moves in joint space); when IK cannot
follow the steered path later, the rest is the planned reach to the latest goal.

The sightings update the robot's belief (``detections``), which the next skill uses.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

from manualbot.dmp import Trajectory
from manualbot.errors import ExecutionError, InvalidParameter, Unreachable
from manualbot.execute import skills as sk
from manualbot.execute.grounding import Grounding
from manualbot.execute.perceive import Detection, ObjectModel, locate_object
from manualbot.robot.backend import RobotBackend
from manualbot.robot.trajectory import JointTrajectory

if TYPE_CHECKING:
    from manualbot.execute.registry import Environment

SETTLE_DISTANCE = 0.001  # m: the reach is done when the DMP is this close to its goal ...
SETTLE_SPEED = 0.005  # m/s: ... and this slow


def peak_acceleration(positions: np.ndarray, dt: float) -> float:
    """Largest TCP acceleration (m/s^2) along an (N, 3) path sampled every ``dt`` seconds."""
    if len(positions) < 3:
        return 0.0
    a = np.gradient(np.gradient(np.asarray(positions, float), dt, axis=0), dt, axis=0)
    return float(np.max(np.linalg.norm(a, axis=1)))


@dataclass
class OnlineReach:
    """Reach with a learned DMP (motion key ``label``) towards the pre-grasp pose of a loose
    object that may move meanwhile (see the module doc).

    Args:
        label: the learned reach's motion key (e.g. ``"reach:pick"``).
        obj: the object reached for; ``model`` its recognition model.
        goal_of: the goal TCP pose (4x4) for the current belief about the object.
        detections: the robot's belief (object -> its last sighting), updated in place.
        duration: the reach's duration [s] without a goal change.
        rate_hz: re-perception rate [Hz], at least 5.
        max_jump: largest believable move of the object between two sightings [m].
        freeze_after: fraction of ``duration`` after which the goal is kept.
        max_tail: the reach may run this fraction of ``duration`` longer to settle on a moved goal.
        min_change: a sighting moves the goal only when the goal moves more than this [m]
            (sensor noise alone does not steer the arm).
    """

    label: str
    obj: str
    model: ObjectModel
    goal_of: Callable[[], np.ndarray]
    detections: dict[str, Detection]
    duration: float = 2.5
    rate_hz: float = 5.0
    max_jump: float = 0.12
    freeze_after: float = 0.85
    max_tail: float = 1.0
    min_change: float = 0.003
    target: str = ""
    frame_of: Callable[[], np.ndarray] | None = None  # the object's frame for the current belief (motions are learned in it)
    grip: float | None = None  # the planned reach's final finger opening (m), when it falls back to one
    moving: float = 0.01  # m between the last two sightings: the object was still moving (its belief may be stale)
    relooks: int = 1  # times a stale reach goes back to its start, looks again and reaches anew
    sightings: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 5.0 <= self.rate_hz <= 100.0):
            raise InvalidParameter(f"rate_hz must be in [5, 100] Hz, got {self.rate_hz}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise InvalidParameter(f"duration must be positive, got {self.duration}")
        if not (0.0 < self.max_jump <= 1.0 and 0.0 < self.freeze_after <= 1.0 and 0.0 <= self.max_tail <= 3.0
                and 0.0 <= self.min_change < self.max_jump and 0.0 < self.moving <= self.max_jump and 0 <= self.relooks <= 3):
            raise InvalidParameter("need 0 < max_jump <= 1 m, 0 < freeze_after <= 1, 0 <= max_tail <= 3, "
                                   "0 <= min_change < max_jump, 0 < moving <= max_jump and 0 <= relooks <= 3")

    def _sight(self, robot: RobotBackend) -> Detection | None:
        """A fresh sighting of the object, or None when it is hidden or implausibly far from the last one."""
        rgb, depth, cam = robot.capture()
        last = self.detections.get(self.obj)
        try:
            d = locate_object(rgb, depth, cam, self.model, near=None if last is None else last.position)
        except ExecutionError as err:
            self.sightings.append({"t": robot.time, "kept": str(err)})
            return None
        jump = 0.0 if last is None else float(np.linalg.norm(d.position[:2] - last.position[:2]))
        if jump > self.max_jump:
            self.sightings.append({"t": robot.time, "kept": f"sighting {jump * 1e3:.0f} mm from the last one"})
            return None
        self.sightings.append({"t": robot.time, "position": d.position.tolist(), "score": d.score})
        return d

    def _planned(self, ctx: sk.SkillContext, goal: np.ndarray, duration: float) -> sk.SkillResult:
        """The planned reach (no steering) to ``goal``, in the object's frame as now believed."""
        return sk.FollowingTrajectory(self.label, goal, duration, target=self.target, frame=self._frame(), grip=self.grip,
                                      acts_on=self.obj, kind="object").run(ctx)

    def _frame(self) -> np.ndarray | None:
        return None if self.frame_of is None else self.frame_of()

    def run(self, ctx: sk.SkillContext) -> sk.SkillResult:
        learned = ctx.motion.select(self.label, self.obj, "object") if isinstance(ctx.motion, sk.DmpMotion) else None
        if learned is None:  # nothing learned to steer: the planned reach
            return self._planned(ctx, self.goal_of(), self.duration)
        dmp = learned.dmp
        # the DMP runs in the object's frame at the reach's start (the frame it was learned in);
        # a moved goal is expressed in that same frame
        F = self._frame() if learned.frame.kind != "world" else None
        F = np.eye(4) if F is None else F
        Rf, of = F[:3, :3], F[:3, 3]
        robot, dt = ctx.robot, float(ctx.path_dt)
        t_start = robot.time
        T0, G = robot.tcp_pose(), self.goal_of()
        start, goal = np.asarray(dmp.start, float).copy(), np.asarray(dmp.goal, float).copy()
        start[:3], goal[:3] = (T0[:3, 3] - of) @ Rf, (G[:3, 3] - of) @ Rf
        planned = dmp.rollout(start=start, goal=goal, tau=self.duration, dt=dt, tail=0.0)
        if not self._followable(ctx, np.asarray(planned.y, float)[:, :3] @ Rf.T + of, T0, G):
            # not one continuous joint path even unsteered: the planned reach (it moves in joint space)
            return self._planned(ctx, G, self.duration)
        ex = dmp.start_execution(start=start, goal=goal.copy(), tau=self.duration)
        per_chunk = max(1, int(round(1.0 / (self.rate_hz * dt))))
        n_max = int(round(self.duration * (1.0 + self.max_tail) / dt))
        q_prev = robot.joint_positions()
        path, pending, changes, max_err, k = [T0[:3, 3].copy()], None, 0, 0.0, 0
        joints: list[np.ndarray] = [q_prev]
        while k < n_max:
            chunk = []
            for i in range(per_chunk):
                ex.step(dt, goal=pending if i == 0 and pending is not None else None)
                chunk.append(np.asarray(ex.y, float)[:3] @ Rf.T + of)
                k += 1
            pending = None
            done = k * dt >= self.duration and np.linalg.norm(np.asarray(ex.y, float)[:3] - goal[:3]) < SETTLE_DISTANCE \
                and np.linalg.norm(np.asarray(ex.yd, float)[:3]) < SETTLE_SPEED
            if done or k >= n_max:
                chunk[-1] = goal[:3] @ Rf.T + of  # exact end (the DMP is within SETTLE_DISTANCE of it)
            times = np.arange(k - len(chunk) + 1, k + 1) * dt
            s = np.clip(times / self.duration, 0.0, 1.0)
            R = sk.slerp_rotations(T0[:3, :3], G[:3, :3], 10 * s**3 - 15 * s**4 + 6 * s**5)
            Ts = np.repeat(np.eye(4)[None], len(chunk), axis=0)
            Ts[:, :3, :3], Ts[:, :3, 3] = R, np.array(chunk)
            try:
                q = ctx.ik.ik_path(Ts, q_prev)
            except Unreachable as err:  # the rest as a planned reach (it may move in joint space)
                details = {**self._details(changes, path, planned, dt), "handed_over": f"unreachable: {err}"}
                _recorded(ctx, sk.SkillResult("OnlineReach", self.target, max_err < ctx.max_tracking_error, "", t_start,
                                              robot.time, max_err, f"dmp-online:{self.label}", details, cartesian=np.array(path)))
                rest = max(0.5, self.duration - (robot.time - t_start))
                return self._planned(ctx, G, rest)
            traj = JointTrajectory(np.arange(len(q) + 1) * dt, np.vstack([q_prev, q]), tuple(robot.joint_names),
                                   label=f"OnlineReach:{self.target}")
            fr = robot.follow(traj, settle=0.0)
            max_err = max(max_err, fr.max_error)
            q_prev = q[-1]
            path.extend(chunk)
            joints.extend(q)
            if done or k >= n_max:
                break
            if k * dt < self.freeze_after * self.duration:
                d = self._sight(robot)
                if d is not None:
                    self.detections[self.obj] = d
                    G_new = self.goal_of()
                    g_new = (G_new[:3, 3] - of) @ Rf
                    if np.linalg.norm(g_new - goal[:3]) > self.min_change:
                        changes += 1
                        goal[:3] = g_new
                        G = G_new
                        pending = goal.copy()  # used at the next chunk: one period of latency
        robot.wait(0.3)
        ok = max_err < ctx.max_tracking_error
        reason = "" if ok else f"tracking error {max_err:.3f} rad (blocked or collision)"
        trajectory = JointTrajectory(np.arange(len(joints)) * dt, np.array(joints), tuple(robot.joint_names),
                                     label=f"OnlineReach:{self.target}")
        stale = ok and self.relooks > 0 and self.stale()
        details = {**self._details(changes, path, planned, dt), "stale": stale}
        res = _recorded(ctx, sk.SkillResult("OnlineReach", self.target, ok, reason, t_start, robot.time, max_err,
                                            f"dmp-online:{self.label}", details, trajectory, np.array(path)))
        return self._look_again(ctx, T0) if stale else res

    def stale(self) -> bool:
        """Whether the object was still moving when last seen (by more than ``moving`` between
        the last two sightings): hidden since, it may be elsewhere now."""
        seen = [np.asarray(s["position"][:2]) for s in self.sightings if "position" in s]
        return len(seen) >= 2 and float(np.linalg.norm(seen[-1] - seen[-2])) > self.moving

    def _look_again(self, ctx: sk.SkillContext, T0: np.ndarray) -> sk.SkillResult:
        """Back to where the reach started, a fresh sighting, and the reach anew from there."""
        back = sk.MovingToPos(T0, max(1.0, 0.5 * self.duration), target=f"{self.target} (look again)").run(ctx)
        if not back.ok:
            return back
        d = self._sight(ctx.robot)
        if d is not None:
            self.detections[self.obj] = d
        return replace(self, relooks=self.relooks - 1, sightings=[]).run(ctx)

    def _followable(self, ctx: sk.SkillContext, positions: np.ndarray, T0: np.ndarray, G: np.ndarray) -> bool:
        s = np.linspace(0.0, 1.0, len(positions))
        Ts = np.repeat(np.eye(4)[None], len(positions), axis=0)
        Ts[:, :3, :3] = sk.slerp_rotations(T0[:3, :3], G[:3, :3], 10 * s**3 - 15 * s**4 + 6 * s**5)
        Ts[:, :3, 3] = positions
        try:
            ctx.ik.ik_path(Ts, ctx.robot.joint_positions())
        except Unreachable:
            return False
        return True

    def _details(self, changes: int, path: list[np.ndarray], planned: Trajectory, dt: float) -> dict[str, Any]:
        seen = [s for s in self.sightings if "position" in s]
        times = [s["t"] for s in self.sightings]
        rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else 0.0
        ref = peak_acceleration(np.asarray(planned.y, float)[:, :3], dt)
        return {"label": self.label, "goal_changes": changes, "sightings": len(seen), "kept": len(self.sightings) - len(seen),
                "last_seen_m": seen[-1]["position"] if seen else None,
                "perception_hz": rate, "peak_acceleration_m_s2": peak_acceleration(np.array(path), dt),
                "planned_peak_acceleration_m_s2": ref,
                "peak_acceleration_ratio": peak_acceleration(np.array(path), dt) / ref if ref > 0 else float("nan")}


def _recorded(ctx: sk.SkillContext, r: sk.SkillResult) -> sk.SkillResult:
    ctx.results.append(r)
    return r


def reach_for(env: Environment, target: Grounding, label: str, goal: np.ndarray, goal_of: Callable[[], np.ndarray],
              name: str, duration: float = 2.5, grip: float | None = None) -> OnlineReach | sk.FollowingTrajectory:
    """The reach that leads up to a skill on ``target``: an :class:`OnlineReach` for a loose
    object (it may be moved on the way), the planned :class:`~manualbot.execute.skills.FollowingTrajectory`
    to ``goal`` for a part of an appliance (in the part's frame, the fingers going to ``grip``)."""
    if target.kind != "object" or target.name not in env.objects:
        return sk.FollowingTrajectory(label, goal, duration, target=name, frame=env.frame_of(target), grip=grip, acts_on=target.name,
                                      kind=target.kind)
    return OnlineReach(label, target.name, env.objects[target.name], goal_of, env.detections, duration, target=name,
                       frame_of=partial(env.frame_of, target), grip=grip)


__all__ = ["OnlineReach", "reach_for", "peak_acceleration"]
