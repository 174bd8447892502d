//! Options of the frame pipeline for real scenes ([`crate::pipeline::segment_scene`]): which
//! way is up, where the workspace is, and whether touching objects are split. The defaults
//! leave the pipeline exactly PCL's.

use crate::convexity::ConvexityParams;
use crate::passthrough::WorkspaceBox;
use crate::{Error, Result};

/// Scene priors and the convexity split.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneParams {
    /// Gravity "up" in the points' frame (any length): the support plane is searched with PCL's
    /// perpendicular-plane model around it, and only points above that plane are objects.
    pub up: Option<[f64; 3]>,
    /// Largest angle between the plane's normal and `up`, radians.
    pub up_eps: f64,
    /// Keep only the points inside this box (before the voxel grid).
    pub workspace: Option<WorkspaceBox>,
    /// Split every Euclidean cluster into convex segments ([`crate::convexity`]).
    pub split: Option<ConvexityParams>,
}

impl Default for SceneParams {
    fn default() -> Self {
        Self { up: None, up_eps: 15f64.to_radians(), workspace: None, split: None }
    }
}

impl SceneParams {
    /// Checks `up` and `up_eps`, the box and the split parameters.
    pub fn check(&self) -> Result<()> {
        if let Some(u) = self.up
            && !(u.iter().all(|v| v.is_finite()) && u.iter().any(|&v| v != 0.0))
        {
            return Err(Error::InvalidParameter(format!("up must be a finite non-zero vector, got {u:?}")));
        }
        if let Some(b) = &self.workspace {
            b.check()?;
        }
        if let Some(c) = &self.split {
            c.check()?;
        }
        if self.up.is_some() && !(self.up_eps.is_finite() && self.up_eps > 0.0 && self.up_eps <= std::f64::consts::FRAC_PI_2) {
            return Err(Error::InvalidParameter(format!("up_eps must be in (0, pi/2] radians, got {}", self.up_eps)));
        }
        Ok(())
    }

    /// `up` as a unit vector (None when absent).
    #[must_use]
    pub fn unit_up(&self) -> Option<[f64; 3]> {
        self.up.map(|u| {
            let l = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
            u.map(|v| v / l)
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::ransac::{PlaneParams, Rng, segment_plane, segment_plane_perpendicular};

    #[test]
    fn the_perpendicular_plane_is_the_one_under_gravity() {
        // a large wall (normal z) and a smaller floor (normal -y, camera y down)
        let mut r = Rng::new(3);
        let mut pts = Vec::new();
        for _ in 0..4000 {
            pts.push([r.below(1000) as f32 / 1000.0, r.below(1000) as f32 / 1000.0 - 1.0, 2.0]);
        }
        for _ in 0..2000 {
            pts.push([r.below(1000) as f32 / 1000.0, 0.5, 1.0 + r.below(1000) as f32 / 1000.0]);
        }
        let any = segment_plane(&pts, &PlaneParams::default()).unwrap().unwrap();
        assert!(any.coefficients[2].abs() > 0.99, "{:?}", any.coefficients);
        let up = [0.05, -1.0, 0.1];
        let floor = segment_plane_perpendicular(&pts, &PlaneParams::default(), up, 15f64.to_radians()).unwrap().unwrap();
        assert!(floor.coefficients[1].abs() > 0.999, "{:?}", floor.coefficients);
        assert!(floor.inliers.len() >= 2000 && floor.inliers.iter().all(|&i| i >= 4000));
        assert!(segment_plane_perpendicular(&pts, &PlaneParams::default(), [0.0; 3], 0.2).is_err());
        assert!(segment_plane_perpendicular(&pts, &PlaneParams::default(), up, 0.0).is_err());
        // nothing within 1 degree of x
        assert!(segment_plane_perpendicular(&pts, &PlaneParams::default(), [1.0, 0.0, 0.0], 1f64.to_radians()).unwrap().is_none());
    }
}
