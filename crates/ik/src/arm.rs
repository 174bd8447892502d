//! [`Arm`]: a serial chain with its fastest applicable solvers, the built-in LWA3, and the batch
//! APIs (parallel over poses with rayon).

use std::f64::consts::FRAC_PI_2;
use std::path::Path;
use std::str::FromStr;

use nalgebra::{Isometry3, Matrix3, Matrix4, Matrix6xX, Rotation3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;

use crate::chain::{origin_xyz_rpy, revolute, Chain, Joint, JointKind};
use crate::error::{Error, Result};
use crate::numeric::{solve_dls, NumericOptions};
use crate::srs::SrsModel;

/// LWA3 base flange to shoulder centre (m), `l1` in the thesis.
pub const LWA3_D_BS: f64 = 0.300;
/// LWA3 shoulder centre to elbow (m), `l2`.
pub const LWA3_D_SE: f64 = 0.328;
/// LWA3 elbow to wrist centre (m), `l3`.
pub const LWA3_D_EW: f64 = 0.2765;
/// LWA3 wrist centre to the bare tool flange (m), `l4` without a tool.
pub const LWA3_D_WF: f64 = 0.1825;
/// LWA3 roll-joint limit (rad), joints 1, 3, 5, 7: the URDF's 3.1415, deliberately not π.
#[allow(clippy::approx_constant)]
pub const LWA3_ROLL_LIMIT: f64 = 3.1415;
/// LWA3 pitch-joint limit (rad), joints 2, 4, 6.
pub const LWA3_PITCH_LIMIT: f64 = 1.97;
/// Velocity limit of every LWA3 joint in the reference URDF (rad/s).
pub const LWA3_VELOCITY: f64 = 2.0;

/// An IK method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Closed-form 7-DOF arm-angle solver (S-R-S arms of the LWA3 layout).
    ArmAngle,
    /// The thesis's analytic solver: joint 3 held at 0, joint 4 positive.
    Thesis,
    /// Damped least squares with joint limits (any chain).
    Numeric,
}

impl FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "arm_angle" => Ok(Method::ArmAngle),
            "thesis" => Ok(Method::Thesis),
            "numeric" => Ok(Method::Numeric),
            other => Err(Error::InvalidParameter(format!(
                "unknown IK method {other:?} (arm_angle, thesis, numeric)"
            ))),
        }
    }
}

/// A serial arm: its chain, and its closed form when it has the LWA3 layout.
#[derive(Debug, Clone)]
pub struct Arm {
    chain: Chain,
    srs: Option<SrsModel>,
    numeric: NumericOptions,
}

/// Converts a 4x4 homogeneous matrix into a rigid transform.
///
/// # Errors
/// `InvalidInput` when it holds NaN/inf, its last row is not `0 0 0 1`, or its rotation block is
/// not orthonormal with determinant +1 (tolerance 1e-6).
pub fn pose_from_matrix(m: &Matrix4<f64>) -> Result<Isometry3<f64>> {
    let (r, p) = rigid_parts(m)?;
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(Translation3::from(p), rot))
}

/// Rotation and translation (m) of a validated 4x4 rigid transform (checks as
/// [`pose_from_matrix`]).
///
/// # Errors
/// `InvalidInput` as [`pose_from_matrix`].
pub fn rigid_parts(m: &Matrix4<f64>) -> Result<(Matrix3<f64>, Vector3<f64>)> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(Error::InvalidInput("pose holds NaN or inf".into()));
    }
    let last = m.row(3);
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
        return Err(Error::InvalidInput(format!("pose's last row is {last}, expected 0 0 0 1")));
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
    if ortho > 1e-6 || r.determinant() < 0.0 {
        return Err(Error::InvalidInput(format!(
            "pose rotation is not a rotation matrix (|RᵀR − I| = {ortho:.2e}, det = {:.4})",
            r.determinant()
        )));
    }
    Ok((r, Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)])))
}

