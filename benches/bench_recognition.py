"""Object recognition benchmark: virtual scanning, database build, recognition + pose per frame.

    python benches/bench_recognition.py [--quick] [--views 80] [--frames 10]

1. **scan**: one 640×480 Kinect view of the cup by ray casting — manualbot (parry BVH, rays in
   the projected bounding box) against Open3D's ``RaycastingScene`` on the same rays.
2. **database build**: seconds per view of ``build_database`` (scan + voxel + normals + VFH +
   CRH), the four standard objects.
3. **matching + pose per frame** of 4 objects on a table (noisy synthetic Kinect frames),
   on the already segmented clusters: manualbot's ``recognize_frame`` (VFH kNN, CRH rolls,
   ranking, ICP, verification; one Rust call, clusters in parallel) against the Open3D recipe
   for the same job — per cluster and per object model FPFH + RANSAC feature matching, then
   point-to-plane ICP, best fitness wins — on the same clusters. Top-1 accuracy and median pose
   error of both are shown. (Thesis: matching 5 ms + pose 981 ms per frame; target <= 10 ms.)
4. **whole frame**: manualbot's ``recognize`` (``segment_frame`` + the above) against Open3D's
   voxel grid + RANSAC plane + DBSCAN clustering of the same frame plus its recognition above.
5. **histogram kNN**: exact chi-squared / L1 / L2 / Hellinger kNN of a cluster's VFH in the
   database (kd-tree over the histograms, ``ObjectDatabase.knn``) against a brute-force scan in
   Rust and in numpy, at the database's size and at ``--big`` views (held-out views as queries).

Open3D comes with the ``bench`` extra. Prints a table; the last line is one JSON object with
medians (ms) and ratios.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from manualbot import _core  # noqa: E402
from manualbot.perception import meshes as M  # noqa: E402
from manualbot.perception import segment_frame  # noqa: E402
from manualbot.perception.database import build_database  # noqa: E402
from manualbot.perception.recognition import recognize, recognize_frame  # noqa: E402

try:
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
except ImportError:
    o3d = None


def timeit(fn, reps: int) -> tuple[float, object]:
    out, ts = None, []
    for _ in range(reps):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def table() -> M.Mesh:
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    return M.Mesh(v, np.array([[0, 1, 2], [0, 2, 3]]), "table")


def frames(n: int, seed: int = 7):
    """``n`` frames of the four objects (shuffled places, random yaw, random elevated camera)."""
    rng = np.random.default_rng(seed)
    objs = M.standard_objects()
    for f in range(n):
        order = rng.permutation(list(objs))
        ang = rng.uniform(0, 2 * np.pi) + np.arange(4) * np.pi / 2
        parts, truth = [table()], []
        for i, label in enumerate(order):
            yaw = rng.uniform(-np.pi, np.pi)
            T = np.eye(4)
            T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
            T[:2, 3] = 0.21 * np.array([np.cos(ang[i]), np.sin(ang[i])])
            parts.append(objs[label].transformed(T))
            truth.append((str(label), T))
        el, az = rng.uniform(0.55, 0.9), rng.uniform(-np.pi, np.pi)
        Twc = M.look_at(1.05 * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]), np.zeros(3))
        pts = M.scan_poses(M.merge(parts), Twc, seed=f)[0].points
        yield pts, [(lab, np.linalg.inv(Twc) @ T) for lab, T in truth]


def frame_times(db, pts: np.ndarray, cpu_reps: int = 1) -> tuple:
    """One frame's ``(frame, detections, whole-frame detections, seconds)``: ``match`` (matching
    + pose of the segmented clusters), ``match_cpu`` (the same on one thread, CPU time: what the
    frame costs on an idle machine, whatever else shares the cores), ``whole`` (segmentation +
    recognition), ``whole_cpu`` (the same on one thread, CPU time) and ``segment`` (the frame
    pipeline alone, ``segment_frame``). CPU times are the least of ``cpu_reps`` runs."""
    t = time.perf_counter()
    frame = segment_frame(pts, voxel_size=db.settings.voxel_size, normal_radius=db.settings.normal_radius)
    times = {"segment": time.perf_counter() - t}
    t = time.perf_counter()
    dets = recognize_frame(frame, db)
    times["match"] = time.perf_counter() - t
    times["match_cpu"] = cpu_time(lambda: recognize_frame(frame, db, parallel=False), cpu_reps)
    t = time.perf_counter()
    whole = recognize(pts, db)
    times["whole"] = time.perf_counter() - t
    times["whole_cpu"] = cpu_time(lambda: recognize(pts, db, parallel=False, search={"parallel": False}), cpu_reps)
    return frame, dets, whole, times


def cpu_time(fn, reps: int) -> float:
    """The least CPU time (s) of ``reps`` calls of ``fn``."""
    out = []
    for _ in range(reps):
        c = time.process_time()
        fn()
        out.append(time.process_time() - c)
    return min(out)


def window_rays(mesh: M.Mesh, T: np.ndarray, cam: M.Camera) -> np.ndarray:
    """The rays manualbot casts (bounding-box window), as Open3D's ``(N, 6)`` in the mesh frame."""
    lo, hi = mesh.bounds
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    q = (corners - T[:3, 3]) @ T[:3, :3]
    u, v = cam.fx * q[:, 0] / q[:, 2] + cam.cx, cam.fy * q[:, 1] / q[:, 2] + cam.cy
    u0, u1 = int(max(0, np.floor(u.min()) - 1)), int(min(cam.width, np.ceil(u.max()) + 2))
    v0, v1 = int(max(0, np.floor(v.min()) - 1)), int(min(cam.height, np.ceil(v.max()) + 2))
    uu, vv = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1))
    d = np.stack([(uu.ravel() - cam.cx) / cam.fx, (vv.ravel() - cam.cy) / cam.fy, np.ones(uu.size)], axis=1)
    dirs = d @ T[:3, :3].T
    return np.hstack([np.broadcast_to(T[:3, 3], dirs.shape), dirs]).astype(np.float32)


