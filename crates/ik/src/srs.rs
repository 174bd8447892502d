//! Closed-form kinematics of 7-DOF S-R-S arms of the LWA3 layout.
//!
//! # Model
//! In a local frame at the shoulder centre (joints 1, 2, 3 intersect) whose z axis points along
//! the stretched arm, the LWA3 (and every arm with its joint layout: roll, pitch, roll, pitch,
//! roll, pitch, roll, zero offsets) is
//!
//! ```text
//! R(θ) = Rz(θ1) Ry(θ2) Rz(θ3) Ry(θ4) Rz(θ5) Ry(θ6) Rz(θ7)
//! wrist centre W(θ) = d_se · Rz(θ1)Ry(θ2) e_z + d_ew · Rz(θ1)Ry(θ2)Rz(θ3)Ry(θ4) e_z
//! ```
//!
//! (standard DH with alternating twists ∓90°, which collapse to z-y-z Euler factors), with
//! `q_i = sign_i · θ_i` (the LWA3 URDF pitch joints 2, 4, 6 turn about −y, so their sign is −1).
//! The arm's base and tool frames are two fixed transforms around it:
//! `T_base_tool(q) = T_base_shoulder · [R(θ), W(θ)] · T_wrist_tool`.
//! [`SrsModel::detect`] recovers that structure from any [`Chain`] and verifies it numerically,
//! so the same solvers serve `Arm.lwa3()` and URDF files of the same layout.
//!
//! # Solvers
//! * [`SrsModel::solve_arm_angle`] — all seven joints in closed form, parametrised by the arm
//!   angle ψ (the elbow's angle on its circle about the shoulder–wrist line; Shimizu et al.,
//!   IEEE T-RO 2008). The joint-limit constraints of the pitch joints 2 and 6 are sinusoids in ψ,
//!   so their feasible ψ set is computed exactly (two arcs, intersected); within it the ψ nearest
//!   the reference configuration's elbow is used, then the nearest of the eight branches
//!   (shoulder, elbow, wrist flips). Roll-joint limits are checked on the result; if every branch
//!   fails there, the feasible arcs are sampled.
//! * [`SrsModel::solve_thesis`] — the thesis's restriction (joint 3 held at 0, joint 4 positive):
//!   wrist centre `O6 = A − Z7·l4`, a planar two-link problem for joints 2 and 4 in the vertical
//!   plane through the wrist centre (joint 1 = its azimuth, or azimuth + π), then z-y-z Euler
//!   angles for the wrist. The thesis writes the base axis as x; here the base axis is z (URDF).

use std::f64::consts::{PI, TAU};

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::chain::{Chain, JointKind};
use crate::error::{Error, Result};

/// Joint-limit tolerance (rad) used when validating closed-form solutions.
pub const LIMIT_TOL: f64 = 1e-9;

/// A 7-DOF S-R-S arm of the LWA3 layout in closed form.
#[derive(Debug, Clone, PartialEq)]
pub struct SrsModel {
    /// Rotation of the local shoulder frame in the base frame.
    rb: Matrix3<f64>,
    /// Shoulder centre in the base frame (m).
    pb: Vector3<f64>,
    /// Rotation of the tool frame in the local wrist frame.
    rt: Matrix3<f64>,
    /// Tool origin in the local wrist frame (m).
    pt: Vector3<f64>,
    /// Shoulder-to-elbow length (m).
    d_se: f64,
    /// Elbow-to-wrist length (m).
    d_ew: f64,
    /// `q_i = sign_i · θ_i`.
    sign: [f64; 7],
    lower: [f64; 7],
    upper: [f64; 7],
    /// Joint range reaches beyond (−π, π]: 2π-equivalents must be searched.
    wide: [bool; 7],
}

/// Geometry of one target shared by every arm angle.
struct Target {
    /// Wrist orientation in the local frame.
    rf: Matrix3<f64>,
    /// Wrist centre in the local frame (shoulder at the origin).
    x: Vector3<f64>,
    xh: Vector3<f64>,
    v: Vector3<f64>,
    w: Vector3<f64>,
    ca: f64,
    sa: f64,
}

#[inline]
fn mul_rz(m: &mut Matrix3<f64>, a: f64) {
    let (s, c) = a.sin_cos();
    for r in 0..3 {
        let (m0, m1) = (m[(r, 0)], m[(r, 1)]);
        m[(r, 0)] = c * m0 + s * m1;
        m[(r, 1)] = -s * m0 + c * m1;
    }
}

