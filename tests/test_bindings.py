"""The seams of the Rust bindings: every crate error lands on a ``manualbot.errors`` class, the
values recognition returns are frozen Rust classes with read-only arrays, the recognition
defaults are the crate's and shown in the Python signatures, the PLY mesh reader is the Rust
one, and one rotation -> quaternion conversion serves tracking, poses and the simulator."""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest

from manualbot import _core, errors
from manualbot.kinematics import matrix_to_quaternion, pose_matrix, pose_to_position_quaternion
from manualbot.perception import meshes as M
from manualbot.perception import (
    IcpResult,
    IcpTarget,
    PointCloud,
    icp,
    read_pcd,
    read_ply,
    segment_frame,
    segment_objects,
    write_pcd,
    write_ply,
)
from manualbot.perception.database import build_database
from manualbot.perception.recognition import Detection, recognition_defaults, recognize, recognize_cluster, recognize_frame
from manualbot.tracking import hand


def test_every_rust_error_variant_maps_to_a_manualbot_error() -> None:
    mapping = _core._error_classes()
    variants = {name for name, _ in mapping}
    assert {"dmp_core::NotFitted", "pointcloud::FileFormat", "ik::Unreachable", "pointcloud::Io(NotFound)"} <= variants
    for name, cls in mapping:
        if name.startswith("pointcloud::Io"):
            assert issubclass(cls, OSError), name  # the operating system's refusals stay OSError
            continue
        assert getattr(errors, cls.__name__) is cls, name
        assert issubclass(cls, errors.ManualbotError), name
    assert dict(mapping)["dmp_core::Numerical"] is errors.InternalError
    assert dict(mapping)["pointcloud::Io(NotFound)"] is FileNotFoundError


@pytest.fixture(scope="module")
def scene() -> tuple:
    db = build_database({"can": M.can(), "box": M.box()}, views=12, min_elevation=0.0)
    T = M.look_at(np.array([0.0, -0.7, 0.7]), np.zeros(3))
    table = M.Mesh(np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float), np.array([[0, 1, 2], [0, 2, 3]]), "table")
    shift = np.eye(4)
    shift[0, 3] = 0.15
    cloud = M.scan_poses(M.merge([table, M.can(), M.box().transformed(shift)]), T, seed=3)[0].points
    return db, cloud


def test_detections_are_frozen_rust_values(scene: tuple) -> None:
    db, cloud = scene
    dets = recognize(cloud, db)
    assert len(dets) == 2 and all(isinstance(d, Detection) and type(d) is _core.Detection for d in dets)
    assert sorted(d.label for d in dets) == ["box", "can"]
    d = dets[0]
    with pytest.raises(AttributeError):
        d.label = "cup"  # type: ignore[misc]
    for a in (d.pose, d.points, d.indices):
        assert not a.flags.writeable
        with pytest.raises(ValueError):
            a[0] = 0
    assert d.pose is d.pose  # a view kept by the value, not a copy per access
    assert np.allclose(d.position, d.pose[:3, 3]) and d.to_dict()["label"] == d.label
    frame = segment_frame(cloud, voxel_size=db.settings.voxel_size, normal_radius=db.settings.normal_radius)
    assert type(frame.clusters[0]) is _core.Cluster and not frame.clusters[0].points.flags.writeable
    # the frame path and the one-call path agree
    again = recognize_frame(frame, db)
    assert [x.label for x in again] == [x.label for x in dets]
    assert np.allclose([x.score for x in again], [x.score for x in dets])


