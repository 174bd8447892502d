"""Simulation scene and runtime: geometry, camera model, appliances, grasp physics."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import manualbot.sim  # noqa: F401  (before mujoco: picks the headless GL back end)

mujoco = pytest.importorskip("mujoco")

from manualbot.errors import InvalidInput  # noqa: E402
from manualbot.sim.runtime import SimWorld  # noqa: E402
from manualbot.sim.scene import ArmChain, build_world, sample_placements  # noqa: E402
from manualbot.task_folder import load_task  # noqa: E402
from conftest import DATA, missing_reason  # noqa: E402

WATER = load_task("dispensing-water")
DOOR = load_task("open-microwave-door")
CUP = WATER.objects["cup"]

SHARED = DATA


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def urdf_chain() -> ArmChain:
    """The LWA3 chain read from the shared reference URDF (independent of manualbot.kinematics)."""
    path = SHARED / "lwa3" / "lwa3.urdf"
    if not path.exists():
        pytest.skip(missing_reason(SHARED / "lwa3"))
    root = ET.parse(path).getroot()
    names, origins, axes, lo, hi = [], [], [], [], []
    flange = np.eye(4)
    for j in root.findall("joint"):
        o = j.find("origin")
        T = np.eye(4)
        if o is not None:
            T[:3, 3] = [float(v) for v in o.get("xyz", "0 0 0").split()]
            T[:3, :3] = _rpy(*[float(v) for v in o.get("rpy", "0 0 0").split()])
        if j.get("type") == "fixed":
            flange = T
            continue
        names.append(j.get("name"))
        origins.append(T)
        axes.append([float(v) for v in j.find("axis").get("xyz").split()])
        lim = j.find("limit")
        lo.append(float(lim.get("lower")))
        hi.append(float(lim.get("upper")))
    return ArmChain(tuple(names), np.stack(origins), np.array(axes), np.array(lo), np.array(hi), flange)


def arm_chain() -> ArmChain:
    """The project's IK model when it is built, else the shared reference URDF."""
    try:
        from manualbot.sim.scene import default_chain

        return default_chain()
    except Exception:  # noqa: BLE001 - kinematics stage not available yet
        return urdf_chain()


def dh_flange(q: np.ndarray) -> np.ndarray:
    """Base -> flange from the README's standard DH table (theta = q1, -q2, q3, -q4, q5, -q6, q7)."""
    d = [0.300, 0, 0.328, 0, 0.2765, 0, 0.1825]
    alpha = [-np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, 0]
    sign = [1, -1, 1, -1, 1, -1, 1]
    T = np.eye(4)
    for i in range(7):
        th = sign[i] * q[i]
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(alpha[i]), np.sin(alpha[i])
        T = T @ np.array([[ct, -st * ca, st * sa, 0], [st, ct * ca, -ct * sa, 0], [0, sa, ca, d[i]], [0, 0, 0, 1]])
    return T


@pytest.fixture(scope="module")
def scene_no_arm():
    return build_world(WATER, with_arm=False, clutter=True, seed=3)


def test_world_has_named_handles(scene_no_arm) -> None:
    w = scene_no_arm
    for part in WATER.parts:
        assert w.site_id(w.part_site(part)) >= 0, part
    for site in ("cup", "cup/rim", "microwave_oven/door_handle"):
        assert w.site_id(site) >= 0, site
    assert not w.has_arm and mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_SITE, "tcp") < 0
    assert len(w.clutter) >= 4
    K = w.camera.K
    assert K.shape == (3, 3) and K[0, 0] == pytest.approx(525.0)
    R = w.camera.T_world_camera[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9)


def test_clutter_depends_on_seed() -> None:
    a = build_world(WATER, with_arm=False, seed=1)
    b = build_world(WATER, with_arm=False, seed=2)
    ba, bb = mujoco.MjData(a.model), mujoco.MjData(b.model)
    mujoco.mj_forward(a.model, ba)
    mujoco.mj_forward(b.model, bb)
    bid = mujoco.mj_name2id(a.model, mujoco.mjtObj.mjOBJ_BODY, "red_cup")
    assert not np.allclose(ba.xpos[bid], bb.xpos[mujoco.mj_name2id(b.model, mujoco.mjtObj.mjOBJ_BODY, "red_cup")])


