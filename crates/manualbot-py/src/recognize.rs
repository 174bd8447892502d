//! Recognition and histogram kNN (`pointcloud::recognize`, `pointcloud::histogram`): the
//! `Recognizer` prepared once per database, the one call from a frame to detections
//! (`_pc_recognize_scene`), and the frozen `Detection` values it returns. Long calls run with
//! the GIL released. Recognition settings are `RecognitionParams`' fields by name; their
//! defaults are the crate's (`recognition_defaults()`).

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pointcloud::crh::CRH_BINS;
use pointcloud::histogram::{self, HistogramIndex, HistogramMetric};
use pointcloud::recognize::{self, ClusterQuery, ClusterRecognition, Database, ObjectModel, Recognition, RecognitionParams, SupportPlane, View};
use pointcloud::vfh::VFH_BINS;
use pointcloud::{Point, pipeline};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert::{index_array, points_array, points_of, read_only, rows_of, transform_array, transforms_of};
use crate::errors::{ResultExt, invalid_input, invalid_parameter};
use crate::frame::{FrameArgs, PyCluster, rounded};

/// The label of a cluster that matches no object well enough.
pub const UNKNOWN: &str = "unknown";
/// Separates an object's label from a variant (e.g. a size) in a database model name.
pub const VARIANT_SEPARATOR: &str = "@";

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
            let m = metric.parse::<HistogramMetric>().py_err()?;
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
        let m = metric.parse::<HistogramMetric>().py_err()?;
        let dim = data.shape()[1];
        let d = rows_of("data", &data, dim)?;
        let q = query.as_slice().map_err(|_| invalid_input("query must be contiguous"))?;
        let r = py.detach(|| histogram::knn_brute_force(m, d, dim, q, k)).py_err()?;
        Ok(results(py, r))
    })
}

/// A recognition setting from Python, its type checked (an error names the setting).
trait Setting: Sized {
    fn from_py(name: &str, value: &Bound<'_, PyAny>) -> PyResult<Self>;
}

impl Setting for usize {
    fn from_py(name: &str, value: &Bound<'_, PyAny>) -> PyResult<Self> {
        if value.is_instance_of::<pyo3::types::PyBool>() {
            return Err(invalid_parameter(format!("{name} must be a whole number >= 0, got {value}")));
        }
        value.extract::<usize>().map_err(|_| invalid_parameter(format!("{name} must be a whole number >= 0, got {value}")))
    }
}

impl Setting for f64 {
    fn from_py(name: &str, value: &Bound<'_, PyAny>) -> PyResult<Self> {
        match value.extract::<f64>() {
            Ok(v) if !value.is_instance_of::<pyo3::types::PyBool>() => Ok(v),
            _ => Err(invalid_parameter(format!("{name} must be a number, got {value}"))),
        }
    }
}

impl Setting for bool {
    fn from_py(name: &str, value: &Bound<'_, PyAny>) -> PyResult<Self> {
        value.extract::<bool>().map_err(|_| invalid_parameter(format!("{name} must be true or false, got {value}")))
    }
}

/// The settings by name: `params_of` reads them from keywords, `recognition_defaults` lists
/// the crate's defaults (the only place they are written).
macro_rules! recognition_settings {
    ($($field:ident),* $(,)?) => {
        /// `RecognitionParams` with the keywords given, the rest at their defaults.
        fn params_of(settings: Option<&Bound<'_, PyDict>>) -> PyResult<RecognitionParams> {
            let mut p = RecognitionParams::default();
            let mut unknown = Vec::new();
            for (key, value) in settings.into_iter().flat_map(|d| d.iter()) {
                let name: String = key.extract()?;
                match name.as_str() {
                    $(stringify!($field) => p.$field = Setting::from_py(&name, &value)?,)*
                    _ => unknown.push(name),
                }
            }
            if !unknown.is_empty() {
                unknown.sort();
                return Err(invalid_parameter(format!("unknown recognition parameters {unknown:?}")));
            }
            Ok(p)
        }

        /// `{name: default}` of every recognition setting (`pointcloud::recognize::RecognitionParams`).
        #[pyfunction]
        fn recognition_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
            let p = RecognitionParams::default();
            let d = PyDict::new(py);
            $(d.set_item(stringify!($field), p.$field)?;)*
            Ok(d)
        }
    };
}

