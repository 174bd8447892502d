"""Point-cloud perception (Python face of the ``pointcloud`` Rust crate).

PCD/PLY I/O, clouds from depth images, voxel grid, RANSAC plane, Euclidean clusters, normals,
VFH, CRH, ICP, and the frame pipeline :func:`segment_objects` (thesis ch. 4), all with PCL 1.13
semantics. Units: metres, radians. Plots live in :mod:`manualbot.perception.plots`.
"""

from __future__ import annotations

from .cloud import PointCloud, from_depth, read_pcd, read_ply, write_pcd, write_ply
from .features import (
    Cluster,
    Frame,
    IcpResult,
    IcpTarget,
    chi_squared,
    crh,
    estimate_normals,
    euclidean_clusters,
    icp,
    segment_frame,
    segment_objects,
    segment_plane,
    vfh,
    voxel_down_sample,
)
from .scene import ConvexSplit, Workspace

__all__ = [
    "PointCloud", "read_pcd", "write_pcd", "read_ply", "write_ply", "from_depth",
    "voxel_down_sample", "segment_plane", "euclidean_clusters", "estimate_normals", "vfh", "crh",
    "chi_squared", "icp", "IcpResult", "IcpTarget", "segment_objects", "segment_frame", "Cluster", "Frame",
    "Workspace", "ConvexSplit",
]
