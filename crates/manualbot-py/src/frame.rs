//! The frame pipeline (`pointcloud::pipeline::segment_scene`): voxel grid, support plane
//! (optionally under gravity's `up`), a workspace box and the convexity split of touching
//! objects; its clusters cross as frozen [`PyCluster`] values holding read-only numpy arrays.

use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pointcloud::convexity::ConvexityParams;
use pointcloud::passthrough::WorkspaceBox;
use pointcloud::pipeline::{self, Cluster, Frame, SegmentParams};
use pointcloud::scene::SceneParams;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert::{index_array, points_array, points_of, read_only};
use crate::errors::{ResultExt, invalid_input};

/// `SegmentParams`' fields in declaration order.
pub type SegmentTuple = (f64, f64, usize, u64, f64, usize, usize, f64, [f32; 3], bool, bool);
/// `ConvexityParams`' fields but the viewpoint (angles in radians).
pub type SplitTuple = (f64, f64, f64, f64, f64, usize, f64, bool, usize);
/// A workspace box: `(min, max, T_robot_camera or None)`, metres.
pub type WorkspaceTuple = ([f64; 3], [f64; 3], Option<[[f64; 4]; 4]>);

/// A frame and the pipeline's settings as `manualbot.perception.features.frame_arguments`
/// passes them: `(points, rgba, segment, up, up_eps, workspace, split)`.
#[derive(FromPyObject)]
pub struct FrameArgs<'py>(PyReadonlyArray2<'py, f32>, Option<PyReadonlyArray1<'py, u32>>, SegmentTuple, Option<[f64; 3]>, f64, Option<WorkspaceTuple>, Option<SplitTuple>);

impl FrameArgs<'_> {
    /// The points, their packed colours (if any) and the pipeline's parameters.
    pub fn parts(&self) -> PyResult<(&[pointcloud::Point], Option<&[u32]>, SegmentParams, SceneParams)> {
        let Self(points, rgba, segment, up, up_eps, workspace, split) = self;
        let p = points_of("points", points)?;
        let colours = match rgba {
            Some(c) => Some(c.as_slice().map_err(|_| invalid_input("rgba must be C-contiguous"))?),
            None => None,
        };
        let (params, scene) = scene_params(*segment, *up, *up_eps, *workspace, *split);
        Ok((p, colours, params, scene))
    }
}

/// The pipeline's settings from the tuples `manualbot.perception.segment_frame` passes.
fn scene_params(segment: SegmentTuple, up: Option<[f64; 3]>, up_eps: f64, workspace: Option<WorkspaceTuple>, split: Option<SplitTuple>) -> (SegmentParams, SceneParams) {
    let (voxel_size, plane_threshold, plane_max_iterations, seed, cluster_tolerance, min_cluster_size, max_cluster_size, normal_radius, viewpoint, vfh_size_component, parallel) = segment;
    let params = SegmentParams { voxel_size, plane_threshold, plane_max_iterations, seed, cluster_tolerance, min_cluster_size, max_cluster_size, normal_radius, viewpoint, vfh_size_component, parallel };
    let split = split.map(|(normal_radius, adjacency, seed_resolution, normal_weight, colour_weight, iterations, concavity_tolerance, sanity, min_segment_size)| ConvexityParams {
        normal_radius,
        adjacency,
        seed_resolution,
        normal_weight,
        colour_weight,
        iterations,
        concavity_tolerance,
        sanity,
        min_segment_size,
        viewpoint,
    });
    let scene = SceneParams { up, up_eps, workspace: workspace.map(|(min, max, transform)| WorkspaceBox { min, max, transform }), split };
    (params, scene)
}

/// One object found by `segment_frame` (see `manualbot.perception.Cluster`): read-only arrays,
/// metres.
#[pyclass(module = "manualbot._core", name = "Cluster", frozen)]
pub struct PyCluster {
    /// `(M, 3)` float32 voxel centroids of the object.
    #[pyo3(get)]
    pub points: Py<PyArray2<f32>>,
    /// `(M, 3)` float32 normals (radius search inside the cluster, facing the sensor).
    #[pyo3(get)]
    pub normals: Py<PyArray2<f32>>,
    /// `(M,)` float32 curvature.
    #[pyo3(get)]
    curvature: Py<PyArray1<f32>>,
    /// `(3,)` mean of `points`.
    #[pyo3(get)]
    centroid: Py<PyArray1<f64>>,
    /// `(3,)` axis-aligned bounding box corner.
    #[pyo3(get)]
    bbox_min: Py<PyArray1<f64>>,
    /// `(3,)` axis-aligned bounding box corner.
    #[pyo3(get)]
    bbox_max: Py<PyArray1<f64>>,
    /// `(308,)` Viewpoint Feature Histogram.
    #[pyo3(get)]
    pub vfh: Py<PyArray1<f32>>,
    /// `(90,)` Camera Roll Histogram.
    #[pyo3(get)]
    pub crh: Py<PyArray1<f32>>,
    /// int64 indices of the input points in this object (organised frame: pixel `v * width + u`).
    #[pyo3(get)]
    pub indices: Py<PyArray1<i64>>,
    n_points: usize,
    n_indices: usize,
    summary: (Vec<f64>, Vec<f64>, Vec<f64>, f64),
}

