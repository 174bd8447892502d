//! Object recognition and 6-DOF pose of segmented clusters against a database of object views
//! (thesis §4.4–4.5): VFH matching → CRH-roll pose hypotheses → cheap ranking → ICP → verification.
//!
//! Per cluster (points in the camera frame, metres, sensor at the origin):
//!
//! 1. **match**: the `k` views nearest by VFH (chi-squared), plus the `per_label` nearest views of
//!    every object, views closer than `min_view_angle` (rad) to a chosen view of the same object
//!    skipped;
//! 2. **hypotheses**: per candidate view the `rolls` highest peaks of the circular
//!    cross-correlation of the CRHs (4° bins); the view is turned onto the cluster's view ray,
//!    rolled, and its centroid moved onto the cluster's, giving `T_object_camera`;
//! 3. **rank**: every hypothesis is scored on a subsample of the cluster by a truncated quadratic
//!    kernel of the distance to the object's surface, looked up in a distance field built once
//!    per object model (no search per point);
//! 4. **refine**: point-to-plane ICP ([`crate::icp::icp_prepared`], the model's kd-tree and
//!    normals prepared once) — coarse on a subsample with 3× the inlier distance, then fine on a
//!    larger subsample — for the best-ranked hypothesis first; only if it is not accepted, for
//!    the `per_object` best-ranked hypotheses of every object (the `refine` best after their
//!    coarse ICP go on);
//! 5. **verify**: score = fraction of the fine ICP's points within `inlier_distance` of the
//!    posed model × fraction of the model's visible points (z-buffered) that the cluster
//!    explains ([`model_coverage`]). The best score wins; `accept` stops the search early.
//!
//! Subsamples are drawn by a fixed-seed shuffle, so results are deterministic and independent
//! of the thread count.

use nalgebra::{Matrix3, Matrix4, Vector3};
use rayon::prelude::*;

use crate::crh::CRH_BINS;
use crate::grid::Grid;
use crate::histogram::{HistogramMetric, distance};
use crate::icp::{IcpMethod, IcpParams, IcpTarget, icp_prepared};
use crate::math::bounds;
use crate::vfh::VFH_BINS;
use crate::{Error, Point, Result, check_positive};

/// One database view.
#[derive(Debug, Clone)]
pub struct View {
    /// Index of its object in [`Database::labels`].
    pub object: usize,
    /// Its Viewpoint Feature Histogram.
    pub vfh: [f32; VFH_BINS],
    /// Its Camera Roll Histogram.
    pub crh: [f32; CRH_BINS],
    /// Centroid of its points in its camera frame, metres.
    pub centroid: [f64; 3],
    /// `T_object_camera` of the view, 4x4 row-major, metres.
    pub view_pose: [[f64; 4]; 4],
}

/// Distance from the centres of a regular grid of cells to the nearest model point, truncated
/// at `reach` and quantised to `reach / 254` (255: farther), so that a model's field stays small
/// enough for the cache.
#[derive(Debug, Clone)]
struct DistanceField {
    origin: [f32; 3],
    inv: f32,
    dims: [usize; 3],
    step: f32,
    d: Vec<u8>,
}

impl DistanceField {
    /// Cells of `cell` metres over the points' box grown by `reach`; cells farther than `reach`
    /// from every point hold infinity.
    fn new(points: &[Point], cell: f32, reach: f32) -> Self {
        let (lo, hi) = bounds(points);
        // large models get coarser cells: at most MAX_FIELD_CELLS (8 MB)
        let extent: [f32; 3] = std::array::from_fn(|d| hi[d] - lo[d] + 2.0 * (reach + cell));
        let cell = cell.max((extent[0] * extent[1] * extent[2] / MAX_FIELD_CELLS as f32).cbrt());
        let origin = [lo[0] - reach - cell, lo[1] - reach - cell, lo[2] - reach - cell];
        let dims: [usize; 3] = std::array::from_fn(|d| (((hi[d] - lo[d] + 2.0 * (reach + cell)) / cell).ceil() as usize).max(1));
        let mut d = vec![f32::INFINITY; dims[0] * dims[1] * dims[2]];
        let r = (reach / cell).ceil() as i64;
        let r2 = reach * reach;
        for p in points {
            let c: [i64; 3] = std::array::from_fn(|k| ((p[k] - origin[k]) / cell).floor() as i64);
            for i in (c[0] - r).max(0)..=(c[0] + r).min(dims[0] as i64 - 1) {
                let x = origin[0] + (i as f32 + 0.5) * cell - p[0];
                for j in (c[1] - r).max(0)..=(c[1] + r).min(dims[1] as i64 - 1) {
                    let y = origin[1] + (j as f32 + 0.5) * cell - p[1];
                    let xy = x * x + y * y;
                    if xy > r2 {
                        continue;
                    }
                    let row = (i as usize * dims[1] + j as usize) * dims[2];
                    for k in (c[2] - r).max(0)..=(c[2] + r).min(dims[2] as i64 - 1) {
                        let z = origin[2] + (k as f32 + 0.5) * cell - p[2];
                        let dd = xy + z * z;
                        let slot = &mut d[row + k as usize];
                        if dd < *slot {
                            *slot = dd;
                        }
                    }
                }
            }
        }
        let step = reach / 254.0;
        let d = d.into_iter().map(|v| if v <= r2 { (v.sqrt() / step).round().min(254.0) as u8 } else { 255 }).collect();
        Self { origin, inv: 1.0 / cell, dims, step, d }
    }

