//! Surface normals by PCA of a neighbourhood (PCL `NormalEstimation`).
//!
//! For each point: the neighbours within `radius` (FLANN semantics, the point itself included)
//! or its `k` nearest; the normal is the covariance's smallest eigenvector, flipped towards the
//! viewpoint (`(v - p)·n >= 0`), curvature `λ0 / (λ0 + λ1 + λ2)`. Fewer than 3 neighbours gives
//! a NaN normal and curvature (as PCL). Runs on rayon threads when `parallel` is set.

use rayon::prelude::*;

use crate::dense_grid::DenseGrid;
use crate::grid::Grid;
use crate::kdtree::KdTree;
use crate::math::{EIGEN_LANES, covariance_from_moments, mean_and_covariance, smallest_eigenpairs, sym_eigenvector, sym_smallest_eigenvalue};
use crate::{Error, Point, Result, check_positive};

/// Neighbourhood used by [`estimate_normals`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Neighbourhood {
    /// All points closer than this radius, metres.
    Radius(f64),
    /// The k nearest points (the query included).
    Knn(usize),
    /// The k nearest points within the radius (Open3D's hybrid search).
    Hybrid(f64, usize),
}

/// Normals and curvature of `points`, each neighbourhood searched in `surface` (usually
/// `points` itself). `viewpoint` is in metres.
pub fn estimate_normals(
    points: &[Point],
    surface: &[Point],
    nb: Neighbourhood,
    viewpoint: [f32; 3],
    parallel: bool,
) -> Result<(Vec<Point>, Vec<f32>)> {
    let (radius, k) = match nb {
        Neighbourhood::Radius(r) => {
            check_positive("radius", r)?;
            (Some(r), None)
        }
        Neighbourhood::Knn(k) => {
            if k < 3 {
                return Err(Error::InvalidParameter(format!("k must be >= 3, got {k}")));
            }
            crate::limits::check_count("k", k, crate::limits::MAX_NEIGHBOURS)?;
            (None, Some(k))
        }
        Neighbourhood::Hybrid(r, k) => {
            check_positive("radius", r)?;
            if k < 3 {
                return Err(Error::InvalidParameter(format!("k must be >= 3, got {k}")));
            }
            crate::limits::check_count("k", k, crate::limits::MAX_NEIGHBOURS)?;
            (Some(r), Some(k))
        }
    };
    if let (Some(r), None) = (radius, k)
        && std::ptr::eq(points, surface)
    {
        return Ok(radius_normals_self(points, r, viewpoint, parallel));
    }
    // radius neighbourhoods from a hash grid of cells one radius wide; the k nearest from a
    // kd-tree (a grid would look up many cells around each point)
    let search = match radius {
        Some(r) => Search::Radius(Grid::new(surface, r as f32), (r * r) as f32, k),
        None => Search::Knn(KdTree::new(surface), k.unwrap_or(3)),
    };
    let one = |p: &Point| -> (Point, f32) {
        if !crate::is_finite(p) {
            return ([f32::NAN; 3], f32::NAN);
        }
        let nb = match &search {
            Search::Knn(tree, k) => tree.knn(p, *k),
            Search::Radius(grid, r2, k) => {
                let mut nb: Vec<(u32, f32)> = Vec::new();
                grid.for_each_within(p, *r2, |i, d| nb.push((i, d)));
                if let Some(k) = *k
                    && nb.len() > k
                {
                    nb.select_nth_unstable_by(k - 1, |a, b| a.1.total_cmp(&b.1));
                    nb.truncate(k);
                }
                nb
            }
        };
        from_neighbours(&nb, surface, p, viewpoint)
    };
    let res: Vec<(Point, f32)> = if parallel { points.par_iter().with_min_len(256).map(one).collect() } else { points.iter().map(one).collect() };
    Ok(res.into_iter().unzip())
}

