//! RANSAC plane segmentation (PCL `SACSegmentation`, `SACMODEL_PLANE`, `SAC_RANSAC`).
//!
//! Samples three points with a seeded generator (deterministic for a given seed), scores a plane
//! by its inliers `|n·p + d| < threshold`, and stops after PCL's adaptive number of iterations
//! `log(1 - probability) / log(1 - w³)` (w = best inlier fraction) or `max_iterations`. With
//! `refine`, the plane is re-fitted to its inliers by least squares (PCA) and the inliers are
//! selected again, as PCL's `setOptimizeCoefficients(true)` does.

use crate::math::{mean_and_covariance, sym_eigenvalues, sym_eigenvector};
use crate::{Error, Point, Result, check_positive};

/// Parameters of [`segment_plane`].
#[derive(Debug, Clone, Copy)]
pub struct PlaneParams {
    /// Maximum point-to-plane distance of an inlier, metres.
    pub distance_threshold: f64,
    /// Upper bound on RANSAC iterations.
    pub max_iterations: usize,
    /// Desired probability of drawing at least one outlier-free sample (PCL default 0.99).
    pub probability: f64,
    /// Seed of the sampler.
    pub seed: u64,
    /// Least-squares refinement of the coefficients on the inliers.
    pub refine: bool,
}

impl Default for PlaneParams {
    fn default() -> Self {
        Self { distance_threshold: 0.01, max_iterations: 1000, probability: 0.99, seed: 0, refine: true }
    }
}

/// A plane `a x + b y + c z + d = 0` with unit normal `(a, b, c)` oriented so that `d >= 0`
/// (the normal points to the side of the origin, i.e. towards the sensor), and its inliers.
#[derive(Debug, Clone)]
pub struct Plane {
    /// `[a, b, c, d]`, metres for `d`.
    pub coefficients: [f64; 4],
    /// Indices (into the input) of the inliers, ascending.
    pub inliers: Vec<u32>,
}

/// SplitMix64: a small, fast, seedable generator.
#[derive(Debug, Clone)]
pub(crate) struct Rng(u64);

impl Rng {
    pub(crate) fn new(seed: u64) -> Self {
        Self(seed ^ 0x5851_F42D_4C95_7F2D)
    }
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub(crate) fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }
}

fn plane_from(p0: &Point, p1: &Point, p2: &Point) -> Option<[f32; 4]> {
    let a = [p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]];
    let b = [p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]];
    let n = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if !(len > 1e-12) || !len.is_finite() {
        return None;
    }
    let n = [n[0] / len, n[1] / len, n[2] / len];
    Some([n[0], n[1], n[2], -(n[0] * p0[0] + n[1] * p0[1] + n[2] * p0[2])])
}

#[inline]
fn count_within(pts: &[Point], m: &[f32; 4], t: f32) -> usize {
    pts.iter().filter(|p| (m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3]).abs() < t).count()
}

