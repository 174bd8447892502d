//! Functions over `pointcloud` (the private `_pc_*` layer under `manualbot.perception`).
//!
//! Points cross as C-contiguous `(N, 3)` float32 arrays borrowed without copying; results are
//! returned as new numpy arrays that take ownership of the Rust buffers. Every long call runs
//! with the GIL released.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pointcloud::{PointCloud, cluster, crh, depth, icp, io_obj, io_pcd, io_ply, normals, ransac, vfh, voxel};
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::convert::{index_array, points_array, points_of, read_only, transform_array};
use crate::errors::{ResultExt, invalid_input};

/// A point-cloud file's contents as `manualbot.perception.read_pcd` / `read_ply` get them; the
/// arrays are fresh (nobody else holds them), handed on to the Python `PointCloud`.
#[pyclass(module = "manualbot._core", name = "CloudFile", frozen)]
struct PyCloudFile {
    /// `(N, 3)` float32 positions, metres (NaN rows kept in an organized cloud).
    #[pyo3(get)]
    points: Py<PyArray2<f32>>,
    /// `(N,)` uint32 packed `0xAARRGGBB` colours.
    #[pyo3(get)]
    rgba: Option<Py<PyArray1<u32>>>,
    /// `(N, 3)` float32 unit normals.
    #[pyo3(get)]
    normals: Option<Py<PyArray2<f32>>>,
    /// `(N,)` float32 surface curvature.
    #[pyo3(get)]
    curvature: Option<Py<PyArray1<f32>>>,
    /// `(N,)` uint32 labels.
    #[pyo3(get)]
    labels: Option<Py<PyArray1<u32>>>,
    /// Organized width (N for an unorganized cloud).
    #[pyo3(get)]
    width: usize,
    /// Organized height (1 for an unorganized cloud).
    #[pyo3(get)]
    height: usize,
    /// Sensor pose `tx ty tz qw qx qy qz` (metres, unit quaternion).
    #[pyo3(get)]
    viewpoint: [f64; 7],
}

impl PyCloudFile {
    fn new(py: Python<'_>, c: PointCloud) -> PyResult<Self> {
        Ok(Self {
            points: points_array(py, c.points)?.unbind(),
            rgba: c.rgba.map(|v| PyArray1::from_vec(py, v).unbind()),
            normals: c.normals.map(|v| points_array(py, v).map(Bound::unbind)).transpose()?,
            curvature: c.curvature.map(|v| PyArray1::from_vec(py, v).unbind()),
            labels: c.labels.map(|v| PyArray1::from_vec(py, v).unbind()),
            width: c.width,
            height: c.height,
            viewpoint: c.viewpoint,
        })
    }
}

#[pyfunction]
fn _pc_read(py: Python<'_>, path: std::path::PathBuf, ply: bool) -> PyResult<PyCloudFile> {
    crate::errors::guard(|| {
        let c = py.detach(|| if ply { io_ply::read_ply(&path) } else { io_pcd::read_pcd(&path) }).py_err()?;
        PyCloudFile::new(py, c)
    })
}

#[pyfunction]
#[pyo3(signature = (path, points, rgba, normals, curvature, labels, width, height, viewpoint, data, ply))]
#[allow(clippy::too_many_arguments)]
fn _pc_write(
    py: Python<'_>,
    path: std::path::PathBuf,
    points: PyReadonlyArray2<'_, f32>,
    rgba: Option<PyReadonlyArray1<'_, u32>>,
    normals: Option<PyReadonlyArray2<'_, f32>>,
    curvature: Option<PyReadonlyArray1<'_, f32>>,
    labels: Option<PyReadonlyArray1<'_, u32>>,
    width: usize,
    height: usize,
    viewpoint: [f64; 7],
    data: &str,
    ply: bool,
) -> PyResult<()> {
    crate::errors::guard(|| {
        let vec1 = |a: &Option<PyReadonlyArray1<'_, u32>>| a.as_ref().map(|a| a.as_array().to_vec());
        let cloud = PointCloud {
            points: points_of("points", &points)?.to_vec(),
            rgba: vec1(&rgba),
            normals: match &normals { Some(n) => Some(points_of("normals", n)?.to_vec()), None => None },
            curvature: curvature.as_ref().map(|a| a.as_array().to_vec()),
            labels: vec1(&labels),
            width,
            height,
            viewpoint,
        };
        if ply {
            let f = data.parse::<io_ply::PlyFormat>().py_err()?;
            py.detach(|| io_ply::write_ply(&path, &cloud, f)).py_err()
        } else {
            let f = data.parse::<io_pcd::PcdData>().py_err()?;
            py.detach(|| io_pcd::write_pcd(&path, &cloud, f)).py_err()
        }
    })
}