    #[inline]
    fn at(&self, q: &Vector3<f64>) -> f32 {
        let i = ((q.x as f32 - self.origin[0]) * self.inv).floor();
        let j = ((q.y as f32 - self.origin[1]) * self.inv).floor();
        let k = ((q.z as f32 - self.origin[2]) * self.inv).floor();
        if i < 0.0 || j < 0.0 || k < 0.0 {
            return f32::INFINITY;
        }
        let (i, j, k) = (i as usize, j as usize, k as usize);
        if i >= self.dims[0] || j >= self.dims[1] || k >= self.dims[2] {
            return f32::INFINITY;
        }
        match self.d[(i * self.dims[1] + j) * self.dims[2] + k] {
            255 => f32::INFINITY,
            v => f32::from(v) * self.step,
        }
    }
}

fn diagonal(points: &[Point]) -> f64 {
    let (lo, hi) = bounds(points);
    (0..3).map(|d| f64::from(hi[d] - lo[d]).powi(2)).sum::<f64>().sqrt()
}

/// An object's surface model prepared for recognition: ICP target and distance field.
#[derive(Debug, Clone)]
pub struct ObjectModel {
    points: Vec<Point>,
    /// Which points the coverage check probes (all of them z-buffer): a random subsample.
    probe: Vec<bool>,
    target: IcpTarget,
    field: DistanceField,
}

/// Model points the coverage check probes (a random subsample of larger models).
const COVERAGE_POINTS: usize = 1500;

/// Cell edge of the models' distance fields, metres.
const FIELD_CELL: f32 = 0.004;
/// How far the distance fields reach from the surface, metres.
const FIELD_REACH: f32 = 0.03;
/// Largest number of cells of a distance field.
const MAX_FIELD_CELLS: usize = 8_000_000;

impl ObjectModel {
    /// `points` and `normals` of the object's surface in its own frame, metres (finite).
    pub fn new(points: &[Point], normals: &[Point]) -> Result<Self> {
        if points.len() < 10 {
            return Err(Error::InvalidInput(format!("an object model needs >= 10 points, got {}", points.len())));
        }
        if points.len() != normals.len() {
            return Err(Error::InvalidInput(format!("{} model points but {} normals", points.len(), normals.len())));
        }
        if !points.iter().chain(normals).all(crate::is_finite) {
            return Err(Error::InvalidInput("model points and normals must be finite".into()));
        }
        let (lo, hi) = bounds(points);
        if (0..3).any(|d| hi[d] - lo[d] > 10.0) {
            return Err(Error::InvalidInput("an object model larger than 10 m".into()));
        }
        Ok(Self {
            points: points.to_vec(),
            probe: probe_mask(points.len(), COVERAGE_POINTS),
            target: IcpTarget::new(points, Some(normals), true)?,
            field: DistanceField::new(points, FIELD_CELL, FIELD_REACH),
        })
    }

    /// Number of model points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True without points (never for a constructed model).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// The views and object models recognition matches against.
#[derive(Debug, Clone)]
pub struct Database {
    views: Vec<View>,
    models: Vec<ObjectModel>,
    twiddles: Vec<(f64, f64)>,
    /// The largest bounding-box diagonal of the models, metres.
    max_diagonal: f64,
}

impl Database {
    /// `models[o]` is the surface model of object `o`; every view names its object by index.
    pub fn new(views: Vec<View>, models: Vec<ObjectModel>) -> Result<Self> {
        if views.is_empty() {
            return Err(Error::InvalidInput("the object database is empty".into()));
        }
        for (i, v) in views.iter().enumerate() {
            if v.object >= models.len() {
                return Err(Error::InvalidInput(format!("view {i} names object {} of {}", v.object, models.len())));
            }
            if !v.vfh.iter().chain(&v.crh).all(|x| x.is_finite()) || !v.centroid.iter().chain(v.view_pose.iter().flatten()).all(|x| x.is_finite()) {
                return Err(Error::InvalidInput(format!("view {i} has non-finite values")));
            }
        }
        let max_diagonal = models.iter().map(|m| diagonal(&m.points)).fold(0.0, f64::max);
        Ok(Self { views, models, twiddles: twiddles(), max_diagonal })
    }

    /// Number of views.
    #[must_use]
    pub fn len(&self) -> usize {
        self.views.len()
    }

    /// True without views (never for a constructed database).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.views.is_empty()
    }
}

/// Parameters of [`recognize_cluster`]; distances in metres, angles in radians.
#[derive(Debug, Clone, Copy)]
pub struct RecognitionParams {
    /// Views nearest by VFH taken whatever their object.
    pub k: usize,
    /// CRH peaks (rolls) per view.
    pub rolls: usize,
    /// Nearest views of every object taken.
    pub per_label: usize,
    /// Views of one object closer than this (angle between view directions) are skipped.
    pub min_view_angle: f64,
    /// Inlier distance of the fine ICP and the verification.
    pub inlier_distance: f64,
    /// Cluster points used to rank hypotheses.
    pub rank_points: usize,
    /// Cluster points used by the coarse ICP.
    pub coarse_points: usize,
    /// Cluster points used by the fine ICP; its fitness over them is the verified fitness.
    pub fine_points: usize,
    /// Hypotheses of each object given a coarse ICP when the best-ranked one is not accepted.
    pub per_object: usize,
    /// Coarse ICPs that go on to the fine ICP and the verification.
    pub refine: usize,
    /// Iteration limits of the coarse and fine ICP.
    pub coarse_iterations: usize,
    /// See `coarse_iterations`.
    pub fine_iterations: usize,
    /// The fine ICP stops when an increment is below this (rad and m) or the inlier RMSE changes
    /// by less than this fraction.
    pub fine_tolerance: f64,
    /// A verified score at least this stops the search.
    pub accept: f64,
    /// Radius within which 3 cluster points explain a model point ([`model_coverage`]).
    pub coverage_radius: f64,
    /// Focal length of the z-buffer, pixels.
    pub focal: f64,
    /// Z-buffer bin, pixels.
    pub bin_pixels: f64,
    /// Model points this far behind their bin's nearest are hidden.
    pub depth_tolerance: f64,
    /// Work on rayon threads (over clusters).
    pub parallel: bool,
    /// A verified score below this leaves the cluster unknown (for callers that label).
    pub min_score: f64,
}

