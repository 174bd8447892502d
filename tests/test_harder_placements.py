"""Harder placements: appliances drawn at random within the arm's reach, the robot's first look
searching the declared region, and look-alike distractors on the table.

The world side renders the frames (the simulator at the true placements); the robot side gets
only the frame and the task folder.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import manualbot.sim  # noqa: F401  (picks the headless GL back end before mujoco loads)

pytest.importorskip("mujoco")

from manualbot.errors import ExecutionError, InvalidInput, TaskFormatError  # noqa: E402
from manualbot.execute.perceive import locate_object, object_database  # noqa: E402
from manualbot.execute.world_model import Frame, SceneModel  # noqa: E402
from manualbot.sim.backend import SimBackend  # noqa: E402
from manualbot.sim.runtime import SimWorld  # noqa: E402
from manualbot.sim.scene import REACH_BAND, build_world, part_sites_local, reach_fault, sample_placements  # noqa: E402
from manualbot.sim.trials import trial_placements  # noqa: E402
from manualbot.task_folder import load_task  # noqa: E402


def _capture(spec, placements, seed: int = 3):
    world = build_world(spec, placements, with_arm=True, clutter=True, seed=seed)
    with SimWorld(world) as sim:
        sim.step(50)
        return SimBackend(sim, seed=seed).capture()


def _folder_with(tmp_path: Path, task: str, edit) -> Path:
    folder = tmp_path / task
    shutil.copytree(load_task(task).folder, folder)
    data = json.loads((folder / "task.json").read_text())
    edit(data)
    (folder / "task.json").write_text(json.dumps(data))
    return folder


# ---- the robot's first look -------------------------------------------------------------------


def test_first_look_finds_appliances_placed_9cm_14deg_off_nominal() -> None:
    """Both appliances of dispensing-water stand 9 cm and 14 deg off their nominal placement (in
    opposite directions); the robot, told only the region, finds each within 5 mm and 1.5 deg."""
    spec = load_task("dispensing-water")
    truth = {}
    for sign, (name, app) in zip((1.0, -1.0), spec.appliances.items()):
        assert app.placement.xy_range >= 0.09 and app.placement.yaw_range >= math.radians(14)  # the declared region covers it
        x, y = app.placement.xy
        truth[name] = (x - sign * 0.09 / math.sqrt(2), y + sign * 0.09 / math.sqrt(2), app.placement.yaw + sign * math.radians(14))
    rgb, depth, cam = _capture(spec, truth)
    scene = SceneModel(spec, cam)
    try:
        got = scene.locate(Frame(rgb, depth, cam))
        for name, t in truth.items():
            p = got[name].pose
            assert math.hypot(p[0] - t[0], p[1] - t[1]) < 0.005, (name, p, t)
            assert abs(p[2] - t[2]) < math.radians(1.5), (name, p, t)
    finally:
        scene.close()


# ---- the world's placements -------------------------------------------------------------------


def test_shipped_tasks_draw_appliances_within_reach_and_distractors_clear() -> None:
    """Every shipped task declares its appliances' region (+-10 cm, +-15 deg; the microwave whose
    door the arm swings +-2 cm, +-3 deg; the bottle warmer +-5 cm, +-10 deg); each drawn layout
    keeps every part and object in the arm's reach and distractors clear of what the task sets
    down, and varies from seed to seed."""
    for task in ("dispensing-water", "open-microwave-door", "warming-a-bottle"):
        spec = load_task(task)
        sites = part_sites_local(spec)
        seen = []
        for seed in range(4):
            poses = trial_placements(spec, seed)
            assert reach_fault(spec, poses, sites) is None
            assert set(poses) == set(spec.appliances) | set(spec.objects) | set(spec.distractors)
            for name, app in spec.appliances.items():
                nx, ny = app.placement.xy
                r, yr = app.placement.xy_range, app.placement.yaw_range
                assert r >= 0.02 and yr >= math.radians(3)  # every appliance may stand elsewhere
                assert abs(poses[name][0] - nx) <= r + 1e-9 and abs(poses[name][1] - ny) <= r + 1e-9
                assert abs(poses[name][2] - app.placement.yaw) <= yr + 1e-9
            seen.append(poses[next(iter(spec.appliances))])
        assert len({p for p in seen}) == 4


def test_unreachable_ranges_are_an_error_naming_the_part() -> None:
    """An appliance whose parts all lie beyond the arm's reach: no draw is accepted, and the
    error says what is out of reach."""
    spec = load_task("dispensing-water")
    far = {n: replace(a, placement=replace(a.placement, xy=(a.placement.xy[0] - 0.3, a.placement.xy[1]), xy_range=0.01))
           if n == "thermos_pot" else a for n, a in spec.appliances.items()}
    with pytest.raises(InvalidInput, match=f"outside its reach {REACH_BAND[0]}-{REACH_BAND[1]} m"):
        sample_placements(replace(spec, appliances=far), np.random.default_rng(0), tries=20)


# ---- distractors: the format -------------------------------------------------------------------


def test_distractors_load_like_their_object_with_overrides() -> None:
    spec = load_task("dispensing-water")
    cup = spec.objects["cup"]
    blue = spec.distractors["blue_cup"]
    assert blue.shape == cup.shape and blue.rgba != cup.rgba and blue.mass == cup.mass
    box = spec.distractors["white_box"]
    assert box.shape.type == "box" and box.rgba == cup.rgba
    assert "blue_cup" not in spec.objects  # the robot is not told about them


@pytest.mark.parametrize("entry, message", [
    ({"like": "cup", "pose": [1.0, 0.2, 0]}, "looks like object 'cup'"),
    ({"like": "cup", "rgba": [0.75, 0.75, 0.8, 1], "pose": [1.0, 0.2, 0]}, "looks like object 'cup'"),  # a darker shade
    ({"like": "cup", "shape": {"type": "box", "size_m": [0.07, 0.07, 0.1]}, "pose": [1.0, 0.2, 0]}, "not larger"),
    ({"like": "mug", "rgba": [0.2, 0.3, 0.8, 1], "pose": [1.0, 0.2, 0]}, "distractors.d.like: unknown object 'mug'"),
    ({"rgba": [0.2, 0.3, 0.8, 1], "pose": [1.0, 0.2, 0]}, "needs 'shape' or 'like'"),
    ({"like": "cup", "rgba": [0.2, 0.3, 0.8, 1]}, r"distractors.d: missing field\(s\) \['pose'\]"),
    ({"like": "cup", "rgba": [0.2, 0.3, 0.8, 1], "pose": [1.0, 0.2, 0], "words": ["cup"]}, "unknown field"),
    ({"like": "cup", "rgba": [0.2, 0.3, 0.8, 2], "pose": [1.0, 0.2, 0]}, "components must be in"),
    ({"like": "cup", "rgba": [0.2, 0.3, 0.8, 1], "pose": [1.0, 0.2, 0], "random": {"xy_m": 2}}, r"distractors.d.random.xy_m"),
])
def test_bad_distractors_name_the_field(tmp_path: Path, entry: dict, message: str) -> None:
    folder = _folder_with(tmp_path, "dispensing-water", lambda d: d.__setitem__("distractors", {"d": entry}))
    with pytest.raises(TaskFormatError, match=message):
        load_task(folder)


def test_a_distractor_named_like_a_part_or_appliance_is_an_error(tmp_path: Path) -> None:
    entry = {"like": "cup", "rgba": [0.2, 0.3, 0.8, 1], "pose": [1.0, 0.2, 0]}
    folder = _folder_with(tmp_path, "dispensing-water", lambda d: d.__setitem__("distractors", {"spout": entry}))
    with pytest.raises(TaskFormatError, match="already names an object, a part or an appliance"):
        load_task(folder)


def test_bad_appliance_range_names_the_field(tmp_path: Path) -> None:
    folder = _folder_with(tmp_path, "dispensing-water",
                          lambda d: d["appliances"]["thermos_pot"].__setitem__("random", {"xy_m": 0.1, "yaw": 15}))
    with pytest.raises(TaskFormatError, match=r"appliances.thermos_pot.random: unknown field"):
        load_task(folder)


# ---- distractors: the robot is not fooled ------------------------------------------------------


def test_the_robot_picks_its_object_among_look_alikes_and_none_without_it() -> None:
    """With a blue cup (the cup's shape), a white brick and a white vase (the cup's colour) on the
    table, the robot finds the cup; with the cup taken away it finds none rather than a look-alike."""
    spec = load_task("dispensing-water")
    model = object_database(spec.objects["cup"])
    for seed in (1, 4):
        poses = trial_placements(spec, seed)
        rgb, depth, cam = _capture(spec, poses, seed)
        det = locate_object(rgb, depth, cam, model)
        assert math.dist(det.position[:2], poses["cup"][:2]) < 0.008
        assert det.candidates >= 3  # look-alikes were recognised as cups by shape, and left for their colour or size
        no_cup = replace(spec, objects={})
        rgb, depth, cam = _capture(no_cup, {k: v for k, v in poses.items() if k != "cup"}, seed)
        with pytest.raises(ExecutionError, match="not visible"):
            locate_object(rgb, depth, cam, model)


def test_keys_the_arm_could_not_press_are_out_of_reach() -> None:
    """Two layouts in which the LWA3 failed to press a key of the pot (measured in
    ``manualbot eval dispensing-water``: the elbow at 1.9855 rad past its 1.97 rad limit; the
    wrist centre 0.619 m from the shoulder, past 0.6045 m) are judged out of reach; the nominal
    layout is not."""
    spec = load_task("dispensing-water")
    sites = part_sites_local(spec)
    nominal = {t.name: (t.placement.xy[0], t.placement.xy[1], t.placement.yaw)
               for t in (*spec.appliances.values(), *spec.objects.values(), *spec.distractors.values())}
    assert reach_fault(spec, nominal, sites) is None
    close = nominal | {"thermos_pot": (0.740, 0.284, 0.207)}
    assert "pressing lock_key puts the wrist 0.33" in (reach_fault(spec, close, sites) or "")
    far = nominal | {"thermos_pot": (0.829, 0.317, -0.213)}
    assert "pressing push_key puts the wrist 0.62" in (reach_fault(spec, far, sites) or "")