#[pyfunction]
fn _pc_from_depth<'py>(py: Python<'py>, depth: PyReadonlyArray2<'py, f32>, fx: f64, fy: f64, cx: f64, cy: f64, depth_scale: f64) -> PyResult<Bound<'py, PyArray2<f32>>> {
    crate::errors::guard(|| {
        let shape = depth.shape();
        let (h, w) = (shape[0], shape[1]);
        let s = depth.as_slice().map_err(|_| invalid_input("depth must be C-contiguous"))?;
        let k = depth::Intrinsics { fx, fy, cx, cy };
        let c = py.detach(|| depth::from_depth(s, w, h, &k, depth_scale)).py_err()?;
        points_array(py, c.points)
    })
}

#[pyfunction]
fn _pc_voxel<'py>(py: Python<'py>, points: PyReadonlyArray2<'py, f32>, voxel_size: f64, return_inverse: bool) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<i64>>)> {
    crate::errors::guard(|| {
        let p = points_of("points", &points)?;
        let r = if return_inverse {
            py.detach(|| voxel::voxel_down_sample_with_map(p, voxel_size)).py_err()?
        } else {
            voxel::VoxelResult { points: py.detach(|| voxel::voxel_down_sample(p, voxel_size)).py_err()?, point_to_voxel: Vec::new() }
        };
        let inv: Vec<i64> = r.point_to_voxel.iter().map(|&v| if v == u32::MAX { -1 } else { i64::from(v) }).collect();
        Ok((points_array(py, r.points)?, PyArray1::from_vec(py, inv)))
    })
}

#[pyfunction]
fn _pc_segment_plane<'py>(py: Python<'py>, points: PyReadonlyArray2<'py, f32>, distance_threshold: f64, max_iterations: usize, probability: f64, seed: u64, refine: bool) -> PyResult<(Option<[f64; 4]>, Bound<'py, PyArray1<i64>>)> {
    crate::errors::guard(|| {
        let p = points_of("points", &points)?;
        let params = ransac::PlaneParams { distance_threshold, max_iterations, probability, seed, refine };
        let r = py.detach(|| ransac::segment_plane(p, &params)).py_err()?;
        Ok(match r {
            Some(pl) => (Some(pl.coefficients), index_array(py, pl.inliers)),
            None => (None, index_array(py, Vec::new())),
        })
    })
}

#[pyfunction]
fn _pc_clusters<'py>(py: Python<'py>, points: PyReadonlyArray2<'py, f32>, tolerance: f64, min_size: usize, max_size: usize) -> PyResult<Bound<'py, PyList>> {
    crate::errors::guard(|| {
        let p = points_of("points", &points)?;
        let params = cluster::ClusterParams { tolerance, min_size, max_size };
        let r = py.detach(|| cluster::euclidean_clusters(p, &params)).py_err()?;
        PyList::new(py, r.into_iter().map(|c| index_array(py, c)))
    })
}

#[pyfunction]
#[pyo3(signature = (points, radius, k, viewpoint, parallel, surface=None))]
fn _pc_normals<'py>(py: Python<'py>, points: PyReadonlyArray2<'py, f32>, radius: Option<f64>, k: Option<usize>, viewpoint: [f32; 3], parallel: bool, surface: Option<PyReadonlyArray2<'py, f32>>) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>)> {
    crate::errors::guard(|| {
        let p = points_of("points", &points)?;
        let s = match &surface { Some(s) => points_of("surface", s)?, None => p };
        let nb = match (radius, k) {
            (Some(r), None) => normals::Neighbourhood::Radius(r),
            (None, Some(k)) => normals::Neighbourhood::Knn(k),
            (Some(r), Some(k)) => normals::Neighbourhood::Hybrid(r, k),
            (None, None) => return Err(crate::errors::invalid_parameter("give radius, k, or both")),
        };
        let (n, c) = py.detach(|| normals::estimate_normals(p, s, nb, viewpoint, parallel)).py_err()?;
        Ok((points_array(py, n)?, PyArray1::from_vec(py, c)))
    })
}

