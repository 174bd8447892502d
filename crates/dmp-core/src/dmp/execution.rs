//! Executing a DMP one step at a time, the goal changeable between steps.

use super::rollout::{Plan, RolloutOptions, tail_gain};
use super::Dmp;
use crate::coupling::ObstacleAvoidance;
use crate::discretize::Step;
use crate::error::{Error, Result};
use crate::validate::check_positive;

impl Dmp {
    /// Starts step-by-step execution (for online goal changes) at `start` towards `goal`.
    pub fn start_execution(&self, options: &RolloutOptions) -> Result<Execution> {
        let plan = self.plan(options)?;
        if let Some(obstacles) = &options.obstacles {
            obstacles.validate(self.config.n_dims)?;
        }
        let mut exec = Execution::from_plan(self.clone(), &plan);
        exec.set_obstacles(options.obstacles.clone());
        Ok(exec)
    }
}

/// A DMP being executed one step at a time; the goal may change between steps.
///
/// A new goal does not jump: it is approached through the first-order filter
/// `τ ġ = α_g (g_new − g)`, which keeps the acceleration bounded (an instant jump of `g` would
/// put `K Δg / τ²` into the acceleration at once).
#[derive(Debug, Clone)]
pub struct Execution {
    dmp: Dmp,
    /// Current time (s).
    pub t: f64,
    /// Current position (D).
    pub x: Vec<f64>,
    /// Current velocity (D, per second).
    pub xd: Vec<f64>,
    /// Current acceleration (D, per second²).
    pub xdd: Vec<f64>,
    /// Goal the system is attracted to now (filtered).
    pub goal: Vec<f64>,
    /// Goal requested last.
    pub goal_target: Vec<f64>,
    start: Vec<f64>,
    tau: f64,
    /// Scaled velocity `v = τ ẋ`.
    v: Vec<f64>,
    act: Vec<f64>,
    /// Forcing term at the current time, and scratch for the next step's.
    f_now: Vec<f64>,
    f_next: Vec<f64>,
    /// Coupling term at the current state.
    p: Vec<f64>,
    cached: Option<(f64, Step)>,
    obstacles: Option<ObstacleAvoidance>,
}

impl Execution {
    pub(super) fn from_plan(dmp: Dmp, plan: &Plan) -> Self {
        let nd = dmp.config.n_dims;
        let nb = dmp.config.n_basis;
        let mut exec = Self {
            t: 0.0,
            x: plan.start.clone(),
            xd: vec![0.0; nd],
            xdd: vec![0.0; nd],
            goal: plan.goal.clone(),
            goal_target: plan.goal.clone(),
            start: plan.start.clone(),
            tau: plan.tau,
            v: vec![0.0; nd],
            act: vec![0.0; nb],
            f_now: vec![0.0; nd],
            f_next: vec![0.0; nd],
            p: vec![0.0; nd],
            cached: None,
            obstacles: None,
            dmp,
        };
        exec.dmp.forcing(1.0, &mut exec.act, &mut exec.f_now);
        exec.update_acceleration();
        exec
    }

    pub(super) fn set_obstacles(&mut self, obstacles: Option<ObstacleAvoidance>) {
        self.obstacles = obstacles;
        self.update_coupling();
        self.update_acceleration();
    }

    /// Duration τ of this execution (s).
    #[must_use]
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// Current phase `s(t)`.
    #[must_use]
    pub fn phase(&self) -> f64 {
        self.dmp.cs.phase(self.t, self.tau)
    }

    /// Requests a new goal (D values); it is approached through the goal filter.
    pub fn set_goal(&mut self, goal: &[f64]) -> Result<()> {
        self.dmp.check_vector("goal", goal)?;
        self.goal_target.copy_from_slice(goal);
        if self.dmp.config.goal_alpha == 0.0 {
            self.goal.copy_from_slice(goal);
        }
        Ok(())
    }

    /// Advances by `dt` seconds (> 0).
    pub fn step(&mut self, dt: f64) -> Result<()> {
        check_positive("dt", dt)?;
        self.advance(dt);
        self.check_diverged()
    }

