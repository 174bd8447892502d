"""Motions learned in the frame of what they act on (manualbot.execute.motions): the frame maths,
replay that turns and moves with the target, the wrist and finger dimensions, and swings about a
hinge extended to another angle by the DMP's goal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manualbot.errors import InvalidInput
from manualbot.execute.motions import (
    DmpMotion, LearnedMotion, MinJerkMotion, TargetFrame, from_cylindrical, hinge_frame, matrix_to_axis_angle, object_frame, pose,
    rotation_about, segment_in_frame, to_cylindrical,
)
from manualbot.tracking.hand import axis_angle_to_matrix


def _demo(n: int = 120, dur: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """A curved reach with a wrist turn and the fingers opening half-way: (t, (n, 8) state)."""
    t = np.linspace(0.0, dur, n)
    s = t / dur
    b = 10 * s**3 - 15 * s**4 + 6 * s**5
    p = np.column_stack([0.3 + 0.4 * b, -0.2 + 0.3 * b + 0.08 * np.sin(np.pi * s), 0.2 + 0.05 * np.sin(np.pi * s)])
    R = rotation_about(np.array([0.0, 0.0, 1.0]), 0.6 * np.sin(np.pi * s)) @ axis_angle_to_matrix(np.array([[0.0, 1.0, 0.0]]), np.array([1.2]))
    axis, angle = matrix_to_axis_angle(R)
    L = 0.03 + 0.05 / (1 + np.exp(-(s - 0.5) * 20))
    return t, np.column_stack([p, axis, angle, L])


def test_segment_in_frame_is_the_target_relative_state() -> None:
    t, Y = _demo()
    F = pose(rotation_about(np.array([0.0, 0.0, 1.0]), np.array([0.7]))[0], np.array([0.6, 0.1, 0.05]))
    rel = segment_in_frame(Y, TargetFrame("part", "key", F))
    back = rel[:, :3] @ F[:3, :3].T + F[:3, 3]
    np.testing.assert_allclose(back, Y[:, :3], atol=1e-12)
    R_rel = axis_angle_to_matrix(rel[:, 3:6], rel[:, 6])
    np.testing.assert_allclose(F[:3, :3][None] @ R_rel, axis_angle_to_matrix(Y[:, 3:6], Y[:, 6]), atol=1e-9)
    np.testing.assert_array_equal(rel[:, 7], Y[:, 7])
    with pytest.raises(InvalidInput):
        segment_in_frame(Y[:, :7], TargetFrame("world"))
    with pytest.raises(InvalidInput):
        TargetFrame("table")


def test_cylindrical_coordinates_round_trip() -> None:
    p = np.array([[0.3, 0.0, 0.1], [0.0, 0.3, 0.1], [-0.2, -0.1, -0.05]])
    np.testing.assert_allclose(from_cylindrical(to_cylindrical(p)), p, atol=1e-12)
    H = hinge_frame(np.zeros(3), np.array([0.0, 0.0, 2.0]), np.array([1.0, 1.0, 5.0]))
    np.testing.assert_allclose(H[:3, :3].T @ H[:3, :3], np.eye(3), atol=1e-12)
    # a knob: the handle sits on the axis, any normal direction will do
    K = hinge_frame(np.zeros(3), np.array([1.0, 0.0, 0.0]), np.array([1e-5, 0.0, 0.0]))
    np.testing.assert_allclose(K[:3, :3].T @ K[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(K[:3, 2], [1.0, 0.0, 0.0])
    with pytest.raises(InvalidInput):
        hinge_frame(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0]))


def test_replay_turns_and_moves_with_the_target() -> None:
    """Learned in one frame, replayed where the target stands turned by 90 deg and moved: the
    path is the demonstrated one carried along with the target."""
    t, Y = _demo()
    F1 = object_frame(np.array([0.7, 0.1, 0.2]))
    m = LearnedMotion.fit(t, Y, TargetFrame("object", "cup", F1))
    F2 = pose(rotation_about(np.array([0.0, 0.0, 1.0]), np.array([math.pi / 2]))[0] @ F1[:3, :3], np.array([0.2, 0.5, 0.25]))
    move = F2 @ np.linalg.inv(F1)
    R0 = axis_angle_to_matrix(Y[:1, 3:6], Y[:1, 6])[0]
    T0 = move @ pose(R0, Y[0, :3])
    T1 = move @ pose(axis_angle_to_matrix(Y[-1:, 3:6], Y[-1:, 6])[0], Y[-1, :3])
    dt = float(t[1] - t[0])  # sampled as demonstrated, so the paths compare sample by sample
    plan = DmpMotion({"reach:pick": [m]}).plan("reach:pick", T0, T1, 2.0, dt, frame=F2)
    assert plan.source.startswith("dmp:reach:pick")
    expected = Y[:, :3] @ move[:3, :3].T + move[:3, 3]
    # the rollout follows the demonstration (DMP fit error), then settles on the goal
    k = len(expected)
    assert np.max(np.linalg.norm(plan.positions[:k] - expected[: len(plan.positions[:k])], axis=1)) < 0.015
    np.testing.assert_allclose(plan.positions[0], T0[:3, 3])
    np.testing.assert_allclose(plan.positions[-1], T1[:3, 3])
    # the same motion in the world frame would not have turned with the target
    world = DmpMotion({"reach:pick": [LearnedMotion.fit(t, Y, TargetFrame("world"))]}).plan("reach:pick", T0, T1, 2.0, dt, frame=F2)
    assert np.max(np.linalg.norm(world.positions[:k] - expected[: len(world.positions[:k])], axis=1)) > 0.05


def test_replay_turns_the_tool_with_the_demonstrated_timing() -> None:
    """The tool turns from the start to the goal orientation along the shortest rotation, as far
    at each instant as the demonstrated hand had turned (here: late in the reach)."""
    t, Y = _demo()
    s = t / t[-1]
    late = 1 / (1 + np.exp(-(s - 0.7) * 25))
    R = rotation_about(np.array([0.0, 0.0, 1.0]), 1.0 * late)
    axis, angle = matrix_to_axis_angle(R)
    Y[:, 3:6], Y[:, 6] = axis, angle
    m = LearnedMotion.fit(t, Y, TargetFrame("world"))
    T0 = pose(np.eye(3), np.array([0.3, -0.2, 0.2]))
    T1 = pose(rotation_about(np.array([1.0, 0.0, 0.0]), np.array([0.5]))[0], np.array([0.7, 0.1, 0.2]))
    plan = DmpMotion({"reach:": [m]}).plan("reach:", T0, T1, 2.0, float(t[1] - t[0]))
    np.testing.assert_allclose(plan.rotations[0], T0[:3, :3], atol=1e-9)
    np.testing.assert_allclose(plan.rotations[-1], T1[:3, :3], atol=1e-9)

    def ang(A: np.ndarray, B: np.ndarray) -> float:
        return math.acos(float(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1)))

    total = ang(T0[:3, :3], T1[:3, :3])
    for Rk in plan.rotations:  # never off the shortest rotation between the two
        assert ang(T0[:3, :3], Rk) + ang(Rk, T1[:3, :3]) == pytest.approx(total, abs=1e-6)
    half = plan.rotations[len(t) // 2]
    plain = MinJerkMotion().plan("reach:", T0, T1, 2.0, float(t[1] - t[0])).rotations[len(t) // 2]
    assert ang(T0[:3, :3], half) < 0.15 * total < ang(T0[:3, :3], plain)  # the hand had hardly turned yet


def test_gripper_follows_the_demonstrated_finger_timing() -> None:
    t, Y = _demo()
    m = LearnedMotion.fit(t, Y, TargetFrame("world"))
    T0, T1 = pose(np.eye(3), Y[0, :3]), pose(np.eye(3), Y[-1, :3])
    plan = DmpMotion({"reach:": [m]}).plan("reach:", T0, T1, 2.0, 0.02, grip=(0.0, 0.055))
    g = plan.gripper
    assert g is not None and g[0] == pytest.approx(0.0, abs=1e-3) and g[-1] == pytest.approx(0.055, abs=1e-3)
    # the demonstrated fingers open in the middle (a logistic step), not along a min-jerk ramp
    q = len(g) // 4
    assert g[q] < 0.01 and g[-q] > 0.045
    assert MinJerkMotion().plan("reach:", T0, T1, 2.0, 0.02).gripper is None


def _swing_demo(angle_deg: float = 30.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A hand holding a handle 0.3 m from a vertical hinge while it opens by ``angle_deg``."""
    H = hinge_frame(np.array([0.8, 0.0, 0.14]), np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]))
    t = np.linspace(0.0, 2.0, 80)
    s = t / 2.0
    th = math.radians(angle_deg) * (s**2 * (3 - 2 * s)) ** 1.3  # not min-jerk: a human profile
    p = H[:3, 3] + np.column_stack([0.3 * np.cos(th), 0.3 * np.sin(th), 0.02 * np.ones_like(th)]) @ H[:3, :3].T
    R = rotation_about(H[:3, 2], th)
    axis, ang = matrix_to_axis_angle(R)
    return t, np.column_stack([p, axis, ang, np.full_like(th, 0.02)]), H


