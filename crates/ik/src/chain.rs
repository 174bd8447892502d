//! A serial kinematic chain: joints with parent-to-joint origins, axes and limits; forward
//! kinematics (tool pose and every joint frame) and the geometric Jacobian.
//!
//! Conventions (as in URDF): joint `i` sits at `origin_i` in the frame of its parent link; the
//! child link's frame is `origin_i * motion_i(q_i)`, where the motion is a rotation by `q_i`
//! radians about `axis` (revolute), a translation by `q_i` metres along `axis` (prismatic), or
//! nothing (fixed). Poses are in the chain's base frame, lengths in metres.

use nalgebra::{Isometry3, Matrix6xX, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::error::{Error, Result};

/// What a joint does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis by `q` radians.
    Revolute,
    /// Translation along the axis by `q` metres.
    Prismatic,
    /// No motion (contributes only its origin).
    Fixed,
}

impl JointKind {
    /// The URDF name of the kind (`"revolute"`, `"prismatic"`, `"fixed"`).
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Prismatic => "prismatic",
            JointKind::Fixed => "fixed",
        }
    }
}

/// One joint of a serial chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Joint name (from the URDF).
    pub name: String,
    /// Revolute, prismatic or fixed.
    pub kind: JointKind,
    /// Pose of the joint frame in the parent link frame (metres).
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit (rad or m; `-inf` when unlimited; 0 for fixed joints).
    pub lower: f64,
    /// Upper position limit (rad or m; `+inf` when unlimited; 0 for fixed joints).
    pub upper: f64,
    /// Velocity limit (rad/s or m/s; `+inf` when unknown; 0 for fixed joints).
    pub velocity: f64,
}

impl Joint {
    /// The joint's motion for position `q` (identity for fixed joints).
    #[must_use]
    #[inline]
    pub fn motion(&self, q: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Revolute => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&self.axis, q),
            ),
            JointKind::Prismatic => {
                Isometry3::from_parts(Translation3::from(self.axis.into_inner() * q), UnitQuaternion::identity())
            }
            JointKind::Fixed => Isometry3::identity(),
        }
    }

    /// True for revolute and prismatic joints.
    #[must_use]
    pub fn is_movable(&self) -> bool {
        self.kind != JointKind::Fixed
    }
}

/// A serial chain from a base link to a tip link.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    joints: Vec<Joint>,
    /// Indices into `joints` of the movable joints, in chain order.
    movable: Vec<usize>,
    base: String,
    tip: String,
}

impl Chain {
    /// Builds a chain from its joints in order from base to tip.
    ///
    /// # Errors
    /// `InvalidParameter` when there is no movable joint, an axis is zero or non-finite, an origin
    /// is non-finite, or a lower limit exceeds its upper limit.
    pub fn new(joints: Vec<Joint>, base: impl Into<String>, tip: impl Into<String>) -> Result<Self> {
        for j in &joints {
            let o = j.origin.to_homogeneous();
            if o.iter().any(|v| !v.is_finite()) || j.axis.iter().any(|v| !v.is_finite()) {
                return Err(Error::InvalidParameter(format!("joint {}: non-finite origin or axis", j.name)));
            }
            if j.is_movable() && (j.lower.is_nan() || j.upper.is_nan() || j.lower > j.upper) {
                return Err(Error::InvalidParameter(format!(
                    "joint {}: lower limit {} above upper limit {}",
                    j.name, j.lower, j.upper
                )));
            }
        }
        let movable: Vec<usize> = joints.iter().enumerate().filter(|(_, j)| j.is_movable()).map(|(i, _)| i).collect();
        if movable.is_empty() {
            return Err(Error::InvalidParameter("the chain has no movable joint".into()));
        }
        Ok(Self { joints, movable, base: base.into(), tip: tip.into() })
    }

    /// Every joint (fixed ones included), from base to tip.
    #[must_use]
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Number of movable joints (the length of a configuration `q`).
    #[must_use]
    pub fn n_dof(&self) -> usize {
        self.movable.len()
    }

    /// Name of the base link.
    #[must_use]
    pub fn base(&self) -> &str {
        &self.base
    }

    /// Name of the tip link.
    #[must_use]
    pub fn tip(&self) -> &str {
        &self.tip
    }

    /// The movable joints, in configuration order.
    pub fn movable_joints(&self) -> impl Iterator<Item = &Joint> {
        self.movable.iter().map(|&i| &self.joints[i])
    }

    /// The movable joints with every fixed joint folded into the next movable joint's origin,
    /// and the fixed transform from the last movable joint's frame to the tip (the tool frame):
    /// `fk(q) = Π_i origin_i · motion_i(q_i) · tail`.
    #[must_use]
    pub fn folded(&self) -> (Vec<Joint>, Isometry3<f64>) {
        let mut out = Vec::with_capacity(self.n_dof());
        let mut pending = Isometry3::identity();
        for j in &self.joints {
            pending *= j.origin;
            if j.is_movable() {
                let mut f = j.clone();
                f.origin = pending;
                out.push(f);
                pending = Isometry3::identity();
            }
        }
        (out, pending)
    }

    /// Lower limits of the movable joints.
    #[must_use]
    pub fn lower(&self) -> Vec<f64> {
        self.movable_joints().map(|j| j.lower).collect()
    }

