"""Perception on real clouds (issue 19): the table under a gravity prior, a workspace box, touching
objects split by convexity (mOSD ground truth), and object meshes at their true size."""

from __future__ import annotations

import json
import subprocess
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from conftest import require_data
from manualbot import perception as P
from manualbot.errors import InvalidParameter
from manualbot.perception import meshes as M
from manualbot.perception.database import ObjectDatabase, build_database
from manualbot.perception.recognition import recognize
from manualbot.perception.scene import ConvexSplit, Workspace, up_from_transform


def pointclouds(name: str) -> Path:
    """A reference cloud (``$MANUALBOT_DATA/pointclouds``): skipped naming the path when missing,
    failed under CI."""
    return require_data("pointclouds", name)

#: Gravity up in these Kinect frames (camera pitched ~34° down at the table; y is down).
UP = (0.0, -0.83, -0.56)
MOSD = ["mosd_test36.pcd", "mosd_test45.pcd", "mosd_test50.pcd"]


@cache
def scene(name: str) -> P.PointCloud:
    return P.read_pcd(pointclouds(name))


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = abs(float(np.dot(a, b))) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(min(c, 1.0))))


def object_ious(cloud: P.PointCloud, frame: P.Frame) -> list[float]:
    """Per labelled object (label // 10 >= 2), the IoU of its pixels with its best cluster."""
    gt = (cloud.labels // 10).astype(np.int64)
    masks = []
    for c in frame.clusters:
        m = np.zeros(len(cloud), bool)
        m[c.indices] = True
        masks.append(m)
    out = []
    for o in (int(o) for o in np.unique(gt) if o >= 2):
        g = gt == o
        out.append(max(((g & m).sum() / (g | m).sum() for m in masks), default=0.0))
    return out


def tilted_camera(up: tuple[float, float, float]) -> np.ndarray:
    """A T_robot_camera whose robot +z is ``up`` in the camera frame."""
    z = np.asarray(up, float) / np.linalg.norm(up)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z])  # rows: robot axes in camera coordinates
    T[:3, 3] = [0.3, -0.1, 1.2]
    return T


def test_mug_scene_plane_is_the_table_under_gravity() -> None:
    c = scene("table_scene_mug_stereo_textured.pcd")
    plain = P.segment_frame(c)
    assert angle_deg(plain.plane[:3], np.array(UP)) > 60  # PCL's largest plane: the back wall
    f = P.segment_frame(c, up=UP)
    assert angle_deg(f.plane[:3], np.array(UP)) < 5
    # the mug is the one object on the table: ~13 x 12 x 9 cm of the camera box, 0.76 m away
    assert len(f.clusters) == 1
    mug = f.clusters[0]
    assert np.all(mug.bbox_max - mug.bbox_min < 0.15) and 0.7 < mug.centroid[2] < 0.8
    # the same from a robot pose whose +z is that up
    T = tilted_camera(UP)
    np.testing.assert_allclose(up_from_transform(T), np.array(UP) / np.linalg.norm(UP), atol=1e-12)
    g = P.segment_frame(c, T_robot_camera=T)
    np.testing.assert_allclose(g.plane, f.plane)
    assert [len(x.points) for x in g.clusters] == [len(mug.points)]


@pytest.mark.parametrize("name", MOSD)
def test_touching_objects_are_split_on_mosd(name: str) -> None:
    """Every labelled object, touching or stacked ones included: mean IoU >= 0.85 per cloud."""
    c = scene(name)
    ious = object_ious(c, P.segment_frame(c, up=UP, split=True))
    assert len(ious) == (3 if name == "mosd_test36.pcd" else 7)
    assert np.mean(ious) >= 0.85 and min(ious) >= 0.8, np.round(ious, 3)
    if name == "mosd_test50.pcd":
        # without the split the stacked objects merge
        assert np.mean(object_ious(c, P.segment_frame(c, up=UP))) < 0.5


