//! Virtual scanning (`pointcloud::scan`): the private `_scan_*` layer under
//! `manualbot.perception.meshes`. Ray casting runs with the GIL released.

use numpy::{PyArray1, PyArray3, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pointcloud::scan::{self, Camera, DepthNoise, Quantization, ScanMesh};
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::convert::{index_array, points_array, transforms_of};
use crate::errors::{ResultExt, invalid_input};

pub fn mesh_of(vertices: &PyReadonlyArray2<'_, f64>, faces: &PyReadonlyArray2<'_, i64>) -> PyResult<(Vec<[f64; 3]>, Vec<[u32; 3]>)> {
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

/// `(width, height, fx, fy, cx, cy, min_depth, max_depth)`, pixels and metres.
pub type CameraTuple = (usize, usize, f64, f64, f64, f64, f64, f64);
/// `(sigma_coefficient, (baseline, disparity_step) or None, seed)`.
pub type NoiseTuple = (f64, Option<(f64, f64)>, u64);

/// A mesh and how to scan it, as `manualbot.perception.meshes.scan_arguments` passes them:
/// `(vertices, faces, poses T_mesh_camera (P, 4, 4), camera, noise)`.
#[derive(FromPyObject)]
pub struct ScanArgs<'py>(PyReadonlyArray2<'py, f64>, PyReadonlyArray2<'py, i64>, PyReadonlyArray3<'py, f64>, CameraTuple, Option<NoiseTuple>);

/// Renders the mesh from the poses with the GIL released; also returns the poses.
pub fn scan_mesh(py: Python<'_>, args: &ScanArgs<'_>) -> PyResult<(Vec<scan::View>, Vec<[[f64; 4]; 4]>)> {
    let ScanArgs(vertices, faces, poses, camera, noise) = args;
    let (camera, noise) = (*camera, *noise);
    let poses = transforms_of("poses", poses)?;
    let (v, f) = mesh_of(vertices, faces)?;
    let (width, height, fx, fy, cx, cy, min_depth, max_depth) = camera;
    let cam = Camera { width, height, fx, fy, cx, cy, min_depth, max_depth };
    let dn = noise.map(|(sigma_coefficient, q, seed)| DepthNoise { sigma_coefficient, quantization: q.map(|(baseline, disparity_step)| Quantization { baseline, disparity_step }), seed });
    let views = py
        .detach(|| {
            let mesh = ScanMesh::new(&v, &f)?;
            scan::virtual_scan(&mesh, &poses, &cam, dn.as_ref())
        })
        .py_err()?;
    Ok((views, poses))
}

/// Renders a mesh from camera poses; returns `[(points (N,3) f32, pixels (N,) i64), ...]`.
#[pyfunction]
fn _scan_virtual<'py>(py: Python<'py>, scan: ScanArgs<'py>) -> PyResult<Bound<'py, PyList>> {
    crate::errors::guard(|| {
        let (views, _) = scan_mesh(py, &scan)?;
        let out = PyList::empty(py);
        for view in views {
            out.append((points_array(py, view.points)?, index_array(py, view.pixels)))?;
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
