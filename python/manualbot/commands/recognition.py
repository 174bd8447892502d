"""``manualbot db ...`` (object databases from meshes) and ``manualbot recognize`` (objects and
their 6-DOF poses in a point-cloud frame)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from manualbot.commands.common import (
    add_json, add_out, add_plot, add_rerun, add_seed, connect_ray, counter, float_range, input_file, int_range, log,
    output_file, positive_float, print_json, progress_bar, rerun_target, status,
)
from manualbot.commands.perceive import add_scene_flags, scene_kwargs
from manualbot.errors import InvalidInput
from manualbot.perception.recognition import UNKNOWN
from manualbot.tracking.hand import matrix_to_quaternion
from manualbot.viz_rerun import PosedObject, record_frame

MAX_VIEWS = 100_000

MESH_EXTENSIONS = (".obj", ".stl", ".ply")


def register(subparsers: argparse._SubParsersAction) -> None:
    db = subparsers.add_parser("db", help="object databases for recognition", description="Build object databases from meshes.")
    sub = db.add_subparsers(dest="db_command", metavar="DB_COMMAND", required=True)
    b = sub.add_parser("build", help="virtually scan every mesh of a folder into a database",
                       description="Scan each .obj/.stl/.ply mesh of MESH_DIR (label = file stem, metres) from "
                                   "viewpoints on a sphere with a Kinect-like camera and store the views' VFH/CRH.")
    b.add_argument("mesh_dir", type=Path, help="folder of meshes (.obj, .stl, .ply), one object per file")
    b.add_argument("--views", type=int_range(1, MAX_VIEWS), default=80, help=f"views per mesh, 1..{MAX_VIEWS} (default 80)")
    add_out(b, "object-database file to write", required=True)
    b.add_argument("--scale", type=positive_float, nargs="+", default=[1.0], metavar="S",
                   help="mesh units to metres, one factor (0.001 for millimetres) or three per-axis SX SY SZ (default 1)")
    b.add_argument("--variant", nargs=4, action="append", default=[], metavar=("STEM@NAME", "SX", "SY", "SZ"),
                   help="also scan mesh STEM scaled per axis (after --scale) as model STEM@NAME, labelled STEM "
                        "(one object at several true sizes); repeatable")
    b.add_argument("--min-elevation", type=float_range(-90.0, 90.0), default=-90.0,
                   help="lowest viewpoint elevation, degrees -90..90 (default -90)")
    b.add_argument("--distance", type=positive_float, default=1.0, help="camera distance, m (default 1.0)")
    b.add_argument("--no-noise", action="store_true", help="scan without Kinect depth noise")
    add_seed(b, "seed of the scan noise (mesh i uses SEED + i)")
    b.add_argument("--ray", metavar="ADDRESS",
                   help="scan one mesh per Ray task: 'local' starts Ray here, 'auto' or HOST:PORT joins a running "
                        "cluster (an unreachable one is an error); needs manualbot[distributed]")
    # Older spellings: --executor ray [--ray-address ADDRESS].
    b.add_argument("--executor", choices=("local", "ray"), default=None, help=argparse.SUPPRESS)
    b.add_argument("--ray-address", dest="ray", help=argparse.SUPPRESS)
    add_json(b, "the database summary")
    b.set_defaults(run=run_db_build)
    m = sub.add_parser("meshes", help="write the built-in cup, can, box and bottle meshes to a folder",
                       description="Write the procedural meshes (metres) that the simulation and tests use.")
    m.add_argument("out_dir", type=Path, help="folder to write <name>.<format> into (created if missing)")
    m.add_argument("--format", choices=("stl", "obj", "ply"), default="stl", help="mesh file format (default stl)")
    m.set_defaults(run=run_db_meshes)

    r = subparsers.add_parser("recognize", help="recognise objects and their 6-DOF poses in a frame",
                              description="Segment a PCD/PLY frame and match every cluster against an object database "
                                          "(VFH kNN, CRH roll, ICP, inlier verification).")
    r.add_argument("cloud", type=Path, help="frame (.pcd or .ply, metres, camera frame)")
    r.add_argument("--db", type=Path, required=True, help="database from `manualbot db build`")
    r.add_argument("-k", type=int_range(1, 1000), default=5, help="candidate views per cluster, 1..1000 (default 5)")
    r.add_argument("--min-score", type=float_range(0.0, 1.0), default=0.9,
                   help="inlier fraction 0..1 below which a cluster is 'unknown' (default 0.9)")
    r.add_argument("--accept", type=float_range(0.0, 1.0), default=0.9,
                   help="stop at the first hypothesis scoring this much (default 0.9; 1.0 verifies the best of every object)")
    add_json(r, "the detections (pose: 4x4 camera-frame matrix, m; quaternion w x y z, or x y z w with --xyzw)")
    r.add_argument("--xyzw", action="store_true",
                   help="with --json: each detection's quaternion in ROS / tf order x y z w (default w x y z)")
    add_plot(r, "write a PNG of the best matches to PATH")
    add_rerun(r, "the frame: its points, the clusters with their labels and the posed objects")
    add_scene_flags(r)
    r.set_defaults(run=run_recognize)


def run_db_meshes(args: argparse.Namespace) -> int:
    from manualbot.perception.meshes import standard_objects, write_mesh

    if args.out_dir.exists() and not args.out_dir.is_dir():
        raise InvalidInput(f"{args.out_dir}: is a file, expected a folder")
    args.out_dir.mkdir(parents=True, exist_ok=True)
    meshes = standard_objects()
    for name, mesh in meshes.items():
        write_mesh(args.out_dir / f"{name}.{args.format}", mesh)
    print(f"wrote {len(meshes)} meshes ({', '.join(meshes)}) to {args.out_dir}")
    return 0


def run_db_build(args: argparse.Namespace) -> int:
    from manualbot.perception.database import DescriptorSettings, ObjectDatabase, build_database
    from manualbot.perception.meshes import read_mesh

    if not args.mesh_dir.is_dir():
        raise InvalidInput(f"{args.mesh_dir}: not a folder")
    output_file(args.out, "database file")
    files = sorted(p for p in args.mesh_dir.iterdir() if p.suffix.lower() in MESH_EXTENSIONS)
    if not files:
        raise InvalidInput(f"{args.mesh_dir}: no .obj, .stl or .ply meshes")
    if len(args.scale) not in (1, 3):
        raise InvalidInput(f"--scale takes 1 or 3 numbers, got {len(args.scale)}")
    meshes = {p.stem: read_mesh(p, scale=args.scale) for p in files}
    meshes.update(_variants(meshes, args.variant))
    scan = {"min_elevation": float(np.radians(args.min_elevation)), "distance": args.distance, "noise": not args.no_noise}
    ray_address = args.ray if args.ray is not None else ("local" if args.executor == "ray" else None)
    t0 = time.perf_counter()
    if ray_address is None:
        db = ObjectDatabase(DescriptorSettings())
        total = len(meshes) * args.views
        with progress_bar(args, total, "db build", "view") as bar:
            update = counter(bar)
            for i, (label, mesh) in enumerate(meshes.items()):
                bar.set_postfix_str(label)
                db.add_mesh(label, mesh, views=args.views, seed=args.seed + i, **scan,
                            progress=lambda done, _n, base=i * args.views: update(base + done, total))
                log.info(f"{label}: {args.views} views scanned")
    else:
        ray = connect_ray(ray_address)
        try:
            with progress_bar(args, None, "db build (ray)", "mesh") as bar:
                status(bar)(f"scanning {len(meshes)} meshes on Ray")
                db = build_database(meshes, views=args.views, executor="ray", seed=args.seed, progress=False, **scan)
        finally:
            ray.shutdown()
    db.save(args.out)
    dt = time.perf_counter() - t0
    labels = sorted(set(db.labels))
    if args.json:
        print_json({"database": str(args.out), "views": len(db), "objects": list(meshes), "labels": labels,
                    "seconds": round(dt, 3), "scale": args.scale})
    else:
        print(f"{args.out}: {len(db)} views of {len(meshes)} objects ({', '.join(meshes)}) in {dt:.2f} s")
    return 0


def _variants(meshes: dict, specs: list[list[str]]) -> dict:
    """``{STEM@NAME: mesh STEM scaled per axis}`` from ``--variant`` values."""
    from manualbot.perception.meshes import Mesh
    from manualbot.perception.recognition import VARIANT_SEPARATOR

    out = {}
    for name, *factors in specs:
        stem, sep, variant = name.partition(VARIANT_SEPARATOR)
        if not sep or not variant:
            raise InvalidInput(f"--variant {name}: expected STEM{VARIANT_SEPARATOR}NAME, e.g. can{VARIANT_SEPARATOR}tall")
        if stem not in meshes:
            raise InvalidInput(f"--variant {name}: no mesh {stem!r} in the folder (have {', '.join(meshes)})")
        try:
            f = np.array([float(v) for v in factors])
        except ValueError as e:
            raise InvalidInput(f"--variant {name}: scale factors must be numbers, got {factors}") from e
        if not (np.isfinite(f).all() and (f > 0).all()):
            raise InvalidInput(f"--variant {name}: scale factors must be finite and > 0, got {factors}")
        m = meshes[stem]
        out[name] = Mesh(m.vertices * f, m.faces, name)
    return out


def run_recognize(args: argparse.Namespace) -> int:
    from manualbot import perception as P
    from manualbot.perception.database import ObjectDatabase
    from manualbot.perception.recognition import plot_matches, recognize

    input_file(args.cloud, "point-cloud file")
    input_file(args.db, "object-database file")
    if args.plot is not None:
        output_file(args.plot, "PNG")
    rerun_target(args.rerun)
    suffix = args.cloud.suffix.lower()
    if suffix not in (".pcd", ".ply"):
        raise InvalidInput(f"{args.cloud}: expected a .pcd or .ply file")
    db = ObjectDatabase.load(args.db)
    cloud = P.read_pcd(args.cloud) if suffix == ".pcd" else P.read_ply(args.cloud)
    t0 = time.perf_counter()
    scene = scene_kwargs(args)
    T = scene.pop("T_robot_camera")
    with progress_bar(args, None, "recognize", "step") as bar:
        status(bar)(f"segmenting {len(cloud)} points and matching against {len(db)} views")
        dets = recognize(cloud, db, k=args.k, min_score=args.min_score, T_robot_camera=T, gravity=T is not None,
                         search={"accept": args.accept}, **scene)
    dt = time.perf_counter() - t0
    if args.plot is not None:
        plot_matches(dets, db, str(args.plot))
    if args.rerun is not None:
        record_frame(args.rerun, cloud, dets, labels=[f"{d.label} {d.score:.2f}" for d in dets],
                     detections=[PosedObject.around(d.label, d.pose, d.points, d.score) for d in dets if d.label != UNKNOWN])
    if args.json:
        order = "xyzw" if args.xyzw else "wxyz"
        print_json({"file": str(args.cloud), "database": str(args.db), "seconds": round(dt, 4),
                    "frame": "camera (x right, y down, z forward; m)", "quaternion_order": order,
                    "detections": [{**d.to_dict(), "quaternion": pose_quaternion(d.pose, order)} for d in dets]}, indent=1)
    else:
        print(f"{args.cloud}: {len(dets)} clusters in {dt * 1000:.0f} ms")
        for d in dets:
            x, y, z = d.pose[:3, 3] if np.isfinite(d.pose).all() else (np.nan,) * 3
            print(f"  #{d.cluster:<2} {d.label:<12} score {d.score:.2f}  at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m")
    return 0


def pose_quaternion(pose: np.ndarray, order: str) -> list[float] | None:
    """The rotation of a 4x4 pose as a unit quaternion, ``wxyz`` (scalar first) or ``xyzw`` (ROS)."""
    if not np.isfinite(pose).all():
        return None
    q = matrix_to_quaternion(pose[None, :3, :3])[0]
    return [float(v) for v in (q[[1, 2, 3, 0]] if order == "xyzw" else q)]
