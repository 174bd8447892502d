//! Recognition and histogram kNN (`pointcloud::recognize`, `pointcloud::histogram`): the private
//! `Recognizer` / `HistogramIndex` classes under `manualbot.perception.database` and
//! `.recognition`. Long calls run with the GIL released.

use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pointcloud::Point;
use pointcloud::crh::CRH_BINS;
use pointcloud::histogram::{self, HistogramIndex, HistogramMetric};
use pointcloud::recognize::{self, ClusterQuery, Database, ObjectModel, RecognitionParams, SupportPlane, View};
use pointcloud::vfh::VFH_BINS;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::{ResultExt, invalid_input};

fn points_of<'a>(name: &str, a: &'a PyReadonlyArray2<'_, f32>) -> PyResult<&'a [Point]> {
    let shape = a.shape();
    if shape[1] != 3 {
        return Err(invalid_input(format!("{name} must have shape (N, 3), got ({}, {})", shape[0], shape[1])));
    }
    let s = a.as_slice().map_err(|_| invalid_input(format!("{name} must be C-contiguous")))?;
    Ok(s.as_chunks::<3>().0)
}

fn rows_of<'a, T: numpy::Element>(name: &str, a: &'a PyReadonlyArray2<'_, T>, cols: usize) -> PyResult<&'a [T]> {
    if a.shape()[1] != cols {
        return Err(invalid_input(format!("{name} must have {cols} columns, got {}", a.shape()[1])));
    }
    a.as_slice().map_err(|_| invalid_input(format!("{name} must be C-contiguous")))
}

fn results<'py>(py: Python<'py>, r: Vec<(usize, f64)>) -> (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<f64>>) {
    let (i, d): (Vec<i64>, Vec<f64>) = r.into_iter().map(|(i, d)| (i as i64, d)).unzip();
    (PyArray1::from_vec(py, i), PyArray1::from_vec(py, d))
}

/// An exact kNN index over histograms (rows of `data`) for one metric.
#[pyclass(module = "manualbot._core", name = "HistogramIndex", frozen)]
struct PyHistogramIndex {
    inner: HistogramIndex,
}

#[pymethods]
impl PyHistogramIndex {
    #[new]
    fn new(py: Python<'_>, data: PyReadonlyArray2<'_, f32>, metric: &str) -> PyResult<Self> {
        let m = HistogramMetric::parse(metric).py_err()?;
        let dim = data.shape()[1];
        let d = rows_of("data", &data, dim)?;
        let inner = py.detach(|| HistogramIndex::new(m, d, dim)).py_err()?;
        Ok(Self { inner })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// `(indices int64, distances float64)` of the `k` nearest, nearest first.
    fn knn<'py>(&self, py: Python<'py>, query: PyReadonlyArray1<'py, f32>, k: usize) -> PyResult<(Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<f64>>)> {
        let q = query.as_slice().map_err(|_| invalid_input("query must be contiguous"))?;
        let r = py.detach(|| self.inner.knn(q, k)).py_err()?;
        Ok(results(py, r))
    }
}

/// Brute-force kNN over the rows of `data` (the reference the index is tested against).
#[pyfunction]
fn _hist_knn_brute<'py>(py: Python<'py>, data: PyReadonlyArray2<'py, f32>, query: PyReadonlyArray1<'py, f32>, k: usize, metric: &str) -> PyResult<(Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<f64>>)> {
    let m = HistogramMetric::parse(metric).py_err()?;
    let dim = data.shape()[1];
    let d = rows_of("data", &data, dim)?;
    let q = query.as_slice().map_err(|_| invalid_input("query must be contiguous"))?;
    let r = py.detach(|| histogram::knn_brute_force(m, d, dim, q, k)).py_err()?;
    Ok(results(py, r))
}

/// The views and object models prepared for recognition (built once per database).
#[pyclass(module = "manualbot._core", name = "Recognizer", frozen)]
struct PyRecognizer {
    db: Database,
}

