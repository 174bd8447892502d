//! Splitting touching objects by local convexity: supervoxels, then their convex connections
//! (Stein et al., "Object Partitioning using Local Convexity", CVPR 2014; PCL
//! `SupervoxelClustering` + `LCCPSegmentation`).
//!
//! 1. **normals** of every point (radius `normal_radius`, flipped towards `viewpoint`);
//! 2. **supervoxels**: seeds on a grid of `seed_resolution` (the point of a cell nearest its
//!    centroid); each supervoxel grows from its seed over the adjacency graph (points closer than
//!    `adjacency`), a point joining the supervoxel nearest in the VCCS distance
//!    `spatial / seed_resolution + normal_weight · (1 − n·n_c) + colour_weight · |rgb − rgb_c| / 255`;
//!    the centres are re-estimated and the growth repeated `iterations` times;
//! 3. **convexity** of each pair of adjacent supervoxels (centroids `x1`, `x2`, PCA normals
//!    `n1`, `n2`, `d = (x1 − x2)/|x1 − x2|`): convex when `(n1 − n2)·d > 0` or the normals differ
//!    by less than `concavity_tolerance`; with `sanity` a convex pair whose normals differ by
//!    `β` is still cut when `d` lies within `60° / (1 + e^(−0.25 (β − 25°)))` of `n1 × n2`
//!    (LCCP's sanity criterion: surfaces that only touch edge-on);
//! 4. **segments**: the supervoxels joined by convex connections; a segment of fewer than
//!    `min_segment_size` points joins its largest adjacent segment (or, with none, the one of
//!    the nearest point within `seed_resolution`).
//!
//! Units: metres, radians, colours 0–255. Everything is deterministic.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::grid::{Grid, dist2};
use crate::math::{mean_and_covariance, sym_eigenvalues, sym_eigenvector};
use crate::normals::{Neighbourhood, estimate_normals};
use crate::voxel::voxel_down_sample_with_map;
use crate::{Error, Point, Result, check_positive};

/// Parameters of [`split_by_convexity`]; the defaults suit 5 mm voxels of a Kinect-class frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvexityParams {
    /// Radius of the normals used for the split, metres (smaller than the descriptor normals so
    /// that creases stay sharp).
    pub normal_radius: f64,
    /// Points closer than this are adjacent, metres (about two voxel edges).
    pub adjacency: f64,
    /// Supervoxel seed spacing, metres.
    pub seed_resolution: f64,
    /// Weight of the normal term of the supervoxel distance.
    pub normal_weight: f64,
    /// Weight of the colour term of the supervoxel distance (0 = geometry only).
    pub colour_weight: f64,
    /// Supervoxel growth passes (centres re-estimated between them), >= 1.
    pub iterations: usize,
    /// Normals closer than this count as convex whatever the sign, radians.
    pub concavity_tolerance: f64,
    /// Apply LCCP's sanity criterion.
    pub sanity: bool,
    /// Segments smaller than this (points) join a neighbour.
    pub min_segment_size: usize,
    /// Sensor position, metres (normals face it).
    pub viewpoint: [f32; 3],
}

impl Default for ConvexityParams {
    fn default() -> Self {
        Self {
            normal_radius: 0.015,
            adjacency: 0.0101,
            seed_resolution: 0.03,
            normal_weight: 4.0,
            colour_weight: 0.0,
            iterations: 2,
            concavity_tolerance: 10f64.to_radians(),
            sanity: true,
            min_segment_size: 60,
            viewpoint: [0.0; 3],
        }
    }
}

impl ConvexityParams {
    /// Checks every field's range.
    pub fn check(&self) -> Result<()> {
        check_positive("normal_radius", self.normal_radius)?;
        check_positive("adjacency", self.adjacency)?;
        check_positive("seed_resolution", self.seed_resolution)?;
        for (name, v) in [("normal_weight", self.normal_weight), ("colour_weight", self.colour_weight)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::InvalidParameter(format!("{name} must be a finite number >= 0, got {v}")));
            }
        }
        if !(self.concavity_tolerance.is_finite() && (0.0..std::f64::consts::PI).contains(&self.concavity_tolerance)) {
            return Err(Error::InvalidParameter(format!("concavity_tolerance must be in [0, pi) radians, got {}", self.concavity_tolerance)));
        }
        if self.iterations == 0 {
            return Err(Error::InvalidParameter("iterations must be >= 1".into()));
        }
        Ok(())
    }
}

