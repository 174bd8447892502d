"""Simulation scene and runtime: geometry, camera model, appliances, grasp physics."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import manualbot.sim  # noqa: F401  (before mujoco: picks the headless GL back end)

mujoco = pytest.importorskip("mujoco")

from manualbot.errors import InvalidInput  # noqa: E402
from manualbot.sim.runtime import SimWorld  # noqa: E402
from manualbot.sim.scene import (  # noqa: E402
    CUP_HEIGHT,
    CUP_NOMINAL,
    ArmChain,
    build_world,
    sample_cup_pose,
)

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def urdf_chain() -> ArmChain:
    """The LWA3 chain read from the shared reference URDF (independent of manualbot.kinematics)."""
    path = SHARED / "lwa3" / "lwa3.urdf"
    if not path.exists():
        pytest.skip("shared LWA3 data missing")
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


@pytest.fixture(scope="module")
def scene_no_arm():
    return build_world(with_arm=False, clutter=True, seed=3)


def test_world_has_named_handles(scene_no_arm) -> None:
    w = scene_no_arm
    for role in ("spout", "lock_key", "push_key", "cup", "cup_rim", "microwave_button", "door_handle"):
        assert w.site_id(role) >= 0, role
    assert not w.has_arm and "tcp" not in w.sites
    assert len(w.clutter) >= 4
    K = w.camera.K
    assert K.shape == (3, 3) and K[0, 0] == pytest.approx(525.0)
    R = w.camera.T_world_camera[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9)


def test_clutter_depends_on_seed() -> None:
    a = build_world(with_arm=False, seed=1)
    b = build_world(with_arm=False, seed=2)
    ba, bb = mujoco.MjData(a.model), mujoco.MjData(b.model)
    mujoco.mj_forward(a.model, ba)
    mujoco.mj_forward(b.model, bb)
    bid = mujoco.mj_name2id(a.model, mujoco.mjtObj.mjOBJ_BODY, "red_cup")
    assert not np.allclose(ba.xpos[bid], bb.xpos[mujoco.mj_name2id(b.model, mujoco.mjtObj.mjOBJ_BODY, "red_cup")])


def test_bad_inputs_raise() -> None:
    with pytest.raises(InvalidInput, match="unknown task"):
        build_world(task="make-coffee", with_arm=False)
    with pytest.raises(InvalidInput, match="off the table"):
        build_world(cup_pose=(3.0, 0.0, 0.0), with_arm=False)
    with pytest.raises(InvalidInput, match="thermos pot"):
        build_world(cup_pose=(0.62, 0.22, 0.0), with_arm=False)
    with pytest.raises(InvalidInput, match="finite"):
        build_world(cup_pose=(float("nan"), 0.0, 0.0), with_arm=False)
    with pytest.raises(InvalidInput, match="well-formed"):
        build_world(with_arm=False, extra_bodies=["<body name='x'"])


def test_cup_pose_is_parametric_and_sampled_within_10cm() -> None:
    rng = np.random.default_rng(0)
    poses = np.array([sample_cup_pose(rng) for _ in range(200)])
    assert np.all(np.abs(poses[:, :2] - np.array(CUP_NOMINAL[:2])) <= 0.10 + 1e-12)
    assert poses[:, 2].std() > 1.0  # yaw spread over the circle
    w = build_world(cup_pose=tuple(poses[0]), with_arm=False, clutter=False)
    with SimWorld(w) as s:
        s.step(200)
        p = s.cup_pose()
        assert np.allclose(p[:2, 3], poses[0, :2], atol=2e-3)
        assert p[2, 3] == pytest.approx(CUP_HEIGHT / 2, abs=2e-3)
        assert p[2, 2] > 0.999  # upright, resting on the table


def test_extra_bodies_are_inserted() -> None:
    frag = "<body name='glove' mocap='true' pos='0.3 0 0.3'><geom type='sphere' size='0.02' rgba='1 0 0 1' contype='0' conaffinity='0'/></body>"
    w = build_world(with_arm=False, extra_bodies=[frag])
    assert mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_BODY, "glove") >= 0


def test_depth_is_planar_metres_and_matches_intrinsics(scene_no_arm) -> None:
    w = build_world(with_arm=False, clutter=False)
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
    cup_top = np.array([CUP_NOMINAL[0], CUP_NOMINAL[1], CUP_HEIGHT])
    pcam = np.linalg.inv(cam.T_world_camera) @ np.append(cup_top, 1.0)
    uc, vc = cam.fx * pcam[0] / pcam[2] + cam.cx, cam.fy * pcam[1] / pcam[2] + cam.cy
    assert 0 <= uc < 640 and 0 <= vc < 480
    p = pw[int(round(vc)), int(round(uc))]
    assert np.linalg.norm(p[:2] - cup_top[:2]) < 0.01 and abs(p[2] - CUP_HEIGHT) < 0.005
    # A table pixel far from objects: bottom-centre of the image.
    table = pw[470, 320]
    assert abs(table[2]) < 0.003


def _press(s: SimWorld, role: str, force: float = 6.0, seconds: float = 0.3) -> None:
    body = mujoco.mj_name2id(s.model, mujoco.mjtObj.mjOBJ_BODY, f"{role}_body")
    s.data.xfrc_applied[body, :3] = [force, 0.0, 0.0]
    s.step(int(seconds / s.dt))
    s.data.xfrc_applied[body, :3] = 0.0
    s.step(int(0.3 / s.dt))


def _cup_under_spout(s: SimWorld) -> None:
    spout = s.site_pose("spout")[:3, 3]
    adr = s._cup_qadr
    s.data.qpos[adr : adr + 3] = [spout[0], spout[1], CUP_HEIGHT / 2 + 0.001]
    s.data.qpos[adr + 3 : adr + 7] = [1, 0, 0, 0]
    mujoco.mj_forward(s.model, s.data)


def test_keys_spring_back_and_lock_toggles() -> None:
    with SimWorld(build_world(with_arm=False, clutter=False)) as s:
        assert s.state.locked
        _press(s, "lock_key")
        assert s.state.keys["lock_key"].presses == 1
        assert not s.state.locked
        assert s.key_depth("lock_key") < 0.002  # spring returned it
        _press(s, "lock_key")
        assert s.state.keys["lock_key"].presses == 2 and s.state.locked
        _press(s, "lock_key", force=0.5)  # too weak to push the spring past the threshold
        assert s.state.keys["lock_key"].presses == 2


def test_water_flows_only_unlocked_and_pushed_into_cup() -> None:
    with SimWorld(build_world(with_arm=False, clutter=False)) as s:
        _cup_under_spout(s)
        s.step(100)
        _press(s, "push_key", seconds=1.0)  # locked: nothing
        assert s.state.water_in_cup == 0.0 and s.state.water_spilled == 0.0
        _press(s, "lock_key")
        assert not s.state.locked
        _press(s, "push_key", seconds=2.0)
        ml = s.state.water_in_cup * 1e6
        assert 40.0 < ml < 70.0, ml  # 30 ml/s for ~2 s
        assert s.state.water_spilled == 0.0
        # Cup moved away: the water goes on the table.
        adr = s._cup_qadr
        s.data.qpos[adr : adr + 2] = [0.45, -0.2]
        mujoco.mj_forward(s.model, s.data)
        _press(s, "push_key", seconds=1.0)
        assert s.state.water_spilled > 20e-6
        assert s.state.water_in_cup * 1e6 == pytest.approx(ml)


def test_microwave_door_latched_until_button() -> None:
    with SimWorld(build_world(with_arm=False, clutter=False)) as s:
        door = mujoco.mj_name2id(s.model, mujoco.mjtObj.mjOBJ_BODY, "microwave_door")
        s.data.xfrc_applied[door, :3] = [-5.0, 0.0, 0.0]  # pull while latched
        s.step(300)
        assert s.door_angle() < math.radians(2)
        s.data.xfrc_applied[door, :3] = 0.0
        _press(s, "microwave_button")
        assert not s.state.door_latched and s.door_angle() > math.radians(3)