#[inline]
fn mul_ry(m: &mut Matrix3<f64>, b: f64) {
    let (s, c) = b.sin_cos();
    for r in 0..3 {
        let (m0, m2) = (m[(r, 0)], m[(r, 2)]);
        m[(r, 0)] = c * m0 - s * m2;
        m[(r, 2)] = s * m0 + c * m2;
    }
}

#[inline]
fn rz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Wraps an angle to (−π, π].
#[inline]
#[must_use]
pub fn wrap(a: f64) -> f64 {
    // Fast path for the usual |a| < 3π.
    let b = if a > PI {
        a - TAU
    } else if a <= -PI {
        a + TAU
    } else {
        return a;
    };
    if b > -PI && b <= PI {
        return b;
    }
    let r = (a + PI).rem_euclid(TAU) - PI;
    if r <= -PI { r + TAU } else { r }
}

/// z-y-z Euler angles `(a, b, c)` with `m = Rz(a) Ry(b) Rz(c)`, `b ∈ [0, π]`; when `b` is 0 or π
/// (gimbal lock) `a = a_ref`.
#[inline]
fn zyz(m: &Matrix3<f64>, a_ref: f64) -> (f64, f64, f64) {
    let h = m[(0, 2)].hypot(m[(1, 2)]);
    let b = h.atan2(m[(2, 2)]);
    if h > 1e-10 {
        (m[(1, 2)].atan2(m[(0, 2)]), b, m[(2, 1)].atan2(-m[(2, 0)]))
    } else if m[(2, 2)] > 0.0 {
        // Rz(a + c)
        let sum = m[(1, 0)].atan2(m[(0, 0)]);
        (a_ref, b, sum - a_ref)
    } else {
        // Rz(a) Ry(π) Rz(c) = Rz(a − c) Ry(π)
        let diff = (-m[(1, 0)]).atan2(-m[(0, 0)]);
        (a_ref, b, a_ref - diff)
    }
}