recognition_settings!(
    k, rolls, per_label, min_view_angle, inlier_distance, rank_points, coarse_points, fine_points, per_object, refine, coarse_iterations, fine_iterations, fine_tolerance, accept,
    coverage_radius, focal, bin_pixels, depth_tolerance, parallel, min_score,
);

/// Checks recognition settings given as keywords (names, types, ranges) without recognising.
#[pyfunction]
#[pyo3(signature = (**settings))]
fn check_recognition_settings(settings: Option<&Bound<'_, PyDict>>) -> PyResult<()> {
    crate::errors::guard(|| params_of(settings)?.check().py_err())
}

/// A recognised (or unknown) object; see `manualbot.perception.recognition`. Frozen, its arrays
/// read-only; poses `T_camera_object` (4x4, metres).
#[pyclass(module = "manualbot._core", name = "Detection", frozen)]
struct PyDetection {
    /// The object's label, or `"unknown"` when `score < min_score`.
    #[pyo3(get)]
    label: String,
    /// `(4, 4)` `T_camera_object` of the best hypothesis (NaN when none).
    #[pyo3(get)]
    pose: Py<PyArray2<f64>>,
    /// Inlier fraction of the posed model times the fraction of its visible points explained.
    #[pyo3(get)]
    score: f64,
    /// The cluster's index in the frame (-1 for a bare cluster).
    #[pyo3(get)]
    cluster: i64,
    /// RMS distance of the inliers, metres.
    #[pyo3(get)]
    rmse: f64,
    /// The best hypothesis's label even when `label` is unknown.
    #[pyo3(get)]
    best_label: String,
    /// Database view that seeded the best hypothesis (-1: none).
    #[pyo3(get)]
    view: i64,
    /// Its VFH distance.
    #[pyo3(get)]
    distance: f64,
    /// `T_robot_object` when `T_robot_camera` was given.
    #[pyo3(get)]
    pose_robot: Option<Py<PyArray2<f64>>>,
    /// `(M, 3)` the cluster's points (camera frame).
    #[pyo3(get)]
    points: Py<PyArray2<f32>>,
    /// The cluster's input-point indices (pixels of an organised frame).
    #[pyo3(get)]
    indices: Py<PyArray1<i64>>,
    /// The two factors of `score`.
    #[pyo3(get)]
    fitness: f64,
    #[pyo3(get)]
    coverage: f64,
    /// Pose hypotheses ranked and ICP runs made.
    #[pyo3(get)]
    hypotheses: usize,
    #[pyo3(get)]
    icp_runs: usize,
    /// The database model of the best hypothesis (`LABEL@VARIANT` gives label LABEL).
    #[pyo3(get)]
    model: String,
}

