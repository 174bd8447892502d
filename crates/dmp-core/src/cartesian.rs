//! Cartesian DMP: position (a 3-D DMP) plus orientation as a unit quaternion (Ude et al. 2014).
//!
//! Orientation uses the same canonical system and basis, in the Pastor style:
//! `τ η̇ = K (2 log(g ∘ q̄) − 2 log(g ∘ q̄₀) s + f(s)) − D η`, `τ q̇ = ½ η ∘ q`, with `η = τ ω` the
//! scaled angular velocity (world frame, rad). Start = goal works, as in the position part.

use crate::derivatives::gradient;
use crate::dmp::{Demonstration, Dmp, DmpConfig, NormalEquations, RolloutOptions, Trajectory};
use crate::error::{Error, Result};
use crate::quaternion::{conj, from_rotation_vector, mul, norm, normalize, rotation_vector, Quat};
use crate::validate::check_finite;

/// Integration sub-steps per output step for the (non-linear) orientation system.
const ORIENTATION_SUBSTEPS: usize = 8;

/// A pose trajectory: positions as a [`Trajectory`] plus quaternions (`N × 4`, wxyz),
/// angular velocities (`N × 3`, rad/s) and angular accelerations (`N × 3`, rad/s²).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseTrajectory {
    /// Time and position part.
    pub position: Trajectory,
    /// Unit quaternions, row-major `N × 4`.
    pub quaternions: Vec<f64>,
    /// Angular velocity, row-major `N × 3`.
    pub omega: Vec<f64>,
    /// Angular acceleration, row-major `N × 3`.
    pub omega_dot: Vec<f64>,
}

/// A Cartesian DMP over position (m) and orientation (unit quaternion).
#[derive(Debug, Clone)]
pub struct CartesianDmp {
    position: Dmp,
    /// The orientation forcing term lives in a 3-D DMP's weights (same basis, same phase).
    orientation: Dmp,
    q_start: Quat,
    q_goal: Quat,
}

/// Options of a Cartesian rollout; orientation start/goal as unit quaternions (wxyz).
#[derive(Debug, Clone, Default)]
pub struct PoseRolloutOptions {
    /// Position options (start, goal, τ, dt, tail).
    pub position: RolloutOptions,
    /// Start orientation.
    pub q_start: Option<Quat>,
    /// Goal orientation.
    pub q_goal: Option<Quat>,
}

fn check_unit(name: &str, q: &Quat) -> Result<Quat> {
    check_finite(name, q)?;
    let n = norm(q);
    if (n - 1.0).abs() > 1e-3 {
        return Err(Error::InvalidInput(format!("{name}: quaternion must be unit (norm 1), got norm {n:.6}")));
    }
    Ok(normalize(q))
}

impl CartesianDmp {
    /// An unfitted Cartesian DMP with `n_basis` functions; `config.n_dims` is ignored (3).
    pub fn new(mut config: DmpConfig) -> Result<Self> {
        config.n_dims = 3;
        Ok(Self {
            position: Dmp::new(config.clone())?,
            orientation: Dmp::new(config)?,
            q_start: [1.0, 0.0, 0.0, 0.0],
            q_goal: [1.0, 0.0, 0.0, 0.0],
        })
    }

    /// The position part.
    #[must_use]
    pub fn position(&self) -> &Dmp {
        &self.position
    }

    /// The orientation forcing weights, row-major `n_basis × 3`.
    #[must_use]
    pub fn orientation_weights(&self) -> &[f64] {
        self.orientation.weights()
    }

    /// Demonstrated start and goal orientations.
    #[must_use]
    pub fn orientation_start_goal(&self) -> (Quat, Quat) {
        (self.q_start, self.q_goal)
    }

    /// Rebuilds from stored parameters.
    pub fn from_parts(position: Dmp, orientation_weights: Vec<f64>, q_start: Quat, q_goal: Quat) -> Result<Self> {
        let mut cfg = position.config().clone();
        cfg.n_dims = 3;
        let orientation = Dmp::from_parts(cfg, orientation_weights, vec![0.0; 3], vec![0.0; 3], position.tau(), position.dt())?;
        Ok(Self { q_start: check_unit("q_start", &q_start)?, q_goal: check_unit("q_goal", &q_goal)?, position, orientation })
    }

