"""The suite skills (InsertingObject, PouringObject, LiftingPart, PressingAndHolding) on a fake robot.

The robot is a recorder: the fake IK writes each TCP pose into the "joint" vector (position and
quaternion), the fake backend follows a trajectory by jumping to its last sample, so every
commanded TCP pose can be read back and checked against the geometry the task folder declares.
The belief about the appliances is the real robot-side model (the folder's MJCF posed at its
nominal placement), so the part poses are what perception would hand the skills.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from manualbot.errors import ExecutionError, Unreachable  # noqa: E402
from manualbot.execute import skills as sk  # noqa: E402
from manualbot.execute import suite_skills as ss  # noqa: E402
from manualbot.execute.grounding import Grounder  # noqa: E402
from manualbot.execute.registry import SKILLS, Environment  # noqa: E402
from manualbot.execute.world_model import SceneModel  # noqa: E402
from manualbot.plan import SUITE_SKILLS, Skill  # noqa: E402
from manualbot.robot.backend import FollowResult, RobotBackend  # noqa: E402
from manualbot.robot.camera import CameraInfo  # noqa: E402
from manualbot.robot.gripper import FINGER_HALF  # noqa: E402
from manualbot.robot.trajectory import JointTrajectory  # noqa: E402
from manualbot.task_folder import ShapeSpec, TaskSpec, load_task  # noqa: E402


def _step(name: str, target: str, destination: str = "", action: str = "") -> Skill:
    """A planner skill as the executor gets it (the step it realises does not matter here)."""
    return Skill(name, target, step_index=0, action=action, destination=destination)


def encode(T: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(T[:3, :3]).ravel())
    return np.concatenate([T[:3, 3], q])


def decode(v: np.ndarray) -> np.ndarray:
    R = np.zeros(9)
    q = np.asarray(v[3:7], float)
    mujoco.mju_quat2Mat(R, q / np.linalg.norm(q))
    return sk.pose(R.reshape(3, 3), np.asarray(v[:3], float))


class FakeIK:
    """Poses in, poses out (as 7-vectors); ``reject(T)`` marks poses as unreachable."""

    name = "fake"

    def __init__(self, reject=None) -> None:
        self.reject = reject or (lambda T: False)

    def _one(self, T: np.ndarray) -> np.ndarray:
        if self.reject(T):
            raise Unreachable(f"fake: pose at {np.round(T[:3, 3], 3)} rejected")
        return encode(T)

    def ik_path(self, Ts: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        return np.stack([self._one(T) for T in Ts])

    def solve_pose(self, T: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        return self._one(T)

    def fk(self, q: np.ndarray) -> np.ndarray:
        return decode(q)

    def arm_points(self, q: np.ndarray) -> np.ndarray:
        """A skeleton standing well clear of the table: the TCP, and the rest 0.3 m above it."""
        p = decode(q)[:3, 3]
        return np.vstack([np.tile(p + np.array([0.0, 0.0, 0.3]), (8, 1)), p])


class FakeRobot(RobotBackend):
    """Jumps to each trajectory's end; records every commanded TCP pose, wait and gripper command."""

    def __init__(self, start: np.ndarray) -> None:
        self.joint_names = tuple(f"j{i}" for i in range(7))
        self.T_world_base = sk.pose(np.eye(3), np.array([0.0, 0.0, -0.2]))
        self.q = encode(start)
        self.poses: list[np.ndarray] = [start]
        self.waits: list[float] = []
        self.gripper: list[float] = []
        self._t = 0.0

    def joint_positions(self) -> np.ndarray:
        return self.q.copy()

    def tcp_pose(self) -> np.ndarray:
        return decode(self.q)

    def follow(self, traj: JointTrajectory, settle: float = 0.3) -> FollowResult:
        self.poses.extend(decode(q) for q in traj.q)
        self.q = np.asarray(traj.q[-1], float)
        self._t += float(traj.t[-1]) + settle
        return FollowResult(0.0, 0.0, float(traj.t[-1]))

    def set_gripper(self, opening: float, timeout: float = 1.0) -> float:
        self.gripper.append(opening)
        return opening

    def gripper_opening(self) -> float:
        return self.gripper[-1] if self.gripper else self.gripper_max

    def wait(self, seconds: float) -> None:
        self.waits.append(seconds)
        self._t += seconds

    def capture(self):  # pragma: no cover - the skills under test never look
        raise AssertionError("no camera in this test")

    @property
    def time(self) -> float:
        return self._t


CAMERA = CameraInfo("kinect", 640, 480, 525.0, 525.0, 319.5, 239.5, np.eye(4))


def make_env(task: TaskSpec, start: np.ndarray, ik: FakeIK | None = None, joints: dict[str, float] | None = None,
             holding: str | None = None) -> tuple[Environment, FakeRobot]:
    robot = FakeRobot(start)
    scene = SceneModel(task, CAMERA)
    for n, a in scene.appliances.items():
        a.joints.update({p: v for p, v in (joints or {}).items() if task.parts[p].appliance == n})
    env = Environment(task, sk.SkillContext(robot, ik or FakeIK()), scene, {}, Grounder(task), holding=holding)
    return env, robot


def site(env: Environment, part: str, site_name: str | None = None) -> np.ndarray:
    return env.scene.part_pose(part, site=site_name)


def heading(T: np.ndarray) -> float:
    return math.atan2(T[1, 2], T[0, 2])


def test_the_suite_skills_are_registered_under_the_planned_names() -> None:
    assert set(SUITE_SKILLS) <= set(SKILLS)
    assert isinstance(SKILLS["InsertingObject"], ss.Inserting) and isinstance(SKILLS["PouringObject"], ss.Pouring)
    assert isinstance(SKILLS["LiftingPart"], ss.LiftingPart) and isinstance(SKILLS["PressingAndHolding"], ss.PressingAndHolding)