/// The normal of `p` from its neighbours (indices into `surface`); NaN for fewer than 3.
fn from_neighbours(nb: &[(u32, f32)], surface: &[Point], p: &Point, viewpoint: [f32; 3]) -> (Point, f32) {
    if nb.len() < 3 {
        return ([f32::NAN; 3], f32::NAN);
    }
    let (_, cov, _) = mean_and_covariance(nb.iter().map(|&(i, _)| surface[i as usize]));
    normal_from_covariance(&cov, p, viewpoint)
}

/// How [`estimate_normals`] finds a neighbourhood.
enum Search {
    /// Within the radius (squared, m²), the k nearest of them when given.
    Radius(Grid, f32, Option<usize>),
    /// The k nearest.
    Knn(KdTree, usize),
}

/// Radius normals of a cloud over itself, cell by cell: the candidates of all points of one
/// cell (edge r/2, the 5x5x5 cells around it) are gathered once into flat arrays and every
/// point of the cell scans them with branch-free, lane-parallel float32 sums of the moments
/// (shifted by the query point, like PCL's float32 covariance); the eigen-problems are solved
/// [`EIGEN_LANES`] at a time.
///
/// The cells form a dense grid over the cloud's bounds with the points sorted by cell, x
/// fastest, so the five cells of a row are one contiguous run: a cell's candidates are 25
/// copies of runs, without hashing. Clouds too wide for a dense grid use the hash grid.
fn radius_normals_self(points: &[Point], r: f64, viewpoint: [f32; 3], parallel: bool) -> (Vec<Point>, Vec<f32>) {
    // a hair over r/2 so that float32 rounding of a cell index never hides a neighbour
    let h = (r / 2.0 * (1.0 + 1e-5)) as f32;
    let Some(grid) = DenseGrid::new(points, h) else {
        return radius_normals_hashed(points, r, viewpoint, parallel);
    };
    let r2 = (r * r) as f32;
    // the normals of a run of occupied cells, in sorted-point order
    let solve = |cells: &[(usize, usize, usize)]| -> Vec<(Point, f32)> {
        let mut cand = Candidates::with_capacity(512);
        let mut out = NormalBatch::new(viewpoint, cells.last().map_or(0, |c| c.2) - cells.first().map_or(0, |c| c.1));
        for &(cell, a, b) in cells {
            cand.clear();
            grid.for_each_run_near(cell, 2, |s, e| cand.extend(&grid.xs[s..e], &grid.ys[s..e], &grid.zs[s..e]));
            cand.pad();
            for t in a..b {
                let p = [grid.xs[t], grid.ys[t], grid.zs[t]];
                out.push(cand.moments(&p, r2), p);
            }
        }
        out.finish()
    };
    let cells = grid.occupied();
    let sorted: Vec<(Point, f32)> = if parallel { cells.par_chunks(64).map(solve).collect::<Vec<_>>().concat() } else { solve(&cells) };
    scatter_normals(points.len(), grid.order.iter().copied().zip(sorted))
}

/// [`radius_normals_self`] on the hash grid (for clouds too wide for a dense one).
fn radius_normals_hashed(points: &[Point], r: f64, viewpoint: [f32; 3], parallel: bool) -> (Vec<Point>, Vec<f32>) {
    let grid = Grid::new(points, (r / 2.0) as f32);
    let r2 = (r * r) as f32;
    let sorted = grid.sorted_points();
    let order = grid.sorted_index();
    let cells = grid.cells();
    let solve = |cells: &[(usize, usize)]| -> Vec<(Point, f32)> {
        let mut cand = Candidates::with_capacity(512);
        let mut out = NormalBatch::new(viewpoint, cells.last().map_or(0, |c| c.1) - cells.first().map_or(0, |c| c.0));
        for &(a, b) in cells {
            cand.clear();
            grid.for_each_cell_near(&sorted[a], 2, |s, e| {
                for q in &sorted[s..e] {
                    cand.push(q);
                }
            });
            cand.pad();
            for p in &sorted[a..b] {
                out.push(cand.moments(p, r2), *p);
            }
        }
        out.finish()
    };
    let res: Vec<(Point, f32)> = if parallel { cells.par_chunks(64).map(solve).collect::<Vec<_>>().concat() } else { solve(&cells) };
    scatter_normals(points.len(), order.iter().copied().zip(res))
}

