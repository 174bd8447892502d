//! Kinematics of the 7-DOF Schunk LWA3 (forward, analytic and numeric inverse).
//!
//! Units: metres, radians. Built out by the kinematics issue.

/// Errors of the kinematics crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is outside its valid range.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
}
