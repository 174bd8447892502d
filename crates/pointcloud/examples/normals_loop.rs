use pointcloud::{cluster, io_pcd, normals, ransac, voxel};
fn main() {
    let c = io_pcd::read_pcd(std::env::args().nth(1).unwrap()).unwrap();
    let v = voxel::voxel_down_sample(&c.points, 0.005).unwrap();
    let pl = ransac::segment_plane(&v, &ransac::PlaneParams::default()).unwrap().unwrap();
    let (obj, _) = ransac::extract_outliers(&v, &pl.inliers);
    let cl = cluster::euclidean_clusters(&obj, &cluster::ClusterParams::default()).unwrap();
    let pts: Vec<Vec<[f32; 3]>> = cl.iter().map(|c| c.iter().map(|&i| obj[i as usize]).collect()).collect();
    let mut ts = Vec::new();
    for _ in 0..200 {
        let t = std::time::Instant::now();
        for p in &pts { let _ = normals::estimate_normals(p, p, normals::Neighbourhood::Radius(0.03), [0.0; 3], false); }
        ts.push(t.elapsed().as_secs_f64() * 1e3);
    }
    ts.sort_by(f64::total_cmp);
    println!("normals min {:.3} med {:.3} ms over {} points", ts[0], ts[100], pts.iter().map(Vec::len).sum::<usize>());
}
