//! Rolling a DMP out: whole trajectories from a start to a goal, with obstacle coupling, and
//! batches of goals sharing one forcing term.

use rayon::prelude::*;

use super::{Dmp, Execution};
use crate::coupling::ObstacleAvoidance;
use crate::discretize::Step;
use crate::error::{Error, Result};
use crate::formulation::Formulation;
use crate::validate::{check_finite, check_positive};

/// Weight of the phase-driven input at time `t` (s) of a movement of duration `tau` (s).
///
/// After `τ` the phase (1 % and falling) keeps a residue `K (f(s) − (g − x₀) s)` alive that
/// decays only at the canonical rate, so a DMP sent to a new goal creeps towards it for many
/// seconds. During the tail the input fades out smoothly (quintic smoothstep over `0.2 τ`),
/// leaving the critically damped spring to settle exactly on the goal.
#[inline]
#[must_use]
pub fn tail_gain(t: f64, tau: f64) -> f64 {
    let x = (t - tau) / (0.2 * tau);
    if x <= 0.0 {
        1.0
    } else if x >= 1.0 {
        0.0
    } else {
        1.0 - x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
    }
}

/// A sampled trajectory: time `t` (N), and row-major `N × D` positions, velocities, accelerations.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// Time stamps, seconds from the start.
    pub t: Vec<f64>,
    /// Positions.
    pub y: Vec<f64>,
    /// Velocities (per second).
    pub yd: Vec<f64>,
    /// Accelerations (per second²).
    pub ydd: Vec<f64>,
}

/// How to roll a DMP out. `None` fields default to the (first) demonstration's values.
#[derive(Debug, Clone, Default)]
pub struct RolloutOptions {
    /// Start position `x₀` (D).
    pub start: Option<Vec<f64>>,
    /// Goal `g` (D).
    pub goal: Option<Vec<f64>>,
    /// Duration `τ` in seconds (> 0): the phase reaches 1 % at `t = τ`.
    pub tau: Option<f64>,
    /// Time step in seconds (> 0).
    pub dt: Option<f64>,
    /// Extra time after `τ`, seconds (≥ 0), so the spring–damper can settle on the goal.
    pub tail: f64,
    /// Obstacle-avoidance coupling on the first three dimensions.
    pub obstacles: Option<ObstacleAvoidance>,
}

/// Resolved rollout settings.
#[derive(Debug, Clone)]
pub(crate) struct Plan {
    pub start: Vec<f64>,
    pub goal: Vec<f64>,
    pub tau: f64,
    pub dt: f64,
    /// Number of samples including t = 0.
    pub n_samples: usize,
}

impl Dmp {

    pub(crate) fn plan(&self, options: &RolloutOptions) -> Result<Plan> {
        if !self.is_fitted() {
            return Err(Error::NotFitted);
        }
        let start = options.start.clone().unwrap_or_else(|| self.start.clone());
        let goal = options.goal.clone().unwrap_or_else(|| self.goal.clone());
        self.check_vector("start", &start)?;
        self.check_vector("goal", &goal)?;
        let tau = options.tau.unwrap_or(self.tau);
        let dt = options.dt.unwrap_or(self.dt);
        check_positive("tau", tau)?;
        check_positive("dt", dt)?;
        if !(options.tail.is_finite() && options.tail >= 0.0) {
            return Err(Error::InvalidParameter(format!("tail must be finite and >= 0 s, got {}", options.tail)));
        }
        let steps = ((tau + options.tail) / dt).round();
        if steps > 1e8 {
            return Err(Error::InvalidParameter(format!(
                "(tau + tail) / dt = {steps:.0} steps is too many; use a larger dt"
            )));
        }
        Ok(Plan { start, goal, tau, dt, n_samples: steps as usize + 1 })
    }