/// Normals and curvature in input order from `(input index, (normal, curvature))` pairs.
fn scatter_normals(n: usize, res: impl Iterator<Item = (u32, (Point, f32))>) -> (Vec<Point>, Vec<f32>) {
    let mut normals = vec![[f32::NAN; 3]; n];
    let mut curvature = vec![f32::NAN; n];
    for (i, (nr, c)) in res {
        normals[i as usize] = nr;
        curvature[i as usize] = c;
    }
    (normals, curvature)
}

/// Lanes of the moment sums.
const LANES: usize = 16;

/// Candidate neighbours of one cell's points in structure-of-arrays form, padded to [`LANES`]
/// with far-away points.
struct Candidates {
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
}

impl Candidates {
    fn with_capacity(n: usize) -> Self {
        Self { xs: Vec::with_capacity(n), ys: Vec::with_capacity(n), zs: Vec::with_capacity(n) }
    }

    fn clear(&mut self) {
        self.xs.clear();
        self.ys.clear();
        self.zs.clear();
    }

    fn push(&mut self, p: &Point) {
        self.xs.push(p[0]);
        self.ys.push(p[1]);
        self.zs.push(p[2]);
    }

    fn extend(&mut self, xs: &[f32], ys: &[f32], zs: &[f32]) {
        self.xs.extend_from_slice(xs);
        self.ys.extend_from_slice(ys);
        self.zs.extend_from_slice(zs);
    }

    fn pad(&mut self) {
        while !self.xs.len().is_multiple_of(LANES) {
            self.push(&[1e18; 3]);
        }
    }

