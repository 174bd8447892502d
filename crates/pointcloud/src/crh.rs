//! Camera Roll Histogram, 90 bins (PCL 1.13 `CRHEstimation`).
//!
//! The normals are rotated so that the view ray through the centroid becomes the z axis; the
//! in-plane angles `atan2(n_y, n_x)` are binned (4° bins, weighted by the in-plane magnitude,
//! normalized to sum 1) and the output is PCL's real-FFT layout normalized by the DC term:
//! `[DC, re1, im1, ..., re44, im44, Nyquist]`.
//!
//! One deliberate difference: PCL hands its array of *complex* bins to the real FFT, which then
//! reads `r0, 0, r1, 0, ..., r44, 0` and ignores bins 45..89 (half of the roll circle). Here the
//! FFT sees the 90 real bins, so a roll of the object is a phase shift of the whole spectrum.

use crate::{Error, Point, Result};

/// Number of CRH bins.
pub const CRH_BINS: usize = 90;

/// The CRH of a cluster; `centroid` defaults to the points' mean.
pub fn crh(points: &[Point], normals: &[Point], centroid: Option<[f64; 3]>) -> Result<[f32; CRH_BINS]> {
    if points.len() != normals.len() {
        return Err(Error::InvalidInput(format!("{} points but {} normals", points.len(), normals.len())));
    }
    let c = match centroid {
        Some(c) => c,
        None => {
            let mut s = [0.0f64; 3];
            let mut n = 0usize;
            for p in points.iter().filter(|p| crate::is_finite(p)) {
                for d in 0..3 {
                    s[d] += f64::from(p[d]);
                }
                n += 1;
            }
            if n == 0 {
                return Err(Error::InvalidInput("CRH needs at least one finite point".into()));
            }
            s.map(|v| v / n as f64)
        }
    };
    let len = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    let pn = if len > 0.0 { [-c[0] / len, -c[1] / len, -c[2] / len] } else { [0.0, 0.0, -1.0] };
    // axis = plane_normal x z
    let mut axis = [pn[1], -pn[0], 0.0];
    let an = (axis[0] * axis[0] + axis[1] * axis[1]).sqrt();
    let rotation = -an.min(1.0).asin();
    if an > 0.0 {
        axis = [axis[0] / an, axis[1] / an, 0.0];
    }
    let (s, co) = rotation.sin_cos();
    let k = axis;
    let rot = |n: &Point| -> [f64; 3] {
        let v = [f64::from(n[0]), f64::from(n[1]), f64::from(n[2])];
        let kv = k[0] * v[0] + k[1] * v[1] + k[2] * v[2];
        let kx = [k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2], k[0] * v[1] - k[1] * v[0]];
        std::array::from_fn(|d| v[d] * co + kx[d] * s + k[d] * kv * (1.0 - co))
    };
    let nbins = CRH_BINS;
    let bin_angle = (360 / nbins) as f64;
    let mut spatial = vec![0.0f64; nbins];
    let mut sum_w = 0.0f64;
    for n in normals.iter().filter(|n| crate::is_finite(n)) {
        let r = rot(n);
        let b = (((r[1].atan2(r[0]) + std::f64::consts::PI) * 180.0 / std::f64::consts::PI) / bin_angle) as usize % nbins;
        let w = (r[1] * r[1] + r[0] * r[0]).sqrt();
        sum_w += w;
        spatial[b] += w;
    }
    if sum_w > 0.0 {
        spatial.iter_mut().for_each(|v| *v /= sum_w);
    }
    let x = spatial;
    let half = nbins / 2;
    let mut fr = vec![0.0f64; half + 1];
    let mut fi = vec![0.0f64; half + 1];
    // the DFT's angles are multiples of 2π/90: one table of their cosines and sines
    let twiddle: Vec<(f64, f64)> = (0..nbins).map(|m| (-2.0 * std::f64::consts::PI * m as f64 / nbins as f64).sin_cos()).collect();
    for kk in 0..=half {
        for (t, &v) in x.iter().enumerate() {
            let (sin, cos) = twiddle[(kk * t) % nbins];
            fr[kk] += v * cos;
            fi[kk] += v * sin;
        }
    }
    let dc = fr[0];
    let mut out = [0.0f32; CRH_BINS];
    if dc == 0.0 {
        return Ok(out);
    }
    out[0] = (fr[0] / dc) as f32;
    let mut k2 = 1;
    for i in 1..half {
        out[k2] = (fr[i] / dc) as f32;
        out[k2 + 1] = (fi[i] / dc) as f32;
        k2 += 2;
    }
    out[nbins - 1] = (fr[half] / dc) as f32;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roll_changes_phase_not_magnitude() {
        // a flat patch in front of the camera with normals tilted about the view axis
        let pts: Vec<Point> = (0..50).map(|i| [0.0, 0.0, 1.0 + i as f32 * 1e-3]).collect();
        let mk = |a: f32| -> Vec<Point> { (0..50).map(|i| { let t = a + (i % 5) as f32 * 0.3; [0.5 * t.cos(), 0.5 * t.sin(), -0.8] }).collect() };
        let h0 = crh(&pts, &mk(0.0), None).unwrap();
        let h1 = crh(&pts, &mk(40f32.to_radians()), None).unwrap();
        assert!((h0[0] - 1.0).abs() < 1e-6);
        let mag = |h: &[f32; 90], i: usize| (h[2 * i - 1].powi(2) + h[2 * i].powi(2)).sqrt();
        assert!((mag(&h0, 1) - mag(&h1, 1)).abs() < 0.05);
        assert!(h0 != h1);
    }
}
