//! Hooks only the Python tests call, compiled with the `test-hooks` feature (`./dev.sh test`
//! builds with it; the product build does not, so no shipped module can panic on request).

use pyo3::prelude::*;

use crate::errors;

/// Registers the hooks in `_core`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_test_panic, m)?)?;
    Ok(())
}

/// Panics with `message` inside the guard every binding runs in (tests check that a panic
/// reaches Python as `manualbot.errors.InternalError`, not as an abort or `PanicException`).
#[pyfunction]
fn _test_panic(py: Python<'_>, message: &str) -> PyResult<()> {
    errors::guard(|| py.detach(|| panic!("{message}")))
}
