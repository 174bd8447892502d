//! Classes over `dmp-core` (the private `_core.Dmp*` layer under `manualbot.dmp`).
//!
//! Arrays cross as C-contiguous float64 (the Python layer makes them so); results come back as
//! new numpy arrays owning the Rust buffers. Fits and rollouts run with the GIL released.

use dmp_core::{
    CartesianDmp, Demonstration, Dmp, DmpConfig, DmpSequence, Execution, Formulation, ObstacleAvoidance,
    PoseRolloutOptions, RolloutOptions, Trajectory,
};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::{Arc, Mutex, PoisonError};

use crate::errors::{ResultExt, invalid_input};

fn slice1<'a>(name: &str, a: &'a PyReadonlyArray1<'_, f64>) -> PyResult<&'a [f64]> {
    a.as_slice().map_err(|_| invalid_input(format!("{name} must be C-contiguous")))
}

/// A row-major `(N, cols)` slice; `cols = None` accepts any width.
fn slice2<'a>(name: &str, a: &'a PyReadonlyArray2<'_, f64>, cols: Option<usize>) -> PyResult<(&'a [f64], usize, usize)> {
    let shape = a.shape();
    if let Some(c) = cols {
        if shape[1] != c {
            return Err(invalid_input(format!("{name} must have shape (N, {c}), got ({}, {})", shape[0], shape[1])));
        }
    }
    let s = a.as_slice().map_err(|_| invalid_input(format!("{name} must be C-contiguous")))?;
    Ok((s, shape[0], shape[1]))
}

fn array2(py: Python<'_>, v: Vec<f64>, cols: usize) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let rows = if cols == 0 { 0 } else { v.len() / cols };
    PyArray1::from_vec(py, v).reshape([rows, cols])
}

fn trajectory_dict<'py>(py: Python<'py>, traj: Trajectory, dims: usize) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("t", PyArray1::from_vec(py, traj.t))?;
    d.set_item("y", array2(py, traj.y, dims)?)?;
    d.set_item("yd", array2(py, traj.yd, dims)?)?;
    d.set_item("ydd", array2(py, traj.ydd, dims)?)?;
    Ok(d)
}

