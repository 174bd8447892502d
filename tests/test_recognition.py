"""Object recognition and 6-DOF pose: meshes, virtual scanning, the object database,
recognition on synthetic scenes (scanned with Kinect noise) and on real PCL data, and the CLI."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from manualbot.cli import main
from manualbot.errors import FileFormatError, InvalidInput, InvalidParameter, LibraryFormatError
from manualbot.perception import read_pcd, write_pcd
from manualbot.perception import meshes as M
from manualbot.perception.database import DescriptorSettings, ObjectDatabase, build_database, describe_view
from manualbot.perception.recognition import UNKNOWN, crh_rolls, recognize, recognize_cluster
from conftest import DATA as DATA_ROOT
from conftest import missing_reason

DATA = DATA_ROOT / "pointclouds"
VIEWS = 30  # per object, upper hemisphere (the scenes' camera looks down at a table)


@pytest.fixture(scope="module")
def db() -> ObjectDatabase:
    return build_database(M.standard_objects(), views=VIEWS, min_elevation=0.0)


def _edge_counts(mesh: M.Mesh) -> np.ndarray:
    e = np.sort(mesh.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return counts


def _table() -> M.Mesh:
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    return M.Mesh(v, np.array([[0, 1, 2], [0, 2, 3]]), "table")


def _pose_error(label: str, est: np.ndarray, true: np.ndarray) -> tuple[float, float]:
    """Error of the object's bounding-box centre (m) and rotation error (deg) modulo the
    object's symmetries (a box upside down is the same box)."""
    lo, hi = M.standard_objects()[label].bounds
    c = np.append((lo + hi) / 2, 1.0)
    te = float(np.linalg.norm((est @ c - true @ c)[:3]))
    if label in ("can", "bottle"):  # axially symmetric: only the axis counts
        return te, float(np.degrees(np.arccos(np.clip(est[:3, 2] @ true[:3, 2], -1, 1))))
    syms = [np.eye(3)]
    if label == "box":  # 180 deg turns about its three axes
        syms += [np.diag(d) for d in ([1, -1, -1], [-1, 1, -1], [-1, -1, 1])]
    errs = [np.degrees(np.arccos(np.clip((np.trace(est[:3, :3].T @ true[:3, :3] @ S) - 1) / 2, -1, 1))) for S in syms]
    return te, float(min(errs))


# ------------------------------------------------------------------------------------ meshes

@pytest.mark.parametrize("name", ["cup", "can", "box", "bottle"])
def test_procedural_meshes_are_closed_and_sized(name: str) -> None:
    m = M.standard_objects()[name]
    lo, hi = m.bounds
    assert lo[2] == pytest.approx(0.0) and 0.09 < hi[2] < 0.25
    assert np.all(_edge_counts(m) == 2), "every edge is shared by exactly two faces"
    big = {"cup": M.cup(radius=0.06), "can": M.can(radius=0.05), "box": M.box((0.1, 0.1, 0.2)), "bottle": M.bottle(radius=0.05)}[name]
    assert big.area() > m.area()


@pytest.mark.parametrize("ext", [".obj", ".stl", ".ply"])
def test_mesh_files_round_trip(tmp_path: Path, ext: str) -> None:
    m = M.cup()
    path = tmp_path / f"cup{ext}"
    M.write_mesh(path, m)
    r = M.read_mesh(path)
    assert r.name == "cup" and len(r.faces) == len(m.faces)
    assert r.area() == pytest.approx(m.area(), rel=1e-5)
    assert np.allclose(np.sort(r.vertices, axis=0), np.sort(m.vertices, axis=0), atol=1e-6)


