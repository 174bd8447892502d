//! Virtual scanning: a triangle mesh seen by a depth camera, by ray casting (parry's `TriMesh`
//! BVH), one ray per pixel, in parallel over image rows.
//!
//! The camera is a pinhole (x right, y down, z forward, as [`crate::depth`]); a pose
//! `T_mesh_camera` (4x4, row-major, metres) places it in the mesh frame. The depth of each hit is
//! its camera `z`; with [`DepthNoise`] it is disturbed like a Kinect's (axial σ = `k`·z², Gaussian)
//! and quantised on the Kinect's 1/8-pixel disparity grid. Returned points are the hits back-
//! projected through the noisy depth, in the camera frame, metres.
//!
//! Only pixels inside the projection of the mesh's bounding box are cast (when the camera is
//! outside the box), so a small object far away costs a few thousand rays, not 307 200.

use parry3d::math::Vector;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::TriMesh;
use rayon::prelude::*;

use crate::{Error, Point, Result, check_positive};

/// Largest mesh accepted, triangles.
pub const MAX_TRIANGLES: usize = 5_000_000;

/// A pinhole depth camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Image columns, pixels.
    pub width: usize,
    /// Image rows, pixels.
    pub height: usize,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Nearest measurable depth, metres.
    pub min_depth: f64,
    /// Farthest measurable depth, metres.
    pub max_depth: f64,
}

impl Camera {
    /// The Kinect v1 depth camera: 640×480, f = 525 px, principal point at the centre,
    /// range 0.4–8 m.
    #[must_use]
    pub fn kinect() -> Self {
        Self { width: 640, height: 480, fx: 525.0, fy: 525.0, cx: 319.5, cy: 239.5, min_depth: 0.4, max_depth: 8.0 }
    }

    pub(crate) fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(Error::InvalidParameter(format!("camera size must be 1..=16384 pixels, got {}x{}", self.width, self.height)));
        }
        for (n, v) in [("fx", self.fx), ("fy", self.fy), ("max_depth", self.max_depth)] {
            check_positive(n, v)?;
        }
        if !(self.min_depth.is_finite() && self.min_depth >= 0.0 && self.min_depth < self.max_depth) {
            return Err(Error::InvalidParameter(format!("need 0 <= min_depth < max_depth, got {} and {}", self.min_depth, self.max_depth)));
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err(Error::InvalidParameter("principal point must be finite".into()));
        }
        Ok(())
    }
}

/// Kinect-like depth noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthNoise {
    /// Axial standard deviation per squared metre of depth: σ = `sigma_coefficient`·z² m
    /// (2.85e-3 for the Kinect v1, Khoshelham & Elberink 2012). 0 disables the Gaussian part.
    pub sigma_coefficient: f64,
    /// Quantise depth on the disparity grid `baseline·fx / (disparity_step·n)` (Kinect:
    /// 0.075 m baseline, 1/8 pixel); `None` keeps continuous depth.
    pub quantization: Option<Quantization>,
    /// Seed of the noise (the result is identical for a seed whatever the thread count).
    pub seed: u64,
}

/// Disparity quantisation of a structured-light sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quantization {
    /// Projector–camera baseline, metres.
    pub baseline: f64,
    /// Disparity resolution, pixels (Kinect v1: 1/8).
    pub disparity_step: f64,
}

impl DepthNoise {
    /// The Kinect v1 model: σ = 2.85e-3·z² m and 1/8-pixel disparity steps over a 7.5 cm baseline.
    #[must_use]
    pub fn kinect(seed: u64) -> Self {
        Self { sigma_coefficient: 2.85e-3, quantization: Some(Quantization { baseline: 0.075, disparity_step: 0.125 }), seed }
    }
}

/// A triangle mesh prepared for ray casting.
pub struct ScanMesh {
    mesh: TriMesh,
    lo: [f64; 3],
    hi: [f64; 3],
}