impl PyCluster {
    fn new(py: Python<'_>, c: Cluster) -> PyResult<Self> {
        let f64s = |v: [f32; 3]| v.map(f64::from).to_vec();
        let summary = (c.centroid.to_vec(), f64s(c.bbox_min), f64s(c.bbox_max), c.vfh.iter().map(|&v| f64::from(v)).sum());
        let (n_points, n_indices) = (c.points.len(), c.indices.len());
        Ok(Self {
            points: read_only(points_array(py, c.points)?)?,
            normals: read_only(points_array(py, c.normals)?)?,
            curvature: read_only(PyArray1::from_vec(py, c.curvature))?,
            centroid: read_only(PyArray1::from_vec(py, c.centroid.to_vec()))?,
            bbox_min: read_only(PyArray1::from_vec(py, summary.1.clone()))?,
            bbox_max: read_only(PyArray1::from_vec(py, summary.2.clone()))?,
            vfh: read_only(PyArray1::from_vec(py, c.vfh.to_vec()))?,
            crh: read_only(PyArray1::from_vec(py, c.crh.to_vec()))?,
            indices: read_only(index_array(py, c.indices))?,
            n_points,
            n_indices,
            summary,
        })
    }
}

/// `x` rounded to `digits` decimals (as Python's `round`, from the exact decimal expansion).
pub fn rounded(x: f64, digits: usize) -> f64 {
    format!("{x:.digits$}").parse().unwrap_or(x)
}

#[pymethods]
impl PyCluster {
    /// JSON-ready summary (sizes, centroid, box; no arrays of points).
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (centroid, lo, hi, vfh_sum) = &self.summary;
        let r6 = |v: &Vec<f64>| v.iter().map(|&x| rounded(x, 6)).collect::<Vec<f64>>();
        let d = PyDict::new(py);
        d.set_item("points", self.n_points)?;
        d.set_item("input_points", self.n_indices)?;
        d.set_item("centroid", r6(centroid))?;
        d.set_item("bbox_min", r6(lo))?;
        d.set_item("bbox_max", r6(hi))?;
        d.set_item("vfh_sum", rounded(*vfh_sum, 4))?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let c = &self.summary.0;
        format!("Cluster({} points, centroid [{:.3}, {:.3}, {:.3}] m)", self.n_points, c[0], c[1], c[2])
    }
}

/// The frame's clusters as [`PyCluster`] values and its numbers: `(clusters, plane or None,
/// plane_inliers, voxels, timings [voxel, plane, cluster, features, split], workspace_points)`.
type FrameTuple<'py> = (Bound<'py, PyList>, Option<[f64; 4]>, usize, usize, Vec<f64>, Option<usize>);

fn frame_tuple(py: Python<'_>, f: Frame) -> PyResult<FrameTuple<'_>> {
    let clusters = PyList::empty(py);
    for c in f.clusters {
        clusters.append(PyCluster::new(py, c)?)?;
    }
    let mut timings = f.timings.to_vec();
    timings.push(f.split_time);
    Ok((clusters, f.plane, f.plane_inliers, f.voxels, timings, f.workspace_points))
}

/// Segments a frame: see [`FrameArgs`] for the settings and [`FrameTuple`] for the result.
#[pyfunction]
fn _pc_segment_scene<'py>(py: Python<'py>, frame: FrameArgs<'py>) -> PyResult<FrameTuple<'py>> {
    // a panic in the segmentation becomes InternalError, never an abort (as every binding)
    crate::errors::guard(|| {
        let (p, colours, params, scene) = frame.parts()?;
        let f = py.detach(|| pipeline::segment_scene(p, colours, &params, &scene)).py_err()?;
        frame_tuple(py, f)
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCluster>()?;
    m.add_function(wrap_pyfunction!(_pc_segment_scene, m)?)?;
    Ok(())
}