impl Default for RecognitionParams {
    fn default() -> Self {
        Self {
            k: 5,
            rolls: 4,
            per_label: 3,
            min_view_angle: 20f64.to_radians(),
            inlier_distance: 0.008,
            rank_points: 160,
            coarse_points: 300,
            fine_points: 500,
            per_object: 4,
            refine: 3,
            coarse_iterations: 30,
            fine_iterations: 15,
            fine_tolerance: 1e-5,
            accept: 0.9,
            coverage_radius: 0.012,
            focal: 525.0,
            bin_pixels: 4.0,
            depth_tolerance: 0.01,
            parallel: true,
            min_score: 0.9,
        }
    }
}

impl RecognitionParams {
    /// Checks every setting against its range and the crate's limits.
    pub fn check(&self) -> Result<()> {
        check_positive("inlier_distance", self.inlier_distance)?;
        check_positive("coverage_radius", self.coverage_radius)?;
        check_positive("focal", self.focal)?;
        check_positive("bin_pixels", self.bin_pixels)?;
        let tolerance_ok = |v: f64| v.is_finite() && v >= 0.0;
        if !tolerance_ok(self.fine_tolerance) || !tolerance_ok(self.depth_tolerance) || !self.min_view_angle.is_finite() || !self.accept.is_finite() || !self.min_score.is_finite() {
            return Err(Error::InvalidParameter("fine_tolerance, depth_tolerance, min_view_angle, accept and min_score must be finite (tolerances >= 0)".into()));
        }
        if self.rolls == 0 || self.refine == 0 || self.rank_points == 0 || self.coarse_points < 6 || self.fine_points < 6 || self.coarse_iterations == 0 || self.fine_iterations == 0 {
            return Err(Error::InvalidParameter("rolls, refine, rank_points, coarse/fine iterations must be >= 1 and coarse_points, fine_points >= 6".into()));
        }
        if self.k == 0 && self.per_label == 0 {
            return Err(Error::InvalidParameter("k or per_label must be >= 1".into()));
        }
        use crate::limits::{MAX_HYPOTHESES, MAX_RECOGNITION_ITERATIONS, MAX_RECOGNITION_POINTS, check_count};
        for (name, v) in [("k", self.k), ("per_label", self.per_label), ("per_object", self.per_object), ("refine", self.refine)] {
            check_count(name, v, MAX_HYPOTHESES)?;
        }
        check_count("rolls", self.rolls, crate::crh::CRH_BINS)?;
        for (name, v) in [("rank_points", self.rank_points), ("coarse_points", self.coarse_points), ("fine_points", self.fine_points)] {
            check_count(name, v, MAX_RECOGNITION_POINTS)?;
        }
        for (name, v) in [("coarse_iterations", self.coarse_iterations), ("fine_iterations", self.fine_iterations)] {
            check_count(name, v, MAX_RECOGNITION_ITERATIONS)?;
        }
        Ok(())
    }
}

/// A cluster to recognise: its points (camera frame, metres; only points with normals), VFH and
/// CRH as [`crate::pipeline::segment_objects`] computes them.
#[derive(Debug, Clone, Copy)]
pub struct ClusterQuery<'a> {
    /// Voxel centroids, metres.
    pub points: &'a [Point],
    /// Viewpoint Feature Histogram.
    pub vfh: &'a [f32; VFH_BINS],
    /// Camera Roll Histogram about the points' mean.
    pub crh: &'a [f32; CRH_BINS],
}

/// The support plane the segmentation removed: model points within `distance` of it are not
/// expected in a cluster.
#[derive(Debug, Clone, Copy)]
pub struct SupportPlane {
    /// `[a, b, c, d]` of `a x + b y + c z + d = 0` (unit normal), camera frame.
    pub coefficients: [f64; 4],
    /// Metres.
    pub distance: f64,
}

/// The best hypothesis for a cluster.
#[derive(Debug, Clone)]
pub struct Recognition {
    /// Its object (index into the database's models).
    pub object: usize,
    /// `T_camera_object`, 4x4 row-major, metres.
    pub pose: [[f64; 4]; 4],
    /// `fitness × coverage`.
    pub score: f64,
    /// Fraction of cluster points within `inlier_distance` of the posed model.
    pub fitness: f64,
    /// Fraction of the posed model's visible points the cluster explains.
    pub coverage: f64,
    /// RMS distance of those inliers, metres.
    pub rmse: f64,
    /// The database view that seeded it.
    pub view: usize,
    /// Its chi-squared VFH distance.
    pub distance: f64,
    /// Pose hypotheses ranked.
    pub hypotheses: usize,
    /// ICP runs (coarse + fine).
    pub icp_runs: usize,
}

struct Hypothesis {
    view: usize,
    object: usize,
    distance: f64,
    init: Matrix4<f64>,
    rank: f64,
}