def test_ascii_stl_and_ply_and_quads(tmp_path: Path) -> None:
    (tmp_path / "t.stl").write_text(
        "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n")
    assert M.read_mesh(tmp_path / "t.stl").faces.shape == (1, 3)
    (tmp_path / "q.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    q = M.read_mesh(tmp_path / "q.ply", scale=0.001)
    assert q.faces.shape == (2, 3) and q.vertices.max() == pytest.approx(0.001)


def test_bad_mesh_files(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        M.read_mesh(tmp_path / "missing.obj")
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 9\n")
    with pytest.raises(FileFormatError, match="vertex"):
        M.read_mesh(tmp_path / "bad.obj")
    (tmp_path / "short.stl").write_bytes(b"\0" * 84 + b"\x05")
    with pytest.raises(FileFormatError):
        M.read_mesh(tmp_path / "short.stl")
    (tmp_path / "x.dae").write_text("<xml/>")
    with pytest.raises(FileFormatError, match="extension"):
        M.read_mesh(tmp_path / "x.dae")


# ---------------------------------------------------------------------------------- scanning

def test_virtual_scan_sees_the_surface_from_every_view() -> None:
    m = M.can()
    views = M.virtual_scan(m, views=12, noise=False)
    assert len(views) == 12
    for v in views:
        assert 1000 < len(v.points) < 10000
        world = v.points @ v.pose[:3, :3].T + v.pose[:3, 3]
        r = np.hypot(world[:, 0], world[:, 1])
        on_side = (world[:, 2] > 0.002) & (world[:, 2] < 0.12)
        assert np.allclose(r[on_side], 0.033, atol=1.5e-3)  # 48-gon: chord sag is 0.07 mm


def test_virtual_scan_noise_is_kinect_like() -> None:
    wall = M.box((1.0, 1.0, 0.01))
    T = np.diag([1.0, -1.0, -1.0, 1.0])  # looking straight down from 1.5 m above the top face
    T[2, 3] = 1.51
    clean = M.scan_poses(wall, T, noise=False)[0].points
    noisy = M.scan_poses(wall, T, noise=True, quantize=False, seed=3)[0].points
    assert np.allclose(clean[:, 2], 1.5, atol=1e-5)
    assert np.std(noisy[:, 2] - 1.5) == pytest.approx(2.85e-3 * 1.5**2, rel=0.05)
    quant = M.scan_poses(wall, T, noise=True, seed=3)[0].points
    assert len(np.unique(np.round(quant[:, 2], 6))) < 30  # disparity steps of ~7 mm at 1.5 m
    assert np.array_equal(M.scan_poses(wall, T, seed=3)[0].points, quant)


def test_bad_meshes_and_cameras_raise() -> None:
    with pytest.raises(InvalidInput, match="empty"):
        M.virtual_scan(M.Mesh(np.zeros((0, 3)), np.zeros((0, 3), int)))
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    with pytest.raises(InvalidInput, match="non-manifold"):
        M.virtual_scan(M.Mesh(v, np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]])), views=2)
    with pytest.raises(InvalidInput, match="face 0"):
        M.virtual_scan(M.Mesh(v, np.array([[0, 1, 7]])), views=2)
    with pytest.raises(InvalidInput):
        M.Mesh(np.zeros((3, 2)), np.zeros((1, 3), int))
    with pytest.raises(InvalidParameter):
        M.virtual_scan(M.can(), camera=M.Camera(width=0))
    with pytest.raises(InvalidParameter):
        M.virtual_scan(M.can(), views=0)
    with pytest.raises(InvalidParameter):
        M.cup(radius=-1)


# ---------------------------------------------------------------------------------- database