impl std::fmt::Debug for ScanMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ScanMesh").field("triangles", &self.mesh.indices().len()).field("lo", &self.lo).field("hi", &self.hi).finish()
    }
}

impl ScanMesh {
    /// Builds the BVH of a mesh. Fails on an empty or huge mesh, non-finite vertices, face
    /// indices out of range, and non-manifold meshes (an edge shared by more than two faces).
    pub fn new(vertices: &[[f64; 3]], faces: &[[u32; 3]]) -> Result<Self> {
        if vertices.is_empty() || faces.is_empty() {
            return Err(Error::InvalidInput(format!("mesh is empty ({} vertices, {} faces)", vertices.len(), faces.len())));
        }
        if faces.len() > MAX_TRIANGLES {
            return Err(Error::InvalidInput(format!("mesh has {} faces, more than the limit {MAX_TRIANGLES}", faces.len())));
        }
        if let Some(i) = vertices.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(Error::InvalidInput(format!("mesh vertex {i} is not finite")));
        }
        let n = vertices.len() as u64;
        if let Some((i, f)) = faces.iter().enumerate().find(|(_, f)| f.iter().any(|&k| u64::from(k) >= n)) {
            return Err(Error::InvalidInput(format!("face {i} {f:?} refers to a vertex >= {n}")));
        }
        let mut edges: Vec<(u32, u32)> = faces.iter().flat_map(|f| [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])]).map(|(a, b)| (a.min(b), a.max(b))).filter(|(a, b)| a != b).collect();
        edges.par_sort_unstable();
        let mut run = 1usize;
        for w in edges.windows(2) {
            run = if w[0] == w[1] { run + 1 } else { 1 };
            if run > 2 {
                return Err(Error::InvalidInput(format!("mesh is non-manifold: edge ({}, {}) is shared by more than two faces", w[0].0, w[0].1)));
            }
        }
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in vertices {
            for d in 0..3 {
                lo[d] = lo[d].min(v[d]);
                hi[d] = hi[d].max(v[d]);
            }
        }
        let verts: Vec<Vector> = vertices.iter().map(|v| Vector::new(v[0] as f32, v[1] as f32, v[2] as f32)).collect();
        // Degenerate faces (repeated vertices) are dropped: they cannot be hit.
        let idx: Vec<[u32; 3]> = faces.iter().copied().filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2]).collect();
        if idx.is_empty() {
            return Err(Error::InvalidInput("mesh has only degenerate faces".into()));
        }
        let mesh = TriMesh::new(verts, idx).map_err(|e| Error::InvalidInput(format!("mesh rejected: {e:?}")))?;
        Ok(Self { mesh, lo, hi })
    }

    /// The checked mesh, for casting rays in its own frame.
    pub(crate) fn into_trimesh(self) -> TriMesh {
        self.mesh
    }

    /// Axis-aligned bounding box `(min, max)` of the vertices, metres.
    #[must_use]
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        (self.lo, self.hi)
    }
}

