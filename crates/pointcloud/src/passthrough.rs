//! Workspace box (PCL `CropBox` / a pass-through filter on each axis).
//!
//! Points are kept when, mapped by `transform` (e.g. `T_robot_camera`, so that the box is given
//! in the robot's frame), they lie inside `[min, max]` on every axis. The filter marks the
//! rejected points as NaN instead of removing them, so indices (and pixels of an organized
//! frame) keep their meaning for the stages after it.

use crate::{Error, Point, Result};

/// An axis-aligned box, metres, in the frame `transform` maps the points into.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkspaceBox {
    /// Lower corner `(x, y, z)`, metres.
    pub min: [f64; 3],
    /// Upper corner `(x, y, z)`, metres.
    pub max: [f64; 3],
    /// Row-major 4x4 rigid transform from the points' frame into the box's frame (None = the
    /// points' own frame).
    pub transform: Option<[[f64; 4]; 4]>,
}

impl WorkspaceBox {
    /// Checks the corners (finite or ±inf, `min <= max`) and the transform (finite, last row
    /// `0 0 0 1`).
    pub fn check(&self) -> Result<()> {
        for d in 0..3 {
            let (lo, hi) = (self.min[d], self.max[d]);
            if lo.is_nan() || hi.is_nan() || lo > hi {
                return Err(Error::InvalidParameter(format!("workspace box axis {d}: need min <= max, got [{lo}, {hi}]")));
            }
        }
        if let Some(t) = &self.transform
            && (t.iter().flatten().any(|v| !v.is_finite()) || t[3] != [0.0, 0.0, 0.0, 1.0])
        {
            return Err(Error::InvalidParameter("workspace transform must be a finite 4x4 matrix with last row 0 0 0 1".into()));
        }
        Ok(())
    }

    /// True when `p` (in the points' frame) is inside the box.
    #[must_use]
    pub fn contains(&self, p: &Point) -> bool {
        let q = p.map(f64::from);
        let q = match &self.transform {
            Some(t) => std::array::from_fn(|r| t[r][0] * q[0] + t[r][1] * q[1] + t[r][2] * q[2] + t[r][3]),
            None => q,
        };
        (0..3).all(|d| q[d] >= self.min[d] && q[d] <= self.max[d])
    }
}

/// A copy of `points` with every point outside `b` (and every non-finite one) set to NaN;
/// also returns how many points are inside.
pub fn crop_to_nan(points: &[Point], b: &WorkspaceBox) -> Result<(Vec<Point>, usize)> {
    b.check()?;
    let mut inside = 0usize;
    let out = points
        .iter()
        .map(|p| {
            if crate::is_finite(p) && b.contains(p) {
                inside += 1;
                *p
            } else {
                [f32::NAN; 3]
            }
        })
        .collect();
    Ok((out, inside))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crops_in_the_box_frame() {
        let pts = [[0.0, 0.0, 1.0], [0.5, 0.0, 1.0], [f32::NAN, 0.0, 0.0]];
        let b = WorkspaceBox { min: [-0.1, -0.1, 0.9], max: [0.1, 0.1, 1.1], transform: None };
        let (c, n) = crop_to_nan(&pts, &b).unwrap();
        assert_eq!(n, 1);
        assert_eq!(c[0], pts[0]);
        assert!(c[1][0].is_nan() && c[2][0].is_nan());
        // shifted by -0.5 in x: now the second point is inside
        let t = [[1.0, 0.0, 0.0, -0.5], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
        let (c, n) = crop_to_nan(&pts, &WorkspaceBox { transform: Some(t), ..b }).unwrap();
        assert_eq!(n, 1);
        assert_eq!(c[1], pts[1]);
        assert!(crop_to_nan(&pts, &WorkspaceBox { min: [1.0, 0.0, 0.0], max: [0.0, 1.0, 1.0], transform: None }).is_err());
        let bad = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 1.0, 1.0]];
        assert!(crop_to_nan(&pts, &WorkspaceBox { transform: Some(bad), ..b }).is_err());
    }
}