    /// Count, sums of x, y, z and of xx, xy, xz, yy, yz, zz of the candidates closer than
    /// `sqrt(r2)` to `p`, shifted by `p`.
    fn moments(&self, p: &Point, r2: f32) -> [f64; 10] {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked above)
            return unsafe { self.moments_avx512(p, r2) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has AVX2 and FMA (checked above)
            return unsafe { self.moments_avx2(p, r2) };
        }
        self.moments_lanes(p, r2)
    }

    /// [`Candidates::moments`] in plain code over [`LANES`] lanes (the compiler vectorises it).
    fn moments_lanes(&self, p: &Point, r2: f32) -> [f64; 10] {
        // LANES independent lanes over exact chunks: no bounds checks, vectorises to SIMD
        let mut acc = [[0.0f32; LANES]; 10];
        for ((cx, cy), cz) in self.xs.chunks_exact(LANES).zip(self.ys.chunks_exact(LANES)).zip(self.zs.chunks_exact(LANES)) {
            for l in 0..LANES {
                let dx = cx[l] - p[0];
                let dy = cy[l] - p[1];
                let dz = cz[l] - p[2];
                let d2 = dx * dx + dy * dy + dz * dz;
                let w = if d2 < r2 { 1.0f32 } else { 0.0 };
                let (wx, wy, wz) = (w * dx, w * dy, w * dz);
                acc[0][l] += w;
                acc[1][l] += wx;
                acc[2][l] += wy;
                acc[3][l] += wz;
                acc[4][l] += wx * dx;
                acc[5][l] += wx * dy;
                acc[6][l] += wx * dz;
                acc[7][l] += wy * dy;
                acc[8][l] += wy * dz;
                acc[9][l] += wz * dz;
            }
        }
        fold_lanes(&mut acc)
    }

    /// [`Candidates::moments`] with AVX2 + FMA: the ten sums stay in registers (the compiler
    /// spills the plain version's to the stack), the ball test masks the offsets, the
    /// products are fused. The squared distance is rounded as FLANN's `(dx² + dy²) + dz²`, so
    /// the same candidates are inside.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn moments_avx2(&self, p: &Point, r2: f32) -> [f64; 10] {
        use std::arch::x86_64::{__m256, _CMP_LT_OQ, _mm256_add_ps, _mm256_and_ps, _mm256_cmp_ps, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_mul_ps, _mm256_set1_ps, _mm256_setzero_ps, _mm256_storeu_ps, _mm256_sub_ps};
        const W: usize = 8;
        let (px, py, pz) = (_mm256_set1_ps(p[0]), _mm256_set1_ps(p[1]), _mm256_set1_ps(p[2]));
        let (r2v, one) = (_mm256_set1_ps(r2), _mm256_set1_ps(1.0));
        let mut a: [__m256; 10] = [_mm256_setzero_ps(); 10];
        for ((cx, cy), cz) in self.xs.chunks_exact(W).zip(self.ys.chunks_exact(W)).zip(self.zs.chunks_exact(W)) {
            // SAFETY: each chunk holds exactly W floats
            let (dx, dy, dz) = unsafe { (_mm256_sub_ps(_mm256_loadu_ps(cx.as_ptr()), px), _mm256_sub_ps(_mm256_loadu_ps(cy.as_ptr()), py), _mm256_sub_ps(_mm256_loadu_ps(cz.as_ptr()), pz)) };
            let d2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)), _mm256_mul_ps(dz, dz));
            let inside = _mm256_cmp_ps::<_CMP_LT_OQ>(d2, r2v);
            let (mx, my, mz) = (_mm256_and_ps(dx, inside), _mm256_and_ps(dy, inside), _mm256_and_ps(dz, inside));
            a[0] = _mm256_add_ps(a[0], _mm256_and_ps(one, inside));
            a[1] = _mm256_add_ps(a[1], mx);
            a[2] = _mm256_add_ps(a[2], my);
            a[3] = _mm256_add_ps(a[3], mz);
            a[4] = _mm256_fmadd_ps(mx, dx, a[4]);
            a[5] = _mm256_fmadd_ps(mx, dy, a[5]);
            a[6] = _mm256_fmadd_ps(mx, dz, a[6]);
            a[7] = _mm256_fmadd_ps(my, dy, a[7]);
            a[8] = _mm256_fmadd_ps(my, dz, a[8]);
            a[9] = _mm256_fmadd_ps(mz, dz, a[9]);
        }
        let mut acc = [[0.0f32; W]; 10];
        for (v, out) in a.iter().zip(&mut acc) {
            // SAFETY: out holds W floats
            unsafe { _mm256_storeu_ps(out.as_mut_ptr(), *v) };
        }
        fold_lanes(&mut acc)
    }
}