def test_bad_inputs_raise() -> None:
    with pytest.raises(InvalidInput, match="neither a task folder"):
        build_world("make-coffee", with_arm=False)
    with pytest.raises(InvalidInput, match="off the table"):
        build_world(WATER, {"cup": (3.0, 0.0, 0.0)}, with_arm=False)
    with pytest.raises(InvalidInput, match="overlaps thermos_pot|thermos_pot .* overlaps"):
        build_world(WATER, {"cup": (0.80, 0.30, 0.0)}, with_arm=False)
    with pytest.raises(InvalidInput, match="finite"):
        build_world(WATER, {"cup": (float("nan"), 0.0, 0.0)}, with_arm=False)
    with pytest.raises(InvalidInput, match="unknown placement"):
        build_world(WATER, {"mug": (0.7, 0.0, 0.0)}, with_arm=False)
    with pytest.raises(InvalidInput, match="well-formed"):
        build_world(WATER, with_arm=False, extra_bodies=["<body name='x'"])


def test_placements_are_parametric_and_sampled_within_their_ranges() -> None:
    rng = np.random.default_rng(0)
    draws = [sample_placements(WATER, rng) for _ in range(200)]
    cups = np.array([d["cup"] for d in draws])
    assert np.all(np.abs(cups[:, :2] - np.array(CUP.placement.xy)) <= CUP.placement.xy_range + 1e-12)
    assert cups[:, 2].std() > 1.0  # yaw spread over the circle
    pot = np.array([d["thermos_pot"] for d in draws])  # the appliance too, within its declared region
    assert np.all(np.abs(pot[:, :2] - (0.81, 0.36)) <= 0.10 + 1e-12) and np.all(np.abs(pot[:, 2]) <= np.radians(15) + 1e-12)
    assert pot[:, :2].std(axis=0).min() > 0.03
    w = build_world(WATER, {"cup": tuple(cups[0])}, with_arm=False, clutter=False)
    with SimWorld(w) as s:
        s.step(200)
        p = s.object_pose("cup")
        assert np.allclose(p[:2, 3], cups[0, :2], atol=2e-3)
        assert p[2, 3] == pytest.approx(CUP.height / 2, abs=2e-3)
        assert p[2, 2] > 0.999  # upright, resting on the table


def test_appliance_names_are_prefixed_and_placed() -> None:
    w = build_world(WATER, {"thermos_pot": (0.85, 0.30, 0.3)}, with_arm=False, clutter=False)
    d = mujoco.MjData(w.model)
    mujoco.mj_forward(w.model, d)
    base = d.xpos[mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_BODY, "thermos_pot")]
    assert np.allclose(base, [0.85, 0.30, 0.0])
    # both appliances define a material 'steel': each keeps its own under its prefix
    for m in ("thermos_pot/steel", "microwave_oven/steel"):
        assert mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_MATERIAL, m) >= 0


def test_extra_bodies_are_inserted() -> None:
    frag = "<body name='glove' mocap='true' pos='0.3 0 0.3'><geom type='sphere' size='0.02' rgba='1 0 0 1' contype='0' conaffinity='0'/></body>"
    w = build_world(WATER, with_arm=False, extra_bodies=[frag])
    assert mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_BODY, "glove") >= 0