def test_swing_is_extended_to_the_needed_angle_on_the_circle() -> None:
    t, Y, H = _swing_demo(30.0)
    m = LearnedMotion.fit(t, Y, TargetFrame("hinge", "door", H))
    T0 = pose(np.eye(3), Y[0, :3])
    plan = DmpMotion({"transport:place": [m]}).swing("door", H, T0, math.radians(80.0), 4.0, 0.04)
    assert plan.source.startswith("dmp:transport:place")
    local = (plan.positions - H[:3, 3]) @ H[:3, :3]
    c = to_cylindrical(local)
    # the hand's turn (read from its orientation) is the handle's angle about the hinge
    cyl = to_cylindrical((Y[:, :3] - H[:3, 3]) @ H[:3, :3])
    np.testing.assert_allclose(segment_in_frame(Y, TargetFrame("hinge", "door", H))[:, 0], cyl[:, 0] - cyl[0, 0], atol=1e-9)
    np.testing.assert_allclose(c[:, 1], 0.3, atol=1e-9)  # held on the circle the handle allows
    assert c[-1, 0] - c[0, 0] == pytest.approx(math.radians(80.0), abs=1e-9)
    assert np.all(np.diff(c[:, 0]) > -1e-3)  # it never turns back (0.06 deg of settling wiggle)
    np.testing.assert_allclose(plan.rotations[-1], rotation_about(H[:3, 2], np.array([math.radians(80.0)]))[0], atol=1e-9)
    # closing is not the demonstrated direction: a plain arc, not the opening DMP pushed backwards
    back = DmpMotion({"transport:place": [m]}).swing("door", H, T0, -math.radians(30.0), 2.0, 0.04)
    assert back.source == "arc"
    assert DmpMotion({"transport:place": [m]}).swing("lid", H, T0, 0.5, 2.0, 0.04).source == "arc"


