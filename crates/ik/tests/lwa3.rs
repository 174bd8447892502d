//! LWA3: closed form vs the reference URDF, and FK∘IK round trips of every solver.
use std::path::PathBuf;

use ik::{ik_path, pose_from_matrix, Arm, Error, Method, PathOptions};
use nalgebra::{Isometry3, Matrix4};

use manualbot_test_data::{self as common, MissingData};

fn urdf_path(name: &str, test: &str) -> Result<Option<PathBuf>, MissingData> {
    common::require(&format!("lwa3/{name}"), test)
}

struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn config(&mut self, arm: &Arm) -> Vec<f64> {
        arm.chain().movable_joints().map(|j| j.lower + (j.upper - j.lower) * self.uniform()).collect()
    }
}

/// Position error (m) and rotation error (rad) between two poses.
fn errors(a: &Matrix4<f64>, b: &Matrix4<f64>) -> (f64, f64) {
    let pa = pose_from_matrix(a).unwrap();
    let pb = pose_from_matrix(b).unwrap();
    let dp = (pa.translation.vector - pb.translation.vector).norm();
    let dr = pa.rotation.angle_to(&pb.rotation);
    (dp, dr)
}

fn round_trip(arm: &Arm, method: Method, n: usize, q3_zero: bool, with_ref: bool) -> f64 {
    let mut rng = Rng(0xDEAD_BEEF_1234_5678);
    let mut ok = 0;
    for _ in 0..n {
        let mut q = rng.config(arm);
        if q3_zero {
            q[2] = 0.0;
            q[3] = q[3].abs();
        }
        let t = arm.fk(&q).unwrap();
        let pose = pose_from_matrix(&t).unwrap();
        let q_ref = if with_ref { Some(rng.config(arm)) } else { None };
        if let Ok(sol) = arm.ik(&pose, method, q_ref.as_deref()) {
            let (dp, dr) = errors(&arm.fk(&sol).unwrap(), &t);
            if dp < 1e-3 && dr < 1f64.to_radians() && arm.chain().within_limits(&sol, 1e-9) {
                ok += 1;
            }
        }
    }
    ok as f64 / n as f64
}

#[test]
fn builtin_lwa3_equals_reference_urdf() -> Result<(), MissingData> {
    let Some(path) = urdf_path("lwa3.urdf", "builtin_lwa3_equals_reference_urdf")? else { return Ok(()) };
    let from_file = Arm::from_urdf_file(&path, "base_link", "tool0").unwrap();
    assert!(from_file.srs().is_some(), "the URDF is recognised as S-R-S");
    let builtin = Arm::lwa3(0.0).unwrap();
    let mut rng = Rng(7);
    for _ in 0..200 {
        let q = rng.config(&builtin);
        let a = builtin.fk(&q).unwrap();
        let b = from_file.chain().fk(&q).unwrap().to_homogeneous();
        assert!((a - b).abs().max() < 1e-9, "{a} vs {b}");
    }
    assert_eq!(builtin.chain().lower(), from_file.chain().lower());
    assert_eq!(builtin.chain().velocity(), from_file.chain().velocity());
    Ok(())
}

#[test]
fn cob3_variant_gets_the_closed_form() -> Result<(), MissingData> {
    let Some(path) = urdf_path("lwa3_cob3.urdf", "cob3_variant_gets_the_closed_form")? else { return Ok(()) };
    let arm = Arm::from_urdf_file(&path, "base_link", "tool0").unwrap();
    let s = arm.srs().expect("cob3 layout recognised");
    let (a, b) = s.lengths();
    assert!((a - 0.408).abs() < 1e-9 && (b - 0.3165).abs() < 1e-9, "{a} {b}");
    assert!(round_trip(&arm, Method::ArmAngle, 2000, false, true) >= 0.999);
    Ok(())
}

