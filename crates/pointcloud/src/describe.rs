//! Database views described as the frame pipeline describes a cluster (thesis §4.4): voxel grid
//! → radius normals facing the sensor → VFH and CRH about the centroid; and an object's surface
//! model (its views merged in the object frame, voxelized, 20-NN normals) for ICP.
//!
//! Points are in the view's camera frame (sensor at the origin), metres.

use rayon::prelude::*;

use crate::crh::{CRH_BINS, crh};
use crate::normals::{Neighbourhood, estimate_normals};
use crate::vfh::{VFH_BINS, VfhParams, vfh};
use crate::voxel::voxel_down_sample;
use crate::{Error, Point, Result, is_finite};

/// How views and clusters are described (must match between database and scene).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DescriptorParams {
    /// Voxel grid edge, metres.
    pub voxel_size: f64,
    /// Normal-estimation radius, metres.
    pub normal_radius: f64,
    /// Fill VFH's size bins.
    pub vfh_size_component: bool,
}

/// One described view.
#[derive(Debug, Clone)]
pub struct ViewDescription {
    /// Voxel centroids with a finite normal, metres.
    pub points: Vec<Point>,
    /// Their normals (towards the sensor).
    pub normals: Vec<Point>,
    /// Mean of `points`, metres.
    pub centroid: [f64; 3],
    /// Viewpoint Feature Histogram.
    pub vfh: [f32; VFH_BINS],
    /// Camera Roll Histogram about `centroid`.
    pub crh: [f32; CRH_BINS],
}

/// Fewest points with normals a view needs.
pub const MIN_VIEW_POINTS: usize = 10;

/// Describes one view. With `normals` the points are taken as already voxelized. Fails with
/// [`Error::InvalidInput`] when the view sees (almost) nothing.
pub fn describe_view(points: &[Point], normals: Option<&[Point]>, p: &DescriptorParams) -> Result<ViewDescription> {
    let (vox, nrm) = match normals {
        None => {
            if !points.iter().any(is_finite) {
                return Err(Error::InvalidInput("the view sees nothing (no finite points)".into()));
            }
            let vox = voxel_down_sample(points, p.voxel_size)?;
            let (nrm, _) = estimate_normals(&vox, &vox, Neighbourhood::Radius(p.normal_radius), [0.0; 3], true)?;
            (vox, nrm)
        }
        Some(n) => {
            if n.len() != points.len() {
                return Err(Error::InvalidInput(format!("{} normals for {} points", n.len(), points.len())));
            }
            if !points.iter().any(is_finite) {
                return Err(Error::InvalidInput("the view sees nothing (no finite points)".into()));
            }
            (points.to_vec(), n.to_vec())
        }
    };
    let (points, normals): (Vec<Point>, Vec<Point>) = vox.into_iter().zip(nrm).filter(|(q, n)| is_finite(q) && is_finite(n)).unzip();
    if points.len() < MIN_VIEW_POINTS {
        return Err(Error::InvalidInput(format!("the view has only {} points with normals (need >= {MIN_VIEW_POINTS})", points.len())));
    }
    let mut s = [0.0f64; 3];
    for q in &points {
        for d in 0..3 {
            s[d] += f64::from(q[d]);
        }
    }
    let centroid = s.map(|v| v / points.len() as f64);
    let h = vfh(&points, &normals, &VfhParams { size_component: p.vfh_size_component, viewpoint: [0.0; 3] })?;
    let r = crh(&points, &normals, Some(centroid))?;
    Ok(ViewDescription { points, normals, centroid, vfh: h, crh: r })
}

/// The views of one object that see it, described.
#[derive(Debug, Clone, Default)]
pub struct ObjectViews {
    /// Index of each kept view in the input.
    pub kept: Vec<usize>,
    /// Their descriptions (camera frames).
    pub views: Vec<ViewDescription>,
    /// Every kept view's points moved into the object frame, concatenated, metres.
    pub surface: Vec<Point>,
}

