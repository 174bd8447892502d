//! Point-cloud perception for manualbot (voxel grid, RANSAC, clustering, normals, VFH, CRH, ICP).
//!
//! Units: metres. Built out by the point-cloud issue.

/// Errors of the point-cloud crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is outside its valid range.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
}