#[pyfunction]
fn _pc_vfh<'py>(py: Python<'py>, points: PyReadonlyArray2<'py, f32>, normals: PyReadonlyArray2<'py, f32>, size_component: bool, viewpoint: [f32; 3]) -> PyResult<Bound<'py, PyArray1<f32>>> {
    crate::errors::guard(|| {
        let p = points_of("points", &points)?;
        let n = points_of("normals", &normals)?;
        let h = py.detach(|| vfh::vfh(p, n, &vfh::VfhParams { size_component, viewpoint })).py_err()?;
        Ok(PyArray1::from_vec(py, h.to_vec()))
    })
}

#[pyfunction]
fn _pc_crh<'py>(py: Python<'py>, points: PyReadonlyArray2<'py, f32>, normals: PyReadonlyArray2<'py, f32>, centroid: Option<[f64; 3]>) -> PyResult<Bound<'py, PyArray1<f32>>> {
    crate::errors::guard(|| {
        let p = points_of("points", &points)?;
        let n = points_of("normals", &normals)?;
        let h = py.detach(|| crh::crh(p, n, centroid)).py_err()?;
        Ok(PyArray1::from_vec(py, h.to_vec()))
    })
}

/// The ICP settings both entry points take from Python: `(init or None,
/// max_correspondence_distance, method, max_iterations, transformation_epsilon, relative_rmse)`.
#[derive(FromPyObject)]
struct IcpSettings(Option<[[f64; 4]; 4]>, f64, String, usize, f64, f64);

impl IcpSettings {
    fn params(&self) -> PyResult<(Option<[[f64; 4]; 4]>, icp::IcpParams)> {
        let Self(init, max_correspondence_distance, method, max_iterations, transformation_epsilon, relative_rmse) = self;
        let method = method.parse::<icp::IcpMethod>().py_err()?;
        Ok((*init, icp::IcpParams { max_correspondence_distance: *max_correspondence_distance, method, max_iterations: *max_iterations, transformation_epsilon: *transformation_epsilon, relative_rmse: *relative_rmse }))
    }
}

#[pyfunction]
fn _pc_icp<'py>(py: Python<'py>, source: PyReadonlyArray2<'py, f32>, target: PyReadonlyArray2<'py, f32>, target_normals: Option<PyReadonlyArray2<'py, f32>>, settings: IcpSettings) -> PyResult<PyIcpResult> {
    crate::errors::guard(|| {
        let s = points_of("source", &source)?;
        let t = points_of("target", &target)?;
        let tn = match &target_normals { Some(n) => Some(points_of("target_normals", n)?), None => None };
        let (init, params) = settings.params()?;
        let r = py.detach(|| icp::icp(s, t, tn, init, &params)).py_err()?;
        PyIcpResult::new(py, &r)
    })
}

/// Outcome of an ICP run (`manualbot.perception.IcpResult`): a frozen value, its transform a
/// read-only array.
#[pyclass(module = "manualbot._core", name = "IcpResult", frozen)]
struct PyIcpResult {
    /// `(4, 4)` float64 `T_target_source` (maps source points onto the target), metres.
    #[pyo3(get)]
    transform: Py<PyArray2<f64>>,
    /// Fraction of source points with a correspondence at the end.
    #[pyo3(get)]
    fitness: f64,
    /// RMSE of those correspondences, metres.
    #[pyo3(get)]
    inlier_rmse: f64,
    /// Iterations run (both phases of a subsampled start).
    #[pyo3(get)]
    iterations: usize,
    /// A convergence criterion was met before `max_iterations`.
    #[pyo3(get)]
    converged: bool,
}

impl PyIcpResult {
    fn new(py: Python<'_>, r: &icp::IcpResult) -> PyResult<Self> {
        Ok(Self {
            transform: read_only(transform_array(py, &r.transform)?)?,
            fitness: r.fitness,
            inlier_rmse: r.inlier_rmse,
            iterations: r.iterations,
            converged: r.converged,
        })
    }
}