/// Describes many views of one object, `poses[i]` being view `i`'s `T_object_camera` (4x4
/// row-major, metres). Views with fewer than [`MIN_VIEW_POINTS`] points or that see too little
/// are left out; other errors fail the call. On rayon threads when `parallel`.
pub fn describe_views(views: &[&[Point]], poses: &[[[f64; 4]; 4]], p: &DescriptorParams, parallel: bool) -> Result<ObjectViews> {
    if views.len() != poses.len() {
        return Err(Error::InvalidInput(format!("{} views but {} poses", views.len(), poses.len())));
    }
    let one = |i: usize| -> Result<Option<ViewDescription>> {
        if views[i].len() < MIN_VIEW_POINTS {
            return Ok(None);
        }
        match describe_view(views[i], None, p) {
            Ok(d) => Ok(Some(d)),
            Err(Error::InvalidInput(_)) => Ok(None),
            Err(e) => Err(e),
        }
    };
    let described: Vec<Option<ViewDescription>> =
        if parallel { (0..views.len()).into_par_iter().map(one).collect::<Result<_>>()? } else { (0..views.len()).map(one).collect::<Result<_>>()? };
    let mut out = ObjectViews::default();
    for (i, d) in described.into_iter().enumerate() {
        if let Some(d) = d {
            let t = &poses[i];
            out.surface.extend(d.points.iter().map(|q| {
                let (x, y, z) = (f64::from(q[0]), f64::from(q[1]), f64::from(q[2]));
                std::array::from_fn(|r| (t[r][0] * x + t[r][1] * y + t[r][2] * z + t[r][3]) as f32)
            }));
            out.kept.push(i);
            out.views.push(d);
        }
    }
    Ok(out)
}

/// An object's surface model from its views' points in the object frame: voxel grid of
/// `model_voxel` metres, normals from the 20 nearest neighbours; only points with a normal.
pub fn surface_model(points: &[Point], model_voxel: f64) -> Result<(Vec<Point>, Vec<Point>)> {
    let vox = voxel_down_sample(points, model_voxel)?;
    let (nrm, _) = estimate_normals(&vox, &vox, Neighbourhood::Knn(20), [0.0; 3], true)?;
    Ok(vox.into_iter().zip(nrm).filter(|(_, n)| is_finite(n)).unzip())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere_cap(n: usize, z: f32) -> Vec<Point> {
        // a half sphere of radius 5 cm facing the sensor, `z` metres away
        let mut pts = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (u, v) = (i as f32 / n as f32 * std::f32::consts::PI, j as f32 / n as f32 * std::f32::consts::PI);
                pts.push([0.05 * u.cos() * v.sin(), 0.05 * u.sin() * v.sin(), z - 0.05 * v.cos().abs()]);
            }
        }
        pts
    }

    #[test]
    fn views_are_described_and_empty_ones_left_out() {
        let p = DescriptorParams { voxel_size: 0.005, normal_radius: 0.03, vfh_size_component: false };
        let cap = sphere_cap(60, 1.0);
        let d = describe_view(&cap, None, &p).unwrap();
        assert!(d.points.len() >= MIN_VIEW_POINTS && d.points.len() == d.normals.len());
        assert!(d.vfh.iter().sum::<f32>() > 0.0 && d.crh[0] > 0.0);
        let e = describe_view(&[[f32::NAN; 3]; 4], None, &p).unwrap_err().to_string();
        assert!(e.contains("sees nothing"), "{e}");
        let few: Vec<Point> = cap.iter().take(3).copied().collect();
        let id = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
        let mut moved = id;
        moved[0][3] = 2.0;
        let v = describe_views(&[&cap, &few, &cap], &[id, id, moved], &p, true).unwrap();
        assert_eq!(v.kept, vec![0, 2]);
        let n = v.views[0].points.len();
        assert_eq!(v.surface.len(), 2 * n);
        assert!((v.surface[n][0] - v.views[0].points[0][0] - 2.0).abs() < 1e-6);
        let (mp, mn) = surface_model(&v.surface, 0.004).unwrap();
        assert!(!mp.is_empty() && mp.len() == mn.len());
    }
}
