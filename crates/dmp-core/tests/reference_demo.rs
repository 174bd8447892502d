//! Accuracy on the shared reference demonstration (`shared/data/demos/demo_8d.csv`):
//! 8-D hand movement, 1000 samples at 10 ms, positions in mm.

use dmp_core::{Demonstration, Dmp, DmpConfig, Formulation, RolloutOptions};

use manualbot_test_data::{self as common, MissingData};

struct Demo {
    t: Vec<f64>,
    y: Vec<f64>,
}

const D: usize = 8;

/// The demonstration, `None` for a reported skip (an error under CI).
fn load(test: &str) -> Result<Option<Demo>, MissingData> {
    let Some(path) = common::require("demos/demo_8d.csv", test)? else { return Ok(None) };
    let text = std::fs::read_to_string(&path).expect("demo_8d.csv is readable");
    let (mut t, mut y) = (Vec::new(), Vec::new());
    for line in text.lines().skip(1) {
        let values: Vec<f64> = line.split(',').map(|v| v.trim().parse().unwrap()).collect();
        t.push(values[0]);
        y.extend_from_slice(&values[1..]);
    }
    Ok(Some(Demo { t, y }))
}

macro_rules! demo_or_skip {
    ($test:expr) => {
        match load($test)? {
            Some(d) => d,
            None => return Ok(()),
        }
    };
}

fn fitted(demo: &Demo, formulation: Formulation) -> Dmp {
    let mut cfg = DmpConfig::new(D, 50);
    cfg.formulation = formulation;
    let mut dmp = Dmp::new(cfg).unwrap();
    dmp.fit(&Demonstration { t: &demo.t, y: &demo.y, yd: None, ydd: None }).unwrap();
    dmp
}

/// RMSE of the 3-D position distance between two row-major N × 8 arrays (first 3 columns).
fn position_rmse(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() / D;
    let sum: f64 = (0..n)
        .map(|i| (0..3).map(|k| (a[i * D + k] - b[i * D + k]).powi(2)).sum::<f64>())
        .sum();
    (sum / n as f64).sqrt()
}

fn peak_acceleration(ydd: &[f64]) -> f64 {
    ydd.chunks_exact(D).map(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt()).fold(0.0, f64::max)
}

#[test]
fn reproduces_demonstration_to_microns() -> Result<(), MissingData> {
    let demo = demo_or_skip!("reproduces_demonstration_to_microns");
    for formulation in [Formulation::Pastor, Formulation::Ijspeert] {
        let dmp = fitted(&demo, formulation);
        let out = dmp.rollout(&RolloutOptions::default()).unwrap();
        assert_eq!(out.t.len(), demo.t.len());
        let rmse = position_rmse(&out.y, &demo.y);
        eprintln!("{formulation:?}: reproduction RMSE {rmse:.6} mm");
        assert!(rmse <= 0.01, "{formulation:?}: RMSE {rmse} mm > 0.01 mm");
        let last = out.y.len() - D;
        let final_err: f64 = (0..3).map(|k| (out.y[last + k] - demo.y[last + k]).powi(2)).sum::<f64>().sqrt();
        assert!(final_err <= 0.1, "final error {final_err} mm");
    }
    Ok(())
}

#[test]
fn shifted_goal_is_reached_with_the_shape_kept() -> Result<(), MissingData> {
    let demo = demo_or_skip!("shifted_goal_is_reached_with_the_shape_kept");
    let dmp = fitted(&demo, Formulation::Pastor);
    let mut goal = dmp.goal().to_vec();
    goal[0] += 80.0;
    goal[1] -= 40.0;
    let out = dmp.rollout(&RolloutOptions { goal: Some(goal.clone()), tail: dmp.tau(), ..Default::default() }).unwrap();
    let last = out.y.len() - D;
    let err: f64 = (0..3).map(|k| (out.y[last + k] - goal[k]).powi(2)).sum::<f64>().sqrt();
    eprintln!("goal shift: final error {err:.5} mm");
    assert!(err <= 0.1, "shifted goal missed by {err} mm");
    // Shape kept: the z bump (+80 mm over the straight line) survives, within 5 %.
    let n = demo.t.len();
    let bump = |y: &[f64]| {
        (0..n).map(|i| y[i * D + 2] - (demo.y[2] + (demo.y[(n - 1) * D + 2] - demo.y[2]) * i as f64 / (n - 1) as f64)).fold(f64::MIN, f64::max)
    };
    let (b_demo, b_new) = (bump(&demo.y), bump(&out.y[..n * D]));
    assert!((b_new - b_demo).abs() / b_demo < 0.05, "bump {b_demo} -> {b_new}");
    Ok(())
}

#[test]
fn doubled_duration_gives_the_same_path() -> Result<(), MissingData> {
    let demo = demo_or_skip!("doubled_duration_gives_the_same_path");
    let dmp = fitted(&demo, Formulation::Pastor);
    let base = dmp.rollout(&RolloutOptions::default()).unwrap();
    let slow = dmp.rollout(&RolloutOptions { tau: Some(2.0 * dmp.tau()), ..Default::default() }).unwrap();
    assert_eq!(slow.t.len(), 2 * base.t.len() - 1);
    let every_other: Vec<f64> = slow.y.chunks_exact(D).step_by(2).flatten().copied().collect();
    let diff = position_rmse(&every_other, &base.y);
    eprintln!("tau x2: path RMSE {diff:.6} mm");
    assert!(diff < 0.01, "path differs by {diff} mm");
    // Velocities halve.
    let (v1, v2) = (base.yd[500 * D], slow.yd[1000 * D]);
    assert!((v1 - 2.0 * v2).abs() < 1e-3 * v1.abs().max(1.0));
    Ok(())
}

