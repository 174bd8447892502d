//! Organized point cloud from a depth image and pinhole intrinsics.

use crate::cloud::PointCloud;
use crate::{Error, Point, Result};

/// Pinhole camera intrinsics, pixels.
#[derive(Debug, Clone, Copy)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

/// Back-projects a row-major `height x width` depth image (raw units, `depth * depth_scale` =
/// metres) into an organized cloud in the camera frame (x right, y down, z forward). Pixels with
/// depth `<= 0` or non-finite become NaN points.
pub fn from_depth(depth: &[f32], width: usize, height: usize, k: &Intrinsics, depth_scale: f64) -> Result<PointCloud> {
    if depth.len() != width * height {
        return Err(Error::InvalidInput(format!("depth has {} pixels, expected {width} x {height}", depth.len())));
    }
    for (name, v) in [("fx", k.fx), ("fy", k.fy), ("depth_scale", depth_scale)] {
        crate::check_positive(name, v)?;
    }
    if !k.cx.is_finite() || !k.cy.is_finite() {
        return Err(Error::InvalidParameter("cx and cy must be finite".into()));
    }
    let (ifx, ify) = (1.0 / k.fx, 1.0 / k.fy);
    let mut points: Vec<Point> = Vec::with_capacity(depth.len());
    for v in 0..height {
        let yf = (v as f64 - k.cy) * ify;
        for u in 0..width {
            let d = depth[v * width + u];
            if d.is_finite() && d > 0.0 {
                let z = f64::from(d) * depth_scale;
                points.push([((u as f64 - k.cx) * ifx * z) as f32, (yf * z) as f32, z as f32]);
            } else {
                points.push([f32::NAN; 3]);
            }
        }
    }
    let mut c = PointCloud::from_points(points);
    c.width = width;
    c.height = height;
    Ok(c)
}