def o3d_recognize(clusters, models: dict, voxel: float = 0.005):
    """Open3D: FPFH + RANSAC against each model, point-to-plane ICP; best fitness per cluster."""
    out = []
    feats = {}
    for lab, (p, n) in models.items():
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p.astype(np.float64)))
        pc = pc.voxel_down_sample(voxel)
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel * 2, max_nn=30))
        feats[lab] = (pc, o3d.pipelines.registration.compute_fpfh_feature(pc, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100)))
    for c in clusters:
        src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(c.points.astype(np.float64)))
        src.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel * 2, max_nn=30))
        fs = o3d.pipelines.registration.compute_fpfh_feature(src, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
        best = (-1.0, "", np.eye(4))
        for lab, (tgt, ft) in feats.items():
            r = o3d.pipelines.registration.registration_ransac_based_on_feature_matching(
                src, tgt, fs, ft, True, 1.5 * voxel,
                o3d.pipelines.registration.TransformationEstimationPointToPoint(False), 3,
                [o3d.pipelines.registration.CorrespondenceCheckerBasedOnEdgeLength(0.9),
                 o3d.pipelines.registration.CorrespondenceCheckerBasedOnDistance(1.5 * voxel)],
                o3d.pipelines.registration.RANSACConvergenceCriteria(100000, 0.999))
            icp = o3d.pipelines.registration.registration_icp(
                src, tgt, 0.008, r.transformation, o3d.pipelines.registration.TransformationEstimationPointToPlane())
            if icp.fitness > best[0]:
                best = (icp.fitness, lab, np.linalg.inv(icp.transformation))
        out.append((best[1], best[2], c.points))
    return out


def score(results, truth, pose_error) -> tuple[int, list]:
    correct, errs = 0, []
    for lab, T in truth:
        lab_d, pose, pts = min(results, key=lambda r: np.linalg.norm(r[2].mean(0) - T[:3, 3]))
        if lab_d == lab:
            correct += 1
            errs.append(pose_error(lab, pose, T))
    return correct, errs


def knn_rows(db, big: int, reps: int, res: dict) -> list[tuple[str, str, str]]:
    """Exact VFH kNN: kd-tree index vs brute force (Rust, numpy), at the database's size and at
    ``big`` views (the four objects scanned from ``big / 4`` viewpoints each, noise on)."""
    rows = []
    queries = build_database(M.standard_objects(), views=8, min_elevation=0.0, seed=99).vfh  # held out

    def numpy_chi2(h: np.ndarray, q: np.ndarray) -> np.ndarray:
        a, b = q[None].astype(np.float64), h.astype(np.float64)
        s = a + b
        return np.where(s > 0, (a - b) ** 2 / np.where(s > 0, s, 1.0), 0.0).sum(axis=1)

    big_db = build_database(M.standard_objects(), views=big // 4, min_elevation=0.0, seed=5)
    for name, d in (("db", db), ("big", big_db)):
        for metric in ("chi_squared", "l1", "l2", "hellinger"):
            index = d.histogram_index(metric)
            h = np.ascontiguousarray(d.vfh, np.float32)
            for q in queries[:3]:
                a = index.knn(q, 5)
                b = _core._hist_knn_brute(h, q, 5, metric)
                assert np.array_equal(a[0], b[0]) and np.allclose(a[1], b[1], rtol=0, atol=0), metric
            t_idx, _ = timeit(lambda: [index.knn(q, 5) for q in queries], reps)
            t_bf, _ = timeit(lambda: [_core._hist_knn_brute(h, q, 5, metric) for q in queries], reps)
            n = len(queries)
            res[f"knn_{name}_{metric}_index_us"] = t_idx / n * 1e6
            res[f"knn_{name}_{metric}_brute_us"] = t_bf / n * 1e6
            note = f"brute force in Rust {t_bf / n * 1e6:.0f} us (x{t_bf / t_idx:.1f})"
            if metric == "chi_squared":
                t_np, _ = timeit(lambda: [np.argsort(numpy_chi2(h, q))[:5] for q in queries], reps)
                res[f"knn_{name}_chi_squared_numpy_us"] = t_np / n * 1e6
                note += f", numpy {t_np / n * 1e6:.0f} us"
            rows.append((f"kNN k=5 {metric}, {len(d)} views (kd-tree)", f"{t_idx / n * 1e6:.1f} us", note))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--views", type=int, default=80, help="views per object in the database (default 80)")
    ap.add_argument("--frames", type=int, default=10, help="frames of 4 objects (default 10)")
    ap.add_argument("--big", type=int, default=20000, help="views of the large kNN database (default 20000)")
    args = ap.parse_args()
    if args.quick:
        args.views, args.frames, args.big = 20, 3, 2000
    from test_recognition import _pose_error

    reps = 3 if args.quick else 10
    cam = M.Camera.kinect()
    cup = M.cup()
    T = M.sphere_viewpoints(1, 1.0, (0, 0, 0.05), 0.6, 0.6)[0]
    t_scan, view = timeit(lambda: M.scan_poses(cup, T, noise=False)[0], reps)
    res: dict[str, float] = {"scan_view_ms": t_scan * 1e3}
    rows = [("scan one view (cup, 640x480 window)", f"{t_scan * 1e3:.2f} ms", f"{len(view.points)} hits")]
    if o3d is not None:
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.t.geometry.TriangleMesh(
            o3d.core.Tensor(cup.vertices.astype(np.float32)), o3d.core.Tensor(cup.faces.astype(np.int32))))
        rays = o3d.core.Tensor(window_rays(cup, T, cam))
        t_o3d, hit = timeit(lambda: scene.cast_rays(rays)["t_hit"].numpy(), reps)
        res["open3d_scan_view_ms"] = t_o3d * 1e3
        res["scan_ratio_open3d_over_manualbot"] = t_o3d / t_scan
        rows.append(("  Open3D RaycastingScene, same rays (scene prebuilt)", f"{t_o3d * 1e3:.2f} ms", f"{int(np.isfinite(hit).sum())} hits"))

        def o3d_with_build() -> np.ndarray:
            sc = o3d.t.geometry.RaycastingScene()
            sc.add_triangles(o3d.t.geometry.TriangleMesh(
                o3d.core.Tensor(cup.vertices.astype(np.float32)), o3d.core.Tensor(cup.faces.astype(np.int32))))
            return sc.cast_rays(o3d.core.Tensor(window_rays(cup, T, cam)))["t_hit"].numpy()

        t_o3d_b, _ = timeit(o3d_with_build, reps)
        res["open3d_scan_view_with_build_ms"] = t_o3d_b * 1e3
        rows.append(("  Open3D, scene built per call (as manualbot)", f"{t_o3d_b * 1e3:.2f} ms", ""))
        poses = M.sphere_viewpoints(80, 1.0, (0, 0, 0.05))
        t80, _ = timeit(lambda: M.scan_poses(cup, poses, noise=True), max(1, reps // 3))
        res["scan_80_views_ms"] = t80 * 1e3
        rows.append(("scan 80 views in one call (noise on)", f"{t80 * 1e3:.1f} ms", f"{t80 / 80 * 1e3:.2f} ms/view"))

    t0 = time.perf_counter()
    db = build_database(M.standard_objects(), views=args.views, min_elevation=0.0)
    t_db = time.perf_counter() - t0
    res["db_build_per_view_ms"] = t_db / len(db) * 1e3
    rows.append((f"database build ({len(db)} views)", f"{t_db:.2f} s", f"{t_db / len(db) * 1e3:.2f} ms/view"))

    ours, whole, theirs, theirs_seg, n_obj, c_ours, c_o3d, e_ours, e_o3d = [], [], [], [], 0, 0, 0, [], []
    icp_runs, hyps, cpu = [], [], []
    db.recognizer()  # models prepared once (as a long-running process does)
    for pts, truth in frames(args.frames):
        frame, dets, dets_whole, times = frame_times(db, pts)
        ours.append(times["match"])
        cpu.append(times["match_cpu"])
        whole.append(times["whole"])
        assert [d.label for d in dets_whole] == [d.label for d in dets]
        icp_runs += [d.icp_runs for d in dets]
        hyps += [d.hypotheses for d in dets]
        n_obj += len(truth)
        c, e = score([(d.label, d.pose, d.points) for d in dets], truth, _pose_error)
        c_ours, e_ours = c_ours + c, e_ours + e
        if o3d is not None:
            t = time.perf_counter()
            pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[np.isfinite(pts).all(axis=1)].astype(np.float64)))
            pc = pc.voxel_down_sample(0.005)
            _, inl = pc.segment_plane(0.01, 3, 1000)
            rest = pc.select_by_index(inl, invert=True)
            rest.cluster_dbscan(eps=0.02, min_points=5)
            theirs_seg.append(time.perf_counter() - t)
            t = time.perf_counter()
            r = o3d_recognize(frame.clusters, db.models)
            theirs.append(time.perf_counter() - t)
            c, e = score(r, truth, _pose_error)
            c_o3d, e_o3d = c_o3d + c, e_o3d + e
    med = statistics.median(ours)
    med_whole = statistics.median(whole)
    res["match_pose_frame_ms"] = med * 1e3
    res["match_pose_frame_cpu_one_thread_ms"] = statistics.median(cpu) * 1e3
    res["recognize_frame_ms"] = med_whole * 1e3
    res["top1_manualbot"] = c_ours / n_obj
    me = np.median(np.array(e_ours), axis=0) if e_ours else (np.nan, np.nan)
    res["median_error_mm_manualbot"], res["median_error_deg_manualbot"] = float(me[0] * 1e3), float(me[1])
    res["icp_runs_per_cluster"] = float(np.mean(icp_runs))
    rows.append((f"matching + pose, frame of 4, segmented ({args.frames} frames)", f"{med * 1e3:.2f} ms",
                 f"top-1 {c_ours / n_obj:.2f}, {me[0] * 1e3:.2f} mm / {me[1]:.2f} deg; "
                 f"{np.mean(hyps):.0f} hypotheses, {np.mean(icp_runs):.1f} ICP runs per cluster"))
    rows.append(("  the same on one thread, CPU time", f"{statistics.median(cpu) * 1e3:.2f} ms", "load-independent"))
    if theirs:
        m2 = statistics.median(theirs)
        me2 = np.median(np.array(e_o3d), axis=0) if e_o3d else (np.nan, np.nan)
        res["open3d_match_pose_frame_ms"] = m2 * 1e3
        res["match_pose_ratio_open3d_over_manualbot"] = m2 / med
        res["top1_open3d"] = c_o3d / n_obj
        res["median_error_mm_open3d"], res["median_error_deg_open3d"] = float(me2[0] * 1e3), float(me2[1])
        rows.append(("  Open3D FPFH+RANSAC+ICP per model (same clusters)", f"{m2 * 1e3:.1f} ms",
                     f"top-1 {c_o3d / n_obj:.2f}, {me2[0] * 1e3:.2f} mm / {me2[1]:.2f} deg"))
    rows.append(("whole frame: segment_frame + matching + pose", f"{med_whole * 1e3:.2f} ms", ""))
    if theirs:
        m3 = statistics.median([a + b for a, b in zip(theirs, theirs_seg, strict=True)])
        res["open3d_recognize_frame_ms"] = m3 * 1e3
        res["recognize_ratio_open3d_over_manualbot"] = m3 / med_whole
        rows.append(("  Open3D voxel + plane + DBSCAN, then the above", f"{m3 * 1e3:.1f} ms", ""))
    rows += knn_rows(db, args.big, reps, res)
    w = max(len(r[0]) for r in rows)
    print(f"{'stage':<{w}}  {'median':>10}  notes")
    for a, b, c in rows:
        print(f"{a:<{w}}  {b:>10}  {c}")
    print(json.dumps({k: round(v, 4) for k, v in res.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
