"""``manualbot db ...`` (object databases from meshes) and ``manualbot recognize`` (objects and
their 6-DOF poses in a point-cloud frame)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from manualbot.commands.perceive import add_scene_flags, scene_kwargs
from manualbot.errors import InvalidInput

MESH_EXTENSIONS = (".obj", ".stl", ".ply")


def register(subparsers: argparse._SubParsersAction) -> None:
    db = subparsers.add_parser("db", help="object databases for recognition", description="Build object databases from meshes.")
    sub = db.add_subparsers(dest="db_command", metavar="DB_COMMAND", required=True)
    b = sub.add_parser("build", help="virtually scan every mesh of a folder into a database",
                       description="Scan each .obj/.stl/.ply mesh of MESH_DIR (label = file stem, metres) from "
                                   "viewpoints on a sphere with a Kinect-like camera and store the views' VFH/CRH.")
    b.add_argument("mesh_dir", type=Path, help="folder of meshes (.obj, .stl, .ply), one object per file")
    b.add_argument("--views", type=int, default=80, help="views per mesh (default 80)")
    b.add_argument("-o", "--output", type=Path, required=True, help="database file to write")
    b.add_argument("--scale", type=float, nargs="+", default=[1.0], metavar="S",
                   help="mesh units to metres, one factor (0.001 for millimetres) or three per-axis SX SY SZ")
    b.add_argument("--variant", nargs=4, action="append", default=[], metavar=("STEM@NAME", "SX", "SY", "SZ"),
                   help="also scan mesh STEM scaled per axis (after --scale) as model STEM@NAME, labelled STEM "
                        "(one object at several true sizes); repeatable")
    b.add_argument("--min-elevation", type=float, default=-90.0, help="lowest viewpoint elevation, degrees (default -90)")
    b.add_argument("--distance", type=float, default=1.0, help="camera distance, m (default 1.0)")
    b.add_argument("--no-noise", action="store_true", help="scan without Kinect depth noise")
    b.add_argument("--executor", choices=("local", "ray"), default="local", help="where to scan (default local)")
    b.add_argument("--ray-address", help="Ray cluster address for --executor ray (default: local)")
    b.set_defaults(run=run_db_build)
    m = sub.add_parser("meshes", help="write the built-in cup, can, box and bottle meshes to a folder")
    m.add_argument("out_dir", type=Path)
    m.add_argument("--format", choices=("stl", "obj", "ply"), default="stl")
    m.set_defaults(run=run_db_meshes)

    r = subparsers.add_parser("recognize", help="recognise objects and their 6-DOF poses in a frame",
                              description="Segment a PCD/PLY frame and match every cluster against an object database "
                                          "(VFH kNN, CRH roll, ICP, inlier verification).")
    r.add_argument("cloud", type=Path, help="frame (.pcd or .ply, metres, camera frame)")
    r.add_argument("--db", type=Path, required=True, help="database from `manualbot db build`")
    r.add_argument("-k", type=int, default=5, help="candidate views per cluster (default 5)")
    r.add_argument("--min-score", type=float, default=0.9, help="inlier fraction below which a cluster is 'unknown'")
    r.add_argument("--accept", type=float, default=0.9,
                   help="stop at the first hypothesis scoring this much (default 0.9; 1.0 verifies the best of every object)")
    r.add_argument("--json", action="store_true", help="print the detections as JSON")
    r.add_argument("--plot", type=Path, help="write a PNG of the best matches")
    add_scene_flags(r)
    r.set_defaults(run=run_recognize)


def run_db_meshes(args: argparse.Namespace) -> int:
    from manualbot.perception.meshes import standard_objects, write_mesh

    args.out_dir.mkdir(parents=True, exist_ok=True)
    for name, mesh in standard_objects().items():
        write_mesh(args.out_dir / f"{name}.{args.format}", mesh)
    print(f"wrote 4 meshes to {args.out_dir}")
    return 0


def run_db_build(args: argparse.Namespace) -> int:
    from manualbot.perception.database import build_database
    from manualbot.perception.meshes import read_mesh

    if not args.mesh_dir.is_dir():
        raise InvalidInput(f"{args.mesh_dir}: not a folder")
    files = sorted(p for p in args.mesh_dir.iterdir() if p.suffix.lower() in MESH_EXTENSIONS)
    if not files:
        raise InvalidInput(f"{args.mesh_dir}: no .obj, .stl or .ply meshes")
    if len(args.scale) not in (1, 3):
        raise InvalidInput(f"--scale takes 1 or 3 numbers, got {len(args.scale)}")
    meshes = {p.stem: read_mesh(p, scale=args.scale) for p in files}
    meshes.update(_variants(meshes, args.variant))
    t0 = time.perf_counter()
    db = build_database(meshes, views=args.views, executor=args.executor, ray_address=args.ray_address,
                        progress=sys.stderr.isatty(), min_elevation=np.radians(args.min_elevation),
                        distance=args.distance, noise=not args.no_noise)
    db.save(args.output)
    dt = time.perf_counter() - t0
    print(f"{args.output}: {len(db)} views of {len(meshes)} objects ({', '.join(meshes)}) in {dt:.2f} s")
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

    suffix = args.cloud.suffix.lower()
    if suffix not in (".pcd", ".ply"):
        raise InvalidInput(f"{args.cloud}: expected a .pcd or .ply file")
    db = ObjectDatabase.load(args.db)
    cloud = P.read_pcd(args.cloud) if suffix == ".pcd" else P.read_ply(args.cloud)
    t0 = time.perf_counter()
    scene = scene_kwargs(args)
    T = scene.pop("T_robot_camera")
    dets = recognize(cloud, db, k=args.k, min_score=args.min_score, T_robot_camera=T, gravity=T is not None,
                     search={"accept": args.accept}, **scene)
    dt = time.perf_counter() - t0
    if args.plot is not None:
        plot_matches(dets, db, str(args.plot))
    if args.json:
        print(json.dumps({"file": str(args.cloud), "database": str(args.db), "seconds": round(dt, 4),
                          "detections": [d.to_dict() for d in dets]}, indent=1))
    else:
        print(f"{args.cloud}: {len(dets)} clusters in {dt * 1000:.0f} ms")
        for d in dets:
            x, y, z = d.pose[:3, 3] if np.isfinite(d.pose).all() else (np.nan,) * 3
            print(f"  #{d.cluster:<2} {d.label:<12} score {d.score:.2f}  at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m")
    return 0