#[test]
fn arm_angle_round_trip_10000() {
    for tool in [0.0, 0.12] {
        let arm = Arm::lwa3(tool).unwrap();
        let with_ref = round_trip(&arm, Method::ArmAngle, 10_000, false, true);
        let no_ref = round_trip(&arm, Method::ArmAngle, 10_000, false, false);
        eprintln!("arm angle, tool {tool}: {with_ref} with reference, {no_ref} without");
        assert!(with_ref >= 0.999 && no_ref >= 0.999, "{with_ref} {no_ref}");
    }
}

#[test]
fn thesis_round_trip() {
    let arm = Arm::lwa3(0.0).unwrap();
    let restricted = round_trip(&arm, Method::Thesis, 10_000, true, false);
    let general = round_trip(&arm, Method::Thesis, 10_000, false, false);
    eprintln!("thesis: {restricted} of q3 = 0 targets, {general} of general targets");
    assert!(restricted >= 0.9999, "{restricted}");
    assert!(general > 0.9 && general < 0.999, "{general}");
}

#[test]
fn thesis_solutions_have_q3_zero_and_q4_positive() {
    let arm = Arm::lwa3(0.0).unwrap();
    let mut rng = Rng(99);
    for _ in 0..500 {
        let q = rng.config(&arm);
        let pose = pose_from_matrix(&arm.fk(&q).unwrap()).unwrap();
        let r = pose.rotation.to_rotation_matrix().into_inner();
        for b in arm.srs().unwrap().thesis_branches(&r, &pose.translation.vector, None).unwrap() {
            assert_eq!(b[2], 0.0);
            assert!(b[3] >= 0.0);
            let (dp, dr) = errors(&arm.fk(&b).unwrap(), &arm.fk(&q).unwrap());
            assert!(dp < 1e-9 && dr < 1e-7);
        }
    }
}

#[test]
fn arm_angle_stays_at_reference() {
    // With the target's own configuration as reference, the solver returns it.
    let arm = Arm::lwa3(0.05).unwrap();
    let mut rng = Rng(3);
    let mut same = 0;
    for _ in 0..1000 {
        let q = rng.config(&arm);
        let pose = pose_from_matrix(&arm.fk(&q).unwrap()).unwrap();
        let sol = arm.ik(&pose, Method::ArmAngle, Some(&q)).unwrap();
        if sol.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-6) {
            same += 1;
        }
    }
    assert!(same >= 995, "{same}");
}

#[test]
fn numeric_round_trip() {
    let arm = Arm::lwa3(0.0).unwrap();
    let rate = round_trip(&arm, Method::Numeric, 300, false, false);
    assert!(rate >= 0.95, "{rate}");
}

#[test]
fn jacobian_matches_finite_differences() {
    let arm = Arm::lwa3(0.1).unwrap();
    let q = vec![0.2, -0.7, 0.4, 1.3, -0.5, 0.8, 0.1];
    let j = arm.jacobian(&q).unwrap();
    let t0 = pose_from_matrix(&arm.fk(&q).unwrap()).unwrap();
    let h = 1e-6;
    for c in 0..7 {
        let mut qh = q.clone();
        qh[c] += h;
        let t1 = pose_from_matrix(&arm.fk(&qh).unwrap()).unwrap();
        let dp = (t1.translation.vector - t0.translation.vector) / h;
        let dr = (t1.rotation * t0.rotation.inverse()).scaled_axis() / h;
        for r in 0..3 {
            assert!((j[(r, c)] - dp[r]).abs() < 1e-5);
            assert!((j[(r + 3, c)] - dr[r]).abs() < 1e-5);
        }
    }
}

