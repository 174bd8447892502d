"""The robot's own reading of an MJCF model (manualbot.mjcf) and its ray-cast rendering
(execute.world_model.ApplianceModel) against MuJoCo, the simulator that compiles the same file.

The test may use MuJoCo (the robot side may not): it is the reference. Depth is compared at the
pixels the robot renders (every second pixel of the camera), from a full-resolution MuJoCo
render; MuJoCo draws round geoms as facets, so a few percent of silhouette pixels and a
millimetre or two on curved surfaces differ, while flat surfaces agree exactly.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import manualbot.gl  # noqa: F401  (GL back end for MuJoCo's reference renders)
from manualbot.appliance_model import merge_appliance
from manualbot.errors import NotFound, TaskFormatError
from manualbot.execute.world_model import ApplianceModel
from manualbot.kinematics import matrix_to_quaternion
from manualbot.mjcf import MjcfModel
from manualbot.perception.meshes import box, write_mesh
from manualbot.robot.camera import CameraInfo
from manualbot.sim.scene import look_at
from manualbot.task_folder import ApplianceSpec, Placement, load_task

import mujoco


def _camera(target: tuple[float, float]) -> CameraInfo:
    return CameraInfo("kinect", 640, 480, 525.0, 525.0, 319.5, 239.5, look_at((0.0, -0.2, 1.25), (target[0], target[1], 0.1)))


def _mujoco_scene(app: ApplianceSpec, cam: CameraInfo) -> tuple[mujoco.MjModel, mujoco.MjData]:
    root = ET.Element("mujoco")
    compiler = ET.fromstring(app.model_xml).find("compiler")  # the model's own units and Euler order
    ET.SubElement(root, "compiler", {"autolimits": "true", **(compiler.attrib if compiler is not None else {})})
    ET.SubElement(root, "asset")
    wb = ET.SubElement(root, "worldbody")
    merge_appliance(root, app, (0.0, 0.0, 0.0))
    c = ET.SubElement(wb, "camera", name="robot_camera", fovy=f"{cam.fovy_deg:.9g}",
                      pos=" ".join(f"{v:.9g}" for v in cam.T_world_camera[:3, 3]))
    c.set("quat", " ".join(f"{v:.9g}" for v in matrix_to_quaternion(cam.T_world_camera[:3, :3] @ np.diag([1.0, -1.0, -1.0]))))
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    return model, mujoco.MjData(model)


def _pose_mujoco(model: mujoco.MjModel, data: mujoco.MjData, app: str, pose: tuple[float, float, float],
                 qpos: dict[str, float]) -> None:
    b = model.body(app).id
    model.body_pos[b] = (pose[0], pose[1], 0.0)
    model.body_quat[b] = (math.cos(pose[2] / 2), 0.0, 0.0, math.sin(pose[2] / 2))
    data.qpos[:] = model.qpos0
    for name, v in qpos.items():
        data.qpos[model.joint(f"{app}/{name}").qposadr[0]] = v
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)


def _mujoco_depth(model: mujoco.MjModel, data: mujoco.MjData, cam: CameraInfo) -> np.ndarray:
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 1
    with mujoco.Renderer(model, cam.height, cam.width) as r:
        r.enable_depth_rendering()
        r.update_scene(data, "robot_camera", scene_option=opt)
        d = r.render().astype(np.float64)
    d[d > 10.0] = 0.0
    return d[::2, ::2]


def _compare(ours: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    both = (ours > 0) & (ref > 0)
    either = (ours > 0) | (ref > 0)
    return float(both.sum() / max(1, either.sum())), float(np.median(np.abs(ours[both] - ref[both])))


@pytest.mark.parametrize("task", ["dispensing-water", "boiling-water", "brewing-coffee"])
def test_shipped_models_render_and_pose_as_mujoco_compiles_them(task: str) -> None:
    spec = load_task(task)
    rng = np.random.default_rng(3)
    for name, app in spec.appliances.items():
        cam = _camera(app.placement.xy)
        parts = {p: s for p, s in spec.parts.items() if s.appliance == name}
        ours = ApplianceModel(app, parts, cam)
        model, data = _mujoco_scene(app, cam)
        hinged = [p for p, s in parts.items() if s.hinge is not None and s.joint]
        for _ in range(2):
            pose = (app.placement.xy[0] + rng.uniform(-0.05, 0.05), app.placement.xy[1] + rng.uniform(-0.05, 0.05),
                    app.placement.yaw + rng.uniform(-0.3, 0.3))
            joints = {h: float(rng.uniform(*ours.joint_range(h))) for h in hinged}
            _pose_mujoco(model, data, name, pose, {parts[h].joint or "": v for h, v in joints.items()})
            agree, median = _compare(ours.render_depth(pose, joints), _mujoco_depth(model, data, cam))
            assert agree > 0.95 and median < 0.5e-3, (name, agree, median)
            for p, s in parts.items():
                sid = model.site(f"{name}/{s.site}").id
                T = ours.site_pose(p, pose, joints)
                np.testing.assert_allclose(T[:3, 3], data.site_xpos[sid], atol=1e-9)
                np.testing.assert_allclose(T[:3, :3], data.site_xmat[sid].reshape(3, 3), atol=1e-9)
        for h in hinged:  # a hinged part's render holds only that part, and the fixed body excludes it
            joints = {h: float(np.mean(ours.joint_range(h)))}
            whole, mine, fixed = (ours.render_depth(app_pose := (app.placement.xy[0], app.placement.xy[1], app.placement.yaw), joints),
                                  ours.render_depth(app_pose, joints, part=h),
                                  ours.render_depth(app_pose, joints, fixed_only=True))
            assert (mine > 0).sum() > 50 and not ((mine > 0) & (fixed > 0)).any()
            assert ((mine > 0) | (fixed > 0)).sum() <= (whole > 0).sum()


#: Every way of placing things that the reader follows, in one model (degrees on purpose).
_FEATURES = """<mujoco model="features">
  <compiler angle="degree" eulerseq="zyx"/>
  <default>
    <geom rgba="0.8 0.2 0.2 1"/>
    <default class="knob"><geom type="cylinder" size="0.02 0.01"/><joint type="hinge" axis="0 0 1"/></default>
  </default>
  <asset>
    <material name="dark" rgba="0.1 0.1 0.1 1"/>
    <mesh name="block" file="block.obj" scale="1 2 1"/>
    <mesh name="wedge" vertex="0 0 0  0.05 0 0  0 0.05 0  0 0 0.05" face="0 2 1  0 1 3  0 3 2  1 2 3"/>
  </asset>
  <worldbody>
    <body name="base" pos="0.8 0.1 0" euler="20 0 0">
      <geom name="slab" type="box" size="0.15 0.1 0.05" pos="0 0 0.05" material="dark"/>
      <geom name="bar" type="capsule" size="0.01" fromto="-0.1 -0.1 0.12 0.1 -0.05 0.2"/>
      <geom name="egg" type="ellipsoid" size="0.03 0.02 0.04" pos="0.1 0.05 0.14" xyaxes="0 1 0 -1 0 0"/>
      <geom name="hidden" type="box" size="0.3 0.3 0.3" rgba="1 1 1 0"/>
      <geom name="block" type="mesh" mesh="block" pos="-0.08 0.05 0.12" axisangle="0 0 1 30"/>
      <geom name="wedge" type="mesh" mesh="wedge" pos="0.0 -0.06 0.1"/>
      <frame pos="0 0 0.1" zaxis="0 1 1">
        <body name="knob" childclass="knob" pos="0.05 0 0.02">
          <joint name="turn" range="-90 90" ref="10"/>
          <geom name="knob_geom"/>
          <site name="pointer" pos="0.015 0 0.01" quat="0.9 0 0.1 0.2"/>
        </body>
      </frame>
      <body name="drawer" pos="-0.12 0 0.03">
        <joint name="pull" type="slide" axis="-1 0 0" range="0 0.1"/>
        <geom name="drawer_front" type="box" size="0.01 0.05 0.02"/>
        <site name="drawer_handle" pos="-0.012 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _features_model(tmp_path: Path) -> tuple[str, Path]:
    write_mesh(tmp_path / "block.obj", box((0.03, 0.02, 0.04)))
    (tmp_path / "features.xml").write_text(_FEATURES)
    return _FEATURES, tmp_path / "features.xml"


