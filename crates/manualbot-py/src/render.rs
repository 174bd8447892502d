//! The class `_core.SolidSet` over `pointcloud::render` (wrapped by
//! `manualbot.model_render.ModelRenderer`): posed solids rendered to depth and label images,
//! with the GIL released while rays are cast.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pointcloud::render::{SolidSet as Solids, SolidShape};
use pointcloud::scan::Camera;
use pyo3::prelude::*;

use crate::convert::transforms_of;
use crate::errors::{ResultExt, invalid_input};
use crate::scan::CameraTuple;

/// Solids prepared for rendering: `shapes` are `(kind, params)` pairs (see
/// `pointcloud::render::SolidShape::from_kind`), `labels` one int per shape, `meshes`
/// `(vertices (V, 3) float64, faces (F, 3) int64)` pairs that `"mesh"` shapes index.
#[pyclass(module = "manualbot._core", name = "SolidSet", frozen)]
pub struct SolidSet {
    solids: Solids,
}

#[pymethods]
impl SolidSet {
    #[new]
    fn new(py: Python<'_>, shapes: Vec<(String, Vec<f64>)>, labels: Vec<i32>, meshes: Vec<(PyReadonlyArray2<'_, f64>, PyReadonlyArray2<'_, i64>)>) -> PyResult<Self> {
        crate::errors::guard(|| {
            let kinds: Vec<SolidShape> = shapes.iter().map(|(k, p)| SolidShape::from_kind(k, p)).collect::<Result<_, _>>().py_err()?;
            let mut ms = Vec::with_capacity(meshes.len());
            for (v, f) in &meshes {
                ms.push(crate::scan::mesh_of(v, f)?);
            }
            let solids = py.detach(|| Solids::new(&kinds, &labels, &ms)).py_err()?;
            Ok(Self { solids })
        })
    }

    /// Number of solids.
    fn __len__(&self) -> usize {
        self.solids.len()
    }

    /// Renders the solids at `poses` (`(K, 4, 4)` `T_world_solid`) from a camera at
    /// `t_world_camera` (4, 4) with `camera` `(width, height, fx, fy, cx, cy, min_depth,
    /// max_depth)`; returns `(depth (H, W) float32 metres, 0 = nothing; labels (H, W) int32, −1 =
    /// nothing)`.
    fn render<'py>(&self, py: Python<'py>, poses: PyReadonlyArray3<'py, f64>, t_world_camera: PyReadonlyArray2<'py, f64>, camera: CameraTuple) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<i32>>)> {
        crate::errors::guard(|| {
            let poses = transforms_of("poses", &poses)?;
            if t_world_camera.shape() != [4, 4] {
                return Err(invalid_input(format!("t_world_camera must have shape (4, 4), got {:?}", t_world_camera.shape())));
            }
            let c = t_world_camera.as_array();
            let t: [[f64; 4]; 4] = std::array::from_fn(|i| std::array::from_fn(|j| c[[i, j]]));
            let (width, height, fx, fy, cx, cy, min_depth, max_depth) = camera;
            let cam = Camera { width, height, fx, fy, cx, cy, min_depth, max_depth };
            let out = py.detach(|| self.solids.render(&poses, &t, &cam)).py_err()?;
            let depth = PyArray1::from_vec(py, out.depth).reshape([height, width])?;
            let labels = PyArray1::from_vec(py, out.labels).reshape([height, width])?;
            Ok((depth, labels))
        })
    }
}

/// Registers the class on `manualbot._core`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<SolidSet>()?;
    Ok(())
}