def test_inserting_lowers_the_held_object_straight_into_the_slot() -> None:
    task = load_task("warming-a-bottle")
    start = sk.pose(sk.side_rotation(0.4), np.array([0.55, 0.0, 0.20]))
    env, robot = make_env(task, start, holding="bottle")
    step = _step("InsertingObject", "bottle", "warming chamber", action="insert")
    g = env.grounder.ground("bottle")
    r = ss.Inserting().run(step, g, env)
    assert r.ok, r.reason
    slot = site(env, "chamber")[:3, 3]
    bottle = task.objects["bottle"]
    end = robot.tcp_pose()
    # the object's base ends the slot's depth below the opening (plus the release gap), on its axis
    base_z = end[2, 3] - bottle.grasp.height
    assert base_z == pytest.approx(slot[2] - task.parts["chamber"].insert.depth + ss.INSERT_RELEASE_GAP, abs=1e-6)
    assert np.linalg.norm(end[:2, 3] - slot[:2]) < 1e-6
    # the last stretch goes straight down: above the opening, then down, xy fixed
    above = [T for T in robot.poses if np.linalg.norm(T[:2, 3] - slot[:2]) < 1e-6]
    assert max(T[2, 3] for T in above) - bottle.grasp.height >= slot[2] + ss.INSERT_CLEARANCE - 1e-6
    # a round object goes in with the radial heading (from the arm's base towards the slot)
    assert heading(end) == pytest.approx(math.atan2(slot[1], slot[0]), abs=1e-6)
    assert r.details["slot"] == "chamber"


def test_inserting_turns_a_box_along_the_slot_and_refuses_what_is_not_a_slot() -> None:
    task = load_task("warming-a-bottle")
    box = dataclasses.replace(task.objects["bottle"], shape=ShapeSpec("box", size=(0.03, 0.09, 0.10)))
    task = dataclasses.replace(task, objects={"bottle": box})
    start = sk.pose(sk.side_rotation(0.1), np.array([0.55, 0.0, 0.20]))
    env, robot = make_env(task, start, holding="bottle")
    app = env.scene.appliances["bottle_warmer"]
    app.pose = (app.pose[0], app.pose[1], 0.6)  # the warmer turned: its slot runs at 0.6 rad
    r = ss.Inserting().run(_step("InsertingObject", "bottle", "chamber", action="insert"), env.grounder.ground("bottle"), env)
    assert r.ok, r.reason
    d = (heading(robot.tcp_pose()) - 0.6) % math.pi
    assert min(d, math.pi - d) < 1e-6  # the box's long side (along the approach) runs along the slot
    with pytest.raises(ExecutionError, match="nothing can be inserted into the switch"):
        ss.Inserting().run(_step("InsertingObject", "bottle", "switch", action="insert"), env.grounder.ground("bottle"), env)
    env.holding = None
    with pytest.raises(ExecutionError, match="the hand holds nothing"):
        ss.Inserting().run(_step("InsertingObject", "bottle", "chamber", action="insert"), env.grounder.ground("bottle"), env)


def _lip(T: np.ndarray, R0: np.ndarray, jug, up_sign: float) -> np.ndarray:
    """The vessel's lowest rim point when the hand is at T (the vessel upright at R0)."""
    Rrel = T[:3, :3] @ R0.T
    axis = Rrel @ np.array([0.0, 0.0, 1.0])
    rim = T[:3, 3] + (jug.height - jug.grasp.height) * axis
    down = np.array([0.0, 0.0, -1.0]) + axis[2] * axis
    return rim + jug.radius * down / np.linalg.norm(down)


def test_pouring_tips_the_vessel_over_the_opening_away_from_the_open_lid() -> None:
    task = load_task("boiling-water")
    R0 = sk.side_rotation(0.0)
    start = sk.pose(R0, np.array([0.58, -0.25, 0.14]))
    env, robot = make_env(task, start, joints={"lid": math.radians(55)}, holding="jug")
    step = _step("PouringObject", "jug", "kettle", action="pour")
    r = ss.Pouring().run(step, env.grounder.ground("jug"), env)
    assert r.ok, r.reason
    assert abs(r.details["tilt_deg"]) == pytest.approx(math.degrees(ss.POUR_TILT))
    jug, inlet = task.objects["jug"], site(env, "inlet")[:3, 3]
    tilts = [math.degrees(math.acos(np.clip((T[:3, :3] @ R0.T)[2, 2], -1, 1))) for T in robot.poses]
    k = int(np.argmax(tilts))
    assert tilts[k] == pytest.approx(math.degrees(ss.POUR_TILT), abs=0.5)
    lip = _lip(robot.poses[k], R0, jug, 1.0)
    assert np.linalg.norm(lip[:2] - inlet[:2]) < 0.003 and lip[2] == pytest.approx(inlet[2] + ss.LIP_ABOVE, abs=0.003)
    # it stood on the side away from the lid (hinged on the kettle's +y side) and ends upright
    lid = site(env, "lid", task.parts["lid"].hinge.site)[:3, 3]
    assert np.linalg.norm(robot.poses[k][:2, 3] - lid[:2]) > np.linalg.norm(inlet[:2] - lid[:2])
    assert np.allclose(robot.tcp_pose()[:3, :3], R0, atol=1e-6)
    assert ss.POUR_SECONDS in robot.waits


def _kettle_pour() -> tuple[TaskSpec, np.ndarray, np.ndarray, np.ndarray]:
    """The kettle task, the jug's held orientation and start pose, and the kettle's inlet."""
    task = load_task("boiling-water")
    R0 = sk.side_rotation(0.0)
    start = sk.pose(R0, np.array([0.58, -0.25, 0.14]))
    probe, _ = make_env(task, start, joints={"lid": math.radians(55)}, holding="jug")
    return task, R0, start, site(probe, "inlet")[:3, 3]


def test_pouring_takes_no_side_that_is_out_of_reach_or_runs_into_the_appliance() -> None:
    task, R0, start, inlet = _kettle_pour()
    # the arm cannot stand the vessel on the -y side of the opening; on the +y side the tipped
    # jug would lie over the kettle's own body: no pour, and the reasons say both
    def near(T: np.ndarray) -> bool:
        return bool(np.linalg.norm(T[:2, 3] - inlet[:2]) < 0.12 and T[2, 3] > 0.2)

    env, robot = make_env(task, start, FakeIK(lambda T: near(T) and T[1, 3] < inlet[1] - 0.03), joints={"lid": math.radians(55)},
                          holding="jug")
    r = ss.Pouring().run(_step("PouringObject", "jug", "kettle", action="pour"), env.grounder.ground("jug"), env)
    assert not r.ok and "rejected" in r.reason and "the jug would touch the appliance" in r.reason
    env, _ = make_env(task, start, FakeIK(near), holding="jug")
    r = ss.Pouring().run(_step("PouringObject", "jug", "kettle", action="pour"), env.grounder.ground("jug"), env)
    assert not r.ok and "no tipping of the jug over the inlet is reachable" in r.reason
    with pytest.raises(ExecutionError, match="takes no liquid"):
        ss.Pouring().run(_step("PouringObject", "jug", "tray", action="pour"), env.grounder.ground("jug"), env)


