//! Maps the crates' error enums to the exception classes of `manualbot.errors`.
//!
//! The classes are defined once, in Python; here we only pick one by name and raise it, so a
//! Python user sees the same hierarchy whichever crate failed.

use pyo3::prelude::*;
use pyo3::types::PyAnyMethods;

/// Builds a `manualbot.errors.<class_name>` exception carrying `message`.
pub fn manualbot_error(class_name: &str, message: impl Into<String>) -> PyErr {
    let message = message.into();
    Python::attach(|py| {
        let class = py
            .import("manualbot.errors")
            .and_then(|module| module.getattr(class_name));
        match class {
            Ok(class) => match class.call1((message.clone(),)) {
                Ok(instance) => PyErr::from_value(instance),
                Err(err) => err,
            },
            // The Python package is missing (the module was imported on its own): still raise
            // something that names the problem.
            Err(_) => pyo3::exceptions::PyValueError::new_err(message),
        }
    })
}

/// Shorthand for an `InvalidInput` error raised while converting arguments.
pub fn invalid_input(message: impl Into<String>) -> PyErr {
    manualbot_error("InvalidInput", message)
}

/// Converts a crate error into the matching Python exception.
pub trait IntoPyErr {
    /// The Python exception for this error.
    fn into_py_err(self) -> PyErr;
}

impl IntoPyErr for dmp_core::Error {
    fn into_py_err(self) -> PyErr {
        use dmp_core::Error as E;
        let class = match &self {
            E::InvalidParameter(_) => "InvalidParameter",
            E::InvalidDemonstration(_) => "InvalidDemonstration",
            E::InvalidInput(_) => "InvalidInput",
            E::NotFitted => "NotFitted",
            E::Numerical(_) => "InternalError",
        };
        manualbot_error(class, self.to_string())
    }
}

impl IntoPyErr for pointcloud::Error {
    fn into_py_err(self) -> PyErr {
        use pointcloud::Error as E;
        let class = match &self {
            E::InvalidParameter(_) => "InvalidParameter",
            E::InvalidInput(_) => "InvalidInput",
            E::FileFormat { .. } => "FileFormatError",
            E::Io { source, .. } => {
                let msg = self.to_string();
                return match source.kind() {
                    std::io::ErrorKind::NotFound => pyo3::exceptions::PyFileNotFoundError::new_err(msg),
                    std::io::ErrorKind::PermissionDenied => pyo3::exceptions::PyPermissionError::new_err(msg),
                    _ => pyo3::exceptions::PyOSError::new_err(msg),
                };
            }
        };
        manualbot_error(class, self.to_string())
    }
}

impl IntoPyErr for ik::Error {
    fn into_py_err(self) -> PyErr {
        use ik::Error as E;
        let class = match &self {
            E::InvalidParameter(_) | E::NotApplicable(_) => "InvalidParameter",
            E::InvalidInput(_) => "InvalidInput",
            E::Unreachable(_) => "Unreachable",
            E::UrdfFormat(_) => "FileFormatError",
        };
        manualbot_error(class, self.to_string())
    }
}

/// `?`-friendly conversion: `result.py_err()?`.
pub trait ResultExt<T> {
    /// Converts the error side into a Python exception.
    fn py_err(self) -> PyResult<T>;
}

impl<T, E: IntoPyErr> ResultExt<T> for Result<T, E> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(IntoPyErr::into_py_err)
    }
}

/// Runs a binding's body and turns a panic (a bug: the crates return errors for bad input) into
/// `manualbot.errors.InternalError` carrying the panic message, so no panic crosses into Python
/// as pyo3's `PanicException` (a `BaseException` that `except Exception` misses).
pub fn guard<T>(body: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(body)) {
        Ok(result) => result,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic without a message".to_string());
            Err(manualbot_error("InternalError", format!("internal error (please report it): {what}")))
        }
    }
}
