//! Surface normals by PCA of a neighbourhood (PCL `NormalEstimation`).
//!
//! For each point: the neighbours within `radius` (FLANN semantics, the point itself included)
//! or its `k` nearest; the normal is the covariance's smallest eigenvector, flipped towards the
//! viewpoint (`(v - p)·n >= 0`), curvature `λ0 / (λ0 + λ1 + λ2)`. Fewer than 3 neighbours gives
//! a NaN normal and curvature (as PCL). Runs on rayon threads when `parallel` is set.

use rayon::prelude::*;

use crate::dense_grid::DenseGrid;
use crate::grid::Grid;
use crate::math::{covariance_from_moments, mean_and_covariance, sym_eigenvector, sym_smallest_eigenvalue};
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
            (None, Some(k))
        }
        Neighbourhood::Hybrid(r, k) => {
            check_positive("radius", r)?;
            if k < 3 {
                return Err(Error::InvalidParameter(format!("k must be >= 3, got {k}")));
            }
            (Some(r), Some(k))
        }
    };
    let cell = match (radius, k) {
        (Some(r), _) => r as f32,
        (None, _) => {
            // a cell size from the data density: about k points per 27 cells
            let n = surface.len().max(1) as f32;
            let (lo, hi) = bounds(surface);
            let vol = ((hi[0] - lo[0]).max(1e-3) * (hi[1] - lo[1]).max(1e-3) * (hi[2] - lo[2]).max(1e-3)).max(1e-9);
            (vol * k.unwrap_or(10) as f32 / n).cbrt().clamp(1e-4, 10.0)
        }
    };
    if let (Some(r), None) = (radius, k) {
        if std::ptr::eq(points, surface) {
            return Ok(radius_normals_self(points, r, viewpoint, parallel));
        }
    }
    let grid = Grid::new(surface, cell);
    let r2 = radius.map(|r| (r * r) as f32);
    let one = |p: &Point| -> (Point, f32) {
        if !crate::is_finite(p) {
            return ([f32::NAN; 3], f32::NAN);
        }
        let mut nb: Vec<(u32, f32)> = Vec::new();
        match (r2, k) {
            (Some(r2), None) => grid.for_each_within(p, r2, |i, d| nb.push((i, d))),
            (None, Some(k)) => nb = grid.knn(p, k),
            (Some(r2), Some(k)) => {
                grid.for_each_within(p, r2, |i, d| nb.push((i, d)));
                if nb.len() > k {
                    nb.select_nth_unstable_by(k - 1, |a, b| a.1.total_cmp(&b.1));
                    nb.truncate(k);
                }
            }
            (None, None) => {}
        }
        if nb.len() < 3 {
            return ([f32::NAN; 3], f32::NAN);
        }
        let (_, cov, _) = mean_and_covariance(nb.iter().map(|&(i, _)| surface[i as usize]));
        normal_from_covariance(&cov, p, viewpoint)
    };
    let res: Vec<(Point, f32)> = if parallel { points.par_iter().with_min_len(256).map(one).collect() } else { points.iter().map(one).collect() };
    Ok(res.into_iter().unzip())
}

/// Radius normals of a cloud over itself, cell by cell: the candidates of all points of one
/// cell (edge r/2, the 5x5x5 cells around it) are gathered once into flat arrays and every
/// point of the cell scans them with branch-free, lane-parallel float32 sums of the moments
/// (shifted by the query point, like PCL's float32 covariance).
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
    let per_cell = |&(cell, a, b): &(usize, usize, usize)| -> Vec<(u32, Point, f32)> {
        let mut cand = Candidates::with_capacity(512);
        grid.for_each_run_near(cell, 2, |s, e| cand.extend(&grid.xs[s..e], &grid.ys[s..e], &grid.zs[s..e]));
        cand.pad();
        (a..b)
            .map(|t| {
                let p = [grid.xs[t], grid.ys[t], grid.zs[t]];
                let (n, c) = cand.normal(&p, r2, viewpoint);
                (grid.order[t], n, c)
            })
            .collect()
    };
    let cells = grid.occupied();
    let res: Vec<Vec<(u32, Point, f32)>> = if parallel { cells.par_iter().map(per_cell).collect() } else { cells.iter().map(per_cell).collect() };
    scatter_normals(points.len(), res)
}