#[pymethods]
impl PyIcpResult {
    fn __repr__(&self) -> String {
        format!("IcpResult(fitness={:?}, inlier_rmse={:?}, iterations={}, converged={})", self.fitness, self.inlier_rmse, self.iterations, if self.converged { "True" } else { "False" })
    }
}

/// A registration target (points, normals, kd-tree) prepared once for many ICP calls.
#[pyclass(module = "manualbot._core", name = "IcpTarget", frozen)]
struct PyIcpTarget {
    inner: icp::IcpTarget,
}

#[pymethods]
impl PyIcpTarget {
    #[new]
    #[pyo3(signature = (points, normals=None, with_normals=true))]
    fn new(py: Python<'_>, points: PyReadonlyArray2<'_, f32>, normals: Option<PyReadonlyArray2<'_, f32>>, with_normals: bool) -> PyResult<Self> {
        crate::errors::guard(|| {
            let p = points_of("points", &points)?;
            let n = match &normals { Some(n) => Some(points_of("normals", n)?), None => None };
            let inner = py.detach(|| icp::IcpTarget::new(p, n, with_normals)).py_err()?;
            Ok(Self { inner })
        })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    #[getter]
    fn has_normals(&self) -> bool {
        self.inner.has_normals()
    }
}

#[pyfunction]
fn _pc_icp_prepared<'py>(py: Python<'py>, source: PyReadonlyArray2<'py, f32>, target: PyRef<'py, PyIcpTarget>, settings: IcpSettings) -> PyResult<PyIcpResult> {
    crate::errors::guard(|| {
        let s = points_of("source", &source)?;
        let (init, params) = settings.params()?;
        let prepared = &target.inner;
        let r = py.detach(|| icp::icp_prepared(s, prepared, init, &params)).py_err()?;
        PyIcpResult::new(py, &r)
    })
}

/// A PLY or OBJ mesh (`obj`) from the file's bytes: `(vertices (V, 3) float64, faces (F, 3)
/// int64)`, polygons fan-triangulated (`pointcloud::io_ply::parse_ply_mesh`,
/// `pointcloud::io_obj::parse_obj_mesh`); `name` names the file in errors.
#[pyfunction]
fn _pc_parse_mesh<'py>(py: Python<'py>, data: &[u8], name: &str, obj: bool) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<i64>>)> {
    crate::errors::guard(|| {
        let parsed = if obj {
            let text = String::from_utf8_lossy(data);
            py.detach(|| io_obj::parse_obj_mesh(&text, name))
        } else {
            py.detach(|| io_ply::parse_ply_mesh(data, name))
        };
        let (v, f) = parsed.py_err()?;
        let (nv, nf) = (v.len(), f.len());
        let vertices = PyArray1::from_vec(py, v.into_flattened()).reshape([nv, 3])?;
        let faces = PyArray1::from_vec(py, f.into_flattened().into_iter().map(i64::from).collect()).reshape([nf, 3])?;
        Ok((vertices, faces))
    })
}

#[pyfunction]
fn _pc_chi_squared(a: PyReadonlyArray1<'_, f32>, b: PyReadonlyArray1<'_, f32>) -> PyResult<f64> {
    crate::errors::guard(|| {
        let (a, b) = (a.as_array(), b.as_array());
        if a.len() != b.len() {
            return Err(invalid_input(format!("histograms have {} and {} bins", a.len(), b.len())));
        }
        let (a, b) = (a.to_vec(), b.to_vec());
        pointcloud::histogram::check_bins("the first histogram", &a).py_err()?;
        pointcloud::histogram::check_bins("the second histogram", &b).py_err()?;
        Ok(vfh::chi_squared(&a, &b))
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_pc_read, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_write, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_from_depth, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_voxel, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_segment_plane, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_clusters, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_normals, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_vfh, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_crh, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_icp, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_icp_prepared, m)?)?;
    m.add_class::<PyIcpTarget>()?;
    m.add_class::<PyIcpResult>()?;
    m.add_class::<PyCloudFile>()?;
    m.add_function(wrap_pyfunction!(_pc_parse_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_chi_squared, m)?)?;
    Ok(())
}