/// A supervoxel's centre: position, unit normal (zero when unknown) and colour.
#[derive(Debug, Clone, Copy)]
struct Centre {
    pos: [f64; 3],
    normal: [f64; 3],
    rgb: [f64; 3],
}

fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        let g = parent[parent[a as usize] as usize];
        parent[a as usize] = g;
        a = g;
    }
    a
}

fn unite(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn p64(p: &Point) -> [f64; 3] {
    p.map(f64::from)
}

/// Splits `points` (the finite object points of a frame, e.g. one Euclidean cluster) into
/// convex segments. `colours` are per-point RGB (0–255), used only with a colour weight. Returns index lists into `points`, largest first, each ascending
/// (non-finite points belong to none).
pub fn split_by_convexity(points: &[Point], colours: Option<&[[f32; 3]]>, p: &ConvexityParams) -> Result<Vec<Vec<u32>>> {
    p.check()?;
    if let Some(c) = colours
        && c.len() != points.len()
    {
        return Err(Error::InvalidInput(format!("{} colours for {} points", c.len(), points.len())));
    }
    let n = points.len();
    let finite: Vec<u32> = crate::cloud::finite_indices(points);
    if finite.is_empty() {
        return Ok(Vec::new());
    }
    let (normals, _) = estimate_normals(points, points, Neighbourhood::Radius(p.normal_radius), p.viewpoint, false)?;
    let nrm: Vec<[f64; 3]> = normals.iter().map(|q| if crate::is_finite(q) { p64(q) } else { [0.0; 3] }).collect();
    let rgb: Vec<[f64; 3]> = match colours {
        Some(c) => c.iter().map(|v| v.map(f64::from)).collect(),
        None => vec![[0.0; 3]; n],
    };
    let adj = adjacency(points, &finite, p.adjacency as f32);
    let label = supervoxels(points, &finite, &adj, &nrm, &rgb, p)?;
    let nsv = label.iter().filter(|&&l| l != u32::MAX).map(|&l| l as usize + 1).max().unwrap_or(0);
    let centres = supervoxel_centres(points, &label, nsv, &nrm, &rgb, p.viewpoint);
    // adjacent supervoxel pairs
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    for &i in &finite {
        let a = label[i as usize];
        for &j in &adj.list[adj.start[i as usize] as usize..adj.start[i as usize + 1] as usize] {
            let b = label[j as usize];
            if a < b {
                pairs.push((a, b));
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    let mut parent: Vec<u32> = (0..nsv as u32).collect();
    for &(a, b) in &pairs {
        let (ca, cb) = (&centres[a as usize], &centres[b as usize]);
        if is_convex(ca, cb, p) {
            unite(&mut parent, a, b);
        }
    }
    let mut seg: Vec<u32> = (0..nsv as u32).map(|s| find(&mut parent, s)).collect();
    merge_small_segments(points, &finite, &label, &mut seg, &pairs, p.min_segment_size, p.seed_resolution as f32);
    // segments -> index lists, largest first (ties: first point)
    let mut groups: std::collections::HashMap<u32, Vec<u32>> = std::collections::HashMap::new();
    for &i in &finite {
        groups.entry(seg[label[i as usize] as usize]).or_default().push(i);
    }
    let mut out: Vec<Vec<u32>> = groups.into_values().collect();
    out.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    Ok(out)
}

/// Symmetric neighbour lists (CSR) of the finite points: pairs closer than `r`.
struct Adjacency {
    start: Vec<u32>,
    list: Vec<u32>,
}

fn adjacency(points: &[Point], finite: &[u32], r: f32) -> Adjacency {
    let grid = Grid::new(points, r);
    let mut start = vec![0u32; points.len() + 1];
    let mut list = Vec::with_capacity(finite.len() * 16);
    let mut next = 0usize;
    for i in 0..points.len() {
        start[i] = list.len() as u32;
        if next < finite.len() && finite[next] as usize == i {
            next += 1;
            grid.for_each_within(&points[i], r * r, |j, _| {
                if j as usize != i {
                    list.push(j);
                }
            });
        }
    }
    start[points.len()] = list.len() as u32;
    Adjacency { start, list }
}

fn vccs_distance(i: usize, c: &Centre, points: &[Point], nrm: &[[f64; 3]], rgb: &[[f64; 3]], p: &ConvexityParams) -> f64 {
    let spatial = norm(sub(p64(&points[i]), c.pos)) / p.seed_resolution;
    let normal = if nrm[i] == [0.0; 3] || c.normal == [0.0; 3] { 0.0 } else { 1.0 - dot(nrm[i], c.normal).clamp(-1.0, 1.0) };
    let colour = if p.colour_weight > 0.0 { norm(sub(rgb[i], c.rgb)) / 255.0 } else { 0.0 };
    spatial + p.normal_weight * normal + p.colour_weight * colour
}

/// Supervoxel label per point (`u32::MAX` for non-finite points), labels `0..count`.
fn supervoxels(points: &[Point], finite: &[u32], adj: &Adjacency, nrm: &[[f64; 3]], rgb: &[[f64; 3]], p: &ConvexityParams) -> Result<Vec<u32>> {
    let n = points.len();
    // seeds: per seed cell, the point nearest the cell's centroid
    let cells = voxel_down_sample_with_map(points, p.seed_resolution)?;
    let mut seed_of_cell: Vec<(f32, u32)> = vec![(f32::INFINITY, u32::MAX); cells.points.len()];
    for &i in finite {
        let c = cells.point_to_voxel[i as usize] as usize;
        let d = dist2(&points[i as usize], &cells.points[c]);
        if d < seed_of_cell[c].0 {
            seed_of_cell[c] = (d, i);
        }
    }
    let mut seeds: Vec<u32> = seed_of_cell.iter().filter(|s| s.1 != u32::MAX).map(|s| s.1).collect();
    let mut centres: Vec<Centre> = seeds.iter().map(|&s| Centre { pos: p64(&points[s as usize]), normal: nrm[s as usize], rgb: rgb[s as usize] }).collect();
    let mut label = vec![u32::MAX; n];
    for pass in 0..p.iterations {
        label.iter_mut().for_each(|l| *l = u32::MAX);
        // a point joins the first supervoxel that reaches it at the smallest distance to the centre
        let mut heap: BinaryHeap<Reverse<(u64, u32, u32)>> = BinaryHeap::new();
        let mut offered = vec![u64::MAX; n];
        for (k, &s) in seeds.iter().enumerate() {
            heap.push(Reverse((0, s, k as u32)));
            offered[s as usize] = 0;
        }
        while let Some(Reverse((_, i, k))) = heap.pop() {
            if label[i as usize] != u32::MAX {
                continue;
            }
            label[i as usize] = k;
            for &j in &adj.list[adj.start[i as usize] as usize..adj.start[i as usize + 1] as usize] {
                if label[j as usize] == u32::MAX {
                    // distances in nano-units so that the heap orders integers (ties: point, supervoxel)
                    let d = (vccs_distance(j as usize, &centres[k as usize], points, nrm, rgb, p) * 1e9) as u64;
                    if d < offered[j as usize] {
                        offered[j as usize] = d;
                        heap.push(Reverse((d, j, k)));
                    }
                }
            }
        }
        // points no seed reached (separate bits of surface) become supervoxels of their own
        for &i in finite {
            if label[i as usize] != u32::MAX {
                continue;
            }
            let k = centres.len() as u32;
            centres.push(Centre { pos: p64(&points[i as usize]), normal: nrm[i as usize], rgb: rgb[i as usize] });
            seeds.push(i);
            let mut stack = vec![i];
            label[i as usize] = k;
            while let Some(a) = stack.pop() {
                for &j in &adj.list[adj.start[a as usize] as usize..adj.start[a as usize + 1] as usize] {
                    if label[j as usize] == u32::MAX {
                        label[j as usize] = k;
                        stack.push(j);
                    }
                }
            }
        }
        if pass + 1 == p.iterations {
            break;
        }
        // new centres (mean position, normal, colour) and seeds (the member nearest the mean)
        let mut acc = vec![([0.0f64; 3], [0.0f64; 3], [0.0f64; 3], 0usize); centres.len()];
        for &i in finite {
            let a = &mut acc[label[i as usize] as usize];
            let q = p64(&points[i as usize]);
            for d in 0..3 {
                a.0[d] += q[d];
                a.1[d] += nrm[i as usize][d];
                a.2[d] += rgb[i as usize][d];
            }
            a.3 += 1;
        }
        let mut kept_centres = Vec::with_capacity(centres.len());
        for a in &acc {
            if a.3 == 0 {
                continue;
            }
            let m = a.3 as f64;
            let nl = norm(a.1);
            kept_centres.push(Centre { pos: a.0.map(|v| v / m), normal: if nl > 0.0 { a.1.map(|v| v / nl) } else { [0.0; 3] }, rgb: a.2.map(|v| v / m) });
        }
        let remap: Vec<u32> = {
            let mut r = vec![u32::MAX; acc.len()];
            let mut k = 0u32;
            for (s, a) in acc.iter().enumerate() {
                if a.3 > 0 {
                    r[s] = k;
                    k += 1;
                }
            }
            r
        };
        let mut best = vec![(f64::INFINITY, u32::MAX); kept_centres.len()];
        for &i in finite {
            let k = remap[label[i as usize] as usize] as usize;
            let d = norm(sub(p64(&points[i as usize]), kept_centres[k].pos));
            if d < best[k].0 {
                best[k] = (d, i);
            }
        }
        seeds = best.iter().map(|b| b.1).collect();
        centres = kept_centres;
    }
    Ok(label)
}

/// Per supervoxel: centroid, PCA normal facing the viewpoint (the mean normal for fewer than
/// 3 points), mean colour.
fn supervoxel_centres(points: &[Point], label: &[u32], nsv: usize, nrm: &[[f64; 3]], rgb: &[[f64; 3]], viewpoint: [f32; 3]) -> Vec<Centre> {
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); nsv];
    for (i, &l) in label.iter().enumerate() {
        if l != u32::MAX {
            members[l as usize].push(i as u32);
        }
    }
    members
        .iter()
        .map(|m| {
            let (mean, cov, cnt) = mean_and_covariance(m.iter().map(|&i| points[i as usize]));
            let mut mean_n = [0.0; 3];
            let mut mean_c = [0.0; 3];
            for &i in m {
                for d in 0..3 {
                    mean_n[d] += nrm[i as usize][d];
                    mean_c[d] += rgb[i as usize][d];
                }
            }
            let cnt_f = cnt.max(1) as f64;
            mean_c = mean_c.map(|v| v / cnt_f);
            let mut normal = if cnt >= 3 {
                let ev = sym_eigenvalues(&cov);
                sym_eigenvector(&cov, ev[0])
            } else {
                mean_n
            };
            let l = norm(normal);
            normal = if l > 0.0 && l.is_finite() { normal.map(|v| v / l) } else { [0.0; 3] };
            // face the sensor (and agree with the points' normals when seen edge-on)
            let to_view = sub(p64(&viewpoint), mean);
            let s = if dot(normal, to_view).abs() > 1e-12 { dot(normal, to_view) } else { dot(normal, mean_n) };
            if s < 0.0 {
                normal = normal.map(|v| -v);
            }
            Centre { pos: mean, normal, rgb: mean_c }
        })
        .collect()
}

/// LCCP's convexity of the connection between two adjacent supervoxels.
fn is_convex(a: &Centre, b: &Centre, p: &ConvexityParams) -> bool {
    if a.normal == [0.0; 3] || b.normal == [0.0; 3] {
        return true;
    }
    let v = sub(a.pos, b.pos);
    let len = norm(v);
    if len == 0.0 {
        return true;
    }
    let d = v.map(|x| x / len);
    let beta = dot(a.normal, b.normal).clamp(-1.0, 1.0).acos();
    if p.sanity && beta > p.concavity_tolerance {
        let s = crate::math::cross(a.normal, b.normal);
        let sl = norm(s);
        if sl > 0.0 {
            let ang = (dot(s, d) / sl).abs().clamp(0.0, 1.0).acos().to_degrees();
            let min_ang = ang.min(180.0 - ang);
            let thresh = 60.0 / (1.0 + (-0.25 * (beta.to_degrees() - 25.0)).exp());
            if min_ang < thresh {
                return false;
            }
        }
    }
    dot(sub(a.normal, b.normal), d) > 0.0 || beta < p.concavity_tolerance
}

/// Joins segments smaller than `min_size` points to their largest adjacent segment, or (with
/// none) to the segment of the nearest other point within `reach` metres; `seg` maps
/// supervoxel -> segment root.
fn merge_small_segments(points: &[Point], finite: &[u32], label: &[u32], seg: &mut [u32], pairs: &[(u32, u32)], min_size: usize, reach: f32) {
    if min_size <= 1 {
        return;
    }
    let mut grid: Option<Grid> = None;
    let nsv = seg.len();
    let size_of = |seg: &[u32]| -> Vec<usize> {
        let mut s = vec![0usize; nsv];
        for &i in finite {
            s[seg[label[i as usize] as usize] as usize] += 1;
        }
        s
    };
    let mut size = size_of(seg);
    let mut small: Vec<u32> = (0..nsv as u32).filter(|&s| seg[s as usize] == s && size[s as usize] > 0 && size[s as usize] < min_size).collect();
    small.sort_by_key(|&s| (size[s as usize], s));
    for s in small {
        let root = seg[s as usize];
        if size[root as usize] >= min_size || root != s {
            continue;
        }
        // largest adjacent segment
        let mut best: Option<(usize, u32)> = None;
        for &(a, b) in pairs {
            let (ra, rb) = (seg[a as usize], seg[b as usize]);
            let other = if ra == s && rb != s {
                rb
            } else if rb == s && ra != s {
                ra
            } else {
                continue;
            };
            let sz = size[other as usize];
            if best.is_none_or(|(bs, bo)| sz > bs || (sz == bs && other < bo)) {
                best = Some((sz, other));
            }
        }
        let target = match best {
            Some((_, o)) => Some(o),
            None => {
                let g = grid.get_or_insert_with(|| Grid::new(points, reach));
                let members: Vec<u32> = finite.iter().copied().filter(|&i| seg[label[i as usize] as usize] == s).collect();
                nearest_other_segment(points, g, reach, &members, label, seg, s)
            }
        };
        if let Some(t) = target {
            for r in seg.iter_mut() {
                if *r == s {
                    *r = t;
                }
            }
            size[t as usize] += size[s as usize];
            size[s as usize] = 0;
        }
    }
}

/// The segment of the nearest point within `reach` metres that is not in segment `s`.
fn nearest_other_segment(points: &[Point], grid: &Grid, reach: f32, members: &[u32], label: &[u32], seg: &[u32], s: u32) -> Option<u32> {
    let mut best: Option<(f32, u32)> = None;
    for &i in members {
        grid.for_each_within(&points[i as usize], reach * reach, |j, d| {
            let sj = seg[label[j as usize] as usize];
            if sj != s && best.is_none_or(|b| d < b.0 || (d == b.0 && sj < b.1)) {
                best = Some((d, sj));
            }
        });
    }
    best.map(|b| b.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on the visible faces of an axis-aligned box seen from the origin (camera looking
    /// along +z), spacing `h`.
    fn box_faces(lo: [f32; 3], hi: [f32; 3], h: f32) -> Vec<Point> {
        let mut v = Vec::new();
        let steps = |a: f32, b: f32| ((b - a) / h).round() as usize;
        let (nx, ny, nz) = (steps(lo[0], hi[0]), steps(lo[1], hi[1]), steps(lo[2], hi[2]));
        for i in 0..=nx {
            for j in 0..=ny {
                v.push([lo[0] + i as f32 * h, lo[1] + j as f32 * h, lo[2]]); // front face (z = lo)
            }
        }
        for i in 0..=nx {
            for k in 1..=nz {
                v.push([lo[0] + i as f32 * h, lo[1], lo[2] + k as f32 * h]); // top face (y = lo, y down)
            }
        }
        v
    }

    #[test]
    fn a_box_stays_whole_and_two_boxes_side_by_side_in_depth_split() {
        // one box: front and top faces meet convexly -> one segment
        let one = box_faces([-0.05, -0.05, 0.8], [0.05, 0.05, 0.9], 0.005);
        let s = split_by_convexity(&one, None, &ConvexityParams::default()).unwrap();
        assert_eq!(s.len(), 1, "{:?}", s.iter().map(Vec::len).collect::<Vec<_>>());
        // a second, taller box right behind the first: its front face rises above the first box's
        // top face, a concave step -> two segments
        let mut two = one.clone();
        let back = box_faces([-0.05, -0.12, 0.9], [0.05, 0.05, 1.0], 0.005);
        two.extend(back.iter().filter(|p| p[1] < -0.05 || p[2] > 0.9));
        let s = split_by_convexity(&two, None, &ConvexityParams::default()).unwrap();
        assert_eq!(s.len(), 2, "{:?}", s.iter().map(Vec::len).collect::<Vec<_>>());
        assert!(s.iter().map(Vec::len).sum::<usize>() == two.len());
        assert!(split_by_convexity(&two, None, &ConvexityParams { seed_resolution: 0.0, ..Default::default() }).is_err());
        assert!(split_by_convexity(&two, Some(&[[0.0; 3]]), &ConvexityParams::default()).is_err());
        assert!(split_by_convexity(&[], None, &ConvexityParams::default()).unwrap().is_empty());
    }
}