fn obstacles_of(obstacles: Option<PyReadonlyArray2<'_, f64>>, gamma: f64, beta: f64) -> PyResult<Option<ObstacleAvoidance>> {
    let Some(o) = obstacles else { return Ok(None) };
    let (s, _, _) = slice2("obstacles", &o, Some(3))?;
    let mut avoid = ObstacleAvoidance::new(s.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
    avoid.gamma = gamma;
    avoid.beta = beta;
    Ok(Some(avoid))
}

fn quat_of(name: &str, q: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<Option<[f64; 4]>> {
    let Some(q) = q else { return Ok(None) };
    let s = slice1(name, &q)?;
    if s.len() != 4 {
        return Err(invalid_input(format!("{name} must be a quaternion (w, x, y, z), got {} values", s.len())));
    }
    Ok(Some([s[0], s[1], s[2], s[3]]))
}

fn vec_of(name: &str, a: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<Option<Vec<f64>>> {
    a.map(|a| slice1(name, &a).map(<[f64]>::to_vec)).transpose()
}

#[allow(clippy::too_many_arguments)]
fn config_of(n_dims: usize, n_basis: usize, formulation: &str, k: f64, d: Option<f64>, alpha: f64, goal_alpha: f64) -> PyResult<DmpConfig> {
    let formulation = formulation.parse::<Formulation>().py_err()?;
    let mut cfg = DmpConfig::new(n_dims, n_basis);
    cfg.formulation = formulation;
    cfg.k = k;
    cfg.d = d.unwrap_or(2.0 * k.abs().sqrt());
    cfg.alpha = alpha;
    cfg.goal_alpha = goal_alpha;
    Ok(cfg)
}

/// Multi-dimensional DMP (see `manualbot.dmp.DMP` for the documented face).
///
/// The fitted state is immutable and shared: a fit works on a copy and swaps it in, a rollout
/// takes a snapshot, so one thread may fit while others roll out (they see the old or the new
/// fit, never a half-written one) and no call ever meets a borrow conflict.
#[pyclass(module = "manualbot._core", name = "Dmp")]
pub struct PyDmp {
    state: Shared<Dmp>,
}

/// An immutable value shared by snapshots and replaced whole (see [`PyDmp`]).
struct Shared<T>(Mutex<Arc<T>>);

impl<T> Shared<T> {
    fn new(value: T) -> Self {
        Self(Mutex::new(Arc::new(value)))
    }

    /// The current value (a snapshot).
    fn get(&self) -> Arc<T> {
        Arc::clone(&self.0.lock().unwrap_or_else(PoisonError::into_inner))
    }

    fn set(&self, value: T) {
        *self.0.lock().unwrap_or_else(PoisonError::into_inner) = Arc::new(value);
    }
}

/// The Python classes holding a [`Shared`] value.
trait FromState<T> {
    fn from_state(value: T) -> Self;
}

impl FromState<Dmp> for PyDmp {
    fn from_state(value: Dmp) -> Self {
        Self { state: Shared::new(value) }
    }
}

impl FromState<CartesianDmp> for PyCartesianDmp {
    fn from_state(value: CartesianDmp) -> Self {
        Self { state: Shared::new(value) }
    }
}

impl Clone for PyDmp {
    fn clone(&self) -> Self {
        Self::from_state(Dmp::clone(&self.state.get()))
    }
}

#[pymethods]
impl PyDmp {
    #[new]
    #[pyo3(signature = (n_dims, n_basis, formulation, k, d, alpha, goal_alpha))]
    fn new(n_dims: usize, n_basis: usize, formulation: &str, k: f64, d: Option<f64>, alpha: f64, goal_alpha: f64) -> PyResult<Self> {
        crate::errors::guard(|| {
            Ok(Self::from_state(Dmp::new(config_of(n_dims, n_basis, formulation, k, d, alpha, goal_alpha)?).py_err()?))
        })
    }

    /// Rebuilds a fitted DMP from stored parameters.
    #[staticmethod]
    #[allow(clippy::too_many_arguments)]
    fn from_parts(
        n_dims: usize,
        n_basis: usize,
        formulation: &str,
        k: f64,
        d: f64,
        alpha: f64,
        goal_alpha: f64,
        weights: PyReadonlyArray2<'_, f64>,
        start: PyReadonlyArray1<'_, f64>,
        goal: PyReadonlyArray1<'_, f64>,
        tau: f64,
        dt: f64,
    ) -> PyResult<Self> {
        crate::errors::guard(|| {
            let cfg = config_of(n_dims, n_basis, formulation, k, Some(d), alpha, goal_alpha)?;
            let (w, _, _) = slice2("weights", &weights, Some(n_dims))?;
            let inner = Dmp::from_parts(cfg, w.to_vec(), slice1("start", &start)?.to_vec(), slice1("goal", &goal)?.to_vec(), tau, dt).py_err()?;
            Ok(Self::from_state(inner))
        })
    }

    /// Fits to demonstrations: a list of `(t, Y, Yd or None, Ydd or None)`.
    fn fit_many(&self, py: Python<'_>, demos: Vec<(PyReadonlyArray1<'_, f64>, PyReadonlyArray2<'_, f64>, Option<PyReadonlyArray2<'_, f64>>, Option<PyReadonlyArray2<'_, f64>>)>) -> PyResult<()> {
        crate::errors::guard(|| {
            let nd = self.state.get().config().n_dims;
            let mut views = Vec::with_capacity(demos.len());
            for (t, y, yd, ydd) in &demos {
                let t = slice1("t", t)?;
                let (y, rows, cols) = slice2("Y", y, None)?;
                if cols != nd || rows != t.len() {
                    return Err(crate::errors::error(
                        crate::errors::ErrorClass::InvalidDemonstration,
                        format!("Y must have shape ({}, {nd}) to match t and n_dims, got ({rows}, {cols})", t.len()),
                    ));
                }
                let yd = yd.as_ref().map(|a| slice2("Yd", a, Some(nd)).map(|s| s.0)).transpose()?;
                let ydd = ydd.as_ref().map(|a| slice2("Ydd", a, Some(nd)).map(|s| s.0)).transpose()?;
                views.push(Demonstration { t, y, yd, ydd });
            }
            let mut next = Dmp::clone(&self.state.get());
            py.detach(|| next.fit_many(&views)).py_err()?;
            self.state.set(next);
            Ok(())
        })
    }

    #[pyo3(signature = (start=None, goal=None, tau=None, dt=None, tail=0.0, obstacles=None, gamma=1000.0, beta=6.366197723675814))]
    #[allow(clippy::too_many_arguments)]
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        start: Option<PyReadonlyArray1<'_, f64>>,
        goal: Option<PyReadonlyArray1<'_, f64>>,
        tau: Option<f64>,
        dt: Option<f64>,
        tail: f64,
        obstacles: Option<PyReadonlyArray2<'_, f64>>,
        gamma: f64,
        beta: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        crate::errors::guard(|| {
            let options = RolloutOptions {
                start: vec_of("start", start)?,
                goal: vec_of("goal", goal)?,
                tau,
                dt,
                tail,
                obstacles: obstacles_of(obstacles, gamma, beta)?,
            };
            let inner = self.state.get();
            let traj = py.detach(|| inner.rollout(&options)).py_err()?;
            trajectory_dict(py, traj, self.state.get().config().n_dims)
        })
    }

    #[pyo3(signature = (goals, start=None, tau=None, dt=None, tail=0.0))]
    fn rollout_batch<'py>(
        &self,
        py: Python<'py>,
        goals: PyReadonlyArray2<'_, f64>,
        start: Option<PyReadonlyArray1<'_, f64>>,
        tau: Option<f64>,
        dt: Option<f64>,
        tail: f64,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        crate::errors::guard(|| {
            let nd = self.state.get().config().n_dims;
            let (g, b, _) = slice2("goals", &goals, Some(nd))?;
            let options = RolloutOptions { start: vec_of("start", start)?, goal: None, tau, dt, tail, obstacles: None };
            let inner = self.state.get();
            let (out, n) = py.detach(|| inner.rollout_batch(g, &options)).py_err()?;
            PyArray1::from_vec(py, out).reshape([b, n, nd])
        })
    }

    #[pyo3(signature = (start=None, goal=None, tau=None, obstacles=None, gamma=1000.0, beta=6.366197723675814))]
    fn start_execution(
        &self,
        start: Option<PyReadonlyArray1<'_, f64>>,
        goal: Option<PyReadonlyArray1<'_, f64>>,
        tau: Option<f64>,
        obstacles: Option<PyReadonlyArray2<'_, f64>>,
        gamma: f64,
        beta: f64,
    ) -> PyResult<PyExecution> {
        crate::errors::guard(|| {
            let options = RolloutOptions {
                start: vec_of("start", start)?,
                goal: vec_of("goal", goal)?,
                tau,
                dt: None,
                tail: 0.0,
                obstacles: obstacles_of(obstacles, gamma, beta)?,
            };
            Ok(PyExecution { inner: self.state.get().start_execution(&options).py_err()? })
        })
    }

    /// Learned forcing term at the given phases, `(len(s), n_dims)`.
    fn forcing<'py>(&self, py: Python<'py>, s: PyReadonlyArray1<'_, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        crate::errors::guard(|| {
            if !self.state.get().is_fitted() {
                return Err(dmp_core::Error::NotFitted).py_err();
            }
            let s = slice1("s", &s)?;
            array2(py, self.state.get().forcing_at(s), self.state.get().config().n_dims)
        })
    }

    #[getter]
    fn n_dims(&self) -> usize {
        self.state.get().config().n_dims
    }
    #[getter]
    fn n_basis(&self) -> usize {
        self.state.get().config().n_basis
    }
    #[getter]
    fn formulation(&self) -> &'static str {
        self.state.get().config().formulation.name()
    }
    #[getter]
    #[allow(non_snake_case)]
    fn K(&self) -> f64 {
        self.state.get().config().k
    }
    #[getter]
    #[allow(non_snake_case)]
    fn D(&self) -> f64 {
        self.state.get().config().d
    }
    #[getter]
    fn alpha(&self) -> f64 {
        self.state.get().config().alpha
    }
    #[getter]
    fn goal_alpha(&self) -> f64 {
        self.state.get().config().goal_alpha
    }
    #[getter]
    fn is_fitted(&self) -> bool {
        self.state.get().is_fitted()
    }
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        crate::errors::guard(|| {
            array2(py, self.state.get().weights().to_vec(), self.state.get().config().n_dims)
        })
    }
    #[getter]
    fn start<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.state.get().start().to_vec())
    }
    #[getter]
    fn goal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.state.get().goal().to_vec())
    }
    #[getter]
    fn tau(&self) -> f64 {
        self.state.get().tau()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.state.get().dt()
    }
    #[getter]
    fn centres<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.state.get().basis().centres().to_vec())
    }
    #[getter]
    fn widths<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.state.get().basis().widths().to_vec())
    }
}

