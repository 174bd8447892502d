//! Euclidean cluster extraction (PCL `EuclideanClusterExtraction`).
//!
//! Region growing in input order: an unvisited point seeds a cluster, which grows by every point
//! closer than `tolerance` (FLANN's strict `d² < tol²` in float32) to a member. Clusters with
//! `min_size <= size <= max_size` are kept, their indices ascending, the clusters sorted largest
//! first (as PCL returns them).

use crate::grid::Grid;
use crate::{Error, Point, Result, check_positive};

/// Parameters of [`euclidean_clusters`].
#[derive(Debug, Clone, Copy)]
pub struct ClusterParams {
    /// Maximum gap between neighbouring points of one cluster, metres.
    pub tolerance: f64,
    /// Smallest cluster kept (points).
    pub min_size: usize,
    /// Largest cluster kept (points).
    pub max_size: usize,
}

impl Default for ClusterParams {
    fn default() -> Self {
        Self { tolerance: 0.02, min_size: 100, max_size: usize::MAX }
    }
}

/// Clusters `points`; returns index lists into `points`, largest first.
pub fn euclidean_clusters(points: &[Point], params: &ClusterParams) -> Result<Vec<Vec<u32>>> {
    check_positive("tolerance", params.tolerance)?;
    if params.max_size < params.min_size {
        return Err(Error::InvalidParameter(format!("max_size {} < min_size {}", params.max_size, params.min_size)));
    }
    let tol = params.tolerance as f32;
    let r2 = (params.tolerance * params.tolerance) as f32;
    let grid = Grid::new(points, tol);
    let mut visited = vec![false; points.len()];
    let mut clusters: Vec<Vec<u32>> = Vec::new();
    let mut queue: Vec<u32> = Vec::new();
    for seed in 0..points.len() {
        if visited[seed] || !crate::is_finite(&points[seed]) {
            continue;
        }
        queue.clear();
        queue.push(seed as u32);
        visited[seed] = true;
        let mut head = 0;
        while head < queue.len() {
            let q = points[queue[head] as usize];
            grid.for_each_within(&q, r2, |i, _| {
                if !visited[i as usize] {
                    visited[i as usize] = true;
                    queue.push(i);
                }
            });
            head += 1;
        }
        if queue.len() >= params.min_size && queue.len() <= params.max_size {
            let mut c = queue.clone();
            c.sort_unstable();
            clusters.push(c);
        }
    }
    clusters.sort_by(|a, b| b.len().cmp(&a.len()));
    Ok(clusters)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_blobs() {
        let mut pts = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                pts.push([i as f32 * 0.01, j as f32 * 0.01, 0.0]);
                if i < 5 {
                    pts.push([1.0 + i as f32 * 0.01, j as f32 * 0.01, 0.0]);
                }
            }
        }
        pts.push([5.0, 5.0, 5.0]);
        let c = euclidean_clusters(&pts, &ClusterParams { tolerance: 0.015, min_size: 2, max_size: usize::MAX }).unwrap();
        assert_eq!(c.iter().map(Vec::len).collect::<Vec<_>>(), vec![100, 50]);
        // strict inequality: spacing exactly equal to the tolerance does not connect
        let line: Vec<Point> = (0..5).map(|i| [i as f32 * 0.5, 0.0, 0.0]).collect();
        assert_eq!(euclidean_clusters(&line, &ClusterParams { tolerance: 0.5, min_size: 1, max_size: 10 }).unwrap().len(), 5);
        assert!(euclidean_clusters(&pts, &ClusterParams { tolerance: 0.0, ..Default::default() }).is_err());
        assert!(euclidean_clusters(&[], &ClusterParams::default()).unwrap().is_empty());
    }
}