/// A rigid transform from a position (m) and a unit quaternion `w x y z`.
///
/// # Errors
/// `InvalidInput` on NaN/inf or when the quaternion's norm differs from 1 by more than 1e-6.
pub fn pose_from_position_quaternion(p: [f64; 3], wxyz: [f64; 4]) -> Result<Isometry3<f64>> {
    if p.iter().chain(&wxyz).any(|v| !v.is_finite()) {
        return Err(Error::InvalidInput("pose holds NaN or inf".into()));
    }
    let n = wxyz.iter().map(|v| v * v).sum::<f64>().sqrt();
    if (n - 1.0).abs() > 1e-6 {
        return Err(Error::InvalidInput(format!("quaternion (w x y z) has norm {n:.6}, expected a unit quaternion")));
    }
    let q = nalgebra::Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
    Ok(Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), UnitQuaternion::from_quaternion(q)))
}

impl Arm {
    /// Wraps a chain; recognises the LWA3 layout for the closed-form solvers.
    #[must_use]
    pub fn from_chain(chain: Chain) -> Self {
        let srs = SrsModel::detect(&chain);
        Self { chain, srs, numeric: NumericOptions::default() }
    }

    /// The built-in Schunk LWA3 (frames and limits as `lwa3.urdf`: `base_link` to `tool0`), with a
    /// tool of `tool_length` metres along the flange's z axis.
    ///
    /// # Errors
    /// `InvalidParameter` when `tool_length` is negative or non-finite.
    pub fn lwa3(tool_length: f64) -> Result<Self> {
        if !(tool_length.is_finite() && tool_length >= 0.0) {
            return Err(Error::InvalidParameter(format!("tool_length must be finite and ≥ 0 m, got {tool_length}")));
        }
        let (r, p, v) = (LWA3_ROLL_LIMIT, LWA3_PITCH_LIMIT, LWA3_VELOCITY);
        let z = Vector3::z();
        let up = origin_xyz_rpy([0.0, 0.0, 0.0], [FRAC_PI_2, 0.0, 0.0]);
        let down = |len: f64| origin_xyz_rpy([0.0, len, 0.0], [-FRAC_PI_2, 0.0, 0.0]);
        let joints = vec![
            revolute("arm_1_joint", origin_xyz_rpy([0.0, 0.0, LWA3_D_BS], [0.0; 3]), z, -r, r, v),
            revolute("arm_2_joint", up, z, -p, p, v),
            revolute("arm_3_joint", down(LWA3_D_SE), z, -r, r, v),
            revolute("arm_4_joint", up, z, -p, p, v),
            revolute("arm_5_joint", down(LWA3_D_EW), z, -r, r, v),
            revolute("arm_6_joint", up, z, -p, p, v),
            revolute("arm_7_joint", down(LWA3_D_WF), z, -r, r, v),
            Joint {
                name: "tool0_joint".into(),
                kind: JointKind::Fixed,
                origin: origin_xyz_rpy([0.0, 0.0, tool_length], [0.0; 3]),
                axis: Vector3::z_axis(),
                lower: 0.0,
                upper: 0.0,
                velocity: 0.0,
            },
        ];
        Ok(Self::from_chain(Chain::new(joints, "base_link", "tool0")?))
    }

    /// The chain `base` -> `tip` of a URDF file.
    ///
    /// # Errors
    /// See [`crate::urdf::chain_from_urdf_file`].
    pub fn from_urdf_file(path: impl AsRef<Path>, base: &str, tip: &str) -> Result<Self> {
        Ok(Self::from_chain(crate::urdf::chain_from_urdf_file(path, base, tip)?))
    }

    /// The chain `base` -> `tip` of URDF text.
    ///
    /// # Errors
    /// See [`crate::urdf::chain_from_urdf_str`].
    pub fn from_urdf_str(text: &str, base: &str, tip: &str) -> Result<Self> {
        Ok(Self::from_chain(crate::urdf::chain_from_urdf_str(text, base, tip)?))
    }

    /// The kinematic chain.
    #[must_use]
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The closed form, when the arm has the LWA3 layout.
    #[must_use]
    pub fn srs(&self) -> Option<&SrsModel> {
        self.srs.as_ref()
    }

    /// Number of movable joints.
    #[must_use]
    pub fn n_dof(&self) -> usize {
        self.chain.n_dof()
    }

    /// Numeric-solver settings.
    #[must_use]
    pub fn numeric_options(&self) -> &NumericOptions {
        &self.numeric
    }

    /// Replaces the numeric-solver settings.
    pub fn set_numeric_options(&mut self, opts: NumericOptions) {
        self.numeric = opts;
    }

