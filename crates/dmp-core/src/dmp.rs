//! A multi-dimensional DMP: fit from demonstrations, roll out, step online.

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use rayon::prelude::*;

use crate::basis::GaussianBasis;
use crate::canonical::{CanonicalSystem, DEFAULT_ALPHA};
use crate::coupling::ObstacleAvoidance;
use crate::derivatives::gradient;
use crate::discretize::Step;
use crate::error::{Error, Result};
use crate::formulation::Formulation;
use crate::validate::{check_finite, check_positive, validate_demonstration};

/// Default stiffness `K` (damping `D = 2√K`, critically damped).
pub const DEFAULT_K: f64 = 100.0;
/// Default goal-filter rate for online goal changes (`τ ġ = α_g (g_new − g)`).
pub const DEFAULT_GOAL_ALPHA: f64 = 4.0;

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

/// Parameters of a DMP that stay fixed across fits.
#[derive(Debug, Clone, PartialEq)]
pub struct DmpConfig {
    /// Number of dimensions `D ≥ 1`.
    pub n_dims: usize,
    /// Number of Gaussian basis functions `≥ 1`, shared by every dimension.
    pub n_basis: usize,
    /// Transformation system.
    pub formulation: Formulation,
    /// Stiffness `K` (> 0, in units of 1/τ²).
    pub k: f64,
    /// Damping `D` (> 0, in units of 1/τ); `2√K` is critical damping.
    pub d: f64,
    /// Canonical-system decay `α` (> 0).
    pub alpha: f64,
    /// Goal-filter rate `α_g` (≥ 0; 0 makes goal changes take effect at once).
    pub goal_alpha: f64,
}

impl DmpConfig {
    /// Defaults: Pastor form, `K = 100`, `D = 20`, `α = ln 100`, `α_g = 4`.
    #[must_use]
    pub fn new(n_dims: usize, n_basis: usize) -> Self {
        Self {
            n_dims,
            n_basis,
            formulation: Formulation::Pastor,
            k: DEFAULT_K,
            d: 2.0 * DEFAULT_K.sqrt(),
            alpha: DEFAULT_ALPHA,
            goal_alpha: DEFAULT_GOAL_ALPHA,
        }
    }

    fn validate(&self) -> Result<()> {
        if self.n_dims < 1 {
            return Err(Error::InvalidParameter(format!("n_dims must be >= 1, got {}", self.n_dims)));
        }
        if self.n_basis < 1 {
            return Err(Error::InvalidParameter(format!("n_basis must be >= 1, got {}", self.n_basis)));
        }
        crate::limits::check_count("n_dims", self.n_dims, crate::limits::MAX_DIMS)?;
        crate::limits::check_count("n_basis", self.n_basis, crate::limits::MAX_BASIS)?;
        check_positive("K", self.k)?;
        check_positive("D", self.d)?;
        check_positive("alpha", self.alpha)?;
        if !(self.goal_alpha.is_finite() && self.goal_alpha >= 0.0) {
            return Err(Error::InvalidParameter(format!(
                "goal_alpha must be finite and >= 0, got {}",
                self.goal_alpha
            )));
        }
        Ok(())
    }
}

/// One demonstration: time stamps (s, strictly increasing) and samples, row-major `N × D`.
/// Velocities and accelerations are estimated by finite differences when not given.
#[derive(Debug, Clone, Copy)]
pub struct Demonstration<'a> {
    /// Time stamps `t`, length `N ≥ 3`, seconds.
    pub t: &'a [f64],
    /// Positions `Y`, row-major `N × D`.
    pub y: &'a [f64],
    /// Optional velocities `Ẏ`, row-major `N × D`, per second.
    pub yd: Option<&'a [f64]>,
    /// Optional accelerations `Ÿ`, row-major `N × D`, per second².
    pub ydd: Option<&'a [f64]>,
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

