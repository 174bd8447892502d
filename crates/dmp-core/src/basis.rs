//! Normalised Gaussian basis functions over the phase.

use crate::canonical::CanonicalSystem;
use crate::error::{Error, Result};

/// Beyond `h (s − c)² > CUTOFF` a basis function is below `e^−36 ≈ 2e−16` of its peak and is
/// skipped: the sum is unchanged at double precision and each phase touches only a few functions.
const CUTOFF: f64 = 36.0;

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
        let (mut lo, mut hi) = (n, 0);
        let mut sum = 0.0;
        for i in 0..n {
            let d = s - self.centres[i];
            let arg = self.widths[i] * d * d;
            if arg <= CUTOFF {
                let psi = (-arg).exp();
                out[i] = psi;
                sum += psi;
                lo = lo.min(i);
                hi = i + 1;
            } else {
                out[i] = 0.0;
            }
        }
        if sum < 1e-300 {
            let nearest = if s >= self.centres[0] { 0 } else { n - 1 };
            out[nearest] = 1.0;
            return (nearest, nearest + 1);
        }
        let inv = 1.0 / sum;
        for value in &mut out[lo..hi] {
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
            assert!(out[..lo].iter().chain(&out[hi..]).all(|&v| v == 0.0));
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