    /// Tool pose (4x4, base frame, metres) at `q`; uses the closed form when available.
    ///
    /// # Errors
    /// `InvalidInput` when `q` has the wrong length or holds NaN/inf.
    pub fn fk(&self, q: &[f64]) -> Result<Matrix4<f64>> {
        self.chain.check_q(q)?;
        Ok(self.fk_unchecked(q))
    }

    #[inline]
    fn fk_unchecked(&self, q: &[f64]) -> Matrix4<f64> {
        match (&self.srs, <&[f64; 7]>::try_from(q)) {
            (Some(s), Ok(q7)) => s.fk_matrix(q7),
            _ => self.chain.fk_unchecked(q).to_homogeneous(),
        }
    }

    /// Frames of every joint's child link (4x4 each, fixed joints included; the last is the tool).
    ///
    /// # Errors
    /// `InvalidInput` when `q` has the wrong length or holds NaN/inf.
    pub fn link_frames(&self, q: &[f64]) -> Result<Vec<Matrix4<f64>>> {
        Ok(self.chain.link_frames(q)?.iter().map(Isometry3::to_homogeneous).collect())
    }

    /// Geometric Jacobian (6 x n: linear rows then angular rows, base frame) at `q`.
    ///
    /// # Errors
    /// `InvalidInput` when `q` has the wrong length or holds NaN/inf.
    pub fn jacobian(&self, q: &[f64]) -> Result<Matrix6xX<f64>> {
        self.chain.jacobian(q)
    }

    /// Tool poses of many configurations: `qs` holds `B * n` values row by row; the result holds
    /// `B * 16` values (each 4x4 row-major). Parallel over configurations.
    ///
    /// # Errors
    /// `InvalidInput` when `qs.len()` is not a multiple of `n` or holds NaN/inf.
    pub fn fk_batch(&self, qs: &[f64]) -> Result<Vec<f64>> {
        let n = self.n_dof();
        if qs.len() % n != 0 {
            return Err(Error::InvalidInput(format!("{} joint values are not a multiple of {n}", qs.len())));
        }
        if let Some(i) = qs.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidInput(format!("configuration {} holds {}", i / n, qs[i])));
        }
        let mut out = vec![0.0; qs.len() / n * 16];
        out.par_chunks_mut(16 * 256).zip(qs.par_chunks(n * 256)).for_each(|(o, q)| {
            for (o, q) in o.chunks_mut(16).zip(q.chunks(n)) {
                let m = self.fk_unchecked(q);
                for r in 0..4 {
                    for c in 0..4 {
                        o[r * 4 + c] = m[(r, c)];
                    }
                }
            }
        });
        Ok(out)
    }

    /// Inverse kinematics of one pose.
    ///
    /// `q_ref`: the configuration to stay near (the current one, or the previous pose's solution
    /// along a path); it also seeds the numeric solver.
    ///
    /// # Errors
    /// `Unreachable` when no configuration within the limits reaches `target`; `NotApplicable`
    /// for an analytic method on an arm without the LWA3 layout; `InvalidInput` for a bad `q_ref`.
    pub fn ik(&self, target: &Isometry3<f64>, method: Method, q_ref: Option<&[f64]>) -> Result<Vec<f64>> {
        if let Some(r) = q_ref {
            self.chain.check_q(r)?;
        }
        self.ik_unchecked(target, method, q_ref, false)
    }

    /// As [`Arm::ik`], and with `q_ref` the arm angle is chosen nearest `q_ref` in joint space
    /// (not only by elbow position): slower (about 25 closed-form evaluations), smoother along
    /// paths.
    ///
    /// # Errors
    /// As [`Arm::ik`].
    pub fn ik_nearest(&self, target: &Isometry3<f64>, method: Method, q_ref: Option<&[f64]>) -> Result<Vec<f64>> {
        if let Some(r) = q_ref {
            self.chain.check_q(r)?;
        }
        self.ik_unchecked(target, method, q_ref, true)
    }

    fn ik_unchecked(&self, target: &Isometry3<f64>, method: Method, q_ref: Option<&[f64]>, refine: bool) -> Result<Vec<f64>> {
        match method {
            Method::Numeric => {
                let seed: Vec<f64> = match q_ref {
                    Some(r) => r.to_vec(),
                    None => self
                        .chain
                        .movable_joints()
                        .map(|j| if j.lower.is_finite() && j.upper.is_finite() { 0.5 * (j.lower + j.upper) } else { 0.0 })
                        .collect(),
                };
                solve_dls(&self.chain, target, &seed, &self.numeric)
            }
            Method::ArmAngle | Method::Thesis => {
                let s = self.srs.as_ref().ok_or_else(|| {
                    Error::NotApplicable(
                        "the analytic solvers need a 7-DOF S-R-S arm of the LWA3 layout; use method \"numeric\"".into(),
                    )
                })?;
                let r = target.rotation.to_rotation_matrix().into_inner();
                let p = target.translation.vector;
                let q_ref7 = q_ref.and_then(|r| <&[f64; 7]>::try_from(r).ok());
                let q = if method == Method::ArmAngle {
                    s.solve_arm_angle(&r, &p, q_ref7, refine)?
                } else {
                    s.solve_thesis(&r, &p, q_ref7)?
                };
                Ok(q.to_vec())
            }
        }
    }

    /// IK of many poses in parallel, each from the same `q_ref`. Returns `B * n` joint values
    /// (NaN rows where unreachable) and one success flag per pose.
    ///
    /// # Errors
    /// `NotApplicable` / `InvalidInput` as [`Arm::ik`]; unreachable poses are flagged, not errors.
    pub fn ik_batch(&self, targets: &[Isometry3<f64>], method: Method, q_ref: Option<&[f64]>) -> Result<(Vec<f64>, Vec<bool>)> {
        if let Some(r) = q_ref {
            self.chain.check_q(r)?;
        }
        if method != Method::Numeric && self.srs.is_none() {
            return Err(Error::NotApplicable(
                "the analytic solvers need a 7-DOF S-R-S arm of the LWA3 layout; use method \"numeric\"".into(),
            ));
        }
        let n = self.n_dof();
        let mut q = vec![f64::NAN; targets.len() * n];
        let mut ok = vec![false; targets.len()];
        let chunk = if method == Method::Numeric { 4 } else { 256 };
        q.par_chunks_mut(n * chunk).zip(ok.par_chunks_mut(chunk)).zip(targets.par_chunks(chunk)).for_each(
            |((qc, okc), tc)| {
                for ((qr, o), t) in qc.chunks_mut(n).zip(okc.iter_mut()).zip(tc) {
                    if let Ok(sol) = self.ik_unchecked(t, method, q_ref, false) {
                        qr.copy_from_slice(&sol);
                        *o = true;
                    }
                }
            },
        );
        Ok((q, ok))
    }
}