def test_the_tilted_vessel_keeps_what_a_tilted_cylinder_holds() -> None:
    from manualbot.sim.runtime import tilted_capacity_ml

    r, h = 0.031, 0.116
    full = math.pi * r * r * h * 1e6
    assert tilted_capacity_ml(r, h, 0.0) == pytest.approx(full)
    angles = np.radians(np.linspace(0, 89, 90))
    caps = [tilted_capacity_ml(r, h, a) for a in angles]
    assert all(b <= a + 1e-9 for a, b in zip(caps, caps[1:]))  # tipping further never holds more
    t = math.atan(h / (2 * r))  # where the surface reaches the floor: both formulas give half
    assert tilted_capacity_ml(r, h, t - 1e-9) == pytest.approx(full / 2, rel=1e-6)
    assert tilted_capacity_ml(r, h, t + 1e-9) == pytest.approx(full / 2, rel=1e-6)
    assert tilted_capacity_ml(r, h, math.pi / 2) == 0.0


def test_lifting_a_lid_swings_the_handle_about_the_hinge_and_checks_the_angle(monkeypatch) -> None:
    task = load_task("boiling-water")
    probe, _ = make_env(task, np.eye(4))
    handle = site(probe, "lid")
    hinge = site(probe, "lid", task.parts["lid"].hinge.site)
    start = sk.pose(sk.side_rotation(math.atan2(handle[1, 0], handle[0, 0])), handle[:3, 3])
    env, robot = make_env(task, start)
    goal = task.parts["lid"].hinge.open_angle
    k = hinge[:3, :3] @ np.asarray(task.parts["lid"].hinge.axis)
    v0 = start[:3, 3] - hinge[:3, 3]
    p0 = v0 - np.dot(v0, k) * k  # in the plane the handle turns in

    def hand_angle() -> float:
        v1 = robot.tcp_pose()[:3, 3] - hinge[:3, 3]
        p1 = v1 - np.dot(v1, k) * k
        return math.atan2(np.dot(np.cross(p0, p1), k), np.dot(p0, p1))

    held = {"lid": True}
    looks: list[float] = []

    def observe(grounded) -> None:  # perception: the lid follows the hand while it is held
        if held["lid"]:
            env.scene.appliances["kettle"].joints["lid"] = hand_angle()
        looks.append(env.scene.appliances["kettle"].joints["lid"])

    monkeypatch.setattr(env, "observe", observe)
    r = ss.LiftingPart().run(_step("LiftingPart", "lid", action="lift"), env.grounder.ground("lid"), env)
    assert r.ok, r.reason
    v1 = robot.tcp_pose()[:3, 3] - hinge[:3, 3]
    assert np.linalg.norm(v1) == pytest.approx(np.linalg.norm(v0), abs=1e-6)  # on the circle about the hinge
    assert hand_angle() == pytest.approx(goal, abs=1e-4) and robot.tcp_pose()[2, 3] > start[2, 3]
    # watched while it turned: a look every 20 degrees at most, each seeing the lid where the hand had it
    watched = [x for x in env.ctx.results if x.skill == "RotatingObject"][-1].details["watched"]
    assert len(watched) == math.ceil(goal / math.radians(20.0))
    assert all(abs(w["perceived_rad"] - w["planned_rad"]) < 1e-6 for w in watched)
    # lowering: the lid slipped out of the hand and stays up; the swing stops at the first look
    held["lid"] = False
    r = ss.LiftingPart().run(_step("LiftingPart", "lid", action="lower"), env.grounder.ground("lid"), env)
    assert not r.ok and "does not follow the hand" in r.reason
    assert goal - hand_angle() <= math.radians(20.0) + 1e-6  # the hand stopped after one piece


def test_pressing_and_holding_a_lever_pushes_it_down_with_the_finger_edge() -> None:
    task = load_task("warming-a-bottle")
    start = sk.pose(sk.side_rotation(0.0), np.array([0.5, 0.1, 0.25]))
    env, robot = make_env(task, start)
    r = ss.PressingAndHolding().run(_step("PressingAndHolding", "switch", action="press down"), env.grounder.ground("switch"), env)
    assert r.ok, r.reason
    lever, press = site(env, "switch")[:3, 3], task.parts["switch"].press
    lowest = min(robot.poses, key=lambda T: T[2, 3])
    # the fingers' lower edge (tool x points down) reaches the press depth below the lever's top
    assert lowest[2, 3] - FINGER_HALF[0] == pytest.approx(lever[2] - press.depth, abs=1e-6)
    assert np.allclose(lowest[:3, 0], [0, 0, -1], atol=1e-6)
    contact = lowest[:3, 3] + ss.EDGE_CONTACT * lowest[:3, 2]
    assert np.linalg.norm(contact[:2] - lever[:2]) < 1e-6
    assert press.hold in robot.waits and robot.gripper[0] == 0.0  # closed fingers, held as declared
    assert robot.tcp_pose()[2, 3] > lever[2] + FINGER_HALF[0]  # let go: back above the lever


class BlockedRobot(FakeRobot):
    """A FakeRobot whose hand cannot go below ``floor`` (m): something stands in the way."""

    def __init__(self, start: np.ndarray, floor: float) -> None:
        super().__init__(start)
        self.floor = floor

    def follow(self, traj: JointTrajectory, settle: float = 0.3) -> FollowResult:
        r = super().follow(traj, settle)
        T = self.tcp_pose()
        if T[2, 3] < self.floor:
            T[2, 3] = self.floor
            self.q = encode(T)
        return r


def test_pressing_and_holding_fails_when_the_fingers_stop_short() -> None:
    task = load_task("warming-a-bottle")
    start = sk.pose(sk.side_rotation(0.0), np.array([0.5, 0.1, 0.25]))
    env, _ = make_env(task, start)
    lever, press = site(env, "switch")[:3, 3], task.parts["switch"].press
    # stopped 5 mm above the lever's top (the finger edge: tool x points down)
    env.ctx.robot = BlockedRobot(start, lever[2] + FINGER_HALF[0] + 0.005)
    r = ss.PressingAndHolding().run(_step("PressingAndHolding", "switch", action="press down"), env.grounder.ground("switch"), env)
    assert not r.ok and "short of its" in r.reason and r.details["travel_past_face_m"] < 0.5 * press.depth