/// [`radius_normals_self`] on the hash grid (for clouds too wide for a dense one).
fn radius_normals_hashed(points: &[Point], r: f64, viewpoint: [f32; 3], parallel: bool) -> (Vec<Point>, Vec<f32>) {
    let grid = Grid::new(points, (r / 2.0) as f32);
    let r2 = (r * r) as f32;
    let sorted = grid.sorted_points();
    let order = grid.sorted_index();
    let cells = grid.cells();
    let per_cell = |&(a, b): &(usize, usize)| -> Vec<(u32, Point, f32)> {
        let mut cand = Candidates::with_capacity(512);
        grid.for_each_cell_near(&sorted[a], 2, |s, e| {
            for q in &sorted[s..e] {
                cand.push(q);
            }
        });
        cand.pad();
        (a..b)
            .map(|t| {
                let (n, c) = cand.normal(&sorted[t], r2, viewpoint);
                (order[t], n, c)
            })
            .collect()
    };
    let res: Vec<Vec<(u32, Point, f32)>> = if parallel { cells.par_iter().map(per_cell).collect() } else { cells.iter().map(per_cell).collect() };
    scatter_normals(points.len(), res)
}

fn scatter_normals(n: usize, res: Vec<Vec<(u32, Point, f32)>>) -> (Vec<Point>, Vec<f32>) {
    let mut normals = vec![[f32::NAN; 3]; n];
    let mut curvature = vec![f32::NAN; n];
    for (i, nr, c) in res.into_iter().flatten() {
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

    /// Normal and curvature of `p` from the candidates closer than `sqrt(r2)` (NaN for fewer
    /// than 3).
    fn normal(&self, p: &Point, r2: f32, viewpoint: [f32; 3]) -> (Point, f32) {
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
        // lanes folded pairwise in float32 (vectorised), the total in f64
        let mut w = LANES / 2;
        while w > 0 {
            for a in &mut acc {
                for l in 0..w {
                    a[l] += a[l + w];
                }
            }
            w /= 2;
        }
        let sum: [f64; 10] = std::array::from_fn(|j| f64::from(acc[j][0]));
        let n = sum[0];
        if n < 3.0 {
            return ([f32::NAN; 3], f32::NAN);
        }
        let (_, cov) = covariance_from_moments(n, [sum[1], sum[2], sum[3]], [sum[4], sum[5], sum[6], sum[7], sum[8], sum[9]]);
        normal_from_covariance(&cov, p, viewpoint)
    }
}

/// Normal (smallest eigenvector, flipped towards `viewpoint`) and curvature of a covariance.
#[must_use]
pub fn normal_from_covariance(cov: &[[f64; 3]; 3], p: &Point, viewpoint: [f32; 3]) -> (Point, f32) {
    let l0 = sym_smallest_eigenvalue(cov);
    let n = sym_eigenvector(cov, l0);
    // the eigenvalues sum to the trace
    let sum = cov[0][0] + cov[1][1] + cov[2][2];
    let curv = if sum != 0.0 { (l0 / sum).abs() } else { 0.0 };
    let v = [f64::from(viewpoint[0] - p[0]), f64::from(viewpoint[1] - p[1]), f64::from(viewpoint[2] - p[2])];
    let s = if v[0] * n[0] + v[1] * n[1] + v[2] * n[2] < 0.0 { -1.0 } else { 1.0 };
    ([(s * n[0]) as f32, (s * n[1]) as f32, (s * n[2]) as f32], curv as f32)
}

pub(crate) fn bounds(points: &[Point]) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points.iter().filter(|p| crate::is_finite(p)) {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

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
