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

    /// The cut-off half-width of function `i` in phase: it is negligible where
    /// `|s − cᵢ| > radius(i)`.
    #[must_use]
    pub(crate) fn radius(&self, i: usize) -> f64 {
        (CUTOFF / self.widths[i]).sqrt()
    }

    /// `Σᵢ ψᵢ(s) wᵢ / Σᵢ ψᵢ(s)` for every phase of a non-increasing sequence (a time grid),
    /// row-major `len × nd`, with `weights` row-major `n_basis × nd`.
    ///
    /// Works function by function: each is active on one contiguous run of samples, so its
    /// exponentials form a straight loop the compiler vectorises, and the sums stay in cache.
    /// Gives the same values as [`Self::activations`] sample by sample.
    #[must_use]
    pub(crate) fn weighted_sum_monotone(&self, phases: &[f64], weights: &[f64], nd: usize) -> Vec<f64> {
        let n = phases.len();
        let mut num = vec![0.0; n * nd];
        let mut den = vec![0.0; n];
        let mut psi = vec![0.0; n];
        for (i, w) in weights.chunks_exact(nd).enumerate() {
            let (c, h, r) = (self.centres[i], self.widths[i], self.radius(i));
            // phases decrease: [first, last) is where |s − c| ≤ r.
            let first = phases.partition_point(|&s| s > c + r);
            let last = phases.partition_point(|&s| s >= c - r);
            if first >= last {
                continue;
            }
            let run = &mut psi[first..last];
            for (p, s) in run.iter_mut().zip(&phases[first..last]) {
                let d = s - c;
                // Same cut-off test as `activations` (argument ≤ CUTOFF), so both agree exactly.
                let arg = h * d * d;
                *p = if arg <= CUTOFF { exp_neg(-arg) } else { 0.0 };
            }
            for (k, p) in run.iter().enumerate() {
                den[first + k] += p;
            }
            for (row, p) in num[first * nd..last * nd].chunks_exact_mut(nd).zip(run.iter()) {
                for (acc, wd) in row.iter_mut().zip(w) {
                    *acc += p * wd;
                }
            }
        }
        for (k, (row, d)) in num.chunks_exact_mut(nd).zip(&den).enumerate() {
            if *d > 0.0 {
                let inv = 1.0 / d;
                row.iter_mut().for_each(|v| *v *= inv);
            } else {
                // No function within reach: the nearest takes the whole weight, as in `activations`.
                let nearest = if phases[k] >= self.centres[0] { 0 } else { self.centres.len() - 1 };
                row.copy_from_slice(&weights[nearest * nd..(nearest + 1) * nd]);
            }
        }
        num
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
    fn monotone_sum_matches_per_sample() {
        let basis = GaussianBasis::new(25, &CanonicalSystem::default()).unwrap();
        let nd = 3;
        let weights: Vec<f64> = (0..25 * nd).map(|k| (k as f64 * 0.37).sin() * 10.0).collect();
        // Includes phases past both ends of the centres (s > 1 cannot occur; s → 0 in the tail).
        let phases: Vec<f64> = (0..3000).map(|k| (-4.6 * 1.6 * k as f64 / 2999.0).exp()).collect();
        let fast = basis.weighted_sum_monotone(&phases, &weights, nd);
        let mut act = vec![0.0; 25];
        for (k, s) in phases.iter().enumerate() {
            let (lo, hi) = basis.activations(*s, &mut act);
            for j in 0..nd {
                let want: f64 = (lo..hi).map(|i| act[i] * weights[i * nd + j]).sum();
                let got = fast[k * nd + j];
                assert!((got - want).abs() <= 1e-12 * want.abs().max(1.0), "s={s} j={j}: {got} vs {want}");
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
