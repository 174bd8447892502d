//! RANSAC plane segmentation (PCL `SACSegmentation`, `SACMODEL_PLANE`, `SAC_RANSAC`).
//!
//! Samples three points exactly as PCL does (a Mersenne Twister `mt19937` drawing a persistent
//! Fisher-Yates shuffle of the indices, PCL's collinearity test; seed 0 = PCL's fixed seed 12345,
//! so the default run draws PCL's samples), scores a plane by its inliers `|n·p + d| < threshold`
//! in PCL's float32 arithmetic, and stops after PCL's adaptive number of iterations
//! `log(1 - probability) / log(1 - w³)` (w = best inlier fraction) or `max_iterations`. With
//! `refine`, the plane is re-fitted to its inliers by least squares (PCA) and the inliers are
//! selected again, as PCL's `setOptimizeCoefficients(true)` does (float32 covariance shifted by the
//! first inlier, like PCL, so the default run returns PCL's plane and inlier count).

use crate::math::{sym_eigenvalues, sym_eigenvector};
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
    /// Seed of the sampler (0 = PCL's fixed seed 12345, reproducing PCL's samples).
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

/// SplitMix64: a small, fast, seedable generator (used by tests and ICP sampling).
#[derive(Debug, Clone)]
pub(crate) struct Rng(u64);

impl Rng {
    #[allow(dead_code)]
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
    #[allow(dead_code)]
    pub(crate) fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }
}

/// The 32-bit Mersenne Twister (`std::mt19937` / `boost::mt19937`).
#[derive(Debug, Clone)]
pub(crate) struct Mt19937 {
    mt: [u32; 624],
    idx: usize,
}

impl Mt19937 {
    pub(crate) fn new(seed: u32) -> Self {
        let mut mt = [0u32; 624];
        mt[0] = seed;
        for i in 1..624 {
            mt[i] = 1_812_433_253u32.wrapping_mul(mt[i - 1] ^ (mt[i - 1] >> 30)).wrapping_add(i as u32);
        }
        Self { mt, idx: 624 }
    }
    pub(crate) fn next_u32(&mut self) -> u32 {
        if self.idx >= 624 {
            for i in 0..624 {
                let y = (self.mt[i] & 0x8000_0000) | (self.mt[(i + 1) % 624] & 0x7fff_ffff);
                let mut v = self.mt[(i + 397) % 624] ^ (y >> 1);
                if y & 1 != 0 {
                    v ^= 0x9908_b0df;
                }
                self.mt[i] = v;
            }
            self.idx = 0;
        }
        let mut y = self.mt[self.idx];
        self.idx += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^ (y >> 18)
    }
    /// `boost::uniform_int<int>(0, INT_MAX)` over this engine: the bucket method divides by 2.
    pub(crate) fn rnd(&mut self) -> u32 {
        self.next_u32() / 2
    }
}

/// PCL's `isSampleGood` / collinearity test: `(p1 - p0) / (p2 - p0)` must not be equal in all
/// of x, y, z.
fn sample_good(p0: &Point, p1: &Point, p2: &Point) -> bool {
    let q: [f32; 3] = std::array::from_fn(|k| (p1[k] - p0[k]) / (p2[k] - p0[k]));
    q[0] != q[1] || q[2] != q[1]
}

/// PCL `SampleConsensusModelPlane::computeModelCoefficients` in float32 (Eigen 4-lane order).
fn pcl_plane(p0: &Point, p1: &Point, p2: &Point) -> Option<[f32; 4]> {
    if !sample_good(p0, p1, p2) {
        return None;
    }
    let a = [p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]];
    let b = [p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]];
    let c = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let n2 = (c[0] * c[0] + c[2] * c[2]) + c[1] * c[1];
    if !(n2 > 0.0) || !n2.is_finite() {
        return None;
    }
    let len = n2.sqrt();
    let c = [c[0] / len, c[1] / len, c[2] / len];
    let d = -((c[0] * p0[0] + c[2] * p0[2]) + c[1] * p0[1]);
    Some([c[0], c[1], c[2], d])
}

