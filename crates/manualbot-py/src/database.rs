//! Building an object database (`pointcloud::describe`): views described as the frame pipeline
//! describes clusters, and an object's surface model; `_db_scan_object` scans a mesh and
//! describes all its views in one call per object. Long calls run with the GIL released.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2};
use pointcloud::Point;
use pointcloud::describe::{self, DescriptorParams, ViewDescription};
use pyo3::prelude::*;

use crate::convert::{points_array, points_of};
use crate::errors::ResultExt;
use crate::scan::{ScanArgs, scan_mesh};

/// `(points, normals, centroid, vfh, crh)` of one view.
type ViewTuple<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>, Vec<f64>, Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>);

/// Describes one view (camera frame, metres); with `normals` the points are taken as voxelized.
#[pyfunction]
#[pyo3(signature = (points, normals, voxel_size, normal_radius, vfh_size_component))]
fn _db_describe_view<'py>(py: Python<'py>, points: PyReadonlyArray2<'py, f32>, normals: Option<PyReadonlyArray2<'py, f32>>, voxel_size: f64, normal_radius: f64, vfh_size_component: bool) -> PyResult<ViewTuple<'py>> {
    crate::errors::guard(|| {
        let p = points_of("points", &points)?;
        let n = normals.as_ref().map(|n| points_of("normals", n)).transpose()?;
        let params = DescriptorParams { voxel_size, normal_radius, vfh_size_component };
        let d: ViewDescription = py.detach(|| describe::describe_view(p, n, &params)).py_err()?;
        Ok((points_array(py, d.points)?, points_array(py, d.normals)?, d.centroid.to_vec(), PyArray1::from_vec(py, d.vfh.to_vec()), PyArray1::from_vec(py, d.crh.to_vec())))
    })
}

/// `(points, normals)` of a surface model.
type ModelTuple<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>);

/// The surface model of an object from its views' points in the object frame.
#[pyfunction]
fn _db_surface_model<'py>(py: Python<'py>, points: PyReadonlyArray2<'py, f32>, model_voxel: f64) -> PyResult<ModelTuple<'py>> {
    crate::errors::guard(|| {
        let p = points_of("points", &points)?;
        let (mp, mn) = py.detach(|| describe::surface_model(p, model_voxel)).py_err()?;
        Ok((points_array(py, mp)?, points_array(py, mn)?))
    })
}

/// `(kept view indices, vfh (K, 308), crh (K, 90), centroids (K, 3), surface points (object
/// frame) of the kept views, model points, model normals)`.
type ObjectTuple<'py> = (Vec<usize>, Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>);

fn rows<'py, T: numpy::Element, const N: usize>(py: Python<'py>, rows: Vec<[T; N]>) -> PyResult<Bound<'py, PyArray2<T>>> {
    let n = rows.len();
    PyArray1::from_vec(py, rows.into_flattened()).reshape([n, N])
}

/// Scans a mesh from `poses` (`T_mesh_camera`, as `_scan_virtual`), describes every view that
/// sees it and builds the surface model from those views and `prior` (points of earlier views
/// of the same object, object frame), in one call.
#[pyfunction]
#[pyo3(signature = (scan, voxel_size, normal_radius, vfh_size_component, model_voxel, prior=None))]
fn _db_scan_object<'py>(
    py: Python<'py>,
    scan: ScanArgs<'py>,
    voxel_size: f64,
    normal_radius: f64,
    vfh_size_component: bool,
    model_voxel: f64,
    prior: Option<PyReadonlyArray2<'py, f32>>,
) -> PyResult<ObjectTuple<'py>> {
    crate::errors::guard(|| {
        let (scans, ps) = scan_mesh(py, &scan)?;
        let prior = prior.as_ref().map(|p| points_of("prior", p)).transpose()?.unwrap_or(&[]);
        let params = DescriptorParams { voxel_size, normal_radius, vfh_size_component };
        let (views, model) = py
            .detach(|| -> pointcloud::Result<_> {
                let points: Vec<&[Point]> = scans.iter().map(|s| &s.points[..]).collect();
                let views = describe::describe_views(&points, &ps, &params, true)?;
                if views.kept.is_empty() {
                    return Ok((views, (Vec::new(), Vec::new())));
                }
                let all: Vec<Point> = prior.iter().chain(&views.surface).copied().collect();
                let model = describe::surface_model(&all, model_voxel)?;
                Ok((views, model))
            })
            .py_err()?;
        let vfh = rows(py, views.views.iter().map(|v| v.vfh).collect())?;
        let crh = rows(py, views.views.iter().map(|v| v.crh).collect())?;
        let centroids = rows(py, views.views.iter().map(|v| v.centroid).collect())?;
        Ok((views.kept, vfh, crh, centroids, points_array(py, views.surface)?, points_array(py, model.0)?, points_array(py, model.1)?))
    })
}

/// Registers the functions on `manualbot._core`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_db_describe_view, m)?)?;
    m.add_function(wrap_pyfunction!(_db_surface_model, m)?)?;
    m.add_function(wrap_pyfunction!(_db_scan_object, m)?)?;
    Ok(())
}
