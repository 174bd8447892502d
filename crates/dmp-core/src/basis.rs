//! Normalised Gaussian basis functions over the phase.

use crate::canonical::CanonicalSystem;
use crate::error::{Error, Result};

/// Beyond `h (s − c)² > CUTOFF` a basis function is below `e^−25 ≈ 1.4e−11` of its peak and is
/// skipped (fit and rollout skip the same ones, so they stay consistent): each phase then touches
/// about ten functions instead of all of them.
const CUTOFF: f64 = 25.0;

use crate::fastexp::exp_neg;

/// `n` Gaussians `ψᵢ(s) = exp(−hᵢ (s − cᵢ)²)`, normalised so that `Σᵢ ψᵢ(s) / Σⱼ ψⱼ(s)` = 1.
///
/// Centres are spaced evenly in *time*: `cᵢ = exp(−α i / (n − 1))`, i.e. the phase at
/// `t = i τ / (n − 1)`. Widths follow the spacing: `hᵢ = 1 / (cᵢ₊₁ − cᵢ)²` (the last copies the
/// one before), so neighbouring functions cross at `e^{−1/4}` of their peak — about the same
/// overlap in time everywhere, however the phase compresses towards the end.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianBasis {
    centres: Vec<f64>,
    widths: Vec<f64>,
}

impl GaussianBasis {
    /// Builds `n_basis ≥ 1` functions for the canonical system `cs`.
    pub fn new(n_basis: usize, cs: &CanonicalSystem) -> Result<Self> {
        if n_basis < 1 {
            return Err(Error::InvalidParameter(format!("n_basis must be >= 1, got {n_basis}")));
        }
        if !(cs.alpha.is_finite() && cs.alpha > 0.0) {
            return Err(Error::InvalidParameter(format!(
                "alpha must be finite and > 0, got {}",
                cs.alpha
            )));
        }
        if n_basis == 1 {
            // One function centred mid-movement, as wide as the whole phase range.
            let spread = 1.0 - (-cs.alpha).exp();
            return Ok(Self {
                centres: vec![(-cs.alpha * 0.5).exp()],
                widths: vec![1.0 / (spread * spread)],
            });
        }
        let last = (n_basis - 1) as f64;
        let centres: Vec<f64> = (0..n_basis).map(|i| (-cs.alpha * i as f64 / last).exp()).collect();
        let mut widths: Vec<f64> = centres
            .windows(2)
            .map(|pair| {
                let gap = pair[0] - pair[1];
                1.0 / (gap * gap)
            })
            .collect();
        widths.push(widths[widths.len() - 1]);
        Ok(Self { centres, widths })
    }

    /// Number of basis functions.
    #[must_use]
    pub fn len(&self) -> usize {
        self.centres.len()
    }

    /// Always false: a basis has at least one function.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.centres.is_empty()
    }

    /// Centres `cᵢ` (phase values, decreasing).
    #[must_use]
    pub fn centres(&self) -> &[f64] {
        &self.centres
    }

    /// Widths `hᵢ`.
    #[must_use]
    pub fn widths(&self) -> &[f64] {
        &self.widths
    }

    /// Writes the normalised activations `ψᵢ(s) / Σⱼ ψⱼ(s)` into `out` (length `len()`), and
    /// returns the index range `[lo, hi)` outside which they are zero.
    ///
    /// Past the outermost centres every function may be negligible; the nearest one then takes
    /// the whole weight, which is the limit of the normalised basis.
    pub fn activations(&self, s: f64, out: &mut [f64]) -> (usize, usize) {
        let n = self.centres.len();
        // Centres decrease; start at the nearest one and widen the window while the functions
        // are above the cut-off (their argument grows monotonically away from the nearest).
        let first_below = self.centres.partition_point(|&c| c > s);
        let nearest = if first_below == 0 {
            0
        } else if first_below == n || self.centres[first_below - 1] - s < s - self.centres[first_below] {
            first_below - 1
        } else {
            first_below
        };
        let arg = |i: usize| {
            let d = s - self.centres[i];
            self.widths[i] * d * d
        };
        if arg(nearest) > CUTOFF {
            // Far past the outermost centre: the nearest function takes the whole weight, which
            // is the limit of the normalised basis.
            out[nearest] = 1.0;
            return (nearest, nearest + 1);
        }
        let mut lo = nearest;
        while lo > 0 && arg(lo - 1) <= CUTOFF {
            lo -= 1;
        }
        let mut hi = nearest + 1;
        while hi < n && arg(hi) <= CUTOFF {
            hi += 1;
        }
        // Arguments first, then one straight pass of exponentials the compiler can vectorise.
        let window = &mut out[lo..hi];
        for ((o, c), h) in window.iter_mut().zip(&self.centres[lo..hi]).zip(&self.widths[lo..hi]) {
            let d = s - c;
            *o = -h * d * d;
        }
        let mut sum = 0.0;
        for o in window.iter_mut() {
            *o = exp_neg(*o);
            sum += *o;
        }
        let inv = 1.0 / sum;
        for value in window.iter_mut() {
            *value *= inv;
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn activations_partition_unity() {
        let basis = GaussianBasis::new(50, &CanonicalSystem::default()).unwrap();
        let mut out = vec![0.0; 50];
        for k in 0..=200 {
            let s = k as f64 / 200.0;
            let (lo, hi) = basis.activations(s, &mut out);
            let total: f64 = out[lo..hi].iter().sum();
            assert!((total - 1.0).abs() < 1e-12, "s={s} total={total}");
            // Everything outside the window is negligible.
            for i in (0..50).filter(|i| !(lo..hi).contains(i)) {
                let d = s - basis.centres()[i];
                assert!(basis.widths()[i] * d * d > CUTOFF);
            }
        }
    }

    #[test]
    fn rejects_zero_basis() {
        assert!(GaussianBasis::new(0, &CanonicalSystem::default()).is_err());
    }

    #[test]
    fn single_basis_is_constant() {
        let basis = GaussianBasis::new(1, &CanonicalSystem::default()).unwrap();
        let mut out = vec![0.0];
        basis.activations(0.3, &mut out);
        assert_eq!(out[0], 1.0);
    }
}
