"""``manualbot perceive``: segment the objects of a point-cloud frame (PCD or PLY)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from manualbot.commands.common import (
    add_json, add_plot, add_rerun, input_file, int_range, output_file, positive_float, print_json, progress_bar, rerun_target,
    status,
)
from manualbot.errors import InvalidInput
from manualbot.viz_rerun import record_frame


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "perceive",
        help="segment a point-cloud frame: voxel grid, table plane, object clusters with VFH/CRH",
        description="Run the perception pipeline (PCL semantics) on a PCD or PLY frame and list the objects.",
    )
    p.add_argument("cloud", type=Path, help="frame to segment (.pcd or .ply, metres, camera frame)")
    add_json(p)
    add_plot(p, "write a PNG of the clusters over the frame and their VFHs to PATH")
    add_rerun(p, "the frame: its points, the plane's points and the clusters")
    p.add_argument("--voxel-size", type=positive_float, default=0.005, help="voxel edge, m (default 0.005)")
    p.add_argument("--plane-threshold", type=positive_float, default=0.01, help="table-plane inlier distance, m (default 0.01)")
    p.add_argument("--cluster-tolerance", type=positive_float, default=0.02, help="clustering gap, m (default 0.02)")
    p.add_argument("--min-cluster-size", type=int_range(1, 2**31 - 1), default=100, help="smallest object, voxels (default 100)")
    p.add_argument("--normal-radius", type=positive_float, default=0.03, help="normal-estimation radius, m (default 0.03)")
    p.add_argument("--vfh", action="store_true", help="include the 308 VFH bins of each cluster in the JSON")
    p.add_argument("--threads", choices=("all", "one"), default="all", help="parallel per-cluster work (default all)")
    add_scene_flags(p)
    p.set_defaults(run=run_perceive)


def add_scene_flags(p: argparse.ArgumentParser) -> None:
    """The scene-prior flags shared by ``perceive`` and ``recognize``."""
    p.add_argument("--up", type=float, nargs=3, metavar=("X", "Y", "Z"),
                   help="gravity up in the camera frame (x right, y down, z forward): the table is the plane "
                        "perpendicular to it and objects are above it")
    p.add_argument("--up-eps", type=float, default=15.0, help="largest plane-normal angle from --up, degrees (default 15)")
    p.add_argument("--workspace", type=float, nargs=6, metavar=("XMIN", "XMAX", "YMIN", "YMAX", "ZMIN", "ZMAX"),
                   help="keep only points inside this box, m (camera frame, or robot frame with --robot-camera)")
    p.add_argument("--robot-camera", type=Path, metavar="T.txt",
                   help="4x4 T_robot_camera (text, metres): up = the robot's +z, --workspace in the robot frame")
    p.add_argument("--split", action="store_true",
                   help="split touching objects by local convexity (supervoxels + LCCP)")


def scene_kwargs(args: argparse.Namespace) -> dict:
    """``segment_frame`` keywords from :func:`add_scene_flags`'s flags."""
    from manualbot.perception.scene import Workspace

    T = None
    if args.robot_camera is not None:
        try:
            T = np.loadtxt(args.robot_camera, dtype=np.float64)
        except (OSError, ValueError) as e:
            raise InvalidInput(f"{args.robot_camera}: cannot read a 4x4 matrix: {e}") from e
        if T.shape != (4, 4):
            raise InvalidInput(f"{args.robot_camera}: expected a 4x4 matrix, got shape {T.shape}")
    return {
        "up": args.up, "up_eps": float(np.radians(args.up_eps)), "split": bool(args.split), "T_robot_camera": T,
        "workspace": None if args.workspace is None else Workspace.from_limits(args.workspace),
    }


def run_perceive(args: argparse.Namespace) -> int:
    from manualbot import perception as P

    input_file(args.cloud, "point-cloud file")
    if args.plot is not None:
        output_file(args.plot, "PNG")
    rerun_target(args.rerun)
    suffix = args.cloud.suffix.lower()
    if suffix == ".pcd":
        cloud = P.read_pcd(args.cloud)
    elif suffix == ".ply":
        cloud = P.read_ply(args.cloud)
    else:
        raise InvalidInput(f"{args.cloud}: expected a .pcd or .ply file")
    with progress_bar(args, None, "perceive", "step") as bar:
        status(bar)(f"segmenting {len(cloud)} points")
        frame = P.segment_frame(
            cloud, voxel_size=args.voxel_size, plane_threshold=args.plane_threshold,
            cluster_tolerance=args.cluster_tolerance, min_cluster_size=args.min_cluster_size,
            normal_radius=args.normal_radius, parallel=args.threads == "all", **scene_kwargs(args),
        )
        if args.plot is not None:
            from manualbot.perception.plots import plot_frame

            status(bar)(f"drawing {args.plot}")
            plot_frame(cloud, frame.clusters, path=args.plot)
        if args.rerun is not None:
            status(bar)(f"recording {args.rerun}")
            record_frame(args.rerun, cloud, frame.clusters, plane=frame.plane, plane_threshold=args.plane_threshold)
    if args.json:
        out = {
            "file": str(args.cloud),
            "points": len(cloud),
            "finite_points": int(cloud.finite_mask.sum()),
            "voxels": frame.voxels,
            "plane": None if np.isnan(frame.plane).any() else [round(float(v), 9) for v in frame.plane],
            "plane_inliers": frame.plane_inliers,
            "workspace_points": frame.workspace_points,
            "timings_ms": {k: round(v * 1e3, 3) for k, v in frame.timings.items()},
            "clusters": [
                {**c.summary(), **({"vfh": [float(v) for v in c.vfh]} if args.vfh else {})} for c in frame.clusters
            ],
        }
        print_json(out)
        return 0
    print(f"{args.cloud}: {len(cloud)} points, {frame.voxels} voxels, plane inliers {frame.plane_inliers}")
    if not np.isnan(frame.plane).any():
        a, b, c, d = frame.plane
        print(f"plane: {a:+.5f} x {b:+.5f} y {c:+.5f} z {d:+.5f} = 0")
    print(f"{'cluster':>7} {'points':>7} {'centroid x, y, z [m]':>28} {'size x, y, z [m]':>24}")
    for k, c in enumerate(frame.clusters):
        size = c.bbox_max - c.bbox_min
        print(f"{k:>7} {len(c.points):>7} {c.centroid[0]:>9.4f} {c.centroid[1]:>9.4f} {c.centroid[2]:>9.4f}"
              f" {size[0]:>7.3f} {size[1]:>7.3f} {size[2]:>7.3f}")
    t = frame.timings
    print("time: " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in t.items()))
    if args.plot is not None:
        print(f"plot: {args.plot}")
    if args.rerun is not None:
        print(f"rerun recording: {args.rerun}")
    return 0