def test_every_placement_rule_matches_mujoco(tmp_path: Path) -> None:
    text, path = _features_model(tmp_path)
    ours = MjcfModel.read(text, tmp_path, "features.xml")
    assert "hidden" not in {g.name for g in ours.geoms}  # fully transparent: not drawn
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    for qpos in ({}, {"turn": math.radians(40.0), "pull": 0.07}):
        data.qpos[:] = model.qpos0
        for n, v in qpos.items():
            data.qpos[model.joint(n).qposadr[0]] = v
        mujoco.mj_kinematics(model, data)
        bodies = ours.body_poses(np.eye(4), qpos)
        for site in ("pointer", "drawer_handle"):
            T = ours.site_pose(site, bodies)
            np.testing.assert_allclose(T[:3, 3], data.site_xpos[model.site(site).id], atol=1e-9)
            np.testing.assert_allclose(T[:3, :3], data.site_xmat[model.site(site).id].reshape(3, 3), atol=1e-9)
        for g, T in zip(ours.geoms, ours.geom_poses(bodies)):
            if g.kind != "mesh":  # MuJoCo moves a mesh geom's frame to the mesh's centre of mass
                np.testing.assert_allclose(T[:3, 3], data.geom_xpos[model.geom(g.name).id], atol=1e-9)
                np.testing.assert_allclose(T[:3, :3], data.geom_xmat[model.geom(g.name).id].reshape(3, 3), atol=1e-9)
    # the meshes (and all else) by their depth, from a camera looking at the model
    app = ApplianceSpec("features", path, text, Placement((0.0, 0.0)), ("features",))
    cam = _camera((0.8, 0.1))
    robot_view = ApplianceModel(app, {}, cam)
    ref_model, ref_data = _mujoco_scene(app, cam)
    _pose_mujoco(ref_model, ref_data, "features", (0.0, 0.0, 0.0), {})
    agree, median = _compare(robot_view.render_depth((0.0, 0.0, 0.0), {}), _mujoco_depth(ref_model, ref_data, cam))
    assert agree > 0.95 and median < 0.5e-3, (agree, median)


