//! Point-cloud perception for manualbot: PCD/PLY I/O, voxel grid, RANSAC plane segmentation,
//! Euclidean clustering, normal estimation, VFH and CRH descriptors, ICP, and the frame pipeline
//! that chains them (`pipeline::segment_objects`).
//!
//! Units: metres (points), radians (angles). Points are `[f32; 3]` (PCL stores `float`), and the
//! algorithms reproduce PCL 1.13's semantics where they differ from the textbook (float32 voxel
//! indexing, VFH binning); see each module. Non-finite points are skipped by every stage.

pub mod cloud;
pub mod cluster;
pub mod convexity;
pub mod crh;
pub mod dense_grid;
pub mod describe;
pub mod depth;
pub mod grid;
pub mod histogram;
pub mod icp;
pub mod io_obj;
pub mod io_pcd;
pub mod io_ply;
pub mod kdtree;
pub mod limits;
pub mod lzf;
pub mod math;
pub mod normals;
pub mod passthrough;
pub mod pipeline;
pub mod ransac;
pub mod recognize;
pub mod render;
pub mod scan;
pub mod scene;
pub mod vfh;
pub mod voxel;

pub use cloud::PointCloud;

/// A point in metres (x, y, z), PCL's `float` precision.
pub type Point = [f32; 3];

/// Errors of the point-cloud crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is outside its valid range.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// An input array has the wrong shape or inconsistent lengths.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// A PCD/PLY file is malformed or truncated; `location` names the header field or byte offset.
    #[error("{path}: {location}: {message}")]
    FileFormat {
        /// The file (as given by the caller).
        path: String,
        /// Where: a header keyword/line or a byte offset.
        location: String,
        /// What is wrong.
        message: String,
    },
    /// The operating system refused to read or write a file.
    #[error("{path}: {source}")]
    Io {
        /// The file (as given by the caller).
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

/// Result type of the crate.
pub type Result<T> = std::result::Result<T, Error>;

pub(crate) fn check_positive(name: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter(format!("{name} must be a finite number > 0, got {value}")))
    }
}

#[inline]
pub(crate) fn is_finite(p: &Point) -> bool {
    p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
}
