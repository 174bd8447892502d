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

/// `(indices, distances)` as numpy arrays.
type Neighbours<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<f64>>);

fn results<'py>(py: Python<'py>, r: Vec<(usize, f64)>) -> Neighbours<'py> {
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
        crate::errors::guard(|| {
            let m = HistogramMetric::parse(metric).py_err()?;
            let dim = data.shape()[1];
            let d = rows_of("data", &data, dim)?;
            let inner = py.detach(|| HistogramIndex::new(m, d, dim)).py_err()?;
            Ok(Self { inner })
        })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// `(indices int64, distances float64)` of the `k` nearest, nearest first.
    fn knn<'py>(&self, py: Python<'py>, query: PyReadonlyArray1<'py, f32>, k: usize) -> PyResult<Neighbours<'py>> {
        crate::errors::guard(|| {
            let q = query.as_slice().map_err(|_| invalid_input("query must be contiguous"))?;
            let r = py.detach(|| self.inner.knn(q, k)).py_err()?;
            Ok(results(py, r))
        })
    }
}

/// Brute-force kNN over the rows of `data` (the reference the index is tested against).
#[pyfunction]
fn _hist_knn_brute<'py>(py: Python<'py>, data: PyReadonlyArray2<'py, f32>, query: PyReadonlyArray1<'py, f32>, k: usize, metric: &str) -> PyResult<Neighbours<'py>> {
    crate::errors::guard(|| {
        let m = HistogramMetric::parse(metric).py_err()?;
        let dim = data.shape()[1];
        let d = rows_of("data", &data, dim)?;
        let q = query.as_slice().map_err(|_| invalid_input("query must be contiguous"))?;
        let r = py.detach(|| histogram::knn_brute_force(m, d, dim, q, k)).py_err()?;
        Ok(results(py, r))
    })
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
        crate::errors::guard(|| {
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
        })
    }

    fn __len__(&self) -> usize {
        self.db.len()
    }

    /// Recognises clusters `[(points (M,3) f32, vfh (308,) f32, crh (90,) f32), ...]`; one dict
    /// (or None for a cluster too small or too large) per cluster. Parameters left out take
    /// `RecognitionParams::default()`.
    #[pyo3(signature = (clusters, plane=None, plane_distance=0.0, k=None, rolls=None, per_label=None, min_view_angle=None, inlier_distance=None, rank_points=None, coarse_points=None, fine_points=None, per_object=None, refine=None, coarse_iterations=None, fine_iterations=None, fine_tolerance=None, accept=None, coverage_radius=None, focal=None, bin_pixels=None, depth_tolerance=None, parallel=None))]
    #[allow(clippy::too_many_arguments)]
    fn recognize<'py>(
        &self,
        py: Python<'py>,
        clusters: Vec<(PyReadonlyArray2<'py, f32>, PyReadonlyArray1<'py, f32>, PyReadonlyArray1<'py, f32>)>,
        plane: Option<[f64; 4]>,
        plane_distance: f64,
        k: Option<usize>,
        rolls: Option<usize>,
        per_label: Option<usize>,
        min_view_angle: Option<f64>,
        inlier_distance: Option<f64>,
        rank_points: Option<usize>,
        coarse_points: Option<usize>,
        fine_points: Option<usize>,
        per_object: Option<usize>,
        refine: Option<usize>,
        coarse_iterations: Option<usize>,
        fine_iterations: Option<usize>,
        fine_tolerance: Option<f64>,
        accept: Option<f64>,
        coverage_radius: Option<f64>,
        focal: Option<f64>,
        bin_pixels: Option<f64>,
        depth_tolerance: Option<f64>,
        parallel: Option<bool>,
    ) -> PyResult<Bound<'py, PyList>> {
        crate::errors::guard(|| {
            let d = RecognitionParams::default();
            let p = RecognitionParams {
                k: k.unwrap_or(d.k),
                rolls: rolls.unwrap_or(d.rolls),
                per_label: per_label.unwrap_or(d.per_label),
                min_view_angle: min_view_angle.unwrap_or(d.min_view_angle),
                inlier_distance: inlier_distance.unwrap_or(d.inlier_distance),
                rank_points: rank_points.unwrap_or(d.rank_points),
                coarse_points: coarse_points.unwrap_or(d.coarse_points),
                fine_points: fine_points.unwrap_or(d.fine_points),
                per_object: per_object.unwrap_or(d.per_object),
                refine: refine.unwrap_or(d.refine),
                coarse_iterations: coarse_iterations.unwrap_or(d.coarse_iterations),
                fine_iterations: fine_iterations.unwrap_or(d.fine_iterations),
                fine_tolerance: fine_tolerance.unwrap_or(d.fine_tolerance),
                accept: accept.unwrap_or(d.accept),
                coverage_radius: coverage_radius.unwrap_or(d.coverage_radius),
                focal: focal.unwrap_or(d.focal),
                bin_pixels: bin_pixels.unwrap_or(d.bin_pixels),
                depth_tolerance: depth_tolerance.unwrap_or(d.depth_tolerance),
                parallel: parallel.unwrap_or(d.parallel),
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
        })
    }
}

/// Registers the classes and functions on `manualbot._core`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyHistogramIndex>()?;
    m.add_class::<PyRecognizer>()?;
    m.add_function(wrap_pyfunction!(_hist_knn_brute, m)?)?;
    Ok(())
}
