//! Euclidean cluster extraction (PCL `EuclideanClusterExtraction`).
//!
//! The clusters are the connected components of the graph "closer than `tolerance`" (FLANN's
//! strict `d² < tol²` in float32), which is exactly what PCL's region growing finds. Clusters with
//! `min_size <= size <= max_size` are kept, their indices ascending, the clusters sorted largest
//! first (as PCL returns them; ties in order of their first point).
//!
//! Computed on a grid of cells of edge `tol / √3` (any two points of one cell are neighbours):
//! cells are united with a union-find when some pair of points across them is within the
//! tolerance, so the cost is about linear in the number of points (PCL's kd-tree region growing
//! needs a radius search per point).

use crate::grid::Grid;
use crate::math::floor_i64;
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

/// Most points beyond the hash grid's exact range (2^30 tolerances from the origin) that
/// region growing takes (each is compared with all the others).
const MAX_FAR_POINTS: usize = 4096;

/// Clusters `points`; returns index lists into `points`, largest first.
pub fn euclidean_clusters(points: &[Point], params: &ClusterParams) -> Result<Vec<Vec<u32>>> {
    check_positive("tolerance", params.tolerance)?;
    let t2 = (params.tolerance * params.tolerance) as f32;
    if !(t2.is_normal() && (params.tolerance as f32).is_normal()) {
        return Err(Error::InvalidParameter(format!("tolerance {} m is outside the float32 range of the points", params.tolerance)));
    }
    if params.max_size < params.min_size {
        return Err(Error::InvalidParameter(format!("max_size {} < min_size {}", params.max_size, params.min_size)));
    }
    match cell_components(points, params.tolerance) {
        Some(comp) => Ok(collect(points.len(), &comp, params)),
        None => region_growing(points, params),
    }
}

fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        let g = parent[parent[a as usize] as usize];
        parent[a as usize] = g;
        a = g;
    }
    a
}

