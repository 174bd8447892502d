//! Sizes a caller or a file controls, checked before anything is allocated or looped over.
//!
//! The same numbers are documented for Python users in `python/manualbot/limits.py` (a test
//! checks the two agree through `manualbot._core.limits()`). Over a limit the entry point fails
//! with `InvalidParameter`, naming the value and the limit.

use crate::error::{Error, Result};

/// Most dimensions of one DMP.
pub const MAX_DIMS: usize = 1024;
/// Most Gaussian basis functions of one DMP (the least-squares system is `n_basis²`).
pub const MAX_BASIS: usize = 2000;
/// Most values (samples × dimensions, × goals for a batch) of one rollout's output array:
/// 80 MB of float64 per array.
pub const MAX_ROLLOUT_VALUES: usize = 10_000_000;
/// Most point obstacles of one obstacle-avoidance coupling.
pub const MAX_OBSTACLES: usize = 1000;
/// A coupled rollout that leaves the ball of this many scene sizes (the largest of start, goal
/// and obstacle coordinates, plus 1 m) around the origin has diverged.
pub const DIVERGENCE_FACTOR: f64 = 100.0;

/// Fails unless `count` (named `what`) is at most `limit`.
pub fn check_count(what: &str, count: usize, limit: usize) -> Result<()> {
    if count > limit {
        return Err(Error::InvalidParameter(format!("{what} = {count} is over the limit of {limit}")));
    }
    Ok(())
}

/// Fails unless a rollout of `samples` samples of `per_sample` values stays within
/// [`MAX_ROLLOUT_VALUES`] (saturating: a product that overflows is over the limit).
pub fn check_rollout_size(samples: usize, per_sample: usize) -> Result<()> {
    let values = samples.saturating_mul(per_sample);
    if values > MAX_ROLLOUT_VALUES {
        return Err(Error::InvalidParameter(format!(
            "the rollout would hold {samples} samples x {per_sample} values = {values} values, over the limit of \
             {MAX_ROLLOUT_VALUES}; use a larger dt or a shorter tau"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Demonstration, Dmp, DmpConfig, ObstacleAvoidance, RolloutOptions};

    fn fitted(n_dims: usize) -> Dmp {
        let t: Vec<f64> = (0..101).map(|i| f64::from(i) * 0.01).collect();
        let y: Vec<f64> = t.iter().flat_map(|&t| (0..n_dims).map(move |j| (j + 1) as f64 * t * t * (3.0 - 2.0 * t))).collect();
        let mut dmp = Dmp::new(DmpConfig::new(n_dims, 20)).unwrap();
        dmp.fit(&Demonstration { t: &t, y: &y, yd: None, ydd: None }).unwrap();
        dmp
    }

    #[test]
    fn sizes_over_the_limits_are_parameter_errors() {
        for (nd, nb) in [(1, MAX_BASIS + 1), (1, 1_000_000), (MAX_DIMS + 1, 10)] {
            assert!(matches!(Dmp::new(DmpConfig::new(nd, nb)), Err(Error::InvalidParameter(_))), "{nd} x {nb}");
        }
        let dmp = fitted(3);
        let long = RolloutOptions { tau: Some(1e6), dt: Some(0.01), ..Default::default() };
        let err = dmp.rollout(&long).unwrap_err();
        assert!(matches!(&err, Error::InvalidParameter(m) if m.contains("limit")), "{err}");
        let fine = RolloutOptions { dt: Some(1e-7), ..Default::default() };
        assert!(matches!(dmp.rollout_batch(&[1.0, 2.0, 3.0], &fine), Err(Error::InvalidParameter(_))));
        // within the limits the same calls work
        assert!(dmp.rollout(&RolloutOptions { tau: Some(10.0), dt: Some(0.01), ..Default::default() }).is_ok());
        let many = ObstacleAvoidance::new(vec![[0.5, 1.0, 1.5]; MAX_OBSTACLES + 1]);
        let opts = RolloutOptions { obstacles: Some(many), ..Default::default() };
        assert!(matches!(dmp.rollout(&opts), Err(Error::InvalidParameter(_))));
    }

    #[test]
    fn a_diverging_obstacle_coupling_is_reported() {
        let dmp = fitted(3);
        // obstacles along the path with a huge gain: the coupled integration blows up
        let obstacles: Vec<[f64; 3]> = (0..MAX_OBSTACLES).map(|i| { let s = i as f64 / MAX_OBSTACLES as f64; [s + 1e-3, 2.0 * s, 3.0 * s - 1e-3] }).collect();
        let mut avoid = ObstacleAvoidance::new(obstacles);
        avoid.gamma = 1e9;
        let opts = RolloutOptions { obstacles: Some(avoid), ..Default::default() };
        assert!(matches!(dmp.rollout(&opts), Err(Error::InvalidParameter(m)) if m.contains("diverged")));
        let mut exec = dmp.start_execution(&opts).unwrap();
        assert!((0..100).map(|_| exec.step(0.01)).any(|r| matches!(r, Err(Error::InvalidParameter(_)))));
        // a gentle coupling still rolls out
        let opts = RolloutOptions { obstacles: Some(ObstacleAvoidance::new(vec![[0.5, 1.0, 1.4]])), ..Default::default() };
        assert!(dmp.rollout(&opts).is_ok());
    }
}
