//! The parameters of a DMP that stay fixed across fits, and their defaults.

use crate::canonical::DEFAULT_ALPHA;
use crate::error::{Error, Result};
use crate::formulation::Formulation;
use crate::validate::check_positive;

/// Default stiffness `K` (damping `D = 2√K`, critically damped).
pub const DEFAULT_K: f64 = 100.0;
/// Default goal-filter rate for online goal changes (`τ ġ = α_g (g_new − g)`).
pub const DEFAULT_GOAL_ALPHA: f64 = 4.0;

/// Parameters of a DMP that stay fixed across fits.
#[derive(Debug, Clone, PartialEq)]
pub struct DmpConfig {
    /// Number of dimensions `D ≥ 1`.
    pub n_dims: usize,
    /// Number of Gaussian basis functions `≥ 1`, shared by every dimension.
    pub n_basis: usize,
    /// Transformation system.
    pub formulation: Formulation,
    /// Stiffness `K` (> 0, in units of 1/τ²).
    pub k: f64,
    /// Damping `D` (> 0, in units of 1/τ); `2√K` is critical damping.
    pub d: f64,
    /// Canonical-system decay `α` (> 0).
    pub alpha: f64,
    /// Goal-filter rate `α_g` (≥ 0; 0 makes goal changes take effect at once).
    pub goal_alpha: f64,
}

impl DmpConfig {
    /// Defaults: Pastor form, `K = 100`, `D = 20`, `α = ln 100`, `α_g = 4`.
    #[must_use]
    pub fn new(n_dims: usize, n_basis: usize) -> Self {
        Self {
            n_dims,
            n_basis,
            formulation: Formulation::Pastor,
            k: DEFAULT_K,
            d: 2.0 * DEFAULT_K.sqrt(),
            alpha: DEFAULT_ALPHA,
            goal_alpha: DEFAULT_GOAL_ALPHA,
        }
    }

    pub(crate) fn validate(&self) -> Result<()> {
        if self.n_dims < 1 {
            return Err(Error::InvalidParameter(format!("n_dims must be >= 1, got {}", self.n_dims)));
        }
        if self.n_basis < 1 {
            return Err(Error::InvalidParameter(format!("n_basis must be >= 1, got {}", self.n_basis)));
        }
        crate::limits::check_count("n_dims", self.n_dims, crate::limits::MAX_DIMS)?;
        crate::limits::check_count("n_basis", self.n_basis, crate::limits::MAX_BASIS)?;
        check_positive("K", self.k)?;
        check_positive("D", self.d)?;
        check_positive("alpha", self.alpha)?;
        if !(self.goal_alpha.is_finite() && self.goal_alpha >= 0.0) {
            return Err(Error::InvalidParameter(format!(
                "goal_alpha must be finite and >= 0, got {}",
                self.goal_alpha
            )));
        }
        Ok(())
    }
}