/// Component label per input point (`u32::MAX` for non-finite), or None when the cell grid
/// would be too large (then region growing is used).
fn cell_components(points: &[Point], tolerance: f64) -> Option<Vec<u32>> {
    let r2 = (tolerance * tolerance) as f32;
    let edge = (tolerance / 3f64.sqrt() * (1.0 - 1e-4)) as f32;
    let inv = 1.0 / edge;
    if !(inv.is_finite() && r2 > 0.0 && r2.is_finite()) {
        return None; // a tolerance at the ends of the float32 range: no exact cell keys
    }
    let mut lo = [i64::MAX; 3];
    let mut hi = [i64::MIN; 3];
    let coord = |p: &Point| [floor_i64(p[0] * inv), floor_i64(p[1] * inv), floor_i64(p[2] * inv)];
    let mut any = false;
    for p in points.iter().filter(|p| crate::is_finite(p)) {
        // a coordinate too far for an exact i64 cell (it would saturate and merge cells)
        if p.iter().any(|&v| !(f64::from(v * inv).abs() < crate::limits::MAX_CELL_COORDINATE)) {
            return None;
        }
        let c = coord(p);
        for d in 0..3 {
            lo[d] = lo[d].min(c[d]);
            hi[d] = hi[d].max(c[d]);
        }
        any = true;
    }
    if !any {
        return Some(vec![u32::MAX; points.len()]);
    }
    // |coordinates| < 2^61, so the spans fit in i64 and the product in u128 (< 2^189 would
    // not: checked)
    let dims = [hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1];
    let total = (dims[0] as u128).checked_mul(dims[1] as u128).and_then(|t| t.checked_mul(dims[2] as u128))?;
    if total > 1u128 << 48 {
        return None;
    }
    let bits = 128 - (total.max(2) - 1).leading_zeros();
    let mut keys = Vec::with_capacity(points.len());
    let mut idx = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        if crate::is_finite(p) {
            let c = coord(p);
            keys.push((c[0] - lo[0]) as u64 + (c[1] - lo[1]) as u64 * dims[0] as u64 + (c[2] - lo[2]) as u64 * (dims[0] * dims[1]) as u64);
            idx.push(i as u32);
        }
    }
    crate::voxel::radix_sort_by_key(&mut keys, &mut idx, bits);
    let sorted: Vec<Point> = idx.iter().map(|&i| points[i as usize]).collect();
    // cells
    let mut cell_key: Vec<u64> = Vec::new();
    let mut start: Vec<u32> = Vec::new();
    for (n, &k) in keys.iter().enumerate() {
        if cell_key.last() != Some(&k) {
            cell_key.push(k);
            start.push(n as u32);
        }
    }
    start.push(keys.len() as u32);
    let nc = cell_key.len();
    // The half neighbourhood (lexicographically positive offsets in -2..=2, without those with
    // three components of size 2, which cannot hold a point closer than the tolerance) as rows
    // along x: for each (dy, dz), the dx range. Cells are sorted by key (x fastest), so the cells
    // of one row are a contiguous run of `cell_key`, found by a cursor per row that only moves
    // forward as the sweep goes through the cells in key order (no hashing).
    let mut rows: Vec<(i64, i64, i64, i64)> = Vec::new(); // (dy, dz, dx_min, dx_max)
    for dz in -2i64..=2 {
        for dy in -2i64..=2 {
            let dxs: Vec<i64> = (-2i64..=2)
                .filter(|&dx| {
                    let far = [dx, dy, dz].iter().map(|d| (d.abs() - 1).max(0).pow(2)).sum::<i64>();
                    far < 3 && (dz, dy, dx) > (0, 0, 0)
                })
                .collect();
            if let (Some(&a), Some(&b)) = (dxs.first(), dxs.last()) {
                rows.push((dy, dz, a, b));
            }
        }
    }
    // each cell's bounding box, to settle most cell pairs without comparing their points
    let boxes: Vec<[Point; 2]> = (0..nc)
        .map(|c| {
            let mut bx = [[f32::INFINITY; 3], [f32::NEG_INFINITY; 3]];
            for p in &sorted[start[c] as usize..start[c + 1] as usize] {
                for d in 0..3 {
                    bx[0][d] = bx[0][d].min(p[d]);
                    bx[1][d] = bx[1][d].max(p[d]);
                }
            }
            bx
        })
        .collect();
    let mut cursor = vec![0usize; rows.len()];
    let mut parent: Vec<u32> = (0..nc as u32).collect();
    let (d0, d1) = (dims[0] as u64, dims[1] as u64);
    for a in 0..nc {
        let k = cell_key[a];
        let ca = [(k % d0) as i64, ((k / d0) % d1) as i64, (k / (d0 * d1)) as i64];
        let (sa, ea) = (start[a] as usize, start[a + 1] as usize);
        for (r, &(dy, dz, dx_min, dx_max)) in rows.iter().enumerate() {
            let (y, z) = (ca[1] + dy, ca[2] + dz);
            if y < 0 || y >= dims[1] || z < 0 || z >= dims[2] {
                continue;
            }
            let (x0, x1) = ((ca[0] + dx_min).max(0), (ca[0] + dx_max).min(dims[0] - 1));
            let row = (y as u64 + z as u64 * d1) * d0;
            let (lo_key, hi_key) = (row + x0 as u64, row + x1 as u64);
            let c = &mut cursor[r];
            if *c > 0 && cell_key[*c - 1] >= lo_key {
                *c = cell_key.partition_point(|&key| key < lo_key);
            }
            while *c < nc && cell_key[*c] < lo_key {
                *c += 1;
            }
            let mut b = *c;
            while b < nc && cell_key[b] <= hi_key {
                let (ra, rb) = (find(&mut parent, a as u32), find(&mut parent, b as u32));
                if ra != rb {
                    let (sb, eb) = (start[b] as usize, start[b + 1] as usize);
                    if cells_touch(&sorted[sa..ea], &sorted[sb..eb], &boxes[a], &boxes[b], r2) {
                        let (x, y) = if ra < rb { (ra, rb) } else { (rb, ra) };
                        parent[y as usize] = x;
                    }
                }
                b += 1;
            }
        }
    }
    let mut comp = vec![u32::MAX; points.len()];
    for c in 0..nc {
        let r = find(&mut parent, c as u32);
        for s in start[c] as usize..start[c + 1] as usize {
            comp[idx[s] as usize] = r;
        }
    }
    Some(comp)
}

/// Squared distance from `p` to the box `bx` (0 inside).
fn box_dist2(p: &Point, bx: &[Point; 2]) -> f32 {
    let mut d2 = 0.0;
    for d in 0..3 {
        let e = (bx[0][d] - p[d]).max(p[d] - bx[1][d]).max(0.0);
        d2 += e * e;
    }
    d2
}