def test_pressing_and_holding_a_key_sideways_and_out_of_reach() -> None:
    task = load_task("dispensing-water")
    start = sk.pose(sk.side_rotation(0.0), np.array([0.5, 0.1, 0.25]))
    env, robot = make_env(task, start)
    r = ss.PressingAndHolding().run(_step("PressingAndHolding", "Push key", action="press"), env.grounder.ground("Push key"), env)
    assert r.ok, r.reason
    key = site(env, "push_key")
    d = key[:3, :3] @ np.asarray(task.parts["push_key"].press.axis)
    deepest = max(robot.poses, key=lambda T: float(np.dot(T[:3, 3], d)))
    assert np.allclose(deepest[:3, 2], d, atol=1e-6)  # the finger tips lead into the key
    assert task.parts["push_key"].press.hold in robot.waits
    task2 = load_task("warming-a-bottle")
    env, _ = make_env(task2, start, FakeIK(lambda T: T[2, 3] < 0.2))
    r = ss.PressingAndHolding().run(_step("PressingAndHolding", "switch", action="press"), env.grounder.ground("switch"), env)
    assert not r.ok and r.reason.startswith("unreachable: no heading reaches the switch")


def test_the_task_folder_says_which_steps_the_robot_skips() -> None:
    task = load_task("brewing-coffee")
    assert "out of the arm's reach" in (ss.skip_reason(_step("FollowingTrajectory", "plug", "grounded outlet"), task) or "")
    assert ss.skip_reason(_step("GraspingObject", "power cord"), task) is not None
    assert ss.skip_reason(_step("GraspingObject", "pod"), task) is None
    assert ss.skip_reason(_step("PressingButton", "BREW button"), task) is None
    r = ss.skipped(_step("GraspingObject", "plug"), task, 3.0)
    assert r is not None and r.ok and r.motion == "skipped" and r.details["skipped"]


@pytest.mark.parametrize("surface", [False, True])
def test_an_object_is_set_down_on_the_table_or_on_the_part_surface(surface: bool) -> None:
    """A place part's ``surface`` says where the carried object stands: on the table under the
    site (a spout), or on the site's own height (a turntable, a shelf), with the last
    ``approach`` metres horizontal."""
    base = load_task("dispensing-water")
    spout = base.parts["spout"]
    place = dataclasses.replace(spout.place, surface=surface, approach=0.2)
    task = dataclasses.replace(base, parts={**base.parts, "spout": dataclasses.replace(spout, place=place)})
    start = sk.pose(sk.side_rotation(0.0), np.array([0.6, 0.0, 0.2]))
    env, robot = make_env(task, start, holding="cup")
    r = SKILLS["FollowingTrajectory"].run(_step("FollowingTrajectory", "cup", action="place", destination="spout"),
                                         env.grounder.ground("cup"), env)
    assert r.ok, r.reason
    cup = task.objects["cup"]
    floor = site(env, "spout")[2, 3] if surface else 0.0
    set_down = robot.tcp_pose()
    assert set_down[2, 3] == pytest.approx(floor + cup.grasp.height + 0.004, abs=1e-6)
    assert np.allclose(set_down[:2, 3], site(env, "spout")[:2, 3], atol=1e-6)
    # the pose before the set-down stood 0.2 m back along the approach, 2 cm higher
    before = [T for T in robot.poses if np.linalg.norm(T[:3, 3] - (set_down[:3, 3] - 0.2 * set_down[:3, 2] + [0, 0, 0.02])) < 1e-6]
    assert before


def test_a_press_whose_push_is_out_of_reach_fails() -> None:
    """The push past the key face unreachable: nothing was pressed, and the skill says so (it
    reported success from the release move before)."""
    face, d = np.array([0.7, 0.0, 0.2]), np.array([1.0, 0.0, 0.0])
    key = sk.PressingButton("key", face, d, reach=False)
    start = key.pre_pose()
    robot = FakeRobot(start)
    ctx = sk.SkillContext(robot, FakeIK(reject=lambda T: T[0, 3] > start[0, 3] + 0.03))  # beyond 3 cm past the pre-press
    r = key.run(ctx)
    assert not r.ok and "push" in r.reason and "rejected" in r.reason
    ok = sk.PressingButton("key", face, d, reach=False).run(sk.SkillContext(FakeRobot(start), FakeIK()))
    assert ok.ok and ok.details["tip_travel_past_face_m"] == pytest.approx(0.012, abs=1e-6)