/// Step-by-step execution of a DMP.
#[pyclass(module = "manualbot._core", name = "Execution")]
pub struct PyExecution {
    inner: Execution,
}

#[pymethods]
impl PyExecution {
    /// Advances `dt` seconds; `goal` (optional) is requested first.
    #[pyo3(signature = (dt, goal=None))]
    fn step(&mut self, dt: f64, goal: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<()> {
        crate::errors::guard(|| {
            if let Some(goal) = goal {
                self.inner.set_goal(slice1("goal", &goal)?).py_err()?;
            }
            self.inner.step(dt).py_err()
        })
    }

    /// Advances `n_steps` steps of `dt` seconds; returns `(t, y, yd, ydd)` of every new sample.
    fn run<'py>(&mut self, py: Python<'py>, dt: f64, n_steps: usize) -> PyResult<Bound<'py, PyDict>> {
        crate::errors::guard(|| {
            let nd = self.inner.x.len();
            dmp_core::limits::check_rollout_size(n_steps, nd).py_err()?;
            let mut traj = Trajectory::default();
            for _ in 0..n_steps {
                self.inner.step(dt).py_err()?;
                traj.t.push(self.inner.t);
                traj.y.extend_from_slice(&self.inner.x);
                traj.yd.extend_from_slice(&self.inner.xd);
                traj.ydd.extend_from_slice(&self.inner.xdd);
            }
            trajectory_dict(py, traj, nd)
        })
    }

    #[getter]
    fn t(&self) -> f64 {
        self.inner.t
    }
    #[getter]
    fn phase(&self) -> f64 {
        self.inner.phase()
    }
    #[getter]
    fn tau(&self) -> f64 {
        self.inner.tau()
    }
    #[getter]
    fn y<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.x.clone())
    }
    #[getter]
    fn yd<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.xd.clone())
    }
    #[getter]
    fn ydd<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.xdd.clone())
    }
    #[getter]
    fn goal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.goal.clone())
    }
    #[getter]
    fn goal_target<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.goal_target.clone())
    }
}