/// One rendered view.
#[derive(Debug, Clone)]
pub struct View {
    /// Hit points in the camera frame, metres, row-major pixel order.
    pub points: Vec<Point>,
    /// Pixel index `v * width + u` of each point.
    pub pixels: Vec<u32>,
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal sample determined by (seed, view, pixel): Box–Muller on two hashes.
fn gaussian(seed: u64, view: u64, pixel: u64) -> f64 {
    let h1 = splitmix(seed ^ splitmix(view.wrapping_mul(0x1000_0000_01B3) ^ splitmix(pixel)));
    let h2 = splitmix(h1);
    let u1 = ((h1 >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = (h2 >> 11) as f64 / (1u64 << 53) as f64;
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

pub(crate) fn check_pose(t: &[[f64; 4]; 4]) -> Result<()> {
    if !t.iter().flatten().all(|v| v.is_finite()) {
        return Err(Error::InvalidInput("camera pose is not finite".into()));
    }
    let r = |i: usize, j: usize| t[i][j];
    for i in 0..3 {
        for j in 0..3 {
            let d: f64 = (0..3).map(|k| r(k, i) * r(k, j)).sum();
            let want = if i == j { 1.0 } else { 0.0 };
            if (d - want).abs() > 1e-6 {
                return Err(Error::InvalidInput("camera pose rotation is not orthonormal".into()));
            }
        }
    }
    Ok(())
}

/// The pixel rectangle `[u0, u1) x [v0, v1)` that can see the box, or the whole image when the
/// camera is inside it or the box straddles the image plane.
pub(crate) fn pixel_window(cam: &Camera, t: &[[f64; 4]; 4], lo: [f64; 3], hi: [f64; 3]) -> (usize, usize, usize, usize) {
    let full = (0, cam.width, 0, cam.height);
    let (mut umin, mut umax, mut vmin, mut vmax) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for c in 0..8 {
        let p = [if c & 1 == 0 { lo[0] } else { hi[0] }, if c & 2 == 0 { lo[1] } else { hi[1] }, if c & 4 == 0 { lo[2] } else { hi[2] }];
        // camera coords = R^T (p - t)
        let d = [p[0] - t[0][3], p[1] - t[1][3], p[2] - t[2][3]];
        let q: [f64; 3] = std::array::from_fn(|j| (0..3).map(|k| t[k][j] * d[k]).sum());
        if q[2] <= 1e-9 {
            return full;
        }
        let u = cam.fx * q[0] / q[2] + cam.cx;
        let v = cam.fy * q[1] / q[2] + cam.cy;
        umin = umin.min(u);
        umax = umax.max(u);
        vmin = vmin.min(v);
        vmax = vmax.max(v);
    }
    let clamp = |x: f64, n: usize| x.clamp(0.0, n as f64) as usize;
    (clamp(umin.floor() - 1.0, cam.width), clamp(umax.ceil() + 2.0, cam.width), clamp(vmin.floor() - 1.0, cam.height), clamp(vmax.ceil() + 2.0, cam.height))
}

/// Renders `mesh` from each camera pose `T_mesh_camera`; views are independent and the work is
/// spread over rayon threads (rows of all views together). `noise` adds Kinect-like error.
pub fn virtual_scan(mesh: &ScanMesh, poses: &[[[f64; 4]; 4]], camera: &Camera, noise: Option<&DepthNoise>) -> Result<Vec<View>> {
    camera.validate()?;
    if let Some(n) = noise {
        if !(n.sigma_coefficient.is_finite() && n.sigma_coefficient >= 0.0) {
            return Err(Error::InvalidParameter(format!("sigma_coefficient must be >= 0, got {}", n.sigma_coefficient)));
        }
        if let Some(q) = n.quantization {
            check_positive("baseline", q.baseline)?;
            check_positive("disparity_step", q.disparity_step)?;
        }
    }
    crate::limits::check_count("the number of views", poses.len(), crate::limits::MAX_VIEWS)?;
    let rays = poses.len().saturating_mul(camera.width).saturating_mul(camera.height);
    if rays > crate::limits::MAX_SCAN_RAYS {
        return Err(Error::InvalidParameter(format!(
            "{} views of {}x{} pixels = {rays} rays, over the limit of {}",
            poses.len(),
            camera.width,
            camera.height,
            crate::limits::MAX_SCAN_RAYS
        )));
    }
    for t in poses {
        check_pose(t)?;
    }
    let windows: Vec<_> = poses.iter().map(|t| pixel_window(camera, t, mesh.lo, mesh.hi)).collect();
    let rows: Vec<(usize, usize)> = windows.iter().enumerate().flat_map(|(vi, w)| (w.2..w.3).map(move |v| (vi, v))).collect();
    let hits: Vec<(usize, Vec<(u32, Point)>)> = rows
        .par_iter()
        .map(|&(vi, v)| {
            let t = &poses[vi];
            let (u0, u1, _, _) = windows[vi];
            let origin = Vector::new(t[0][3] as f32, t[1][3] as f32, t[2][3] as f32);
            let mut out = Vec::new();
            for u in u0..u1 {
                // ray direction with z = 1 in the camera frame, then rotated to the mesh frame
                let dc = [(u as f64 - camera.cx) / camera.fx, (v as f64 - camera.cy) / camera.fy, 1.0];
                let dm: [f64; 3] = std::array::from_fn(|i| (0..3).map(|k| t[i][k] * dc[k]).sum());
                let ray = Ray::new(origin, Vector::new(dm[0] as f32, dm[1] as f32, dm[2] as f32));
                // time of impact with a z = 1 direction is the depth
                let Some(toi) = mesh.mesh.cast_local_ray(&ray, camera.max_depth as f32, true) else { continue };
                let mut z = f64::from(toi);
                if z < camera.min_depth || z <= 0.0 {
                    continue;
                }
                let pixel = (v * camera.width + u) as u64;
                if let Some(n) = noise {
                    if n.sigma_coefficient > 0.0 {
                        z += n.sigma_coefficient * z * z * gaussian(n.seed, vi as u64, pixel);
                    }
                    if let Some(q) = n.quantization {
                        let fb = q.baseline * camera.fx;
                        let disparity = (fb / z / q.disparity_step).round() * q.disparity_step;
                        if disparity <= 0.0 {
                            continue;
                        }
                        z = fb / disparity;
                    }
                    if !(z > camera.min_depth && z < camera.max_depth) {
                        continue;
                    }
                }
                out.push((pixel as u32, [(dc[0] * z) as f32, (dc[1] * z) as f32, z as f32]));
            }
            (vi, out)
        })
        .collect();
    let mut views: Vec<View> = (0..poses.len()).map(|_| View { points: Vec::new(), pixels: Vec::new() }).collect();
    for (vi, row) in hits {
        for (px, p) in row {
            views[vi].pixels.push(px);
            views[vi].points.push(p);
        }
    }
    Ok(views)
}

/// `n` camera poses `T_target_camera` on a sphere of `radius` metres around `center`, spread
/// by the Fibonacci lattice over elevations `min_elevation..=max_elevation` (radians, 0 = the
/// horizon of the z axis, π/2 = straight above). Each camera looks at the centre with its image
/// "up" (−y) towards +z (towards +y when looking straight down or up).
pub fn sphere_viewpoints(n: usize, radius: f64, center: [f64; 3], min_elevation: f64, max_elevation: f64) -> Result<Vec<[[f64; 4]; 4]>> {
    check_positive("radius", radius)?;
    crate::limits::check_count("views", n, crate::limits::MAX_VIEWS)?;
    let half = std::f64::consts::FRAC_PI_2;
    if n == 0 {
        return Err(Error::InvalidParameter("views must be >= 1".into()));
    }
    if !(min_elevation >= -half - 1e-12 && max_elevation <= half + 1e-12 && min_elevation <= max_elevation) {
        return Err(Error::InvalidParameter(format!("need -pi/2 <= min_elevation <= max_elevation <= pi/2, got {min_elevation}, {max_elevation}")));
    }
    let (z0, z1) = (min_elevation.sin(), max_elevation.sin());
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let s = z1 - (z1 - z0) * (i as f64 + 0.5) / n as f64;
        let r = (1.0 - s * s).max(0.0).sqrt();
        let phi = golden * i as f64;
        let dir = [r * phi.cos(), r * phi.sin(), s]; // centre -> camera
        let pos = [center[0] + radius * dir[0], center[1] + radius * dir[1], center[2] + radius * dir[2]];
        let zc = [-dir[0], -dir[1], -dir[2]];
        let up = if r < 1e-6 { [0.0, 1.0, 0.0] } else { [0.0, 0.0, 1.0] };
        // x = z_c × up (right), y = z_c × x (down)
        let cross = |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
        let mut x = cross(zc, up);
        let xn = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
        x = x.map(|c| c / xn);
        let y = cross(zc, x);
        out.push([[x[0], y[0], zc[0], pos[0]], [x[1], y[1], zc[1], pos[1]], [x[2], y[2], zc[2], pos[2]], [0.0, 0.0, 0.0, 1.0]]);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(h: f64) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let v: Vec<[f64; 3]> = (0..8).map(|c| [if c & 1 == 0 { -h } else { h }, if c & 2 == 0 { -h } else { h }, if c & 4 == 0 { -h } else { h }]).collect();
        let f = vec![[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4], [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]];
        (v, f)
    }

    #[test]
    fn front_face_of_a_cube_is_at_the_right_depth() {
        let (v, f) = cube(0.05);
        let m = ScanMesh::new(&v, &f).unwrap();
        // camera 1 m in front of the +x face... place it on -z looking along +z
        let t = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -1.0], [0.0, 0.0, 0.0, 1.0]];
        let views = virtual_scan(&m, &[t], &Camera::kinect(), None).unwrap();
        let pts = &views[0].points;
        // 10 cm at 0.95 m with f = 525: about 55 x 55 pixels
        assert!(pts.len() > 2500 && pts.len() < 3500, "{}", pts.len());
        assert!(pts.iter().all(|p| (p[2] - 0.95).abs() < 1e-5 && p[0].abs() <= 0.0501 && p[1].abs() <= 0.0501));
    }

    #[test]
    fn noise_has_the_kinect_sigma_and_is_deterministic() {
        let (v, f) = cube(0.2);
        let m = ScanMesh::new(&v, &f).unwrap();
        let t = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -2.2], [0.0, 0.0, 0.0, 1.0]];
        let noise = DepthNoise { sigma_coefficient: 2.85e-3, quantization: None, seed: 7 };
        let a = virtual_scan(&m, &[t], &Camera::kinect(), Some(&noise)).unwrap();
        let b = virtual_scan(&m, &[t], &Camera::kinect(), Some(&noise)).unwrap();
        assert_eq!(a[0].points, b[0].points);
        let z: Vec<f64> = a[0].points.iter().map(|p| f64::from(p[2]) - 2.0).collect();
        let sd = (z.iter().map(|d| d * d).sum::<f64>() / z.len() as f64).sqrt();
        assert!((sd / (2.85e-3 * 4.0) - 1.0).abs() < 0.05, "sd {sd}");
        let q = DepthNoise::kinect(1);
        let c = virtual_scan(&m, &[t], &Camera::kinect(), Some(&q)).unwrap();
        let mut levels: Vec<i64> = c[0].points.iter().map(|p| (f64::from(p[2]) * 1e5).round() as i64).collect();
        levels.sort_unstable();
        levels.dedup();
        // at 2 m a 1/8-pixel disparity step is about 1.3 cm: few distinct depths
        assert!(levels.len() < 20, "{}", levels.len());
    }

    #[test]
    fn bad_meshes_are_rejected() {
        assert!(ScanMesh::new(&[], &[]).is_err());
        assert!(ScanMesh::new(&[[0.0; 3]; 3], &[[0, 1, 5]]).is_err());
        assert!(ScanMesh::new(&[[f64::NAN, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], &[[0, 1, 2]]).is_err());
        let v = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        let e = ScanMesh::new(&v, &[[0, 1, 2], [0, 1, 3], [0, 1, 4]]).unwrap_err();
        assert!(e.to_string().contains("non-manifold"));
    }

    #[test]
    fn viewpoints_look_at_the_centre() {
        let poses = sphere_viewpoints(20, 1.0, [0.1, 0.0, 0.2], -1.5, 1.5).unwrap();
        for t in &poses {
            check_pose(t).unwrap();
            let to_c = [0.1 - t[0][3], -t[1][3], 0.2 - t[2][3]];
            let along: f64 = (0..3).map(|i| t[i][2] * to_c[i]).sum();
            assert!((along - 1.0).abs() < 1e-9);
        }
        assert!(sphere_viewpoints(0, 1.0, [0.0; 3], 0.0, 1.0).is_err());
    }
}