/// Finds the dominant plane of `points`. Returns `Ok(None)` when there is no plane to find
/// (fewer than three finite points, or only degenerate samples).
pub fn segment_plane(points: &[Point], params: &PlaneParams) -> Result<Option<Plane>> {
    check_positive("distance_threshold", params.distance_threshold)?;
    if params.max_iterations == 0 {
        return Err(Error::InvalidParameter("max_iterations must be >= 1".into()));
    }
    if !(params.probability > 0.0 && params.probability < 1.0) {
        return Err(Error::InvalidParameter(format!("probability must be in (0, 1), got {}", params.probability)));
    }
    let finite_idx: Vec<u32> = crate::cloud::finite_indices(points);
    let pts: Vec<Point> = if finite_idx.len() == points.len() {
        points.to_vec()
    } else {
        finite_idx.iter().map(|&i| points[i as usize]).collect()
    };
    let n = pts.len();
    if n < 3 {
        return Ok(None);
    }
    let t = params.distance_threshold as f32;
    let mut rng = Rng::new(params.seed);
    let mut best: Option<([f32; 4], usize)> = None;
    let log_prob = (1.0 - params.probability).ln();
    let mut k = f64::MAX;
    let mut iterations = 0usize;
    let mut skipped = 0usize;
    let max_skip = params.max_iterations * 10;
    while (iterations as f64) < k && iterations < params.max_iterations && skipped < max_skip {
        let i0 = rng.below(n);
        let mut i1 = rng.below(n);
        let mut i2 = rng.below(n);
        let mut guard = 0;
        while (i1 == i0 || i2 == i0 || i2 == i1) && guard < 100 {
            i1 = rng.below(n);
            i2 = rng.below(n);
            guard += 1;
        }
        let Some(m) = plane_from(&pts[i0], &pts[i1], &pts[i2]) else {
            skipped += 1;
            continue;
        };
        let c = count_within(&pts, &m, t);
        if best.is_none_or(|b| c > b.1) {
            best = Some((m, c));
            let w = c as f64 / n as f64;
            let p_no_outliers = (1.0 - w.powi(3)).clamp(f64::EPSILON, 1.0 - f64::EPSILON);
            k = log_prob / p_no_outliers.ln();
        }
        iterations += 1;
    }
    let Some((mut model, _)) = best else { return Ok(None) };
    let select = |m: &[f32; 4]| -> Vec<u32> {
        pts.iter()
            .enumerate()
            .filter(|(_, p)| (m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3]).abs() < t)
            .map(|(i, _)| i as u32)
            .collect()
    };
    let mut inl = select(&model);
    let mut coeff = model.map(f64::from);
    if params.refine && inl.len() >= 3 {
        let (mean, cov, _) = mean_and_covariance(inl.iter().map(|&i| pts[i as usize]));
        let ev = sym_eigenvalues(&cov);
        let nrm = sym_eigenvector(&cov, ev[0]);
        let d = -(nrm[0] * mean[0] + nrm[1] * mean[1] + nrm[2] * mean[2]);
        coeff = [nrm[0], nrm[1], nrm[2], d];
        model = coeff.map(|v| v as f32);
        inl = select(&model);
    }
    if coeff[3] < 0.0 {
        coeff = coeff.map(|v| -v);
    }
    let inliers = if finite_idx.len() == points.len() { inl } else { inl.iter().map(|&i| finite_idx[i as usize]).collect() };
    Ok(Some(Plane { coefficients: coeff, inliers }))
}

/// The points of `points` whose indices are not in `sorted_indices` (PCL `ExtractIndices`
/// with `setNegative(true)`); non-finite points are dropped.
#[must_use]
pub fn extract_outliers(points: &[Point], sorted_indices: &[u32]) -> (Vec<Point>, Vec<u32>) {
    let mut keep = vec![true; points.len()];
    for &i in sorted_indices {
        if let Some(k) = keep.get_mut(i as usize) {
            *k = false;
        }
    }
    let idx: Vec<u32> = (0..points.len() as u32).filter(|&i| keep[i as usize] && crate::is_finite(&points[i as usize])).collect();
    (idx.iter().map(|&i| points[i as usize]).collect(), idx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_plane_with_outliers() {
        let mut r = Rng::new(7);
        let mut pts = Vec::new();
        for _ in 0..3000 {
            let x = r.below(1000) as f32 / 1000.0;
            let y = r.below(1000) as f32 / 1000.0;
            pts.push([x, y, 1.0 + 0.2 * x + (r.below(100) as f32 - 50.0) * 1e-5]);
        }
        for _ in 0..1000 {
            pts.push([r.below(1000) as f32 / 1000.0, r.below(1000) as f32 / 1000.0, r.below(1000) as f32 / 500.0]);
        }
        let p = segment_plane(&pts, &PlaneParams { seed: 3, ..Default::default() }).unwrap().unwrap();
        let n = [-0.2, 0.0, 1.0];
        let len = (0.04f64 + 1.0).sqrt();
        let cosang = (p.coefficients[0] * n[0] + p.coefficients[2] * n[2]).abs() / len;
        assert!(cosang > 0.9999, "{:?}", p.coefficients);
        assert!(p.inliers.len() >= 3000 && p.inliers.len() < 3100, "{}", p.inliers.len());
        assert!(p.coefficients[3] >= 0.0);
        let again = segment_plane(&pts, &PlaneParams { seed: 3, ..Default::default() }).unwrap().unwrap();
        assert_eq!(again.inliers, p.inliers);
        assert!(segment_plane(&pts[..2], &PlaneParams::default()).unwrap().is_none());
        assert!(segment_plane(&pts, &PlaneParams { distance_threshold: 0.0, ..Default::default() }).is_err());
    }
}
