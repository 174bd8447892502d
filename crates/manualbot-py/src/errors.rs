//! Maps the crates' error enums to the exception classes of `manualbot.errors`.
//!
//! The classes are defined once, in Python. The Rust side names them by an enum, so a mapping
//! is checked by the compiler; [`init`] imports every class once when `manualbot._core` is
//! loaded and fails the import if one is missing or not a `ManualbotError`.

use pyo3::exceptions::{PyFileNotFoundError, PyImportError, PyOSError, PyPermissionError, PyRuntimeError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyList, PyType};

/// The `manualbot.errors` classes the bindings raise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorClass {
    InvalidInput,
    InvalidParameter,
    InvalidDemonstration,
    FileFormatError,
    NotFitted,
    Unreachable,
    InternalError,
}

impl ErrorClass {
    /// Every class, in the order of the table [`init`] fills.
    const ALL: [Self; 7] = [Self::InvalidInput, Self::InvalidParameter, Self::InvalidDemonstration, Self::FileFormatError, Self::NotFitted, Self::Unreachable, Self::InternalError];

    /// The class's name in `manualbot.errors`.
    fn name(self) -> &'static str {
        match self {
            Self::InvalidInput => "InvalidInput",
            Self::InvalidParameter => "InvalidParameter",
            Self::InvalidDemonstration => "InvalidDemonstration",
            Self::FileFormatError => "FileFormatError",
            Self::NotFitted => "NotFitted",
            Self::Unreachable => "Unreachable",
            Self::InternalError => "InternalError",
        }
    }
}

static CLASSES: PyOnceLock<Vec<Py<PyType>>> = PyOnceLock::new();

/// Imports every class of [`ErrorClass`] from `manualbot.errors` (once, at module init).
pub fn init(py: Python<'_>) -> PyResult<()> {
    CLASSES
        .get_or_try_init(py, || {
            let module = py.import("manualbot.errors")?;
            let base = module.getattr("ManualbotError")?;
            ErrorClass::ALL
                .iter()
                .map(|c| {
                    let class = module.getattr(c.name())?.cast_into::<PyType>().map_err(|_| PyImportError::new_err(format!("manualbot.errors.{} is not a class", c.name())))?;
                    if !class.is_subclass(&base)? {
                        return Err(PyImportError::new_err(format!("manualbot.errors.{} is not a ManualbotError", c.name())));
                    }
                    Ok(class.unbind())
                })
                .collect::<PyResult<Vec<_>>>()
        })
        .map(|_| ())
}

/// A `manualbot.errors` exception of `class` carrying `message`.
pub fn error(class: ErrorClass, message: impl Into<String>) -> PyErr {
    let message = message.into();
    Python::attach(|py| match CLASSES.get(py) {
        Some(classes) => PyErr::from_type(classes[class as usize].bind(py).clone(), message),
        // only before init has run, which a loaded module never is
        None => PyRuntimeError::new_err(message),
    })
}

/// Shorthand for an `InvalidInput` error raised while converting arguments.
pub fn invalid_input(message: impl Into<String>) -> PyErr {
    error(ErrorClass::InvalidInput, message)
}

/// Shorthand for an `InvalidParameter` error raised while converting arguments.
pub fn invalid_parameter(message: impl Into<String>) -> PyErr {
    error(ErrorClass::InvalidParameter, message)
}

/// Where a crate error goes in Python: a `manualbot.errors` class, or (for the operating
/// system's refusals) the built-in `OSError` family.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    Manualbot(ErrorClass),
    FileNotFound,
    PermissionDenied,
    Os,
}

/// Converts a crate error into the matching Python exception.
pub trait IntoPyErr: std::fmt::Display + Sized {
    /// Where this error goes.
    fn target(&self) -> Target;

    /// The Python exception for this error.
    fn into_py_err(self) -> PyErr {
        let message = self.to_string();
        match self.target() {
            Target::Manualbot(class) => error(class, message),
            Target::FileNotFound => PyFileNotFoundError::new_err(message),
            Target::PermissionDenied => PyPermissionError::new_err(message),
            Target::Os => PyOSError::new_err(message),
        }
    }
}

impl IntoPyErr for dmp_core::Error {
    fn target(&self) -> Target {
        use dmp_core::Error as E;
        Target::Manualbot(match self {
            E::InvalidParameter(_) => ErrorClass::InvalidParameter,
            E::InvalidDemonstration(_) => ErrorClass::InvalidDemonstration,
            E::InvalidInput(_) => ErrorClass::InvalidInput,
            E::NotFitted => ErrorClass::NotFitted,
            E::Numerical(_) => ErrorClass::InternalError,
        })
    }
}