/// True when some point of `a` is closer than `sqrt(r2)` to some point of `b` (FLANN's strict
/// float32 test). The cells' boxes decide most pairs: boxes apart by more than the tolerance
/// never touch, boxes whose farthest corners are within it always do (margins of 1e-5 leave
/// borderline pairs to the exact test); otherwise only points of `a` near `b`'s box are compared.
fn cells_touch(a: &[Point], b: &[Point], box_a: &[Point; 2], box_b: &[Point; 2], r2: f32) -> bool {
    let (mut near, mut far) = (0.0f32, 0.0f32);
    for d in 0..3 {
        let gap = (box_b[0][d] - box_a[1][d]).max(box_a[0][d] - box_b[1][d]).max(0.0);
        let span = (box_b[1][d] - box_a[0][d]).max(box_a[1][d] - box_b[0][d]);
        near += gap * gap;
        far += span * span;
    }
    if near > r2 * (1.0 + 1e-5) {
        return false;
    }
    if far < r2 * (1.0 - 1e-5) {
        return true;
    }
    let reach = r2 * (1.0 + 1e-5);
    a.iter().filter(|p| box_dist2(p, box_b) < reach).any(|p| b.iter().any(|q| crate::grid::dist2(p, q) < r2))
}

/// Groups points by component label: clusters in order of their first point, filtered by size,
/// stably sorted by size (largest first).
fn collect(n: usize, comp: &[u32], params: &ClusterParams) -> Vec<Vec<u32>> {
    // labels are cell indices below n
    let mut slot = vec![u32::MAX; n];
    let mut groups: Vec<Vec<u32>> = Vec::new();
    for (i, &c) in comp.iter().enumerate().take(n) {
        if c == u32::MAX {
            continue;
        }
        let g = &mut slot[c as usize];
        if *g == u32::MAX {
            *g = groups.len() as u32;
            groups.push(Vec::new());
        }
        groups[*g as usize].push(i as u32);
    }
    let mut out: Vec<Vec<u32>> = groups.into_iter().filter(|g| g.len() >= params.min_size && g.len() <= params.max_size).collect();
    out.sort_by(|a, b| b.len().cmp(&a.len()));
    out
}

/// PCL's region growing on the hash grid (used when the cell grid would be too large).
fn region_growing(points: &[Point], params: &ClusterParams) -> Result<Vec<Vec<u32>>> {
    let tol = params.tolerance as f32;
    let r2 = (params.tolerance * params.tolerance) as f32;
    // the hash grid clamps cells beyond 2^30 tolerances into its border cells: correct (every
    // pair is still tested by distance) but quadratic in the points out there, so many of them
    // are refused rather than searched for hours
    let inv = 1.0 / tol;
    let far = points.iter().filter(|p| crate::is_finite(p) && p.iter().any(|&v| !((v * inv).abs() < (1u32 << 30) as f32))).count();
    if far > MAX_FAR_POINTS {
        return Err(Error::InvalidParameter(format!(
            "{far} points lie more than 2^30 tolerances ({:.3e} m) from the origin; at most {MAX_FAR_POINTS} are clustered",
            f64::from(tol) * f64::from(1u32 << 30)
        )));
    }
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
        // cell components agree with region growing on random data
        let mut s = 99u64;
        let mut rnd = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; (s % 100000) as f32 / 100000.0 };
        let pts: Vec<Point> = (0..3000).map(|_| [rnd() * 0.5, rnd() * 0.5, rnd() * 0.05]).collect();
        let p = ClusterParams { tolerance: 0.012, min_size: 1, max_size: usize::MAX };
        let a = euclidean_clusters(&pts, &p).unwrap();
        let mut b = region_growing(&pts, &p).unwrap();
        b.sort_by(|x, y| y.len().cmp(&x.len()).then(x[0].cmp(&y[0])));
        let mut a2 = a.clone();
        a2.sort_by(|x, y| y.len().cmp(&x.len()).then(x[0].cmp(&y[0])));
        assert_eq!(a2, b);
        assert!(a.len() > 5);
    }

    #[test]
    fn extreme_coordinates_neither_panic_nor_merge() {
        // from issue 16: a divide by zero on wrapped cell spans, and far points merged
        let pts: Vec<Point> = vec![[0.0, 0.0, 0.0], [1e30, -1e30, 1e38]];
        let c = euclidean_clusters(&pts, &ClusterParams { tolerance: 0.02, min_size: 1, max_size: usize::MAX }).unwrap();
        assert_eq!(c, vec![vec![0], vec![1]]);
        let far: Vec<Point> = vec![[1e30, 0.0, 0.0], [2e30, 0.0, 0.0], [f32::MAX, -f32::MAX, 0.0], [1e30, 0.0, 0.0]];
        let mut c = euclidean_clusters(&far, &ClusterParams { tolerance: 0.02, min_size: 1, max_size: usize::MAX }).unwrap();
        c.sort();
        assert_eq!(c, vec![vec![0, 3], vec![1], vec![2]]);
        for tolerance in [1e-300, 1e300] {
            assert!(euclidean_clusters(&pts, &ClusterParams { tolerance, min_size: 1, max_size: 10 }).is_err());
        }
    }
}
