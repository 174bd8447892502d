//! Damped-least-squares IK with joint limits for any serial chain (the fallback solver).
//!
//! Each iteration solves `(J Jᵀ + λ² I) y = e`, `Δq = Jᵀ y` for the 6-D pose error `e`
//! (position in metres, orientation as a rotation vector in radians, both in the base frame),
//! limits the step to `max_step` radians, and clamps `q` into the joint limits. When an attempt
//! stalls, it restarts from a deterministic pseudo-random configuration within the limits.

use nalgebra::{Isometry3, Matrix6, Vector6};

use crate::chain::Chain;
use crate::error::{Error, Result};

/// Settings of the damped-least-squares solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NumericOptions {
    /// Iterations per attempt.
    pub max_iter: usize,
    /// Attempts (the first from the seed, then random restarts).
    pub attempts: usize,
    /// Position tolerance (m).
    pub tol_position: f64,
    /// Orientation tolerance (rad).
    pub tol_rotation: f64,
    /// Damping λ (dimensionless; m for the position rows).
    pub damping: f64,
    /// Largest joint step per iteration (rad or m).
    pub max_step: f64,
}

impl Default for NumericOptions {
    fn default() -> Self {
        Self { max_iter: 150, attempts: 30, tol_position: 1e-7, tol_rotation: 1e-7, damping: 1e-3, max_step: 0.4 }
    }
}

/// The pose error `target ⊖ current`: position (m) then rotation vector (rad), base frame.
#[must_use]
pub fn pose_error(target: &Isometry3<f64>, current: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// Solves IK numerically from `seed` (clamped into the limits).
///
/// # Errors
/// `Unreachable` when no attempt converges within the joint limits.
pub fn solve_dls(chain: &Chain, target: &Isometry3<f64>, seed: &[f64], opts: &NumericOptions) -> Result<Vec<f64>> {
    let n = chain.n_dof();
    let lower = chain.lower();
    let upper = chain.upper();
    let span = |i: usize| -> (f64, f64) {
        let lo = if lower[i].is_finite() { lower[i] } else { -std::f64::consts::PI };
        let hi = if upper[i].is_finite() { upper[i] } else { std::f64::consts::PI };
        (lo, hi)
    };
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut q: Vec<f64> = (0..n).map(|i| seed[i].clamp(lower[i], upper[i])).collect();
    let lambda2 = opts.damping * opts.damping;
    let mut best_err = f64::INFINITY;
    for attempt in 0..opts.attempts.max(1) {
        if attempt > 0 {
            for (i, v) in q.iter_mut().enumerate() {
                let (lo, hi) = span(i);
                *v = lo + (hi - lo) * next();
            }
        }
        for _ in 0..opts.max_iter {
            let (t, jac) = chain.jacobian_unchecked(&q);
            let e = pose_error(target, &t);
            let (ep, er) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
            best_err = best_err.min(ep + er);
            if ep < opts.tol_position && er < opts.tol_rotation {
                return Ok(q);
            }
            let a: Matrix6<f64> = &jac * jac.transpose() + Matrix6::identity() * lambda2;
            let Some(chol) = a.cholesky() else { break };
            let y = chol.solve(&e);
            let mut dq = jac.transpose() * y;
            let norm = dq.amax();
            if norm > opts.max_step {
                dq *= opts.max_step / norm;
            }
            for i in 0..n {
                q[i] = (q[i] + dq[i]).clamp(lower[i], upper[i]);
            }
        }
    }
    Err(Error::Unreachable(format!(
        "the numeric solver did not converge within the joint limits (best residual {best_err:.2e})"
    )))
}