    /// Fits to time stamps `t` (N), positions `p` (`N × 3`) and unit quaternions `q` (`N × 4`, wxyz).
    pub fn fit(&mut self, t: &[f64], p: &[f64], q: &[f64]) -> Result<()> {
        let n = t.len();
        self.position.fit(&Demonstration { t, y: p, yd: None, ydd: None })?;
        if q.len() != n * 4 {
            return Err(Error::InvalidDemonstration(format!(
                "quaternions have {} values, expected {n} x 4 = {}",
                q.len(),
                n * 4
            )));
        }
        check_finite("quaternions", q).map_err(|e| Error::InvalidDemonstration(e.to_string()))?;
        // Unit-normalise and make the sign continuous (q and −q are one rotation).
        let mut quats: Vec<Quat> = Vec::with_capacity(n);
        for (i, c) in q.chunks_exact(4).enumerate() {
            let raw = [c[0], c[1], c[2], c[3]];
            if (norm(&raw) - 1.0).abs() > 1e-3 {
                return Err(Error::InvalidDemonstration(format!("quaternion {i} is not unit (norm {:.6})", norm(&raw))));
            }
            let mut u = normalize(&raw);
            if let Some(prev) = quats.last() {
                if prev.iter().zip(&u).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
                    u = [-u[0], -u[1], -u[2], -u[3]];
                }
            }
            quats.push(u);
        }
        let tau = t[n - 1] - t[0];
        // Angular velocity by central differences of the relative rotation.
        let mut eta = vec![0.0; n * 3];
        for i in 0..n {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let r = rotation_vector(&mul(&quats[b], &conj(&quats[a])));
            let h = t[b] - t[a];
            for k in 0..3 {
                eta[i * 3 + k] = tau * r[k] / h;
            }
        }
        let eta_dot = gradient(t, &eta, 3);
        // Forcing target per sample: (τ η̇ + D η)/K − 2log(g ∘ q̄) + 2log(g ∘ q̄₀) s.
        let (q0, g) = (quats[0], quats[n - 1]);
        let cfg = self.position.config().clone();
        let e0 = rotation_vector(&mul(&g, &conj(&q0)));
        let cs = crate::canonical::CanonicalSystem { alpha: cfg.alpha };
        let mut normal = NormalEquations::new(cfg.n_basis, 3);
        let mut targets = [0.0; 3];
        for i in 0..n {
            let s = cs.phase(t[i] - t[0], tau);
            let e = rotation_vector(&mul(&g, &conj(&quats[i])));
            for k in 0..3 {
                targets[k] = (tau * eta_dot[i * 3 + k] + cfg.d * eta[i * 3 + k]) / cfg.k - e[k] + e0[k] * s;
            }
            normal.add(self.orientation.basis(), s, &targets);
        }
        let mut ocfg = cfg;
        ocfg.n_dims = 3;
        let weights = normal.solve()?;
        let orientation = Dmp::from_parts(ocfg, weights, vec![0.0; 3], vec![0.0; 3], tau, tau / (n - 1) as f64)?;
        self.orientation = orientation;
        self.q_start = q0;
        self.q_goal = g;
        Ok(())
    }

    /// Rolls out position and orientation.
    pub fn rollout(&self, options: &PoseRolloutOptions) -> Result<PoseTrajectory> {
        let plan = self.position.plan(&options.position)?;
        // position (3 x 3 arrays) plus quaternion, angular velocity and acceleration
        crate::limits::check_rollout_size(plan.n_samples, 19)?;
        let position = self.position.rollout(&options.position)?;
        let q0 = match &options.q_start {
            Some(q) => check_unit("q_start", q)?,
            None => self.q_start,
        };
        let g = match &options.q_goal {
            Some(q) => check_unit("q_goal", q)?,
            None => self.q_goal,
        };
        let cfg = self.position.config();
        let (k, d, tau) = (cfg.k, cfg.d, plan.tau);
        let cs = crate::canonical::CanonicalSystem { alpha: cfg.alpha };
        let e0 = rotation_vector(&mul(&g, &conj(&q0)));
        let n = plan.n_samples;
        let h = plan.dt / ORIENTATION_SUBSTEPS as f64;
        let mut act = vec![0.0; cfg.n_basis];
        let mut f = [0.0; 3];
        let mut q = q0;
        let mut eta = [0.0; 3];
        let mut out = PoseTrajectory {
            quaternions: Vec::with_capacity(n * 4),
            omega: Vec::with_capacity(n * 3),
            omega_dot: Vec::with_capacity(n * 3),
            position,
        };
        let accel = |t: f64, q: &Quat, eta: &[f64; 3], act: &mut [f64], f: &mut [f64; 3]| {
            let s = cs.phase(t, tau);
            self.orientation.forcing(s, act, f);
            let e = rotation_vector(&mul(&g, &conj(q)));
            let mut a = [0.0; 3];
            for k3 in 0..3 {
                a[k3] = (k * (e[k3] - e0[k3] * s + f[k3]) - d * eta[k3]) / tau;
            }
            a
        };
        for i in 0..n {
            let t = i as f64 * plan.dt;
            let a = accel(t, &q, &eta, &mut act, &mut f);
            out.quaternions.extend_from_slice(&q);
            out.omega.extend(eta.iter().map(|v| v / tau));
            out.omega_dot.extend(a.iter().map(|v| v / tau));
            if i + 1 == n {
                break;
            }
            for sub in 0..ORIENTATION_SUBSTEPS {
                let ts = t + sub as f64 * h;
                let a = accel(ts, &q, &eta, &mut act, &mut f);
                for k3 in 0..3 {
                    eta[k3] += h * a[k3];
                }
                let r = [eta[0] * h / tau, eta[1] * h / tau, eta[2] * h / tau];
                q = normalize(&mul(&from_rotation_vector(&r), &q));
            }
        }
        Ok(out)
    }
}