def test_depth_is_planar_metres_and_matches_intrinsics(scene_no_arm) -> None:
    w = build_world(WATER, with_arm=False, clutter=False)
    with SimWorld(w) as s:
        rgb, depth = s.render()
    cam = w.camera
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    # Deproject every pixel with the published intrinsics and T_world_camera; the table top
    # (z = 0) and the cup's top must come out where the scene put them.
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    z = depth.astype(float)
    pc = np.stack([(u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z], axis=-1)
    pw = pc @ cam.T_world_camera[:3, :3].T + cam.T_world_camera[:3, 3]
    # pixel where the cup centre projects
    cup_top = np.array([CUP.placement.xy[0], CUP.placement.xy[1], CUP.height])
    pcam = np.linalg.inv(cam.T_world_camera) @ np.append(cup_top, 1.0)
    uc, vc = cam.fx * pcam[0] / pcam[2] + cam.cx, cam.fy * pcam[1] / pcam[2] + cam.cy
    assert 0 <= uc < 640 and 0 <= vc < 480
    p = pw[int(round(vc)), int(round(uc))]
    assert np.linalg.norm(p[:2] - cup_top[:2]) < 0.01 and abs(p[2] - CUP.height) < 0.005
    # A table pixel far from objects: bottom-centre of the image.
    table = pw[470, 320]
    assert abs(table[2]) < 0.003


def _press(s: SimWorld, part: str, force: float = 6.0, seconds: float = 0.3) -> None:
    body = int(s.model.jnt_bodyid[s.world.joint_id(s.world.part_joint(part))])
    s.data.xfrc_applied[body, :3] = [force, 0.0, 0.0]
    s.step(int(seconds / s.dt))
    s.data.xfrc_applied[body, :3] = 0.0
    s.step(int(0.3 / s.dt))


def _cup_under_spout(s: SimWorld) -> None:
    spout = s.part_pose("spout")[:3, 3]
    adr = int(s.model.jnt_qposadr[s.world.joint_id("cup/free")])
    s.data.qpos[adr : adr + 3] = [spout[0], spout[1], CUP.height / 2 + 0.001]
    s.data.qpos[adr + 3 : adr + 7] = [1, 0, 0, 0]
    mujoco.mj_forward(s.model, s.data)


def test_keys_spring_back_and_lock_toggles() -> None:
    with SimWorld(build_world(WATER, with_arm=False, clutter=False)) as s:
        assert s.state.states["locked"]
        _press(s, "lock_key")
        assert s.state.keys["lock_key"].presses == 1
        assert not s.state.states["locked"]
        assert s.joint_position("lock_key") < 0.002  # spring returned it
        _press(s, "lock_key")
        assert s.state.keys["lock_key"].presses == 2 and s.state.states["locked"]
        _press(s, "lock_key", force=0.5)  # too weak to push the spring past the threshold
        assert s.state.keys["lock_key"].presses == 2


def test_water_flows_only_unlocked_and_pushed_into_cup() -> None:
    with SimWorld(build_world(WATER, with_arm=False, clutter=False)) as s:
        _cup_under_spout(s)
        s.step(100)
        _press(s, "push_key", seconds=1.0)  # locked: nothing
        assert s.state.liquid_ml["cup"] == 0.0 and s.state.spilled_ml == 0.0
        _press(s, "lock_key")
        assert not s.state.states["locked"]
        _press(s, "push_key", seconds=2.0)
        ml = s.state.liquid_ml["cup"]
        assert 40.0 < ml < 70.0, ml  # 30 ml/s for ~2 s
        assert s.state.spilled_ml == 0.0
        # Cup moved away: the water goes on the table.
        adr = int(s.model.jnt_qposadr[s.world.joint_id("cup/free")])
        s.data.qpos[adr : adr + 2] = [0.65, -0.2]
        mujoco.mj_forward(s.model, s.data)
        _press(s, "push_key", seconds=1.0)
        assert s.state.spilled_ml > 20.0
        assert s.state.liquid_ml["cup"] == pytest.approx(ml)


def test_microwave_door_latched_until_button() -> None:
    with SimWorld(build_world(DOOR, with_arm=False, clutter=False)) as s:
        door = int(s.model.jnt_bodyid[s.world.joint_id(s.world.part_joint("door"))])
        s.data.xfrc_applied[door, :3] = [-5.0, 0.0, 0.0]  # pull while latched
        s.step(300)
        assert s.joint_position("door") < math.radians(2)
        s.data.xfrc_applied[door, :3] = 0.0
        _press(s, "door_button")
        assert not s.state.states["door_latched"] and s.joint_position("door") > math.radians(3)


def test_verifier_evaluates_the_declared_checks() -> None:
    from manualbot.sim.verify import verify

    with SimWorld(build_world(WATER, with_arm=False, clutter=False)) as s:
        s.step(10)
        before = verify(s)
        assert set(before) == set(WATER.checks) and not any(c.ok for k, c in before.items() if k != "cup_upright")
        _cup_under_spout(s)
        s.step(100)
        _press(s, "lock_key")
        _press(s, "push_key", seconds=2.5)
        after = verify(s)
        assert all(c.ok for c in after.values()), {k: c.detail for k, c in after.items()}


# ---- the arm -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def arm_world():
    return build_world(WATER, chain=arm_chain(), clutter=False)


def test_arm_kinematics_match_the_dh_model(arm_world) -> None:
    """The arm generated into MJCF has the LWA3 kinematics (independent DH check)."""
    w = arm_world
    d = mujoco.MjData(w.model)
    fid = w.site_id("flange")
    qadr = [w.model.jnt_qposadr[w.joint_id(j)] for j in w.arm_joints]
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, size=7)
        d.qpos[qadr] = q
        mujoco.mj_kinematics(w.model, d)
        T_sim = np.linalg.inv(w.T_world_base)
        T_sim = T_sim @ np.vstack([np.column_stack([d.site_xmat[fid].reshape(3, 3), d.site_xpos[fid]]), [0, 0, 0, 1]])
        assert np.allclose(T_sim, dh_flange(q), atol=1e-6)


