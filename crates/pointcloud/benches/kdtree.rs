//! Nearest-neighbour kd-trees on real clouds: the crate's own [`pointcloud::kdtree::KdTree`] vs
//! `kiddo`'s mutable `KdTree<f32, 3>` and its `ImmutableKdTree<f32, 3>`, for (a) building the
//! tree and (b) one exact nearest-neighbour query per query point.
//!
//! Cases:
//! - `icp_leaf5mm`: tree over `reference/milk_cartoon_leaf5mm/icp_target.pcd`, queries = every
//!   point of `icp_source_resampled.pcd` (the ICP correspondence search);
//! - `scene_50k`: the finite points of `milk_cartoon_all_small_clorox.pcd` (640x480 Kinect
//!   frame); every 4th one (the first 50,000 of those) is a query, the tree holds all the others.
//!
//! Before timing, every case asserts that the three trees return the same squared distances
//! (metres²) for every query, so the timings compare equal answers.
//!
//! Run: `cargo bench -p pointcloud --bench kdtree` (`-- --quick` for a short run). Criterion
//! prints its own report; the last lines are a table of medians (ms) with the kiddo / ours
//! ratios and, as the very last line, one JSON object with the same figures. Without the shared
//! data folder (`$MANUALBOT_DATA/pointclouds`, default `<repo>/../shared/data/pointclouds`) the
//! bench prints a message and exits.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use criterion::Criterion;
use kiddo::SquaredEuclidean;
use pointcloud::Point;
use pointcloud::io_pcd::read_pcd;
use pointcloud::kdtree::KdTree as OurTree;

type KiddoTree = kiddo::KdTree<f32, 3>;
type KiddoImmutable = kiddo::ImmutableKdTree<f32, 3>;

/// The three implementations, in table order.
const TREES: [&str; 3] = ["ours", "kiddo", "kiddo_immutable"];

struct Case {
    name: &'static str,
    tree: Vec<Point>,
    queries: Vec<Point>,
}

/// `$MANUALBOT_DATA/pointclouds` (the tests' and Python benches' setting), else
/// `<repo>/../shared/data/pointclouds`.
fn data_dir() -> PathBuf {
    match std::env::var_os("MANUALBOT_DATA") {
        Some(d) if !d.is_empty() => PathBuf::from(d).join("pointclouds"),
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/pointclouds"),
    }
}

fn finite(points: &[Point]) -> Vec<Point> {
    points.iter().copied().filter(|p| p.iter().all(|v| v.is_finite())).collect()
}

fn load_cases(dir: &Path) -> Result<Vec<Case>, pointcloud::Error> {
    let icp = dir.join("reference/milk_cartoon_leaf5mm");
    let target = finite(&read_pcd(icp.join("icp_target.pcd"))?.points);
    let source = finite(&read_pcd(icp.join("icp_source_resampled.pcd"))?.points);
    let scene = finite(&read_pcd(dir.join("milk_cartoon_all_small_clorox.pcd"))?.points);
    let (mut tree, mut queries) = (Vec::with_capacity(scene.len()), Vec::with_capacity(50_000));
    for (i, p) in scene.iter().enumerate() {
        if i % 4 == 0 && queries.len() < 50_000 {
            queries.push(*p);
        } else {
            tree.push(*p);
        }
    }
    Ok(vec![Case { name: "icp_leaf5mm", tree: target, queries: source }, Case { name: "scene_50k", tree, queries }])
}

fn build_ours(points: &[Point]) -> OurTree {
    OurTree::new(points)
}

fn build_kiddo(points: &[Point]) -> KiddoTree {
    let mut t = KiddoTree::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        t.add(p, i as u64);
    }
    t
}

fn build_kiddo_immutable(points: &[Point]) -> KiddoImmutable {
    KiddoImmutable::new_from_slice(points)
}

fn query_ours(t: &OurTree, queries: &[Point]) -> Vec<f32> {
    queries.iter().map(|q| t.nearest(q, f32::INFINITY).map_or(f32::NAN, |(_, d2)| d2)).collect()
}

fn query_kiddo(t: &KiddoTree, queries: &[Point]) -> Vec<f32> {
    queries.iter().map(|q| t.nearest_one::<SquaredEuclidean>(q).distance).collect()
}

fn query_kiddo_immutable(t: &KiddoImmutable, queries: &[Point]) -> Vec<f32> {
    queries.iter().map(|q| t.nearest_one::<SquaredEuclidean>(q).distance).collect()
}

