"""End to end: manual -> plan, demonstration -> DMPs, perception, IK, execution, verification."""

from __future__ import annotations

import json

import numpy as np
import pytest

import manualbot.sim  # noqa: F401  (picks the headless GL back end before mujoco loads)

pytest.importorskip("mujoco")
pytest.importorskip("spacy")

from manualbot import execute  # noqa: E402
from manualbot.sim import trials  # noqa: E402
from manualbot.cli import main  # noqa: E402
from manualbot.errors import InvalidInput  # noqa: E402


@pytest.fixture(scope="module")
def knowledge_no_demo():
    k = execute.learn("dispensing-water", seed=0, demonstration=False)
    assert k.ok, k.failure
    return k


def test_run_task_end_to_end_with_demonstration_writes_report(tmp_path) -> None:
    """The full chain with the synthetic demonstration: DMPs drive the reaches, report complete."""
    res = trials.run_task("dispensing-water", seed=3, out=tmp_path / "rep")
    assert res.success, (res.failure, {k: v.detail for k, v in res.checks.items()})
    stages = {s.name: s.status for s in res.stages}
    for name in ("instructions", "plan", "demonstration", "tracking", "segmentation", "learning", "perception", "execution", "verification"):
        assert stages.get(name) == "ok", (name, stages)
    assert any(s.motion.startswith("dmp:reach") for s in res.skills)
    assert any(s.motion.startswith("dmp:transport") for s in res.skills)
    # the perceived cup and the located parts are where the simulator put them (measured by the verifier)
    assert res.located["object:cup"] < 0.008
    assert max(v for k, v in res.located.items() if k.startswith("part:")) < 0.005
    rep = res.report_dir
    for f in ("plan.json", "library.json", "trajectory.csv", "trajectory.json", "joints_measured.csv", "summary.json",
              "strip.png", "run.mp4", "fig_joints.png", "fig_dmp_paths.png", "fig_perception.png", "fig_demo_segmentation.png"):
        assert (rep / f).is_file(), f
    summary = json.loads((rep / "summary.json").read_text())
    assert summary["success"] is True and set(summary["checks"]) >= {"cup_under_spout", "water_in_cup", "push_key_pressed"}
    assert summary["timings_s"]["execution"] > 0
    plan = json.loads((rep / "plan.json").read_text())
    assert [s["skill"] for s in plan["executed_steps"]][:2] == ["MovingToPos", "GraspingObject"]
    assert plan["executed_steps"][1]["inserted"] is True  # the pick-up the manual left out
    import cv2

    video = cv2.VideoCapture(str(rep / "run.mp4"))
    frames = int(video.get(cv2.CAP_PROP_FRAME_COUNT))
    ok, first = video.read()
    video.release()
    assert ok and first.shape == (240, 320, 3) and frames >= 6 * 20  # >= 20 s of the run at 6 fps
    from manualbot.robot.trajectory import JointTrajectory

    tr = JointTrajectory.from_csv(rep / "trajectory.csv")
    assert tr.q.shape[1] == 7 and tr.duration > 10


def test_execute_once_checks_the_result(knowledge_no_demo) -> None:
    res, _ = trials.execute_once(knowledge_no_demo, trials.trial_placements(knowledge_no_demo.task, 11), seed=11)
    assert res.success, res.failure
    c = res.checks
    assert c["cup_under_spout"].value < 0.01 and c["water_in_cup"].value > 100
    assert res.appliance["states"]["locked"] is False and res.appliance["keys"]["push_key"]["presses"] == 1


def test_bad_inputs_stop_with_a_reason(knowledge_no_demo) -> None:
    import dataclasses

    k0 = knowledge_no_demo
    # a manual without any usable action
    res = trials.run_task("dispensing-water", manual="The pot keeps water hot for hours.", demonstration=False)
    assert not res.success and "no usable action" in res.failure
    # a cup the camera cannot see (in the table's far corner, out of view)
    res, _ = trials.execute_once(k0, {"cup": (1.22, -0.90, 0.0)}, seed=1)
    assert not res.success and "not visible" in res.failure
    # a cup the camera sees at the edge of its view, beyond the arm's reach
    res, _ = trials.execute_once(k0, {"cup": (1.15, -0.85, 0.0)}, seed=1)
    assert not res.success and "unreachable" in res.failure.lower() and "(1.15" in res.failure
    # a cup of another colour is not taken for the cup
    other = dataclasses.replace(k0.object_models["cup"], rgb=np.array([255.0, 0.0, 255.0]))
    k = execute.Knowledge(**{**k0.__dict__, "object_models": {"cup": other}})
    res, _ = trials.execute_once(k, trials.trial_placements(k0.task, 1), seed=1)
    assert not res.success and "not visible" in res.failure
    # a cup too close to the arm's base to be grasped
    res, _ = trials.execute_once(k0, {"cup": (0.40, -0.20, 0.0)}, seed=1)
    assert not res.success and "unreachable" in res.failure.lower()
    assert "perception" in {s.name for s in res.stages}
    # a cup pose off the table
    res, _ = trials.execute_once(k0, {"cup": (5.0, 0.0, 0.0)}, seed=1)
    assert not res.success and "off the table" in res.failure
    with pytest.raises(InvalidInput, match="neither a task folder nor a shipped task"):
        trials.run_task("make-coffee")