#[pymethods]
impl PyDetection {
    #[new]
    #[pyo3(signature = (label, pose, score, cluster=-1, rmse=f64::NAN, best_label=UNKNOWN.to_string(), view=-1, distance=f64::NAN, pose_robot=None, points=None, indices=None, fitness=f64::NAN, coverage=f64::NAN, hypotheses=0, icp_runs=0, model=String::new()))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        label: String,
        pose: PyReadonlyArray2<'_, f64>,
        score: f64,
        cluster: i64,
        rmse: f64,
        best_label: String,
        view: i64,
        distance: f64,
        pose_robot: Option<PyReadonlyArray2<'_, f64>>,
        points: Option<PyReadonlyArray2<'_, f32>>,
        indices: Option<PyReadonlyArray1<'_, i64>>,
        fitness: f64,
        coverage: f64,
        hypotheses: usize,
        icp_runs: usize,
        model: String,
    ) -> PyResult<Self> {
        let transform = |name: &str, a: &PyReadonlyArray2<'_, f64>| -> PyResult<Py<PyArray2<f64>>> {
            if a.shape() != [4, 4] {
                return Err(invalid_input(format!("{name} must be a (4, 4) transform, got shape {:?}", a.shape())));
            }
            read_only(a.as_array().to_owned().into_pyarray(py))
        };
        use numpy::IntoPyArray;
        let points = match &points {
            Some(p) => points_of("points", p)?.to_vec(),
            None => Vec::new(),
        };
        Ok(Self {
            label,
            pose: transform("pose", &pose)?,
            score,
            cluster,
            rmse,
            best_label,
            view,
            distance,
            pose_robot: pose_robot.as_ref().map(|t| transform("pose_robot", t)).transpose()?,
            points: read_only(points_array(py, points)?)?,
            indices: read_only(indices.map_or_else(|| PyArray1::from_vec(py, Vec::new()), |a| a.as_array().to_owned().into_pyarray(py)))?,
            fitness,
            coverage,
            hypotheses,
            icp_runs,
            model,
        })
    }

    /// `(3,)` the object's origin in the camera frame, metres (a copy).
    #[getter]
    fn position<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let pose = self.pose.bind(py).readonly();
        let a = pose.as_array();
        Ok(PyArray1::from_vec(py, vec![a[[0, 3]], a[[1, 3]], a[[2, 3]]]))
    }

    /// JSON-ready summary.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let rounded_pose = |t: &Py<PyArray2<f64>>| -> Vec<Vec<f64>> {
            let t = t.bind(py).readonly();
            t.as_array().rows().into_iter().map(|r| r.iter().map(|&v| rounded(v, 6)).collect()).collect()
        };
        let d = PyDict::new(py);
        d.set_item("label", &self.label)?;
        d.set_item("best_label", &self.best_label)?;
        d.set_item("model", &self.model)?;
        d.set_item("score", rounded(self.score, 4))?;
        d.set_item("rmse", self.rmse.is_finite().then(|| rounded(self.rmse, 6)))?;
        d.set_item("cluster", self.cluster)?;
        d.set_item("view", self.view)?;
        d.set_item("pose", rounded_pose(&self.pose))?;
        if let Some(t) = &self.pose_robot {
            d.set_item("pose_robot", rounded_pose(t))?;
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!("Detection(label={:?}, score={:.4}, cluster={}, model={:?})", self.label, self.score, self.cluster, self.model)
    }
}

/// The views and object models prepared for recognition (built once per database), with the
/// models' names.
#[pyclass(module = "manualbot._core", name = "Recognizer", frozen)]
pub struct PyRecognizer {
    db: Database,
    names: Vec<String>,
}

/// `T_robot_camera · pose` for row-major 4x4 transforms.
fn compose(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    std::array::from_fn(|r| std::array::from_fn(|c| (0..4).map(|k| a[r][k] * b[k][c]).sum()))
}

impl PyRecognizer {
    /// The Python value of one cluster's recognition.
    fn detection(&self, py: Python<'_>, cluster: i64, points: Vec<Point>, indices: Py<PyArray1<i64>>, best: Option<Recognition>, p: &RecognitionParams, t_robot_camera: Option<&[[f64; 4]; 4]>) -> PyResult<PyDetection> {
        let points = read_only(points_array(py, points)?)?;
        let Some(r) = best else {
            let pose = read_only(transform_array(py, &[[f64::NAN; 4]; 4])?)?;
            let nan = f64::NAN;
            return Ok(PyDetection { label: UNKNOWN.into(), pose, score: 0.0, cluster, rmse: nan, best_label: UNKNOWN.into(), view: -1, distance: nan, pose_robot: None, points, indices, fitness: nan, coverage: nan, hypotheses: 0, icp_runs: 0, model: String::new() });
        };
        let model = self.names[r.object].clone();
        let label = model.split(VARIANT_SEPARATOR).next().unwrap_or_default().to_string();
        let pose_robot = t_robot_camera.map(|t| read_only(transform_array(py, &compose(t, &r.pose))?)).transpose()?;
        Ok(PyDetection {
            label: if r.score >= p.min_score { label.clone() } else { UNKNOWN.into() },
            pose: read_only(transform_array(py, &r.pose)?)?,
            score: r.score,
            cluster,
            rmse: r.rmse,
            best_label: label,
            view: r.view as i64,
            distance: r.distance,
            pose_robot,
            points,
            indices,
            fitness: r.fitness,
            coverage: r.coverage,
            hypotheses: r.hypotheses,
            icp_runs: r.icp_runs,
            model,
        })
    }

    fn detections<'py>(&self, py: Python<'py>, found: Vec<ClusterRecognition>, indices: Vec<Py<PyArray1<i64>>>, p: &RecognitionParams, t_robot_camera: Option<&[[f64; 4]; 4]>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for (i, (c, idx)) in found.into_iter().zip(indices).enumerate() {
            list.append(self.detection(py, i as i64, c.points, idx, c.best, p, t_robot_camera)?)?;
        }
        Ok(list)
    }
}

