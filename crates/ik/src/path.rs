//! Trajectory IK: a Cartesian path into a continuous joint path.
//!
//! Pose `i` is solved with the solution of pose `i − 1` (or `q_start`) as the reference, so the
//! branch and arm angle stay nearest the previous configuration. A step is *discontinuous* when
//! some joint moves faster than its velocity limit (with `dt`) or by more than `max_step`
//! (without). At such a step the numeric solver, seeded with the previous configuration, is
//! tried as well and kept when it moves less. Unreachable poses get NaN rows and `ok = false`;
//! the next reachable pose is compared with the last reachable one, so a jump across an
//! unreachable stretch is reported, never hidden.

use nalgebra::Isometry3;

use crate::arm::{Arm, Method};
use crate::error::{Error, Result};

/// How continuity is judged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathOptions {
    /// Time between poses (s). With it, a step is continuous when every joint stays within its
    /// velocity limit; without it, `max_step` applies.
    pub dt: Option<f64>,
    /// Largest joint change between consecutive poses (rad or m) when `dt` is not given.
    pub max_step: f64,
    /// The solver tried first.
    pub method: Method,
}

impl Default for PathOptions {
    fn default() -> Self {
        Self { dt: None, max_step: 0.2, method: Method::ArmAngle }
    }
}

/// A joint path.
#[derive(Debug, Clone, PartialEq)]
pub struct JointPath {
    /// `N * n` joint values, row by row (NaN rows where `ok` is false).
    pub q: Vec<f64>,
    /// Per pose: a solution within the joint limits was found.
    pub ok: Vec<bool>,
    /// Indices `i` where the step from the previous reachable configuration to `q[i]` breaks the
    /// continuity rule (index 0: the step from `q_start`).
    pub discontinuities: Vec<usize>,
    /// Per pose: the largest joint step from the previous reachable configuration, as a fraction
    /// of the allowed step (≤ 1 is continuous; 0 for the first pose without `q_start`; NaN where
    /// unreachable).
    pub step_ratio: Vec<f64>,
}

/// Solves a path of tool poses (base frame, metres) into joint configurations.
///
/// # Errors
/// `InvalidParameter` for a non-positive `dt`/`max_step`; `InvalidInput` for a bad `q_start`;
/// `NotApplicable` when `opts.method` needs the LWA3 layout and the arm lacks it.
pub fn ik_path(arm: &Arm, targets: &[Isometry3<f64>], q_start: Option<&[f64]>, opts: &PathOptions) -> Result<JointPath> {
    let n = arm.n_dof();
    if let Some(dt) = opts.dt {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::InvalidParameter(format!("dt must be > 0 s, got {dt}")));
        }
    } else if !(opts.max_step.is_finite() && opts.max_step > 0.0) {
        return Err(Error::InvalidParameter(format!("max_step must be > 0, got {}", opts.max_step)));
    }
    if let Some(q0) = q_start {
        arm.chain().check_q(q0)?;
        if !arm.chain().within_limits(q0, 1e-6) {
            return Err(Error::InvalidInput("q_start is outside the joint limits".into()));
        }
    }
    if opts.method != Method::Numeric && arm.srs().is_none() {
        return Err(Error::NotApplicable(
            "the analytic solvers need a 7-DOF S-R-S arm of the LWA3 layout; use method \"numeric\"".into(),
        ));
    }
    let allowed: Vec<f64> = match opts.dt {
        Some(dt) => arm.chain().velocity().iter().map(|v| v * dt).collect(),
        None => vec![opts.max_step; n],
    };
    let ratio = |a: &[f64], b: &[f64]| -> f64 {
        a.iter().zip(b).zip(&allowed).map(|((x, y), m)| (x - y).abs() / m).fold(0.0, f64::max)
    };
    let mut out = JointPath {
        q: vec![f64::NAN; targets.len() * n],
        ok: vec![false; targets.len()],
        discontinuities: Vec::new(),
        step_ratio: vec![f64::NAN; targets.len()],
    };
    let mut prev: Option<Vec<f64>> = q_start.map(<[f64]>::to_vec);
    for (i, t) in targets.iter().enumerate() {
        let first = arm.ik_nearest(t, opts.method, prev.as_deref());
        let mut best: Option<(Vec<f64>, f64)> = match (&first, &prev) {
            (Ok(q), Some(p)) => Some((q.clone(), ratio(q, p))),
            (Ok(q), None) => Some((q.clone(), 0.0)),
            (Err(_), _) => None,
        };
        // A jump (or a failure) right after a reachable pose: look for a nearby solution
        // numerically from the previous configuration.
        if let Some(p) = &prev {
            if best.as_ref().is_none_or(|(_, r)| *r > 1.0) && opts.method != Method::Numeric {
                if let Ok(qn) = arm.ik(t, Method::Numeric, Some(p)) {
                    let r = ratio(&qn, p);
                    if best.as_ref().is_none_or(|(_, br)| r < *br) {
                        best = Some((qn, r));
                    }
                }
            }
        }
        if let Some((q, r)) = best {
            if r > 1.0 {
                out.discontinuities.push(i);
            }
            out.q[i * n..(i + 1) * n].copy_from_slice(&q);
            out.ok[i] = true;
            out.step_ratio[i] = r;
            prev = Some(q);
        }
    }
    Ok(out)
}
