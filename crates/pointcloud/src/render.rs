//! Depth and label images of a set of posed solids (boxes, spheres, cylinders, capsules,
//! ellipsoids, triangle meshes) seen by a pinhole camera, by exact ray casting (parry's shapes).
//!
//! This is how the robot sees its own copy of an appliance's model (the CAD it is given): the
//! model's geoms are solids, posed by the model's kinematics, and each pixel keeps the nearest
//! hit's depth and the label of the solid hit. Primitives are cast analytically, so a cylinder
//! is round (a renderer's tessellation is not needed), and each solid casts only the pixels
//! inside the projection of its bounding box.
//!
//! Frames: a solid's pose is `T_world_solid` (4x4, row-major, metres); its local axes are
//! MuJoCo's (a cylinder's and a capsule's axis is local z). The camera is the pinhole of
//! [`crate::scan`] (x right, y down, z forward) at `T_world_camera`; depth is the hit's camera z.

use parry3d::math::Vector;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::{Ball, Capsule, Cuboid, Cylinder, TriMesh};
use rayon::prelude::*;

use crate::scan::{Camera, ScanMesh};
use crate::{Error, Result, check_positive};

/// Most solids in one [`SolidSet`].
pub const MAX_SOLIDS: usize = 100_000;

/// The shape of one solid, in its own frame (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SolidShape {
    /// A box of half extents along x, y, z.
    Box([f64; 3]),
    /// A sphere.
    Sphere(f64),
    /// A cylinder along z: radius, half height.
    Cylinder(f64, f64),
    /// A capsule along z: radius, half length of its axis segment (caps not included).
    Capsule(f64, f64),
    /// An ellipsoid of radii along x, y, z.
    Ellipsoid([f64; 3]),
    /// Triangle mesh number `i` of the set's meshes (vertices in the solid's frame).
    Mesh(usize),
}

impl SolidShape {
    /// A shape from its MJCF-style kind and parameters: `"box"` (half x, y, z), `"sphere"`
    /// (radius), `"cylinder"` / `"capsule"` (radius, half length), `"ellipsoid"` (radii x, y, z),
    /// `"mesh"` (mesh index). Fails on an unknown kind or the wrong number of parameters.
    pub fn from_kind(kind: &str, params: &[f64]) -> Result<Self> {
        let want = match kind {
            "box" | "ellipsoid" => 3,
            "cylinder" | "capsule" => 2,
            "sphere" | "mesh" => 1,
            _ => return Err(Error::InvalidParameter(format!("unknown solid kind {kind:?} (box, sphere, cylinder, capsule, ellipsoid, mesh)"))),
        };
        if params.len() != want {
            return Err(Error::InvalidInput(format!("a {kind} takes {want} parameters, got {}", params.len())));
        }
        let p = params;
        Ok(match kind {
            "box" => Self::Box([p[0], p[1], p[2]]),
            "ellipsoid" => Self::Ellipsoid([p[0], p[1], p[2]]),
            "cylinder" => Self::Cylinder(p[0], p[1]),
            "capsule" => Self::Capsule(p[0], p[1]),
            "sphere" => Self::Sphere(p[0]),
            _ => {
                if !(p[0].is_finite() && p[0] >= 0.0 && p[0].fract() == 0.0 && p[0] < MAX_SOLIDS as f64) {
                    return Err(Error::InvalidInput(format!("a mesh index must be a whole number >= 0, got {}", p[0])));
                }
                Self::Mesh(p[0] as usize)
            }
        })
    }
}

enum Caster {
    Cuboid(Cuboid),
    Ball(Ball),
    /// parry's cylinder is along y: the ray is turned z → y first.
    CylinderZ(Cylinder),
    Capsule(Capsule),
    /// A unit ball in coordinates scaled by the inverse radii.
    Ellipsoid([f64; 3]),
    Mesh(usize),
}

/// Solids prepared for casting (the meshes' BVHs are built once), posed per render.
pub struct SolidSet {
    casters: Vec<Caster>,
    /// Local bounding box of each solid, metres.
    bounds: Vec<([f64; 3], [f64; 3])>,
    labels: Vec<i32>,
    meshes: Vec<TriMesh>,
}

impl std::fmt::Debug for SolidSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SolidSet").field("solids", &self.casters.len()).field("meshes", &self.meshes.len()).finish()
    }
}

