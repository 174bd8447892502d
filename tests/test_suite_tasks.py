"""The task suite: the kettle, the bottle warmer and the coffee brewer task folders.

Each folder loads, its manual plans into the suite skills with every target grounded (or
skipped for the folder's stated reason), its declared behaviour runs in the world (pouring into
a lid-covered opening, a latch and a timer), bad new fields name the file and the field, and —
marked ``suite`` — each task runs end to end from its manual and a rendered demonstration.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import manualbot.sim  # noqa: F401  (picks the headless GL back end before mujoco loads)

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("spacy")

from manualbot.errors import TaskFormatError  # noqa: E402
from manualbot.execute.grounding import Grounder  # noqa: E402
from manualbot.execute.suite_skills import skip_reason  # noqa: E402
from manualbot.instructions import Extractor  # noqa: E402
from manualbot.plan import plan  # noqa: E402
from manualbot.sim.runtime import SimWorld  # noqa: E402
from manualbot.sim.scene import build_world  # noqa: E402
from manualbot.task_folder import load_task, shipped_tasks_folder, task_names  # noqa: E402

SUITE = {
    "boiling-water": ["LiftingPart", "PouringObject", "FollowingTrajectory", "LiftingPart", "PressingAndHolding"],
    "warming-a-bottle": ["InsertingObject", "PressingAndHolding"],
    "brewing-coffee": ["FollowingTrajectory", "LiftingPart", "InsertingObject", "LiftingPart", "PressingButton"],
}


@pytest.fixture(scope="module")
def ex() -> Extractor:
    return Extractor()


@pytest.mark.parametrize("name", sorted(SUITE))
def test_each_suite_task_loads_plans_and_grounds(name: str, ex: Extractor) -> None:
    assert name in task_names()
    task = load_task(name)
    g = Grounder(task)
    sp = plan(ex.extract(task.manual), kind_of=g.kind_of)
    main = [s.name for s in sp.skills if s.name not in ("MovingToPos", "GraspingObject", "ReleasingObject")
            and skip_reason(s, task) is None]
    assert main == SUITE[name]
    for s in sp.skills:
        if skip_reason(s, task) is None:
            g.ground(s.target)  # raises when a target names nothing (or two things) of the folder
            if s.destination:
                g.ground(s.destination)
    assert sp.constraints, "every suite manual carries a warning kept as a constraint"
    assert all(u.action == "fill" for u in sp.unmapped)  # the brewer's conditional refill names no vessel


def test_the_coffee_brewer_keeps_the_foil_lid_warning_and_skips_the_cord(ex: Extractor) -> None:
    task = load_task("brewing-coffee")
    sp = plan(ex.extract(task.manual), kind_of=Grounder(task).kind_of)
    assert [(c.action, " ".join(c.object)) for c in sp.constraints] == [("remove", "foil lid"), ("puncture", "foil lid")]
    plug = [s for s in sp.skills if s.target == "plug"]
    assert plug and all(skip_reason(s, task) for s in plug)


def test_a_tilted_jug_pours_into_the_kettle_only_through_the_open_lid() -> None:
    task = load_task("boiling-water")
    world = build_world(task, with_arm=False, clutter=False)
    inlet = world.site_id(world.part_site("inlet"))
    jug_q = int(world.model.joint("jug/free").qposadr[0])
    lid_q = int(world.model.jnt_qposadr[world.joint_id(world.part_joint("lid"))])
    jug = task.objects["jug"]

    def pour(lid_angle: float) -> SimWorld:
        sim = SimWorld(world)
        mujoco.mj_forward(sim.model, sim.data)
        opening = sim.data.site_xpos[inlet].copy()
        tilt = math.radians(80)
        # the jug held tipped about the x axis, its lip over the opening (kinematically: mocap-free)
        R = np.array([[1, 0, 0], [0, math.cos(tilt), -math.sin(tilt)], [0, math.sin(tilt), math.cos(tilt)]])
        axis = R[:, 2]
        down = np.array([0.0, 0.0, -1.0]) + axis[2] * axis
        lip_from_centre = 0.5 * jug.height * axis + jug.radius * down / np.linalg.norm(down)
        centre = opening + np.array([0.0, 0.0, 0.06]) - lip_from_centre
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, R.ravel())
        for _ in range(300):  # 0.6 s, the jug held in place each step
            sim.data.qpos[jug_q:jug_q + 3], sim.data.qpos[jug_q + 3:jug_q + 7] = centre, q
            sim.data.qvel[:] = 0.0
            sim.data.qpos[lid_q] = lid_angle
            sim.step(1)
        return sim

    open_ = pour(math.radians(55))
    poured = open_.state.liquid_ml["inlet"]
    assert poured > 50 and open_.state.liquid_ml["jug"] == pytest.approx(jug.initial_ml - poured - open_.state.spilled_ml)
    shut = pour(0.0)
    assert shut.state.liquid_ml["inlet"] == 0.0 and shut.state.spilled_ml > 50  # it ran off the closed lid


def test_the_warmer_switch_latches_and_pops_after_its_timer() -> None:
    task = load_task("warming-a-bottle")
    world = build_world(task, with_arm=False, clutter=False)
    sim = SimWorld(world)
    q = int(world.model.jnt_qposadr[world.joint_id(world.part_joint("switch"))])
    for _ in range(100):  # pushed down and held 0.2 s
        sim.data.qpos[q] = 0.036
        sim.data.qvel[:] = 0.0
        sim.step(1)
    assert sim.state.states["warming"] and sim.state.keys["switch"].presses == 1
    sim.step(250)  # let go: the latch holds it down
    assert sim.joint_position("switch") > 0.025 and sim.state.states["warming"]
    waited = sim.run_out_timers()
    assert 1.0 < waited < 4.0 and sim.state.states["warm"] and not sim.state.states["warming"]
    sim.step(500)
    assert sim.joint_position("switch") < 0.005  # popped back up


def test_a_latch_with_a_catch_holds_the_door_again_once_it_is_pushed_shut(tmp_path: Path) -> None:
    """A latch's ``catch_deg``: released, the door pops open and is not caught while it has not
    left the catch zone; pushed back within the catch it is held shut again (the state turns true)."""
    folder, d = _copy(tmp_path, "open-microwave-door")
    d["behaviour"]["latches"][0]["catch_deg"] = 3
    task = load_task(_write(folder, d))
    assert task.behaviour.latches[0].catch_deg == 3.0
    world = build_world(task, with_arm=False, clutter=False)
    sim = SimWorld(world)
    sim.step(10)
    assert sim.state.states["door_latched"]  # shut and caught from the start
    sim.state.states["door_latched"] = False  # the button releases it
    sim.step(1)
    assert not sim.state.states["door_latched"]  # still within the catch, but it has not left it yet
    sim.step(500)
    assert sim.joint_position("door") > math.radians(5) and not sim.state.states["door_latched"]
    q = int(world.model.jnt_qposadr[world.joint_id(world.part_joint("door"))])
    sim.data.qpos[q] = math.radians(2.0)  # pushed shut
    sim.data.qvel[:] = 0.0
    sim.step(200)
    assert sim.state.states["door_latched"] and abs(sim.joint_position("door")) < math.radians(1)
    d["behaviour"]["latches"][0]["catch_deg"] = 90
    with pytest.raises(TaskFormatError, match=r"behaviour.latches\[0\]"):
        load_task(_write(folder, d))


def test_a_demonstrated_place_without_a_part_sets_the_object_back(tmp_path: Path) -> None:
    """``{"do": "place", "object": "jug"}`` with no ``at``: the demonstrator sets it back where it
    was picked up (the loader accepts it; insert and pour still need ``at``)."""
    folder, d = _copy(tmp_path, "boiling-water")
    d["demonstration"][3] = {"do": "place", "object": "jug"}
    task = load_task(_write(folder, d))
    assert task.demonstration[3].do == "place" and task.demonstration[3].at is None
    from manualbot.sim.demonstrator import demo_truth

    _, truth = demo_truth(task, seed=1)
    fingers = 0.5 * (truth.T + truth.I)  # the finger tips' midpoint, per frame
    grasps = [s for s in truth.segments if s["label"] == "grasp"]
    releases = [s for s in truth.segments if s["label"] == "release"]
    picked = fingers[grasps[1]["end"]]  # the jug's pick (the lid's handle was grasped first)
    set_back = fingers[releases[1]["start"]]  # the jug let go of
    assert np.linalg.norm(set_back[:2] - picked[:2]) < 0.01
    d["demonstration"][2].pop("at")
    with pytest.raises(TaskFormatError, match=r"demonstration\[2\]"):
        load_task(_write(folder, d))
    d["demonstration"] = [{"do": "place", "object": "jug"}]
    with pytest.raises(TaskFormatError, match=r"demonstration\[0\].at: a place without 'at' .* no earlier step picks it"):
        load_task(_write(folder, d))


def _copy(tmp_path: Path, name: str) -> tuple[Path, dict]:
    dst = tmp_path / name
    shutil.copytree(shipped_tasks_folder() / name, dst)
    return dst, json.loads((dst / "task.json").read_text())


def _write(folder: Path, d: dict) -> Path:
    (folder / "task.json").write_text(json.dumps(d))
    return folder


def test_bad_suite_fields_name_the_file_and_the_field(tmp_path: Path) -> None:
    cases = [
        (lambda d: d["parts"]["tray"].update(insert={"depth_m": 0.02}), r"parts.tray.insert: only a slot takes 'insert'"),
        (lambda d: d["parts"]["tray"].update(fill={"capacity_ml": 10, "radius_m": 0.02}), r"parts.tray.fill: only a container part"),
        (lambda d: d["parts"]["inlet"]["fill"].update(through="tray"), r"parts.inlet.fill.through: 'tray' is not a hinged part"),
        (lambda d: d["parts"]["inlet"]["fill"].pop("radius_m"), r"parts.inlet.fill: missing field\(s\) \['radius_m'\]"),
        (lambda d: d["checks"]["water_in_kettle"].update(object="jug"), r"checks.water_in_kettle: a volume check names exactly one"),
        (lambda d: d["checks"].update(tray_full={"type": "volume", "part": "tray", "min_ml": 1}), r"checks.tray_full.part: 'tray' declares no 'fill'"),
        (lambda d: d["objects"]["jug"]["container"].update(initial_ml=900), r"objects.jug.container.initial_ml: 900 is outside"),
        (lambda d: d["objects"]["jug"]["container"].pop("initial_ml"), r"demonstration\[2\].object: 'jug' holds no liquid to pour"),
        (lambda d: d["demonstration"][2].update(at="tray"), r"demonstration\[2\].at: 'tray' is not a container part with 'fill'"),
        (lambda d: d["behaviour"]["timers"][0].update(state="cooking"), r"behaviour.timers\[0\].state: unknown state 'cooking'"),
        (lambda d: d["behaviour"]["timers"][0].pop("after_s"), r"behaviour.timers\[0\]: missing field\(s\) \['after_s'\]"),
        (lambda d: d["parts"]["switch"].pop("joint"), r"parts.switch: a pressed lever needs 'joint'"),
        (lambda d: d.update(skips=[{"words": [], "reason": "x"}]), r"skips\[0\].words: must name at least one word"),
        (lambda d: d.update(skips=[{"words": ["plug"]}]), r"skips\[0\]: missing field\(s\) \['reason'\]"),
    ]
    for i, (edit, message) in enumerate(cases):
        folder, d = _copy(tmp_path / str(i), "boiling-water")
        edit(d)
        with pytest.raises(TaskFormatError, match=message) as err:
            load_task(_write(folder, d))
        assert "task.json" in str(err.value)


@pytest.mark.suite
@pytest.mark.parametrize("name", sorted(SUITE))
def test_each_suite_task_runs_end_to_end_from_its_manual_and_a_demonstration(name: str) -> None:
    from manualbot.sim import trials

    res = trials.run_task(name, seed=3)
    assert res.success, (res.failure, {k: c.detail for k, c in res.checks.items() if not c.ok})
    stages = {s.name: s.status for s in res.stages}
    assert all(stages[n] == "ok" for n in ("demonstration", "tracking", "segmentation", "learning", "perception", "execution"))
    assert {s.skill for s in res.skills} >= set(SUITE[name]) - {"FollowingTrajectory", "PressingButton"}
    assert np.median([v for k, v in res.located.items() if k.startswith("part:")]) < 0.006


def test_the_suite_table_and_report_from_evaluations(tmp_path: Path) -> None:
    from manualbot.sim.suite import SuiteRow, suite_table, write_suite_report
    from manualbot.sim.trials import EvalResult

    def ev(task: str, outcomes: list[tuple[bool, str]]) -> EvalResult:
        rows = [{"trial": i, "seed": i + 1, "success": ok, "reason": "" if ok else f"ExecutionError: {stage} broke", "stage": stage,
                 "placements": {}, "part_error_m": 0.002 + 0.001 * i, "object_error_m": None, "placement_error_m": 0.004,
                 "seconds": 1.0} for i, (ok, stage) in enumerate(outcomes)]
        fails = [{"trial": r["trial"], "seed": r["seed"], "reason": r["reason"], "placements": {}} for r in rows if not r["success"]]
        return EvalResult(task, 0, len(rows), sum(r["success"] for r in rows), fails, {"wall": 3.0}, rows)

    rows = [SuiteRow.from_eval(ev("kettle-task", [(True, ""), (False, "execution"), (False, "perception"), (False, "execution")])),
            SuiteRow.from_eval(ev("toast-task", [(True, ""), (True, "")]))]
    assert rows[0].failures_by_stage == {"execution": 2, "perception": 1} and rows[0].success_rate == 0.25
    assert rows[0].median_part_error_m == pytest.approx(0.0035) and rows[1].failures_by_stage == {}
    table = suite_table(rows)
    assert "kettle-task  1/4      25.0 %" in table and "execution 2, perception 1" in table and "toast-task" in table
    paths = write_suite_report(tmp_path / "suite", rows, {"trials": 4})
    d = json.loads(paths["json"].read_text())
    assert d["format"] == "manualbot.suite/1" and [t["task"] for t in d["tasks"]] == ["kettle-task", "toast-task"]
    assert d["overall_success_rate"] == pytest.approx(3 / 6) and paths["chart"].stat().st_size > 1000


def test_eval_takes_one_task_or_all(capsys) -> None:
    from manualbot.cli import main

    assert main(["eval", "--trials", "1"]) != 0
    assert "name one TASK or give --all" in capsys.readouterr().err
    assert main(["eval", "warming-a-bottle", "--all", "--trials", "1"]) != 0
    assert main(["eval", "--all", "--demo", "x", "--trials", "1"]) != 0
    assert "--demo/--demos are for one task" in capsys.readouterr().err


@pytest.mark.suite
def test_evaluate_suite_runs_the_named_tasks(tmp_path: Path) -> None:
    from manualbot.sim.suite import evaluate_suite

    seen: list[str] = []
    rows = evaluate_suite(["warming-a-bottle"], trials=1, seed=0, jobs=1, progress=seen.append, demonstration=False)
    assert [r.task for r in rows] == ["warming-a-bottle"] and rows[0].trials == 1
    assert any("trial 1/1" in m for m in seen) and any(m.startswith("task 1/1") for m in seen)