/// Cartesian DMP: position plus unit-quaternion orientation (shared immutable state, as
/// [`PyDmp`]).
#[pyclass(module = "manualbot._core", name = "CartesianDmp")]
pub struct PyCartesianDmp {
    state: Shared<CartesianDmp>,
}


#[pymethods]
impl PyCartesianDmp {
    #[new]
    #[pyo3(signature = (n_basis, k, d, alpha, goal_alpha))]
    fn new(n_basis: usize, k: f64, d: Option<f64>, alpha: f64, goal_alpha: f64) -> PyResult<Self> {
        crate::errors::guard(|| {
            Ok(Self::from_state(CartesianDmp::new(config_of(3, n_basis, "pastor", k, d, alpha, goal_alpha)?).py_err()?))
        })
    }

    #[staticmethod]
    fn from_parts(position: PyRef<'_, PyDmp>, orientation_weights: PyReadonlyArray2<'_, f64>, q_start: PyReadonlyArray1<'_, f64>, q_goal: PyReadonlyArray1<'_, f64>) -> PyResult<Self> {
        crate::errors::guard(|| {
            let (w, _, _) = slice2("orientation_weights", &orientation_weights, Some(3))?;
            let q0 = quat_of("q_start", Some(q_start))?.unwrap_or([1.0, 0.0, 0.0, 0.0]);
            let qg = quat_of("q_goal", Some(q_goal))?.unwrap_or([1.0, 0.0, 0.0, 0.0]);
            Ok(Self::from_state(CartesianDmp::from_parts(Dmp::clone(&position.state.get()), w.to_vec(), q0, qg).py_err()?))
        })
    }

