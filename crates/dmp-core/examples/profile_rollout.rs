//! Runs fit / rollout / batch in a loop, for profilers (`valgrind --tool=callgrind`, `perf`).
//! Usage: `cargo run --release --example profile_rollout -- [fit|rollout|batch] [iterations]`.

use dmp_core::{Demonstration, Dmp, DmpConfig, RolloutOptions};

fn main() -> Result<(), dmp_core::Error> {
    let args: Vec<String> = std::env::args().collect();
    let what = args.get(1).map_or("rollout", String::as_str);
    let iterations: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let t: Vec<f64> = (0..1000).map(|i| i as f64 * 0.01).collect();
    let y: Vec<f64> = t
        .iter()
        .flat_map(|&t| {
            let u = t / 9.99;
            let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
            (0..8).map(move |j| 100.0 * j as f64 + 200.0 * s + 30.0 * (3.0 * u).sin())
        })
        .collect();
    let mut dmp = Dmp::new(DmpConfig::new(8, 50))?;
    let demo = Demonstration { t: &t, y: &y, yd: None, ydd: None };
    dmp.fit(&demo)?;
    let options = RolloutOptions::default();
    let goals: Vec<f64> = (0..1000).flat_map(|k| dmp.goal().iter().map(move |g| g + (k % 37) as f64)).collect();
    let mut checksum = 0.0;
    for _ in 0..iterations {
        match what {
            "fit" => {
                dmp.fit(&demo)?;
                checksum += dmp.weights()[0];
            }
            "forcing" => {
                let phases: Vec<f64> = (0..1000).map(|i| (-4.6 * i as f64 / 999.0).exp()).collect();
                checksum += dmp.forcing_at(&phases)[77];
            }
            "activations" => {
                let mut act = vec![0.0; 50];
                for i in 0..1000 {
                    let (lo, _) = dmp.basis().activations((-4.6 * i as f64 / 999.0).exp(), &mut act);
                    checksum += act[lo];
                }
            }
            "batch" => checksum += dmp.rollout_batch(&goals, &options)?.0[12345],
            _ => checksum += dmp.rollout(&options)?.y[4321],
        }
    }
    println!("{what} x {iterations}: checksum {checksum}");
    Ok(())
}