fn to_m4(m: &[[f64; 4]; 4]) -> Matrix4<f64> {
    Matrix4::from_fn(|r, c| m[r][c])
}

fn from_m4(m: &Matrix4<f64>) -> [[f64; 4]; 4] {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

fn rigid_inverse(t: &Matrix4<f64>) -> Matrix4<f64> {
    let r = t.fixed_view::<3, 3>(0, 0).transpose();
    let p = -(r * t.fixed_view::<3, 1>(0, 3));
    let mut o = Matrix4::identity();
    o.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    o.fixed_view_mut::<3, 1>(0, 3).copy_from(&p);
    o
}

/// The rotation CRH uses: the view ray through `c` onto +z (minimal rotation).
fn ray_to_z(c: &[f64; 3]) -> Matrix3<f64> {
    let len = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt().max(1e-30);
    let pn = [-c[0] / len, -c[1] / len, -c[2] / len];
    let axis = [pn[1], -pn[0], 0.0];
    let an = (axis[0] * axis[0] + axis[1] * axis[1]).sqrt();
    if an == 0.0 {
        return Matrix3::identity();
    }
    let k = Vector3::new(axis[0] / an, axis[1] / an, 0.0);
    let ang = -an.min(1.0).asin();
    let kx = k.cross_matrix();
    Matrix3::identity() + kx * ang.sin() + kx * kx * (1.0 - ang.cos())
}

fn rz(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// `(cos, sin)` of `2π m / 90`, m = 0..90: the inverse DFT of [`crh_rolls`].
fn twiddles() -> Vec<(f64, f64)> {
    (0..CRH_BINS).map(|m| (2.0 * std::f64::consts::PI * m as f64 / CRH_BINS as f64).sin_cos()).map(|(s, c)| (c, s)).collect()
}

/// Roll angles (radians, about the view ray) at the `n` highest peaks of the circular
/// cross-correlation of two CRHs (PCL's real-FFT layout), highest first, 4° resolution.
#[must_use]
pub fn crh_rolls(scene: &[f32; CRH_BINS], view: &[f32; CRH_BINS], n: usize) -> Vec<f64> {
    crh_rolls_with(scene, view, n, &twiddles())
}

fn crh_rolls_with(scene: &[f32; CRH_BINS], view: &[f32; CRH_BINS], n: usize, tw: &[(f64, f64)]) -> Vec<f64> {
    const N: usize = CRH_BINS;
    const H: usize = N / 2;
    let spec = |h: &[f32; N]| -> [(f64, f64); H + 1] {
        let mut x = [(0.0, 0.0); H + 1];
        x[0] = (f64::from(h[0]), 0.0);
        x[H] = (f64::from(h[N - 1]), 0.0);
        for (kk, slot) in x.iter_mut().enumerate().take(H).skip(1) {
            *slot = (f64::from(h[2 * kk - 1]), f64::from(h[2 * kk]));
        }
        x
    };
    let (a, b) = (spec(scene), spec(view));
    // X = A · conj(B)
    let x: Vec<(f64, f64)> = a.iter().zip(&b).map(|(&(ar, ai), &(br, bi))| (ar * br + ai * bi, ai * br - ar * bi)).collect();
    // inverse real DFT of length N (DC and Nyquist real)
    let corr: Vec<f64> = (0..N)
        .map(|t| {
            let mut s = x[0].0 + if t % 2 == 0 { x[H].0 } else { -x[H].0 };
            for (kk, &(re, im)) in x.iter().enumerate().take(H).skip(1) {
                let (c, sn) = tw[kk * t % N];
                s += 2.0 * (re * c - im * sn);
            }
            s / N as f64
        })
        .collect();
    let mut peaks: Vec<usize> = (0..N).filter(|&t| corr[t] >= corr[(t + N - 1) % N] && corr[t] >= corr[(t + 1) % N]).collect();
    peaks.sort_by(|&p, &q| corr[q].total_cmp(&corr[p]).then(p.cmp(&q)));
    peaks.into_iter().take(n).map(|t| (t as f64 * 4.0).to_radians()).collect()
}

/// Fraction of the posed model's *visible* points that the cluster explains.
///
/// The model (object frame) is moved by `pose` (`T_camera_object`) and z-buffered in bins of
/// `bin_pixels` pixels of a `focal`-pixel camera; points within `depth_tolerance` metres of their
/// bin's nearest are visible. A visible point is explained when at least 3 cluster points lie
/// closer than `radius` (`cluster_grid` is a [`Grid`] over the cluster with cells of `radius`).
/// Model points within the support plane's distance are not counted. With `probe`, only the
/// model points it marks are counted (all of them still hide what is behind them). 0 when
/// nothing is visible.
#[must_use]
#[allow(clippy::too_many_arguments)]
pub fn model_coverage(
    model: &[Point], probe: Option<&[bool]>, pose: &[[f64; 4]; 4], cluster_grid: &Grid, radius: f64, focal: f64, bin_pixels: f64, depth_tolerance: f64, plane: Option<&SupportPlane>,
) -> f64 {
    let t = to_m4(pose);
    let mut pts: Vec<Point> = Vec::with_capacity(model.len());
    let mut probed: Vec<bool> = Vec::with_capacity(model.len());
    for (i, p) in model.iter().enumerate() {
        let q = t.fixed_view::<3, 3>(0, 0) * Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])) + t.fixed_view::<3, 1>(0, 3);
        let q = [q.x as f32, q.y as f32, q.z as f32];
        if q[2] <= 1e-3 {
            continue;
        }
        if let Some(pl) = plane {
            let c = pl.coefficients;
            if pl.distance > 0.0 && c.iter().all(|v| v.is_finite()) {
                let d = (f64::from(q[0]) * c[0] + f64::from(q[1]) * c[1] + f64::from(q[2]) * c[2] + c[3]).abs();
                if d <= pl.distance {
                    continue;
                }
            }
        }
        pts.push(q);
        probed.push(probe.is_none_or(|m| m.get(i).copied().unwrap_or(false)));
    }
    if pts.is_empty() {
        return 0.0;
    }
    let scale = (focal / bin_pixels) as f32;
    let uv: Vec<(i64, i64)> = pts.iter().map(|q| (((scale * q[0] / q[2]).floor()) as i64, ((scale * q[1] / q[2]).floor()) as i64)).collect();
    let (mut u0, mut u1, mut v0, mut v1) = (i64::MAX, i64::MIN, i64::MAX, i64::MIN);
    for &(u, v) in &uv {
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    }
    // spans checked: far or grazing points give extreme bins (the map path takes those)
    let span = |a: i64, b: i64| b.checked_sub(a).and_then(|d| d.checked_add(1)).and_then(|d| usize::try_from(d).ok());
    let (w, h) = (span(u0, u1), span(v0, v1));
    let zbuf_ok = matches!((w, h), (Some(w), Some(h)) if w.saturating_mul(h) <= 4_000_000);
    let (w, h) = if zbuf_ok { (w.unwrap_or(0), h.unwrap_or(0)) } else { (0, 0) };
    let bin = |u: i64, v: i64| (u - u0) as usize * h + (v - v0) as usize;
    let mut zmin = if zbuf_ok { vec![f32::INFINITY; w * h] } else { Vec::new() };
    let mut zmap = std::collections::HashMap::new();
    for (q, &(u, v)) in pts.iter().zip(&uv) {
        if zbuf_ok {
            let s = &mut zmin[bin(u, v)];
            *s = s.min(q[2]);
        } else {
            let e = zmap.entry((u, v)).or_insert(f32::INFINITY);
            *e = f32::min(*e, q[2]);
        }
    }
    let r2 = (radius * radius) as f32;
    let tol = depth_tolerance as f32;
    let (mut visible, mut explained) = (0usize, 0usize);
    for ((q, &(u, v)), _) in pts.iter().zip(&uv).zip(&probed).filter(|(_, pr)| **pr) {
        let z0 = if zbuf_ok { zmin[bin(u, v)] } else { zmap[&(u, v)] };
        if q[2] > z0 + tol {
            continue;
        }
        visible += 1;
        let mut n = 0;
        cluster_grid.for_each_within(q, r2, |_, _| n += 1);
        if n >= 3 {
            explained += 1;
        }
    }
    if visible == 0 { 0.0 } else { explained as f64 / visible as f64 }
}

