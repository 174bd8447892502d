//! Checks against PCL 1.13 reference outputs in `$MANUALBOT_DATA/pointclouds/reference` (default
//! `../shared/data`; a missing folder is a reported skip, and a failure under CI).

use std::path::PathBuf;

use pointcloud::{cluster, io_pcd, normals, ransac, vfh, voxel};

use manualbot_test_data::{self as common, MissingData};

fn data(test: &str) -> Result<Option<PathBuf>, MissingData> {
    Ok(common::require("pointclouds/reference", test)?.map(|_| common::data_root().join("pointclouds")))
}

fn read_floats(p: &PathBuf) -> Vec<f32> {
    std::fs::read_to_string(p).unwrap().split_whitespace().map(|s| s.parse().unwrap()).collect()
}

#[test]
fn voxel_count_matches_pcl() -> Result<(), MissingData> {
    let Some(d) = data("voxel_count_matches_pcl")? else { return Ok(()) };
    let c = io_pcd::read_pcd(d.join("milk_cartoon_all_small_clorox.pcd")).unwrap();
    assert_eq!(c.len(), 307200);
    let v = voxel::voxel_down_sample(&c.points, 0.005).unwrap();
    assert_eq!(v.len(), 66280);
    let refv = io_pcd::read_pcd(d.join("reference/milk_cartoon_leaf5mm/scene_voxel.pcd")).unwrap();
    assert_eq!(refv.len(), 66280);
    let c = io_pcd::read_pcd(d.join("mosd_test45.pcd")).unwrap();
    assert_eq!(voxel::voxel_down_sample(&c.points, 0.005).unwrap().len(), 43451);
    Ok(())
}

#[test]
fn plane_and_clusters_match_pcl() -> Result<(), MissingData> {
    let Some(d) = data("plane_and_clusters_match_pcl")? else { return Ok(()) };
    for (name, inl, coef, sizes) in [
        ("milk_cartoon_leaf5mm", 55205usize, [-0.000998760457, -0.821017504, -0.570902109, 0.466069072], vec![2517usize, 2005, 1711, 1511, 1316, 538, 404, 300, 153, 119]),
        ("mosd_test45_leaf5mm", 35515, [-0.00131190929, -0.828920603, -0.559364796, 0.593945205], vec![4762, 1335, 1118, 711]),
    ] {
        let v = io_pcd::read_pcd(d.join("reference").join(name).join("scene_voxel.pcd")).unwrap();
        let p = ransac::segment_plane(&v.points, &ransac::PlaneParams::default()).unwrap().unwrap();
        let rel = (p.inliers.len() as f64 - inl as f64).abs() / inl as f64;
        eprintln!("{name}: {} inliers vs PCL {inl} ({:.2} %), {:?} vs {:?}", p.inliers.len(), rel * 100.0, p.coefficients, coef);
        // the default seed draws PCL's samples: same plane, same inliers (1 % allowed)
        assert!(rel < 0.01, "{name}: {} inliers vs {inl}", p.inliers.len());
        for k in 0..4 {
            assert!((p.coefficients[k] - coef[k]).abs() < 1e-4, "{name}: {:?} vs {coef:?}", p.coefficients);
        }
        let obj = io_pcd::read_pcd(d.join("reference").join(name).join("scene_objects.pcd")).unwrap();
        let cl = cluster::euclidean_clusters(&obj.points, &cluster::ClusterParams::default()).unwrap();
        assert_eq!(cl.iter().map(Vec::len).collect::<Vec<_>>(), sizes, "{name}");
    }
    Ok(())
}

