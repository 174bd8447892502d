"""manualbot.perception against PCL 1.13 reference outputs (../shared/data/pointclouds/reference)."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest

from manualbot import perception as P
from manualbot.errors import InvalidInput, InvalidParameter
from conftest import DATA as DATA_ROOT
from conftest import missing_reason

DATA = DATA_ROOT / "pointclouds"
REF = DATA / "reference"
pytestmark = pytest.mark.skipif(not REF.is_dir(), reason=missing_reason(REF))

SCENES = {"milk_cartoon_leaf5mm": "milk_cartoon_all_small_clorox.pcd", "mosd_test45_leaf5mm": "mosd_test45.pcd"}


@cache
def bench(folder: str) -> dict:
    return json.loads((REF / folder / "pcl_bench.json").read_text())


@cache
def scene(name: str) -> P.PointCloud:
    return P.read_pcd(DATA / name)


def rot_angle_deg(r: np.ndarray) -> float:
    """Rotation angle from the skew part (robust near zero, unlike acos of the trace)."""
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2
    return float(np.degrees(np.arctan2(np.linalg.norm(w), (np.trace(r) - 1) / 2)))


@pytest.mark.parametrize("folder", sorted(SCENES))
def test_voxel_grid_equals_pcl(folder: str) -> None:
    v = P.voxel_down_sample(scene(SCENES[folder]), 0.005)
    ref = P.read_pcd(REF / folder / "scene_voxel.pcd").points
    assert len(v) == bench(folder)["voxel"]["out"] == len(ref)
    # same voxels in PCL's order; centroids agree to float32 summation-order rounding
    np.testing.assert_allclose(v, ref, atol=2e-6, rtol=0)


def test_voxel_float32_indexing_matters() -> None:
    pts = scene(SCENES["milk_cartoon_leaf5mm"]).points
    finite = pts[np.isfinite(pts).all(axis=1)].astype(np.float64)
    float64_count = len(np.unique(np.floor(finite / 0.005), axis=0))
    assert float64_count == 66193 and len(P.voxel_down_sample(pts, 0.005)) == 66280


def test_voxel_inverse_maps_every_point() -> None:
    pts = scene(SCENES["mosd_test45_leaf5mm"]).points
    v, inv = P.voxel_down_sample(pts, 0.005, return_inverse=True)
    finite = np.isfinite(pts).all(axis=1)
    assert (inv[~finite] == -1).all() and (inv[finite] >= 0).all()
    assert np.abs(pts[finite] - v[inv[finite]]).max() < 0.005 * np.sqrt(3)


@pytest.mark.parametrize("folder", sorted(SCENES))
def test_plane_equals_pcl(folder: str) -> None:
    ref = bench(folder)["plane"]
    v = P.read_pcd(REF / folder / "scene_voxel.pcd").points
    coef, inl = P.segment_plane(v, distance_threshold=0.01, max_iterations=1000)
    assert abs(len(inl) - ref["inliers"]) <= 0.01 * ref["inliers"]
    np.testing.assert_allclose(coef, ref["coefficients"], atol=1e-4)
    # the objects left over are PCL's scene_objects
    rest = np.delete(v, inl, axis=0)
    assert abs(len(rest) - ref["out_non_plane"]) <= 0.01 * ref["out_non_plane"]


def test_plane_seed_and_degenerate_cases() -> None:
    v = P.read_pcd(REF / "mosd_test45_leaf5mm" / "scene_voxel.pcd").points
    a = P.segment_plane(v, 0.01, seed=7)
    b = P.segment_plane(v, 0.01, seed=7)
    np.testing.assert_array_equal(a[1], b[1])
    assert abs(len(a[1]) - 35515) < 0.03 * 35515
    coef, inl = P.segment_plane(np.zeros((0, 3)), 0.01)
    assert np.isnan(coef).all() and len(inl) == 0
    with pytest.raises(InvalidParameter):
        P.segment_plane(v, 0.0)


@pytest.mark.parametrize("folder", sorted(SCENES))
def test_clusters_equal_pcl(folder: str) -> None:
    obj = P.read_pcd(REF / folder / "scene_objects.pcd").points
    clusters = P.euclidean_clusters(obj, tolerance=0.02, min_size=100)
    assert [len(c) for c in clusters] == bench(folder)["cluster"]["sizes"]
    for k, c in enumerate(clusters):
        ref = P.read_pcd(REF / folder / f"cluster_{k}.pcd").points
        np.testing.assert_array_equal(np.sort(obj[c].view("f4,f4,f4").ravel()), np.sort(ref.view("f4,f4,f4").ravel()))
    with pytest.raises(InvalidParameter):
        P.euclidean_clusters(obj, tolerance=-1.0)
    assert P.euclidean_clusters(np.zeros((0, 3)), 0.02) == []


def reference_clusters() -> list[tuple[str, int]]:
    out = []
    for folder in ("milk_cartoon_leaf5mm", "mosd_test45_leaf5mm", "milk_model_leaf5mm"):
        if REF.is_dir():
            out += [(folder, k) for k in range(len(list((REF / folder).glob("cluster_*_vfh.txt"))))]
    return out


@pytest.mark.parametrize(("folder", "k"), reference_clusters())
def test_normals_and_vfh_equal_pcl(folder: str, k: int) -> None:
    c = P.read_pcd(REF / folder / f"cluster_{k}.pcd")
    n, curv = P.estimate_normals(c.points, radius=0.03, viewpoint=(0, 0, 0))
    cosang = np.clip(np.sum(n * c.normals, axis=1), -1, 1)
    assert np.degrees(np.arccos(cosang)).max() < 0.1
    np.testing.assert_allclose(curv, c.curvature, atol=1e-4)
    # VFH from PCL's normals: every bin within 1e-4 of PCL's file
    h = P.vfh(c.points, c.normals)
    ref = np.loadtxt(REF / folder / f"cluster_{k}_vfh.txt")
    assert h.shape == (308,) and np.abs(h - ref).max() <= 1e-4
    assert not h[135:180].any()
    hs = P.vfh(c.points, c.normals, size_component=True)
    refs = np.loadtxt(REF / folder / f"cluster_{k}_vfh_sizecomp.txt")
    assert np.abs(hs - refs).max() <= 1e-4
    # and from our own normals
    assert np.abs(P.vfh(c.points, n) - ref).max() <= 2 * 100 / (len(c) - 1) + 1e-4


@pytest.mark.parametrize("folder", sorted(SCENES))
def test_full_pipeline_equals_pcl(folder: str) -> None:
    frame = P.segment_frame(scene(SCENES[folder]))
    b = bench(folder)
    assert frame.voxels == b["voxel"]["out"]
    assert abs(frame.plane_inliers - b["plane"]["inliers"]) <= 0.01 * b["plane"]["inliers"]
    assert [len(c.points) for c in frame.clusters] == b["cluster"]["sizes"]
    for c, info in zip(frame.clusters, b["cluster_info"], strict=True):
        np.testing.assert_allclose(c.centroid, info["centroid"], atol=1e-5)
        np.testing.assert_allclose(c.bbox_min, info["bbox_min"], atol=1e-6)
        np.testing.assert_allclose(c.bbox_max, info["bbox_max"], atol=1e-6)
        assert abs(c.vfh.sum() - info["vfh_sum"]) < 0.1
        assert c.crh.shape == (90,) and c.crh[0] == pytest.approx(1.0)
        assert len(c.indices) >= len(c.points)
    one = P.segment_frame(scene(SCENES[folder]), parallel=False)
    for a, c in zip(frame.clusters, one.clusters, strict=True):
        np.testing.assert_array_equal(a.vfh, c.vfh)


def test_milk_model_matches_cluster_0() -> None:
    model = P.read_pcd(DATA / "milk.pcd")
    v = P.voxel_down_sample(model, 0.005)
    assert len(v) == bench("milk_model_leaf5mm")["voxel"]["out"]
    n, _ = P.estimate_normals(v, radius=0.03)
    h = P.vfh(v, n)
    frame = P.segment_frame(scene(SCENES["milk_cartoon_leaf5mm"]))
    d = [P.chi_squared(h, c.vfh) for c in frame.clusters]
    assert int(np.argmin(d)) == 0
    ref = json.loads((REF / "matching_chi2.json").read_text())["distances"]
    np.testing.assert_allclose(d, [ref[f"cluster_{k}"] for k in range(10)], rtol=0.02, atol=0.05)


@pytest.mark.parametrize("folder", sorted(SCENES))
@pytest.mark.parametrize("source", ["icp_source_exact.pcd", "icp_source_resampled.pcd"])
@pytest.mark.parametrize("method", ["point_to_plane", "point_to_point", "generalized"])
def test_icp_recovers_inverse_of_gt(folder: str, source: str, method: str) -> None:
    target = P.read_pcd(REF / folder / "icp_target.pcd").points
    src = P.read_pcd(REF / folder / source).points
    t_gt = np.loadtxt(REF / folder / "icp_T_gt.txt")
    r = P.icp(src, target, max_correspondence_distance=0.05, method=method, max_iterations=50)
    assert r.transform.shape == (4, 4) and r.iterations >= 1 and 0.9 < r.fitness <= 1.0
    e = r.transform @ t_gt
    homo = np.c_[target, np.ones(len(target))]
    rms_mm = 1000 * np.sqrt(np.mean(np.sum((homo @ e.T - homo)[:, :3] ** 2, axis=1)))
    if method != "point_to_point" or folder == "milk_cartoon_leaf5mm":
        assert rms_mm < 0.5 and rot_angle_deg(e[:3, :3]) < 0.1
    else:
        # PCL's point-to-point stalls here too (3.93 mm, reference pcl_bench.json): a local minimum
        assert rms_mm < 5.0


@pytest.mark.skipif(not DATA.is_dir(), reason=missing_reason(DATA))
@pytest.mark.parametrize("method", ["point_to_plane", "point_to_point", "generalized"])
def test_prepared_target_gives_the_same_icp(method: str) -> None:
    """An IcpTarget prepared once (kd-tree, normals) aligns exactly as the plain call, again and
    again."""
    folder = REF / "mosd_test45_leaf5mm"
    target = P.read_pcd(folder / "icp_target.pcd").points
    src = P.read_pcd(folder / "icp_source_resampled.pcd").points
    prepared = P.IcpTarget(target, with_normals=method != "point_to_point")
    assert len(prepared) == len(target)
    plain = P.icp(src, target, 0.05, method=method)
    for _ in range(2):
        again = P.icp(src, prepared, 0.05, method=method)
        np.testing.assert_array_equal(again.transform, plain.transform)
        assert again.fitness == plain.fitness and again.iterations == plain.iterations
    if method == "point_to_point":
        for needs_normals in ("point_to_plane", "generalized"):
            with pytest.raises(InvalidInput, match="normals"):
                P.icp(src, P.IcpTarget(target, with_normals=False), 0.05, method=needs_normals)


def test_icp_rejects_bad_parameters() -> None:
    pts = np.random.default_rng(0).normal(size=(100, 3))
    with pytest.raises(InvalidParameter):
        P.icp(pts, pts, max_correspondence_distance=0.0)
    with pytest.raises(InvalidParameter):
        P.icp(pts, pts, 0.05, method="gicp")  # type: ignore[arg-type]
    with pytest.raises(InvalidInput, match="3 finite source points"):
        P.icp(pts[:2], pts, 0.05, method="generalized")


MOSD = ["mosd_test36.pcd", "mosd_test45.pcd", "mosd_test50.pcd"]


@pytest.mark.skipif(not DATA.is_dir(), reason=missing_reason(DATA))
@pytest.mark.parametrize("name", MOSD)
def test_mosd_objects_match_ground_truth(name: str) -> None:
    """Clusters vs ground-truth labels (label // 10): mean IoU >= 0.9 over objects that do not
    touch another object (those whose best cluster holds no other object)."""
    c = scene(name)
    frame = P.segment_frame(c)
    gt = (c.labels // 10).astype(np.int64)
    objects = [int(o) for o in np.unique(gt) if o >= 2]
    masks = [np.zeros(len(c), bool) for _ in frame.clusters]
    for m, cl in zip(masks, frame.clusters, strict=True):
        m[cl.indices] = True
    ious = []
    for o in objects:
        g = gt == o
        scores = [(g & m).sum() / (g | m).sum() for m in masks]
        k = int(np.argmax(scores))
        others = [p for p in objects if p != o and ((gt == p) & masks[k]).sum() > 0.1 * (gt == p).sum()]
        if not others:
            ious.append(scores[k])
    assert ious, "every object touches another"
    assert np.mean(ious) >= 0.9


def test_depth_frame_to_objects() -> None:
    """The issue-8 path: a depth image -> from_depth -> segment_objects -> per-object pixel masks."""
    c = scene("mosd_test36.pcd")
    z = c.points[:, 2].reshape(480, 640)
    depth_mm = np.where(np.isfinite(z), np.round(z * 1000), 0).astype(np.uint16)
    cloud = P.from_depth(depth_mm, fx=525.0, fy=525.0, cx=319.5, cy=239.5, depth_scale=0.001)
    objects = P.segment_objects(cloud)
    assert len(objects) == 3
    gt = (c.labels // 10).astype(np.int64)
    for o in objects:
        assert o.indices.max() < 640 * 480
        labels, counts = np.unique(gt[o.indices], return_counts=True)
        assert labels[np.argmax(counts)] >= 2 and counts.max() > 0.9 * len(o.indices)
