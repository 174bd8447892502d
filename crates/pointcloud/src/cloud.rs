//! The point-cloud container shared by the readers, writers and the pipeline.

use crate::{Error, Point, Result};

/// A point cloud as stored in a PCD/PLY file: positions plus optional per-point attributes.
///
/// Organized clouds (`height > 1`) keep invalid pixels as NaN points so that
/// `points.len() == width * height` and point `i` is pixel `(i % width, i / width)`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    /// Positions in metres.
    pub points: Vec<Point>,
    /// Packed colours `0xAARRGGBB` (PCL's `rgba`/`rgb` layout), one per point.
    pub rgba: Option<Vec<u32>>,
    /// Unit normals, one per point (NaN where unknown).
    pub normals: Option<Vec<Point>>,
    /// Surface curvature `λ0 / (λ0 + λ1 + λ2)`, one per point.
    pub curvature: Option<Vec<f32>>,
    /// Integer labels (PCL `label` field), one per point.
    pub labels: Option<Vec<u32>>,
    /// Columns of an organized cloud, or the point count.
    pub width: usize,
    /// Rows of an organized cloud, 1 otherwise.
    pub height: usize,
    /// Sensor pose `tx ty tz qw qx qy qz` (PCD `VIEWPOINT`).
    pub viewpoint: [f64; 7],
}

impl PointCloud {
    /// An unorganized cloud (`height = 1`) from positions only.
    #[must_use]
    pub fn from_points(points: Vec<Point>) -> Self {
        let width = points.len();
        Self { points, width, height: 1, viewpoint: [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], ..Self::default() }
    }

    /// Number of points (including NaN points of an organized cloud).
    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the cloud has no points.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// True for a 2-D (image-shaped) cloud.
    #[must_use]
    pub fn is_organized(&self) -> bool {
        self.height > 1
    }

    /// Checks that every attribute has one entry per point and that `width * height` matches.
    pub fn validate(&self) -> Result<()> {
        let n = self.points.len();
        let check = |name: &str, len: Option<usize>| match len {
            Some(l) if l != n => Err(Error::InvalidInput(format!("{name} has {l} entries for {n} points"))),
            _ => Ok(()),
        };
        check("rgba", self.rgba.as_ref().map(Vec::len))?;
        check("normals", self.normals.as_ref().map(Vec::len))?;
        check("curvature", self.curvature.as_ref().map(Vec::len))?;
        check("labels", self.labels.as_ref().map(Vec::len))?;
        if self.width.checked_mul(self.height) != Some(n) {
            return Err(Error::InvalidInput(format!(
                "width {} x height {} does not match {n} points",
                self.width, self.height
            )));
        }
        Ok(())
    }
}

/// Indices of the finite points (PCL `removeNaNFromPointCloud`).
#[must_use]
pub fn finite_indices(points: &[Point]) -> Vec<u32> {
    points
        .iter()
        .enumerate()
        .filter(|(_, p)| crate::is_finite(p))
        .map(|(i, _)| i as u32)
        .collect()
}
