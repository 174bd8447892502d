"""A rollout reaches the goal by default (issue 17 item 6): the demonstration's length with the
demonstrated goal, a settling tail with a moved one; a fixed ``tail`` keeps the old behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from manualbot import errors
from manualbot.dmp import DMP, settled_length


@pytest.fixture(scope="module")
def reach() -> tuple[np.ndarray, np.ndarray, DMP]:
    """A 30 cm reach with a 5 cm bump over 2 s at 100 Hz, in metres (the project's unit)."""
    t = np.linspace(0.0, 2.0, 201)
    u = t / t[-1]
    s = u ** 3 * (10 - 15 * u + 6 * u * u)
    Y = np.column_stack([0.3 * s, -0.1 * s, 0.05 * np.sin(np.pi * s), 0.06 - 0.03 * s])
    return t, Y, DMP(4, n_basis=30).fit(t, Y)


@pytest.mark.parametrize("shift", [(0.08, -0.04, 0.0), (-0.05, 0.06, 0.02), (0.01, 0.0, 0.0)])
def test_moved_goal_reached_within_a_tenth_of_a_millimetre(reach, shift) -> None:  # type: ignore[no-untyped-def]
    t, Y, dmp = reach
    goal = Y[-1].copy()
    goal[:3] += shift
    traj = dmp.rollout(goal=goal)
    assert np.linalg.norm(traj.y[-1, :3] - goal[:3]) <= 1e-4
    assert dmp.tau < traj.t[-1] <= 2 * dmp.tau + 1e-9
    short = dmp.rollout(goal=goal, tail=0.0)  # the old default: exactly tau, short of the goal
    assert len(short) == len(t) and np.linalg.norm(short.y[-1, :3] - goal[:3]) > 1e-4
    # the settled rollout is the fixed-tail one cut where it arrived
    full = dmp.rollout(goal=goal, tail=dmp.tau)
    np.testing.assert_allclose(full.y[: len(traj)], traj.y, atol=1e-12)


def test_demonstrated_goal_keeps_the_demonstration_length(reach) -> None:  # type: ignore[no-untyped-def]
    t, Y, dmp = reach
    for traj in (dmp.rollout(), dmp.rollout(goal=dmp.goal, start=dmp.start)):
        assert len(traj) == len(t)
        assert np.linalg.norm(traj.y[-1, :3] - Y[-1, :3]) <= 1e-4
    new_start = dmp.rollout(start=Y[0] + [0.02, 0.0, 0.0, 0.0])
    assert len(new_start) > len(t) and np.linalg.norm(new_start.y[-1, :3] - Y[-1, :3]) <= 1e-4


def test_settled_length_rule() -> None:
    t = np.arange(5.0)
    y = np.array([[0.0], [0.5], [0.9], [0.99995], [1.0]])
    assert settled_length(t, y, np.array([1.0]), tau=1.0) == 4  # 0.99995 is within 2e-4 of 1
    assert settled_length(t, y, np.array([1.0]), tau=4.0) == 5  # never before tau
    assert settled_length(t, y, np.array([2.0]), tau=1.0) == 5  # never: all of it
    with pytest.raises(errors.InvalidInput):
        settled_length(t, y, np.array([1.0]), tau=1.0, settle=0.0)


def test_cartesian_rollout_reaches_moved_goal_and_orientation(reach) -> None:  # type: ignore[no-untyped-def]
    from manualbot.dmp import CartesianDMP

    t, Y, _ = reach
    angle = np.linspace(0.0, 0.6, len(t))
    Q = np.column_stack([np.cos(angle / 2), np.zeros_like(angle), np.zeros_like(angle), np.sin(angle / 2)])
    dmp = CartesianDMP(n_basis=30).fit(t, Y[:, :3], Q)
    assert len(dmp.rollout().t) == len(t)
    goal = Y[-1, :3] + [0.08, -0.04, 0.0]
    q_goal = np.array([np.cos(0.45), 0.0, 0.0, np.sin(0.45)])
    traj = dmp.rollout(goal=goal, q_goal=q_goal)
    assert np.linalg.norm(traj.p[-1] - goal) <= 1e-4
    assert 2 * np.arccos(min(1.0, abs(float(traj.q[-1] @ q_goal)))) <= 1e-3
    assert np.linalg.norm(dmp.rollout(goal=goal, tail=0.0).p[-1] - goal) > 1e-4