def test_a_handle_is_grasped_turned_with_its_part() -> None:
    """The kettle's lid stands 60 deg open: the hand meets its knob as when the lid is shut, turned
    with it about the hinge (level fingers hit the knob's stem); a door's hinge is vertical, so its
    grasp stays level, along the door's face."""
    from manualbot.execute.grasps import front_rotation

    task = load_task("boiling-water")
    start = sk.pose(sk.side_rotation(0.0), np.array([0.5, 0.1, 0.25]))
    shut, _ = make_env(task, start)
    lid = shut.grounder.ground("lid")
    env, _ = make_env(task, start, joints={"lid": math.radians(60.0)})
    R0, R = front_rotation(lid, shut), front_rotation(lid, env)
    hinge = site(env, "lid", task.parts["lid"].hinge.site)
    k = hinge[:3, :3] @ np.asarray(task.parts["lid"].hinge.axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    turn = np.eye(3) + math.sin(math.radians(60)) * K + (1 - math.cos(math.radians(60))) * (K @ K)
    assert np.allclose(R, turn @ R0, atol=1e-9)
    assert abs(R0[2, 1]) < 1e-9 and abs(R[2, 1]) > 0.8  # level when shut; the fingers' axis turned 60 deg
    door_task = load_task("open-microwave-door")
    denv, _ = make_env(door_task, start, joints={"door": math.radians(45.0)})
    Rd = front_rotation(denv.grounder.ground("door"), denv)
    a = site(denv, "door")[:3, 0]
    assert np.allclose(Rd, sk.side_rotation(math.atan2(a[1], a[0])), atol=1e-9)


def test_a_lid_whose_swing_ends_out_of_reach_is_grasped_turned_against_it() -> None:
    """The facing's handle pitched down more than 2/3 of the facing's open angle is out of this
    (fake) arm's reach: the level grasp's lift ends beyond it, so the hand is placed turned half
    the swing against it before it closes, and the swing then ends half the open angle down."""
    from manualbot.execute.registry import Grasping

    task = load_task("brewing-coffee")
    goal = task.parts["facing"].hinge.open_angle
    limit = 2.0 * goal / 3.0
    start = sk.pose(sk.side_rotation(0.0), np.array([0.5, -0.2, 0.25]))
    ik = FakeIK(lambda T: T[2, 2] < -math.sin(limit))
    env, robot = make_env(task, start, ik)
    facing = env.grounder.ground("facing")
    g = Grasping()
    step = _step("GraspingObject", "facing")
    pre = g.pre_pose(step, facing, env)
    assert abs(pre[2, 2]) < 1e-9  # reached for level
    r = g.prepare(step, facing, env)
    half = math.degrees(goal / 2)
    assert r is not None and r.ok and f"turned {-half:+.0f} deg about the hinge" in r.target
    R = env.grasp_R["facing"]
    assert math.degrees(math.asin(R[2, 2])) == pytest.approx(half, abs=0.5)  # the approach tilted up
    # the lift from there (as turn_to makes it) stays in reach and ends half the angle down; from level it did not
    from manualbot.execute.turning import swing_path

    handle = site(env, "facing")[:3, 3]
    turned = swing_path(facing, env, sk.pose(R, handle), goal)
    level = swing_path(facing, env, sk.pose(pre[:3, :3], handle), goal)
    assert min(T[2, 2] for T in turned) >= -math.sin(limit)
    assert math.degrees(math.asin(-turned[-1][2, 2])) == pytest.approx(half, abs=0.5)
    assert min(T[2, 2] for T in level) < -math.sin(limit + math.radians(5.0))


def test_a_reach_from_under_a_lifted_facing_backs_out_first() -> None:
    """The hand let go of the pod above the housing, under the facing lifted 30 deg, fingers wide
    open (the palm just touching the facing): the straight reach to the facing's pre-grasp would run the fingers into the facing, so
    the hand first backs out level, away from the brewer; the reach from there keeps clear. From
    a free start nothing is added."""
    from manualbot.execute import clearance as C
    from manualbot.execute.registry import Grasping

    task = load_task("brewing-coffee")
    down = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # tool z down
    probe, _ = make_env(task, sk.pose(down, np.zeros(3)), joints={"facing": math.radians(30.0)})
    start = sk.pose(down, site(probe, "housing")[:3, 3] + np.array([-0.06, 0.0, 0.08]))  # over the housing's front
    env, robot = make_env(task, start, joints={"facing": math.radians(30.0)})
    facing = env.grounder.ground("facing")
    goal = Grasping().pre_pose(_step("GraspingObject", "facing"), facing, env)
    opening = robot.gripper_opening()
    d0 = C.hand_distance(env, start[None], opening)[0]
    straight = env.ctx.motion.plan("reach:pick", start, goal, 2.5, env.ctx.path_dt)
    Ts = np.tile(np.eye(4), (len(straight.positions), 1, 1))
    Ts[:, :3, :3], Ts[:, :3, 3] = straight.rotations, straight.positions
    # the open palm already touches the facing (the model's spheres err wide); the direct reach would push into it
    assert -0.03 < d0 < C.HAND_CLEARANCE and C.hand_distance(env, Ts, opening).min() < d0 - 0.01
    r = C.clear_lead_in(env, "reach:pick", goal, 2.5, env.frame_of(facing), "facing", "part")
    assert r is not None and r.ok and "backed out" in r.target
    T1 = robot.tcp_pose()
    assert T1[2, 3] == pytest.approx(start[2, 3], abs=1e-9)  # level
    base = robot.T_world_base[:3, 3]
    assert np.hypot(*(T1[:2, 3] - base[:2])) < np.hypot(*(start[:2, 3] - base[:2])) - 0.03  # away, towards the arm
    back = np.stack(robot.poses[1:])
    after = env.ctx.motion.plan("reach:pick", T1, goal, 2.5, env.ctx.path_dt)
    Ta = np.tile(np.eye(4), (len(after.positions), 1, 1))
    Ta[:, :3, :3], Ta[:, :3, 3] = after.rotations, after.positions
    assert C.hand_distance(env, np.concatenate([back, Ta]), opening).min() > min(C.HAND_CLEARANCE, d0) - 1e-3
    free, free_robot = make_env(task, sk.pose(sk.side_rotation(0.0), np.array([0.45, 0.0, 0.3])))
    assert C.clear_lead_in(free, "reach:pick", goal, 2.5, None, "facing", "part") is None
    assert len(free_robot.poses) == 1  # nothing moved


def test_a_joint_space_move_to_a_handle_goes_round_the_appliance() -> None:
    """The hand stands over the shut facing, behind its handle; the joint-space move to the
    pre-grasp in front of the handle would sweep the fingers through the facing's front edge, so
    the hand goes first to a pose backed off and raised from the pre-grasp, and straight in from
    there, keeping clear; the arm ends at the goal's joint angles."""
    from manualbot.execute import clearance as C

    task = load_task("brewing-coffee")
    probe, _ = make_env(task, np.eye(4))
    handle = site(probe, "facing")[:3, 3]
    R = sk.side_rotation(0.0)
    start = sk.pose(R, handle + np.array([0.08, 0.0, 0.08]))
    env, robot = make_env(task, start)
    robot.gripper.append(0.028)
    q_goal = env.ctx.ik.solve_pose(sk.pose(R, handle - np.array([0.05, 0.0, 0.0])), robot.joint_positions())
    d0 = C.hand_distance(env, start[None], 0.028)[0]
    direct = C.hand_distance(env, C._hand_poses(env, C._joint_move(robot.joint_positions(), q_goal)), 0.028)
    assert d0 > C.HAND_CLEARANCE and direct.min() < 0.0  # straight through the facing
    r = C.clear_joint_move(env, q_goal, 2.0, "facing pre-grasp")
    assert r.ok, r.reason
    moved = [x.target for x in env.ctx.results]
    assert any("back and" in t and "up first" in t for t in moved), moved
    assert C.hand_distance(env, np.stack(robot.poses), 0.028).min() > C.HAND_CLEARANCE - 1e-3
    np.testing.assert_allclose(robot.joint_positions(), q_goal, atol=1e-9)
    free, free_robot = make_env(task, sk.pose(R, handle - np.array([0.15, 0.0, 0.0])))
    assert C.clear_joint_move(free, q_goal, 2.0, "facing pre-grasp").ok
    assert [x.skill for x in free.ctx.results] == ["MovingToConfiguration"]  # clear: straight there


def test_a_round_vessel_is_turned_about_the_vertical_when_no_tipping_reaches_as_held() -> None:
    """No tipping over the opening reaches with the jug held as it was grasped (tool along +x):
    the jug, round, is carried turned 20 deg about the vertical and tipped there, its lowest rim
    point over the inlet."""
    task, R0, start, inlet = _kettle_pour()

    def as_held_near(T: np.ndarray) -> bool:
        heading = math.degrees(math.atan2(T[1, 2], T[0, 2]))
        return bool(abs(heading) < 10.0 and np.linalg.norm(T[:2, 3] - inlet[:2]) < 0.12 and T[2, 3] > 0.2)

    env, robot = make_env(task, start, FakeIK(as_held_near), joints={"lid": math.radians(55)}, holding="jug")
    r = ss.Pouring().run(_step("PouringObject", "jug", "kettle", action="pour"), env.grounder.ground("jug"), env)
    assert r.ok, r.reason
    k = int(np.argmin([(T[:3, :3] @ R0.T)[2, 2] for T in robot.poses]))  # the most tipped pose
    Tk = robot.poses[k]
    assert abs(math.degrees(math.atan2(Tk[1, 2], Tk[0, 2]))) == pytest.approx(20.0, abs=0.5)
    upright = sk.pose(sk.side_rotation(math.atan2(Tk[1, 2], Tk[0, 2])), Tk[:3, 3])
    lip = _lip(Tk, upright[:3, :3], task.objects["jug"], 1.0)
    assert np.linalg.norm(lip[:2] - inlet[:2]) < 0.003


class HandleRobot(FakeRobot):
    """A fake robot whose closing fingers stop on a handle of radius ``radius``."""

    def __init__(self, start: np.ndarray, radius: float) -> None:
        super().__init__(start)
        self.radius = radius

    def set_gripper(self, opening: float, timeout: float = 1.0) -> float:
        self.gripper.append(max(opening, self.radius))
        return self.gripper[-1]


def _held_facing(monkeypatch, pitch_deg: float):
    """The brewer's facing, shut, its handle grasped by a fake arm that pitches the hand at most
    ``pitch_deg`` up or down; perception sees the facing turn with the hand about its hinge from
    where it was last grasped. Returns (task, env, robot, the facing's grounding, the angles it
    was grasped again at)."""
    from manualbot.execute.registry import Grasping

    task = load_task("brewing-coffee")
    limit = math.sin(math.radians(pitch_deg))
    probe, _ = make_env(task, np.eye(4))
    handle = site(probe, "facing")
    hinge = site(probe, "facing", task.parts["facing"].hinge.site)
    start = sk.pose(sk.side_rotation(0.0), handle[:3, 3] - np.array([0.05, 0.0, 0.0]))
    robot = HandleRobot(start, task.parts["facing"].grasp.radius)
    env, _ = make_env(task, start, FakeIK(lambda T: abs(T[2, 2]) > limit + 1e-9))
    env.ctx.robot = robot
    facing = env.grounder.ground("facing")
    k = hinge[:3, :3] @ np.asarray(task.parts["facing"].hinge.axis)
    held = {"at": 0.0, "v0": np.zeros(3)}

    def observe(grounded) -> None:
        if env.holding == "facing":
            v = robot.tcp_pose()[:3, 3] - hinge[:3, 3]
            env.scene.appliances["coffee_brewer"].joints["facing"] = held["at"] + _angle(held["v0"], v, k)

    monkeypatch.setattr(env, "observe", observe)
    g = Grasping()
    step = _step("GraspingObject", "facing")
    g.pre_pose(step, facing, env)
    r = g.prepare(step, facing, env)
    assert r is None or (r.ok and "carries part of the swing" in r.target)
    assert g.run(step, facing, env, reach=False).ok
    held["v0"] = robot.tcp_pose()[:3, 3] - hinge[:3, 3]
    regrasps: list[float] = []
    orig = sk.GraspingObject.run

    def run(self, ctx):  # each grasp again re-anchors the simulated facing to the hand
        out = orig(self, ctx)
        if out.ok:
            held["at"] = env.scene.joint("facing")
            held["v0"] = robot.tcp_pose()[:3, 3] - hinge[:3, 3]
            regrasps.append(held["at"])
        return out

    monkeypatch.setattr(sk.GraspingObject, "run", run)
    return task, env, robot, facing, regrasps


def test_a_swing_one_grasp_cannot_carry_is_made_in_strokes(monkeypatch) -> None:
    """This (fake) arm pitches the hand at most 20 deg up or down: the facing's lift to its open
    angle turns a held handle further than that, so the hand lifts it as far as it reaches, lets
    go, grasps it again turned back and lifts on; the facing ends at its open angle, and lowering
    it is made in strokes the same way."""
    task, env, robot, facing, regrasps = _held_facing(monkeypatch, 20.0)
    goal = task.parts["facing"].hinge.open_angle
    assert goal > math.radians(40.0)  # more than one grasp of this arm carries
    r = ss.LiftingPart().run(_step("LiftingPart", "facing", action="lift"), facing, env)
    assert r.ok, r.reason
    assert env.scene.joint("facing") == pytest.approx(goal, abs=1e-3)
    strokes = [x for x in env.ctx.results if x.skill == "RotatingObject"]
    assert len(strokes) >= 2 and strokes[-1].details["strokes"] == len(strokes)
    assert len(regrasps) == len(strokes) - 1 and all(0.0 < a < goal for a in regrasps)
    limit = math.sin(math.radians(20.0))
    assert all(abs(T[2, 2]) <= limit + 1e-6 for T in robot.poses)  # never beyond the arm's pitch
    r = ss.LiftingPart().run(_step("LiftingPart", "facing", action="lower"), facing, env)
    assert r.ok, r.reason
    assert env.scene.joint("facing") == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize("spin, planned", [(False, False), (True, False), (False, True)])
def test_a_grasp_from_above_takes_a_heading_the_joints_the_arm_stands_in_carry(spin: bool, planned: bool) -> None:
    """The hand stands above a cup (the reach done) on the other wrist branch (here: the same
    pose with its quaternion negated) than a fresh IK solution there; from that branch this fake
    IK cuts the radial heading's descent (a joint's limit), or (``spin``) carries it only with a
    joint spun half a turn (the wrist through its singularity): the grasp takes a heading its
    joints carry instead of the radial one, which the approach would have reached only by a
    swing of the wrist over the cup; also when the reach was ``planned`` with the radial heading."""
    p = np.array([0.6, 0.1, 0.05])
    radial = math.atan2(p[1], p[0])
    start = sk.pose(sk.side_rotation(radial), p + np.array([0.0, 0.0, 0.08]))
    robot = HandleRobot(start, 0.035)
    robot.q[3:] *= -1.0  # the other branch: a fresh solution (FakeIK.solve_pose) has w >= 0

    class BranchIK(FakeIK):
        def ik_path(self, Ts: np.ndarray, q_start: np.ndarray) -> np.ndarray:
            headings = np.arctan2(Ts[:, 1, 2], Ts[:, 0, 2])
            lower = Ts[:, 2, 3] < start[2, 3] - 0.04  # the descent's lower half
            q = super().ik_path(Ts, q_start)
            if q_start[3] < 0 and np.any(lower & (np.abs(headings - radial) < math.radians(5.0))):
                if not spin:
                    raise Unreachable("fake: the wrist's limit cuts this descent")
                q[:, 2] += np.linspace(0.0, math.pi, len(q))  # a 'joint' spun half a turn on the way
            return q

    ctx = sk.SkillContext(robot, BranchIK(), joint_space_fallback=False)
    g = sk.GraspingObject("cup", p, 0.035, R=start[:3, :3] if planned else None, reach=False)
    R = g.approach_rotation(ctx)
    assert abs(math.atan2(R[1, 2], R[0, 2]) - radial) >= math.radians(15.0) - 1e-9
    r = g.run(ctx)
    assert r.ok, r.reason


def test_a_part_that_falls_shut_when_let_go_between_strokes_is_not_grasped_again(monkeypatch) -> None:
    """The facing falls shut by its weight when let go below 30 deg (a lid on a friction hinge):
    lowering it from its open angle with the 20 deg arm, the first stroke brings it below that,
    the hand lets go, perceives it shut, and does not reach for it again."""
    task, env, robot, facing, regrasps = _held_facing(monkeypatch, 20.0)
    assert ss.LiftingPart().run(_step("LiftingPart", "facing", action="lift"), facing, env).ok
    lifted = len(regrasps)
    observe = env.observe

    def falling(grounded) -> None:
        observe(grounded)
        joints = env.scene.appliances["coffee_brewer"].joints
        if env.holding != "facing" and joints["facing"] < math.radians(30.0):
            joints["facing"] = 0.0

    monkeypatch.setattr(env, "observe", falling)
    r = ss.LiftingPart().run(_step("LiftingPart", "facing", action="lower"), facing, env)
    assert r.ok, r.reason
    assert env.scene.joint("facing") == 0.0 and len(regrasps) == lifted and env.holding is None


def test_a_grasp_that_carries_less_than_a_stroke_turns_the_part_as_far_as_it_reaches(monkeypatch) -> None:
    """The held facing is to be swung to 12 deg, 10 deg short being enough; this arm pitches the
    hand 7 deg, less than a stroke's margin and least turn: the facing is turned as far as that
    reaches less the margin (about 4 deg, within the tolerance), in one stroke, not grasped again."""
    from manualbot.execute import grasps

    _, env, robot, facing, regrasps = _held_facing(monkeypatch, 7.0)
    assert env.scene.joint("facing") == 0.0
    r = grasps.swing_held(facing, env, math.radians(12.0), math.radians(10.0))
    assert r.ok, r.reason
    assert r.details["strokes"] == 1 and not regrasps
    assert math.degrees(env.scene.joint("facing")) == pytest.approx(7.0 - math.degrees(grasps.STROKE_MARGIN), abs=0.3)


def _angle(a: np.ndarray, b: np.ndarray, k: np.ndarray) -> float:
    """Signed angle (rad) from ``a`` to ``b`` about unit axis ``k``, in the plane normal to it."""
    a, b = a - np.dot(a, k) * k, b - np.dot(b, k) * k
    return math.atan2(float(np.dot(np.cross(a, b), k)), float(np.dot(a, b)))


class LowForearmIK(FakeIK):
    """A fake arm whose forearm hangs 0.2 m below the TCP."""

    def arm_points(self, q: np.ndarray) -> np.ndarray:
        p = decode(q)[:3, 3]
        return np.vstack([np.tile(p + np.array([0.0, 0.0, 0.3]), (2, 1)), np.tile(p - np.array([0.0, 0.0, 0.2]), (4, 1)),
                          np.tile(p, (3, 1))])


def test_a_swing_is_carried_only_as_far_as_the_forearm_stays_off_the_table() -> None:
    """The hand goes down 0.2 m in 20 poses: IK follows it all, but the forearm, 0.2 m below the
    hand, comes within ARM_TABLE_CLEARANCE of the table top once the hand is lower than 0.26 m."""
    from manualbot.execute import clearance, grasps

    task = load_task("brewing-coffee")
    Ts = np.stack([sk.pose(sk.side_rotation(0.0), np.array([0.5, 0.0, z])) for z in np.linspace(0.35, 0.15, 21)])
    env, robot = make_env(task, Ts[0], LowForearmIK())
    n = grasps.carried(Ts, env, robot.joint_positions())
    assert n == int(np.sum(Ts[:, 2, 3] - 0.2 >= clearance.ARM_TABLE_CLEARANCE)) and 0 < n < len(Ts)
    free, free_robot = make_env(task, Ts[0])
    assert grasps.carried(Ts, free, free_robot.joint_positions()) == len(Ts)


def test_a_grasp_lifts_less_when_the_full_lift_is_out_of_reach() -> None:
    """The arm reaches no more than 3 cm above the grasp point (as an elbow at its limit would):
    the closed hand lifts by the highest fraction of the lift within that, straight up, and the
    grasp holds; with nothing in the way it lifts the full height."""
    p = np.array([0.5, 0.1, 0.05])
    start = sk.pose(sk.side_rotation(0.0), p - np.array([0.08, 0.0, 0.0]))
    for ceiling, lifted in ((p[2] + 0.03, sk.LIFT_FRACTIONS[2] * 0.05), (1.0, 0.05)):
        robot = HandleRobot(start, 0.02)
        ctx = sk.SkillContext(robot, FakeIK(lambda T, c=ceiling: T[2, 3] > c + 1e-9))
        r = sk.GraspingObject("pod", p, 0.02, R=sk.side_rotation(0.0), from_above=False, reach=False, lift=0.05).run(ctx)
        assert r.ok, r.reason
        assert r.details["lift_m"] == pytest.approx(lifted)
        np.testing.assert_allclose(robot.tcp_pose()[:3, 3], p + np.array([0.0, 0.0, lifted]), atol=1e-9)


def test_a_release_out_of_reach_straight_back_pivots_round_the_handle() -> None:
    """No withdrawal straight back (the hand as it holds) is within this arm's reach: the opened
    hand turns 20 deg about its x axis (along the handle it straddles) as it backs off along its
    turned approach, and the release succeeds; with reach, it backs off straight."""
    R0 = sk.side_rotation(0.3)
    start = sk.pose(R0, np.array([0.6, 0.1, 0.2]))

    def straight_away(T: np.ndarray) -> bool:  # any pose away from the start with the start's orientation
        return bool(np.linalg.norm(T[:3, 3] - start[:3, 3]) > 1e-3 and np.allclose(T[:3, :3], R0, atol=1e-6))

    for reject, turned in ((straight_away, 20.0), (None, 0.0)):
        robot = FakeRobot(start)
        ctx = sk.SkillContext(robot, FakeIK(reject))
        r = sk.ReleasingObject("door").run(ctx)
        assert r.ok, r.reason
        T = robot.tcp_pose()
        c, s_ = math.cos(math.radians(turned)), math.sin(math.radians(turned))
        R = R0 @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s_], [0.0, s_, c]])
        np.testing.assert_allclose(T[:3, :3], R, atol=1e-6)
        np.testing.assert_allclose(T[:3, 3], start[:3, 3] - 0.10 * R[:, 2] + np.array([0.0, 0.0, 0.03]), atol=1e-6)