impl SrsModel {
    /// Recognises the LWA3 joint layout in `chain` (7 revolute joints; axes 1–2, 3–4, 5–6
    /// intersecting; roll/pitch alternating; zero offsets) and returns its closed form, verified
    /// against the chain's forward kinematics on a set of configurations. `None` when the chain
    /// has another layout.
    #[must_use]
    pub fn detect(chain: &Chain) -> Option<Self> {
        if chain.n_dof() != 7 || chain.movable_joints().any(|j| j.kind != JointKind::Revolute) {
            return None;
        }
        // Joint axes as lines in the base frame at q = 0.
        let mut lines: Vec<(Point3<f64>, Vector3<f64>)> = Vec::with_capacity(7);
        let mut t = Isometry3::identity();
        for j in chain.joints() {
            t *= j.origin;
            if j.is_movable() {
                lines.push((Point3::from(t.translation.vector), t.rotation * j.axis.into_inner()));
            }
        }
        let s0 = closest_point(&lines[0], &lines[1])?;
        let e0 = closest_point(&lines[2], &lines[3])?;
        let w0 = closest_point(&lines[4], &lines[5])?;
        let d_se = (e0 - s0).norm();
        let d_ew = (w0 - e0).norm();
        if d_se < 1e-6 || d_ew < 1e-6 {
            return None;
        }
        let zb = (e0 - s0) / d_se;
        let yb = lines[1].1;
        if yb.dot(&zb).abs() > 1e-6 {
            return None;
        }
        let xb = yb.cross(&zb);
        let rb = Matrix3::from_columns(&[xb, yb, zb]);
        let mut sign = [1.0; 7];
        for (i, (_, a)) in lines.iter().enumerate() {
            let local = if i % 2 == 0 { zb } else { yb };
            let d = a.dot(&local);
            if (d.abs() - 1.0).abs() > 1e-6 {
                return None;
            }
            sign[i] = d.signum();
        }
        // Tool frame from the zero configuration.
        let f0 = chain.fk_unchecked(&[0.0; 7]);
        let l0 = Isometry3::from_parts(
            Translation3::from(s0.coords + zb * (d_se + d_ew)),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rb)),
        );
        let tool = l0.inverse() * f0;
        let mut lower = [0.0; 7];
        let mut upper = [0.0; 7];
        for (i, j) in chain.movable_joints().enumerate() {
            lower[i] = j.lower;
            upper[i] = j.upper;
        }
        let model = Self {
            rb,
            pb: s0.coords,
            rt: tool.rotation.to_rotation_matrix().into_inner(),
            pt: tool.translation.vector,
            d_se,
            d_ew,
            sign,
            lower,
            upper,
            wide: std::array::from_fn(|i| lower[i] < -PI || upper[i] > PI),
        };
        // Verify on deterministic pseudo-random configurations.
        let mut seed = 0x2545_F491_4F6C_DD1Du64;
        for _ in 0..16 {
            let mut q = [0.0; 7];
            for v in &mut q {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                *v = (seed as f64 / u64::MAX as f64) * 6.0 - 3.0;
            }
            let a = chain.fk_unchecked(&q).to_homogeneous();
            let b = model.fk_matrix(&q);
            if (a - b).abs().max() > 1e-9 {
                return None;
            }
        }
        Some(model)
    }

    /// Shoulder-to-elbow and elbow-to-wrist lengths (m).
    #[must_use]
    pub fn lengths(&self) -> (f64, f64) {
        (self.d_se, self.d_ew)
    }

    /// Forward kinematics: rotation and position (m) of the tool in the base frame.
    #[must_use]
    #[inline]
    pub fn fk(&self, q: &[f64; 7]) -> (Matrix3<f64>, Vector3<f64>) {
        let th: [f64; 7] = std::array::from_fn(|i| self.sign[i] * q[i]);
        let mut m = rz(th[0]);
        mul_ry(&mut m, th[1]);
        let u = m.column(2).into_owned();
        mul_rz(&mut m, th[2]);
        mul_ry(&mut m, th[3]);
        let f = m.column(2).into_owned();
        mul_rz(&mut m, th[4]);
        mul_ry(&mut m, th[5]);
        mul_rz(&mut m, th[6]);
        let wrist = u * self.d_se + f * self.d_ew;
        let r = self.rb * m * self.rt;
        let p = self.rb * (wrist + m * self.pt) + self.pb;
        (r, p)
    }

    /// Forward kinematics as a 4x4 homogeneous matrix.
    #[must_use]
    pub fn fk_matrix(&self, q: &[f64; 7]) -> nalgebra::Matrix4<f64> {
        let (r, p) = self.fk(q);
        let mut m = nalgebra::Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&p);
        m
    }

    /// Elbow position (m, base frame) of configuration `q`.
    #[must_use]
    pub fn elbow(&self, q: &[f64; 7]) -> Vector3<f64> {
        let mut m = rz(self.sign[0] * q[0]);
        mul_ry(&mut m, self.sign[1] * q[1]);
        self.rb * m.column(2) * self.d_se + self.pb
    }

    /// Local wrist geometry of a target pose; `Unreachable` when the wrist centre is out of reach.
    /// Local wrist orientation and wrist centre of a target; `Unreachable` when out of reach.
    #[inline]
    fn wrist(&self, r: &Matrix3<f64>, p: &Vector3<f64>) -> Result<(Matrix3<f64>, Vector3<f64>, f64)> {
        let rbt = self.rb.transpose();
        let rf = rbt * r * self.rt.transpose();
        let x = rbt * (p - self.pb) - rf * self.pt;
        let l = x.norm();
        let (lo, hi) = ((self.d_se - self.d_ew).abs(), self.d_se + self.d_ew);
        if !(l >= lo - 1e-12 && l <= hi + 1e-12) || l < 1e-9 {
            return Err(Error::Unreachable(format!(
                "wrist centre at {l:.4} m from the shoulder, reachable range is [{lo:.4}, {hi:.4}] m"
            )));
        }
        Ok((rf, x, l))
    }

    fn target(&self, r: &Matrix3<f64>, p: &Vector3<f64>) -> Result<Target> {
        let (rf, x, l) = self.wrist(r, p)?;
        let xh = x / l;
        let ca = ((self.d_se * self.d_se + l * l - self.d_ew * self.d_ew) / (2.0 * self.d_se * l)).clamp(-1.0, 1.0);
        let sa = (1.0 - ca * ca).max(0.0).sqrt();
        let ez = Vector3::z();
        let mut v = ez - xh * xh.z;
        if v.norm() < 1e-6 {
            let ex = Vector3::x();
            v = ex - xh * xh.x;
        }
        let v = v.normalize();
        let w = xh.cross(&v);
        Ok(Target { rf, x, xh, v, w, ca, sa })
    }

    /// `q` from DH angles with every joint moved by 2π·k nearest `reference` within its limits;
    /// `None` when some joint cannot be brought within its limits.
    #[inline]
    fn to_q(&self, th: &[f64; 7], reference: &[f64; 7]) -> Option<[f64; 7]> {
        let mut q = [0.0; 7];
        for i in 0..7 {
            let mut a = wrap(self.sign[i] * th[i]);
            let (lo, hi) = (self.lower[i] - LIMIT_TOL, self.upper[i] + LIMIT_TOL);
            if !self.wide[i] {
                if a < lo || a > hi {
                    return None;
                }
                q[i] = a;
                continue;
            }
            // The 2π multiple nearest the reference, then into the limits if possible.
            let k = ((reference[i] - a) / TAU).round();
            a += k * TAU;
            if a < lo {
                a += TAU * ((lo - a) / TAU).ceil();
            } else if a > hi {
                a -= TAU * ((a - hi) / TAU).ceil();
            }
            if a < lo || a > hi {
                return None;
            }
            q[i] = a;
        }
        Some(q)
    }

    /// The eight branches at arm angle `psi`; the valid one nearest `reference` (squared joint
    /// distance) together with its distance.
    fn best_at(&self, t: &Target, psi: f64, reference: &[f64; 7]) -> Option<([f64; 7], f64)> {
        let th_ref: [f64; 7] = std::array::from_fn(|i| self.sign[i] * reference[i]);
        let (s, c) = psi.sin_cos();
        let u = t.xh * t.ca + (t.v * c + t.w * s) * t.sa;
        let h = u.x.hypot(u.y);
        let th2 = h.atan2(u.z);
        let th1 = if h > 1e-10 { u.y.atan2(u.x) } else { th_ref[0] };
        let f = (t.x - u * self.d_se).normalize();
        let mut r02 = rz(th1);
        mul_ry(&mut r02, th2);
        let f2 = r02.transpose() * f;
        let h2 = f2.x.hypot(f2.y);
        let th4 = h2.atan2(f2.z);
        let th3 = if h2 > 1e-10 { f2.y.atan2(f2.x) } else { th_ref[2] };
        let mut r04 = r02;
        mul_rz(&mut r04, th3);
        mul_ry(&mut r04, th4);
        let r47 = r04.transpose() * t.rf;
        let (th5, th6, th7) = zyz(&r47, th_ref[4]);
        let base = [th1, th2, th3, th4, th5, th6, th7];
        let mut best: Option<([f64; 7], f64)> = None;
        for flips in 0..8u8 {
            let mut th = base;
            if flips & 1 != 0 {
                th[0] += PI;
                th[1] = -th[1];
                th[2] += PI;
            }
            if flips & 2 != 0 {
                th[2] += PI;
                th[3] = -th[3];
                th[4] += PI;
            }
            if flips & 4 != 0 {
                th[4] += PI;
                th[5] = -th[5];
                th[6] += PI;
            }
            if let Some(q) = self.to_q(&th, reference) {
                let d: f64 = q.iter().zip(reference).map(|(a, b)| (a - b) * (a - b)).sum();
                if best.is_none_or(|(_, bd)| d < bd) {
                    best = Some((q, d));
                }
            }
        }
        best
    }

    /// Arm angle ψ (rad) of the elbow position `elbow` (base frame) on the target's elbow circle.
    fn psi_of_elbow(&self, t: &Target, elbow: &Vector3<f64>) -> f64 {
        let e = self.rb.transpose() * (elbow - self.pb);
        e.dot(&t.w).atan2(e.dot(&t.v))
    }

    /// The arm angle of configuration `q` for its own pose (rad, in (−π, π]).
    #[must_use]
    pub fn arm_angle(&self, q: &[f64; 7]) -> f64 {
        let (r, p) = self.fk(q);
        match self.target(&r, &p) {
            Ok(t) => self.psi_of_elbow(&t, &self.elbow(q)),
            Err(_) => 0.0,
        }
    }

    /// ψ arcs where the pitch joints 2 and 6 can be within their limits (either sign).
    fn feasible_arcs(&self, t: &Target) -> Arcs {
        let m2 = self.lower[1].abs().max(self.upper[1].abs());
        let m6 = self.lower[5].abs().max(self.upper[5].abs());
        // Joint 2: angle between base-local z and u(ψ) at most m2.
        let a2 = if m2 >= PI {
            Some(FULL)
        } else {
            arc_ge(t.ca * t.xh.z, t.sa * t.v.z, t.sa * t.w.z, m2.cos())
        };
        // Joint 6: angle between forearm f(ψ) = (x − d_se u(ψ))/d_ew and wrist z at most m6.
        let a6 = if m6 >= PI {
            Some(FULL)
        } else {
            let zf = t.rf.column(2).into_owned();
            let k = m6.cos() * self.d_ew - t.x.dot(&zf);
            arc_ge(
                -self.d_se * t.ca * t.xh.dot(&zf),
                -self.d_se * t.sa * t.v.dot(&zf),
                -self.d_se * t.sa * t.w.dot(&zf),
                k,
            )
        };
        match (a2, a6) {
            (Some(a), Some(b)) => intersect(a, b),
            _ => Arcs::default(),
        }
    }

    /// Full 7-DOF closed-form IK by arm-angle parametrisation.
    ///
    /// `r`, `p`: target tool rotation and position (m) in the base frame. `q_ref`: the
    /// configuration to stay near (its elbow picks the arm angle, then the nearest branch is
    /// taken); without it the feasible arm angle nearest "elbow up" (ψ = 0: the elbow in the
    /// vertical plane through the shoulder–wrist line, on the upper side) and the branch nearest
    /// the middle of the joint ranges are used.
    ///
    /// # Errors
    /// `Unreachable` when no configuration within the joint limits reaches the pose.
    ///
    /// `refine`: with a `q_ref`, move the arm angle further (within ±0.35 rad and the feasible
    /// arcs) to the one whose configuration is nearest `q_ref` in joint space, not only in elbow
    /// position (a 1-D search of about 25 evaluations; used for paths).
    pub fn solve_arm_angle(
        &self,
        r: &Matrix3<f64>,
        p: &Vector3<f64>,
        q_ref: Option<&[f64; 7]>,
        refine: bool,
    ) -> Result<[f64; 7]> {
        let t = self.target(r, p)?;
        // Elbow joint: fixed by the shoulder–wrist distance.
        let c4 = ((t.x.norm_squared() - self.d_se * self.d_se - self.d_ew * self.d_ew) / (2.0 * self.d_se * self.d_ew))
            .clamp(-1.0, 1.0);
        let th4 = c4.acos();
        let m4 = self.lower[3].abs().max(self.upper[3].abs());
        if th4 > m4 + LIMIT_TOL {
            return Err(Error::Unreachable(format!(
                "the elbow (joint 4) would need {th4:.4} rad, its limit is {m4:.4} rad"
            )));
        }
        let arcs = self.feasible_arcs(&t);
        if arcs.n == 0 {
            return Err(Error::Unreachable(
                "no arm angle keeps joints 2 and 6 within their limits for this pose".into(),
            ));
        }
        let mid: [f64; 7] = std::array::from_fn(|i| mid_range(self.lower[i], self.upper[i]));
        let reference = q_ref.copied().unwrap_or(mid);
        let psi = match q_ref {
            Some(qr) => arcs.nearest(self.psi_of_elbow(&t, &self.elbow(qr))),
            // Elbow up: ψ = 0 puts the elbow on the side of the base z axis.
            None => arcs.nearest(0.0),
        };
        if let Some(found) = self.best_at(&t, psi, &reference) {
            if refine && q_ref.is_some() {
                return Ok(self.refine_psi(&t, &arcs, psi, &reference, found).0);
            }
            return Ok(found.0);
        }
        // Roll-joint limits failed at that arm angle (e.g. a symmetric pose that puts a roll
        // joint exactly at ±π with limits of ±3.1415): nearby arm angles first, then the whole
        // feasible arcs.
        for dpsi in [1e-3, 3e-3, 1e-2, 3e-2, 0.1] {
            let mut found: Option<([f64; 7], f64)> = None;
            for cand in [psi + dpsi, psi - dpsi] {
                if !arcs.contains(cand) {
                    continue;
                }
                if let Some((q, d)) = self.best_at(&t, cand, &reference) {
                    if found.is_none_or(|(_, bd)| d < bd) {
                        found = Some((q, d));
                    }
                }
            }
            if let Some((q, _)) = found {
                return Ok(q);
            }
        }
        let mut best: Option<([f64; 7], f64)> = None;
        for k in 0..arcs.n {
            let (lo, hi) = arcs.pieces[k];
            const N: usize = 48;
            for s in 0..N {
                let psi = lo + (hi - lo) * (s as f64 + 0.5) / N as f64;
                if let Some((q, d)) = self.best_at(&t, psi, &reference) {
                    if best.is_none_or(|(_, bd)| d < bd) {
                        best = Some((q, d));
                    }
                }
            }
        }
        best.map(|(q, _)| q).ok_or_else(|| {
            Error::Unreachable("every arm angle violates a roll-joint limit for this pose".into())
        })
    }

    /// Joint-space nearest arm angle around `psi0`: a scan of the window, then golden-section.
    fn refine_psi(
        &self,
        t: &Target,
        arcs: &Arcs,
        psi0: f64,
        reference: &[f64; 7],
        start: ([f64; 7], f64),
    ) -> ([f64; 7], f64) {
        const HALF: f64 = 0.35;
        let (lo, hi) = arcs.window(psi0, HALF);
        let mut best = (start.0, start.1, psi0);
        let cost = |psi: f64| self.best_at(t, psi, reference);
        const N: usize = 10;
        for k in 0..=N {
            let psi = lo + (hi - lo) * k as f64 / N as f64;
            if let Some((q, d)) = cost(psi) {
                if d < best.1 {
                    best = (q, d, psi);
                }
            }
        }
        let step = (hi - lo) / N as f64;
        let (mut a, mut b) = ((best.2 - step).max(lo), (best.2 + step).min(hi));
        const G: f64 = 0.618_033_988_749_894_9;
        let mut c = b - G * (b - a);
        let mut d = a + G * (b - a);
        let f = |psi: f64| cost(psi).map_or(f64::INFINITY, |(_, v)| v);
        let (mut fc, mut fd) = (f(c), f(d));
        for _ in 0..14 {
            if fc < fd {
                b = d;
                d = c;
                fd = fc;
                c = b - G * (b - a);
                fc = f(c);
            } else {
                a = c;
                c = d;
                fc = fd;
                d = a + G * (b - a);
                fd = f(d);
            }
        }
        if let Some((q, v)) = cost(0.5 * (a + b)) {
            if v < best.1 {
                best = (q, v, 0.5 * (a + b));
            }
        }
        (best.0, best.1)
    }

    /// Every branch of the thesis solver (joint 3 = 0, joint 4 > 0) within the joint limits:
    /// up to four configurations (joint 1 = azimuth or azimuth + π; two wrist flips).
    ///
    /// # Errors
    /// `Unreachable` when the wrist centre is out of reach.
    pub fn thesis_branches(&self, r: &Matrix3<f64>, p: &Vector3<f64>, q_ref: Option<&[f64; 7]>) -> Result<Vec<[f64; 7]>> {
        let (rf, x, _) = self.wrist(r, p)?;
        let mut out = Vec::with_capacity(4);
        self.thesis_each(&rf, &x, q_ref, |q| out.push(q));
        Ok(out)
    }

    fn thesis_each(&self, rf: &Matrix3<f64>, x: &Vector3<f64>, q_ref: Option<&[f64; 7]>, mut sink: impl FnMut([f64; 7])) {
        let mid: [f64; 7] = std::array::from_fn(|i| mid_range(self.lower[i], self.upper[i]));
        let reference = q_ref.copied().unwrap_or(mid);
        let th_ref: [f64; 7] = std::array::from_fn(|i| self.sign[i] * reference[i]);
        let (d1, d2) = (self.d_se, self.d_ew);
        let c4 = ((x.norm_squared() - d1 * d1 - d2 * d2) / (2.0 * d1 * d2)).clamp(-1.0, 1.0);
        // q4 = sign4 · θ4 > 0.
        let th4 = self.sign[3] * c4.acos();
        let (s4, c4) = th4.sin_cos();
        let (k1, k2) = (d1 + d2 * c4, d2 * s4);
        let beta = k2.atan2(k1);
        let rxy = x.x.hypot(x.y);
        let az = if rxy > 1e-10 { x.y.atan2(x.x) } else { th_ref[0] };
        for (th1, rp) in [(az, rxy), (az + PI, -rxy)] {
            let th2 = rp.atan2(x.z) - beta;
            let mut r04 = rz(th1);
            mul_ry(&mut r04, th2 + th4);
            let r47 = r04.transpose() * rf;
            let (th5, th6, th7) = zyz(&r47, th_ref[4]);
            for flip in [false, true] {
                let th = if flip {
                    [th1, th2, 0.0, th4, th5 + PI, -th6, th7 + PI]
                } else {
                    [th1, th2, 0.0, th4, th5, th6, th7]
                };
                if let Some(q) = self.to_q(&th, &reference) {
                    sink(q);
                }
            }
        }
    }

    /// The thesis's analytic IK (joint 3 = 0, joint 4 > 0): the valid branch nearest `q_ref`
    /// (or the middle of the joint ranges).
    ///
    /// # Errors
    /// `Unreachable` when no branch reaches the pose within the joint limits.
    pub fn solve_thesis(&self, r: &Matrix3<f64>, p: &Vector3<f64>, q_ref: Option<&[f64; 7]>) -> Result<[f64; 7]> {
        let (rf, x, _) = self.wrist(r, p)?;
        let mid: [f64; 7] = std::array::from_fn(|i| mid_range(self.lower[i], self.upper[i]));
        let reference = q_ref.copied().unwrap_or(mid);
        let mut best: Option<([f64; 7], f64)> = None;
        self.thesis_each(&rf, &x, q_ref, |q| {
            let d: f64 = q.iter().zip(&reference).map(|(a, b)| (a - b) * (a - b)).sum();
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((q, d));
            }
        });
        best.map(|(q, _)| q).ok_or_else(|| {
            Error::Unreachable("no branch with joint 3 = 0 and joint 4 > 0 is within the joint limits".into())
        })
    }
}