#[inline]
fn plane_dist(m: &[f32; 4], p: &Point) -> f32 {
    ((m[0] * p[0] + m[2] * p[2]) + (m[1] * p[1] + m[3])).abs()
}

#[inline]
fn count_within(pts: &[Point], m: &[f32; 4], t: f32) -> usize {
    pts.iter().filter(|p| plane_dist(m, p) < t).count()
}

/// Finds the dominant plane of `points`. Returns `Ok(None)` when there is no plane to find
/// (fewer than three finite points, or only degenerate samples).
pub fn segment_plane(points: &[Point], params: &PlaneParams) -> Result<Option<Plane>> {
    segment_plane_model(points, params, None)
}

/// The dominant plane whose normal is within `eps_angle` radians of `axis` (either sign): PCL's
/// `SACMODEL_PERPENDICULAR_PLANE` (a plane perpendicular to the axis, e.g. the table under
/// gravity). A sampled plane outside the cone has no inliers (PCL's `isModelValid`); a refined
/// plane that leaves the cone is replaced by its sample. `Ok(None)` when no sample qualifies.
pub fn segment_plane_perpendicular(points: &[Point], params: &PlaneParams, axis: [f64; 3], eps_angle: f64) -> Result<Option<Plane>> {
    let len = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    if !(len.is_finite() && len > 0.0) {
        return Err(Error::InvalidParameter(format!("axis must be a finite non-zero vector, got {axis:?}")));
    }
    if !(eps_angle.is_finite() && eps_angle > 0.0 && eps_angle <= std::f64::consts::FRAC_PI_2) {
        return Err(Error::InvalidParameter(format!("eps_angle must be in (0, pi/2] radians, got {eps_angle}")));
    }
    segment_plane_model(points, params, Some((axis.map(|v| v / len), eps_angle.cos())))
}

/// PCL's angle test of the perpendicular-plane model: `|n·axis| >= cos(eps)` (n unit).
fn within_cone(m: &[f32; 4], cone: Option<([f64; 3], f64)>) -> bool {
    cone.is_none_or(|(a, cos_eps)| {
        let n = (f64::from(m[0]).powi(2) + f64::from(m[1]).powi(2) + f64::from(m[2]).powi(2)).sqrt();
        (f64::from(m[0]) * a[0] + f64::from(m[1]) * a[1] + f64::from(m[2]) * a[2]).abs() >= cos_eps * n
    })
}

