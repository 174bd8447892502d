//! Criterion benches of dmp-core on the reference demonstration (8-D, 1000 samples, 10 ms):
//! fit, one rollout of 1000 steps, 1000 rollouts to different goals (all cores).

use criterion::{Criterion, criterion_group, criterion_main};
use dmp_core::{Demonstration, Dmp, DmpConfig, RolloutOptions};
use std::hint::black_box;
use std::path::PathBuf;

const D: usize = 8;

/// The shared reference file, or a synthetic movement of the same size when it is missing.
fn demo() -> (Vec<f64>, Vec<f64>) {
    // MANUALBOT_DATA (the tests' and Python benches' setting), else <repo>/../shared/data.
    let root = std::env::var_os("MANUALBOT_DATA")
        .filter(|d| !d.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"));
    let path = root.join("demos/demo_8d.csv");
    if let Ok(text) = std::fs::read_to_string(path) {
        let (mut t, mut y) = (Vec::new(), Vec::new());
        for line in text.lines().skip(1) {
            let v: Vec<f64> = line.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            if v.len() == D + 1 {
                t.push(v[0]);
                y.extend_from_slice(&v[1..]);
            }
        }
        return (t, y);
    }
    let t: Vec<f64> = (0..1000).map(|i| i as f64 * 0.01).collect();
    let y = t
        .iter()
        .flat_map(|&t| {
            let u = t / 9.99;
            let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
            (0..D).map(move |j| 100.0 * j as f64 + 200.0 * s + 30.0 * (3.0 * u).sin())
        })
        .collect();
    (t, y)
}

fn benches(c: &mut Criterion) {
    let (t, y) = demo();
    let mut dmp = Dmp::new(DmpConfig::new(D, 50)).unwrap();
    let demonstration = Demonstration { t: &t, y: &y, yd: None, ydd: None };
    c.bench_function("fit 8-D x 1000 samples, 50 basis", |b| {
        b.iter(|| dmp.fit(black_box(&demonstration)).unwrap());
    });
    dmp.fit(&demonstration).unwrap();
    let options = RolloutOptions::default();
    c.bench_function("rollout 1000 steps", |b| b.iter(|| dmp.rollout(black_box(&options)).unwrap()));
    let goals: Vec<f64> = (0..1000).flat_map(|k| dmp.goal().iter().map(move |g| g + (k % 37) as f64)).collect();
    let mut group = c.benchmark_group("batch");
    group.sample_size(20);
    group.bench_function("1000 rollouts, different goals", |b| {
        b.iter(|| dmp.rollout_batch(black_box(&goals), &options).unwrap());
    });
    group.finish();
}

criterion_group!(dmp_benches, benches);
criterion_main!(dmp_benches);