def test_ik_reaches_and_rejects(arm_world) -> None:
    from manualbot.errors import Unreachable
    from manualbot.sim.ik import make_ik
    from manualbot.execute.skills import pose, side_rotation

    ik = make_ik(arm_world)
    T = pose(side_rotation(0.1), np.array([0.72, 0.05, 0.06]))
    q = ik.solve_pose(T, arm_world.arm_home)
    assert np.allclose(ik.sim.fk(q), T, atol=1e-6)  # the simulated arm lands where the model says
    line = np.repeat(T[None], 20, axis=0)
    line[:, 0, 3] -= np.linspace(0.05, 0.0, 20)  # a 5 cm straight approach
    path = ik.ik_path(line, ik.solve_pose(line[0], q))
    assert np.allclose(np.stack([ik.sim.fk(qi) for qi in path]), line, atol=1e-6)
    with pytest.raises(Unreachable):
        ik.solve_pose(pose(side_rotation(), np.array([1.6, 0.0, 0.1])), arm_world.arm_home)
    # a measured joint a little past its limit (the servo presses on it) starts the path at the limit
    lo, hi = ik.arm.limits
    q_at = path[0].copy()
    q_at[3] = hi[3] if abs(q_at[3] - hi[3]) < abs(q_at[3] - lo[3]) else lo[3]
    near_limit = np.stack([ik.fk(q_at)] * 3)
    over = q_at.copy()
    over[3] += 0.01 * np.sign(q_at[3] - 0.5 * (lo[3] + hi[3]))
    assert np.allclose(ik.ik_path(near_limit, over)[0], q_at, atol=1e-6)
    from manualbot.errors import InvalidInput
    with pytest.raises(InvalidInput, match="outside the joint limits"):
        ik.ik_path(near_limit, q_at + np.where(np.arange(len(q_at)) == 3, 0.2 * np.sign(over[3] - q_at[3]), 0.0))