def test_split_is_deterministic_and_serial_equals_parallel() -> None:
    c = scene("mosd_test45.pcd")
    a = P.segment_frame(c, up=UP, split=True)
    b = P.segment_frame(c, up=UP, split=ConvexSplit(), parallel=False)
    assert [len(x.points) for x in a.clusters] == [len(x.points) for x in b.clusters]
    for x, y in zip(a.clusters, b.clusters, strict=True):
        np.testing.assert_array_equal(x.indices, y.indices)
    assert "split" in a.timings and a.timings["split"] > 0
    # colours in the supervoxel distance still separate the objects
    assert np.mean(object_ious(c, P.segment_frame(c, up=UP, split=ConvexSplit(colour_weight=1.0)))) >= 0.85


def test_workspace_box_keeps_only_what_is_inside() -> None:
    c = scene("mosd_test45.pcd")
    full = P.segment_frame(c, up=UP, split=True)
    box = Workspace.from_limits([-0.1, 1.0, -1.0, 1.0, 0.0, 2.0])  # x >= -0.1 m (camera frame)
    f = P.segment_frame(c, up=UP, split=True, workspace=box)
    assert 0 < len(f.clusters) < len(full.clusters)
    p64 = c.points.astype(np.float64)
    inside = c.finite_mask & (p64[:, 0] >= -0.1) & (p64[:, 0] <= 1.0) & (np.abs(p64[:, 1]) <= 1.0) & (p64[:, 2] >= 0) & (p64[:, 2] <= 2.0)
    assert full.workspace_points is None and f.workspace_points == int(inside.sum())
    for cl in f.clusters:
        assert cl.bbox_min[0] >= -0.1 and cl.indices.max() < len(c)
        assert np.all(c.points[cl.indices, 0] >= -0.1)
    # in the robot frame: robot z from the table up (0.6 m above the plane's robot height cuts everything)
    T = tilted_camera(UP)
    heights = (c.points[c.finite_mask] @ T[:3, :3].T + T[:3, 3])[:, 2]
    top = float(np.max(heights))
    empty = P.segment_frame(c, T_robot_camera=T, workspace=Workspace((-9, -9, top + 0.1), (9, 9, top + 1)))
    assert empty.clusters == [] and np.isnan(empty.plane).all()


def test_scene_options_are_checked() -> None:
    pts = np.random.default_rng(0).normal(size=(500, 3)).astype(np.float32)
    with pytest.raises(InvalidParameter, match="up"):
        P.segment_frame(pts, up=(0, 0, 0))
    with pytest.raises(InvalidParameter, match="up_eps"):
        P.segment_frame(pts, up=(0, -1, 0), up_eps=0.0)
    with pytest.raises(InvalidParameter, match="min <= max"):
        Workspace((0, 0, 1), (1, 1, 0))
    with pytest.raises(InvalidParameter, match="6 limits"):
        Workspace.from_limits([0, 1, 0, 1])
    with pytest.raises(InvalidParameter, match="iterations"):
        ConvexSplit(iterations=0)
    with pytest.raises(InvalidParameter, match="seed_resolution"):
        P.segment_frame(pts, split=ConvexSplit(seed_resolution=-1.0))
    with pytest.raises(InvalidParameter, match="T_robot_camera"):
        P.segment_frame(pts, T_robot_camera=np.eye(3))
    with pytest.raises(InvalidParameter, match="gravity=True needs T_robot_camera"):
        recognize(pts, ObjectDatabase(), gravity=True)


def test_read_mesh_scales_per_axis(tmp_path: Path) -> None:
    path = tmp_path / "can.stl"
    M.write_mesh(path, M.can())
    lo, hi = M.read_mesh(path).bounds
    lo2, hi2 = M.read_mesh(path, scale=(1.27, 1.27, 1.72)).bounds
    np.testing.assert_allclose(hi2 - lo2, (hi - lo) * [1.27, 1.27, 1.72], rtol=1e-6)
    np.testing.assert_allclose(M.read_mesh(path, scale=0.5).bounds[1], hi * 0.5, rtol=1e-6)
    for bad in ((1.0, 2.0), (1.0, -1.0, 1.0), 0.0, float("nan")):
        with pytest.raises(InvalidParameter, match="scale"):
            M.read_mesh(path, scale=bad)