#[pymethods]
impl PyRecognizer {
    /// `names[o]` names model `o`; `objects[i]` is view i's model index; `models` a list of
    /// `(points, normals)` float32 in the object frame.
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        names: Vec<String>,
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
            let vp = transforms_of("view_poses", &view_poses)?;
            if h.len() != n * VFH_BINS || c.len() != n * CRH_BINS || ce.len() != n * 3 || vp.len() != n {
                return Err(invalid_input(format!("{n} views but {} VFHs, {} CRHs, {} centroids, {} poses", h.len() / VFH_BINS, c.len() / CRH_BINS, ce.len() / 3, vp.len())));
            }
            if names.len() != models.len() {
                return Err(invalid_input(format!("{} names for {} models", names.len(), models.len())));
            }
            let mut views = Vec::with_capacity(n);
            for (i, view_pose) in vp.into_iter().enumerate() {
                let object = usize::try_from(obj[i]).map_err(|_| invalid_input(format!("view {i} has object index {}", obj[i])))?;
                views.push(View {
                    object,
                    vfh: h[i * VFH_BINS..(i + 1) * VFH_BINS].try_into().map_err(|_| invalid_input("vfh row"))?,
                    crh: c[i * CRH_BINS..(i + 1) * CRH_BINS].try_into().map_err(|_| invalid_input("crh row"))?,
                    centroid: [ce[3 * i], ce[3 * i + 1], ce[3 * i + 2]],
                    view_pose,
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
            Ok(Self { db, names })
        })
    }

    fn __len__(&self) -> usize {
        self.db.len()
    }

    /// Recognises segmented clusters (`Cluster` values of one frame; `plane` the frame's support
    /// plane or None, `plane_distance` metres): one `Detection` per cluster, in order.
    #[pyo3(signature = (clusters, plane=None, plane_distance=0.0, T_robot_camera=None, **settings))]
    #[allow(non_snake_case)]
    fn recognize_clusters<'py>(
        &self,
        py: Python<'py>,
        clusters: Vec<PyRef<'py, PyCluster>>,
        plane: Option<[f64; 4]>,
        plane_distance: f64,
        T_robot_camera: Option<[[f64; 4]; 4]>,
        settings: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyList>> {
        crate::errors::guard(|| {
            let p = params_of(settings)?;
            let arrays: Vec<_> = clusters.iter().map(|c| (c.points.bind(py).readonly(), c.normals.bind(py).readonly(), c.vfh.bind(py).readonly(), c.crh.bind(py).readonly())).collect();
            let mut kept = Vec::with_capacity(arrays.len());
            for (pts, nrm, _, _) in &arrays {
                kept.push(recognize::points_with_normals(points_of("cluster points", pts)?, points_of("cluster normals", nrm)?));
            }
            let mut queries = Vec::with_capacity(arrays.len());
            for (i, ((_, _, h, c), pts)) in arrays.iter().zip(&kept).enumerate() {
                queries.push(ClusterQuery { points: pts, vfh: histogram_of(i, "vfh", h)?, crh: histogram_of(i, "crh", c)? });
            }
            let sp = plane.map(|coefficients| SupportPlane { coefficients, distance: plane_distance });
            let best = py.detach(|| recognize::recognize_clusters(&self.db, &queries, sp.as_ref(), &p)).py_err()?;
            drop(queries);
            let found = kept.into_iter().zip(best).map(|(points, best)| ClusterRecognition { points, best }).collect();
            let indices = clusters.iter().map(|c| c.indices.clone_ref(py)).collect();
            self.detections(py, found, indices, &p, T_robot_camera.as_ref())
        })
    }

