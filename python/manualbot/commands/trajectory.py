"""``manualbot trajectory``: convert a joint trajectory between CSV, JSON and a ROS 2 bag."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from manualbot.commands.common import add_json, add_out, input_file, print_json
from manualbot.errors import InvalidInput

FORMATS = ("csv", "json", "bag")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "trajectory",
        help="convert a joint trajectory (t, q, qd, qdd) between CSV, JSON and a ROS 2 bag",
        description="Read a joint trajectory (the trajectory.csv of 'manualbot run --out', its JSON form, or a ROS 2 "
        "bag) and write it as CSV, JSON or a ROS 2 bag with one trajectory_msgs/msg/JointTrajectory "
        "(positions rad, velocities rad/s, accelerations rad/s^2). Velocities and accelerations are "
        "finite differences when the input has none.",
    )
    p.add_argument("input", type=Path, help="trajectory .csv, .json, or a ROS 2 bag folder")
    add_out(p, "file (.csv, .json) or new bag folder to write", required=True)
    p.add_argument("--format", choices=FORMATS, help="output format (default: from the --out suffix; no suffix = bag)")
    p.add_argument("--topic", default="/joint_trajectory", help="ROS 2 topic in the bag (default /joint_trajectory)")
    add_json(p, "a summary (joints, samples, duration, peak velocity and acceleration)")
    p.set_defaults(run=run_trajectory)


def _format_of(path: Path, explicit: str | None) -> str:
    if explicit:
        return explicit
    return {".csv": "csv", ".json": "json"}.get(path.suffix.lower(), "bag")


def run_trajectory(args: argparse.Namespace) -> int:
    from manualbot.robot.trajectory import JointTrajectory

    if not args.input.exists():
        raise FileNotFoundError(f"{args.input}: no such trajectory file or bag folder")
    fmt_in = "bag" if args.input.is_dir() else _format_of(input_file(args.input, "trajectory file"), None)
    if fmt_in == "bag" and not args.input.is_dir():
        raise InvalidInput(f"{args.input}: expected a .csv, a .json or a ROS 2 bag folder")
    traj = {"csv": JointTrajectory.from_csv, "json": JointTrajectory.from_json,
            "bag": lambda p: JointTrajectory.from_ros_bag(p, args.topic)}[fmt_in](args.input)
    fmt_out = _format_of(args.out, args.format)
    if fmt_out == "csv":
        traj.to_csv(args.out)
    elif fmt_out == "json":
        traj.to_json(args.out)
    else:
        traj.to_ros_bag(args.out, topic=args.topic)
    summary = {"input": str(args.input), "out": str(args.out), "format": fmt_out, "joints": list(traj.joint_names),
               "samples": len(traj.t), "duration_s": traj.duration,
               "peak_velocity_rad_s": float(np.max(np.abs(traj.velocity()))),
               "peak_acceleration_rad_s2": float(np.max(np.abs(traj.acceleration())))}
    if args.json:
        print_json(summary)
    else:
        print(f"wrote {args.out} ({fmt_out}): {len(traj.t)} samples of {len(traj.joint_names)} joints over "
              f"{traj.duration:.3f} s, peak |qd| {summary['peak_velocity_rad_s']:.3f} rad/s, "
              f"peak |qdd| {summary['peak_acceleration_rad_s2']:.3f} rad/s^2")
    return 0
