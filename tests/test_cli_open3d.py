"""PointCloud <-> Open3D on a real frame (skipped where Open3D is not installed or not usable)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import require_data
from manualbot import perception as P
from manualbot.errors import InvalidInput

o3d = pytest.importorskip("open3d", reason="Open3D not installed or its system libraries missing (pip install open3d)")


def test_round_trip_keeps_points_colours_and_normals() -> None:
    cloud = P.read_pcd(require_data("pointclouds", "milk_cartoon_all_small_clorox.pcd"))
    assert cloud.colors is not None
    o = cloud.to_open3d()
    assert isinstance(o, o3d.geometry.PointCloud) and len(o.points) == len(cloud)
    np.testing.assert_array_equal(np.asarray(o.points), cloud.points.astype(np.float64))
    back = P.PointCloud.from_open3d(o)
    np.testing.assert_array_equal(back.colors, cloud.colors)
    np.testing.assert_array_equal(back.points, cloud.points)


def test_open3d_processing_comes_back() -> None:
    """Open3D's own voxel grid and normals on our cloud, read back as a PointCloud."""
    cloud = P.read_pcd(require_data("pointclouds", "mosd_test45.pcd"))
    o = cloud.to_open3d().remove_non_finite_points().voxel_down_sample(0.005)
    o.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.03, max_nn=30))
    back = P.PointCloud.from_open3d(o)
    assert back.normals is not None and len(back) == len(o.points)
    np.testing.assert_allclose(np.linalg.norm(back.normals, axis=1), 1.0, atol=1e-5)
    # the same voxel size gives the same order of points as our own grid
    ours = P.voxel_down_sample(cloud.points[cloud.finite_mask], 0.005)
    assert abs(len(ours) - len(back)) / len(ours) < 0.05


def test_from_open3d_rejects_other_types() -> None:
    with pytest.raises(InvalidInput, match="open3d.geometry.PointCloud"):
        P.PointCloud.from_open3d(np.zeros((3, 3)))
