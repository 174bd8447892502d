//! Dynamic Movement Primitives (DMPs).
pub mod error;
pub use error::{Error, Result};
