//! `manualbot._core`: the PyO3 translation layer over manualbot's Rust crates.
//!
//! Only conversion lives here (numpy <-> Rust, errors -> `manualbot.errors`, the GIL released
//! around long calls); every algorithm is in a crate that knows nothing of Python.

use pyo3::prelude::*;

mod convert;
mod database;
mod dmp;
mod errors;
mod frame;
mod ik;
mod pointcloud;
mod recognize;
mod render;
mod scan;
#[cfg(feature = "test-hooks")]
mod test_hooks;

/// The extension module; each file registers its own classes and functions.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::init(m.py())?;
    dmp::register(m)?;
    pointcloud::register(m)?;
    scan::register(m)?;
    render::register(m)?;
    recognize::register(m)?;
    ik::register(m)?;
    frame::register(m)?;
    database::register(m)?;
    m.add_function(wrap_pyfunction!(limits, m)?)?;
    m.add_function(wrap_pyfunction!(errors::_error_classes, m)?)?;
    // Whether the test-only hooks (`test_hooks.rs`) are compiled in: tests skip or fail on it.
    m.add("_TEST_HOOKS", cfg!(feature = "test-hooks"))?;
    #[cfg(feature = "test-hooks")]
    test_hooks::register(m)?;
    Ok(())
}

/// The crates' size limits by name (`manualbot.limits` documents the same numbers; a test
/// checks they agree).
#[pyfunction]
fn limits() -> std::collections::HashMap<&'static str, f64> {
    use ::pointcloud::limits as pc;
    [
        ("MAX_DMP_DIMS", dmp_core::limits::MAX_DIMS as f64),
        ("MAX_BASIS", dmp_core::limits::MAX_BASIS as f64),
        ("MAX_ROLLOUT_VALUES", dmp_core::limits::MAX_ROLLOUT_VALUES as f64),
        ("MAX_OBSTACLES", dmp_core::limits::MAX_OBSTACLES as f64),
        ("MAX_NEIGHBOURS", pc::MAX_NEIGHBOURS as f64),
        ("MAX_RANSAC_ITERATIONS", pc::MAX_RANSAC_ITERATIONS as f64),
        ("MAX_ICP_ITERATIONS", pc::MAX_ICP_ITERATIONS as f64),
        ("MAX_VIEWS", pc::MAX_VIEWS as f64),
        ("MAX_SCAN_RAYS", pc::MAX_SCAN_RAYS as f64),
        ("MAX_HYPOTHESES", pc::MAX_HYPOTHESES as f64),
        ("MAX_RECOGNITION_POINTS", pc::MAX_RECOGNITION_POINTS as f64),
        ("MAX_RECOGNITION_ITERATIONS", pc::MAX_RECOGNITION_ITERATIONS as f64),
        ("MAX_CLOUD_FILE_BYTES", pc::MAX_CLOUD_FILE_BYTES as f64),
        ("MAX_DECODED_BYTES", pc::MAX_DECODED_BYTES as f64),
        ("MAX_URDF_BYTES", ::ik::limits::MAX_URDF_BYTES as f64),
        ("MAX_URDF_DEPTH", ::ik::limits::MAX_URDF_DEPTH as f64),
    ]
    .into_iter()
    .collect()
}