    /// Fails once the state is non-finite or has left the ball of
    /// [`DIVERGENCE_FACTOR`](crate::limits::DIVERGENCE_FACTOR) scene sizes (an obstacle coupling
    /// too strong for the step: the integration blows up instead of steering).
    pub(crate) fn check_diverged(&self) -> Result<()> {
        let reach = self.x.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        if !reach.is_finite() {
            return Err(self.diverged(reach));
        }
        let Some(obstacles) = &self.obstacles else { return Ok(()) };
        let amax = |v: &[f64]| v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let span = self.start.iter().zip(&self.goal_target).fold(1.0_f64, |m, (a, b)| m.max((b - a).abs()));
        let scene = 1.0
            + amax(&self.start).max(amax(&self.goal)).max(amax(&self.goal_target))
            + obstacles.obstacles.iter().fold(0.0_f64, |m, o| m.max(amax(o)))
            + amax(self.dmp.weights()) * span;
        if reach <= scene * crate::limits::DIVERGENCE_FACTOR {
            return Ok(());
        }
        Err(self.diverged(reach))
    }

    fn diverged(&self, reach: f64) -> Error {
        Error::InvalidParameter(format!(
            "the rollout diverged (|y| reached {reach:.3e} at t = {:.3} s): lower the obstacle gain gamma, use fewer \
             obstacles or a smaller dt",
            self.t
        ))
    }

    /// The coupling term at the current state, into `self.p`.
    fn update_coupling(&mut self) {
        self.p.fill(0.0);
        if let Some(obstacles) = &self.obstacles {
            obstacles.add_coupling(&self.x, &self.v, &mut self.p);
        }
    }

    /// The acceleration at the current time and state (forcing `f_now`, coupling `p`).
    fn update_acceleration(&mut self) {
        let cfg = &self.dmp.config;
        let s = self.dmp.cs.phase(self.t, self.tau);
        let gain = tail_gain(self.t, self.tau);
        for j in 0..cfg.n_dims {
            let u = gain * cfg.formulation.input(cfg.k, s, self.start[j], self.goal[j], self.f_now[j]) + self.p[j];
            let e = self.x[j] - self.goal[j];
            self.xdd[j] = (-cfg.k * e - cfg.d * self.v[j] + u) / (self.tau * self.tau);
        }
    }

    pub(crate) fn advance(&mut self, dt: f64) {
        let (k, d, goal_alpha, formulation) =
            (self.dmp.config.k, self.dmp.config.d, self.dmp.config.goal_alpha, self.dmp.config.formulation);
        let step = match self.cached {
            Some((h, step)) if h == dt => step,
            _ => {
                let step = Step::new(k, d, self.tau, dt);
                self.cached = Some((dt, step));
                step
            }
        };
        let s0 = self.dmp.cs.phase(self.t, self.tau);
        let s1 = self.dmp.cs.phase(self.t + dt, self.tau);
        // The forcing at the step start is kept from the last step; only the end is new.
        self.dmp.forcing(s1, &mut self.act, &mut self.f_next);
        let (gain0, gain1) = (tail_gain(self.t, self.tau), tail_gain(self.t + dt, self.tau));
        for j in 0..self.x.len() {
            let (x0, g) = (self.start[j], self.goal[j]);
            // The coupling is held over the step (zero-order): it depends on the state.
            let u0 = gain0 * formulation.input(k, s0, x0, g, self.f_now[j]) + self.p[j];
            let u1 = gain1 * formulation.input(k, s1, x0, g, self.f_next[j]) + self.p[j];
            let (e, v) = step.advance(self.x[j] - g, self.v[j], u0, u1);
            self.x[j] = e + g;
            self.v[j] = v;
            self.xd[j] = v / self.tau;
        }
        std::mem::swap(&mut self.f_now, &mut self.f_next);
        self.t += dt;
        // The goal filter, integrated exactly over the step.
        let decay = (-goal_alpha * dt / self.tau).exp();
        for (g, target) in self.goal.iter_mut().zip(&self.goal_target) {
            *g = target + (*g - target) * decay;
        }
        self.update_coupling();
        self.update_acceleration();
    }
}
