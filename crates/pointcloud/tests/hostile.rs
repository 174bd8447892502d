//! Issue 16 regressions: sizes over the limits, NaN/negative histograms and non-rigid ICP
//! starts are typed errors, never an abort, a hang or a silently wrong answer.

use pointcloud::histogram::{self, HistogramIndex, HistogramMetric};
use pointcloud::normals::{self, Neighbourhood};
use pointcloud::scan::{self, Camera, ScanMesh};
use pointcloud::{Error, Point, icp, limits, ransac, vfh};

fn cloud() -> Vec<Point> {
    (0..400).map(|i| [(i % 20) as f32 * 0.01, (i / 20) as f32 * 0.01, ((i * 7) % 13) as f32 * 1e-4]).collect()
}

#[test]
fn huge_k_is_refused_before_allocating() {
    let p = cloud();
    for nb in [Neighbourhood::Knn(10_000_000_000), Neighbourhood::Hybrid(0.02, limits::MAX_NEIGHBOURS + 1)] {
        assert!(matches!(normals::estimate_normals(&p, &p, nb, [0.0; 3], false), Err(Error::InvalidParameter(_))));
    }
    assert!(normals::estimate_normals(&p, &p, Neighbourhood::Knn(limits::MAX_NEIGHBOURS), [0.0; 3], false).is_ok());
}

#[test]
fn too_many_views_or_iterations_are_refused() {
    assert!(matches!(scan::sphere_viewpoints(10_000_000, 1.0, [0.0; 3], 0.0, 1.0), Err(Error::InvalidParameter(_))));
    let v = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let f = [[0u32, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]];
    let mesh = ScanMesh::new(&v, &f).unwrap();
    let pose = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -2.0], [0.0, 0.0, 0.0, 1.0]];
    let poses = vec![pose; limits::MAX_VIEWS + 1];
    assert!(matches!(scan::virtual_scan(&mesh, &poses, &Camera::kinect(), None), Err(Error::InvalidParameter(_))));
    let poses = vec![pose; 300]; // 300 x 640 x 480 rays
    assert!(matches!(scan::virtual_scan(&mesh, &poses, &Camera::kinect(), None), Err(Error::InvalidParameter(_))));
    let params = ransac::PlaneParams { max_iterations: 1_000_000_000, ..Default::default() };
    assert!(matches!(ransac::segment_plane(&cloud(), &params), Err(Error::InvalidParameter(_))));
}

#[test]
fn nan_or_negative_histograms_are_refused() {
    let ones = vec![1.0f32; 8];
    let mut neg = ones.clone();
    neg[3] = -1.0;
    let mut nan = ones.clone();
    nan[0] = f32::NAN;
    for bad in [&neg, &nan] {
        assert!(histogram::check_bins("h", bad).is_err());
        for m in ["chi_squared", "hellinger", "l1"] {
            let m = m.parse::<HistogramMetric>().unwrap();
            assert!(HistogramIndex::new(m, bad, 8).is_err());
            assert!(histogram::knn_brute_force(m, &ones, 8, bad, 1).is_err());
            assert!(histogram::knn_brute_force(m, bad, 8, &ones, 1).is_err());
            assert!(HistogramIndex::new(m, &ones, 8).unwrap().knn(bad, 1).is_err());
        }
    }
    assert_eq!(vfh::chi_squared(&ones, &ones), 0.0);
}

#[test]
fn icp_init_must_be_a_finite_rigid_transform() {
    let p = cloud();
    let id = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
    let scaled = id.map(|r| r.map(|v| 5.0 * v));
    let mut nan = id;
    nan[0][3] = f64::NAN;
    let params = icp::IcpParams { method: icp::IcpMethod::PointToPoint, ..Default::default() };
    for bad in [scaled, nan] {
        assert!(matches!(icp::icp(&p, &p, None, Some(bad), &params), Err(Error::InvalidInput(_))));
    }
    assert!(icp::icp(&p, &p, None, Some(id), &params).is_ok());
    let params = icp::IcpParams { max_iterations: usize::MAX, ..params };
    assert!(matches!(icp::icp(&p, &p, None, None, &params), Err(Error::InvalidParameter(_))));
}
