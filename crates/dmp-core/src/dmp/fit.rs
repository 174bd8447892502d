//! Fitting a DMP's weights to demonstrations by least squares (normal equations built from the
//! few active basis functions of each sample, solved by Cholesky in faer).

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};

use super::Dmp;
use crate::basis::GaussianBasis;
use crate::derivatives::gradient;
use crate::error::{Error, Result};
use crate::formulation::Formulation;
use crate::validate::validate_demonstration;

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

impl Dmp {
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
