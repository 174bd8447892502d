//! numpy <-> Rust conversions shared by every binding: points borrowed without copying, results
//! handed to numpy without copying, and read-only arrays for the frozen value classes.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pointcloud::Point;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::invalid_input;

/// A C-contiguous `(N, 3)` float32 array as points, borrowed.
pub fn points_of<'a>(name: &str, a: &'a PyReadonlyArray2<'_, f32>) -> PyResult<&'a [Point]> {
    rows_of(name, a, 3).map(|s| s.as_chunks::<3>().0)
}

/// The rows of a C-contiguous `(N, cols)` array, flat.
pub fn rows_of<'a, T: numpy::Element>(name: &str, a: &'a PyReadonlyArray2<'_, T>, cols: usize) -> PyResult<&'a [T]> {
    if a.shape()[1] != cols {
        return Err(invalid_input(format!("{name} must have shape (N, {cols}), got ({}, {})", a.shape()[0], a.shape()[1])));
    }
    a.as_slice().map_err(|_| invalid_input(format!("{name} must be C-contiguous")))
}

/// A C-contiguous `(N, 4, 4)` float64 array as row-major transforms.
pub fn transforms_of(name: &str, a: &PyReadonlyArray3<'_, f64>) -> PyResult<Vec<[[f64; 4]; 4]>> {
    let s = a.shape();
    if s[1] != 4 || s[2] != 4 {
        return Err(invalid_input(format!("{name} must have shape (N, 4, 4), got {s:?}")));
    }
    let flat = a.as_slice().map_err(|_| invalid_input(format!("{name} must be C-contiguous")))?;
    Ok(flat.as_chunks::<16>().0.iter().map(|c| std::array::from_fn(|i| std::array::from_fn(|j| c[4 * i + j]))).collect())
}

/// Points as a new `(N, 3)` float32 array owning the Rust buffer.
pub fn points_array<'py>(py: Python<'py>, v: Vec<Point>) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let n = v.len();
    PyArray1::from_vec(py, v.into_flattened()).reshape([n, 3])
}

/// Indices as a new int64 array.
pub fn index_array(py: Python<'_>, v: Vec<u32>) -> Bound<'_, PyArray1<i64>> {
    PyArray1::from_vec(py, v.into_iter().map(i64::from).collect())
}

/// A row-major 4x4 transform as a new `(4, 4)` float64 array.
pub fn transform_array<'py>(py: Python<'py>, t: &[[f64; 4]; 4]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    PyArray1::from_vec(py, t.iter().flatten().copied().collect()).reshape([4, 4])
}

/// `a` marked read-only (the arrays of a frozen value are views nobody may write through).
pub fn read_only<'py, A>(a: Bound<'py, A>) -> PyResult<Py<A>> {
    let py = a.py();
    let kw = PyDict::new(py);
    kw.set_item("write", false)?;
    a.as_any().call_method("setflags", (), Some(&kw))?;
    Ok(a.unbind())
}