fn mid_range(lo: f64, hi: f64) -> f64 {
    if lo.is_finite() && hi.is_finite() { 0.5 * (lo + hi) } else if lo.is_finite() { lo.max(0.0) } else if hi.is_finite() { hi.min(0.0) } else { 0.0 }
}

/// Closest point between two lines (midpoint of the common perpendicular), `None` when the lines
/// are parallel or do not meet within 1e-6 m.
fn closest_point(a: &(Point3<f64>, Vector3<f64>), b: &(Point3<f64>, Vector3<f64>)) -> Option<Point3<f64>> {
    let (p1, d1) = a;
    let (p2, d2) = b;
    let r = p1 - p2;
    let (aa, bb, cc) = (d1.dot(d1), d1.dot(d2), d2.dot(d2));
    let (dd, ee) = (d1.dot(&r), d2.dot(&r));
    let den = aa * cc - bb * bb;
    if den.abs() < 1e-12 {
        return None;
    }
    let s = (bb * ee - cc * dd) / den;
    let t = (aa * ee - bb * dd) / den;
    let c1 = p1 + d1 * s;
    let c2 = p2 + d2 * t;
    ((c1 - c2).norm() < 1e-6).then(|| Point3::from((c1.coords + c2.coords) * 0.5))
}

/// A circular arc `(centre, half-width)`; half-width ≥ π is the full circle.
type Arc = (f64, f64);
const FULL: Arc = (0.0, PI);