/// `m` distinct indices of `0..n` by a fixed-seed partial shuffle (all when `n <= m`), so that
/// samples do not alias with the voxel order of the points.
fn sample_indices(n: usize, m: usize) -> Vec<u32> {
    let mut idx: Vec<u32> = (0..n as u32).collect();
    if n <= m {
        return idx;
    }
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    for i in 0..m {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        let j = i + (s % (n - i) as u64) as usize;
        idx.swap(i, j);
    }
    idx.truncate(m);
    idx
}

/// A mask of `m` of `n` items ([`sample_indices`]).
fn probe_mask(n: usize, m: usize) -> Vec<bool> {
    let mut mask = vec![false; n];
    for i in sample_indices(n, m) {
        mask[i as usize] = true;
    }
    mask
}

/// `m` of the points ([`sample_indices`]).
fn subsample(points: &[Point], m: usize) -> Vec<Point> {
    sample_indices(points.len(), m).into_iter().map(|i| points[i as usize]).collect()
}

/// The candidate views of a cluster, in VFH order: `(view, distance)`.
fn candidates(db: &Database, vfh: &[f32; VFH_BINS], p: &RecognitionParams) -> Vec<(usize, f64)> {
    let mut order: Vec<(usize, f64)> = db.views.iter().enumerate().map(|(i, v)| (i, distance(HistogramMetric::ChiSquared, vfh, &v.vfh))).collect();
    order.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    let n_obj = db.models.len();
    let present: Vec<bool> = (0..n_obj).map(|o| db.views.iter().any(|v| v.object == o)).collect();
    let cos_min = p.min_view_angle.cos();
    let axis = |i: usize| -> [f64; 3] { let t = &db.views[i].view_pose; [t[0][2], t[1][2], t[2][2]] };
    let mut chosen: Vec<Vec<usize>> = vec![Vec::new(); n_obj];
    let mut out = Vec::new();
    for &(i, d) in &order {
        let o = db.views[i].object;
        if out.len() >= p.k && chosen[o].len() >= p.per_label {
            if (0..n_obj).all(|x| !present[x] || chosen[x].len() >= p.per_label) {
                break;
            }
            continue;
        }
        let a = axis(i);
        if chosen[o].iter().any(|&j| { let b = axis(j); a[0] * b[0] + a[1] * b[1] + a[2] * b[2] > cos_min }) {
            continue;
        }
        chosen[o].push(i);
        out.push((i, d));
    }
    out
}

