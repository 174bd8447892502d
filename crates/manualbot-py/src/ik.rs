//! The class `_core.IkArm` over the `ik` crate (wrapped by `manualbot.kinematics.Arm`).
//!
//! Arrays cross as C-contiguous float64: configurations `(n,)` / `(B, n)`, poses `(4, 4)` /
//! `(B, 4, 4)` (base frame, metres). Batch and path calls run with the GIL released.

use ik::{Arm, Method, PathOptions};
use ik::nalgebra::{Isometry3, Matrix4};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::{ResultExt, invalid_input};

/// Joint record: (name, kind, origin 4x4, axis (3,), lower, upper, velocity).
type JointTuple<'py> = (String, &'static str, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, f64, f64, f64);

fn mat4<'py>(py: Python<'py>, m: &Matrix4<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let mut v = Vec::with_capacity(16);
    for r in 0..4 {
        for c in 0..4 {
            v.push(m[(r, c)]);
        }
    }
    PyArray1::from_vec(py, v).reshape([4, 4])
}

fn pose_of(a: &PyReadonlyArray2<'_, f64>) -> PyResult<Isometry3<f64>> {
    let shape = a.shape();
    if shape != [4, 4] {
        return Err(invalid_input(format!("a pose must be a (4, 4) matrix, got shape {shape:?}")));
    }
    let v = a.as_array();
    let m = Matrix4::from_fn(|r, c| v[[r, c]]);
    ik::pose_from_matrix(&m).py_err()
}

fn poses_of(a: &PyReadonlyArray3<'_, f64>) -> PyResult<Vec<Isometry3<f64>>> {
    let shape = a.shape();
    if shape[1] != 4 || shape[2] != 4 {
        return Err(invalid_input(format!("poses must have shape (B, 4, 4), got {shape:?}")));
    }
    let v = a.as_array();
    (0..shape[0])
        .map(|b| {
            let m = Matrix4::from_fn(|r, c| v[[b, r, c]]);
            ik::pose_from_matrix(&m).map_err(|e| invalid_input(format!("pose {b}: {e}")))
        })
        .collect()
}

fn q_of<'a>(arm: &Arm, name: &str, a: &'a PyReadonlyArray1<'_, f64>) -> PyResult<&'a [f64]> {
    let s = a.as_slice().map_err(|_| invalid_input(format!("{name} must be contiguous")))?;
    if s.len() != arm.n_dof() {
        return Err(invalid_input(format!("{name} has {} values, the arm has {} joints", s.len(), arm.n_dof())));
    }
    Ok(s)
}

fn method_of(s: &str) -> PyResult<Method> {
    s.parse::<Method>().py_err()
}

/// A serial arm with its kinematics solvers.
#[pyclass(name = "IkArm", module = "manualbot._core", frozen)]
pub struct IkArm {
    arm: Arm,
}

#[pymethods]
impl IkArm {
    /// The built-in Schunk LWA3 with a tool of `tool_length` metres.
    #[staticmethod]
    fn lwa3(tool_length: f64) -> PyResult<Self> {
        crate::errors::guard(|| {
            Ok(Self { arm: Arm::lwa3(tool_length).py_err()? })
        })
    }

    /// The chain `base` -> `tip` of a URDF file.
    #[staticmethod]
    fn from_urdf(py: Python<'_>, path: std::path::PathBuf, base: String, tip: String) -> PyResult<Self> {
        crate::errors::guard(|| {
            let arm = py.detach(|| Arm::from_urdf_file(&path, &base, &tip)).py_err()?;
            Ok(Self { arm })
        })
    }

    /// The chain `base` -> `tip` of URDF text.
    #[staticmethod]
    fn from_urdf_string(text: &str, base: &str, tip: &str) -> PyResult<Self> {
        crate::errors::guard(|| {
            Ok(Self { arm: Arm::from_urdf_str(text, base, tip).py_err()? })
        })
    }

    #[getter]
    fn n_joints(&self) -> usize {
        self.arm.n_dof()
    }

    #[getter]
    fn base_link(&self) -> String {
        self.arm.chain().base().to_string()
    }

    #[getter]
    fn tip_link(&self) -> String {
        self.arm.chain().tip().to_string()
    }

    /// True when the closed-form (arm-angle, thesis) solvers apply.
    #[getter]
    fn has_closed_form(&self) -> bool {
        self.arm.srs().is_some()
    }

