//! Prints single-thread CPU times of each stage on a PCD frame:
//! `cargo run --release -p pointcloud --example stage_times -- FRAME.pcd`
use std::time::Instant;

use pointcloud::{cluster, icp, io_pcd, normals, pipeline, ransac, vfh, voxel};

/// Time this thread spent on a CPU (Linux schedstat), falling back to wall time: stable on a busy
/// machine where wall time counts the waits for a core.
fn cpu_ms() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    Some(s.split_whitespace().next()?.parse::<f64>().ok()? / 1e6)
}

/// Mean CPU milliseconds per call over `reps` calls (after one warm-up call).
fn med(mut f: impl FnMut(), reps: usize) -> f64 {
    f();
    let (c0, w0) = (cpu_ms(), Instant::now());
    for _ in 0..reps {
        f();
    }
    match (c0, cpu_ms()) {
        (Some(a), Some(b)) => (b - a) / reps as f64,
        _ => w0.elapsed().as_secs_f64() * 1e3 / reps as f64,
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).ok_or("usage: stage_times FRAME.pcd")?;
    let c = io_pcd::read_pcd(&path)?;
    let reps = 40;
    let mut v = Vec::new();
    println!("voxel   {:.3} ms", med(|| v = voxel::voxel_down_sample(&c.points, 0.005).unwrap_or_default(), reps));
    let mut pl = None;
    println!("plane   {:.3} ms", med(|| pl = ransac::segment_plane(&v, &ransac::PlaneParams::default()).ok().flatten(), reps));
    let inl = pl.map(|p| p.inliers).unwrap_or_default();
    let (obj, _) = ransac::extract_outliers(&v, &inl);
    let mut cl = Vec::new();
    println!("cluster {:.3} ms", med(|| cl = cluster::euclidean_clusters(&obj, &cluster::ClusterParams::default()).unwrap_or_default(), reps));
    let pts: Vec<Vec<[f32; 3]>> = cl.iter().map(|c| c.iter().map(|&i| obj[i as usize]).collect()).collect();
    let mut ns = Vec::new();
    println!("normals {:.3} ms", med(|| ns = pts.iter().map(|p| normals::estimate_normals(p, p, normals::Neighbourhood::Radius(0.03), [0.0; 3], false).map(|r| r.0).unwrap_or_default()).collect(), reps));
    println!("vfh     {:.3} ms", med(|| { for (p, n) in pts.iter().zip(&ns) { let _ = vfh::vfh(p, n, &vfh::VfhParams::default()); } }, reps));
    let sp = pipeline::SegmentParams { parallel: false, ..pipeline::SegmentParams::default() };
    let mut tm = [0.0; 4];
    let frame_ms = med(|| tm = pipeline::segment_objects(&c.points, &sp).map(|f| f.timings).unwrap_or_default(), reps);
    println!("frame   {frame_ms:.3} ms (last: voxel+map {:.3}, plane {:.3}, cluster {:.3}, features {:.3})", tm[0] * 1e3, tm[1] * 1e3, tm[2] * 1e3, tm[3] * 1e3);
    let finite: Vec<[f32; 3]> = c.points.iter().copied().filter(|p| p[0].is_finite()).collect();
    println!("cluster full {:.3} ms", med(|| { let _ = cluster::euclidean_clusters(&finite, &cluster::ClusterParams::default()); }, 3));
    let t = &pts[0];
    let s: Vec<[f32; 3]> = t.iter().map(|p| [p[0] + 0.01, p[1], p[2] + 0.005]).collect();
    let tn = &ns[0];
    println!("icp     {:.3} ms", med(|| { let _ = icp::icp(&s, t, Some(tn), None, &icp::IcpParams::default()); }, reps));
    Ok(())
}