/// A Dynamic Movement Primitive over `D` dimensions with a shared basis.
#[derive(Debug, Clone)]
pub struct Dmp {
    config: DmpConfig,
    cs: CanonicalSystem,
    basis: GaussianBasis,
    /// Row-major `n_basis × n_dims`; empty until fitted.
    weights: Vec<f64>,
    start: Vec<f64>,
    goal: Vec<f64>,
    tau: f64,
    dt: f64,
}

impl Dmp {
    /// An unfitted DMP.
    pub fn new(config: DmpConfig) -> Result<Self> {
        config.validate()?;
        let cs = CanonicalSystem { alpha: config.alpha };
        let basis = GaussianBasis::new(config.n_basis, &cs)?;
        Ok(Self { config, cs, basis, weights: Vec::new(), start: Vec::new(), goal: Vec::new(), tau: 0.0, dt: 0.0 })
    }

    /// Rebuilds a fitted DMP from stored parameters (weights row-major `n_basis × n_dims`).
    pub fn from_parts(
        config: DmpConfig,
        weights: Vec<f64>,
        start: Vec<f64>,
        goal: Vec<f64>,
        tau: f64,
        dt: f64,
    ) -> Result<Self> {
        let mut dmp = Self::new(config)?;
        let (nb, nd) = (dmp.config.n_basis, dmp.config.n_dims);
        if weights.len() != nb * nd {
            return Err(Error::InvalidInput(format!(
                "weights: expected {nb} x {nd} = {} values, got {}",
                nb * nd,
                weights.len()
            )));
        }
        check_finite("weights", &weights)?;
        dmp.check_vector("start", &start)?;
        dmp.check_vector("goal", &goal)?;
        check_positive("tau", tau)?;
        check_positive("dt", dt)?;
        dmp.weights = weights;
        dmp.start = start;
        dmp.goal = goal;
        dmp.tau = tau;
        dmp.dt = dt;
        Ok(dmp)
    }

    /// The fixed configuration.
    #[must_use]
    pub fn config(&self) -> &DmpConfig {
        &self.config
    }

    /// The basis functions.
    #[must_use]
    pub fn basis(&self) -> &GaussianBasis {
        &self.basis
    }

    /// Whether `fit` has run.
    #[must_use]
    pub fn is_fitted(&self) -> bool {
        !self.weights.is_empty()
    }

    /// Weights, row-major `n_basis × n_dims` (empty before fitting).
    #[must_use]
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Start of the demonstration (mean over demonstrations for `fit_many`).
    #[must_use]
    pub fn start(&self) -> &[f64] {
        &self.start
    }

    /// Goal of the demonstration (mean over demonstrations for `fit_many`).
    #[must_use]
    pub fn goal(&self) -> &[f64] {
        &self.goal
    }

    /// Demonstrated duration in seconds.
    #[must_use]
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// Demonstrated mean sample spacing in seconds.
    #[must_use]
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Fits the weights to one demonstration by least squares.
    pub fn fit(&mut self, demo: &Demonstration<'_>) -> Result<()> {
        self.fit_many(std::slice::from_ref(demo))
    }