    /// (shoulder-to-elbow, elbow-to-wrist) lengths in metres, or None.
    #[getter]
    fn srs_lengths(&self) -> Option<(f64, f64)> {
        self.arm.srs().map(ik::srs::SrsModel::lengths)
    }

    /// (lower, upper, velocity) limits of the movable joints.
    fn limits<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let c = self.arm.chain();
        (PyArray1::from_vec(py, c.lower()), PyArray1::from_vec(py, c.upper()), PyArray1::from_vec(py, c.velocity()))
    }

    /// Joint records; `folded=True`: movable joints only with fixed joints folded into the next
    /// origin, plus the tail transform (last joint frame -> tool); `folded=False`: every joint as
    /// in the URDF and an identity tail.
    fn joints<'py>(&self, py: Python<'py>, folded: bool) -> PyResult<(Vec<JointTuple<'py>>, Bound<'py, PyArray2<f64>>)> {
        crate::errors::guard(|| {
            let (joints, tail) = if folded {
                self.arm.chain().folded()
            } else {
                (self.arm.chain().joints().to_vec(), Isometry3::identity())
            };
            let mut out = Vec::with_capacity(joints.len());
            for j in joints {
                out.push((
                    j.name.clone(),
                    j.kind.as_str(),
                    mat4(py, &j.origin.to_homogeneous())?,
                    PyArray1::from_vec(py, j.axis.into_inner().as_slice().to_vec()),
                    j.lower,
                    j.upper,
                    j.velocity,
                ));
            }
            Ok((out, mat4(py, &tail.to_homogeneous())?))
        })
    }

    /// Tool pose (4, 4) at `q`.
    fn fk<'py>(&self, py: Python<'py>, q: PyReadonlyArray1<'_, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        crate::errors::guard(|| {
            let m = self.arm.fk(q_of(&self.arm, "q", &q)?).py_err()?;
            mat4(py, &m)
        })
    }

    /// Frames (J, 4, 4) of every joint's child link (URDF joints, fixed included).
    fn link_frames<'py>(&self, py: Python<'py>, q: PyReadonlyArray1<'_, f64>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        crate::errors::guard(|| {
            let frames = self.arm.link_frames(q_of(&self.arm, "q", &q)?).py_err()?;
            let n = frames.len();
            let mut v = Vec::with_capacity(n * 16);
            for m in &frames {
                for r in 0..4 {
                    for c in 0..4 {
                        v.push(m[(r, c)]);
                    }
                }
            }
            PyArray1::from_vec(py, v).reshape([n, 4, 4])
        })
    }

    /// Tool poses (B, 4, 4) of configurations (B, n).
    fn fk_batch<'py>(&self, py: Python<'py>, qs: PyReadonlyArray2<'_, f64>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        crate::errors::guard(|| {
            let shape = qs.shape();
            if shape[1] != self.arm.n_dof() {
                return Err(invalid_input(format!("Q must have shape (B, {}), got {shape:?}", self.arm.n_dof())));
            }
            let s = qs.as_slice().map_err(|_| invalid_input("Q must be C-contiguous"))?;
            let arm = &self.arm;
            let out = py.detach(|| arm.fk_batch(s)).py_err()?;
            PyArray1::from_vec(py, out).reshape([shape[0], 4, 4])
        })
    }

    /// Geometric Jacobian (6, n): linear rows, then angular rows (base frame).
    fn jacobian<'py>(&self, py: Python<'py>, q: PyReadonlyArray1<'_, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        crate::errors::guard(|| {
            let j = self.arm.jacobian(q_of(&self.arm, "q", &q)?).py_err()?;
            let n = j.ncols();
            let v: Vec<f64> = (0..6).flat_map(|r| (0..n).map(move |c| (r, c))).map(|(r, c)| j[(r, c)]).collect();
            PyArray1::from_vec(py, v).reshape([6, n])
        })
    }

    /// IK of one pose (raises Unreachable).
    #[pyo3(signature = (pose, method, q_ref=None))]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        pose: PyReadonlyArray2<'_, f64>,
        method: &str,
        q_ref: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        crate::errors::guard(|| {
            let shape = pose.shape();
            if shape != [4, 4] {
                return Err(invalid_input(format!("a pose must be a (4, 4) matrix, got shape {shape:?}")));
            }
            let flat = pose.as_slice().map_err(|_| invalid_input("the pose must be C-contiguous"))?;
            let t = Matrix4::from_row_slice(flat);
            let m = method_of(method)?;
            let r = match &q_ref {
                Some(a) => Some(q_of(&self.arm, "q_ref", a)?),
                None => None,
            };
            let arm = &self.arm;
            let q = if m == Method::Numeric {
                py.detach(|| arm.ik_matrix(&t, m, r))
            } else {
                arm.ik_matrix(&t, m, r)
            }
            .py_err()?;
            Ok(PyArray1::from_vec(py, q))
        })
    }

    /// IK of many poses: (Q (B, n) with NaN rows where unreachable, ok (B,)).
    #[pyo3(signature = (poses, method, q_ref=None))]
    fn ik_batch<'py>(
        &self,
        py: Python<'py>,
        poses: PyReadonlyArray3<'_, f64>,
        method: &str,
        q_ref: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<bool>>)> {
        crate::errors::guard(|| {
            let shape = poses.shape();
            if shape[1] != 4 || shape[2] != 4 {
                return Err(invalid_input(format!("poses must have shape (B, 4, 4), got {shape:?}")));
            }
            let flat = poses.as_slice().map_err(|_| invalid_input("poses must be C-contiguous"))?;
            let m = method_of(method)?;
            let r = match &q_ref {
                Some(a) => Some(q_of(&self.arm, "q_ref", a)?),
                None => None,
            };
            let arm = &self.arm;
            let (q, ok) = py.detach(|| arm.ik_batch_matrices(flat, m, r)).py_err()?;
            let b = shape[0];
            Ok((PyArray1::from_vec(py, q).reshape([b, arm.n_dof()])?, PyArray1::from_vec(py, ok)))
        })
    }

    /// Path IK: (q (N, n), ok (N,), discontinuities (K,), step_ratio (N,)).
    #[pyo3(signature = (poses, q_start=None, dt=None, max_step=0.2, method="arm_angle"))]
    #[allow(clippy::type_complexity)]
    fn ik_path<'py>(
        &self,
        py: Python<'py>,
        poses: PyReadonlyArray3<'_, f64>,
        q_start: Option<PyReadonlyArray1<'_, f64>>,
        dt: Option<f64>,
        max_step: f64,
        method: &str,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<i64>>,
        Bound<'py, PyArray1<f64>>,
    )> {
        crate::errors::guard(|| {
            let ts = poses_of(&poses)?;
            let opts = PathOptions { dt, max_step, method: method_of(method)? };
            let r = match &q_start {
                Some(a) => Some(q_of(&self.arm, "q_start", a)?),
                None => None,
            };
            let arm = &self.arm;
            let path = py.detach(|| ik::ik_path(arm, &ts, r, &opts)).py_err()?;
            let n = ts.len();
            Ok((
                PyArray1::from_vec(py, path.q).reshape([n, arm.n_dof()])?,
                PyArray1::from_vec(py, path.ok),
                PyArray1::from_vec(py, path.discontinuities.into_iter().map(|i| i as i64).collect()),
                PyArray1::from_vec(py, path.step_ratio),
            ))
        })
    }

    /// Arm angle (rad) of configuration `q` (closed-form arms only).
    fn arm_angle(&self, q: PyReadonlyArray1<'_, f64>) -> PyResult<f64> {
        crate::errors::guard(|| {
            let s = self
                .arm
                .srs()
                .ok_or_else(|| crate::errors::invalid_parameter("the arm has no closed form (not S-R-S)"))?;
            let q = q_of(&self.arm, "q", &q)?;
            self.arm.chain().check_q(q).py_err()?;
            let q7: &[f64; 7] = q.try_into().map_err(|_| invalid_input("q must have 7 values"))?;
            Ok(s.arm_angle(q7))
        })
    }

    /// Every thesis-solver branch (K, 7) within the limits (joint 3 = 0, joint 4 > 0).
    fn thesis_branches<'py>(&self, py: Python<'py>, pose: PyReadonlyArray2<'_, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        crate::errors::guard(|| {
            let s = self
                .arm
                .srs()
                .ok_or_else(|| crate::errors::invalid_parameter("the arm has no closed form (not S-R-S)"))?;
            let t = pose_of(&pose)?;
            let r = t.rotation.to_rotation_matrix().into_inner();
            let b = s.thesis_branches(&r, &t.translation.vector, None).py_err()?;
            let k = b.len();
            PyArray1::from_vec(py, b.into_iter().flatten().collect()).reshape([k, 7])
        })
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<IkArm>()?;
    Ok(())
}