#: The mOSD test36 cans at their true size (radius, height in metres; circle fit to the labelled
#: points and their height above the table): a flat tin, a red can, a tall black can.
TRUE_CANS = {"tin": (0.073, 0.072), "red": (0.039, 0.127), "tall": (0.042, 0.21)}


def test_mosd_cans_are_cans_at_their_true_size(tmp_path: Path) -> None:
    c = scene("mosd_test36.pcd")
    base = M.can()
    r0, h0 = 0.033, 0.122
    objects = {k: v for k, v in M.standard_objects().items() if k != "can"}
    sized = {f"can@{k}": M.Mesh(base.vertices * [r / r0, r / r0, h / h0], base.faces) for k, (r, h) in TRUE_CANS.items()}
    db = build_database({**objects, **sized}, views=80)
    dets = recognize(c, db, min_score=0.6, up=UP, search={"accept": 1.0})
    assert [d.label for d in dets] == ["can", "can", "can"], [(d.model, round(d.score, 3)) for d in dets]
    assert sorted(d.model for d in dets) == ["can@red", "can@tall", "can@tin"]
    # the built-in can at its default size is none of them
    std = recognize(c, build_database(M.standard_objects(), views=80), min_score=0.6, up=UP, search={"accept": 1.0})
    assert sum(d.label == "can" for d in std) < 3


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "manualbot", *args], capture_output=True, text=True, check=False)


def test_cli_perceive_up_workspace_split() -> None:
    r = run_cli("perceive", str(pointclouds("mosd_test45.pcd")), "--up", *map(str, UP), "--split", "--workspace",
                "-1", "1", "-1", "1", "0", "1.5", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert len(out["clusters"]) >= 7 and "split" in out["timings_ms"]
    assert angle_deg(np.array(out["plane"][:3]), np.array(UP)) < 5
    bad = run_cli("perceive", str(pointclouds("mosd_test45.pcd")), "--workspace", "1", "0", "0", "1", "0", "1")
    assert bad.returncode != 0 and "min <= max" in bad.stderr


def test_cli_perceive_robot_camera_gives_up(tmp_path: Path) -> None:
    mug = str(pointclouds("table_scene_mug_stereo_textured.pcd"))
    T = tmp_path / "T_robot_camera.txt"
    np.savetxt(T, tilted_camera(UP))
    by_t = json.loads(run_cli("perceive", mug, "--robot-camera", str(T), "--json").stdout)
    by_up = json.loads(run_cli("perceive", mug, "--up", *map(str, UP), "--json").stdout)
    assert by_t["plane"] == by_up["plane"] and len(by_t["clusters"]) == 1
    np.savetxt(T, np.eye(3))
    r = run_cli("perceive", mug, "--robot-camera", str(T))
    assert r.returncode != 0 and "4x4" in r.stderr


def test_cli_db_build_variants(tmp_path: Path) -> None:
    meshes = tmp_path / "meshes"
    assert run_cli("db", "meshes", str(meshes)).returncode == 0
    db_path = tmp_path / "o.db"
    r = run_cli("db", "build", str(meshes), "--views", "6", "-o", str(db_path), "--variant", "can@tall", "1.27", "1.27", "1.72")
    assert r.returncode == 0, r.stderr
    db = ObjectDatabase.load(db_path)
    assert "can@tall" in db.models and "can" in db.models
    z = db.models["can@tall"][0]
    assert np.ptp(z, axis=0).max() > 0.15  # 21 cm tall, the plain can 12.2 cm
    for bad, msg in ((["--variant", "mug@x", "1", "1", "1"], "no mesh"), (["--variant", "can", "1", "1", "1"], "STEM@NAME"),
                     (["--scale", "1", "2"], "1 or 3")):
        r = run_cli("db", "build", str(meshes), "--views", "6", "-o", str(tmp_path / "x.db"), *bad)
        assert r.returncode != 0 and msg in r.stderr, r.stderr