    /// Rolls the DMP out from `start` to `goal` over `tau` seconds (plus `tail`) at step `dt`.
    pub fn rollout(&self, options: &RolloutOptions) -> Result<Trajectory> {
        let plan = self.plan(options)?;
        crate::limits::check_rollout_size(plan.n_samples, self.config.n_dims)?;
        if let Some(obstacles) = &options.obstacles {
            obstacles.validate(self.config.n_dims)?;
            return self.rollout_coupled(&plan, obstacles);
        }
        let nd = self.config.n_dims;
        let n = plan.n_samples;
        let inputs = self.inputs(&plan);
        let step = Step::new(self.config.k, self.config.d, plan.tau, plan.dt);
        let mut traj = Trajectory {
            t: (0..n).map(|i| i as f64 * plan.dt).collect(),
            y: vec![0.0; n * nd],
            yd: vec![0.0; n * nd],
            ydd: vec![0.0; n * nd],
        };
        let (k, d, tau) = (self.config.k, self.config.d, plan.tau);
        let (inv_tau, inv_tau2) = (1.0 / tau, 1.0 / (tau * tau));
        let scale: Vec<f64> = (0..nd).map(|j| plan.goal[j] - plan.start[j]).collect();
        let mut e: Vec<f64> = (0..nd).map(|j| plan.start[j] - plan.goal[j]).collect();
        let mut v = vec![0.0; nd];
        // Samples outer, dimensions inner: the dimensions are independent chains, so the loop
        // runs at arithmetic throughput instead of one step's latency per sample.
        let mut u = vec![0.0; nd];
        let mut u_next = vec![0.0; nd];
        inputs.row(0, &scale, &mut u);
        let rows = traj.y.chunks_exact_mut(nd).zip(traj.yd.chunks_exact_mut(nd)).zip(traj.ydd.chunks_exact_mut(nd));
        for (i, ((y, yd), ydd)) in rows.enumerate() {
            // Iterator zips (no indexing) so the dimension loops vectorise without bounds checks.
            for (((((y, yd), ydd), e), v), (u, g)) in
                y.iter_mut().zip(yd.iter_mut()).zip(ydd.iter_mut()).zip(&e).zip(&v).zip(u.iter().zip(&plan.goal))
            {
                *y = e + g;
                *yd = v * inv_tau;
                *ydd = (-k * e - d * v + u) * inv_tau2;
            }
            if i + 1 < n {
                inputs.row(i + 1, &scale, &mut u_next);
                for (((e, v), u0), u1) in e.iter_mut().zip(v.iter_mut()).zip(&u).zip(&u_next) {
                    (*e, *v) = step.advance(*e, *v, *u0, *u1);
                }
                std::mem::swap(&mut u, &mut u_next);
            }
        }
        Ok(traj)
    }

    /// The inputs `u` of every sample of a plan (see [`Inputs`]).
    fn inputs(&self, plan: &Plan) -> Inputs {
        let nd = self.config.n_dims;
        let n = plan.n_samples;
        let phases = self.cs.phases_uniform(n, plan.dt, plan.tau);
        let mut base = self.forcing_at(&phases);
        let k = self.config.k;
        let mut per_sample = vec![0.0; n];
        for i in 0..n {
            let gain = tail_gain(i as f64 * plan.dt, plan.tau);
            match self.config.formulation {
                // u = gain K (f − (g − x₀) s)
                Formulation::Pastor => {
                    per_sample[i] = gain * k * phases[i];
                    for f in &mut base[i * nd..(i + 1) * nd] {
                        *f *= gain * k;
                    }
                }
                // u = gain (g − x₀) f
                Formulation::Ijspeert => {
                    for f in &mut base[i * nd..(i + 1) * nd] {
                        *f *= gain;
                    }
                }
            }
        }
        Inputs { formulation: self.config.formulation, base, per_sample, nd }
    }

