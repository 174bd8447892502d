"""A task nobody wrote code for: a new appliance folder, written here, runs end to end.

The folder is the README's worked example: a bread bin with a hinged lid and a Start button, a
tray mat beside it, a three-sentence manual. Nothing in manualbot knows it; the test writes it
into a temporary directory and runs it — manual, demonstration, perception, execution,
verification — with no code change.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import manualbot.sim  # noqa: F401  (picks the headless GL back end before mujoco loads)

pytest.importorskip("mujoco")
pytest.importorskip("spacy")

from manualbot import execute  # noqa: E402
from manualbot.sim import trials  # noqa: E402
from manualbot.errors import ExecutionError, TaskFormatError  # noqa: E402
from manualbot.task_folder import load_task  # noqa: E402

BIN_MJCF = """<mujoco model="bread_bin">
  <compiler angle="radian"/>
  <asset>
    <material name="shell" rgba="0.85 0.83 0.75 1"/>
    <material name="dark" rgba="0.15 0.15 0.15 1"/>
    <material name="mat" rgba="0.3 0.6 0.3 1"/>
  </asset>
  <worldbody>
    <body name="bin">
      <geom name="base" type="box" size="0.10 0.12 0.06" pos="0 0 0.06" material="shell"/>
      <body name="start_body" pos="-0.106 0.07 0.045">
        <joint name="start_slide" type="slide" axis="1 0 0" range="0 0.008" stiffness="250" damping="4" armature="0.01"/>
        <geom name="start_geom" type="box" size="0.006 0.014 0.01" material="dark" mass="0.01"/>
        <site name="start_face" pos="-0.006 0 0" size="0.004"/>
      </body>
      <body name="lid" pos="0.10 0 0.12">
        <joint name="lid_hinge" type="hinge" axis="0 1 0" range="0 1.6" damping="0.2" armature="0.005" frictionloss="2" solimpfriction="0.99 0.999 0.001" solreffriction="0.004 1"/>
        <geom name="lid_panel" type="box" size="0.10 0.12 0.008" pos="-0.10 0 0.008" material="shell" mass="0.15"/>
        <geom name="lid_bar" type="capsule" size="0.008 0.03" pos="-0.245 0 -0.01" material="dark"/>
        <geom name="lid_post" type="box" size="0.0225 0.005 0.004" pos="-0.2225 0 0.012" material="dark"/>
        <site name="lid_handle" pos="-0.245 0 -0.01" size="0.004"/>
      </body>
      <site name="lid_axis" pos="0.10 0 0.12" size="0.004"/>
      <geom name="tray_mat" type="box" size="0.06 0.06 0.0005" pos="-0.02 0.26 0.0005" material="mat" contype="0" conaffinity="0"/>
      <site name="tray" pos="-0.02 0.26 0" size="0.004"/>
    </body>
  </worldbody>
  <contact>
    <exclude body1="bin" body2="start_body"/>
    <exclude body1="bin" body2="lid"/>
  </contact>
</mujoco>
"""

MANUAL = """# Bread bin: keeping bread fresh

