//! Sequences of DMPs joined end to start.

use crate::dmp::{Dmp, RolloutOptions, Trajectory};
use crate::error::{Error, Result};

/// A segment counts as settled once every velocity component is below this fraction of the
/// segment's peak speed.
const SETTLE_FRACTION: f64 = 1e-5;

/// Several DMPs of the same dimension played one after another. Each segment starts where the
/// previous one ended, at rest: a segment runs past its duration (its tail) until its speed is
/// below `SETTLE_FRACTION` of its peak or `max_tail` seconds have passed, so position is continuous and the
/// velocity at every joint is (numerically) zero.
#[derive(Debug, Clone)]
pub struct DmpSequence {
    dmps: Vec<Dmp>,
}

impl DmpSequence {
    /// A sequence of fitted DMPs that share `n_dims`.
    pub fn new(dmps: Vec<Dmp>) -> Result<Self> {
        let Some(first) = dmps.first() else {
            return Err(Error::InvalidInput("a DMP sequence needs at least one DMP".into()));
        };
        let nd = first.config().n_dims;
        for (i, dmp) in dmps.iter().enumerate() {
            if dmp.config().n_dims != nd {
                return Err(Error::InvalidInput(format!(
                    "DMP {i} has {} dimensions, the first has {nd}",
                    dmp.config().n_dims
                )));
            }
            if !dmp.is_fitted() {
                return Err(Error::InvalidInput(format!("DMP {i} has not been fitted")));
            }
        }
        Ok(Self { dmps })
    }

    /// The segments.
    #[must_use]
    pub fn dmps(&self) -> &[Dmp] {
        &self.dmps
    }

    /// Rolls the segments out in order. `goals[i]` / `taus[i]` override segment i's demonstrated
    /// goal / duration; `start` overrides the first segment's start. Samples at the joints are
    /// not repeated; time runs on continuously.
    pub fn rollout(
        &self,
        start: Option<Vec<f64>>,
        goals: &[Option<Vec<f64>>],
        taus: &[Option<f64>],
        dt: f64,
        max_tail: f64,
    ) -> Result<(Trajectory, Vec<usize>)> {
        let n = self.dmps.len();
        if goals.len() > n || taus.len() > n {
            return Err(Error::InvalidInput(format!(
                "{} goals / {} durations given for {n} segments",
                goals.len(),
                taus.len()
            )));
        }
        let nd = self.dmps[0].config().n_dims;
        let mut out = Trajectory::default();
        let mut boundaries = Vec::with_capacity(n);
        let mut position = start;
        for (i, dmp) in self.dmps.iter().enumerate() {
            let options = RolloutOptions {
                start: position.clone(),
                goal: goals.get(i).cloned().flatten(),
                tau: taus.get(i).copied().flatten(),
                dt: Some(dt),
                tail: max_tail,
                obstacles: None,
            };
            let seg = dmp.rollout(&options)?;
            crate::limits::check_rollout_size(out.t.len() + seg.t.len(), nd)?;
            let tau = options.tau.unwrap_or(dmp.tau());
            // Cut the tail where the segment has settled.
            let n_main = ((tau / dt).round() as usize + 1).min(seg.t.len());
            let peak = seg.yd.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            let settle_speed = SETTLE_FRACTION * peak;
            let settled = (n_main..seg.t.len())
                .find(|&k| seg.yd[k * nd..(k + 1) * nd].iter().all(|v| v.abs() <= settle_speed))
                .map_or(seg.t.len(), |k| k + 1);
            let t_offset = out.t.last().copied().unwrap_or(0.0);
            let skip = usize::from(i > 0);
            for k in skip..settled {
                out.t.push(t_offset + seg.t[k]);
                out.y.extend_from_slice(&seg.y[k * nd..(k + 1) * nd]);
                out.yd.extend_from_slice(&seg.yd[k * nd..(k + 1) * nd]);
                out.ydd.extend_from_slice(&seg.ydd[k * nd..(k + 1) * nd]);
            }
            boundaries.push(out.t.len() - 1);
            position = Some(seg.y[(settled - 1) * nd..settled * nd].to_vec());
        }
        Ok((out, boundaries))
    }
}