/// Asserts that the three trees agree on every squared distance (up to float32 rounding of
/// the sum: the implementations may add the three squared differences in another order).
fn check_equal_answers(case: &Case) {
    let ours = query_ours(&build_ours(&case.tree), &case.queries);
    let kiddo = query_kiddo(&build_kiddo(&case.tree), &case.queries);
    let imm = query_kiddo_immutable(&build_kiddo_immutable(&case.tree), &case.queries);
    let mut exact = 0usize;
    for (i, ((a, b), c)) in ours.iter().zip(&kiddo).zip(&imm).enumerate() {
        let tol = 4.0 * f32::EPSILON * a.abs();
        assert!((a - b).abs() <= tol && (a - c).abs() <= tol, "{}: query {i} {:?}: ours {a}, kiddo {b}, kiddo immutable {c}", case.name, case.queries[i]);
        exact += usize::from(a == b && a == c);
    }
    println!(
        "{}: {} tree points, {} queries; all three trees agree on every nearest squared distance ({} bit-identical)",
        case.name,
        case.tree.len(),
        case.queries.len(),
        exact
    );
}

/// Per-iteration times of every criterion sample, by benchmark id.
type Samples = RefCell<BTreeMap<String, Vec<f64>>>;

/// `iter_custom` body that also records the per-iteration time of each sample.
fn timed<R>(samples: &Samples, id: &str, iters: u64, mut f: impl FnMut() -> R) -> Duration {
    let start = Instant::now();
    for _ in 0..iters {
        black_box(f());
    }
    let elapsed = start.elapsed();
    samples.borrow_mut().entry(id.to_string()).or_default().push(elapsed.as_secs_f64() / iters as f64);
    elapsed
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

fn bench_case(c: &mut Criterion, case: &Case, samples: &Samples) {
    let (pts, qs) = (&case.tree[..], &case.queries[..]);
    let mut g = c.benchmark_group(format!("kdtree/{}/build", case.name));
    g.sample_size(20);
    g.bench_function("ours", |b| b.iter_custom(|n| timed(samples, &format!("{}/build/ours", case.name), n, || build_ours(black_box(pts)))));
    g.bench_function("kiddo", |b| b.iter_custom(|n| timed(samples, &format!("{}/build/kiddo", case.name), n, || build_kiddo(black_box(pts)))));
    g.bench_function("kiddo_immutable", |b| {
        b.iter_custom(|n| timed(samples, &format!("{}/build/kiddo_immutable", case.name), n, || build_kiddo_immutable(black_box(pts))))
    });
    g.finish();

    let (ours, kid, imm) = (build_ours(pts), build_kiddo(pts), build_kiddo_immutable(pts));
    let mut g = c.benchmark_group(format!("kdtree/{}/query", case.name));
    g.sample_size(20);
    g.bench_function("ours", |b| b.iter_custom(|n| timed(samples, &format!("{}/query/ours", case.name), n, || query_ours(&ours, black_box(qs)))));
    g.bench_function("kiddo", |b| b.iter_custom(|n| timed(samples, &format!("{}/query/kiddo", case.name), n, || query_kiddo(&kid, black_box(qs)))));
    g.bench_function("kiddo_immutable", |b| {
        b.iter_custom(|n| timed(samples, &format!("{}/query/kiddo_immutable", case.name), n, || query_kiddo_immutable(&imm, black_box(qs))))
    });
    g.finish();
}

fn main() {
    let dir = data_dir();
    if !dir.is_dir() {
        println!("kdtree bench: no shared data at {}; nothing to measure", dir.display());
        return;
    }
    let cases = match load_cases(&dir) {
        Ok(c) => c,
        Err(e) => {
            println!("kdtree bench: cannot read the shared clouds ({e}); nothing to measure");
            return;
        }
    };
    for case in &cases {
        check_equal_answers(case);
    }
    let samples = Samples::default();
    let mut c = Criterion::default().configure_from_args();
    for case in &cases {
        bench_case(&mut c, case, &samples);
    }
    c.final_summary();

    let mut samples = samples.into_inner();
    if samples.is_empty() {
        return; // e.g. `--list` or a filter that matched nothing
    }
    println!("\n{:<12} {:<6} {:>12} {:>12} {:>16} {:>12} {:>18}", "case", "stage", "ours ms", "kiddo ms", "kiddo_immut ms", "kiddo/ours", "kiddo_immut/ours");
    let mut json = Vec::new();
    for case in &cases {
        for stage in ["build", "query"] {
            let med: Vec<Option<f64>> = TREES
                .iter()
                .map(|t| samples.get_mut(&format!("{}/{stage}/{t}", case.name)).map(|v| median(v) * 1e3))
                .collect();
            let (Some(ours), Some(kid), Some(imm)) = (med[0], med[1], med[2]) else { continue };
            println!(
                "{:<12} {:<6} {:>12.3} {:>12.3} {:>16.3} {:>12.2} {:>18.2}",
                case.name,
                stage,
                ours,
                kid,
                imm,
                kid / ours,
                imm / ours
            );
            json.push(format!(
                "\"{}/{stage}\": {{\"ours_ms\": {ours:.4}, \"kiddo_ms\": {kid:.4}, \"kiddo_immutable_ms\": {imm:.4}, \"kiddo_over_ours\": {:.3}, \"kiddo_immutable_over_ours\": {:.3}}}",
                case.name,
                kid / ours,
                imm / ours
            ));
        }
    }
    println!("{{\"bench\": \"kdtree\", \"unit\": \"median ms per call\", {}}}", json.join(", "));
}