#[test]
fn online_goal_change_is_smooth_and_reaches_the_new_goal() -> Result<(), MissingData> {
    let demo = demo_or_skip!("online_goal_change_is_smooth_and_reaches_the_new_goal");
    let dmp = fitted(&demo, Formulation::Pastor);
    let demo_out = dmp.rollout(&RolloutOptions::default()).unwrap();
    let demo_peak = peak_acceleration(&demo_out.ydd);
    let mut exec = dmp.start_execution(&RolloutOptions::default()).unwrap();
    let mut new_goal = dmp.goal().to_vec();
    new_goal[0] += 80.0;
    new_goal[1] -= 40.0;
    let dt = 0.01;
    let mut peak: f64 = 0.0;
    let total = (dmp.tau() * 2.0 / dt).round() as usize;
    for i in 0..total {
        if i == total / 4 {
            exec.set_goal(&new_goal).unwrap();
        }
        exec.step(dt).unwrap();
        peak = peak.max((exec.xdd[0].powi(2) + exec.xdd[1].powi(2) + exec.xdd[2].powi(2)).sqrt());
    }
    let err: f64 = (0..3).map(|k| (exec.x[k] - new_goal[k]).powi(2)).sum::<f64>().sqrt();
    eprintln!("online goal change: final error {err:.4} mm, peak acceleration {:.3}x the demonstration's", peak / demo_peak);
    assert!(err <= 1.0, "ended {err} mm from the new goal");
    assert!(peak <= 1.5 * demo_peak, "peak acceleration {peak} vs demonstration {demo_peak}");
    Ok(())
}

#[test]
fn start_equal_to_goal_works_in_pastor_form() {
    let t: Vec<f64> = (0..200).map(|i| i as f64 * 0.01).collect();
    let y: Vec<f64> = t.iter().map(|&t| (std::f64::consts::PI * t / 1.99).sin().powi(2)).collect();
    let mut dmp = Dmp::new(DmpConfig::new(1, 30)).unwrap();
    dmp.fit(&Demonstration { t: &t, y: &y, yd: None, ydd: None }).unwrap();
    let out = dmp.rollout(&RolloutOptions::default()).unwrap();
    let err = out.y.iter().zip(&y).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(err < 1e-3, "loop movement reproduced with error {err}");

    let mut cfg = DmpConfig::new(1, 30);
    cfg.formulation = Formulation::Ijspeert;
    let mut ij = Dmp::new(cfg).unwrap();
    let msg = ij.fit(&Demonstration { t: &t, y: &y, yd: None, ydd: None }).unwrap_err().to_string();
    assert!(msg.contains("start equals goal"), "{msg}");
}

#[test]
fn joint_fit_of_several_demonstrations_averages_them() -> Result<(), MissingData> {
    let demo = demo_or_skip!("joint_fit_of_several_demonstrations_averages_them");
    let scaled: Vec<f64> = demo.y.iter().map(|v| v * 1.02).collect();
    let mut dmp = Dmp::new(DmpConfig::new(D, 50)).unwrap();
    dmp.fit_many(&[
        Demonstration { t: &demo.t, y: &demo.y, yd: None, ydd: None },
        Demonstration { t: &demo.t, y: &scaled, yd: None, ydd: None },
    ])
    .unwrap();
    let mean: Vec<f64> = demo.y.iter().map(|v| v * 1.01).collect();
    let out = dmp.rollout(&RolloutOptions::default()).unwrap();
    let rmse = position_rmse(&out.y, &mean);
    assert!(rmse < 0.05, "joint fit RMSE vs the mean demonstration {rmse} mm");
    Ok(())
}

#[test]
fn batch_matches_single_rollouts() -> Result<(), MissingData> {
    let demo = demo_or_skip!("batch_matches_single_rollouts");
    let dmp = fitted(&demo, Formulation::Pastor);
    let mut goals = Vec::new();
    for b in 0..5 {
        let mut g = dmp.goal().to_vec();
        g[0] += 10.0 * b as f64;
        goals.extend(g);
    }
    let (batch, n) = dmp.rollout_batch(&goals, &RolloutOptions::default()).unwrap();
    for b in 0..5 {
        let single = dmp.rollout(&RolloutOptions { goal: Some(goals[b * D..(b + 1) * D].to_vec()), ..Default::default() }).unwrap();
        let diff = single.y.iter().zip(&batch[b * n * D..(b + 1) * n * D]).map(|(a, c)| (a - c).abs()).fold(0.0, f64::max);
        assert!(diff < 1e-9, "batch {b} differs by {diff}");
    }
    Ok(())
}

#[test]
fn non_uniform_time_stamps_fit() -> Result<(), MissingData> {
    let demo = demo_or_skip!("non_uniform_time_stamps_fit");
    // Keep every sample whose index is not a multiple of 3 or 7: uneven spacing.
    let keep: Vec<usize> = (0..demo.t.len()).filter(|i| i % 3 != 1 && i % 7 != 2 || *i == 0 || *i == demo.t.len() - 1).collect();
    let t: Vec<f64> = keep.iter().map(|&i| demo.t[i]).collect();
    let y: Vec<f64> = keep.iter().flat_map(|&i| demo.y[i * D..(i + 1) * D].to_vec()).collect();
    let mut dmp = Dmp::new(DmpConfig::new(D, 50)).unwrap();
    dmp.fit(&Demonstration { t: &t, y: &y, yd: None, ydd: None }).unwrap();
    let out = dmp.rollout(&RolloutOptions { dt: Some(0.01), ..Default::default() }).unwrap();
    let rmse = position_rmse(&out.y, &demo.y);
    assert!(rmse < 0.05, "non-uniform fit RMSE {rmse} mm");
    Ok(())
}
