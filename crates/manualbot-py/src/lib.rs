//! `manualbot._core`: the PyO3 translation layer over manualbot's Rust crates.
//!
//! Only conversion lives here (numpy <-> Rust, errors -> `manualbot.errors`, the GIL released
//! around long calls); every algorithm is in a crate that knows nothing of Python.

use pyo3::prelude::*;

mod dmp;
mod errors;
mod ik;
mod pointcloud;
mod recognize;
mod scan;
mod scene;

/// The extension module; each file registers its own classes and functions.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    dmp::register(m)?;
    pointcloud::register(m)?;
    scan::register(m)?;
    recognize::register(m)?;
    ik::register(m)?;
    scene::register(m)?;
    Ok(())
}