1. Open the lid.
2. Put the cup on the tray.
3. Press the Start button.
"""


def task_json() -> dict:
    return {
        "format": "manualbot.task/1",
        "name": "bread-bin",
        "description": "A bread bin nobody wrote code for: open the lid, put the cup on the tray, press Start.",
        "manual": "manual.txt",
        "appliances": {"bread_bin": {"model": "bread_bin.xml", "xy": [0.80, -0.25], "yaw_deg": 0, "words": ["bin", "bread bin"]}},
        "parts": {
            "start": {"kind": "button", "site": "start_face", "joint": "start_slide", "words": ["start button", "start"],
                      "press": {"axis": [1, 0, 0], "depth_m": 0.01, "hold_s": 0.3}},
            "lid": {"kind": "lid", "site": "lid_handle", "joint": "lid_hinge", "words": ["lid", "cover"],
                    "grasp": {"approach": "front", "radius_m": 0.008},
                    "hinge": {"site": "lid_axis", "axis": [0, 1, 0], "open_deg": 30}},
            "tray": {"kind": "area", "site": "tray", "words": ["tray", "mat"]},
        },
        "objects": {"cup": {"shape": {"type": "cylinder", "radius_m": 0.035, "height_m": 0.09}, "rgba": [0.92, 0.92, 0.95, 1],
                            "words": ["cup", "mug"], "pose": [0.70, 0.20, 0], "random": {"xy_m": 0.04, "yaw_deg": 180},
                            "grasp": {"approach": "top", "radius_m": 0.035, "height_m": 0.055}}},
        "behaviour": {"states": {"running": False}, "on_press": [{"part": "start", "set": {"running": True}}]},
        "checks": {
            "lid_open": {"type": "joint_angle", "part": "lid", "min_deg": 25},
            "cup_on_tray": {"type": "inside", "object": "cup", "part": "tray", "margin_m": 0.03},
            "started": {"type": "state", "state": "running", "equals": True},
        },
        "demonstration": [{"do": "open", "part": "lid", "angle_deg": 30}, {"do": "pick", "object": "cup"},
                          {"do": "place", "object": "cup", "at": "tray"}, {"do": "press", "part": "start"}],
        "scene": {"camera": {"eye": [0.45, -0.05, 1.25], "target": [0.80, -0.05, 0.0]},
                  "clutter_regions": [[[0.96, 1.20], [0.20, 0.60]]]},
    }


def write_folder(root: Path, task: dict | None = None, model: str = BIN_MJCF, manual: str = MANUAL) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "task.json").write_text(json.dumps(task or task_json(), indent=2))
    (root / "bread_bin.xml").write_text(model)
    (root / "manual.txt").write_text(manual)
    return root


def test_a_new_task_folder_runs_end_to_end(tmp_path) -> None:
    """The demonstration is recorded (rendered by the world-side demonstrator, saved as a
    recording folder) and the robot learns from the recording alone."""
    from manualbot.sim.demonstrator import render_demo

    folder = write_folder(tmp_path / "bread-bin")
    render_demo(str(folder), seed=2).save(tmp_path / "recording")
    res = trials.run_task(str(folder), seed=2, recording=tmp_path / "recording")
    assert res.success, (res.failure, {k: c.detail for k, c in res.checks.items()})
    stages = {s.name: s.status for s in res.stages}
    assert "demonstration" not in stages  # nothing rendered: the recording was given
    assert all(stages[n] == "ok" for n in ("tracking", "segmentation", "learning", "perception", "execution"))
    assert any(s.motion.startswith("dmp:") for s in res.skills)
    assert max(v for k, v in res.located.items() if k.startswith("part:")) < 0.006


def test_a_new_task_without_demonstration_and_its_cli(tmp_path, capsys) -> None:
    from manualbot.cli import main

    folder = write_folder(tmp_path / "bread-bin")
    assert main(["tasks", "--check", str(folder)]) == 0
    assert "lid (lid)" in capsys.readouterr().out
    rc = main(["run", str(folder), "--seed", "4", "--no-demonstration", "--quiet", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0 and summary["success"] and set(summary["checks"]) == {"lid_open", "cup_on_tray", "started"}


def test_bad_task_folders_name_the_file_and_the_field(tmp_path) -> None:
    def broken(name: str, edit=None, model: str = BIN_MJCF) -> Path:
        t = task_json()
        if edit is not None:
            edit(t)
        return write_folder(tmp_path / name, t, model)

    with pytest.raises(TaskFormatError, match=r"task.json: appliances.bread_bin.model: 'missing.xml' does not exist"):
        load_task(broken("missing-model", lambda t: t["appliances"]["bread_bin"].update(model="missing.xml")))
    with pytest.raises(TaskFormatError, match=r"parts.lid.site: no site 'nowhere' in bread_bin.xml"):
        load_task(broken("unnamed-part", lambda t: t["parts"]["lid"].update(site="nowhere")))
    with pytest.raises(TaskFormatError, match=r"checks.started.type: unknown predicate 'is_warm'"):
        load_task(broken("bad-predicate", lambda t: t["checks"]["started"].update(type="is_warm")))
    with pytest.raises(TaskFormatError, match=r"parts.start.kind: unknown kind"):
        load_task(broken("bad-kind", lambda t: t["parts"]["start"].update(kind="gizmo")))
    with pytest.raises(TaskFormatError, match=r"lies outside the task folder"):
        load_task(broken("escape", lambda t: t.update(manual="../../etc/passwd")))
    with pytest.raises(TaskFormatError, match=r"<include> is not allowed"):
        load_task(broken("include", model=BIN_MJCF.replace("<worldbody>", "<include file='x.xml'/><worldbody>")))
    with pytest.raises(TaskFormatError, match=r"angle=\\?\"radian"):
        load_task(broken("degrees", model=BIN_MJCF.replace('  <compiler angle="radian"/>\n', "")))
    with pytest.raises(TaskFormatError, match=r"not valid JSON"):
        (tmp_path / "garbage").mkdir()
        (tmp_path / "garbage" / "task.json").write_text("{not json")
        load_task(tmp_path / "garbage")


def test_a_manual_whose_objects_cannot_be_grounded_stops_with_the_candidates(tmp_path) -> None:
    folder = write_folder(tmp_path / "bread-bin", manual="1. Open the lid.\n2. Press the toaster lever.\n")
    out = tmp_path / "report"
    res = trials.run_task(str(folder), seed=1, demonstration=False, out=out)
    assert not res.success
    assert "'toaster lever' matches no part or object" in res.failure and "part start" in res.failure
    assert json.loads((out / "summary.json").read_text())["success"] is False


def test_grounding_is_scored_and_refuses_ambiguity() -> None:
    from manualbot.execute.grounding import Grounder

    g = Grounder(load_task("dispensing-water"))
    assert g.ground("Lock/Unlock key").name == "lock_key" and g.ground("the Push key").name == "push_key"
    assert g.ground("cups").name == "cup"
    with pytest.raises(ExecutionError, match="ambiguous: it matches part lock_key .* and part push_key"):
        g.ground("key")
    with pytest.raises(ExecutionError, match="matches no part or object"):
        g.ground("K-Cup")
    assert g.is_appliance("pot") and not g.is_appliance("spout")


def test_the_robot_side_never_reaches_the_simulator(tmp_path) -> None:
    """The executor gets a backend that offers what a real robot offers, nothing more; while it
    runs, every accessor of the simulator's truth raises. The robot-side modules do not import
    the simulator's state, the verifier or the demonstrator."""
    import ast

    import manualbot.execute as ex_pkg
    from manualbot.execute import skills as sk
    from manualbot.execute.grounding import Grounder
    from manualbot.execute.registry import Environment, run_steps
    from manualbot.execute.world_model import SceneModel
    from manualbot.robot.backend import RobotBackend
    from manualbot.sim.backend import SimBackend
    from manualbot.sim.ik import make_ik
    from manualbot.sim.runtime import SimWorld
    from manualbot.sim.scene import build_world

    pkg = Path(ex_pkg.__file__).parent
    # the robot side and what it shares with the world side import nothing of the simulator
    robot_side = [f for d in ("execute", "tracking", "robot") for f in sorted((pkg.parent / d).glob("*.py"))]
    robot_side += [pkg.parent / n for n in ("appliance_model.py", "task_folder.py", "mjcf.py", "model_render.py", "commands/model.py")]
    for f in robot_side:
        tree = ast.parse(f.read_text())
        mods = {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | {
            a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        simulator = {m for m in mods if m in ("mujoco", "manualbot.gl", "manualbot.sim") or m.startswith(("manualbot.sim.", "mujoco."))}
        assert not simulator, (f.name, simulator)

    class RealRobot(RobotBackend):
        """Forwards exactly the RobotBackend methods; no way to the simulator behind it."""

        def __init__(self, inner: SimBackend) -> None:
            self._call = {n: getattr(inner, n) for n in ("joint_positions", "tcp_pose", "follow", "set_gripper",
                                                         "gripper_opening", "wait", "capture")}
            self._time = lambda: inner.time  # noqa: E731
            self.joint_names = inner.joint_names
            self.T_world_base = inner.T_world_base.copy()

        def joint_positions(self): return self._call["joint_positions"]()  # noqa: E704
        def tcp_pose(self): return self._call["tcp_pose"]()  # noqa: E704
        def follow(self, traj, settle=0.3): return self._call["follow"](traj, settle)  # noqa: E704
        def set_gripper(self, opening, timeout=1.0): return self._call["set_gripper"](opening, timeout)  # noqa: E704
        def gripper_opening(self): return self._call["gripper_opening"]()  # noqa: E704
        def wait(self, seconds): return self._call["wait"](seconds)  # noqa: E704
        def capture(self): return self._call["capture"]()  # noqa: E704

        @property
        def time(self): return self._time()  # noqa: E704

    k = execute.learn("dispensing-water", seed=0, demonstration=False)
    spec = k.task
    # the appliances at their nominal placement: min-jerk motions (no demonstration) go straight
    # and do not avoid a displaced appliance (seed 5 moves the pot 9 cm towards the cup's path)
    layout = trials.trial_placements(spec, 5) | {n: (a.placement.xy[0], a.placement.xy[1], a.placement.yaw)
                                                 for n, a in spec.appliances.items()}
    world = build_world(spec, layout, with_arm=True, clutter=True, seed=5)
    sim = SimWorld(world)
    inner = SimBackend(sim, log_every=0, seed=5)
    ik = make_ik(world)
    sim.step(50)
    truth = ("part_pose", "object_pose", "joint_position")
    saved = {n: getattr(SimWorld, n) for n in truth}

    def forbidden(*_a, **_k):
        raise AssertionError("the robot side read the simulator's truth")

    try:
        for n in truth:
            setattr(SimWorld, n, forbidden)
        robot = RealRobot(inner)
        ctx = sk.SkillContext(robot, ik, sk.MinJerkMotion())
        _, _, cam = robot.capture()
        env = Environment(spec, ctx, SceneModel(spec, cam), k.object_models, Grounder(spec))
        run_steps(k.steps, env)
        env.scene.close()
    finally:
        for n, f in saved.items():
            setattr(SimWorld, n, f)
    from manualbot.sim.verify import verify

    checks = verify(sim)
    sim.close()
    assert all(c.ok for c in checks.values()), {n: c.detail for n, c in checks.items()}
    assert np.isfinite(checks["water_in_cup"].value)