def test_cli_run_and_eval(tmp_path, capsys) -> None:
    rc = main(["run", "dispensing-water", "--seed", "5", "--no-demonstration", "--quiet", "--out", str(tmp_path / "r")])
    out = capsys.readouterr().out
    assert rc == 0 and "SUCCESS" in out and (tmp_path / "r" / "summary.json").is_file()
    rc = main(["eval", "dispensing-water", "--trials", "3", "--seed", "7", "--jobs", "1", "--no-demonstration", "--json"])
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["trials"] == 3 and d["successes"] == 3 and d["success_rate"] == 1.0 and d["failures"] == []
    assert rc == 0 and d["timings_s"]["trial_median"] > 0


def test_microwave_door_opened() -> None:
    """Thesis Exp. 3, 'Push the button and open the door': the button unlatches the door, the
    hand grasps the handle and follows the hinge's arc; success = door opened >= 80 deg."""
    res = trials.run_task("open-microwave-door", seed=1, demonstration=False)
    assert res.success, res.failure
    assert res.checks["button_pressed"].ok and res.checks["door_opened"].value >= 80.0
    assert [s.skill for s in res.skills if s.skill in ("PressingButton", "GraspingObject", "RotatingObject", "ReleasingObject")] == [
        "PressingButton", "GraspingObject", "RotatingObject", "ReleasingObject"]


def test_cooking_food_plan_runs_as_far_as_the_scene_goes() -> None:
    """Text 2's whole plan: the door is opened, then the run stops at the food the scene lacks,
    naming what the scene has."""
    res = trials.run_task("cooking-food", seed=2, demonstration=False)
    assert not res.success and "'food' matches no part or object" in res.failure and "executed 6 of" in res.failure
    assert "part door_button" in res.failure and res.checks["door_opened"].ok


def test_eval_on_a_local_ray_cluster() -> None:
    """`manualbot eval --ray local`: the trial chunks run as Ray tasks on a local cluster that the
    evaluation starts itself, with the same results as in-process trials."""
    pytest.importorskip("ray", reason="ray is not installed (pip install 'manualbot[distributed]')")
    on_ray = trials.evaluate("dispensing-water", trials=2, seed=5, jobs=2, demonstration=False, ray_address="local")
    local = trials.evaluate("dispensing-water", trials=2, seed=5, jobs=1, demonstration=False)
    assert on_ray.trials == 2 and on_ray.successes == local.successes == 2


def test_perception_recognises_the_cup_and_its_pose(knowledge_no_demo) -> None:
    """The robot's object perception is `recognize()` against the run's object database: the
    cup's full pose (T_world_cup) comes from recognition, look-alike cups of other colours are left."""
    from manualbot.execute.perceive import locate_object
    from manualbot.sim.backend import SimBackend
    from manualbot.sim.runtime import SimWorld
    from manualbot.sim.scene import build_world

    model = knowledge_no_demo.object_models["cup"]
    cup = knowledge_no_demo.task.objects["cup"]
    assert len(model.db) > 10 and model.db.objects == ["cup"]
    for seed in (2, 4):
        w = build_world(knowledge_no_demo.task, trials.trial_placements(knowledge_no_demo.task, seed), with_arm=True, clutter=True, seed=seed)
        with SimWorld(w) as s:
            s.step(50)
            rgb, depth, cam = SimBackend(s, seed=seed).capture()  # Kinect-like noise
            truth = s.object_pose("cup")
        det = locate_object(rgb, depth, cam, model)
        R = det.pose[:3, :3]
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-6)
        assert np.linalg.norm(det.position - truth[:3, 3]) < 0.006
        assert np.degrees(np.arccos(min(1.0, R[2, 2]))) < 8.0  # standing upright
        assert abs(det.top_z - cup.height) < 0.006
        assert det.candidates >= 2  # the look-alike cups were recognised as cups too, and left for their colour