def test_elbow_placements_reach_the_same_pose_with_the_elbow_elsewhere(arm_world) -> None:
    """The redundant arm reaches one TCP pose with its elbow in several places: the first
    placement is the one nearest the reference, the others differ (the elbow moved by
    centimetres), the elbow-up one among them, and every one lands the hand on the pose."""
    from manualbot.sim.ik import make_ik
    from manualbot.execute.skills import elbow_placements, pose, side_rotation

    ik = make_ik(arm_world)
    T = pose(side_rotation(0.3), np.array([0.6, 0.1, 0.15]))
    q_near = ik.solve_pose(T, arm_world.arm_home)
    qs = elbow_placements(ik, T, q_near)
    assert np.allclose(qs[0], q_near, atol=1e-6)
    assert len(qs) >= 3
    for q in qs:
        assert np.allclose(ik.sim.fk(q), T, atol=1e-6)
    elbows = np.array([ik.arm_points(q)[3] for q in qs])
    assert np.ptp(elbows, axis=0).max() > 0.05
    assert any(np.allclose(q, ik.solve_pose(T, None), atol=1e-9) for q in qs)
    # the elbow turns from one placement to another with the hand held at the pose
    from manualbot.execute.clearance import self_motion

    far = max(qs[1:], key=lambda q: float(np.linalg.norm(ik.arm_points(q)[3] - elbows[0])))
    path = self_motion(ik, qs[0], far)
    assert path is not None and np.allclose(path[0], qs[0]) and np.allclose(path[-1], far)
    assert np.abs(np.diff(path, axis=0)).max() <= 0.2
    for q in path:
        assert np.allclose(ik.fk(q), T, atol=1e-6)


def test_ik_for_another_arm_than_the_scenes_is_refused(arm_world) -> None:
    from manualbot.errors import InternalError
    from manualbot.kinematics import Arm
    from manualbot.sim.ik import make_ik

    for n in (2, 7):  # too few joints; seven, but not the LWA3's
        with pytest.raises(InternalError, match="joints" if n == 2 else "disagree"):
            make_ik(arm_world, Arm.from_urdf_string(_chain_urdf(n), "l0", f"l{n}"))


def _chain_urdf(n: int) -> str:
    links = "".join(f'<link name="l{i}"/>' for i in range(n + 1))
    joints = "".join(f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
                     f'<origin xyz="0 0 0.2"/><axis xyz="0 {i % 2} {1 - i % 2}"/>'
                     '<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>' for i in range(n))
    return f'<robot name="chain">{links}{joints}</robot>'


def test_trajectory_csv_json_roundtrip(tmp_path) -> None:
    from manualbot.errors import FileFormatError
    from manualbot.robot.trajectory import JointTrajectory

    names = tuple(f"j{i}" for i in range(7))
    t = np.linspace(0, 2, 51)
    q = np.sin(t[:, None] + np.arange(7)[None])
    tr = JointTrajectory(t, q, names, gripper=np.where(t > 1, 0.0, 0.05))
    a = JointTrajectory.from_csv(tr.to_csv(tmp_path / "a.csv"))
    b = JointTrajectory.from_json(tr.to_json(tmp_path / "a.json"))
    for x in (a, b):
        assert x.joint_names == names
        assert np.allclose(x.q, q, atol=1e-6) and np.allclose(x.t, t, atol=1e-6)
        assert np.allclose(x.gripper, tr.gripper)
    assert np.allclose(tr.sample(0.5), np.sin(0.5 + np.arange(7)), atol=2e-3)
    (tmp_path / "bad.csv").write_text("time,a\n0,1\n")
    with pytest.raises(FileFormatError):
        JointTrajectory.from_csv(tmp_path / "bad.csv")
    with pytest.raises(InvalidInput, match="increasing"):
        JointTrajectory(np.array([0.0, 0.0]), np.zeros((2, 7)), names)


