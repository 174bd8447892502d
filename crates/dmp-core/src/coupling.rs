//! Obstacle avoidance as a coupling term (Hoffmann et al. 2009; Park et al. 2008).
//!
//! For each obstacle `o`, the velocity is steered away by turning it about the axis
//! `r = (o − x) × v`: `p = γ R_r(π/2) v φ exp(−β φ)`, where `φ` is the angle between `v` and the
//! direction to the obstacle. The term is added to `τ v̇` of the first three dimensions.

use crate::error::{Error, Result};
use crate::validate::{check_finite, check_positive};

/// Point obstacles (positions in the units of the first three DMP dimensions).
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleAvoidance {
    /// Obstacle positions.
    pub obstacles: Vec<[f64; 3]>,
    /// Gain γ (> 0).
    pub gamma: f64,
    /// Angular fall-off β (> 0, per radian).
    pub beta: f64,
}

impl ObstacleAvoidance {
    /// Gains of Hoffmann et al. (2009): γ = 1000, β = 20/π.
    #[must_use]
    pub fn new(obstacles: Vec<[f64; 3]>) -> Self {
        Self { obstacles, gamma: 1000.0, beta: 20.0 / std::f64::consts::PI }
    }

    /// Checks the gains, the positions and that the DMP has at least three dimensions.
    pub fn validate(&self, n_dims: usize) -> Result<()> {
        if n_dims < 3 {
            return Err(Error::InvalidParameter(format!(
                "obstacle avoidance acts on the first 3 dimensions; this DMP has {n_dims}"
            )));
        }
        crate::limits::check_count("the number of obstacles", self.obstacles.len(), crate::limits::MAX_OBSTACLES)?;
        check_positive("gamma", self.gamma)?;
        check_positive("beta", self.beta)?;
        let flat: Vec<f64> = self.obstacles.iter().flatten().copied().collect();
        check_finite("obstacles", &flat)
    }

    /// Adds the coupling for position `x` and scaled velocity `v` into `out` (first 3 entries).
    pub fn add_coupling(&self, x: &[f64], v: &[f64], out: &mut [f64]) {
        let vel = [v[0], v[1], v[2]];
        let speed = norm(&vel);
        if speed < 1e-12 {
            return;
        }
        for o in &self.obstacles {
            let to_obstacle = [o[0] - x[0], o[1] - x[1], o[2] - x[2]];
            let dist = norm(&to_obstacle);
            let axis = cross(&to_obstacle, &vel);
            let axis_norm = norm(&axis);
            if dist < 1e-12 || axis_norm < 1e-12 {
                continue; // heading straight at (or sitting on) the obstacle: no defined side
            }
            let cos_phi = (dot(&to_obstacle, &vel) / (dist * speed)).clamp(-1.0, 1.0);
            let phi = cos_phi.acos();
            // R_r(π/2) v = r̂ × v, since v ⊥ r.
            let r = [axis[0] / axis_norm, axis[1] / axis_norm, axis[2] / axis_norm];
            let turned = cross(&r, &vel);
            let gain = self.gamma * phi * (-self.beta * phi).exp();
            for k in 0..3 {
                out[k] += gain * turned[k];
            }
        }
    }
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: &[f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
