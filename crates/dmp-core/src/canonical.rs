//! The canonical system `τ ṡ = −α s`, whose phase `s` drives every DMP.

/// Phase decay constant that leaves `s(τ) = 0.01`: `α = ln 100`.
pub const DEFAULT_ALPHA: f64 = 4.605_170_185_988_091;

/// Canonical system `τ ṡ = −α s` with `s(0) = 1`, so `s(t) = exp(−α t / τ)`.
///
/// `τ` is the movement duration in seconds; the phase replaces time so that one set of weights
/// serves every duration (temporal scaling).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CanonicalSystem {
    /// Decay constant α (dimensionless, > 0).
    pub alpha: f64,
}

impl Default for CanonicalSystem {
    fn default() -> Self {
        Self { alpha: DEFAULT_ALPHA }
    }
}

impl CanonicalSystem {
    /// Phase at time `t` (seconds from the movement start) for duration `tau` (seconds).
    #[must_use]
    #[inline]
    pub fn phase(&self, t: f64, tau: f64) -> f64 {
        (-self.alpha * t / tau).exp()
    }

    /// Phases `s(t_n)` on the uniform grid `t_n = n·dt`, `n = 0..n_steps`, computed by the exact
    /// recurrence `s_{n+1} = s_n · exp(−α dt / τ)` (one `exp` for the whole grid).
    #[must_use]
    pub fn phases_uniform(&self, n_steps: usize, dt: f64, tau: f64) -> Vec<f64> {
        let ratio = (-self.alpha * dt / tau).exp();
        let mut phases = Vec::with_capacity(n_steps);
        let mut s = 1.0;
        for n in 0..n_steps {
            // Re-anchor every 64 steps so rounding does not accumulate over long rollouts.
            if n % 64 == 0 {
                s = self.phase(n as f64 * dt, tau);
            }
            phases.push(s);
            s *= ratio;
        }
        phases
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phase_ends_at_one_percent() {
        let cs = CanonicalSystem::default();
        assert!((cs.phase(2.0, 2.0) - 0.01).abs() < 1e-12);
        assert_eq!(cs.phase(0.0, 2.0), 1.0);
    }

    #[test]
    fn uniform_grid_matches_closed_form() {
        let cs = CanonicalSystem { alpha: 3.0 };
        let phases = cs.phases_uniform(1001, 0.01, 10.0);
        for (n, s) in phases.iter().enumerate() {
            assert!((s - cs.phase(n as f64 * 0.01, 10.0)).abs() < 1e-14);
        }
    }
}