#[test]
fn path_is_continuous_on_a_smooth_sweep() {
    let arm = Arm::lwa3(0.1).unwrap();
    // A smooth joint-space sweep mapped to poses: the IK path must follow it without jumps.
    let n = 400;
    let qa = [0.2, 0.6, -0.3, 1.2, 0.4, -0.8, 0.3];
    let qb = [1.4, 1.2, 0.5, 0.4, -1.0, 1.1, -0.6];
    let poses: Vec<Isometry3<f64>> = (0..n)
        .map(|k| {
            let s = k as f64 / (n - 1) as f64;
            let q: Vec<f64> = qa.iter().zip(&qb).map(|(a, b)| a + (b - a) * s).collect();
            pose_from_matrix(&arm.fk(&q).unwrap()).unwrap()
        })
        .collect();
    let path = ik_path(&arm, &poses, Some(&qa), &PathOptions { dt: Some(0.01), ..Default::default() }).unwrap();
    assert!(path.ok.iter().all(|&o| o));
    assert!(path.discontinuities.is_empty(), "{:?}", path.discontinuities);
    // An unreachable stretch is reported, not jumped over silently.
    let mut broken = poses.clone();
    for p in &mut broken[100..110] {
        p.translation.vector.x += 5.0;
    }
    let path = ik_path(&arm, &broken, Some(&qa), &PathOptions::default()).unwrap();
    assert!(path.ok[..100].iter().all(|&o| o) && path.ok[100..110].iter().all(|&o| !o));
    assert!(path.q[100 * 7].is_nan());
}

#[test]
fn malformed_urdf_is_an_error() {
    let bad = [
        "<robot name='x'><link name='a'/>",
        "<robot name='x'><link name='a'/><link name='b'/></robot>",
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='floating'><parent link='a'/><child link='b'/></joint></robot>",
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint><joint name='k' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>",
    ];
    for text in bad {
        let e = Arm::from_urdf_str(text, "a", "b").unwrap_err();
        assert!(matches!(e, Error::UrdfFormat(_)), "{text}: {e:?}");
    }
    let ok = "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>";
    assert!(matches!(Arm::from_urdf_str(ok, "a", "nope"), Err(Error::InvalidParameter(_))));
    let arm = Arm::from_urdf_str(ok, "a", "b").unwrap();
    assert!(arm.srs().is_none());
    let pose = pose_from_matrix(&arm.fk(&[0.5]).unwrap()).unwrap();
    assert!(matches!(arm.ik(&pose, Method::ArmAngle, None), Err(Error::NotApplicable(_))));
    let q = arm.ik(&pose, Method::Numeric, None).unwrap();
    assert!((q[0] - 0.5).abs() < 1e-6);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(300))]
    /// Any in-limit configuration, any tool length: the arm-angle solver reaches its pose, and the
    /// batch API agrees with the single call.
    #[test]
    fn arm_angle_reaches_any_in_limit_pose(
        q in proptest::array::uniform7(-1.0f64..1.0),
        tool in 0.0f64..0.3,
    ) {
        let arm = Arm::lwa3(tool).unwrap();
        let lim = [ik::arm::LWA3_ROLL_LIMIT, 1.97, ik::arm::LWA3_ROLL_LIMIT, 1.97, ik::arm::LWA3_ROLL_LIMIT, 1.97, ik::arm::LWA3_ROLL_LIMIT];
        let q: Vec<f64> = q.iter().zip(lim).map(|(v, l)| v * l).collect();
        let t = arm.fk(&q).unwrap();
        let sol = arm.ik_matrix(&t, Method::ArmAngle, None).unwrap();
        let (dp, dr) = errors(&arm.fk(&sol).unwrap(), &t);
        proptest::prop_assert!(dp < 1e-9 && dr < 1e-7, "{dp} {dr}");
        proptest::prop_assert!(arm.chain().within_limits(&sol, 1e-9));
        let flat: Vec<f64> = (0..16).map(|k| t[(k / 4, k % 4)]).collect();
        let (bq, ok) = arm.ik_batch_matrices(&flat, Method::ArmAngle, None).unwrap();
        proptest::prop_assert!(ok[0]);
        proptest::prop_assert!(bq.iter().zip(&sol).all(|(a, b)| (a - b).abs() < 1e-12));
    }
}