    /// Rollout with a state-dependent coupling term: inputs held over each step (zero-order).
    fn rollout_coupled(&self, plan: &Plan, obstacles: &ObstacleAvoidance) -> Result<Trajectory> {
        let mut exec = Execution::from_plan(self.clone(), plan);
        exec.set_obstacles(Some(obstacles.clone()));
        let n = plan.n_samples;
        let nd = self.config.n_dims;
        let mut traj = Trajectory { t: Vec::with_capacity(n), y: Vec::with_capacity(n * nd), yd: Vec::with_capacity(n * nd), ydd: Vec::with_capacity(n * nd) };
        for i in 0..n {
            if i > 0 {
                exec.advance(plan.dt);
                exec.check_diverged()?;
            }
            traj.t.push(exec.t);
            traj.y.extend_from_slice(&exec.x);
            traj.yd.extend_from_slice(&exec.xd);
            traj.ydd.extend_from_slice(&exec.xdd);
        }
        Ok(traj)
    }

    /// Positions of one rollout per goal (`goals` row-major `B × D`), row-major `B × N × D`,
    /// computed in parallel. The forcing term is computed once: in the Pastor form it does not
    /// depend on the goal, and in the Ijspeert form only its scale does.
    pub fn rollout_batch(&self, goals: &[f64], options: &RolloutOptions) -> Result<(Vec<f64>, usize)> {
        let nd = self.config.n_dims;
        if goals.len() % nd != 0 || goals.is_empty() {
            return Err(Error::InvalidInput(format!(
                "goals: expected B x {nd} values, got {}",
                goals.len()
            )));
        }
        check_finite("goals", goals)?;
        if options.obstacles.is_some() {
            return Err(Error::InvalidParameter("rollout_batch does not take obstacles; use rollout".into()));
        }
        let plan = self.plan(options)?;
        let n = plan.n_samples;
        crate::limits::check_rollout_size(n, goals.len())?;
        let inputs = self.inputs(&plan);
        let step = Step::new(self.config.k, self.config.d, plan.tau, plan.dt);
        let mut out = vec![0.0; goals.len() / nd * n * nd];
        out.par_chunks_mut(n * nd).zip(goals.par_chunks(nd)).for_each(|(traj, goal)| {
            // Only the goal-dependent scale differs between rollouts.
            let scale: Vec<f64> = (0..nd).map(|j| goal[j] - plan.start[j]).collect();
            let mut e: Vec<f64> = (0..nd).map(|j| plan.start[j] - goal[j]).collect();
            let mut v = vec![0.0; nd];
            let mut u = vec![0.0; nd];
            let mut u_next = vec![0.0; nd];
            inputs.row(0, &scale, &mut u);
            traj[..nd].copy_from_slice(&plan.start);
            for (i, y) in traj.chunks_exact_mut(nd).enumerate().skip(1) {
                inputs.row(i, &scale, &mut u_next);
                for (((((e, v), u0), u1), y), g) in e.iter_mut().zip(v.iter_mut()).zip(&u).zip(&u_next).zip(y.iter_mut()).zip(goal) {
                    (*e, *v) = step.advance(*e, *v, *u0, *u1);
                    *y = *e + g;
                }
                std::mem::swap(&mut u, &mut u_next);
            }
        });
        Ok((out, n))
    }
}

/// The inputs `u(i, j)` of the linear system for sample `i`, dimension `j`, split into a
/// goal-free part and the goal scale `(g − x₀)_j` so a batch of goals shares the expensive
/// forcing term: Pastor `u = base[i, j] − scale_j · per_sample[i]`; Ijspeert
/// `u = scale_j · base[i, j]`.
struct Inputs {
    formulation: Formulation,
    base: Vec<f64>,
    per_sample: Vec<f64>,
    nd: usize,
}

impl Inputs {
    /// Writes `u(i, ·)` for the goal scales `scale` into `out`.
    #[inline(always)]
    fn row(&self, i: usize, scale: &[f64], out: &mut [f64]) {
        let base = &self.base[i * self.nd..(i + 1) * self.nd];
        match self.formulation {
            Formulation::Pastor => {
                let p = self.per_sample[i];
                for ((o, b), s) in out.iter_mut().zip(base).zip(scale) {
                    *o = b - s * p;
                }
            }
            Formulation::Ijspeert => {
                for ((o, b), s) in out.iter_mut().zip(base).zip(scale) {
                    *o = s * b;
                }
            }
        }
    }
}