/// A rendered image: `depth` metres (0 = no solid), `labels` the label of the solid seen (−1 =
/// none); both row-major, `width × height`.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// Camera-z depth per pixel, metres; 0 where no solid is hit.
    pub depth: Vec<f32>,
    /// Label of the nearest solid per pixel; −1 where none is hit.
    pub labels: Vec<i32>,
}

fn positive(name: &str, v: f64) -> Result<f32> {
    check_positive(name, v)?;
    Ok(v as f32)
}

impl SolidSet {
    /// Prepares `shapes` (with one label each) and `meshes` (vertices, faces; checked as
    /// [`ScanMesh::new`] checks them). Fails on sizes that are not finite and > 0, a mesh index
    /// out of range, mismatched lengths or too many solids.
    pub fn new(shapes: &[SolidShape], labels: &[i32], meshes: &[(Vec<[f64; 3]>, Vec<[u32; 3]>)]) -> Result<Self> {
        if shapes.len() != labels.len() {
            return Err(Error::InvalidInput(format!("{} shapes but {} labels", shapes.len(), labels.len())));
        }
        crate::limits::check_count("the number of solids", shapes.len(), MAX_SOLIDS)?;
        let mut built = Vec::with_capacity(meshes.len());
        let mut mesh_bounds = Vec::with_capacity(meshes.len());
        for (v, f) in meshes {
            let m = ScanMesh::new(v, f)?;
            mesh_bounds.push(m.bounds());
            built.push(m.into_trimesh());
        }
        let mut casters = Vec::with_capacity(shapes.len());
        let mut bounds = Vec::with_capacity(shapes.len());
        for (i, s) in shapes.iter().enumerate() {
            let (c, lo, hi) = match *s {
                SolidShape::Box(h) => {
                    let half = Vector::new(positive("box half x", h[0])?, positive("box half y", h[1])?, positive("box half z", h[2])?);
                    (Caster::Cuboid(Cuboid::new(half)), [-h[0], -h[1], -h[2]], h)
                }
                SolidShape::Sphere(r) => (Caster::Ball(Ball::new(positive("sphere radius", r)?)), [-r; 3], [r; 3]),
                SolidShape::Cylinder(r, hh) => {
                    let c = Cylinder::new(positive("cylinder half height", hh)?, positive("cylinder radius", r)?);
                    (Caster::CylinderZ(c), [-r, -r, -hh], [r, r, hh])
                }
                SolidShape::Capsule(r, hl) => {
                    let c = Capsule::new_z(positive("capsule half length", hl)?, positive("capsule radius", r)?);
                    (Caster::Capsule(c), [-r, -r, -hl - r], [r, r, hl + r])
                }
                SolidShape::Ellipsoid(e) => {
                    for (n, v) in [("ellipsoid radius x", e[0]), ("ellipsoid radius y", e[1]), ("ellipsoid radius z", e[2])] {
                        check_positive(n, v)?;
                    }
                    (Caster::Ellipsoid(e), [-e[0], -e[1], -e[2]], e)
                }
                SolidShape::Mesh(k) => {
                    let Some(&(lo, hi)) = mesh_bounds.get(k) else {
                        return Err(Error::InvalidInput(format!("solid {i} refers to mesh {k} of {}", meshes.len())));
                    };
                    (Caster::Mesh(k), lo, hi)
                }
            };
            casters.push(c);
            bounds.push((lo, hi));
        }
        Ok(Self { casters, bounds, labels: labels.to_vec(), meshes: built })
    }

    /// Number of solids.
    #[must_use]
    pub fn len(&self) -> usize {
        self.casters.len()
    }

