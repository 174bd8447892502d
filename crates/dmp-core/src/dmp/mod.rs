//! A multi-dimensional DMP: fit from demonstrations, roll out, step online.
//!
//! The [`Dmp`] itself (its parameters and learned forcing term) is here; each job is a file:
//! [`config`] (the fixed parameters), [`fit`] (least squares from demonstrations), [`rollout`]
//! (whole trajectories, batches of goals) and [`execution`] (step by step, online goal changes).

pub mod config;
pub mod execution;
pub mod fit;
pub mod rollout;

pub use config::{DEFAULT_GOAL_ALPHA, DEFAULT_K, DmpConfig};
pub use execution::Execution;
pub use fit::Demonstration;
pub(crate) use fit::NormalEquations;
pub use rollout::{RolloutOptions, Trajectory, tail_gain};

use crate::basis::GaussianBasis;
use crate::canonical::CanonicalSystem;
use crate::error::{Error, Result};
use crate::validate::{check_finite, check_positive};

/// A Dynamic Movement Primitive over `D` dimensions with a shared basis.
#[derive(Debug, Clone)]
pub struct Dmp {
    config: DmpConfig,
    cs: CanonicalSystem,
    basis: GaussianBasis,
    /// Row-major `n_basis × n_dims`; empty until fitted.
    weights: Vec<f64>,
    start: Vec<f64>,
    goal: Vec<f64>,
    tau: f64,
    dt: f64,
}

impl Dmp {
    /// An unfitted DMP.
    pub fn new(config: DmpConfig) -> Result<Self> {
        config.validate()?;
        let cs = CanonicalSystem { alpha: config.alpha };
        let basis = GaussianBasis::new(config.n_basis, &cs)?;
        Ok(Self { config, cs, basis, weights: Vec::new(), start: Vec::new(), goal: Vec::new(), tau: 0.0, dt: 0.0 })
    }

    /// Rebuilds a fitted DMP from stored parameters (weights row-major `n_basis × n_dims`).
    pub fn from_parts(
        config: DmpConfig,
        weights: Vec<f64>,
        start: Vec<f64>,
        goal: Vec<f64>,
        tau: f64,
        dt: f64,
    ) -> Result<Self> {
        let mut dmp = Self::new(config)?;
        let (nb, nd) = (dmp.config.n_basis, dmp.config.n_dims);
        if weights.len() != nb * nd {
            return Err(Error::InvalidInput(format!(
                "weights: expected {nb} x {nd} = {} values, got {}",
                nb * nd,
                weights.len()
            )));
        }
        check_finite("weights", &weights)?;
        dmp.check_vector("start", &start)?;
        dmp.check_vector("goal", &goal)?;
        check_positive("tau", tau)?;
        check_positive("dt", dt)?;
        dmp.weights = weights;
        dmp.start = start;
        dmp.goal = goal;
        dmp.tau = tau;
        dmp.dt = dt;
        Ok(dmp)
    }

    /// The fixed configuration.
    #[must_use]
    pub fn config(&self) -> &DmpConfig {
        &self.config
    }

    /// The basis functions.
    #[must_use]
    pub fn basis(&self) -> &GaussianBasis {
        &self.basis
    }

    /// Whether `fit` has run.
    #[must_use]
    pub fn is_fitted(&self) -> bool {
        !self.weights.is_empty()
    }

    /// Weights, row-major `n_basis × n_dims` (empty before fitting).
    #[must_use]
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Start of the demonstration (mean over demonstrations for `fit_many`).
    #[must_use]
    pub fn start(&self) -> &[f64] {
        &self.start
    }

    /// Goal of the demonstration (mean over demonstrations for `fit_many`).
    #[must_use]
    pub fn goal(&self) -> &[f64] {
        &self.goal
    }

    /// Demonstrated duration in seconds.
    #[must_use]
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// Demonstrated mean sample spacing in seconds.
    #[must_use]
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The learned forcing term `f(s)` for every dimension, written into `out` (length D);
    /// `act` is scratch of length `n_basis`.
    #[inline]
    pub(crate) fn forcing(&self, s: f64, act: &mut [f64], out: &mut [f64]) {
        let nd = self.config.n_dims;
        let (lo, hi) = self.basis.activations(s, act);
        out.fill(0.0);
        for (a, row) in act[lo..hi].iter().zip(self.weights[lo * nd..hi * nd].chunks_exact(nd)) {
            let a = a * s;
            for (o, w) in out.iter_mut().zip(row) {
                *o += a * w;
            }
        }
    }

    /// Forcing term on the grid of `phases`, row-major `len × D`.
    pub fn forcing_at(&self, phases: &[f64]) -> Vec<f64> {
        let nd = self.config.n_dims;
        if phases.windows(2).all(|w| w[1] <= w[0]) {
            let mut out = self.basis.weighted_sum_monotone(phases, &self.weights, nd);
            for (row, s) in out.chunks_exact_mut(nd).zip(phases) {
                row.iter_mut().for_each(|v| *v *= s);
            }
            return out;
        }
        let mut act = vec![0.0; self.config.n_basis];
        let mut out = vec![0.0; phases.len() * nd];
        for (s, row) in phases.iter().zip(out.chunks_exact_mut(nd)) {
            self.forcing(*s, &mut act, row);
        }
        out
    }

    fn check_vector(&self, name: &str, v: &[f64]) -> Result<()> {
        if v.len() != self.config.n_dims {
            return Err(Error::InvalidInput(format!(
                "{name}: expected {} values (one per dimension), got {}",
                self.config.n_dims,
                v.len()
            )));
        }
        check_finite(name, v)
    }
}
