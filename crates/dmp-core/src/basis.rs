//! Normalised Gaussian basis functions over the phase.

use crate::canonical::CanonicalSystem;
use crate::error::{Error, Result};

/// Beyond `h (s − c)² > CUTOFF` a basis function is below `e^−25 ≈ 1.4e−11` of its peak and is
/// skipped (fit and rollout skip the same ones, so they stay consistent): each phase then touches
/// about ten functions instead of all of them.
const CUTOFF: f64 = 25.0;

use crate::fastexp::exp_neg;

/// Normalised activations of many phases in band form (see [`GaussianBasis::band_monotone`]).
#[derive(Debug, Clone)]
pub(crate) struct Band {
    lo: Vec<usize>,
    width: usize,
    values: Vec<f64>,
    n_basis: usize,
}

impl Band {
    /// First function index `lo` and the activations of functions `lo..lo + len` of sample `k`
    /// (entries past the last active function are zero).
    #[inline]
    pub(crate) fn row(&self, k: usize) -> (usize, &[f64]) {
        let lo = self.lo[k];
        let len = self.width.min(self.n_basis - lo);
        (lo, &self.values[k * self.width..k * self.width + len])
    }
}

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

    /// The normalised activations of every phase of a non-increasing sequence (a time grid), as
    /// a band: sample `n` has its non-zero activations for functions `lo[n]..lo[n] + width`.
    ///
    /// Works function by function: each is active on one contiguous run of samples, so its
    /// exponentials form a straight loop the compiler vectorises. Gives the same values as
    /// [`Self::activations`] sample by sample.
    #[must_use]
    pub(crate) fn band_monotone(&self, phases: &[f64]) -> Band {
        let n = phases.len();
        let nb = self.centres.len();
        // Runs of samples where each function is within its cut-off radius (phases decrease).
        let runs: Vec<(usize, usize)> = (0..nb)
            .map(|i| {
                let (c, r) = (self.centres[i], self.radius(i));
                (phases.partition_point(|&s| s > c + r), phases.partition_point(|&s| s >= c - r))
            })
            .collect();
        let mut lo = vec![usize::MAX; n];
        let mut count = vec![0usize; n];
        for (i, &(first, last)) in runs.iter().enumerate() {
            for k in first..last.max(first) {
                lo[k] = lo[k].min(i);
                count[k] += 1;
            }
        }
        let width = count.iter().copied().max().unwrap_or(1).max(1);
        // Padding stays −∞ so that its exponential is 0.
        let mut values = vec![f64::NEG_INFINITY; n * width];
        for (i, &(first, last)) in runs.iter().enumerate() {
            let (c, h) = (self.centres[i], self.widths[i]);
            for k in first..last.max(first) {
                let d = phases[k] - c;
                let arg = h * d * d;
                // Same cut-off test as `activations` (argument ≤ CUTOFF), so both agree exactly.
                values[k * width + (i - lo[k])] = if arg <= CUTOFF { -arg } else { f64::NEG_INFINITY };
            }
        }
        // One straight pass of exponentials over the whole band (e^−∞ = 0 for the padding).
        for v in &mut values {
            *v = if *v == f64::NEG_INFINITY { 0.0 } else { exp_neg(*v) };
        }
        for (k, row) in values.chunks_exact_mut(width).enumerate() {
            let sum: f64 = row.iter().sum();
            if sum > 0.0 {
                let inv = 1.0 / sum;
                row.iter_mut().for_each(|v| *v *= inv);
            } else {
                // No function within reach: the nearest takes the whole weight, as in `activations`.
                lo[k] = if phases[k] >= self.centres[0] { 0 } else { nb - 1 };
                row.fill(0.0);
                row[0] = 1.0;
            }
        }
        Band { lo, width, values, n_basis: nb }
    }

    /// `Σᵢ ψᵢ(s) wᵢ / Σᵢ ψᵢ(s)` for every phase of a non-increasing sequence, row-major
    /// `len × nd`, with `weights` row-major `n_basis × nd`.
    #[must_use]
    pub(crate) fn weighted_sum_monotone(&self, phases: &[f64], weights: &[f64], nd: usize) -> Vec<f64> {
        let band = self.band_monotone(phases);
        let mut out = vec![0.0; phases.len() * nd];
        for (k, row) in out.chunks_exact_mut(nd).enumerate() {
            let (lo, act) = band.row(k);
            for (a, w) in act.iter().zip(weights[lo * nd..].chunks_exact(nd)) {
                for (o, wd) in row.iter_mut().zip(w) {
                    *o += a * wd;
                }
            }
        }
        out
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
