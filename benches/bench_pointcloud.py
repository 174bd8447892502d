"""manualbot's point-cloud stages side by side with Open3D (and PCL 1.13 when built), one frame.

    python benches/bench_pointcloud.py [--quick] [--threads N] [--scene NAME.pcd] [--no-pcl]

Same real frame (../shared/data/pointclouds), same parameters as the PCL reference (5 mm voxel,
1 cm plane, 2 cm clusters, 3 cm normals), in one process: voxel grid, RANSAC plane, Euclidean
clustering (Open3D: DBSCAN with min_points=1, which gives the same clusters), normals per
cluster, VFH per cluster (Open3D has none; its FPFH is shown for scale), the whole frame to
clusters with VFH, clustering at full resolution, point-to-plane ICP on the reference
cluster, and generalized ICP on it from the bare clouds (covariances estimated in the call;
small_gicp too when installed, under the same 1e-8 convergence criteria). When ``benches/build_pcl_bench.sh`` has built ``benches/pcl_stage_timing`` (needs
Debian's libpcl-dev) it is run on the same frame and its medians are added. Default: one core.
Open3D comes with the ``bench`` extra (``pip install -e .[bench]``; its import needs the Debian
package libusb-1.0-0).
Prints a table; the last line is one JSON object with medians (ms) and ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from datapath import data_root

ROOT = Path(__file__).resolve().parents[1]
DATA = data_root() / "pointclouds"


def parse() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="few repetitions, skip the slow peer runs")
    ap.add_argument("--threads", type=int, default=1, help="threads for every library (default 1)")
    ap.add_argument("--scene", default="milk_cartoon_all_small_clorox.pcd")
    ap.add_argument("--no-pcl", action="store_true", help="do not run the PCL program even if built")
    return ap.parse_args()


ARGS = parse()
for _v in ("OMP_NUM_THREADS", "RAYON_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_v] = str(ARGS.threads)
if ARGS.threads == 1 and hasattr(os, "sched_setaffinity"):
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except OSError:
        pass

import numpy as np  # noqa: E402

from manualbot import perception as P  # noqa: E402

try:
    import open3d as o3d  # noqa: E402

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
except ImportError:  # the bench extra is not installed
    o3d = None


def timeit(fn, reps: int) -> tuple[float, object]:
    out = fn()  # warm-up
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts) * 1e3, out


def main() -> int:
    reps = 3 if ARGS.quick else 15
    par = ARGS.threads > 1
    cloud = P.read_pcd(DATA / ARGS.scene)
    raw = cloud.points
    finite = raw[np.isfinite(raw).all(axis=1)]
    ref = DATA / "reference" / ("milk_cartoon_leaf5mm" if "milk" in ARGS.scene else "mosd_test45_leaf5mm")
    rows: dict[str, dict[str, float | None]] = {}

    def row(name: str, mb: float, peer: float | None, note: str = "") -> None:
        rows[name] = {"manualbot_ms": round(mb, 4), "open3d_ms": None if peer is None else round(peer, 4)}
        if note:
            rows[name]["note"] = note  # type: ignore[assignment]

    # stages (manualbot)
    t_vox, vox = timeit(lambda: P.voxel_down_sample(raw, 0.005), reps)
    t_pl, (coef, inl) = timeit(lambda: P.segment_plane(vox, 0.01, 1000), reps)
    objects = np.delete(vox, inl, axis=0)
    t_cl, clusters = timeit(lambda: P.euclidean_clusters(objects, 0.02, 100), reps)
    cpts = [objects[c] for c in clusters]
    t_n, normals = timeit(lambda: [P.estimate_normals(c, radius=0.03, parallel=par)[0] for c in cpts], reps)
    t_vfh, _ = timeit(lambda: [P.vfh(c, n) for c, n in zip(cpts, normals, strict=True)], reps)
    t_frame, frame = timeit(lambda: P.segment_frame(cloud, parallel=par), reps)
    t_full, full = timeit(lambda: P.euclidean_clusters(finite, 0.02, 100), max(1, reps // 3))
    tgt = P.read_pcd(ref / "icp_target.pcd").points
    src = P.read_pcd(ref / "icp_source_resampled.pcd").points
    tn = P.estimate_normals(tgt, radius=0.03)[0]
    t_icp, icp = timeit(lambda: P.icp(src, tgt, 0.05, "point_to_plane", 50, target_normals=tn), reps)
    # generalized ICP from the bare clouds (both estimate the surface covariances in the call)
    t_gicp, gicp = timeit(lambda: P.icp(src, tgt, 0.05, "generalized", 50), reps)

    o = {}
    if o3d is not None:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(finite.astype(np.float64)))
        o["voxel"], ov = timeit(lambda: pc.voxel_down_sample(0.005), reps)
        o["plane"], (_, oinl) = timeit(lambda: ov.segment_plane(0.01, 3, 1000, probability=0.99), reps)
        obj = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(objects.astype(np.float64)))
        o["cluster"], lab = timeit(lambda: np.asarray(obj.cluster_dbscan(0.02, 1)), reps)
        o3c = [o3d.geometry.PointCloud(o3d.utility.Vector3dVector(c.astype(np.float64))) for c in cpts]
        param = o3d.geometry.KDTreeSearchParamRadius(0.03)

        def o3_normals() -> None:
            for c in o3c:
                c.estimate_normals(param, fast_normal_computation=False)
                c.orient_normals_towards_camera_location(np.zeros(3))

        o["normals"], _ = timeit(o3_normals, reps)
        fparam = o3d.geometry.KDTreeSearchParamRadius(0.03)
        o["fpfh"], _ = timeit(lambda: [o3d.pipelines.registration.compute_fpfh_feature(c, fparam) for c in o3c], reps)

        def o3_frame() -> None:
            v = pc.voxel_down_sample(0.005)
            _, pi = v.segment_plane(0.01, 3, 1000, probability=0.99)
            rest = v.select_by_index(pi, invert=True)
            labels = np.asarray(rest.cluster_dbscan(0.02, 1))
            for k in range(labels.max() + 1 if len(labels) else 0):
                idx = np.flatnonzero(labels == k)
                if len(idx) >= 100:
                    c = rest.select_by_index(idx)
                    c.estimate_normals(param)
                    c.orient_normals_towards_camera_location(np.zeros(3))

        o["frame"], _ = timeit(o3_frame, reps)
        if not ARGS.quick:
            o["cluster_full"], _ = timeit(lambda: np.asarray(pc.cluster_dbscan(0.02, 1)), 1)
        ot = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(tgt.astype(np.float64)))
        ot.normals = o3d.utility.Vector3dVector(tn.astype(np.float64))
        osrc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src.astype(np.float64)))
        est = o3d.pipelines.registration.TransformationEstimationPointToPlane()
        crit = o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=50)
        o["icp"], _ = timeit(lambda: o3d.pipelines.registration.registration_icp(osrc, ot, 0.05, np.eye(4), est, crit), reps)

        def o3_gicp() -> None:
            s3 = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src.astype(np.float64)))
            t3 = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(tgt.astype(np.float64)))
            o3d.pipelines.registration.registration_generalized_icp(
                s3, t3, 0.05, np.eye(4), o3d.pipelines.registration.TransformationEstimationForGeneralizedICP(), crit)

        o["gicp"], _ = timeit(o3_gicp, reps)
        sizes = np.bincount(lab[lab >= 0])
        same_clusters = sorted(sizes[sizes >= 100].tolist(), reverse=True) == [len(c) for c in clusters]
    else:
        same_clusters = None

    row("voxel 5 mm (raw frame)", t_vox, o.get("voxel"))
    row("RANSAC plane", t_pl, o.get("plane"))
    row("Euclidean clusters", t_cl, o.get("cluster"), "Open3D DBSCAN min_points=1")
    row("normals r=3 cm (all clusters)", t_n, o.get("normals"))
    row("VFH (all clusters)", t_vfh, o.get("fpfh"), "Open3D has no VFH: its FPFH shown")
    row("frame to clusters + VFH", t_frame, o.get("frame"), "Open3D chain without a descriptor")
    row("clustering, full resolution", t_full, o.get("cluster_full"))
    row("ICP point-to-plane (ref cluster)", t_icp, o.get("icp"))
    row("GICP (ref cluster, bare clouds)", t_gicp, o.get("gicp"))

    # small_gicp (bench extra), the fast GICP peer, under the same strict criteria
    try:
        import small_gicp  # noqa: PLC0415
    except ImportError:
        small_gicp = None
    if small_gicp is not None:
        t64, s64 = tgt.astype(np.float64), src.astype(np.float64)
        # downsampling below the 5 mm spacing keeps every point; no threads
        t_sg, _ = timeit(lambda: small_gicp.align(t64, s64, registration_type="GICP", downsampling_resolution=0.001,
                                                  max_correspondence_distance=0.05, num_threads=1, max_iterations=50,
                                                  rotation_epsilon=1e-8, translation_epsilon=1e-8), reps)
        rows["GICP (ref cluster, bare clouds)"]["small_gicp_ms"] = round(t_sg, 4)
        rows["GICP (ref cluster, bare clouds)"]["ratio_small_gicp"] = round(t_sg / t_gicp, 2)

    pcl: dict[str, float] = {}
    exe = ROOT / "benches" / "pcl_stage_timing"
    if exe.exists() and not ARGS.no_pcl:
        r = subprocess.run([str(exe), str(DATA / ARGS.scene), str(5 if ARGS.quick else 15), str(ref / "icp_target.pcd"),
                            str(ref / "icp_source_resampled.pcd")], capture_output=True, text=True, check=False)
        if r.returncode == 0:
            pcl = json.loads(r.stdout.strip().splitlines()[-1])
        else:
            print(f"pcl_stage_timing failed: {r.stderr.strip()[:300]}", file=sys.stderr)
    pcl_keys = {"voxel 5 mm (raw frame)": "voxel", "RANSAC plane": "plane", "Euclidean clusters": "cluster",
                "normals r=3 cm (all clusters)": "normals", "VFH (all clusters)": "vfh",
                "frame to clusters + VFH": "frame", "clustering, full resolution": "cluster_full",
                "ICP point-to-plane (ref cluster)": "icp", "GICP (ref cluster, bare clouds)": "gicp"}
    print(f"scene {ARGS.scene}: {len(raw)} points, {len(finite)} finite; threads {ARGS.threads}; reps {reps}")
    print(f"manualbot: {len(vox)} voxels, {len(inl)} plane inliers, {len(clusters)} clusters {[len(c) for c in clusters]}, "
          f"full-res clusters {len(full)}; ICP {icp.iterations} it, rmse {icp.inlier_rmse * 1e3:.3f} mm; "
          f"GICP {gicp.iterations} it, rmse {gicp.inlier_rmse * 1e3:.3f} mm")
    if same_clusters is not None:
        print(f"Open3D DBSCAN gives the same cluster sizes: {same_clusters}")
    print(f"{'stage':<34} {'manualbot ms':>12} {'Open3D ms':>10} {'x faster':>9} {'PCL ms':>9} {'x faster':>9}")
    for name, r in rows.items():
        p = pcl.get(pcl_keys[name])
        if p is not None:
            r["pcl_ms"] = round(p, 4)
            r["ratio_pcl"] = round(p / r["manualbot_ms"], 2)
        if r["open3d_ms"] is not None:
            r["ratio_open3d"] = round(r["open3d_ms"] / r["manualbot_ms"], 2)
        fmt = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
        print(f"{name:<34} {r['manualbot_ms']:>12.3f} {fmt(r['open3d_ms']):>10} {fmt(r.get('ratio_open3d')):>9} "
              f"{fmt(r.get('pcl_ms')):>9} {fmt(r.get('ratio_pcl')):>9}")
    g = rows["GICP (ref cluster, bare clouds)"]
    if "small_gicp_ms" in g:
        print(f"GICP: small_gicp {g['small_gicp_ms']:.3f} ms ({g['ratio_small_gicp']:.2f}x manualbot's time)")
    summary = {
        "bench": "pointcloud", "scene": ARGS.scene, "threads": ARGS.threads, "reps": reps,
        "open3d": None if o3d is None else o3d.__version__, "pcl": bool(pcl),
        "voxels": len(vox), "plane_inliers": int(len(inl)), "cluster_sizes": [len(c) for c in clusters],
        "stages": rows,
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