    /// Fits one set of weights to several demonstrations jointly (their forcing targets stacked
    /// in one least-squares problem). The stored start, goal and duration are their means.
    pub fn fit_many(&mut self, demos: &[Demonstration<'_>]) -> Result<()> {
        if demos.is_empty() {
            return Err(Error::InvalidDemonstration("no demonstrations given".into()));
        }
        let (nb, nd) = (self.config.n_basis, self.config.n_dims);
        let (k, d) = (self.config.k, self.config.d);
        let formulation = self.config.formulation;
        let mut normal = NormalEquations::new(nb, nd);
        let mut targets = vec![0.0; nd];
        let mut start_sum = vec![0.0; nd];
        let mut goal_sum = vec![0.0; nd];
        let (mut tau_sum, mut dt_sum) = (0.0, 0.0);

        for (index, demo) in demos.iter().enumerate() {
            let n = validate_demonstration(demo, nd).map_err(|err| match (demos.len(), err) {
                (1, err) => err,
                (_, Error::InvalidDemonstration(msg)) => Error::InvalidDemonstration(format!("demonstration {index}: {msg}")),
                (_, err) => err,
            })?;
            let t0 = demo.t[0];
            let tau = demo.t[n - 1] - t0;
            let x0 = &demo.y[..nd];
            let g = &demo.y[(n - 1) * nd..];
            if formulation == Formulation::Ijspeert {
                if let Some(dim) = (0..nd).find(|&j| (g[j] - x0[j]).abs() < 1e-12) {
                    return Err(Error::InvalidDemonstration(format!(
                        "start equals goal in dimension {dim}: the Ijspeert form scales its forcing term by \
                         (goal - start) and cannot learn it; use formulation=\"pastor\""
                    )));
                }
            }
            let yd_owned;
            let yd = match demo.yd {
                Some(yd) => yd,
                None => {
                    yd_owned = gradient(demo.t, demo.y, nd);
                    &yd_owned
                }
            };
            let ydd_owned;
            let ydd = match demo.ydd {
                Some(ydd) => ydd,
                None => {
                    ydd_owned = gradient(demo.t, yd, nd);
                    &ydd_owned
                }
            };
            let phases: Vec<f64> = demo.t.iter().map(|&t| self.cs.phase(t - t0, tau)).collect();
            // Time stamps increase strictly, so the phases decrease: the banded basis applies.
            let band = self.basis.band_monotone(&phases);
            for (i, &s) in phases.iter().enumerate() {
                for j in 0..nd {
                    let idx = i * nd + j;
                    targets[j] = formulation.forcing_target(
                        k,
                        d,
                        s,
                        x0[j],
                        g[j],
                        demo.y[idx],
                        tau * yd[idx],
                        tau * tau * ydd[idx],
                    );
                }
                let (lo, act) = band.row(i);
                normal.add_row(lo, act, s, &targets);
            }
            for j in 0..nd {
                start_sum[j] += x0[j];
                goal_sum[j] += g[j];
            }
            tau_sum += tau;
            dt_sum += tau / (n - 1) as f64;
        }

        self.weights = normal.solve()?;
        let count = demos.len() as f64;
        self.start = start_sum.iter().map(|v| v / count).collect();
        self.goal = goal_sum.iter().map(|v| v / count).collect();
        self.tau = tau_sum / count;
        self.dt = dt_sum / count;
        Ok(())
    }

    /// The learned forcing term `f(s)` for every dimension, written into `out` (length D);
    /// `act` is scratch of length `n_basis`.
    #[inline]
    pub(crate) fn forcing(&self, s: f64, act: &mut [f64], out: &mut [f64]) {
        let nd = self.config.n_dims;
        let (lo, hi) = self.basis.activations(s, act);
        out.fill(0.0);
        for (a, row) in act[lo..hi].iter().zip(self.weights[lo * nd..hi * nd].chunks_exact(nd)) {
            let a = a * s;
            for (o, w) in out.iter_mut().zip(row) {
                *o += a * w;
            }
        }
    }

    /// Forcing term on the grid of `phases`, row-major `len × D`.
    pub fn forcing_at(&self, phases: &[f64]) -> Vec<f64> {
        let nd = self.config.n_dims;
        if phases.windows(2).all(|w| w[1] <= w[0]) {
            let mut out = self.basis.weighted_sum_monotone(phases, &self.weights, nd);
            for (row, s) in out.chunks_exact_mut(nd).zip(phases) {
                row.iter_mut().for_each(|v| *v *= s);
            }
            return out;
        }
        let mut act = vec![0.0; self.config.n_basis];
        let mut out = vec![0.0; phases.len() * nd];
        for (s, row) in phases.iter().zip(out.chunks_exact_mut(nd)) {
            self.forcing(*s, &mut act, row);
        }
        out
    }

    fn check_vector(&self, name: &str, v: &[f64]) -> Result<()> {
        if v.len() != self.config.n_dims {
            return Err(Error::InvalidInput(format!(
                "{name}: expected {} values (one per dimension), got {}",
                self.config.n_dims,
                v.len()
            )));
        }
        check_finite(name, v)
    }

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

/// The least-squares problem `min ‖Φ W − F‖²` accumulated sample by sample, where row `n` of Φ
/// is `s ψ(s) / Σψ(s)`. Each row touches only the few active basis functions, so the normal
/// equations are built in O(N · active²) rather than O(N · n_basis²).
pub(crate) struct NormalEquations {
    ata: Vec<f64>,
    atb: Vec<f64>,
    act: Vec<f64>,
    nb: usize,
    nd: usize,
}

impl NormalEquations {
    pub(crate) fn new(nb: usize, nd: usize) -> Self {
        Self { ata: vec![0.0; nb * nb], atb: vec![0.0; nb * nd], act: vec![0.0; nb], nb, nd }
    }

    /// Adds one sample: phase `s` and the forcing targets of every dimension.
    pub(crate) fn add(&mut self, basis: &GaussianBasis, s: f64, targets: &[f64]) {
        let (lo, hi) = basis.activations(s, &mut self.act);
        let mut act = std::mem::take(&mut self.act);
        self.add_row(lo, &act[lo..hi], s, targets);
        act[lo..hi].fill(0.0);
        self.act = act;
    }

    /// Adds one sample given its normalised activations `act` of functions `lo..lo + act.len()`.
    pub(crate) fn add_row(&mut self, lo: usize, act: &[f64], s: f64, targets: &[f64]) {
        let (nb, nd) = (self.nb, self.nd);
        let hi = lo + act.len();
        for (r, ar) in (lo..hi).zip(act) {
            // Row of Φ: s ψ(s) / Σψ(s). Slices and zips, no indexing: the updates vectorise.
            let phi_r = s * ar;
            for (a, c) in self.ata[r * nb + lo..r * nb + hi].iter_mut().zip(act) {
                *a += phi_r * s * c;
            }
            for (acc, target) in self.atb[r * nd..(r + 1) * nd].iter_mut().zip(targets) {
                *acc += phi_r * target;
            }
        }
    }

    /// Solves `(ΦᵀΦ + λI) W = ΦᵀF` by Cholesky (faer); returns `W` row-major `nb × nd`. The tiny
    /// ridge `λ` only matters for basis functions the data never excites (their weights become 0).
    pub(crate) fn solve(&self) -> Result<Vec<f64>> {
        let (nb, nd) = (self.nb, self.nd);
        let mean_diag = (0..nb).map(|i| self.ata[i * nb + i]).sum::<f64>() / nb as f64;
        let lambda = 1e-12 * mean_diag + 1e-300;
        let a = Mat::<f64>::from_fn(nb, nb, |r, c| self.ata[r * nb + c] + if r == c { lambda } else { 0.0 });
        let mut b = Mat::<f64>::from_fn(nb, nd, |r, c| self.atb[r * nd + c]);
        let llt = a
            .llt(Side::Lower)
            .map_err(|err| Error::Numerical(format!("least-squares normal equations: {err:?}")))?;
        llt.solve_in_place(b.as_mut());
        let w: Vec<f64> = (0..nb).flat_map(|r| (0..nd).map(move |c| (r, c))).map(|(r, c)| b[(r, c)]).collect();
        if w.iter().any(|v| !v.is_finite()) {
            return Err(Error::Numerical("fitted weights are not finite".into()));
        }
        Ok(w)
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
    fn from_plan(dmp: Dmp, plan: &Plan) -> Self {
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

    fn set_obstacles(&mut self, obstacles: Option<ObstacleAvoidance>) {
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
