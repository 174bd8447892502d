//! Times point-to-plane ICP on the PCL reference inputs:
//! `cargo run --release -p pointcloud --example icp_ref -- REFERENCE_FOLDER`
use std::time::Instant;

use pointcloud::{icp, io_pcd, normals};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let d = std::env::args().nth(1).ok_or("usage: icp_ref REFERENCE_FOLDER")?;
    let t = io_pcd::read_pcd(format!("{d}/icp_target.pcd"))?.points;
    let s = io_pcd::read_pcd(format!("{d}/icp_source_resampled.pcd"))?.points;
    let (tn, _) = normals::estimate_normals(&t, &t, normals::Neighbourhood::Radius(0.03), [0.0; 3], false)?;
    let reps = 300;
    let mut it = 0;
    let mut ms = Vec::with_capacity(reps);
    for _ in 0..reps {
        let a = Instant::now();
        it = icp::icp(&s, &t, Some(&tn), None, &icp::IcpParams::default())?.iterations;
        ms.push(a.elapsed().as_secs_f64() * 1e3);
    }
    // the median and the fastest call: robust to other work on a shared machine
    ms.sort_by(f64::total_cmp);
    println!("icp point-to-plane {:.3} ms per call (median; fastest {:.3}; {it} iterations)", ms[reps / 2], ms[0]);
    Ok(())
}
