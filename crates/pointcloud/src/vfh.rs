//! Viewpoint Feature Histogram, 308 bins, bit-for-bit PCL 1.13 `VFHEstimation` defaults.
//!
//! Layout: f1 `[0, 45)`, f2 `[45, 90)`, f3 `[90, 135)`, f4 size/shape `[135, 180)` (all zero
//! unless `size_component`), viewpoint `[180, 308)`. PCL's arithmetic is reproduced step by step
//! in float32 (Eigen's 4-lane dot-product order, the homogeneous `w` components, the
//! non-renormalized mean normal, and f2/f3 binned over `[-π, π]` like f1), so bins agree with PCL
//! to float rounding.

use crate::{Error, Point, Result};

/// Number of VFH bins.
pub const VFH_BINS: usize = 308;

type V4 = [f32; 4];

#[inline]
fn dot4(a: &V4, b: &V4) -> f32 {
    // Eigen SSE predux: (a0b0 + a2b2) + (a1b1 + a3b3)
    (a[0] * b[0] + a[2] * b[2]) + (a[1] * b[1] + a[3] * b[3])
}

#[inline]
fn norm4(a: &V4) -> f32 {
    dot4(a, a).sqrt()
}

#[inline]
fn cross3(a: &V4, b: &V4) -> V4 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0], 0.0]
}

/// PCL `computePairFeatures(p1, n1, p2, n2)` → `(f1, f2, f3, f4)`; `None` for coincident
/// points or a degenerate Darboux frame.
#[must_use]
pub fn pair_features(p1: &V4, n1: &V4, p2: &V4, n2: &V4) -> Option<[f32; 4]> {
    let mut dp = [p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2], 0.0];
    let f4 = norm4(&dp);
    if f4 == 0.0 {
        return None;
    }
    let mut n1c = [n1[0], n1[1], n1[2], 0.0];
    let mut n2c = [n2[0], n2[1], n2[2], 0.0];
    let angle1 = dot4(&n1c, &dp) / f4;
    let angle2 = dot4(&n2c, &dp) / f4;
    let f3;
    if angle1.abs().acos() > angle2.abs().acos() {
        std::mem::swap(&mut n1c, &mut n2c);
        dp = dp.map(|v| -v);
        f3 = -angle2;
    } else {
        f3 = angle1;
    }
    let mut v = cross3(&dp, &n1c);
    let vn = norm4(&v);
    if vn == 0.0 {
        return None;
    }
    v = v.map(|x| x / vn);
    let w = cross3(&n1c, &v);
    let f2 = dot4(&v, &n2c);
    let f1 = dot4(&w, &n2c).atan2(dot4(&n1c, &n2c));
    Some([f1, f2, f3, f4])
}

/// Options of [`vfh`] (PCL's defaults: all false, viewpoint at the origin).
#[derive(Debug, Clone, Copy, Default)]
pub struct VfhParams {
    /// Fill the f4 block (bins 135..180) with the centroid-distance distribution, normalized by
    /// the largest centroid distance (PCL `setFillSizeComponent(true)` +
    /// `setNormalizeDistance(true)`).
    pub size_component: bool,
    /// Sensor position, metres.
    pub viewpoint: [f32; 3],
}

fn bin(value: f64, bins: usize) -> usize {
    let i = value.floor();
    if i < 0.0 || i.is_nan() { 0 } else if i >= bins as f64 { bins - 1 } else { i as usize }
}

/// The VFH of a cluster with the given per-point normals.
///
/// Points or normals that are not finite are skipped. Fewer than two usable points → error.
pub fn vfh(points: &[Point], normals: &[Point], params: &VfhParams) -> Result<[f32; VFH_BINS]> {
    if points.len() != normals.len() {
        return Err(Error::InvalidInput(format!("{} points but {} normals", points.len(), normals.len())));
    }
    let idx: Vec<usize> = (0..points.len()).filter(|&i| crate::is_finite(&points[i]) && crate::is_finite(&normals[i])).collect();
    let n = idx.len();
    if n < 2 {
        return Err(Error::InvalidInput(format!("VFH needs at least 2 points with finite normals, got {n}")));
    }
    // compute3DCentroid: float sums, divided by float(n), w = 1
    let mut c = [0.0f32; 4];
    let mut nc = [0.0f32; 4];
    for &i in &idx {
        for d in 0..3 {
            c[d] += points[i][d];
            nc[d] += normals[i][d];
        }
    }
    let nf = n as f32;
    c = [c[0] / nf, c[1] / nf, c[2] / nf, 1.0];
    nc = [nc[0] / nf, nc[1] / nf, nc[2] / nf, 0.0];
    let d_pi = 1.0f32 / (2.0f32 * std::f32::consts::PI);
    let incr = 100.0f32 / (n - 1) as f32;
    let mut h = [0.0f32; VFH_BINS];
    let dnf = if params.size_component {
        // getMaxDistance, then the distance from the (homogeneous) centroid to that point
        let mut best = -1.0f32;
        let mut far = [0.0f32; 4];
        for &i in &idx {
            let p = [points[i][0], points[i][1], points[i][2], 1.0];
            let dv = [c[0] - p[0], c[1] - p[1], c[2] - p[2], c[3] - p[3]];
            let dd = norm4(&dv);
            if dd > best {
                best = dd;
                far = p;
            }
        }
        far[3] = 0.0;
        f64::from(norm4(&[c[0] - far[0], c[1] - far[1], c[2] - far[2], c[3] - far[3]]))
    } else {
        1.0
    };
    for &i in &idx {
        let p = [points[i][0], points[i][1], points[i][2], 1.0];
        let nn = [normals[i][0], normals[i][1], normals[i][2], 0.0];
        let Some(f) = pair_features(&c, &nc, &p, &nn) else { continue };
        for k in 0..3 {
            let v = 45.0 * ((f64::from(f[k]) + std::f64::consts::PI) * f64::from(d_pi));
            h[k * 45 + bin(v, 45)] += incr;
        }
        if params.size_component {
            h[135 + bin(45.0 * (f64::from(f[3]) / dnf), 45)] += incr;
        }
    }
    // viewpoint component: d = normalize(vp - centroid) over 4 components (w = -1, as PCL)
    let vp = params.viewpoint;
    let mut d = [vp[0] - c[0], vp[1] - c[1], vp[2] - c[2], 0.0 - c[3]];
    let dn = norm4(&d);
    if dn > 0.0 {
        d = d.map(|x| x / dn);
    }
    let vincr = (100.0f64 / n as f64) as f32;
    for &i in &idx {
        let nn = [normals[i][0], normals[i][1], normals[i][2], 0.0];
        let alpha = (f64::from(dot4(&nn, &d)) + 1.0) * 0.5;
        h[180 + bin(alpha * 128.0, 128)] += vincr;
    }
    Ok(h)
}

/// Chi-squared distance `Σ (a-b)² / (a+b)` over bins with `a + b > 0` (FLANN's
/// `ChiSquareDistance`), the usual VFH matching metric.
#[must_use]
pub fn chi_squared(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| {
            let (x, y) = (f64::from(x), f64::from(y));
            if x + y > 0.0 { (x - y) * (x - y) / (x + y) } else { 0.0 }
        })
        .sum()
}