impl Arm {
    /// IK of one pose given as a 4x4 homogeneous matrix (validated as [`pose_from_matrix`]); the
    /// closed-form solvers use the matrix directly.
    ///
    /// # Errors
    /// `InvalidInput` when `m` is not a rigid transform; otherwise as [`Arm::ik`].
    pub fn ik_matrix(&self, m: &Matrix4<f64>, method: Method, q_ref: Option<&[f64]>) -> Result<Vec<f64>> {
        if let Some(r) = q_ref {
            self.chain.check_q(r)?;
        }
        let (r, p) = rigid_parts(m)?;
        let q_ref7 = q_ref.and_then(|r| <&[f64; 7]>::try_from(r).ok());
        match (method, &self.srs) {
            (Method::ArmAngle, Some(s)) => Ok(s.solve_arm_angle(&r, &p, q_ref7, false)?.to_vec()),
            (Method::Thesis, Some(s)) => Ok(s.solve_thesis(&r, &p, q_ref7)?.to_vec()),
            _ => {
                let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
                self.ik_unchecked(&Isometry3::from_parts(Translation3::from(p), rot), method, q_ref, false)
            }
        }
    }

    /// IK of many poses given as 4x4 row-major matrices (`poses.len() == 16 * B`), in parallel,
    /// each from the same `q_ref`: `B * n` joint values (NaN rows where unreachable) and one
    /// success flag per pose. The closed-form solvers work on the matrices directly.
    ///
    /// # Errors
    /// `InvalidInput` naming the first pose that is not a rigid transform (or a length that is not
    /// a multiple of 16); `NotApplicable` / `InvalidInput` as [`Arm::ik`].
    pub fn ik_batch_matrices(&self, poses: &[f64], method: Method, q_ref: Option<&[f64]>) -> Result<(Vec<f64>, Vec<bool>)> {
        if poses.len() % 16 != 0 {
            return Err(Error::InvalidInput(format!("{} values are not a whole number of 4x4 poses", poses.len())));
        }
        if let Some(r) = q_ref {
            self.chain.check_q(r)?;
        }
        if method != Method::Numeric && self.srs.is_none() {
            return Err(Error::NotApplicable(
                "the analytic solvers need a 7-DOF S-R-S arm of the LWA3 layout; use method \"numeric\"".into(),
            ));
        }
        let b = poses.len() / 16;
        let n = self.n_dof();
        let parts: Vec<(Matrix3<f64>, Vector3<f64>)> = poses
            .par_chunks(16)
            .enumerate()
            .map(|(i, m)| rigid_parts(&Matrix4::from_row_slice(m)).map_err(|e| Error::InvalidInput(format!("pose {i}: {e}"))))
            .collect::<Result<_>>()?;
        let mut q = vec![f64::NAN; b * n];
        let mut ok = vec![false; b];
        let q_ref7 = q_ref.and_then(|r| <&[f64; 7]>::try_from(r).ok());
        let chunk = if method == Method::Numeric { 4 } else { 512 };
        q.par_chunks_mut(n * chunk).zip(ok.par_chunks_mut(chunk)).zip(parts.par_chunks(chunk)).for_each(
            |((qc, okc), pc)| {
                for ((qr, o), (r, p)) in qc.chunks_mut(n).zip(okc.iter_mut()).zip(pc) {
                    let sol = match (method, &self.srs) {
                        (Method::ArmAngle, Some(s)) => s.solve_arm_angle(r, p, q_ref7, false).map(|v| v.to_vec()),
                        (Method::Thesis, Some(s)) => s.solve_thesis(r, p, q_ref7).map(|v| v.to_vec()),
                        _ => {
                            let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
                            let t = Isometry3::from_parts(Translation3::from(*p), rot);
                            self.ik_unchecked(&t, Method::Numeric, q_ref, false)
                        }
                    };
                    if let Ok(sol) = sol {
                        qr.copy_from_slice(&sol);
                        *o = true;
                    }
                }
            },
        );
        Ok((q, ok))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lwa3_is_srs_and_fast_fk_matches_chain() {
        let arm = Arm::lwa3(0.1).unwrap();
        let s = arm.srs().expect("LWA3 layout recognised");
        let (a, b) = s.lengths();
        assert!((a - LWA3_D_SE).abs() < 1e-12 && (b - LWA3_D_EW).abs() < 1e-12);
        let q = [0.3, -1.2, 2.0, 1.1, -0.4, 0.9, 2.5];
        let fast = arm.fk(&q).unwrap();
        let slow = arm.chain().fk(&q).unwrap().to_homogeneous();
        assert!((fast - slow).abs().max() < 1e-12);
        // Stretched pose: straight up, total height.
        let z = arm.fk(&[0.0; 7]).unwrap()[(2, 3)];
        assert!((z - (LWA3_D_BS + LWA3_D_SE + LWA3_D_EW + LWA3_D_WF + 0.1)).abs() < 1e-12);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let arm = Arm::lwa3(0.0).unwrap();
        assert!(matches!(arm.fk(&[0.0; 6]), Err(Error::InvalidInput(_))));
        assert!(matches!(arm.fk(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]), Err(Error::InvalidInput(_))));
        assert!(matches!(Arm::lwa3(-1.0), Err(Error::InvalidParameter(_))));
        assert!(matches!(pose_from_position_quaternion([0.0; 3], [1.0, 1.0, 0.0, 0.0]), Err(Error::InvalidInput(_))));
        let mut m = Matrix4::identity();
        m[(0, 0)] = 2.0;
        assert!(matches!(pose_from_matrix(&m), Err(Error::InvalidInput(_))));
        let far = pose_from_position_quaternion([2.0, 0.0, 0.5], [1.0, 0.0, 0.0, 0.0]).unwrap();
        assert!(matches!(arm.ik(&far, Method::ArmAngle, None), Err(Error::Unreachable(_))));
        assert!(matches!("foo".parse::<Method>(), Err(Error::InvalidParameter(_))));
    }
}
