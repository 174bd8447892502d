//! The error type of the kinematics crate.

/// Errors of the kinematics crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A parameter (tool length, tolerance, method name ...) is outside its valid range.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// An input value has the wrong size, holds NaN/inf, or is not a rigid transform.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// No joint configuration within the joint limits reaches the pose.
    #[error("unreachable: {0}")]
    Unreachable(String),
    /// A URDF file or string is malformed or describes no usable serial chain.
    #[error("malformed URDF: {0}")]
    UrdfFormat(String),
    /// The requested solver does not apply to this chain (e.g. the analytic LWA3 solvers on an
    /// arm that is not an S-R-S arm of the LWA3 layout).
    #[error("solver not applicable: {0}")]
    NotApplicable(String),
}

/// Result alias of the kinematics crate.
pub type Result<T> = std::result::Result<T, Error>;
