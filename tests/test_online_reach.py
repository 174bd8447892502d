"""Adapting while moving: the world pushes the cup while the arm reaches for it; the robot sees
it move in its camera frames (>= 5 Hz), steers the running DMP to the new goal and still does
the task, without accelerating harder than 1.5 x the planned reach."""

from __future__ import annotations

import math

import numpy as np
import pytest

import manualbot.sim  # noqa: F401  (picks the headless GL back end before mujoco loads)

pytest.importorskip("mujoco")
pytest.importorskip("spacy")

from manualbot.errors import InvalidInput, InvalidParameter  # noqa: E402
from manualbot.execute.demo_scene import learn_motions  # noqa: E402
from manualbot.execute.learning import learn  # noqa: E402
from manualbot.execute.online_reach import OnlineReach, peak_acceleration  # noqa: E402
from manualbot.segmentation import learn_library, segment_task  # noqa: E402
from manualbot.sim.demonstrator import demo_truth  # noqa: E402
from manualbot.sim.disturbance import ObjectPush, draw_push  # noqa: E402
from manualbot.sim.scene import build_world  # noqa: E402
from manualbot.sim.trials import execute_once, trial_placements  # noqa: E402
from manualbot.task_folder import load_task  # noqa: E402
from manualbot.tracking.hand import HandTrajectory  # noqa: E402


@pytest.fixture(scope="module")
def knowledge():
    """The plan and object models from the manual; the DMPs from the demonstrator's hand truth
    (the same library tracking gives, without rendering the frames), in the world frame (no
    recording to perceive the demonstration's scene in)."""
    k = learn("dispensing-water", seed=0, demonstration=False)
    t, g = demo_truth("dispensing-water", seed=0)
    hand = HandTrajectory(t, g.B, g.I, g.T)
    segments = segment_task(hand).segments
    k.library = learn_library(hand, segments)
    k.motions = learn_motions(k.library, hand, segments, [])
    return k


def test_the_reach_follows_a_pushed_cup(knowledge) -> None:
    spec = knowledge.task
    # not seed 9001: it draws the cup partly under the hand at its home pose, so the robot first
    # moves the arm out of view to find it (tests/test_clear_view.py) and the push, timed from
    # the arm's first move, comes before the reach
    for seed in (9000, 9002, 9003):
        res, _ = execute_once(knowledge, trial_placements(spec, seed), seed, push="cup")
        assert res.push is not None and res.push["moved_m"] == pytest.approx(res.push["distance_m"])
        assert 0.03 <= res.push["distance_m"] <= 0.08
        reach = [s for s in res.skills if s.skill == "OnlineReach"]
        assert reach, [s.skill for s in res.skills]
        first = reach[0].details
        assert reach[0].t_start < res.push["start_time_s"] < reach[0].t_end  # pushed while the arm was on its way
        assert first["goal_changes"] >= 1 and first["perception_hz"] >= 5.0 - 1e-9
        assert first["peak_acceleration_ratio"] <= 1.5
        assert res.success, (seed, res.failure, {k: c.detail for k, c in res.checks.items()})
        # the robot saw where the cup went (the world's push, measured in its camera frames)
        x, y, _ = res.placements["cup"]
        h = math.radians(res.push["heading_deg"])
        pushed = np.array([x, y]) + res.push["distance_m"] * np.array([math.cos(h), math.sin(h)])
        assert np.linalg.norm(np.asarray(first["last_seen_m"])[:2] - pushed) < 0.01


def test_pushes_stay_on_the_table_and_clear_of_the_appliances() -> None:
    spec = load_task("dispensing-water")
    world = build_world(spec, trial_placements(spec, 3), with_arm=False, clutter=False)
    rng = np.random.default_rng(0)
    pushes = [draw_push(world, "cup", rng) for _ in range(50)]
    assert all(0.03 <= p.distance <= 0.08 and 0.3 <= p.delay <= 1.0 for p in pushes)
    assert np.ptp([p.heading for p in pushes]) > 3.0
    with pytest.raises(InvalidInput, match="cannot push 'plate'"):
        draw_push(world, "plate", rng)
    with pytest.raises(InvalidParameter, match="push"):
        ObjectPush("cup", distance=0.5, heading=0.0, delay=0.1)


def test_online_reach_checks_its_settings() -> None:
    with pytest.raises(InvalidParameter, match="rate_hz"):
        OnlineReach("reach:pick", "cup", None, lambda: np.eye(4), {}, rate_hz=2.0)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameter, match="min_change"):
        OnlineReach("reach:pick", "cup", None, lambda: np.eye(4), {}, min_change=0.5)  # type: ignore[arg-type]
    t = np.linspace(0, 1, 101)[:, None]
    assert peak_acceleration(0.5 * t**2 * np.ones((1, 3)), 0.01) == pytest.approx(math.sqrt(3), rel=1e-6)


def test_eval_pushes_from_the_command_line(capsys) -> None:
    import json

    from manualbot.cli import main

    rc = main(["eval", "dispensing-water", "--trials", "1", "--jobs", "1", "--no-demonstration", "--push", "cup",
               "--json", "--per-trial", "--min-rate", "0"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    push = out["results"][0]["push"]
    assert push["object"] == "cup" and 0.03 <= push["moved_m"] <= 0.08
    assert main(["eval", "dispensing-water", "--trials", "1", "--no-demonstration", "--push", "plate", "--json",
                 "--min-rate", "1"]) == 1
    assert "cannot push 'plate'" in json.loads(capsys.readouterr().out)["failures"][0]["reason"]


def test_a_reach_whose_object_was_last_seen_moving_is_stale() -> None:
    reach = OnlineReach("reach:pick", "cup", None, lambda: np.eye(4), {})  # type: ignore[arg-type]
    reach.sightings = [{"t": 0.2, "position": [0.70, -0.10, 0.05]}, {"t": 0.4, "position": [0.703, -0.10, 0.05]},
                       {"t": 0.6, "kept": "the cup is not visible"}]
    assert not reach.stale()  # sensor noise, then hidden by the hand: the last sighting stands
    reach.sightings.insert(2, {"t": 0.5, "position": [0.66, -0.09, 0.05]})
    assert reach.stale()  # still sliding when the arm hid it
    with pytest.raises(InvalidParameter, match="relooks"):
        OnlineReach("reach:pick", "cup", None, lambda: np.eye(4), {}, relooks=5)  # type: ignore[arg-type]


def test_a_cup_pushed_under_the_arm_is_looked_for_again() -> None:
    """Learned from the human-like demonstrator; trial 7 of ``eval --seed 0``: the cup pushed
    7.4 cm towards the robot, last seen mid-slide, then hidden by the arm. The reach goes back to
    its start, sees it again and the grasp succeeds (it missed before the look again)."""
    from manualbot.sim.trials import HumanDemo, rendered_demonstration

    spec = load_task("dispensing-water")
    before: list = []
    demos = rendered_demonstration(spec, 0, before, human=HumanDemo())
    k = learn(spec, 0, recording=demos, stages=before)
    res, _ = execute_once(k, trial_placements(spec, 7), 7, push="cup")
    reaches = [s for s in res.skills if s.skill == "OnlineReach"]
    assert reaches and reaches[0].details["stale"]
    assert any(s.skill == "MovingToPos" and s.target.endswith("(look again)") for s in res.skills)
    assert res.success, res.failure
