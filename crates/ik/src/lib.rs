//! Kinematics of the 7-DOF Schunk LWA3 and of general serial arms.
//!
//! * [`chain`]: a serial chain (URDF conventions), forward kinematics, geometric Jacobian.
//! * [`urdf`]: chains from URDF files (via `urdf-rs`).
//! * [`srs`]: closed-form IK of S-R-S arms of the LWA3 layout: the full 7-DOF arm-angle solver
//!   and the thesis's solver (joint 3 = 0).
//! * [`numeric`]: damped-least-squares IK with joint limits for any chain.
//! * [`path`]: IK of Cartesian paths into continuous joint paths.
//! * [`arm`]: [`Arm`], the user-facing model (built-in LWA3, batch APIs).
//!
//! Units: metres, radians, seconds. Poses are tool frames in the arm's base frame.
//!
//! ```
//! use ik::{Arm, Method};
//! let arm = Arm::lwa3(0.0).unwrap();
//! let q = [0.1, 0.5, -0.2, 1.0, 0.3, -0.7, 0.2];
//! let t = ik::pose_from_matrix(&arm.fk(&q).unwrap()).unwrap();
//! let sol = arm.ik(&t, Method::ArmAngle, Some(&q)).unwrap();
//! assert!((arm.fk(&sol).unwrap() - arm.fk(&q).unwrap()).abs().max() < 1e-9);
//! ```

pub mod arm;
pub mod chain;
mod error;
pub mod limits;
pub mod numeric;
pub mod path;
pub mod srs;
pub mod urdf;

/// The linear-algebra crate of the public API (poses are `nalgebra` types).
pub use nalgebra;

pub use arm::{pose_from_matrix, pose_from_position_quaternion, rigid_parts, Arm, Method};
pub use chain::{Chain, Joint, JointKind};
pub use error::{Error, Result};
pub use numeric::NumericOptions;
pub use path::{ik_path, JointPath, PathOptions};
