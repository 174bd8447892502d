"""Joint trajectories for ROS users: velocities and accelerations, CSV/JSON, a ROS 2 bag with a
trajectory_msgs/msg/JointTrajectory (read back with rosbags' own reader), and `manualbot trajectory`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from manualbot.cli import main
from manualbot.errors import FileFormatError, InvalidInput
from manualbot.robot.trajectory import JointTrajectory

JOINTS = ("arm_1_joint", "arm_2_joint", "arm_3_joint")


def sine_trajectory(commanded: bool = False) -> JointTrajectory:
    """q_j = a_j sin(w t): velocity a w cos, acceleration -a w^2 sin (rad, s), non-uniform steps."""
    t = np.cumsum(np.r_[0.0, np.tile([0.004, 0.006], 250)])
    a, w = np.array([0.5, -0.3, 1.0]), 2.0
    q = a * np.sin(w * t[:, None])
    qd = a * w * np.cos(w * t[:, None]) if commanded else None
    qdd = -a * w**2 * np.sin(w * t[:, None]) if commanded else None
    grip = np.where(t < 1.0, 0.04, np.nan)
    return JointTrajectory(t, q, JOINTS, grip, "sine", qd, qdd)


def test_finite_difference_derivatives_match_the_analytic_ones() -> None:
    traj, exact = sine_trajectory(), sine_trajectory(commanded=True)
    inner = slice(2, -2)
    np.testing.assert_allclose(traj.velocity()[inner], exact.velocity()[inner], atol=2e-4)
    np.testing.assert_allclose(traj.acceleration()[inner], exact.acceleration()[inner], atol=5e-3)
    # commanded derivatives are used as given
    assert exact.velocity() is exact.qd


def test_commanded_derivatives_are_checked() -> None:
    t = np.linspace(0, 1, 5)
    with pytest.raises(InvalidInput, match="qd"):
        JointTrajectory(t, np.zeros((5, 3)), JOINTS, qd=np.zeros((4, 3)))
    with pytest.raises(InvalidInput, match="qdd"):
        JointTrajectory(t, np.zeros((5, 3)), JOINTS, qdd=np.full((5, 3), np.nan))


def test_csv_and_json_round_trip_with_units(tmp_path: Path) -> None:
    traj = sine_trajectory(commanded=True)
    csv = traj.to_csv(tmp_path / "traj.csv")
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:2] == ["t_s", "arm_1_joint_rad"] and "arm_1_joint_rad_s" in header and "arm_3_joint_rad_s2" in header
    back = JointTrajectory.from_csv(csv)
    np.testing.assert_allclose(back.q, traj.q, atol=1e-8)
    np.testing.assert_allclose(back.qd, traj.qd, atol=1e-7)
    np.testing.assert_allclose(back.qdd, traj.qdd, atol=1e-6)
    assert np.isnan(back.gripper[-1]) and back.gripper[0] == pytest.approx(0.04)

    js = traj.to_json(tmp_path / "traj.json")
    d = json.loads(js.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert d["units"] == {"t": "s", "q": "rad", "qd": "rad/s", "qdd": "rad/s^2", "gripper": "m"}
    assert d["gripper"][-1] is None
    again = JointTrajectory.from_json(js)
    np.testing.assert_allclose(again.qdd, traj.qdd)


def test_older_positions_only_csv_still_loads(tmp_path: Path) -> None:
    old = tmp_path / "old.csv"
    old.write_text("t_s,a_rad,b_rad,gripper_m\n0,0,0,0.04\n0.1,0.1,0.2,\n0.2,0.2,0.4,\n")
    traj = JointTrajectory.from_csv(old)
    assert traj.joint_names == ("a", "b") and traj.qd is None
    np.testing.assert_allclose(traj.velocity()[1], [1.0, 2.0])


def test_bad_trajectory_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,a_rad,gripper_m\n0,x,1\n")
    with pytest.raises(FileFormatError, match="non-numeric"):
        JointTrajectory.from_csv(bad)
    with pytest.raises(FileFormatError, match="folder"):
        JointTrajectory.from_csv(tmp_path)
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(FileFormatError, match="not a manualbot joint-trajectory JSON"):
        JointTrajectory.from_json(tmp_path / "list.json")


def test_ros2_bag_holds_a_joint_trajectory_message(tmp_path: Path) -> None:
    pytest.importorskip("rosbags")
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    traj = sine_trajectory()
    bag = traj.to_ros_bag(tmp_path / "run_bag", stamp_ns=1_700_000_000_123_456_789)
    assert (bag / "metadata.yaml").is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging folder left behind
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    with Reader(bag) as reader:
        [conn] = reader.connections
        assert conn.topic == "/joint_trajectory" and conn.msgtype == "trajectory_msgs/msg/JointTrajectory"
        msgs = list(reader.messages())
    assert len(msgs) == 1
    msg = typestore.deserialize_cdr(msgs[0][2], conn.msgtype)
    assert tuple(msg.joint_names) == JOINTS and len(msg.points) == len(traj.t)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 123_456_789)
    last = msg.points[-1]
    assert last.time_from_start.sec + last.time_from_start.nanosec * 1e-9 == pytest.approx(traj.duration, abs=1e-9)
    np.testing.assert_allclose(last.positions, traj.q[-1])
    np.testing.assert_allclose(last.velocities, traj.velocity()[-1])
    np.testing.assert_allclose(last.accelerations, traj.acceleration()[-1])
    back = JointTrajectory.from_ros_bag(bag)
    np.testing.assert_allclose(back.t, traj.t, atol=1e-9)
    np.testing.assert_allclose(back.qd, traj.velocity())
    with pytest.raises(InvalidInput, match="already exists"):
        traj.to_ros_bag(bag)
    with pytest.raises(FileFormatError, match="no trajectory_msgs"):
        JointTrajectory.from_ros_bag(bag, topic="/other")


def test_cli_converts_csv_to_bag_and_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("rosbags")
    csv = sine_trajectory().to_csv(tmp_path / "trajectory.csv")
    assert main(["trajectory", str(csv), "-o", str(tmp_path / "bag"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["format"] == "bag" and summary["samples"] == 501
    assert summary["peak_velocity_rad_s"] == pytest.approx(2.0, rel=1e-3)  # a w for the third joint
    assert main(["trajectory", str(tmp_path / "bag"), "-o", str(tmp_path / "t.json")]) == 0
    assert "peak |qdd|" in capsys.readouterr().out
    assert JointTrajectory.from_json(tmp_path / "t.json").joint_names == JOINTS
    assert main(["trajectory", str(csv), "-o", str(tmp_path / "bag")]) == 1  # the bag folder exists
    assert "already exists" in capsys.readouterr().err


def test_differences_do_not_cross_the_joins_of_concatenated_skills() -> None:
    """Two skills whose end and start differ by 5 mrad, joined 1 ms apart: no 5 rad/s spike."""
    t = np.linspace(0.0, 1.0, 26)
    first = JointTrajectory(t, np.column_stack([0.2 * t, np.zeros_like(t), np.zeros_like(t)]), JOINTS)
    second = JointTrajectory(t, np.column_stack([0.205 + 0.2 * t, np.zeros_like(t), np.zeros_like(t)]), JOINTS)
    joined = JointTrajectory.concatenate([first, second, first])
    assert joined.part_starts == (26, 52)
    np.testing.assert_allclose(joined.velocity()[:, 0], 0.2, atol=1e-9)
    np.testing.assert_allclose(joined.acceleration(), 0.0, atol=1e-9)
    with pytest.raises(InvalidInput, match="part_starts"):
        JointTrajectory(t, np.zeros((26, 3)), JOINTS, part_starts=(26,))