/// The arc of ψ where `a + b cos ψ + c sin ψ ≥ k`; `None` when empty.
fn arc_ge(a: f64, b: f64, c: f64, k: f64) -> Option<Arc> {
    let r = b.hypot(c);
    if r < 1e-12 {
        return (a >= k - 1e-12).then_some(FULL);
    }
    let x = (k - a) / r;
    if x <= -1.0 {
        Some(FULL)
    } else if x > 1.0 {
        None
    } else {
        Some((c.atan2(b), x.acos()))
    }
}

/// Up to two disjoint ψ intervals `[lo, hi]`.
#[derive(Debug, Default, Clone, Copy)]
struct Arcs {
    pieces: [(f64, f64); 2],
    n: usize,
}

impl Arcs {
    fn push(&mut self, lo: f64, hi: f64) {
        if hi > lo && self.n < 2 {
            self.pieces[self.n] = (lo, hi);
            self.n += 1;
        }
    }

    /// The feasible ψ nearest `psi` (kept 1e-7 rad inside an interval's ends).
    fn nearest(&self, psi: f64) -> f64 {
        let mut best = (f64::INFINITY, psi);
        for &(lo, hi) in &self.pieces[..self.n] {
            if (psi - lo).rem_euclid(TAU) <= hi - lo {
                return psi;
            }
            let m = (1e-7f64).min(0.5 * (hi - lo));
            for cand in [lo + m, hi - m] {
                let d = wrap(cand - psi).abs();
                if d < best.0 {
                    best = (d, cand);
                }
            }
        }
        best.1
    }