impl Candidates {
    /// [`Candidates::moments`] with AVX-512: 16 candidates per step, the ball test as a mask
    /// that gates the adds and fused products (no masking arithmetic), the squared distance
    /// rounded as FLANN's `(dx² + dy²) + dz²`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn moments_avx512(&self, p: &Point, r2: f32) -> [f64; 10] {
        use std::arch::x86_64::{__m512, _CMP_LT_OQ, _mm512_add_ps, _mm512_cmp_ps_mask, _mm512_loadu_ps, _mm512_mask_add_ps, _mm512_mask3_fmadd_ps, _mm512_mul_ps, _mm512_reduce_add_ps, _mm512_set1_ps, _mm512_setzero_ps, _mm512_sub_ps};
        let (px, py, pz) = (_mm512_set1_ps(p[0]), _mm512_set1_ps(p[1]), _mm512_set1_ps(p[2]));
        let (r2v, one) = (_mm512_set1_ps(r2), _mm512_set1_ps(1.0));
        let mut a: [__m512; 10] = [_mm512_setzero_ps(); 10];
        for ((cx, cy), cz) in self.xs.chunks_exact(LANES).zip(self.ys.chunks_exact(LANES)).zip(self.zs.chunks_exact(LANES)) {
            // SAFETY: each chunk holds exactly LANES = 16 floats
            let (dx, dy, dz) = unsafe { (_mm512_sub_ps(_mm512_loadu_ps(cx.as_ptr()), px), _mm512_sub_ps(_mm512_loadu_ps(cy.as_ptr()), py), _mm512_sub_ps(_mm512_loadu_ps(cz.as_ptr()), pz)) };
            let d2 = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)), _mm512_mul_ps(dz, dz));
            let k = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(d2, r2v);
            a[0] = _mm512_mask_add_ps(a[0], k, a[0], one);
            a[1] = _mm512_mask_add_ps(a[1], k, a[1], dx);
            a[2] = _mm512_mask_add_ps(a[2], k, a[2], dy);
            a[3] = _mm512_mask_add_ps(a[3], k, a[3], dz);
            a[4] = _mm512_mask3_fmadd_ps(dx, dx, a[4], k);
            a[5] = _mm512_mask3_fmadd_ps(dx, dy, a[5], k);
            a[6] = _mm512_mask3_fmadd_ps(dx, dz, a[6], k);
            a[7] = _mm512_mask3_fmadd_ps(dy, dy, a[7], k);
            a[8] = _mm512_mask3_fmadd_ps(dy, dz, a[8], k);
            a[9] = _mm512_mask3_fmadd_ps(dz, dz, a[9], k);
        }
        // reduced in registers (a store and narrower reloads would stall store forwarding)
        a.map(|v| f64::from(_mm512_reduce_add_ps(v)))
    }
}

/// Sums the lanes of each accumulator pairwise in float32, the totals as f64.
fn fold_lanes<const N: usize>(acc: &mut [[f32; N]; 10]) -> [f64; 10] {
    let mut w = N / 2;
    while w > 0 {
        for a in acc.iter_mut() {
            for l in 0..w {
                a[l] += a[l + w];
            }
        }
        w /= 2;
    }
    std::array::from_fn(|j| f64::from(acc[j][0]))
}

/// Normals from neighbourhood moments, solved [`EIGEN_LANES`] at a time, in push order.
struct NormalBatch {
    viewpoint: [f32; 3],
    /// Pending covariances `[xx, xy, xz, yy, yz, zz]` and their points; NaN rows stand for
    /// neighbourhoods of fewer than 3 points.
    covs: [[f64; 6]; EIGEN_LANES],
    at: [Point; EIGEN_LANES],
    pending: usize,
    out: Vec<(Point, f32)>,
}

impl NormalBatch {
    fn new(viewpoint: [f32; 3], capacity: usize) -> Self {
        Self { viewpoint, covs: [[0.0; 6]; EIGEN_LANES], at: [[0.0; 3]; EIGEN_LANES], pending: 0, out: Vec::with_capacity(capacity) }
    }

    /// Queues the normal of `p` from its neighbourhood's [`Candidates::moments`].
    fn push(&mut self, sum: [f64; 10], p: Point) {
        let n = sum[0];
        self.covs[self.pending] = if n < 3.0 {
            [f64::NAN; 6]
        } else {
            let (_, c) = covariance_from_moments(n, [sum[1], sum[2], sum[3]], [sum[4], sum[5], sum[6], sum[7], sum[8], sum[9]]);
            [c[0][0], c[0][1], c[0][2], c[1][1], c[1][2], c[2][2]]
        };
        self.at[self.pending] = p;
        self.pending += 1;
        if self.pending == EIGEN_LANES {
            self.flush();
        }
    }

    fn flush(&mut self) {
        let pairs = smallest_eigenpairs(&self.covs);
        for l in 0..self.pending {
            let c = &self.covs[l];
            self.out.push(if c[0].is_nan() { ([f32::NAN; 3], f32::NAN) } else { oriented(pairs[l], c[0] + c[3] + c[5], &self.at[l], self.viewpoint) });
        }
        self.pending = 0;
    }

