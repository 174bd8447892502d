"""Segmentation of hand trajectories into labelled segments and sub-actions (issue 7).

Fast tests on scripted ground truth (no rendering) with tracker-like noise; the end-to-end test on
rendered and tracked frames lives in test_tracking.py.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from manualbot.errors import InvalidDemonstration, InvalidInput, InvalidParameter
from manualbot.segmentation import (
    Segment,
    SegmentationConfig,
    group_sub_actions,
    mean_squared_velocity,
    segment,
    segment_task,
)
from manualbot.tracking.hand import HandTrajectory, smooth
from manualbot.sim.demonstrator import demo_truth


def _noisy(task: str, seed: int, sigma: float = 1e-3) -> tuple[HandTrajectory, list[dict]]:
    """Scripted markers + white noise of ``sigma`` [m] smoothed like the tracker does."""
    t, truth = demo_truth(task, seed=seed)
    rng = np.random.default_rng(seed)
    mk = [smooth(getattr(truth, m) + rng.normal(0, sigma, (len(t), 3)), 5) for m in "BIT"]
    return HandTrajectory(t, *mk), truth.segments


def _check(result, truth: list[dict], tol: int = 3) -> None:  # type: ignore[no-untyped-def]
    assert [s.label for s in result] == [p["label"] for p in truth]
    for s, p in zip(result, truth, strict=True):
        assert abs(s.start - p["start"]) <= tol and abs(s.end - p["end"]) <= tol, (s, p)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dispensing_water_segments_and_sub_actions(seed: int) -> None:
    traj, truth = _noisy("dispensing-water", seed)
    result = segment_task(traj)
    _check(result.segments, truth)
    assert [a.label for a in result.sub_actions] == ["pick", "place", "press", "pick"]
    assert [s.label for s in result.sub_actions[2].segments] == ["reach", "press", "withdraw"]
    assert all(s.sub_action is not None for s in result.segments)


def test_microwave_door_segments() -> None:
    traj, truth = _noisy("open-microwave-door", 1)
    result = segment_task(traj)
    _check(result.segments, truth)
    assert [a.label for a in result.sub_actions] == ["pick", "place"]


def test_thresholds_follow_the_data_scale() -> None:
    """The same movement at half the speed (twice the frames) segments alike."""
    traj, truth = _noisy("dispensing-water", 0, sigma=0.5e-3)
    slow_t = traj.t * 2.0
    slow = HandTrajectory(slow_t, traj.B, traj.I, traj.T)
    a, b = segment(traj), segment(slow)
    assert [s.label for s in a] == [s.label for s in b]
    assert all(abs(x.start - y.start) <= 1 and abs(x.end - y.end) <= 1 for x, y in zip(a, b, strict=True))
    seg = segment_task(traj)
    assert seg.thresholds["msv_low"] < seg.thresholds["msv_high"] < seg.thresholds["msv_peak"]


def test_msv_is_the_thesis_mean_squared_velocity() -> None:
    t = np.arange(100) / 30
    pos = np.column_stack([0.3 * t, -0.6 * t, 0.0 * t])
    msv = mean_squared_velocity(pos, t)
    assert np.allclose(msv, (0.3**2 + 0.6**2) / 3)


def test_lost_frames_are_interpolated_and_reported() -> None:
    traj, truth = _noisy("dispensing-water", 0)
    B = traj.B.copy()
    B[200:204] = np.nan
    holey = HandTrajectory(traj.t, B, traj.I, traj.T)
    result = segment_task(holey)
    assert result.gaps == [(200, 203)]
    _check(result.segments, truth)
    assert json.loads(json.dumps(result.to_dict()))["gaps"] == [[200, 203]]


def test_bad_trajectories_raise() -> None:
    t = np.arange(200) / 30
    still = np.zeros((200, 3)) + [0.5, 0.0, 0.1]
    I, T = still + [0.06, 0.03, 0], still + [0.06, -0.03, 0]  # noqa: E741
    with pytest.raises(InvalidDemonstration, match="never moves"):
        segment(HandTrajectory(t, still, I, T))
    line = np.column_stack([0.2 * t, 0 * t, 0 * t + 0.1])
    with pytest.raises(InvalidDemonstration, match="never stops"):
        segment(HandTrajectory(t, line, line + [0.06, 0.03, 0], line + [0.06, -0.03, 0]))
    with pytest.raises(InvalidDemonstration, match="too few"):
        segment(HandTrajectory(t[:8], still[:8], I[:8], T[:8]))
    lost = np.full((200, 3), np.nan)
    with pytest.raises(InvalidDemonstration, match="frames hold the hand"):
        segment(HandTrajectory(t, lost, lost, lost))
    with pytest.raises(InvalidInput):
        segment("hand.csv")  # type: ignore[arg-type]
    with pytest.raises(InvalidParameter):
        SegmentationConfig(derivative_window=4)
    with pytest.raises(InvalidParameter):
        SegmentationConfig(low_fraction=0.5, high_fraction=0.1)


def test_grouping_rules() -> None:
    segs = [Segment("reach", 0, 9), Segment("grasp", 10, 14), Segment("withdraw", 15, 20),
            Segment("transport", 25, 40), Segment("release", 41, 45), Segment("withdraw", 46, 60)]
    subs = group_sub_actions(segs)
    assert [(a.label, a.start, a.end) for a in subs] == [("pick", 0, 20), ("place", 25, 60)]


def test_segments_go_straight_into_a_primitive_library(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from manualbot.dmp import PrimitiveLibrary
    from manualbot.segmentation import learn_library, segment_data

    traj, truth = _noisy("dispensing-water", 0, sigma=0.5e-3)
    result = segment_task(traj)
    lib = learn_library(traj, result)
    assert len(lib) == len(result.segments)
    path = lib.save(tmp_path / "lib.json")
    back = PrimitiveLibrary.load(path)
    first = next(iter(back))
    assert first.label == "00-reach" and first.meta["sub_action"] == "pick"
    t, Y = segment_data(traj, result.segments[0])
    roll = first.dmp.rollout(start=Y[0], goal=Y[-1], tau=float(t[-1]), dt=float(t[1] - t[0]))
    pos = roll.y[:, :3]
    n = min(len(pos), len(Y))
    assert np.max(np.linalg.norm(pos[:n] - Y[:n, :3], axis=1)) < 0.01  # reproduces the reach within 1 cm
    with pytest.raises(InvalidInput):
        learn_library(traj, [])