#[test]
fn normals_and_vfh_match_pcl() -> Result<(), MissingData> {
    let Some(d) = data("normals_and_vfh_match_pcl")? else { return Ok(()) };
    for (name, k) in [("milk_cartoon_leaf5mm", 10), ("mosd_test45_leaf5mm", 4), ("milk_model_leaf5mm", 1)] {
        for i in 0..k {
            let c = io_pcd::read_pcd(d.join("reference").join(name).join(format!("cluster_{i}.pcd"))).unwrap();
            let rn = c.normals.clone().unwrap();
            let (n, curv) = normals::estimate_normals(&c.points, &c.points, normals::Neighbourhood::Radius(0.03), [0.0; 3], false).unwrap();
            let mut worst = 0.0f64;
            for (a, b) in n.iter().zip(&rn) {
                let dot = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) as f64;
                worst = worst.max(dot.clamp(-1.0, 1.0).acos().to_degrees());
            }
            assert!(worst < 0.1, "{name} cluster {i}: normal off by {worst} deg");
            let rc = c.curvature.clone().unwrap();
            for (a, b) in curv.iter().zip(&rc) {
                assert!((a - b).abs() < 1e-4, "{name} {i}: curvature {a} vs {b}");
            }
            let want = read_floats(&d.join("reference").join(name).join(format!("cluster_{i}_vfh.txt")));
            let got = vfh::vfh(&c.points, &rn, &vfh::VfhParams::default()).unwrap();
            let bad: Vec<(usize, f32, f32)> = (0..308).filter(|&b| (got[b] - want[b]).abs() > 1e-4).map(|b| (b, got[b], want[b])).collect();
            assert!(bad.is_empty(), "{name} cluster {i}: {bad:?}");
            let want = read_floats(&d.join("reference").join(name).join(format!("cluster_{i}_vfh_sizecomp.txt")));
            let got = vfh::vfh(&c.points, &rn, &vfh::VfhParams { size_component: true, ..Default::default() }).unwrap();
            let bad: Vec<(usize, f32, f32)> = (0..308).filter(|&b| (got[b] - want[b]).abs() > 1e-4).map(|b| (b, got[b], want[b])).collect();
            assert!(bad.is_empty(), "{name} cluster {i} sizecomp: {bad:?}");
        }
    }
    Ok(())
}

fn read_t(p: &PathBuf) -> nalgebra::Matrix4<f64> {
    let v: Vec<f64> = std::fs::read_to_string(p).unwrap().split_whitespace().map(|s| s.parse().unwrap()).collect();
    nalgebra::Matrix4::from_row_slice(&v)
}

#[test]
fn icp_recovers_inverse_gt() -> Result<(), MissingData> {
    use pointcloud::icp;
    let Some(d) = data("icp_recovers_inverse_gt")? else { return Ok(()) };
    for name in ["milk_cartoon_leaf5mm", "mosd_test45_leaf5mm"] {
        let dir = d.join("reference").join(name);
        let target = io_pcd::read_pcd(dir.join("icp_target.pcd")).unwrap();
        let gt = read_t(&dir.join("icp_T_gt.txt"));
        for src in ["icp_source_exact.pcd", "icp_source_resampled.pcd"] {
            let source = io_pcd::read_pcd(dir.join(src)).unwrap();
            for method in [icp::IcpMethod::PointToPlane, icp::IcpMethod::PointToPoint] {
                let r = icp::icp(&source.points, &target.points, None, None, &icp::IcpParams { method, ..Default::default() }).unwrap();
                let t = nalgebra::Matrix4::from_fn(|i, j| r.transform[i][j]);
                let e = t * gt;
                let mut s = 0.0;
                for p in &target.points {
                    let v = nalgebra::Vector4::new(p[0] as f64, p[1] as f64, p[2] as f64, 1.0);
                    s += (e * v - v).norm_squared();
                }
                let rms_mm = (s / target.points.len() as f64).sqrt() * 1000.0;
                let ang = ((e.fixed_view::<3, 3>(0, 0).trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees();
                eprintln!("{name} {src} {method:?}: {} it, rms {rms_mm:.4} mm, rot {ang:.4} deg, fitness {:.3}", r.iterations, r.fitness);
                if method == icp::IcpMethod::PointToPlane {
                    assert!(rms_mm < 0.5 && ang < 0.1, "{name} {src}: rms {rms_mm} mm, {ang} deg");
                }
            }
        }
    }
    Ok(())
}