def test_a_shorter_look_alike_is_not_taken_for_the_object_sunk_into_the_table(monkeypatch) -> None:
    """A tall white bottle's model fits the (shorter) white cup with its base below the table:
    that is no sighting of the bottle. The survey of the first frame logs the bottle as unseen and
    keeps the cup's and the pod's sightings."""
    import dataclasses

    from manualbot.errors import ExecutionError
    from manualbot.execute import perceive
    from manualbot.execute import skills as sk
    from manualbot.execute.grounding import Grounder
    from manualbot.execute.registry import Environment
    from manualbot.execute.world_model import Frame, SceneModel
    from manualbot.sim.backend import SimBackend
    from manualbot.sim.runtime import SimWorld
    from manualbot.sim.scene import build_world
    from manualbot.task_folder import ShapeSpec, load_task

    task = load_task("brewing-coffee")
    cup = task.objects["cup"]
    tall = dataclasses.replace(cup, name="bottle", shape=ShapeSpec("cylinder", radius=cup.radius, height=cup.height + 0.04))
    models = {n: perceive.object_database(o) for n, o in {**task.objects, "bottle": tall}.items()}
    w = build_world(task, trials.trial_placements(task, 2), with_arm=True, clutter=True, seed=2)
    with SimWorld(w) as s:
        s.step(50)
        robot = SimBackend(s, seed=2)
        rgb, depth, cam = robot.capture()
        truth = {n: s.object_pose(n)[:3, 3] for n in task.objects}
        with pytest.raises(ExecutionError, match="none of its size standing on the table"):
            perceive.locate_object(rgb, depth, cam, models["bottle"])
        with monkeypatch.context() as m:
            m.setattr(perceive, "SINK_TOLERANCE", 1.0)  # without the rule the cup passes for the bottle
            sunk = perceive.locate_object(rgb, depth, cam, models["bottle"])
            assert np.linalg.norm(sunk.position[:2] - truth["cup"][:2]) < 0.01 and sunk.pose[2, 3] < -0.02
        scene = SceneModel(task, cam)
        try:
            env = Environment(task, sk.SkillContext(robot, None), scene, models, Grounder(task))  # type: ignore[arg-type]
            env.survey(Frame(rgb, depth, cam))
        finally:
            scene.close()
    assert set(env.detections) == {"cup", "pod"}
    assert all(np.linalg.norm(env.detections[n].position - truth[n]) < 0.006 for n in truth)
    assert any(e.get("object") == "bottle" and "not visible" in str(e.get("survey")) for e in env.perception_log)


def test_appliances_are_located_from_their_models_when_moved() -> None:
    """The robot finds a displaced and turned appliance by ICP of its model, and its parts with
    it; a door's angle comes from the depth image."""
    from manualbot.execute.world_model import Frame, SceneModel
    from manualbot.sim.backend import SimBackend
    from manualbot.sim.runtime import SimWorld
    from manualbot.sim.scene import build_world
    from manualbot.task_folder import load_task

    spec = load_task("open-microwave-door")
    w = build_world(spec, {"microwave_oven": (1.01, 0.09, 0.12)}, with_arm=True, clutter=True, seed=3)
    with SimWorld(w) as s:
        s.state.states["door_latched"] = False  # the latch pops the door ajar
        s.step(1000)
        rgb, depth, cam = SimBackend(s, seed=3).capture()
        scene = SceneModel(spec, cam)
        try:
            got = scene.locate(Frame(rgb, depth, cam))["microwave_oven"]
            assert np.hypot(got.pose[0] - 1.01, got.pose[1] - 0.09) < 0.005 and abs(got.pose[2] - 0.12) < np.radians(1.5)
            assert abs(got.joints["door"] - s.joint_position("door")) < np.radians(3)
            for part in spec.parts:
                assert np.linalg.norm(scene.part_pose(part)[:3, 3] - s.part_pose(part)[:3, 3]) < 0.006, part
        finally:
            scene.close()


@pytest.mark.parametrize("deg", [0.0, 30.0, 65.0])
def test_a_lid_is_read_at_its_angle_even_edge_on(deg: float) -> None:
    """The kettle's lid is read at its angle from the depth image, shut, half open and lifted to
    65 deg (nearly edge-on to the camera, the body's top seen where it lay), with the hand still
    on the knob."""
    import mujoco

    from manualbot.execute.world_model import Frame, SceneModel
    from manualbot.sim.backend import SimBackend
    from manualbot.sim.runtime import SimWorld
    from manualbot.sim.scene import build_world
    from manualbot.sim.trials import trial_placements
    from manualbot.task_folder import load_task

    from manualbot.execute import skills as sk
    from manualbot.sim.ik import make_ik

    spec = load_task("boiling-water")
    w = build_world(spec, trial_placements(spec, 9), with_arm=True, clutter=True, seed=9)
    with SimWorld(w) as s:
        s.data.qpos[s.model.joint("kettle/lid_hinge").qposadr[0]] = np.radians(deg)
        mujoco.mj_forward(s.model, s.data)
        # the hand holds the knob, turned with the lid (as the lift leaves it when the lid is looked at)
        knob = s.part_pose("lid")[:3, 3]
        R = sk.side_rotation(float(np.arctan2(s.part_pose("lid")[1, 0], s.part_pose("lid")[0, 0])))
        c, si = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        roll = R @ np.array([[c, -si, 0.0], [si, c, 0.0], [0.0, 0.0, 1.0]])  # about the approach (the hinge axis)
        T = sk.pose(roll, knob)
        ik = make_ik(w)
        s.data.qpos[s.arm_qadr] = ik.solve_pose(T, np.asarray(w.arm_home, float))
        mujoco.mj_forward(s.model, s.data)
        rgb, depth, cam = SimBackend(s, seed=9).capture()
        scene = SceneModel(spec, cam)
        try:
            got = scene.locate(Frame(rgb, depth, cam))["kettle"]
            assert abs(np.degrees(got.joints["lid"]) - deg) < 4.0
        finally:
            scene.close()