def _seen(position, height: float):
    """A perception result for an object standing at ``position`` (its centre)."""
    from manualbot.execute.perceive import Detection

    p = np.asarray(position, float)
    return Detection(sk.pose(np.eye(3), p - [0.0, 0.0, height / 2]), p, float(p[2] + height / 2), 0.9, 5.0, 1, 10, 100)


def test_a_put_down_with_no_destination_sets_the_object_back_where_it_was_picked_up() -> None:
    """The planner's put-down before a step that needs the hand (no destination): the held cup
    goes back to where it was picked off the table, carried with its base above the pod it may
    pass over; refused when another object stands there now or it never stood on the table."""
    task = load_task("brewing-coffee")
    cup, pod = task.objects["cup"], task.objects["pod"]
    start = sk.pose(sk.side_rotation(0.0), np.array([0.66, -0.2, 0.12]))
    env, robot = make_env(task, start, holding="cup")
    spot = np.array([0.68, 0.1, cup.height / 2])
    env.picked_from["cup"] = spot
    env.detections["pod"] = _seen([0.6, 0.0, pod.height / 2], pod.height)
    put_down = _step("FollowingTrajectory", "cup", action="close")
    r = SKILLS["FollowingTrajectory"].run(put_down, env.grounder.ground("cup"), env)
    assert r.ok, r.reason
    end = robot.tcp_pose()
    assert np.allclose(end[:2, 3], spot[:2], atol=1e-6) and end[2, 3] == pytest.approx(cup.grasp.height + 0.004, abs=1e-6)
    assert np.allclose(end[:3, :3], start[:3, :3], atol=1e-6)  # set down as it was held
    carry = pod.height + cup.grasp.height + 0.03
    moved = [T for T in robot.poses if np.linalg.norm(T[:2, 3] - start[:2, 3]) > 0.01 and np.linalg.norm(T[:2, 3] - spot[:2]) > 0.01]
    assert moved and min(T[2, 3] for T in moved) >= carry - 1e-6  # over the pod, not through it
    env.detections["pod"] = _seen([0.69, 0.12, pod.height / 2], pod.height)
    with pytest.raises(ExecutionError, match="the place the cup was taken from is taken by the pod"):
        SKILLS["FollowingTrajectory"].run(put_down, env.grounder.ground("cup"), env)
    env.picked_from.clear()
    with pytest.raises(ExecutionError, match="it was not picked off the table"):
        SKILLS["FollowingTrajectory"].run(put_down, env.grounder.ground("cup"), env)