fn segment_plane_model(points: &[Point], params: &PlaneParams, cone: Option<([f64; 3], f64)>) -> Result<Option<Plane>> {
    check_positive("distance_threshold", params.distance_threshold)?;
    if params.max_iterations == 0 {
        return Err(Error::InvalidParameter("max_iterations must be >= 1".into()));
    }
    crate::limits::check_count("max_iterations", params.max_iterations, crate::limits::MAX_RANSAC_ITERATIONS)?;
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
    let mut rng = Mt19937::new(if params.seed == 0 { 12345 } else { params.seed as u32 ^ (params.seed >> 32) as u32 });
    let mut shuffled: Vec<u32> = (0..n as u32).collect();
    let mut draw = |rng: &mut Mt19937| -> Option<[usize; 3]> {
        // PCL getSamples: up to 1000 draws of a persistent partial shuffle until a good sample
        for _ in 0..1000 {
            for i in 0..3 {
                let j = i + (rng.rnd() as usize) % (n - i);
                shuffled.swap(i, j);
            }
            let s = [shuffled[0] as usize, shuffled[1] as usize, shuffled[2] as usize];
            if sample_good(&pts[s[0]], &pts[s[1]], &pts[s[2]]) {
                return Some(s);
            }
        }
        None
    };
    let mut best: Option<([f32; 4], usize)> = None;
    let log_prob = (1.0 - params.probability).ln();
    let mut k = f64::MAX;
    let mut iterations = 0usize;
    let mut skipped = 0usize;
    let max_skip = params.max_iterations * 10;
    while (iterations as f64) < k && skipped < max_skip {
        let Some([i0, i1, i2]) = draw(&mut rng) else { break };
        let Some(m) = pcl_plane(&pts[i0], &pts[i1], &pts[i2]) else {
            skipped += 1;
            continue;
        };
        let c = if within_cone(&m, cone) { count_within(&pts, &m, t) } else { 0 };
        if c > 0 && best.is_none_or(|b| c > b.1) {
            best = Some((m, c));
            let w = c as f64 / n as f64;
            let p_no_outliers = (1.0 - w.powi(3)).clamp(f64::EPSILON, 1.0 - f64::EPSILON);
            k = log_prob / p_no_outliers.ln();
        }
        iterations += 1;
        if iterations > params.max_iterations {
            break;
        }
    }
    let Some((mut model, _)) = best else { return Ok(None) };
    let select = |m: &[f32; 4]| -> Vec<u32> {
        pts.iter()
            .enumerate()
            .filter(|(_, p)| plane_dist(m, p) < t)
            .map(|(i, _)| i as u32)
            .collect()
    };
    let mut inl = select(&model);
    let mut coeff = model.map(f64::from);
    if params.refine && inl.len() >= 3 {
        // PCL's float32 shifted covariance (its rounding decides which borderline points are in)
        let (mean, cov) = covariance_f32(inl.iter().map(|&i| pts[i as usize]), true);
        let ev = sym_eigenvalues(&cov);
        let nrm = sym_eigenvector(&cov, ev[0]);
        let d = -(nrm[0] * mean[0] + nrm[1] * mean[1] + nrm[2] * mean[2]);
        let refined = [nrm[0], nrm[1], nrm[2], d];
        if within_cone(&refined.map(|v| v as f32), cone) {
            coeff = refined;
            model = coeff.map(|v| v as f32);
            inl = select(&model);
        }
    }
    if coeff[3] < 0.0 {
        coeff = coeff.map(|v| -v);
    }
    let inliers = if finite_idx.len() == points.len() { inl } else { inl.iter().map(|&i| finite_idx[i as usize]).collect() };
    Ok(Some(Plane { coefficients: coeff, inliers }))
}

/// PCL's float32 single-pass mean and covariance (optionally shifted by the first point).
fn covariance_f32<I: Iterator<Item = Point>>(mut it: I, shifted: bool) -> ([f64; 3], [[f64; 3]; 3]) {
    let Some(first) = it.next() else { return ([0.0; 3], [[0.0; 3]; 3]) };
    let k = if shifted { first } else { [0.0; 3] };
    let mut acc = [0.0f32; 9];
    let mut n = 0usize;
    for p in std::iter::once(first).chain(it) {
        let x = p[0] - k[0];
        let y = p[1] - k[1];
        let z = p[2] - k[2];
        acc[0] += x * x;
        acc[1] += x * y;
        acc[2] += x * z;
        acc[3] += y * y;
        acc[4] += y * z;
        acc[5] += z * z;
        acc[6] += x;
        acc[7] += y;
        acc[8] += z;
        n += 1;
    }
    let nf = n as f32;
    let a = acc.map(|v| v / nf);
    let c00 = a[0] - a[6] * a[6];
    let c01 = a[1] - a[6] * a[7];
    let c02 = a[2] - a[6] * a[8];
    let c11 = a[3] - a[7] * a[7];
    let c12 = a[4] - a[7] * a[8];
    let c22 = a[5] - a[8] * a[8];
    let c = [[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]].map(|r| r.map(f64::from));
    ([f64::from(a[6] + k[0]), f64::from(a[7] + k[1]), f64::from(a[8] + k[2])], c)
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
    fn mt19937_matches_reference() {
        // the 10000th output of mt19937 with the default seed 5489 is 4123659995 (C++ standard)
        let mut m = Mt19937::new(5489);
        let mut v = 0;
        for _ in 0..10000 {
            v = m.next_u32();
        }
        assert_eq!(v, 4_123_659_995);
    }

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
