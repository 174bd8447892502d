//! Sizes a caller or a file controls, checked before anything is allocated or looped over.
//!
//! The same numbers are documented for Python users in `python/manualbot/limits.py` (a test
//! checks the two agree through `manualbot._core.limits()`). Over a limit an entry point fails
//! with `InvalidParameter`, naming the value and the limit.

use crate::{Error, Result};

/// Most neighbours `k` of a k-nearest normal estimate.
pub const MAX_NEIGHBOURS: usize = 1000;
/// Most RANSAC iterations of a plane fit (each one scores every point).
pub const MAX_RANSAC_ITERATIONS: usize = 100_000;
/// Most ICP iterations of one registration.
pub const MAX_ICP_ITERATIONS: usize = 10_000;
/// Most camera poses of one virtual scan (and viewpoints of one sphere).
pub const MAX_VIEWS: usize = 10_000;
/// Most rays (views × width × height) of one virtual scan: at most 1 GiB of hits.
pub const MAX_SCAN_RAYS: usize = 1 << 26;
/// Most hypotheses-per-kind of one recognition (`k`, `per_label`, `per_object`, `refine`).
pub const MAX_HYPOTHESES: usize = 100;
/// Most points of a recognition stage (`rank_points`, `coarse_points`, `fine_points`).
pub const MAX_RECOGNITION_POINTS: usize = 100_000;
/// Most ICP iterations of a recognition stage (`coarse_iterations`, `fine_iterations`).
pub const MAX_RECOGNITION_ITERATIONS: usize = 1000;
/// Largest |coordinate / cell edge| a voxel or cluster key holds exactly (2^61, so that spans
/// between cells still fit in i64): beyond it distinct cells would share a key.
pub const MAX_CELL_COORDINATE: f64 = 2_305_843_009_213_693_952.0;

/// Fails unless `count` (named `what`) is at most `limit`.
pub fn check_count(what: &str, count: usize, limit: usize) -> Result<()> {
    if count > limit {
        return Err(Error::InvalidParameter(format!("{what} = {count} is over the limit of {limit}")));
    }
    Ok(())
}
