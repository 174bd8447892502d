//! Dynamic Movement Primitives (DMPs): learn a movement from demonstrations and replay it with a
//! new start, goal and duration, step by step with online goal changes, or in sequences.
//!
//! * [`Dmp`] — any number of dimensions; original (Ijspeert) or improved (Pastor/Hoffmann)
//!   transformation system ([`Formulation`]); fitted by least squares (faer).
//! * [`CartesianDmp`] — position plus unit-quaternion orientation (Ude et al. 2014).
//! * [`DmpSequence`] — segments joined with continuous position and zero velocity.
//! * [`ObstacleAvoidance`] — coupling term that steers around point obstacles.
//!
//! Units are those of the data (the project uses metres and radians); time is in seconds.
//!
//! ```
//! use dmp_core::{Demonstration, Dmp, DmpConfig, RolloutOptions};
//! let t: Vec<f64> = (0..101).map(|i| i as f64 * 0.01).collect();
//! let y: Vec<f64> = t.iter().map(|&t| t * t * (3.0 - 2.0 * t)).collect();
//! let mut dmp = Dmp::new(DmpConfig::new(1, 30))?;
//! dmp.fit(&Demonstration { t: &t, y: &y, yd: None, ydd: None })?;
//! let out = dmp.rollout(&RolloutOptions { goal: Some(vec![2.0]), ..Default::default() })?;
//! assert!((out.y[out.y.len() - 1] - 2.0).abs() < 0.05);
//! # Ok::<(), dmp_core::Error>(())
//! ```

pub mod basis;
pub mod canonical;
pub mod cartesian;
pub mod coupling;
pub mod derivatives;
pub mod discretize;
pub mod dmp;
pub mod error;
mod fastexp;
pub mod formulation;
pub mod limits;
pub mod quaternion;
pub mod sequence;
mod validate;

pub use basis::GaussianBasis;
pub use canonical::CanonicalSystem;
pub use cartesian::{CartesianDmp, PoseRolloutOptions, PoseTrajectory};
pub use coupling::ObstacleAvoidance;
pub use dmp::{Demonstration, Dmp, DmpConfig, Execution, RolloutOptions, Trajectory};
pub use error::{Error, Result};
pub use formulation::Formulation;
pub use sequence::DmpSequence;