def test_grasp_holds_cup_through_transport_moves(arm_world) -> None:
    """Elliptic cones + impratio: a grasped cup does not creep out during transport."""
    from manualbot.sim.backend import SimBackend
    from manualbot.sim.ik import make_ik
    from manualbot.execute.skills import GraspingObject, MovingToPos, SkillContext, pose

    with SimWorld(arm_world) as s:
        robot = SimBackend(s)
        ctx = SkillContext(robot, make_ik(arm_world))
        cup = s.object_pose("cup")[:3, 3]
        r = GraspingObject("cup", cup + np.array([0, 0, 0.01]), CUP.radius).run(ctx)
        assert r.ok, r.reason
        T_tcp_cup = np.linalg.inv(robot.tcp_pose()) @ s.object_pose("cup")
        R = robot.tcp_pose()[:3, :3]
        for p in ([0.70, 0.20, 0.25], [0.80, -0.10, 0.12], [0.66, 0.15, 0.20]):  # ~0.3 m each
            assert MovingToPos(pose(R, np.array(p)), 1.5).run(ctx).ok
        T_after = np.linalg.inv(robot.tcp_pose()) @ s.object_pose("cup")
        assert np.linalg.norm(T_after[:3, 3] - T_tcp_cup[:3, 3]) < 0.005  # m (measured ~3 mm creep)
        # A gripper that closes on nothing is reported, not silently accepted.
        robot.set_gripper(robot.gripper_max)
        s.step(500)
        r = GraspingObject("air", np.array([0.66, 0.12, 0.15]), CUP.radius).run(ctx)
        assert not r.ok and "missed" in r.reason


def test_pressing_skill_unlocks_the_pot(arm_world) -> None:
    from manualbot.sim.backend import SimBackend
    from manualbot.sim.ik import make_ik
    from manualbot.execute.skills import PressingButton, SkillContext

    with SimWorld(arm_world) as s:
        ctx = SkillContext(SimBackend(s), make_ik(arm_world))
        r = PressingButton("lock_key", s.part_pose("lock_key")[:3, 3], np.array([1.0, 0, 0])).run(ctx)
        assert r.ok, r.reason
        assert s.state.keys["lock_key"].presses == 1 and not s.state.states["locked"]
        assert s.state.keys["push_key"].presses == 0  # the neighbouring key was not touched


def test_project_ik_agrees_with_simulation(arm_world) -> None:
    """The scene's arm is generated from manualbot.kinematics: FK agrees to 1e-9 and IK solves land."""
    kin = pytest.importorskip("manualbot.kinematics")
    from manualbot.sim.ik import KinematicsIK
    from manualbot.robot.gripper import TCP_OFFSET
    from manualbot.execute.skills import pose, side_rotation

    ik = KinematicsIK(arm_world, kin.Arm.lwa3(tool_length=TCP_OFFSET))
    ep, er = ik.check_agreement(n=50)
    assert ep < 1e-9 and er < 1e-9
    assert np.allclose(ik.X, np.eye(4), atol=1e-9)  # tool_length = TCP offset: same tool frame
    T = pose(side_rotation(), np.array([0.72, -0.05, 0.06]))
    q = ik.solve_pose(T, arm_world.arm_home)
    assert np.allclose(ik.sim.fk(q)[:3, 3], T[:3, 3], atol=1e-6)


def test_the_backend_plays_a_trajectorys_gripper_column(arm_world) -> None:
    """A joint trajectory with a gripper command opens the fingers along the way (NaN: the
    command so far stands), as the learned motions time the demonstrated fingers."""
    from manualbot.robot.trajectory import JointTrajectory
    from manualbot.sim.backend import SimBackend

    with SimWorld(arm_world) as s:
        robot = SimBackend(s, log_every=1)
        robot.set_gripper(0.0)
        q = robot.joint_positions()
        n = 50
        t = np.arange(n) * 0.04
        grip = np.linspace(0.0, 0.04, n)
        grip[10:20] = np.nan
        robot.follow(JointTrajectory(t, np.repeat(q[None], n, axis=0), tuple(robot.joint_names), gripper=grip), settle=0.5)
        assert robot.gripper_opening() == pytest.approx(0.04, abs=0.004)
        g = np.array(robot.log.gripper)
        assert g[len(g) // 3] < 0.03  # opened along the trajectory, not at once