def test_database_knn_and_round_trip(db: ObjectDatabase, tmp_path: Path) -> None:
    assert len(db) == 4 * VIEWS and db.objects == ["cup", "can", "box", "bottle"]
    for metric in ("chi_squared", "l1", "l2", "hellinger"):
        idx, d = db.knn(db.vfh[17], k=3, metric=metric)
        assert idx[0] == 17 and d[0] == pytest.approx(0.0, abs=1e-6) and np.all(np.diff(d) >= 0)
    with pytest.raises(InvalidParameter):
        db.knn(db.vfh[0], metric="cosine")  # type: ignore[arg-type]
    path = tmp_path / "objects.db"
    db.save(path)
    back = ObjectDatabase.load(path, settings=DescriptorSettings())
    assert back.labels == db.labels and np.array_equal(back.vfh, db.vfh) and np.array_equal(back.view_poses, db.view_poses)
    assert set(back.models) == set(db.models) and np.array_equal(back.models["cup"][0], db.models["cup"][0])
    with pytest.raises(LibraryFormatError, match="descriptor settings"):
        ObjectDatabase.load(path, settings=DescriptorSettings(normal_radius=0.02))
    z = dict(np.load(path))
    meta = json.loads(bytes(z["meta"]).decode())
    meta["version"] = 99
    z["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    with open(tmp_path / "v99.db", "wb") as f:
        np.savez(f, **z)
    with pytest.raises(LibraryFormatError, match="version 99"):
        ObjectDatabase.load(tmp_path / "v99.db")
    (tmp_path / "junk.db").write_bytes(b"not a database")
    with pytest.raises(LibraryFormatError):
        ObjectDatabase.load(tmp_path / "junk.db")


def _brute_distances(h: np.ndarray, q: np.ndarray, metric: str) -> np.ndarray:
    """The four metrics written out in numpy, from ``q`` to every histogram."""
    a, b = q[None].astype(np.float64), h.astype(np.float64)
    if metric == "chi_squared":
        s = a + b
        d = np.where(s > 0, (a - b) ** 2 / np.where(s > 0, s, 1.0), 0.0).sum(axis=1)
    elif metric == "l1":
        d = np.abs(a - b).sum(axis=1)
    elif metric == "l2":
        d = np.sqrt(((a - b) ** 2).sum(axis=1))
    else:
        an, bn = a / max(a.sum(), 1e-30), b / np.maximum(b.sum(axis=1, keepdims=True), 1e-30)
        d = np.sqrt(np.maximum(0.0, 1.0 - np.sqrt(an * bn).sum(axis=1)))
    return d


def test_histogram_kdtree_equals_brute_force(db: ObjectDatabase) -> None:
    """The kd-tree over VFHs answers every metric exactly as a scan of all views would, on the
    database and on a larger one (views perturbed), for held-out queries."""
    rng = np.random.default_rng(4)
    big = ObjectDatabase()
    big.vfh = np.vstack([db.vfh * rng.uniform(0.8, 1.2, db.vfh.shape).astype(np.float32) for _ in range(15)])
    big.labels = ["x"] * len(big.vfh)
    queries = [db.vfh[3], db.vfh[77] * 1.1, np.abs(db.vfh[5] + rng.normal(0, 2, 308)).astype(np.float32),
               db.vfh[9] * 0, describe_view(M.virtual_scan(M.can(), views=3, seed=5)[1].points, db.settings)["vfh"]]
    for d in (db, big):
        for metric in ("chi_squared", "l1", "l2", "hellinger"):
            for q in queries:
                for k in (1, 7, len(d) + 3):
                    idx, dist = d.knn(q, k=k, metric=metric)
                    full = _brute_distances(d.vfh, np.asarray(q, np.float32), metric)
                    want = np.sort(full)[:k]
                    assert len(idx) == min(k, len(d)) and len(set(idx.tolist())) == len(idx)
                    # the k smallest distances, each the true distance of the view returned
                    # (sqrt near 0 amplifies rounding to ~1e-8 for Hellinger)
                    assert np.allclose(dist, want, rtol=1e-9, atol=1e-7), metric
                    assert np.allclose(full[idx], dist, rtol=1e-9, atol=1e-7), metric
    with pytest.raises(InvalidInput, match="bins"):
        db.knn(np.zeros(10))


def test_database_bad_views() -> None:
    d = ObjectDatabase()
    with pytest.raises(InvalidInput, match="sees nothing"):
        d.add_view("x", np.full((5, 3), np.nan))
    with pytest.raises(InvalidInput):
        d.add_view("x", np.random.default_rng(0).normal(size=(4, 3)) + [0, 0, 1])
    with pytest.raises(InvalidInput, match="empty"):
        recognize_cluster(np.zeros((50, 3)), None, d)


def test_ray_executor_matches_local() -> None:
    if importlib.util.find_spec("ray") is None:
        pytest.skip("ray is not installed (pip install 'manualbot[distributed]')")
    import ray

    meshes = {"can": M.can(), "box": M.box()}
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = build_database(meshes, views=6, executor="ray")
    finally:
        ray.shutdown()
    local = build_database(meshes, views=6)
    assert remote.labels == local.labels and np.array_equal(remote.vfh, local.vfh)
    with pytest.raises(InvalidParameter):
        build_database(meshes, executor="dask")  # type: ignore[arg-type]


# ------------------------------------------------------------------------------- recognition

def test_crh_rolls_recover_a_roll() -> None:
    from manualbot.perception import crh, estimate_normals, voxel_down_sample

    v = M.virtual_scan(M.cup(), views=5, noise=False, min_elevation=0.3)[2]
    p = voxel_down_sample(v.points, 0.005)
    n, _ = estimate_normals(p, radius=0.03)
    c = p.mean(axis=0)
    axis = c / np.linalg.norm(c)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    for theta in (0.5, 2.0, -1.0):
        R = np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K
        p2 = ((p - c) @ R.T + c).astype(np.float32)
        got = crh_rolls(crh(p2, (n @ R.T).astype(np.float32), p2.mean(0)), crh(p, n, c), 1)[0]
        assert abs((got - theta + np.pi) % (2 * np.pi) - np.pi) < np.radians(6)


def test_synthetic_scenes_top1_and_pose(db: ObjectDatabase) -> None:
    """2-5 objects on a table at seeded random places and yaws, one noisy Kinect view each."""
    rng = np.random.default_rng(2026)
    objects = M.standard_objects()
    names = list(objects)
    correct, total, errors, unknown = 0, 0, [], 0
    scene = 0
    while total < 100:
        n = int(rng.integers(2, 6))
        parts, truth = [_table()], []
        ang = rng.uniform(0, 2 * np.pi) + np.arange(n) * 2 * np.pi / n
        for i in range(n):
            label = names[int(rng.integers(4))]
            yaw = rng.uniform(-np.pi, np.pi)
            T = np.eye(4)
            T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
            T[:2, 3] = rng.uniform(0.18, 0.24) * np.array([np.cos(ang[i]), np.sin(ang[i])])
            parts.append(objects[label].transformed(T))
            truth.append((label, T))
        el, az, dist = rng.uniform(0.5, 0.95), rng.uniform(-np.pi, np.pi), rng.uniform(0.9, 1.2)
        T_world_cam = M.look_at(dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]), np.zeros(3))
        cloud = M.scan_poses(M.merge(parts), T_world_cam, seed=scene)[0].points
        dets = recognize(cloud, db)
        for label, T in truth:
            T_cam_obj = np.linalg.inv(T_world_cam) @ T
            near = [d for d in dets if np.isfinite(d.pose).all()]
            total += 1
            if not near:
                continue
            d = min(near, key=lambda d: np.linalg.norm(d.points.mean(0) - T_cam_obj[:3, 3]))
            correct += d.label == label
            unknown += d.label == UNKNOWN
            if d.label == label:
                errors.append(_pose_error(label, d.pose, T_cam_obj))
        scene += 1
    e = np.array(errors)
    med_t, med_r = np.median(e[:, 0]), np.median(e[:, 1])
    print(f"{total} objects in {scene} scenes: top-1 {correct / total:.3f}, unknown {unknown}, "
          f"median error {med_t * 1000:.2f} mm / {med_r:.2f} deg")
    assert correct / total >= 0.95
    assert med_t <= 0.005 and med_r <= 5.0