def test_icp_and_cloud_files_cross_as_typed_rust_values(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    target = rng.uniform(-0.1, 0.1, (400, 3)).astype(np.float32)
    c, s = np.cos(0.05), np.sin(0.05)
    T = np.array([[c, -s, 0, 0.01], [s, c, 0, -0.005], [0, 0, 1, 0.002], [0, 0, 0, 1]])
    source = ((target - T[:3, 3]) @ T[:3, :3]).astype(np.float32)  # target = T @ source
    for r in (icp(source, target, 0.05, method="point_to_point"), icp(source, IcpTarget(target), 0.05)):
        assert type(r) is _core.IcpResult and isinstance(r, IcpResult)
        with pytest.raises(AttributeError):
            r.fitness = 0.0  # type: ignore[misc]
        assert r.transform.shape == (4, 4) and not r.transform.flags.writeable and r.transform is r.transform
        assert np.allclose(r.transform, T, atol=1e-4) and r.fitness == 1.0 and r.converged and r.iterations >= 1
        assert "IcpResult(fitness=1.0" in repr(r)
    cloud = PointCloud(target, rng.integers(0, 256, (400, 3)).astype(np.uint8), labels=np.arange(400, dtype=np.uint32))
    write_pcd(tmp_path / "c.pcd", cloud)
    write_ply(tmp_path / "c.ply", cloud)
    for path, ply in ((tmp_path / "c.pcd", False), (tmp_path / "c.ply", True)):
        f = _core._pc_read(str(path), ply)
        assert type(f) is _core.CloudFile and f.normals is None and (f.width, f.height) == (400, 1)
        with pytest.raises(AttributeError):
            f.width = 3  # type: ignore[misc]
        back = read_ply(path) if ply else read_pcd(path)
        assert np.array_equal(back.points, target) and np.array_equal(back.colors, cloud.colors)
        assert np.array_equal(back.labels, cloud.labels) and np.array_equal(back.viewpoint, cloud.viewpoint)
    # segment_objects shows (and takes) segment_frame's defaults, written once
    assert inspect.signature(segment_objects).parameters == inspect.signature(segment_frame).parameters


def test_recognition_defaults_are_the_crates_and_in_the_signatures(scene: tuple) -> None:
    defaults = recognition_defaults()
    assert defaults["k"] == 5 and defaults["rolls"] == 4 and defaults["min_score"] == 0.9
    assert defaults["min_view_angle"] == pytest.approx(np.radians(20.0))
    for f in (recognize, recognize_frame, recognize_cluster):
        params = inspect.signature(f).parameters
        for name, value in defaults.items():
            assert params[name].default == value, (f.__name__, name)
    db, cloud = scene
    with pytest.raises(errors.InvalidParameter, match="unknown recognition parameters"):
        recognize(cloud, db, rols=3)
    with pytest.raises(errors.InvalidParameter, match="per_label"):
        recognize(cloud, db, per_label="many")
    # min_score is the crate's too: at 1.01 nothing is good enough
    assert {d.label for d in recognize(cloud, db, min_score=1.01)} == {"unknown"}


def test_ply_meshes_are_read_by_the_rust_reader(tmp_path: Path) -> None:
    cup = M.cup()
    M.write_mesh(tmp_path / "cup.ply", cup)
    m = M.read_mesh(tmp_path / "cup.ply")
    assert np.array_equal(m.faces, cup.faces) and np.allclose(m.vertices, cup.vertices, atol=1e-6)
    quad = ("ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    (tmp_path / "quad.ply").write_text(quad)
    assert M.read_mesh(tmp_path / "quad.ply").faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    (tmp_path / "bad.ply").write_text(quad.replace("4 0 1 2 3", "3 0 1 7"))
    with pytest.raises(errors.FileFormatError, match="bad.ply.*vertex index 7"):
        M.read_mesh(tmp_path / "bad.ply")


def test_one_rotation_to_quaternion() -> None:
    import mujoco

    from manualbot.sim import scene as sim_scene

    assert hand.matrix_to_quaternion is matrix_to_quaternion and sim_scene.matrix_to_quaternion is matrix_to_quaternion
    rng = np.random.default_rng(5)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = np.stack([pose_matrix(np.zeros(3), x)[:3, :3] for x in q])
    got = matrix_to_quaternion(R)
    assert np.allclose(np.abs(np.sum(got * q, axis=1)), 1.0, atol=1e-9) and (got[:, 0] >= 0).all()
    for Ri, gi in zip(R[:20], got[:20], strict=True):
        ref = np.zeros(4)
        mujoco.mju_mat2Quat(ref, Ri.ravel())
        assert abs(abs(ref @ gi) - 1.0) < 1e-9
        assert np.allclose(pose_to_position_quaternion(np.block([[Ri, np.ones((3, 1))], [np.zeros((1, 3)), 1.0]]))[1], gi)
    assert np.isnan(matrix_to_quaternion(np.full((3, 3), np.nan))).all()