#[pymethods]
impl PyRecognizer {
    /// `objects[i]` is view i's model index; `models` a list of `(points, normals)` float32.
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        objects: PyReadonlyArray1<'_, i64>,
        vfh: PyReadonlyArray2<'_, f32>,
        crh: PyReadonlyArray2<'_, f32>,
        centroids: PyReadonlyArray2<'_, f64>,
        view_poses: PyReadonlyArray3<'_, f64>,
        models: Vec<(PyReadonlyArray2<'_, f32>, PyReadonlyArray2<'_, f32>)>,
    ) -> PyResult<Self> {
        let obj = objects.as_slice().map_err(|_| invalid_input("objects must be contiguous"))?;
        let n = obj.len();
        let h = rows_of("vfh", &vfh, VFH_BINS)?;
        let c = rows_of("crh", &crh, CRH_BINS)?;
        let ce = rows_of("centroids", &centroids, 3)?;
        let vs = view_poses.shape();
        if vs[1] != 4 || vs[2] != 4 {
            return Err(invalid_input(format!("view_poses must have shape (N, 4, 4), got {vs:?}")));
        }
        let vp = view_poses.as_slice().map_err(|_| invalid_input("view_poses must be C-contiguous"))?;
        if h.len() != n * VFH_BINS || c.len() != n * CRH_BINS || ce.len() != n * 3 || vp.len() != n * 16 {
            return Err(invalid_input(format!("{n} views but {} VFHs, {} CRHs, {} centroids, {} poses", h.len() / VFH_BINS, c.len() / CRH_BINS, ce.len() / 3, vp.len() / 16)));
        }
        let mut views = Vec::with_capacity(n);
        for i in 0..n {
            let object = usize::try_from(obj[i]).map_err(|_| invalid_input(format!("view {i} has object index {}", obj[i])))?;
            views.push(View {
                object,
                vfh: h[i * VFH_BINS..(i + 1) * VFH_BINS].try_into().map_err(|_| invalid_input("vfh row"))?,
                crh: c[i * CRH_BINS..(i + 1) * CRH_BINS].try_into().map_err(|_| invalid_input("crh row"))?,
                centroid: [ce[3 * i], ce[3 * i + 1], ce[3 * i + 2]],
                view_pose: std::array::from_fn(|r| std::array::from_fn(|k| vp[16 * i + 4 * r + k])),
            });
        }
        let mut parts = Vec::with_capacity(models.len());
        for (p, nr) in &models {
            parts.push((points_of("model points", p)?, points_of("model normals", nr)?));
        }
        let db = py
            .detach(|| -> pointcloud::Result<Database> {
                let ms = parts.iter().map(|(p, nr)| ObjectModel::new(p, nr)).collect::<pointcloud::Result<Vec<_>>>()?;
                Database::new(views, ms)
            })
            .py_err()?;
        Ok(Self { db })
    }

    fn __len__(&self) -> usize {
        self.db.len()
    }

    /// Recognises clusters `[(points (M,3) f32, vfh (308,) f32, crh (90,) f32), ...]`; one dict
    /// (or None for a cluster too small) per cluster.
    #[pyo3(signature = (clusters, plane=None, plane_distance=0.0, k=5, rolls=4, per_label=3, min_view_angle=0.3490658503988659,
        inlier_distance=0.008, rank_points=160, coarse_points=200, fine_points=500, per_object=4, refine=3, coarse_iterations=20,
        fine_iterations=15, fine_tolerance=1e-4, accept=0.9, coverage_radius=0.012, focal=525.0, bin_pixels=4.0, depth_tolerance=0.01, parallel=true))]
    #[allow(clippy::too_many_arguments)]
    fn recognize<'py>(
        &self,
        py: Python<'py>,
        clusters: Vec<(PyReadonlyArray2<'py, f32>, PyReadonlyArray1<'py, f32>, PyReadonlyArray1<'py, f32>)>,
        plane: Option<[f64; 4]>,
        plane_distance: f64,
        k: usize,
        rolls: usize,
        per_label: usize,
        min_view_angle: f64,
        inlier_distance: f64,
        rank_points: usize,
        coarse_points: usize,
        fine_points: usize,
        per_object: usize,
        refine: usize,
        coarse_iterations: usize,
        fine_iterations: usize,
        fine_tolerance: f64,
        accept: f64,
        coverage_radius: f64,
        focal: f64,
        bin_pixels: f64,
        depth_tolerance: f64,
        parallel: bool,
    ) -> PyResult<Bound<'py, PyList>> {
        let p = RecognitionParams {
            k, rolls, per_label, min_view_angle, inlier_distance, rank_points, coarse_points, fine_points, per_object, refine, coarse_iterations,
            fine_iterations, fine_tolerance, accept, coverage_radius, focal, bin_pixels, depth_tolerance, parallel,
        };
        let mut queries = Vec::with_capacity(clusters.len());
        for (i, (pts, h, c)) in clusters.iter().enumerate() {
            let pts = points_of("cluster points", pts)?;
            let h: &[f32; VFH_BINS] = h.as_slice().ok().and_then(|s| s.try_into().ok()).ok_or_else(|| invalid_input(format!("cluster {i}: vfh must have {VFH_BINS} bins")))?;
            let c: &[f32; CRH_BINS] = c.as_slice().ok().and_then(|s| s.try_into().ok()).ok_or_else(|| invalid_input(format!("cluster {i}: crh must have {CRH_BINS} bins")))?;
            queries.push(ClusterQuery { points: pts, vfh: h, crh: c });
        }
        let sp = plane.map(|coefficients| SupportPlane { coefficients, distance: plane_distance });
        let out = py.detach(|| recognize::recognize_clusters(&self.db, &queries, sp.as_ref(), &p)).py_err()?;
        let list = PyList::empty(py);
        for r in out {
            match r {
                None => list.append(py.None())?,
                Some(r) => {
                    let d = PyDict::new(py);
                    d.set_item("object", r.object)?;
                    d.set_item("pose", r.pose.to_vec())?;
                    d.set_item("score", r.score)?;
                    d.set_item("fitness", r.fitness)?;
                    d.set_item("coverage", r.coverage)?;
                    d.set_item("rmse", r.rmse)?;
                    d.set_item("view", r.view)?;
                    d.set_item("distance", r.distance)?;
                    d.set_item("hypotheses", r.hypotheses)?;
                    d.set_item("icp_runs", r.icp_runs)?;
                    list.append(d)?;
                }
            }
        }
        Ok(list)
    }
}

/// Registers the classes and functions on `manualbot._core`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyHistogramIndex>()?;
    m.add_class::<PyRecognizer>()?;
    m.add_function(wrap_pyfunction!(_hist_knn_brute, m)?)?;
    Ok(())
}