    /// Whether the set has no solids.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.casters.is_empty()
    }

    /// Time of impact of a ray given in the solid's frame (direction not normalised: with a
    /// camera-z of 1 the time is the depth).
    fn cast(&self, i: usize, o: [f64; 3], d: [f64; 3], max: f32) -> Option<f32> {
        let ray = |o: [f64; 3], d: [f64; 3]| Ray::new(Vector::new(o[0] as f32, o[1] as f32, o[2] as f32), Vector::new(d[0] as f32, d[1] as f32, d[2] as f32));
        match &self.casters[i] {
            Caster::Cuboid(s) => s.cast_local_ray(&ray(o, d), max, true),
            Caster::Ball(s) => s.cast_local_ray(&ray(o, d), max, true),
            // (x, y, z) → (x, z, −y): a proper rotation taking local z to parry's y axis
            Caster::CylinderZ(s) => s.cast_local_ray(&ray([o[0], o[2], -o[1]], [d[0], d[2], -d[1]]), max, true),
            Caster::Capsule(s) => s.cast_local_ray(&ray(o, d), max, true),
            // a linear map keeps the ray parameter: the unit ball in scaled coordinates
            Caster::Ellipsoid(e) => {
                let s = |v: [f64; 3]| [v[0] / e[0], v[1] / e[1], v[2] / e[2]];
                Ball::new(1.0).cast_local_ray(&ray(s(o), s(d)), max, true)
            }
            Caster::Mesh(k) => self.meshes[*k].cast_local_ray(&ray(o, d), max, true),
        }
    }

    /// Renders the solids at `poses` (`T_world_solid`, one per solid) from a camera at
    /// `t_world_camera`. Pixels outside `camera`'s depth range are empty. Rows are cast in
    /// parallel.
    pub fn render(&self, poses: &[[[f64; 4]; 4]], t_world_camera: &[[f64; 4]; 4], camera: &Camera) -> Result<Rendered> {
        camera.validate()?;
        if poses.len() != self.casters.len() {
            return Err(Error::InvalidInput(format!("{} poses for {} solids", poses.len(), self.casters.len())));
        }
        crate::scan::check_pose(t_world_camera)?;
        for t in poses {
            crate::scan::check_pose(t)?;
        }
        let pixels = camera.width.saturating_mul(camera.height);
        if pixels > crate::limits::MAX_SCAN_RAYS {
            return Err(Error::InvalidParameter(format!("{}x{} pixels is over the limit of {}", camera.width, camera.height, crate::limits::MAX_SCAN_RAYS)));
        }
        // T_solid_camera per solid, and the pixels its bounding box can cover
        let local: Vec<[[f64; 4]; 4]> = poses.iter().map(|t| compose(&invert(t), t_world_camera)).collect();
        let windows: Vec<_> = local.iter().zip(&self.bounds).map(|(t, (lo, hi))| crate::scan::pixel_window(camera, t, *lo, *hi)).collect();
        let max = camera.max_depth as f32;
        let rows: Vec<(Vec<f32>, Vec<i32>)> = (0..camera.height)
            .into_par_iter()
            .map(|v| {
                let mut depth = vec![f32::INFINITY; camera.width];
                let mut label = vec![-1i32; camera.width];
                for (i, t) in local.iter().enumerate() {
                    let (u0, u1, v0, v1) = windows[i];
                    if v < v0 || v >= v1 {
                        continue;
                    }
                    let origin = [t[0][3], t[1][3], t[2][3]];
                    for u in u0..u1 {
                        let dc = [(u as f64 - camera.cx) / camera.fx, (v as f64 - camera.cy) / camera.fy, 1.0];
                        let d: [f64; 3] = std::array::from_fn(|r| (0..3).map(|k| t[r][k] * dc[k]).sum());
                        if let Some(z) = self.cast(i, origin, d, max) {
                            if z < depth[u] && f64::from(z) >= camera.min_depth {
                                depth[u] = z;
                                label[u] = self.labels[i];
                            }
                        }
                    }
                }
                for z in &mut depth {
                    if !z.is_finite() {
                        *z = 0.0;
                    }
                }
                (depth, label)
            })
            .collect();
        let mut out = Rendered { depth: Vec::with_capacity(pixels), labels: Vec::with_capacity(pixels) };
        for (d, l) in rows {
            out.depth.extend(d);
            out.labels.extend(l);
        }
        Ok(out)
    }
}

/// The inverse of a rigid transform (rotation transposed).
fn invert(t: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut r = [[0.0; 4]; 4];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = t[j][i];
        }
        r[i][3] = -(0..3).map(|k| t[k][i] * t[k][3]).sum::<f64>();
    }
    r[3][3] = 1.0;
    r
}

fn compose(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..4).map(|k| a[i][k] * b[k][j]).sum()))
}

#[cfg(test)]
mod tests {
    use super::*;

