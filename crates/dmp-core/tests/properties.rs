//! Property tests on random smooth demonstrations, and the error paths.

use dmp_core::{CartesianDmp, Demonstration, Dmp, DmpConfig, DmpSequence, Error, Formulation, RolloutOptions};
use proptest::prelude::*;

fn smooth_demo(n: usize, duration: f64, amplitudes: &[f64], wiggle: f64) -> (Vec<f64>, Vec<f64>) {
    let t: Vec<f64> = (0..n).map(|i| duration * i as f64 / (n - 1) as f64).collect();
    let y = t
        .iter()
        .flat_map(|&t| {
            let u = t / duration;
            let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
            amplitudes.iter().map(move |a| a * s + wiggle * a * (std::f64::consts::PI * u).sin().powi(2))
        })
        .collect();
    (t, y)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn fitted_dmps_start_end_and_follow(
        n in 30usize..400,
        duration in 0.3f64..15.0,
        amplitudes in prop::collection::vec(-3.0f64..3.0, 1..5),
        wiggle in 0.0f64..0.5,
        pastor in any::<bool>(),
    ) {
        prop_assume!(amplitudes.iter().all(|a| a.abs() > 1e-3));
        let d = amplitudes.len();
        let (t, y) = smooth_demo(n, duration, &amplitudes, wiggle);
        let mut cfg = DmpConfig::new(d, 30.min(n));
        cfg.formulation = if pastor { Formulation::Pastor } else { Formulation::Ijspeert };
        let mut dmp = Dmp::new(cfg).unwrap();
        dmp.fit(&Demonstration { t: &t, y: &y, yd: None, ydd: None }).unwrap();
        let out = dmp.rollout(&RolloutOptions { dt: Some(duration / (n - 1) as f64), ..Default::default() }).unwrap();
        prop_assert_eq!(out.t.len(), n);
        let scale = amplitudes.iter().fold(1.0f64, |m, a| m.max(a.abs()));
        for j in 0..d {
            prop_assert!((out.y[j] - y[j]).abs() < 1e-12);
            prop_assert!((out.y[(n - 1) * d + j] - y[(n - 1) * d + j]).abs() < 0.02 * scale);
        }
        let worst = out.y.iter().zip(&y).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        prop_assert!(worst < 0.05 * scale, "worst deviation {}", worst);
        prop_assert!(out.ydd.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn batch_equals_single_rollouts(shift in -2.0f64..2.0) {
        let (t, y) = smooth_demo(100, 2.0, &[1.0, -0.5], 0.2);
        let mut dmp = Dmp::new(DmpConfig::new(2, 20)).unwrap();
        dmp.fit(&Demonstration { t: &t, y: &y, yd: None, ydd: None }).unwrap();
        let goal = vec![1.0 + shift, -0.5 - shift];
        let (batch, n) = dmp.rollout_batch(&goal, &RolloutOptions::default()).unwrap();
        let single = dmp.rollout(&RolloutOptions { goal: Some(goal), ..Default::default() }).unwrap();
        prop_assert_eq!(n, single.t.len());
        for (a, b) in batch.iter().zip(&single.y) {
            prop_assert!((a - b).abs() < 1e-12);
        }
    }
}

#[test]
fn errors_name_the_problem() {
    let (t, y) = smooth_demo(50, 1.0, &[1.0], 0.0);
    let mut dmp = Dmp::new(DmpConfig::new(1, 10)).unwrap();
    assert!(matches!(dmp.rollout(&RolloutOptions::default()), Err(Error::NotFitted)));
    let mut bad_t = t.clone();
    bad_t[10] = bad_t[9];
    let err = dmp.fit(&Demonstration { t: &bad_t, y: &y, yd: None, ydd: None }).unwrap_err();
    assert!(err.to_string().contains("t[10]"), "{err}");
    let mut nan_y = y.clone();
    nan_y[3] = f64::NAN;
    let err = dmp.fit(&Demonstration { t: &t, y: &nan_y, yd: None, ydd: None }).unwrap_err();
    assert!(matches!(err, Error::InvalidDemonstration(ref m) if m.contains("index 3")), "{err}");
    let err = dmp.fit(&Demonstration { t: &t[..2], y: &y[..2], yd: None, ydd: None }).unwrap_err();
    assert!(err.to_string().contains("at least 3"), "{err}");
    dmp.fit(&Demonstration { t: &t, y: &y, yd: None, ydd: None }).unwrap();
    for (tau, dt) in [(0.0, 0.01), (-1.0, 0.01), (1.0, 0.0), (f64::NAN, 0.01)] {
        let err = dmp.rollout(&RolloutOptions { tau: Some(tau), dt: Some(dt), ..Default::default() }).unwrap_err();
        assert!(matches!(err, Error::InvalidParameter(_)), "{err}");
    }
    assert!(Dmp::new(DmpConfig::new(1, 0)).is_err());
    assert!(Dmp::new(DmpConfig::new(0, 5)).is_err());
    let err = dmp.rollout(&RolloutOptions { tau: Some(1e6), dt: Some(1e-6), ..Default::default() }).unwrap_err();
    assert!(err.to_string().contains("too many"), "{err}");
}

#[test]
fn sequence_rejects_mixed_dimensions() {
    let (t, y) = smooth_demo(50, 1.0, &[1.0], 0.0);
    let mut a = Dmp::new(DmpConfig::new(1, 10)).unwrap();
    a.fit(&Demonstration { t: &t, y: &y, yd: None, ydd: None }).unwrap();
    let b = Dmp::new(DmpConfig::new(2, 10)).unwrap();
    assert!(DmpSequence::new(vec![a.clone(), b]).is_err());
    assert!(DmpSequence::new(vec![]).is_err());
    assert!(DmpSequence::new(vec![a]).is_ok());
}

#[test]
fn cartesian_rejects_non_unit_quaternions() {
    let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.05).collect();
    let p = vec![0.0; 60];
    let mut q = vec![0.0; 80];
    for row in q.chunks_exact_mut(4) {
        row[0] = 1.0;
    }
    q[40] = 2.0;
    let mut dmp = CartesianDmp::new(DmpConfig::new(3, 10)).unwrap();
    let err = dmp.fit(&t, &p, &q).unwrap_err();
    assert!(err.to_string().contains("quaternion 10 is not unit"), "{err}");
}
