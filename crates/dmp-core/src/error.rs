//! The crate's error type.

/// Everything that can go wrong in dmp-core; each variant names the offending value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A configuration parameter is out of range (n_basis < 1, tau <= 0, dt <= 0 ...).
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// A demonstration cannot be learned from (too few samples, NaN, non-increasing time ...).
    #[error("invalid demonstration: {0}")]
    InvalidDemonstration(String),
    /// An argument has the wrong length or holds NaN/inf.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The primitive was rolled out before being fitted.
    #[error("the DMP has not been fitted to a demonstration")]
    NotFitted,
    /// A linear solve failed (should not happen for valid input).
    #[error("numerical failure: {0}")]
    Numerical(String),
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, Error>;