    /// Recognises one bare cluster (points with normals, its VFH and CRH): a `Detection` with
    /// cluster index `cluster`.
    #[pyo3(signature = (points, vfh, crh, plane=None, plane_distance=0.0, T_robot_camera=None, cluster=-1, **settings))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn recognize_points<'py>(
        &self,
        py: Python<'py>,
        points: PyReadonlyArray2<'py, f32>,
        vfh: PyReadonlyArray1<'py, f32>,
        crh: PyReadonlyArray1<'py, f32>,
        plane: Option<[f64; 4]>,
        plane_distance: f64,
        T_robot_camera: Option<[[f64; 4]; 4]>,
        cluster: i64,
        settings: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<PyDetection> {
        crate::errors::guard(|| {
            let p = params_of(settings)?;
            let pts = points_of("points", &points)?;
            let q = ClusterQuery { points: pts, vfh: histogram_of(0, "vfh", &vfh)?, crh: histogram_of(0, "crh", &crh)? };
            let sp = plane.map(|coefficients| SupportPlane { coefficients, distance: plane_distance });
            let best = py.detach(|| recognize::recognize_cluster(&self.db, &q, sp.as_ref(), &p)).py_err()?;
            let indices = read_only(PyArray1::<i64>::from_vec(py, Vec::new()))?;
            self.detection(py, cluster, pts.to_vec(), indices, best, &p, T_robot_camera.as_ref())
        })
    }
}

fn histogram_of<'a, const N: usize>(i: usize, name: &str, a: &'a PyReadonlyArray1<'_, f32>) -> PyResult<&'a [f32; N]> {
    a.as_slice().ok().and_then(|s| s.try_into().ok()).ok_or_else(|| invalid_input(format!("cluster {i}: {name} must have {N} bins")))
}

/// One call from a frame to detections: `segment_scene` (settings as `_pc_segment_scene`), then
/// every cluster's points with normals recognised against `recognizer` in parallel, the
/// frame's support plane with `plane_distance` metres. One `Detection` per cluster, in order.
#[pyfunction]
#[pyo3(signature = (frame, recognizer, plane_distance, T_robot_camera=None, **settings))]
#[allow(non_snake_case)]
fn _pc_recognize_scene<'py>(py: Python<'py>, frame: FrameArgs<'py>, recognizer: PyRef<'py, PyRecognizer>, plane_distance: f64, T_robot_camera: Option<[[f64; 4]; 4]>, settings: Option<&Bound<'py, PyDict>>) -> PyResult<Bound<'py, PyList>> {
    crate::errors::guard(|| {
        let p = params_of(settings)?;
        let (pts, colours, params, scene) = frame.parts()?;
        let db = &recognizer.db;
        let (indices, found) = py
            .detach(|| -> pointcloud::Result<_> {
                let mut frame = pipeline::segment_scene(pts, colours, &params, &scene)?;
                let found = recognize::recognize_frame(db, &frame, plane_distance, &p)?;
                Ok((frame.clusters.iter_mut().map(|c| std::mem::take(&mut c.indices)).collect::<Vec<_>>(), found))
            })
            .py_err()?;
        let indices = indices.into_iter().map(|i| read_only(index_array(py, i))).collect::<PyResult<Vec<_>>>()?;
        recognizer.detections(py, found, indices, &p, T_robot_camera.as_ref())
    })
}

/// The `n` rolls (radians about the view ray) that best turn a view's CRH into the scene's.
#[pyfunction]
fn _pc_crh_rolls(scene: PyReadonlyArray1<'_, f32>, view: PyReadonlyArray1<'_, f32>, n: usize) -> PyResult<Vec<f64>> {
    crate::errors::guard(|| {
        let s: &[f32; CRH_BINS] = scene.as_slice().ok().and_then(|s| s.try_into().ok()).ok_or_else(|| invalid_input(format!("scene_crh must have {CRH_BINS} bins")))?;
        let v: &[f32; CRH_BINS] = view.as_slice().ok().and_then(|s| s.try_into().ok()).ok_or_else(|| invalid_input(format!("view_crh must have {CRH_BINS} bins")))?;
        Ok(recognize::crh_rolls(s, v, n))
    })
}

/// Registers the classes and functions on `manualbot._core`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyHistogramIndex>()?;
    m.add_class::<PyRecognizer>()?;
    m.add_class::<PyDetection>()?;
    m.add("UNKNOWN", UNKNOWN)?;
    m.add("VARIANT_SEPARATOR", VARIANT_SEPARATOR)?;
    m.add_function(wrap_pyfunction!(_hist_knn_brute, m)?)?;
    m.add_function(wrap_pyfunction!(recognition_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(check_recognition_settings, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_recognize_scene, m)?)?;
    m.add_function(wrap_pyfunction!(_pc_crh_rolls, m)?)?;
    Ok(())
}