    /// The normals and curvatures of every pushed point.
    fn finish(mut self) -> Vec<(Point, f32)> {
        if self.pending > 0 {
            // idle lanes get a harmless matrix
            for l in self.pending..EIGEN_LANES {
                self.covs[l] = [1.0, 0.0, 0.0, 1.0, 0.0, 1.0];
            }
            self.flush();
        }
        self.out
    }
}

/// The normal from the smallest eigenpair `(λ0, v)` of a covariance with trace `trace`, flipped
/// towards `viewpoint`, and the curvature `λ0 / trace`.
fn oriented((l0, n): (f64, [f64; 3]), trace: f64, p: &Point, viewpoint: [f32; 3]) -> (Point, f32) {
    // the eigenvalues sum to the trace
    let curv = if trace != 0.0 { (l0 / trace).abs() } else { 0.0 };
    let v = [f64::from(viewpoint[0] - p[0]), f64::from(viewpoint[1] - p[1]), f64::from(viewpoint[2] - p[2])];
    let s = if v[0] * n[0] + v[1] * n[1] + v[2] * n[2] < 0.0 { -1.0 } else { 1.0 };
    ([(s * n[0]) as f32, (s * n[1]) as f32, (s * n[2]) as f32], curv as f32)
}

/// Normal (smallest eigenvector, flipped towards `viewpoint`) and curvature of a covariance.
#[must_use]
pub fn normal_from_covariance(cov: &[[f64; 3]; 3], p: &Point, viewpoint: [f32; 3]) -> (Point, f32) {
    let l0 = sym_smallest_eigenvalue(cov);
    oriented((l0, sym_eigenvector(cov, l0)), cov[0][0] + cov[1][1] + cov[2][2], p, viewpoint)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simd_moments_equal_the_plain_lanes() {
        let mut s = 11u64;
        let mut rnd = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; (s % 100_000) as f32 / 100_000.0 };
        let mut c = Candidates::with_capacity(300);
        for _ in 0..300 {
            c.push(&[0.5 + 0.06 * rnd(), 0.2 + 0.06 * rnd(), 1.0 + 0.01 * rnd()]);
        }
        c.pad();
        for _ in 0..50 {
            let p = [0.5 + 0.06 * rnd(), 0.2 + 0.06 * rnd(), 1.0 + 0.01 * rnd()];
            let plain = c.moments_lanes(&p, 0.03 * 0.03);
            let mut paths = vec![c.moments(&p, 0.03 * 0.03)];
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU has AVX2 and FMA (checked above)
                paths.push(unsafe { c.moments_avx2(&p, 0.03 * 0.03) });
            }
            for fast in paths {
                // the same neighbours; sums equal up to float32 rounding
                assert_eq!(fast[0], plain[0]);
                for j in 1..10 {
                    assert!((fast[j] - plain[j]).abs() <= 1e-5 * plain[j].abs().max(1e-4), "{j}: {} vs {}", fast[j], plain[j]);
                }
            }
        }
    }

    #[test]
    fn plane_normals_face_viewpoint() {
        let pts: Vec<Point> = (0..400).map(|i| [(i % 20) as f32 * 0.005, (i / 20) as f32 * 0.005, 1.0]).collect();
        for nb in [Neighbourhood::Radius(0.02), Neighbourhood::Knn(10), Neighbourhood::Hybrid(0.02, 10)] {
            let (n, c) = estimate_normals(&pts, &pts, nb, [0.0; 3], true).unwrap();
            for (v, cv) in n.iter().zip(&c) {
                assert!((v[2] + 1.0).abs() < 1e-5, "{v:?}");
                assert!(cv.abs() < 1e-5);
            }
        }
        let (n, _) = estimate_normals(&pts[..2], &pts[..2], Neighbourhood::Radius(0.02), [0.0; 3], false).unwrap();
        assert!(n[0][0].is_nan());
        assert!(estimate_normals(&pts, &pts, Neighbourhood::Radius(-1.0), [0.0; 3], false).is_err());
    }
}