impl IntoPyErr for pointcloud::Error {
    fn target(&self) -> Target {
        use pointcloud::Error as E;
        match self {
            E::InvalidParameter(_) => Target::Manualbot(ErrorClass::InvalidParameter),
            E::InvalidInput(_) => Target::Manualbot(ErrorClass::InvalidInput),
            E::FileFormat { .. } => Target::Manualbot(ErrorClass::FileFormatError),
            E::Io { source, .. } => match source.kind() {
                std::io::ErrorKind::NotFound => Target::FileNotFound,
                std::io::ErrorKind::PermissionDenied => Target::PermissionDenied,
                _ => Target::Os,
            },
        }
    }
}

impl IntoPyErr for ik::Error {
    fn target(&self) -> Target {
        use ik::Error as E;
        Target::Manualbot(match self {
            E::InvalidParameter(_) | E::NotApplicable(_) => ErrorClass::InvalidParameter,
            E::InvalidInput(_) => ErrorClass::InvalidInput,
            E::Unreachable(_) => ErrorClass::Unreachable,
            E::UrdfFormat(_) => ErrorClass::FileFormatError,
        })
    }
}

/// One value of every variant of the crates' error enums, named `crate::Variant`. The matches
/// have no wildcard: a new variant does not compile until it is listed here (and so tested).
fn every_variant() -> Vec<(String, Target)> {
    let s = String::new;
    let dmp = [dmp_core::Error::InvalidParameter(s()), dmp_core::Error::InvalidDemonstration(s()), dmp_core::Error::InvalidInput(s()), dmp_core::Error::NotFitted, dmp_core::Error::Numerical(s())];
    let io = |kind| pointcloud::Error::Io { path: s(), source: std::io::Error::from(kind) };
    let pc = [
        pointcloud::Error::InvalidParameter(s()),
        pointcloud::Error::InvalidInput(s()),
        pointcloud::Error::FileFormat { path: s(), location: s(), message: s() },
        io(std::io::ErrorKind::NotFound),
        io(std::io::ErrorKind::PermissionDenied),
        io(std::io::ErrorKind::Other),
    ];
    let ik = [ik::Error::InvalidParameter(s()), ik::Error::NotApplicable(s()), ik::Error::InvalidInput(s()), ik::Error::Unreachable(s()), ik::Error::UrdfFormat(s())];
    let mut out = Vec::new();
    for e in &dmp {
        let name = match e {
            dmp_core::Error::InvalidParameter(_) => "InvalidParameter",
            dmp_core::Error::InvalidDemonstration(_) => "InvalidDemonstration",
            dmp_core::Error::InvalidInput(_) => "InvalidInput",
            dmp_core::Error::NotFitted => "NotFitted",
            dmp_core::Error::Numerical(_) => "Numerical",
        };
        out.push((format!("dmp_core::{name}"), e.target()));
    }
    for e in &pc {
        let name = match e {
            pointcloud::Error::InvalidParameter(_) => "InvalidParameter".to_string(),
            pointcloud::Error::InvalidInput(_) => "InvalidInput".to_string(),
            pointcloud::Error::FileFormat { .. } => "FileFormat".to_string(),
            pointcloud::Error::Io { source, .. } => format!("Io({:?})", source.kind()),
        };
        out.push((format!("pointcloud::{name}"), e.target()));
    }
    for e in &ik {
        let name = match e {
            ik::Error::InvalidParameter(_) => "InvalidParameter",
            ik::Error::NotApplicable(_) => "NotApplicable",
            ik::Error::InvalidInput(_) => "InvalidInput",
            ik::Error::Unreachable(_) => "Unreachable",
            ik::Error::UrdfFormat(_) => "UrdfFormat",
        };
        out.push((format!("ik::{name}"), e.target()));
    }
    out
}

/// `[(variant, exception class), ...]` for every variant of the crates' error enums (the test
/// that each lands on a `manualbot.errors` class, or `OSError` for the operating system's).
#[pyfunction]
pub fn _error_classes(py: Python<'_>) -> PyResult<Bound<'_, PyList>> {
    let list = PyList::empty(py);
    for (variant, target) in every_variant() {
        let class = match target {
            Target::Manualbot(c) => CLASSES.get(py).map(|t| t[c as usize].bind(py).clone()).ok_or_else(|| PyRuntimeError::new_err("manualbot.errors is not loaded"))?,
            Target::FileNotFound => py.get_type::<PyFileNotFoundError>(),
            Target::PermissionDenied => py.get_type::<PyPermissionError>(),
            Target::Os => py.get_type::<PyOSError>(),
        };
        list.append((variant, class))?;
    }
    Ok(list)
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
            Err(error(ErrorClass::InternalError, format!("internal error (please report it): {what}")))
        }
    }
}
