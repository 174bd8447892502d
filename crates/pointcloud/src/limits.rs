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

/// Largest point-cloud file (PCD, PLY) read, bytes.
pub const MAX_CLOUD_FILE_BYTES: u64 = 1 << 30;
/// Largest decompressed record data of one PCD `binary_compressed` file, bytes.
pub const MAX_DECODED_BYTES: usize = 1 << 29;

/// The bytes of a regular file of at most [`MAX_CLOUD_FILE_BYTES`] (a device or FIFO such as
/// `/dev/zero` would be read forever).
pub fn read_cloud_file(path: &std::path::Path) -> Result<Vec<u8>> {
    use std::io::Read;
    let name = path.display().to_string();
    let io = |source: std::io::Error| Error::Io { path: name.clone(), source };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        let what = if meta.is_dir() { "a directory" } else { "not a regular file" };
        return Err(Error::FileFormat { path: name, location: "file".into(), message: format!("{what}, expected a point-cloud file") });
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path).map_err(io)?.take(MAX_CLOUD_FILE_BYTES + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > MAX_CLOUD_FILE_BYTES {
        return Err(Error::FileFormat { path: name, location: "file".into(), message: format!("larger than the limit of {MAX_CLOUD_FILE_BYTES} bytes") });
    }
    Ok(bytes)
}

/// A zeroed buffer of `len` bytes, allocated fallibly: a size a file declares never aborts.
pub fn zeroed(len: usize, name: &str, what: &str) -> Result<Vec<u8>> {
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| Error::FileFormat { path: name.into(), location: "header".into(), message: format!("cannot allocate {len} bytes for the {what}") })?;
    v.resize(len, 0);
    Ok(v)
}

/// Fails unless `count` (named `what`) is at most `limit`.
pub fn check_count(what: &str, count: usize, limit: usize) -> Result<()> {
    if count > limit {
        return Err(Error::InvalidParameter(format!("{what} = {count} is over the limit of {limit}")));
    }
    Ok(())
}