def test_small_cluster_is_unknown(db: ObjectDatabase) -> None:
    d = recognize_cluster(np.array([[0.0, 0.0, 1.0], [0.01, 0.0, 1.0], [0.0, 0.01, 1.0]]), None, db)
    assert d.label == UNKNOWN and d.score == 0.0


def test_robot_frame_pose(db: ObjectDatabase) -> None:
    T = M.look_at(np.array([0.0, -0.7, 0.7]), np.zeros(3))
    cloud = M.scan_poses(M.merge([_table(), M.cup()]), T, seed=1)[0].points
    T_robot_camera = np.eye(4)
    T_robot_camera[:3, 3] = [0.5, 0.0, 0.2]
    (d,) = recognize(cloud, db, T_robot_camera=T_robot_camera)
    assert d.label == "cup"
    assert np.allclose(d.pose_robot, T_robot_camera @ d.pose)
    assert np.linalg.norm((T @ d.pose)[:3, 3]) < 0.005  # the cup stands at the world origin


def test_real_milk_view_finds_cluster_0() -> None:
    if not DATA.is_dir():
        pytest.skip(missing_reason(DATA))
    db = ObjectDatabase()
    db.add_view("milk", read_pcd(DATA / "milk.pcd").points)
    dets = recognize(read_pcd(DATA / "milk_cartoon_all_small_clorox.pcd"), db)
    assert len(dets) >= 5
    best = max(dets, key=lambda d: d.score)
    assert best.cluster == 0 and best.label == "milk" and best.score > 0.95
    # the model is that very view: the pose is the identity
    assert np.linalg.norm(best.pose[:3, 3]) < 0.005
    assert np.degrees(np.arccos(np.clip((np.trace(best.pose[:3, :3]) - 1) / 2, -1, 1))) < 2.0
    assert sum(d.label == "milk" for d in dets) <= 3


