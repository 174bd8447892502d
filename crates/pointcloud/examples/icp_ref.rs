//! Times point-to-plane and generalized ICP on the PCL reference inputs and prints how far each
//! result is from the inverse of the ground truth:
//! `cargo run --release -p pointcloud --example icp_ref -- REFERENCE_FOLDER`
use std::time::Instant;

use nalgebra::Matrix4;
use pointcloud::{icp, io_pcd, normals};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let d = std::env::args().nth(1).ok_or("usage: icp_ref REFERENCE_FOLDER")?;
    let t = io_pcd::read_pcd(format!("{d}/icp_target.pcd"))?.points;
    let s = io_pcd::read_pcd(format!("{d}/icp_source_resampled.pcd"))?.points;
    let gt: Vec<f64> = std::fs::read_to_string(format!("{d}/icp_T_gt.txt"))?.split_whitespace().map(str::parse).collect::<Result<_, _>>()?;
    let want = Matrix4::from_row_slice(gt.get(..16).ok_or("icp_T_gt.txt: need 16 numbers")?).try_inverse().ok_or("singular ground truth")?;
    let (tn, _) = normals::estimate_normals(&t, &t, normals::Neighbourhood::Radius(0.03), [0.0; 3], false)?;
    for method in [icp::IcpMethod::PointToPlane, icp::IcpMethod::Generalized] {
        let params = icp::IcpParams { method, ..icp::IcpParams::default() };
        let reps = 300;
        let mut r = icp::icp(&s, &t, Some(&tn), None, &params)?;
        let mut ms = Vec::with_capacity(reps);
        for _ in 0..reps {
            let a = Instant::now();
            r = icp::icp(&s, &t, Some(&tn), None, &params)?;
            ms.push(a.elapsed().as_secs_f64() * 1e3);
        }
        let got = Matrix4::from_row_slice(r.transform.as_flattened());
        let e = got * want.try_inverse().ok_or("singular")?;
        // RMS displacement of the target points under the residual transform (as the tests)
        let mm = (t.iter().map(|p| {
            let v = nalgebra::Vector4::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]), 1.0);
            (e * v - v).norm_squared()
        }).sum::<f64>() / t.len() as f64).sqrt() * 1e3;
        let deg = ((e.fixed_view::<3, 3>(0, 0).trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees();
        // the median and the fastest call: robust to other work on a shared machine
        ms.sort_by(f64::total_cmp);
        println!("icp {method:?}: {:.3} ms per call (median; fastest {:.3}; {} iterations), {mm:.3} mm / {deg:.4} deg from the truth", ms[reps / 2], ms[0], r.iterations);
    }
    Ok(())
}
