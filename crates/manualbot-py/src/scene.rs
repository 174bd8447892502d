//! The frame pipeline with scene priors (`pointcloud::pipeline::segment_scene`): gravity `up`,
//! a workspace box and the convexity split of touching objects (`_pc_segment_scene`, used by
//! `manualbot.perception.segment_frame` when one of them is asked for).

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pointcloud::convexity::ConvexityParams;
use pointcloud::passthrough::WorkspaceBox;
use pointcloud::scene::SceneParams;
use pointcloud::{Point, pipeline};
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

fn points_array<'py>(py: Python<'py>, v: Vec<Point>) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let n = v.len();
    PyArray1::from_vec(py, v.into_flattened()).reshape([n, 3])
}

/// `segment` holds `SegmentParams`' fields, `split` (or None) `ConvexityParams`' fields (angles
/// in radians); `workspace` is `(min, max, transform or None)`.
#[pyfunction]
#[pyo3(signature = (points, rgba, segment, up, up_eps, workspace, split))]
#[allow(clippy::type_complexity)]
fn _pc_segment_scene<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f32>,
    rgba: Option<PyReadonlyArray1<'py, u32>>,
    segment: (f64, f64, usize, u64, f64, usize, usize, f64, [f32; 3], bool, bool),
    up: Option<[f64; 3]>,
    up_eps: f64,
    workspace: Option<([f64; 3], [f64; 3], Option<[[f64; 4]; 4]>)>,
    split: Option<(f64, f64, f64, f64, f64, usize, f64, bool, usize)>,
) -> PyResult<Bound<'py, PyDict>> {
    // a panic in the segmentation becomes InternalError, never an abort (as every binding)
    crate::errors::guard(|| {
        let p = points_of("points", &points)?;
        let colours = match &rgba {
            Some(c) => Some(c.as_slice().map_err(|_| invalid_input("rgba must be C-contiguous"))?),
            None => None,
        };
        let (voxel_size, plane_threshold, plane_max_iterations, seed, cluster_tolerance, min_cluster_size, max_cluster_size, normal_radius, viewpoint, vfh_size_component, parallel) = segment;
        let params = pipeline::SegmentParams {
            voxel_size,
            plane_threshold,
            plane_max_iterations,
            seed,
            cluster_tolerance,
            min_cluster_size,
            max_cluster_size,
            normal_radius,
            viewpoint,
            vfh_size_component,
            parallel,
        };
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
        let f = py.detach(|| pipeline::segment_scene(p, colours, &params, &scene)).py_err()?;
        let d = PyDict::new(py);
        d.set_item("plane", f.plane.map(|c| c.to_vec()))?;
        d.set_item("plane_inliers", f.plane_inliers)?;
        d.set_item("voxels", f.voxels)?;
        d.set_item("workspace_points", f.workspace_points)?;
        let mut timings = f.timings.to_vec();
        timings.push(f.split_time);
        d.set_item("timings", timings)?;
        let clusters = PyList::empty(py);
        for c in f.clusters {
            let cd = PyDict::new(py);
            cd.set_item("points", points_array(py, c.points)?)?;
            cd.set_item("normals", points_array(py, c.normals)?)?;
            cd.set_item("curvature", PyArray1::from_vec(py, c.curvature))?;
            cd.set_item("centroid", c.centroid.to_vec())?;
            cd.set_item("bbox_min", c.bbox_min.to_vec())?;
            cd.set_item("bbox_max", c.bbox_max.to_vec())?;
            cd.set_item("vfh", PyArray1::from_vec(py, c.vfh.to_vec()))?;
            cd.set_item("crh", PyArray1::from_vec(py, c.crh.to_vec()))?;
            cd.set_item("indices", PyArray1::from_vec(py, c.indices.into_iter().map(i64::from).collect::<Vec<i64>>()))?;
            clusters.append(cd)?;
        }
        d.set_item("clusters", clusters)?;
        Ok(d)
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_pc_segment_scene, m)?)?;
    Ok(())
}
