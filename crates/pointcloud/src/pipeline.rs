//! The frame pipeline (thesis ch. 4): finite points → voxel grid → RANSAC table plane → the
//! rest → Euclidean clusters → per cluster normals, VFH, CRH, centroid and bounding box.
//!
//! Each stage is the crate's stand-alone function with the same parameters; this module only
//! chains them and maps every cluster back to the input points (so an organized frame gives a
//! pixel mask per object).

use rayon::prelude::*;

use crate::cluster::{ClusterParams, euclidean_clusters};
use crate::convexity::split_by_convexity;
use crate::passthrough::crop_to_nan;
use crate::scene::SceneParams;
use crate::crh::{CRH_BINS, crh};
use crate::normals::{Neighbourhood, estimate_normals};
use crate::ransac::{PlaneParams, extract_outliers, segment_plane, segment_plane_perpendicular};
use crate::vfh::{VFH_BINS, VfhParams, vfh};
use crate::voxel::voxel_down_sample_with_map;
use crate::{Point, Result, check_positive};

/// Parameters of [`segment_objects`]; the defaults are the thesis/PCL reference settings.
#[derive(Debug, Clone, Copy)]
pub struct SegmentParams {
    /// Voxel edge, metres.
    pub voxel_size: f64,
    /// RANSAC inlier distance of the support plane, metres.
    pub plane_threshold: f64,
    /// RANSAC iteration limit.
    pub plane_max_iterations: usize,
    /// RANSAC seed.
    pub seed: u64,
    /// Euclidean clustering tolerance, metres.
    pub cluster_tolerance: f64,
    /// Smallest cluster kept, points (after the voxel grid).
    pub min_cluster_size: usize,
    /// Largest cluster kept, points.
    pub max_cluster_size: usize,
    /// Normal-estimation radius inside each cluster, metres.
    pub normal_radius: f64,
    /// Sensor position, metres (normals are flipped towards it; VFH viewpoint).
    pub viewpoint: [f32; 3],
    /// Fill VFH's size component.
    pub vfh_size_component: bool,
    /// Process clusters on rayon threads.
    pub parallel: bool,
}

impl Default for SegmentParams {
    fn default() -> Self {
        Self {
            voxel_size: 0.005,
            plane_threshold: 0.01,
            plane_max_iterations: 1000,
            seed: 0,
            cluster_tolerance: 0.02,
            min_cluster_size: 100,
            max_cluster_size: 10_000_000,
            normal_radius: 0.03,
            viewpoint: [0.0; 3],
            vfh_size_component: false,
            parallel: true,
        }
    }
}

/// One segmented object.
#[derive(Debug, Clone)]
pub struct Cluster {
    /// Voxel centroids of the object, metres.
    pub points: Vec<Point>,
    /// Their normals (towards the viewpoint).
    pub normals: Vec<Point>,
    /// Their curvature.
    pub curvature: Vec<f32>,
    /// Mean of `points`, metres.
    pub centroid: [f64; 3],
    /// Axis-aligned bounding box corners, metres.
    pub bbox_min: [f32; 3],
    /// Axis-aligned bounding box corners, metres.
    pub bbox_max: [f32; 3],
    /// Viewpoint Feature Histogram.
    pub vfh: [f32; VFH_BINS],
    /// Camera Roll Histogram.
    pub crh: [f32; CRH_BINS],
    /// Indices of the input points whose voxel belongs to this object, ascending.
    pub indices: Vec<u32>,
}

/// Result of [`segment_objects`].
#[derive(Debug, Clone, Default)]
pub struct Frame {
    /// Objects, largest first.
    pub clusters: Vec<Cluster>,
    /// Support plane `[a, b, c, d]` (None when no plane was found).
    pub plane: Option<[f64; 4]>,
    /// Number of plane inliers (voxels).
    pub plane_inliers: usize,
    /// Number of voxels.
    pub voxels: usize,
    /// Per-stage wall times, seconds: voxel, plane, cluster, features.
    pub timings: [f64; 4],
    /// Wall time of the convexity split, seconds (0 without it; part of `timings`' cluster).
    pub split_time: f64,
    /// Points inside the workspace box (None without one).
    pub workspace_points: Option<usize>,
}