/// Recognises one cluster (see the module doc). `None` when the cluster has fewer than 10
/// finite points, or is larger than any object could look (its bounding-box diagonal more than
/// 1.5 × the largest model's plus 2 cm: the table's surroundings, an appliance).
pub fn recognize_cluster(db: &Database, cluster: &ClusterQuery<'_>, plane: Option<&SupportPlane>, p: &RecognitionParams) -> Result<Option<Recognition>> {
    p.check()?;
    let pts: Vec<Point> = cluster.points.iter().copied().filter(crate::is_finite).collect();
    if pts.len() < 10 || !cluster.vfh.iter().chain(cluster.crh).all(|v| v.is_finite()) || diagonal(&pts) > 1.5 * db.max_diagonal + 0.02 {
        return Ok(None);
    }
    let cs = {
        let mut s = [0.0f64; 3];
        for q in &pts {
            for d in 0..3 {
                s[d] += f64::from(q[d]);
            }
        }
        s.map(|v| v / pts.len() as f64)
    };
    let rs_t = ray_to_z(&cs).transpose();
    let csv = Vector3::new(cs[0], cs[1], cs[2]);
    let rank_pts = subsample(&pts, p.rank_points);
    let tau = 3.0 * p.inlier_distance;
    let inv_tau2 = 1.0 / (tau * tau);
    // 2-3: hypotheses and their rank
    let mut hyps: Vec<Hypothesis> = Vec::new();
    for (view, dist) in candidates(db, cluster.vfh, p) {
        let v = &db.views[view];
        let model = &db.models[v.object];
        let ri = ray_to_z(&v.centroid);
        let c = Vector3::new(v.centroid[0], v.centroid[1], v.centroid[2]);
        let vp = to_m4(&v.view_pose);
        for theta in crh_rolls_with(cluster.crh, &v.crh, p.rolls, &db.twiddles) {
            let r = rs_t * rz(theta) * ri;
            let mut t_sv = Matrix4::identity();
            t_sv.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
            t_sv.fixed_view_mut::<3, 1>(0, 3).copy_from(&(csv - r * c));
            let init = vp * rigid_inverse(&t_sv); // T_object_camera
            let rot = init.fixed_view::<3, 3>(0, 0).into_owned();
            let tr = init.fixed_view::<3, 1>(0, 3).into_owned();
            let mut s = 0.0;
            for q in &rank_pts {
                let x = rot * Vector3::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2])) + tr;
                let d = f64::from(model.field.at(&x));
                if d < tau {
                    s += 1.0 - d * d * inv_tau2;
                }
            }
            hyps.push(Hypothesis { view, object: v.object, distance: dist, init, rank: s / rank_pts.len() as f64 });
        }
    }
    if hyps.is_empty() {
        return Ok(None);
    }
    let mut by_rank: Vec<usize> = (0..hyps.len()).collect();
    by_rank.sort_by(|&a, &b| hyps[b].rank.total_cmp(&hyps[a].rank).then(a.cmp(&b)));
    let coarse_pts = subsample(&pts, p.coarse_points);
    let fine_pts = subsample(&pts, p.fine_points);
    let grid = Grid::new(&pts, p.coverage_radius as f32);
    let coarse_params = IcpParams { max_correspondence_distance: tau, method: IcpMethod::PointToPlane, max_iterations: p.coarse_iterations, transformation_epsilon: 1e-4, relative_rmse: 1e-3 };
    let fine_params = IcpParams { max_correspondence_distance: p.inlier_distance, method: IcpMethod::PointToPlane, max_iterations: p.fine_iterations, transformation_epsilon: p.fine_tolerance, relative_rmse: p.fine_tolerance };
    let mut icp_runs = 0usize;
    let mut best: Option<Recognition> = None;
    let verify = |h: &Hypothesis, t0: &[[f64; 4]; 4]| -> Result<Recognition> {
        let model = &db.models[h.object];
        let r2 = icp_prepared(&fine_pts, &model.target, Some(*t0), &fine_params)?;
        let (fitness, rmse) = (r2.fitness, r2.inlier_rmse);
        let pose = from_m4(&rigid_inverse(&to_m4(&r2.transform)));
        let cov = model_coverage(&model.points, Some(&model.probe), &pose, &grid, p.coverage_radius, p.focal, p.bin_pixels, p.depth_tolerance, plane);
        Ok(Recognition { object: h.object, pose, score: fitness * cov, fitness, coverage: cov, rmse, view: h.view, distance: h.distance, hypotheses: 0, icp_runs: 0 })
    };
    let keep = |best: &mut Option<Recognition>, r: Recognition| {
        if best.as_ref().is_none_or(|b| r.score > b.score || (r.score == b.score && r.rmse < b.rmse)) {
            *best = Some(r);
        }
    };
    // 4-5: the best-ranked hypothesis alone first
    let first = &hyps[by_rank[0]];
    let r1 = icp_prepared(&coarse_pts, &db.models[first.object].target, Some(from_m4(&first.init)), &coarse_params)?;
    keep(&mut best, verify(first, &r1.transform)?);
    icp_runs += 2;
    if best.as_ref().is_none_or(|b| b.score < p.accept) {
        // then the best-ranked hypotheses of every object
        let mut taken = vec![0usize; db.models.len()];
        taken[first.object] = 1;
        let mut pick: Vec<usize> = Vec::new();
        for &i in &by_rank[1..] {
            let o = hyps[i].object;
            if taken[o] < p.per_object {
                taken[o] += 1;
                pick.push(i);
            }
        }
        let mut coarse: Vec<(f64, f64, usize, [[f64; 4]; 4])> = Vec::new();
        for &i in &pick {
            let h = &hyps[i];
            let r = icp_prepared(&coarse_pts, &db.models[h.object].target, Some(from_m4(&h.init)), &coarse_params)?;
            icp_runs += 1;
            coarse.push(((r.fitness * 100.0).round() / 100.0, r.inlier_rmse, i, r.transform));
        }
        coarse.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.total_cmp(&b.1)));
        for &(_, _, i, t0) in coarse.iter().take(p.refine) {
            keep(&mut best, verify(&hyps[i], &t0)?);
            icp_runs += 1;
            if best.as_ref().is_some_and(|b| b.score >= p.accept) {
                break;
            }
        }
    }
    Ok(best.map(|mut b| {
        b.hypotheses = hyps.len();
        b.icp_runs = icp_runs;
        b
    }))
}