@pytest.mark.parametrize("bad, says", [
    ('<geom type="plane" size="1 1 0.1"/>', "plane"),
    ('<joint type="ball"/>', "ball"),
    ('<freejoint/>', "free joint"),
    ('<geom type="box" size="0.1 0.1"/>', "size"),
    ('<geom type="box" size="0.1 0 0.1"/>', "not > 0"),
    ('<geom type="mesh" mesh="nothing"/>', "not declared"),
    ('<geom type="box" size="0.1 0.1 0.1" material="none"/>', "not declared"),
    ('<geom type="box" size="0.1 0.1 0.1" quat="1 0 0 0" euler="0 0 1"/>', "several orientations"),
    ('<geom type="box" size="0.1 0.1 0.1" class="missing"/>', "no such default class"),
    ('<geom type="capsule" size="0.1" fromto="0 0 0 0 0 0"/>', "zero-length"),
    ('<geom type="sphere" size="x"/>', "not a list of numbers"),
])
def test_what_it_cannot_draw_is_refused_by_name(bad: str, says: str) -> None:
    text = f'<mujoco><compiler angle="radian"/><worldbody><body name="b">{bad}</body></worldbody></mujoco>'
    with pytest.raises(TaskFormatError, match=says):
        MjcfModel.read(text, Path("."), "bad.xml")


def test_entities_are_refused() -> None:
    bomb = '<!DOCTYPE m [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;">]><mujoco><worldbody/></mujoco>'
    with pytest.raises(TaskFormatError, match="DTDs and entities"):
        MjcfModel.read(bomb, Path("."), "bomb.xml")


def test_unknown_names_are_not_found() -> None:
    m = MjcfModel.read('<mujoco><worldbody><body name="b"><geom size="0.1"/></body></worldbody></mujoco>', Path("."), "m")
    with pytest.raises(NotFound, match="no joint"):
        m.body_poses(np.eye(4), {"hinge": 1.0})
    with pytest.raises(NotFound, match="no site"):
        m.site_pose("tip", m.body_poses(np.eye(4)))


def test_a_task_folder_whose_model_the_robot_cannot_read_does_not_load(tmp_path: Path) -> None:
    import shutil

    folder = tmp_path / "task"
    shutil.copytree(load_task("dispensing-water").folder, folder)
    xml = folder / "thermos_pot.xml"
    xml.write_text(xml.read_text().replace('<body name="lock_key_body"', '<body name="ball"><joint type="ball"/>'
                                           '<geom size="0.01"/></body><body name="lock_key_body"', 1))
    with pytest.raises(TaskFormatError, match=r"thermos_pot\.xml.*ball joint"):
        load_task(folder)


def test_the_model_command_lists_the_model_and_writes_what_the_camera_sees(tmp_path: Path, capsys) -> None:
    import json

    import cv2

    from manualbot.cli import main

    xml = load_task("open-microwave-door").appliances["microwave_oven"].model_path
    out = tmp_path / "door.png"
    assert main(["model", str(xml), "--joint", "door_hinge=1.0", "--depth", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert {j["name"] for j in d["joints"]} == {"door_hinge", "microwave_button_slide"}
    assert "door_handle" in {s["name"] for s in d["sites"]} and "door_handle_bar" in d["depth"]["geoms_seen"]
    mm = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert mm.dtype == np.uint16 and mm.shape == (480, 640) and int((mm > 0).sum()) == d["depth"]["pixels_on_model"]
    assert main(["model", str(xml), "--joint", "hinge=1"]) == 1
    assert "no joint 'hinge'" in capsys.readouterr().err
