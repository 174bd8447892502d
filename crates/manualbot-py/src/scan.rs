//! Virtual scanning (`pointcloud::scan`): the private `_scan_*` layer under
//! `manualbot.perception.meshes`. Ray casting runs with the GIL released.

use numpy::{PyArray1, PyArray3, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pointcloud::scan::{self, Camera, DepthNoise, Quantization, ScanMesh};
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::errors::{ResultExt, invalid_input};

fn mesh_of(vertices: &PyReadonlyArray2<'_, f64>, faces: &PyReadonlyArray2<'_, i64>) -> PyResult<(Vec<[f64; 3]>, Vec<[u32; 3]>)> {
    if vertices.shape()[1] != 3 || faces.shape()[1] != 3 {
        return Err(invalid_input(format!("vertices and faces must have shape (N, 3), got {:?} and {:?}", vertices.shape(), faces.shape())));
    }
    let v = vertices.as_slice().map_err(|_| invalid_input("vertices must be C-contiguous"))?;
    let f = faces.as_slice().map_err(|_| invalid_input("faces must be C-contiguous"))?;
    let mut fs = Vec::with_capacity(f.len() / 3);
    for (i, c) in f.as_chunks::<3>().0.iter().enumerate() {
        let conv = |k: i64| u32::try_from(k).map_err(|_| invalid_input(format!("face {i} has vertex index {k} outside 0..2^32")));
        fs.push([conv(c[0])?, conv(c[1])?, conv(c[2])?]);
    }
    Ok((v.as_chunks::<3>().0.to_vec(), fs))
}

/// Renders a mesh from camera poses; returns `[(points (N,3) f32, pixels (N,) i64), ...]`.
#[pyfunction]
#[pyo3(signature = (vertices, faces, poses, camera, noise))]
fn _scan_virtual<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, i64>,
    poses: PyReadonlyArray3<'py, f64>,
    camera: (usize, usize, f64, f64, f64, f64, f64, f64),
    noise: Option<(f64, Option<(f64, f64)>, u64)>,
) -> PyResult<Bound<'py, PyList>> {
    crate::errors::guard(|| {
        let (v, f) = mesh_of(&vertices, &faces)?;
        let s = poses.shape();
        if s[1] != 4 || s[2] != 4 {
            return Err(invalid_input(format!("poses must have shape (P, 4, 4), got {s:?}")));
        }
        let flat = poses.as_slice().map_err(|_| invalid_input("poses must be C-contiguous"))?;
        let ps: Vec<[[f64; 4]; 4]> = flat.as_chunks::<16>().0.iter().map(|c| std::array::from_fn(|i| std::array::from_fn(|j| c[4 * i + j]))).collect();
        let (width, height, fx, fy, cx, cy, min_depth, max_depth) = camera;
        let cam = Camera { width, height, fx, fy, cx, cy, min_depth, max_depth };
        let dn = noise.map(|(sigma_coefficient, q, seed)| DepthNoise { sigma_coefficient, quantization: q.map(|(baseline, disparity_step)| Quantization { baseline, disparity_step }), seed });
        let views = py
            .detach(|| {
                let mesh = ScanMesh::new(&v, &f)?;
                scan::virtual_scan(&mesh, &ps, &cam, dn.as_ref())
            })
            .py_err()?;
        let out = PyList::empty(py);
        for view in views {
            let n = view.points.len();
            let pts = PyArray1::from_vec(py, view.points.into_flattened()).reshape([n, 3])?;
            let px = PyArray1::from_vec(py, view.pixels.into_iter().map(i64::from).collect());
            out.append((pts, px))?;
        }
        Ok(out)
    })
}

/// `n` poses `T_target_camera` on a sphere: `(n, 4, 4)` float64.
#[pyfunction]
fn _scan_viewpoints(py: Python<'_>, n: usize, radius: f64, center: [f64; 3], min_elevation: f64, max_elevation: f64) -> PyResult<Bound<'_, PyArray3<f64>>> {
    crate::errors::guard(|| {
        let poses = scan::sphere_viewpoints(n, radius, center, min_elevation, max_elevation).py_err()?;
        let flat: Vec<f64> = poses.iter().flatten().flatten().copied().collect();
        PyArray1::from_vec(py, flat).reshape([n, 4, 4])
    })
}

/// Registers the functions on `manualbot._core`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_scan_virtual, m)?)?;
    m.add_function(wrap_pyfunction!(_scan_viewpoints, m)?)?;
    Ok(())
}
