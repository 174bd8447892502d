"""``manualbot ik``: joint angles of the LWA3 (or a URDF arm) for one tool pose."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from manualbot.commands.common import add_json, float_range, input_file, print_json
from manualbot.errors import ManualbotError

finite = float_range()


def register(subparsers: argparse._SubParsersAction) -> None:
    help_text = "inverse kinematics of one tool pose (base frame, metres, quaternion w x y z or --xyzw)"
    p = subparsers.add_parser("ik", help=help_text, description=help_text)
    p.add_argument("--pose", nargs=7, type=finite, required=True, metavar=("X", "Y", "Z", "Q1", "Q2", "Q3", "Q4"),
                   help="tool position (m) and unit quaternion in the base frame: w x y z (scalar first), "
                        "or x y z w with --xyzw")
    p.add_argument("--xyzw", action="store_true",
                   help="the quaternion of --pose is in ROS / tf order x y z w (scalar last)")
    p.add_argument("--method", choices=("auto", "arm_angle", "thesis", "numeric"), default="auto",
                   help="solver (default: arm_angle for S-R-S arms, numeric otherwise)")
    p.add_argument("--q-ref", nargs="+", type=finite, default=None, metavar="Q",
                   help="reference configuration (rad) to stay near")
    p.add_argument("--tool-length", type=float_range(0.0, 10.0), default=0.0,
                   help="LWA3 tool length along the flange z axis (m; default 0)")
    p.add_argument("--urdf", default=None, metavar="PATH", help="use this URDF instead of the built-in LWA3")
    p.add_argument("--base", default="base_link", help="URDF base link (default base_link)")
    p.add_argument("--tip", default="tool0", help="URDF tip link (default tool0)")
    add_json(p, "the joint angles (rad), joint names and FK errors")
    p.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    from manualbot.kinematics import Arm, pose_matrix

    if args.urdf:
        input_file(Path(args.urdf), "URDF file")
    arm = Arm.from_urdf(args.urdf, args.base, args.tip) if args.urdf else Arm.lwa3(tool_length=args.tool_length)
    quat_wxyz = [args.pose[6], *args.pose[3:6]] if args.xyzw else args.pose[3:]
    try:
        T = pose_matrix(args.pose[:3], quat_wxyz)
        q = arm.ik(T, method=args.method, q_ref=args.q_ref)
    except ManualbotError as err:
        if not args.json:
            raise
        print_json({"ok": False, "error": type(err).__name__, "message": str(err)})
        return 1
    F = arm.fk(q)
    dp = float(np.linalg.norm(F[:3, 3] - T[:3, 3]))
    dr = float(np.arccos(np.clip((np.trace(F[:3, :3].T @ T[:3, :3]) - 1) / 2, -1, 1)))
    names = [j.name for j in arm.joints]
    if args.json:
        print_json({
            "ok": True,
            "q": [float(v) for v in q],
            "joints": names,
            "method": args.method,
            "position_error_m": dp,
            "rotation_error_rad": dr,
        })
        return 0
    width = max(len(n) for n in names)
    for name, v in zip(names, q, strict=True):
        print(f"{name:<{width}}  {v:+.6f} rad  {np.degrees(v):+9.3f} deg")
    print(f"FK check: position error {dp:.2e} m, rotation error {dr:.2e} rad")
    return 0