# ----------------------------------------------------------------------------------------- CLI

def test_cli_db_build_and_recognize(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mesh_dir = tmp_path / "meshes"
    assert main(["db", "meshes", str(mesh_dir)]) == 0
    assert sorted(p.name for p in mesh_dir.iterdir()) == ["bottle.stl", "box.stl", "can.stl", "cup.stl"]
    out = tmp_path / "objects.db"
    assert main(["db", "build", str(mesh_dir), "--views", "20", "--min-elevation", "0", "-o", str(out)]) == 0
    assert len(ObjectDatabase.load(out)) == 80
    T = M.look_at(np.array([0.0, -0.7, 0.7]), np.zeros(3))
    cup_at = np.eye(4)
    cup_at[0, 3] = 0.15
    scene = M.merge([_table(), M.cup(), M.box().transformed(cup_at)])
    write_pcd(tmp_path / "scene.pcd", M.scan_poses(scene, T, seed=5)[0].points)
    capsys.readouterr()
    assert main(["recognize", str(tmp_path / "scene.pcd"), "--db", str(out), "--json", "--plot", str(tmp_path / "m.png")]) == 0
    got = json.loads(capsys.readouterr().out)
    assert sorted(d["label"] for d in got["detections"]) == ["box", "cup"]
    assert (tmp_path / "m.png").stat().st_size > 10_000
    assert main(["recognize", str(tmp_path / "scene.pcd"), "--db", str(tmp_path / "none.db")]) == 1


def test_objects_not_in_the_database_are_unknown(db: ObjectDatabase) -> None:
    """A ball, a long flat bar and a wide flat tin fit parts of the known objects, but leave
    much of the posed model unexplained: verification calls them unknown."""
    t = np.linspace(-np.pi / 2, np.pi / 2, 20)
    prof = np.stack([0.05 * np.cos(t), 0.05 + 0.05 * np.sin(t)], axis=1)
    prof[0, 0] = prof[-1, 0] = 0.0
    ball = M._lathe(prof, 32, "ball")
    T = M.look_at(np.array([0.0, -0.7, 0.7]), np.zeros(3))
    for other in (ball, M.box((0.2, 0.03, 0.05)), M.can(radius=0.06, height=0.05)):
        (d,) = recognize(M.scan_poses(M.merge([_table(), other]), T, seed=1)[0].points, db)
        assert d.label == UNKNOWN and d.best_label != UNKNOWN and d.score < 0.9
    (d,) = recognize(M.scan_poses(M.merge([_table(), M.bottle()]), T, seed=1)[0].points, db)
    assert d.label == "bottle" and d.score > 0.95


def test_bare_cluster_without_normals(db: ObjectDatabase) -> None:
    v = M.virtual_scan(M.can(), views=6, min_elevation=0.4)[3]
    d = recognize_cluster(v.points, None, db)
    assert d.label == "can" and d.cluster == -1
    assert 0 < d.fitness <= 1 and 0 < d.coverage <= 1 and d.score == pytest.approx(d.fitness * d.coverage)
    assert d.hypotheses >= 4 and d.icp_runs >= 2
    with pytest.raises(InvalidParameter, match="inlier_distance"):
        recognize_cluster(v.points, None, db, inlier_distance=-1.0)
    with pytest.raises(InvalidParameter, match="unknown recognition parameters"):
        recognize_cluster(v.points, None, db, fine_pionts=100)