def test_the_segment_demonstrated_on_the_same_target_is_chosen() -> None:
    """A library with a reach to the lid (a part) and one to the cup (an object): a reach to the
    cup replays the cup's, a reach to another object the object's, a reach to a part the part's."""
    t, Y = _demo()
    lid = LearnedMotion.fit(t, Y, TargetFrame("part", "lid", pose(np.eye(3), Y[-1, :3])), "00-reach")
    cup = LearnedMotion.fit(t, Y, TargetFrame("object", "cup", object_frame(Y[-1, :3])), "05-reach")
    motion = DmpMotion({"reach:pick": [lid, cup]})
    assert motion.select("reach:pick", "cup", "object") is cup
    assert motion.select("reach:pick", "mug", "object") is cup
    assert motion.select("reach:pick", "door", "part") is lid
    assert motion.select("reach:pick") is lid
    assert motion.select("press:press") is None
    T0, T1 = pose(np.eye(3), Y[0, :3]), pose(np.eye(3), Y[-1, :3])
    assert "05-reach, learned on the cup" in motion.plan("reach:pick", T0, T1, 2.0, 0.04, target="cup", kind="object").source
    assert motion.plan("press:press", T0, T1, 2.0, 0.04).source == "min-jerk"


def test_segments_the_camera_lost_the_hand_in_are_not_learned() -> None:
    from manualbot.execute.learning import learnable_segments
    from manualbot.segmentation import Segment
    from manualbot.tracking.hand import HandTrajectory

    n = 60
    t = np.arange(n) / 30.0
    B = np.column_stack([np.linspace(0.3, 0.6, n), np.zeros(n), np.full(n, 0.2)])
    I, T = B + [0.06, 0.02, 0.0], B + [0.06, -0.02, 0.0]
    B[25:28] = np.nan  # the hand behind a door for three frames
    hand = HandTrajectory(t, B, I, T)
    segs = [Segment("reach", 0, 20), Segment("grasp", 21, 30), Segment("transport", 31, 59)]
    assert learnable_segments(hand, segs) == [segs[0], segs[2]]