    const EYE: [[f64; 4]; 4] = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];

    fn at(x: f64, y: f64, z: f64) -> [[f64; 4]; 4] {
        let mut t = EYE;
        t[0][3] = x;
        t[1][3] = y;
        t[2][3] = z;
        t
    }

    fn cam() -> Camera {
        Camera { width: 64, height: 48, fx: 60.0, fy: 60.0, cx: 32.0, cy: 24.0, min_depth: 0.01, max_depth: 10.0 }
    }

    fn centre(r: &Rendered, c: &Camera) -> (f32, i32) {
        let i = 24 * c.width + 32;
        (r.depth[i], r.labels[i])
    }

    #[test]
    fn each_primitive_is_hit_at_its_front_surface() {
        let c = cam();
        let cases = [
            (SolidShape::Box([0.1, 0.1, 0.2]), 0.8),
            (SolidShape::Sphere(0.15), 0.85),
            // the camera looks along z: a z cylinder shows its cap, a z capsule its cap's apex
            (SolidShape::Cylinder(0.1, 0.25), 0.75),
            (SolidShape::Capsule(0.05, 0.1), 0.85),
            (SolidShape::Ellipsoid([0.1, 0.2, 0.3]), 0.7),
        ];
        for (shape, want) in cases {
            let set = SolidSet::new(&[shape], &[7], &[]).unwrap();
            let r = set.render(&[at(0.0, 0.0, 1.0)], &EYE, &c).unwrap();
            let (z, l) = centre(&r, &c);
            assert!((f64::from(z) - want).abs() < 1e-4, "{shape:?}: depth {z}, want {want}");
            assert_eq!(l, 7);
        }
    }

    #[test]
    fn the_nearer_solid_wins_and_empty_pixels_are_zero() {
        let c = cam();
        let set = SolidSet::new(&[SolidShape::Box([0.05; 3]), SolidShape::Box([1.5, 1.5, 0.05])], &[1, 2], &[]).unwrap();
        let r = set.render(&[at(0.0, 0.0, 1.0), at(0.0, 0.0, 2.0)], &EYE, &c).unwrap();
        assert_eq!(centre(&r, &c), (0.95, 1));
        assert!((r.depth[24 * c.width + 2] - 1.95).abs() < 1e-5 && r.labels[24 * c.width + 2] == 2);
        let only_small = SolidSet::new(&[SolidShape::Box([0.05; 3])], &[1], &[]).unwrap().render(&[at(0.0, 0.0, 1.0)], &EYE, &c).unwrap();
        assert_eq!((only_small.depth[0], only_small.labels[0]), (0.0, -1));
    }

    #[test]
    fn a_mesh_matches_the_box_it_triangulates() {
        let v: Vec<[f64; 3]> = (0..8).map(|k| [if k & 1 == 0 { -0.1 } else { 0.1 }, if k & 2 == 0 { -0.1 } else { 0.1 }, if k & 4 == 0 { -0.1 } else { 0.1 }]).collect();
        let f: Vec<[u32; 3]> = vec![[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4], [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]];
        let c = cam();
        let mesh = SolidSet::new(&[SolidShape::Mesh(0)], &[0], &[(v, f)]).unwrap().render(&[at(0.02, 0.0, 1.0)], &EYE, &c).unwrap();
        let boxed = SolidSet::new(&[SolidShape::Box([0.1; 3])], &[0], &[]).unwrap().render(&[at(0.02, 0.0, 1.0)], &EYE, &c).unwrap();
        let differ = mesh.depth.iter().zip(&boxed.depth).filter(|(a, b)| (**a - **b).abs() > 1e-5).count();
        assert!(differ <= 4, "{differ} pixels differ"); // edge pixels may fall either way
    }

    #[test]
    fn a_turned_cylinder_shows_its_side() {
        // turned 90° about x, the cylinder's axis lies along camera y: its side faces the camera
        let mut t = at(0.0, 0.0, 1.0);
        t[1] = [0.0, 0.0, -1.0, 0.0];
        t[2] = [0.0, 1.0, 0.0, 1.0];
        let c = cam();
        let r = SolidSet::new(&[SolidShape::Cylinder(0.1, 0.3)], &[0], &[]).unwrap().render(&[t], &EYE, &c).unwrap();
        assert!((centre(&r, &c).0 - 0.9).abs() < 1e-5);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(SolidSet::new(&[SolidShape::Box([0.1, -1.0, 0.1])], &[0], &[]).is_err());
        assert!(SolidSet::new(&[SolidShape::Sphere(f64::NAN)], &[0], &[]).is_err());
        assert!(SolidSet::new(&[SolidShape::Mesh(3)], &[0], &[]).is_err());
        assert!(SolidSet::new(&[SolidShape::Sphere(0.1)], &[], &[]).is_err());
        let set = SolidSet::new(&[SolidShape::Sphere(0.1)], &[0], &[]).unwrap();
        assert!(set.render(&[], &EYE, &cam()).is_err());
        let mut skew = EYE;
        skew[0][1] = 0.5;
        assert!(set.render(&[skew], &EYE, &cam()).is_err());
    }
}