/// The points of a segmented cluster recognition uses: finite, with a finite normal.
#[must_use]
pub fn points_with_normals(points: &[Point], normals: &[Point]) -> Vec<Point> {
    points.iter().zip(normals).filter(|(q, n)| crate::is_finite(q) && crate::is_finite(n)).map(|(q, _)| *q).collect()
}

/// One cluster of a frame as recognition saw it.
#[derive(Debug, Clone)]
pub struct ClusterRecognition {
    /// The cluster's points with normals ([`points_with_normals`]), metres.
    pub points: Vec<Point>,
    /// The best hypothesis (None for a cluster too small or too large).
    pub best: Option<Recognition>,
}

/// Recognises every cluster of a segmented frame ([`crate::pipeline::segment_scene`]); the
/// frame's support plane (if any) with `plane_distance` metres is the [`SupportPlane`].
pub fn recognize_frame(db: &Database, frame: &crate::pipeline::Frame, plane_distance: f64, p: &RecognitionParams) -> Result<Vec<ClusterRecognition>> {
    let points: Vec<Vec<Point>> = frame.clusters.iter().map(|c| points_with_normals(&c.points, &c.normals)).collect();
    let queries: Vec<ClusterQuery<'_>> = frame.clusters.iter().zip(&points).map(|(c, pts)| ClusterQuery { points: pts, vfh: &c.vfh, crh: &c.crh }).collect();
    let plane = frame.plane.map(|coefficients| SupportPlane { coefficients, distance: plane_distance });
    let best = recognize_clusters(db, &queries, plane.as_ref(), p)?;
    Ok(points.into_iter().zip(best).map(|(points, best)| ClusterRecognition { points, best }).collect())
}