    /// Upper limits of the movable joints.
    #[must_use]
    pub fn upper(&self) -> Vec<f64> {
        self.movable_joints().map(|j| j.upper).collect()
    }

    /// Velocity limits of the movable joints (rad/s or m/s).
    #[must_use]
    pub fn velocity(&self) -> Vec<f64> {
        self.movable_joints().map(|j| j.velocity).collect()
    }

    /// Checks that `q` has one finite value per movable joint.
    ///
    /// # Errors
    /// `InvalidInput` on a wrong length or a non-finite value.
    pub fn check_q(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.n_dof() {
            return Err(Error::InvalidInput(format!(
                "configuration has {} values, the chain has {} joints",
                q.len(),
                self.n_dof()
            )));
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidInput(format!("joint value {i} is {}", q[i])));
        }
        Ok(())
    }

    /// True when every `q_i` lies within `[lower_i - tol, upper_i + tol]`.
    #[must_use]
    pub fn within_limits(&self, q: &[f64], tol: f64) -> bool {
        self.movable_joints().zip(q).all(|(j, &v)| v >= j.lower - tol && v <= j.upper + tol)
    }

    /// Tool pose (tip link in the base frame) for configuration `q`. `q` must have `n_dof` values
    /// (unchecked; see [`Chain::check_q`]).
    #[must_use]
    pub fn fk_unchecked(&self, q: &[f64]) -> Isometry3<f64> {
        self.frames(q).last().unwrap_or_else(Isometry3::identity)
    }

    /// The child-link frame of every joint in the base frame, in chain order (`q` unchecked).
    fn frames<'a>(&'a self, q: &'a [f64]) -> impl Iterator<Item = Isometry3<f64>> + 'a {
        let mut k = 0;
        self.joints.iter().scan(Isometry3::identity(), move |t, j| {
            *t *= j.origin;
            if j.is_movable() {
                *t *= j.motion(q[k]);
                k += 1;
            }
            Some(*t)
        })
    }

    /// Tool pose for configuration `q`.
    ///
    /// # Errors
    /// `InvalidInput` when `q` has the wrong length or holds NaN/inf.
    pub fn fk(&self, q: &[f64]) -> Result<Isometry3<f64>> {
        self.check_q(q)?;
        Ok(self.fk_unchecked(q))
    }

    /// The frame of every joint's child link in the base frame (one per joint, fixed ones
    /// included); the last one is the tool pose.
    ///
    /// # Errors
    /// `InvalidInput` when `q` has the wrong length or holds NaN/inf.
    pub fn link_frames(&self, q: &[f64]) -> Result<Vec<Isometry3<f64>>> {
        self.check_q(q)?;
        Ok(self.frames(q).collect())
    }

    /// Geometric Jacobian (6 x n) of the tool frame origin in the base frame: rows 0..3 the
    /// linear velocity (m/s per unit joint rate), rows 3..6 the angular velocity (rad/s).
    /// `q` must be valid (unchecked).
    #[must_use]
    pub fn jacobian_unchecked(&self, q: &[f64]) -> (Isometry3<f64>, Matrix6xX<f64>) {
        let n = self.n_dof();
        let mut axes: Vec<(Vector3<f64>, Point3<f64>, JointKind)> = Vec::with_capacity(n);
        let mut t = Isometry3::identity();
        let mut k = 0;
        for j in &self.joints {
            t *= j.origin;
            if j.is_movable() {
                axes.push((t.rotation * j.axis.into_inner(), Point3::from(t.translation.vector), j.kind));
                t *= j.motion(q[k]);
                k += 1;
            }
        }
        let p = Point3::from(t.translation.vector);
        let mut jac = Matrix6xX::zeros(n);
        for (c, (a, o, kind)) in axes.iter().enumerate() {
            match kind {
                JointKind::Revolute => {
                    let v = a.cross(&(p - o));
                    jac.fixed_view_mut::<3, 1>(0, c).copy_from(&v);
                    jac.fixed_view_mut::<3, 1>(3, c).copy_from(a);
                }
                JointKind::Prismatic => jac.fixed_view_mut::<3, 1>(0, c).copy_from(a),
                JointKind::Fixed => {}
            }
        }
        (t, jac)
    }

    /// Geometric Jacobian (6 x n) at `q`, see [`Chain::jacobian_unchecked`].
    ///
    /// # Errors
    /// `InvalidInput` when `q` has the wrong length or holds NaN/inf.
    pub fn jacobian(&self, q: &[f64]) -> Result<Matrix6xX<f64>> {
        self.check_q(q)?;
        Ok(self.jacobian_unchecked(q).1)
    }
}

/// A revolute joint with a rotation-only or translation-only origin, for building models in code.
#[must_use]
pub(crate) fn revolute(name: &str, origin: Isometry3<f64>, axis: Vector3<f64>, lower: f64, upper: f64, velocity: f64) -> Joint {
    Joint { name: name.into(), kind: JointKind::Revolute, origin, axis: Unit::new_normalize(axis), lower, upper, velocity }
}

/// URDF-style origin: translation `xyz` (m) and fixed-axis roll-pitch-yaw `rpy` (rad).
#[must_use]
pub fn origin_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}
