//! Input checks shared by every entry point; each error names the offending value.

use crate::dmp::Demonstration;
use crate::error::{Error, Result};

/// Fails unless every value is finite, naming the first bad index.
pub fn check_finite(name: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(Error::InvalidInput(format!("{name}: value {} at index {i} is not finite", values[i]))),
    }
}

/// Fails unless `value` is finite and > 0.
pub fn check_positive(name: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter(format!("{name} must be finite and > 0, got {value}")))
    }
}

/// Checks a demonstration against `dims` and returns its number of samples.
pub fn validate_demonstration(demo: &Demonstration<'_>, dims: usize) -> Result<usize> {
    let n = demo.t.len();
    if n < 3 {
        return Err(Error::InvalidDemonstration(format!("needs at least 3 samples, got {n}")));
    }
    let shape_err = |name: &str, len: usize| {
        Error::InvalidDemonstration(format!(
            "{name} has {len} values, expected {n} samples x {dims} dimensions = {}",
            n * dims
        ))
    };
    if demo.y.len() != n * dims {
        return Err(shape_err("Y", demo.y.len()));
    }
    for (name, values) in [("velocities", demo.yd), ("accelerations", demo.ydd)] {
        if let Some(values) = values {
            if values.len() != n * dims {
                return Err(shape_err(name, values.len()));
            }
        }
    }
    let as_demo_err = |err: Error| match err {
        Error::InvalidInput(msg) => Error::InvalidDemonstration(msg),
        other => other,
    };
    check_finite("t", demo.t).map_err(as_demo_err)?;
    check_finite("Y", demo.y).map_err(as_demo_err)?;
    if let Some(yd) = demo.yd {
        check_finite("velocities", yd).map_err(as_demo_err)?;
    }
    if let Some(ydd) = demo.ydd {
        check_finite("accelerations", ydd).map_err(as_demo_err)?;
    }
    if let Some(i) = demo.t.windows(2).position(|w| w[1] <= w[0]) {
        return Err(Error::InvalidDemonstration(format!(
            "time stamps must increase strictly: t[{}] = {} is not after t[{i}] = {}",
            i + 1,
            demo.t[i + 1],
            demo.t[i]
        )));
    }
    Ok(n)
}