/// [`recognize_cluster`] for every cluster of a frame, on rayon threads when `p.parallel`.
pub fn recognize_clusters(db: &Database, clusters: &[ClusterQuery<'_>], plane: Option<&SupportPlane>, p: &RecognitionParams) -> Result<Vec<Option<Recognition>>> {
    p.check()?;
    if p.parallel {
        clusters.par_iter().map(|c| recognize_cluster(db, c, plane, p)).collect()
    } else {
        clusters.iter().map(|c| recognize_cluster(db, c, plane, p)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points and outward normals of an open box surface (no bottom), object frame.
    fn box_model(sx: f32, sy: f32, sz: f32, step: f32) -> (Vec<Point>, Vec<Point>) {
        let (mut p, mut n) = (Vec::new(), Vec::new());
        let steps = |l: f32| (0..=((l / step) as usize)).map(move |i| i as f32 * step - l / 2.0);
        for x in steps(sx) {
            for y in steps(sy) {
                p.push([x, y, sz]);
                n.push([0.0, 0.0, 1.0]);
            }
            for z in steps(sz) {
                let z = z + sz / 2.0;
                p.push([x, -sy / 2.0, z]);
                n.push([0.0, -1.0, 0.0]);
                p.push([x, sy / 2.0, z]);
                n.push([0.0, 1.0, 0.0]);
            }
        }
        for y in steps(sy) {
            for z in steps(sz) {
                let z = z + sz / 2.0;
                p.push([-sx / 2.0, y, z]);
                n.push([-1.0, 0.0, 0.0]);
                p.push([sx / 2.0, y, z]);
                n.push([1.0, 0.0, 0.0]);
            }
        }
        (p, n)
    }

    #[test]
    fn rolls_find_a_shift() {
        // a CRH spectrum of a histogram with one peak, and the same shifted by 10 bins
        let spec = |shift: usize| -> [f32; CRH_BINS] {
            let mut x = [0.0f64; CRH_BINS];
            x[(5 + shift) % CRH_BINS] = 1.0;
            x[(20 + shift) % CRH_BINS] = 0.5;
            let mut out = [0.0f32; CRH_BINS];
            out[0] = 1.0;
            for k in 1..45 {
                let (mut re, mut im) = (0.0, 0.0);
                for (t, &v) in x.iter().enumerate() {
                    let a = -2.0 * std::f64::consts::PI * (k * t) as f64 / 90.0;
                    re += v * a.cos();
                    im += v * a.sin();
                }
                out[2 * k - 1] = (re / 1.5) as f32;
                out[2 * k] = (im / 1.5) as f32;
            }
            out
        };
        let r = crh_rolls(&spec(10), &spec(0), 2);
        assert!((r[0] - 40f64.to_radians()).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn distance_field_of_a_large_model_stays_bounded() {
        let (p, n) = box_model(4.0, 3.0, 2.0, 0.05);
        let m = ObjectModel::new(&p, &n).unwrap();
        assert!(m.field.d.len() as f64 <= 1.05 * MAX_FIELD_CELLS as f64, "{}", m.field.d.len());
        // a point on the surface is within a cell diagonal of it
        let q = Vector3::new(f64::from(p[0][0]), f64::from(p[0][1]), f64::from(p[0][2]));
        assert!(m.field.at(&q) < 1.0 / m.field.inv * 0.9);
        let f = DistanceField::new(&[[0.0, 0.0, 0.0]], 0.004, 0.03);
        assert_eq!(f.at(&Vector3::new(0.5, 0.0, 0.0)), f32::INFINITY);
        assert!((f.at(&Vector3::new(0.0101, 0.0, 0.0)) - 0.0117).abs() < 0.004);
    }

    #[test]
    fn coverage_of_a_posed_model() {
        let (p, _) = box_model(0.1, 0.1, 0.1, 0.004);
        let mut pose = [[1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 1.0], [0.0, 0.0, 0.0, 1.0]];
        // the camera looks down at the top face from 0.9 m above it: the cluster is that face
        let top: Vec<Point> = p.iter().filter(|q| q[2] > 0.099).map(|q| [q[0], -q[1], 1.0 - q[2]]).collect();
        let g = Grid::new(&top, 0.012);
        let c = model_coverage(&p, None, &pose, &g, 0.012, 525.0, 4.0, 0.01, None);
        assert!(c > 0.95, "{c}");
        pose[0][3] = 0.2; // moved away: nothing explained
        assert!(model_coverage(&p, None, &pose, &g, 0.012, 525.0, 4.0, 0.01, None) < 0.05);
    }

    #[test]
    fn recognizes_the_right_box_and_pose() {
        let (pa, na) = box_model(0.06, 0.06, 0.12, 0.004);
        let (pb, nb) = box_model(0.12, 0.04, 0.04, 0.004);
        let models = vec![ObjectModel::new(&pa, &na).unwrap(), ObjectModel::new(&pb, &nb).unwrap()];
        // views: each model seen from above-front at 1 m; the view is the visible part
        let view_of = |pts: &[Point], nrm: &[Point], t_oc: &Matrix4<f64>| -> Vec<Point> {
            let t_co = rigid_inverse(t_oc);
            let eye = t_oc.fixed_view::<3, 1>(0, 3).into_owned();
            pts.iter()
                .zip(nrm)
                .filter(|(q, n)| {
                    let q = Vector3::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]));
                    (eye - q).dot(&Vector3::new(f64::from(n[0]), f64::from(n[1]), f64::from(n[2]))) > 0.0
                })
                .map(|(q, _)| {
                    let c = t_co * nalgebra::Vector4::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]), 1.0);
                    [c.x as f32, c.y as f32, c.z as f32]
                })
                .collect()
        };
        let look = |eye: Vector3<f64>| -> Matrix4<f64> {
            let z = (-eye).normalize();
            let x = Vector3::new(0.0, 0.0, 1.0).cross(&z).normalize();
            let y = z.cross(&x);
            let mut t = Matrix4::identity();
            t.fixed_view_mut::<3, 1>(0, 0).copy_from(&x);
            t.fixed_view_mut::<3, 1>(0, 1).copy_from(&y);
            t.fixed_view_mut::<3, 1>(0, 2).copy_from(&z);
            t.fixed_view_mut::<3, 1>(0, 3).copy_from(&eye);
            t
        };
        let mut views = Vec::new();
        for (o, (pts, nrm)) in [(&pa, &na), (&pb, &nb)].into_iter().enumerate() {
            for az in 0..6 {
                let a = f64::from(az) * std::f64::consts::PI / 3.0 + 0.3;
                let t_oc = look(Vector3::new(0.7 * a.cos(), 0.7 * a.sin(), 0.7));
                let v = view_of(pts, nrm, &t_oc);
                let mut c = [0.0; 3];
                for q in &v {
                    for d in 0..3 {
                        c[d] += f64::from(q[d]) / v.len() as f64;
                    }
                }
                views.push(View { object: o, vfh: [o as f32; VFH_BINS], crh: [0.0; CRH_BINS], centroid: c, view_pose: from_m4(&t_oc) });
            }
        }
        let db = Database::new(views, models).unwrap();
        // the scene: box A seen from an azimuth between the views, turned a little
        let t_oc = look(Vector3::new(0.7 * 0.9f64.cos(), 0.7 * 0.9f64.sin(), 0.75));
        let scene = view_of(&pa, &na, &t_oc);
        let vfh = [0.0f32; VFH_BINS];
        let crh = [0.0f32; CRH_BINS];
        let q = ClusterQuery { points: &scene, vfh: &vfh, crh: &crh };
        let p = RecognitionParams { k: 12, parallel: false, ..RecognitionParams::default() };
        let r = recognize_cluster(&db, &q, None, &p).unwrap().unwrap();
        assert_eq!(r.object, 0);
        assert!(r.score > 0.9, "{r:?}");
        let want = rigid_inverse(&t_oc);
        let got = to_m4(&r.pose);
        // a box has symmetries: compare where the box's top centre lands
        let top = nalgebra::Vector4::new(0.0, 0.0, 0.12, 1.0);
        assert!(((got * top) - (want * top)).norm() < 0.003, "{got} vs {want}");
        let both = recognize_clusters(&db, &[q, q], None, &RecognitionParams { parallel: true, ..p }).unwrap();
        assert_eq!(both[0].as_ref().map(|r| r.object), Some(0));
        let tiny = ClusterQuery { points: &scene[..5], vfh: &vfh, crh: &crh };
        assert!(recognize_cluster(&db, &tiny, None, &p).unwrap().is_none());
        assert!(recognize_cluster(&db, &q, None, &RecognitionParams { inlier_distance: -1.0, ..p }).is_err());
        assert!(Database::new(Vec::new(), Vec::new()).is_err());
    }
}