    /// True when `psi` lies in one of the intervals.
    fn contains(&self, psi: f64) -> bool {
        self.pieces[..self.n].iter().any(|&(lo, hi)| (psi - lo).rem_euclid(TAU) <= hi - lo)
    }

    /// The window `[psi0 − half, psi0 + half]` clipped to the interval holding `psi0`, in that
    /// interval's coordinates.
    fn window(&self, psi0: f64, half: f64) -> (f64, f64) {
        for &(lo, hi) in &self.pieces[..self.n] {
            if hi - lo >= TAU - 1e-12 {
                return (psi0 - half, psi0 + half);
            }
            let rel = (psi0 - lo).rem_euclid(TAU);
            if rel <= hi - lo + 1e-12 {
                let p = lo + rel;
                return ((p - half).max(lo), (p + half).min(hi));
            }
        }
        (psi0, psi0)
    }
}

fn intersect(a: Arc, b: Arc) -> Arcs {
    let mut out = Arcs::default();
    match (a.1 >= PI, b.1 >= PI) {
        (true, true) => out.push(-PI, PI),
        (true, false) => out.push(b.0 - b.1, b.0 + b.1),
        (false, true) => out.push(a.0 - a.1, a.0 + a.1),
        (false, false) => {
            let s1 = a.0 - a.1;
            let l1 = 2.0 * a.1;
            let o = (b.0 - b.1 - s1).rem_euclid(TAU);
            let l2 = 2.0 * b.1;
            out.push(s1 + o.max(0.0), s1 + l1.min(o + l2));
            out.push(s1 + (o - TAU).max(0.0), s1 + l1.min(o - TAU + l2));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_range() {
        for a in [-10.0, -PI, -1.0, 0.0, 1.0, PI, 7.0] {
            let w = wrap(a);
            assert!(w > -PI - 1e-15 && w <= PI + 1e-15);
            assert!(((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-12);
        }
    }

    #[test]
    fn zyz_round_trip_and_gimbal() {
        for &(a, b, c) in &[(0.3, 1.1, -2.0), (2.9, 0.0, 0.4), (-1.0, PI, 0.7), (0.1, 2.5, 3.0)] {
            let mut m = rz(a);
            mul_ry(&mut m, b);
            mul_rz(&mut m, c);
            let (a2, b2, c2) = zyz(&m, a);
            let mut m2 = rz(a2);
            mul_ry(&mut m2, b2);
            mul_rz(&mut m2, c2);
            assert!((m - m2).abs().max() < 1e-12, "{a} {b} {c}");
        }
    }

    #[test]
    fn arcs_intersection() {
        // cos ψ ≥ 0 -> [−π/2, π/2]; sin ψ ≥ 0 -> [0, π]; intersection [0, π/2].
        let a = arc_ge(0.0, 1.0, 0.0, 0.0).unwrap();
        let b = arc_ge(0.0, 0.0, 1.0, 0.0).unwrap();
        let x = intersect(a, b);
        assert_eq!(x.n, 1);
        assert!((x.pieces[0].0 - 0.0).abs() < 1e-12 && (x.pieces[0].1 - PI / 2.0).abs() < 1e-12);
        assert!((x.nearest(-1.0) - 1e-7).abs() < 1e-9);
        assert!((x.nearest(0.5) - 0.5).abs() < 1e-15);
        assert!(arc_ge(0.0, 1.0, 0.0, 1.5).is_none());
        assert_eq!(arc_ge(0.0, 1.0, 0.0, -1.5), Some(FULL));
    }
}