    fn fit(&self, py: Python<'_>, t: PyReadonlyArray1<'_, f64>, p: PyReadonlyArray2<'_, f64>, q: PyReadonlyArray2<'_, f64>) -> PyResult<()> {
        crate::errors::guard(|| {
            let t = slice1("t", &t)?;
            let (p, _, _) = slice2("P", &p, Some(3))?;
            let (q, _, _) = slice2("Q", &q, Some(4))?;
            let mut next = CartesianDmp::clone(&self.state.get());
            py.detach(|| next.fit(t, p, q)).py_err()?;
            self.state.set(next);
            Ok(())
        })
    }

    #[pyo3(signature = (start=None, goal=None, q_start=None, q_goal=None, tau=None, dt=None, tail=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        start: Option<PyReadonlyArray1<'_, f64>>,
        goal: Option<PyReadonlyArray1<'_, f64>>,
        q_start: Option<PyReadonlyArray1<'_, f64>>,
        q_goal: Option<PyReadonlyArray1<'_, f64>>,
        tau: Option<f64>,
        dt: Option<f64>,
        tail: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        crate::errors::guard(|| {
            let options = PoseRolloutOptions {
                position: RolloutOptions { start: vec_of("start", start)?, goal: vec_of("goal", goal)?, tau, dt, tail, obstacles: None },
                q_start: quat_of("q_start", q_start)?,
                q_goal: quat_of("q_goal", q_goal)?,
            };
            let inner = self.state.get();
            let out = py.detach(|| inner.rollout(&options)).py_err()?;
            let d = trajectory_dict(py, out.position, 3)?;
            d.set_item("q", array2(py, out.quaternions, 4)?)?;
            d.set_item("omega", array2(py, out.omega, 3)?)?;
            d.set_item("omega_dot", array2(py, out.omega_dot, 3)?)?;
            Ok(d)
        })
    }

    #[getter]
    fn position(&self) -> PyDmp {
        PyDmp::from_state(self.state.get().position().clone())
    }
    #[getter]
    fn orientation_weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        crate::errors::guard(|| {
            array2(py, self.state.get().orientation_weights().to_vec(), 3)
        })
    }
    #[getter]
    fn q_start<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.state.get().orientation_start_goal().0.to_vec())
    }
    #[getter]
    fn q_goal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.state.get().orientation_start_goal().1.to_vec())
    }
}

/// Rolls out a sequence of DMPs joined at rest; returns the trajectory and the joint indices.
#[pyfunction]
#[pyo3(signature = (dmps, start, goals, taus, dt, max_tail))]
fn _dmp_sequence_rollout<'py>(
    py: Python<'py>,
    dmps: Vec<PyRef<'_, PyDmp>>,
    start: Option<PyReadonlyArray1<'_, f64>>,
    goals: Vec<Option<PyReadonlyArray1<'_, f64>>>,
    taus: Vec<Option<f64>>,
    dt: f64,
    max_tail: f64,
) -> PyResult<(Bound<'py, PyDict>, Vec<usize>)> {
    crate::errors::guard(|| {
        let sequence = DmpSequence::new(dmps.iter().map(|d| Dmp::clone(&d.state.get())).collect()).py_err()?;
        let nd = sequence.dmps()[0].config().n_dims;
        let start = vec_of("start", start)?;
        let goals: Vec<Option<Vec<f64>>> = goals.into_iter().enumerate().map(|(i, g)| vec_of(&format!("goals[{i}]"), g)).collect::<PyResult<_>>()?;
        let (traj, joints) = py.detach(|| sequence.rollout(start, &goals, &taus, dt, max_tail)).py_err()?;
        Ok((trajectory_dict(py, traj, nd)?, joints))
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyDmp>()?;
    m.add_class::<PyExecution>()?;
    m.add_class::<PyCartesianDmp>()?;
    m.add_function(wrap_pyfunction!(_dmp_sequence_rollout, m)?)?;
    Ok(())
}