def test_pouring_keeps_the_tipping_vessel_off_the_appliance(monkeypatch) -> None:
    """A tipping whose vessel would run into the appliance (here, made up: any with the vessel on
    the -y side of the opening) is not taken, the other side is; when every tipping would, the
    pour fails and says so."""
    task, R0, start, inlet = _kettle_pour()

    def blocked_on_minus_y(env, points):
        pts = np.asarray(points).reshape(-1, 3)
        return np.where(pts[:, 1] < inlet[1] - 0.05, -0.01, np.inf)

    monkeypatch.setattr(ss, "appliance_distance", blocked_on_minus_y)
    env, robot = make_env(task, start, joints={"lid": math.radians(55)}, holding="jug")
    r = ss.Pouring().run(_step("PouringObject", "jug", "kettle", action="pour"), env.grounder.ground("jug"), env)
    assert r.ok, r.reason
    tipped = [T for T in robot.poses if (T[:3, :3] @ R0.T)[2, 2] < math.cos(math.radians(20))]
    assert tipped and all(T[1, 3] > inlet[1] for T in tipped)  # it stood on the +y side instead
    monkeypatch.setattr(ss, "appliance_distance", lambda env, points: np.full(len(np.asarray(points).reshape(-1, 3)), -0.01))
    env, _ = make_env(task, start, joints={"lid": math.radians(55)}, holding="jug")
    r = ss.Pouring().run(_step("PouringObject", "jug", "kettle", action="pour"), env.grounder.ground("jug"), env)
    assert not r.ok and "the jug would touch the appliance tipped on that side" in r.reason