/// Segments the objects standing on the dominant plane of a frame.
pub fn segment_objects(points: &[Point], p: &SegmentParams) -> Result<Frame> {
    segment_scene(points, None, p, &SceneParams::default())
}

/// [`segment_objects`] with scene priors ([`SceneParams`]): a workspace box, the support plane
/// perpendicular to `up` (objects = points above it), and touching objects split by convexity.
/// `rgba` (packed `0xAARRGGBB`, one per point) feeds the split's colour terms.
pub fn segment_scene(points: &[Point], rgba: Option<&[u32]>, p: &SegmentParams, s: &SceneParams) -> Result<Frame> {
    check_positive("normal_radius", p.normal_radius)?;
    s.check()?;
    if let Some(c) = rgba
        && c.len() != points.len()
    {
        return Err(crate::Error::InvalidInput(format!("{} colours for {} points", c.len(), points.len())));
    }
    let t0 = std::time::Instant::now();
    let cropped;
    let (points, workspace_points) = match &s.workspace {
        Some(b) => {
            let (c, n) = crop_to_nan(points, b)?;
            cropped = c;
            (&cropped[..], Some(n))
        }
        None => (points, None),
    };
    let vox = voxel_down_sample_with_map(points, p.voxel_size)?;
    let t1 = std::time::Instant::now();
    let pp = PlaneParams { distance_threshold: p.plane_threshold, max_iterations: p.plane_max_iterations, seed: p.seed, ..PlaneParams::default() };
    let plane = match s.unit_up() {
        Some(up) => segment_plane_perpendicular(&vox.points, &pp, up, s.up_eps)?,
        None => segment_plane(&vox.points, &pp)?,
    };
    let inl: &[u32] = plane.as_ref().map_or(&[], |pl| &pl.inliers);
    let (mut objects, mut object_idx) = extract_outliers(&vox.points, inl);
    if let (Some(up), Some(pl)) = (s.unit_up(), &plane) {
        // objects stand on the plane: keep the side `up` points to
        let c = pl.coefficients;
        let side = if c[0] * up[0] + c[1] * up[1] + c[2] * up[2] >= 0.0 { 1.0 } else { -1.0 };
        let keep: Vec<bool> = objects.iter().map(|q| side * (c[0] * f64::from(q[0]) + c[1] * f64::from(q[1]) + c[2] * f64::from(q[2]) + c[3]) > 0.0).collect();
        let mut k = keep.iter();
        object_idx.retain(|_| *k.next().unwrap_or(&false));
        let mut k = keep.iter();
        objects.retain(|_| *k.next().unwrap_or(&false));
    }
    let t2 = std::time::Instant::now();
    let mut clusters = euclidean_clusters(&objects, &ClusterParams { tolerance: p.cluster_tolerance, min_size: p.min_cluster_size, max_size: p.max_cluster_size })?;
    let t_split = std::time::Instant::now();
    if let Some(cp) = &s.split {
        let colours: Option<Vec<[f32; 3]>> = rgba.map(|c| voxel_colours(c, &vox.point_to_voxel, vox.points.len()));
        let split_one = |c: &Vec<u32>| -> Result<Vec<Vec<u32>>> {
            let pts: Vec<Point> = c.iter().map(|&i| objects[i as usize]).collect();
            let col: Option<Vec<[f32; 3]>> = colours.as_ref().map(|vc| c.iter().map(|&i| vc[object_idx[i as usize] as usize]).collect());
            let parts = split_by_convexity(&pts, col.as_deref(), &crate::convexity::ConvexityParams { viewpoint: p.viewpoint, ..*cp })?;
            Ok(parts.into_iter().filter(|s| s.len() >= p.min_cluster_size).map(|s| s.into_iter().map(|k| c[k as usize]).collect()).collect())
        };
        let parts: Vec<Vec<Vec<u32>>> = if p.parallel { clusters.par_iter().map(split_one).collect::<Result<_>>()? } else { clusters.iter().map(split_one).collect::<Result<_>>()? };
        clusters = parts.into_iter().flatten().map(|mut s| {
            s.sort_unstable();
            s
        }).collect();
        clusters.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    }
    let split_time = if s.split.is_some() { t_split.elapsed().as_secs_f64() } else { 0.0 };
    let t3 = std::time::Instant::now();
    // voxel -> cluster, then input point -> cluster
    let mut voxel_cluster = vec![u32::MAX; vox.points.len()];
    for (ci, c) in clusters.iter().enumerate() {
        for &i in c {
            voxel_cluster[object_idx[i as usize] as usize] = ci as u32;
        }
    }
    let mut member: Vec<Vec<u32>> = vec![Vec::new(); clusters.len()];
    for (i, &v) in vox.point_to_voxel.iter().enumerate() {
        if v != u32::MAX {
            let c = voxel_cluster[v as usize];
            if c != u32::MAX {
                member[c as usize].push(i as u32);
            }
        }
    }
    let describe = |(c, indices): (&Vec<u32>, Vec<u32>)| -> Result<Cluster> {
        let pts: Vec<Point> = c.iter().map(|&i| objects[i as usize]).collect();
        let (normals, curvature) = estimate_normals(&pts, &pts, Neighbourhood::Radius(p.normal_radius), p.viewpoint, false)?;
        let h = vfh(&pts, &normals, &VfhParams { size_component: p.vfh_size_component, viewpoint: p.viewpoint })?;
        let mut s = [0.0f64; 3];
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for q in &pts {
            for d in 0..3 {
                s[d] += f64::from(q[d]);
                lo[d] = lo[d].min(q[d]);
                hi[d] = hi[d].max(q[d]);
            }
        }
        let centroid = s.map(|v| v / pts.len() as f64);
        let r = crh(&pts, &normals, Some(centroid))?;
        Ok(Cluster { points: pts, normals, curvature, centroid, bbox_min: lo, bbox_max: hi, vfh: h, crh: r, indices })
    };
    let work: Vec<(&Vec<u32>, Vec<u32>)> = clusters.iter().zip(member).collect();
    let out: Vec<Cluster> = if p.parallel {
        work.into_par_iter().map(describe).collect::<Result<_>>()?
    } else {
        work.into_iter().map(describe).collect::<Result<_>>()?
    };
    let t4 = std::time::Instant::now();
    Ok(Frame {
        clusters: out,
        plane: plane.as_ref().map(|pl| pl.coefficients),
        plane_inliers: inl.len(),
        voxels: vox.points.len(),
        timings: [(t1 - t0).as_secs_f64(), (t2 - t1).as_secs_f64(), (t3 - t2).as_secs_f64(), (t4 - t3).as_secs_f64()],
        split_time,
        workspace_points,
    })
}

/// Mean RGB (0–255) of the input points of every voxel.
fn voxel_colours(rgba: &[u32], point_to_voxel: &[u32], voxels: usize) -> Vec<[f32; 3]> {
    let mut acc = vec![[0.0f64; 4]; voxels];
    for (&c, &v) in rgba.iter().zip(point_to_voxel) {
        if let Some(a) = acc.get_mut(v as usize) {
            a[0] += f64::from((c >> 16) & 0xff);
            a[1] += f64::from((c >> 8) & 0xff);
            a[2] += f64::from(c & 0xff);
            a[3] += 1.0;
        }
    }
    acc.iter().map(|a| if a[3] > 0.0 { [a[0] / a[3], a[1] / a[3], a[2] / a[3]].map(|v| v as f32) } else { [0.0; 3] }).collect()
}
