//! A dense grid of cubic cells over a cloud's bounds, the points sorted by cell (x fastest) in
//! structure-of-arrays form: the cells of one row along x are one contiguous run of points, so
//! neighbourhoods are a few slices, found without hashing. Used for radius normals (the 25 rows
//! around a cell) and for ICP's exact nearest neighbour near a known candidate.

use crate::Point;

/// Largest grid, in cells (64 MiB of `u32` starts).
const MAX_DENSE_CELLS: usize = 1 << 24;

/// The finite points of a cloud sorted into a dense grid of cubic cells (x fastest), in
/// structure-of-arrays form; `start[c]..start[c + 1]` are the points of cell `c`.
#[derive(Debug, Clone)]
pub struct DenseGrid {
    /// Sorted points' x, y, z, metres.
    pub xs: Vec<f32>,
    pub ys: Vec<f32>,
    pub zs: Vec<f32>,
    /// Input index of each sorted point.
    pub order: Vec<u32>,
    start: Vec<u32>,
    /// The occupied cells, ascending.
    filled: Vec<u32>,
    dims: [usize; 3],
    lo: [f32; 3],
    inv: f32,
}

impl DenseGrid {
    /// `None` when the cloud has no finite point or needs more than [`MAX_DENSE_CELLS`] cells or
    /// 64 per point.
    #[must_use]
    pub fn new(points: &[Point], cell: f32) -> Option<Self> {
        let (lo, hi) = crate::math::bounds(points);
        if !(0..3).all(|d| lo[d] <= hi[d]) {
            return None;
        }
        let inv = 1.0 / cell;
        let dims: [usize; 3] = std::array::from_fn(|d| (((hi[d] - lo[d]) * inv).floor() as usize).saturating_add(1));
        // bounded absolutely and by the cloud's size (a few far points must not size the grid)
        let budget = MAX_DENSE_CELLS.min(points.len().saturating_mul(64).max(1 << 16));
        if dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).is_none_or(|c| c > budget) {
            return None;
        }
        let index = |p: &Point| -> usize {
            let c: [usize; 3] = std::array::from_fn(|d| (((p[d] - lo[d]) * inv) as usize).min(dims[d] - 1));
            c[0] + dims[0] * (c[1] + dims[1] * c[2])
        };
        let cells = dims[0] * dims[1] * dims[2];
        let mut start = vec![0u32; cells + 1];
        let keys: Vec<u32> = points.iter().map(|p| if crate::is_finite(p) { index(p) as u32 } else { u32::MAX }).collect();
        for &k in &keys {
            if k != u32::MAX {
                start[k as usize + 1] += 1;
            }
        }
        let mut filled = Vec::new();
        for c in 0..cells {
            if start[c + 1] > 0 {
                filled.push(c as u32);
            }
            start[c + 1] += start[c];
        }
        let n = start[cells] as usize;
        let mut next = start.clone();
        let (mut xs, mut ys, mut zs, mut order) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0u32; n]);
        for (i, (&k, p)) in keys.iter().zip(points).enumerate() {
            if k != u32::MAX {
                let at = next[k as usize] as usize;
                next[k as usize] += 1;
                (xs[at], ys[at], zs[at], order[at]) = (p[0], p[1], p[2], i as u32);
            }
        }
        Some(Self { xs, ys, zs, order, start, filled, dims, lo, inv })
    }

    /// `(cell, first, end)` of every occupied cell, in cell order.
    #[must_use]
    pub fn occupied(&self) -> Vec<(usize, usize, usize)> {
        self.filled.iter().map(|&c| (c as usize, self.start[c as usize] as usize, self.start[c as usize + 1] as usize)).collect()
    }

    /// Calls `f(first, end)` for each row of cells (along x) within `reach` cells (Chebyshev)
    /// of `cell`, each row one contiguous run of sorted points.
    pub fn for_each_run_near(&self, cell: usize, reach: usize, mut f: impl FnMut(usize, usize)) {
        let [dx, dy, dz] = self.dims;
        let (i, j, k) = (cell % dx, (cell / dx) % dy, cell / (dx * dy));
        let (i0, i1) = (i.saturating_sub(reach), (i + reach).min(dx - 1));
        for kk in k.saturating_sub(reach)..=(k + reach).min(dz - 1) {
            for jj in j.saturating_sub(reach)..=(j + reach).min(dy - 1) {
                let row = dx * (jj + dy * kk);
                let (s, e) = (self.start[row + i0] as usize, self.start[row + i1 + 1] as usize);
                if s < e {
                    f(s, e);
                }
            }
        }
    }

    /// The nearest point to `q` strictly closer than `best` (`(index, squared distance)`, e.g.
    /// a known near point), exact, and a lower bound on the squared distance from `q` of every
    /// other point (the second nearest among the scanned cells, or the edge of the scanned
    /// block); `None` when the ball of that radius spans more than `max_cells` cells along some
    /// axis (then a tree search is the better tool).
    #[must_use]
    pub fn nearest_within(&self, q: &Point, best: (u32, f32), max_cells: usize) -> Option<((u32, f32), f32)> {
        let r = best.1.sqrt() * (1.0 + 1e-5);
        let mut range = [(0usize, 0usize); 3];
        // distance from q to the nearest face of the scanned block that has points beyond it
        let mut margin = f32::INFINITY;
        let h = 1.0 / self.inv;
        for d in 0..3 {
            let a = ((q[d] - r - self.lo[d]) * self.inv).floor().max(0.0);
            let b = ((q[d] + r - self.lo[d]) * self.inv).floor();
            if !(a.is_finite() && b.is_finite()) {
                return None;
            }
            let (a, b) = (a as usize, (b.max(0.0) as usize).min(self.dims[d] - 1));
            if a > b {
                return Some((best, 0.0)); // the ball misses the grid: no point is closer
            }
            if b - a + 1 > max_cells {
                return None;
            }
            if a > 0 {
                margin = margin.min(q[d] - (self.lo[d] + a as f32 * h));
            }
            if b + 1 < self.dims[d] {
                margin = margin.min(self.lo[d] + (b + 1) as f32 * h - q[d]);
            }
            range[d] = (a, b);
        }
        let mut best = best;
        let mut second = f32::INFINITY;
        let [dx, dy, _] = self.dims;
        for k in range[2].0..=range[2].1 {
            for j in range[1].0..=range[1].1 {
                let row = dx * (j + dy * k);
                for t in self.start[row + range[0].0] as usize..self.start[row + range[0].1 + 1] as usize {
                    let (ex, ey, ez) = (self.xs[t] - q[0], self.ys[t] - q[1], self.zs[t] - q[2]);
                    let d2 = ex * ex + ey * ey + ez * ez;
                    if d2 < best.1 {
                        second = second.min(best.1);
                        best = (self.order[t], d2);
                    } else if self.order[t] != best.0 {
                        second = second.min(d2);
                    }
                }
            }
        }
        // a point may sit an ulp outside its cell: the block's edge counts a micrometre closer
        let edge = (margin - 1e-6).max(0.0);
        Some((best, second.min(edge * edge)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::dist2;

    #[test]
    fn nearest_within_is_exact() {
        let mut s = 5u64;
        let mut rnd = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; (s % 10000) as f32 / 10000.0 };
        let pts: Vec<Point> = (0..3000).map(|_| [rnd() * 0.3, rnd() * 0.2, rnd() * 0.02]).collect();
        let g = DenseGrid::new(&pts, 0.01).unwrap();
        let (mut answered, mut informative) = (0, 0);
        for i in 0..300 {
            let q = [rnd() * 0.32 - 0.01, rnd() * 0.22 - 0.01, rnd() * 0.04 - 0.01];
            let want = pts.iter().map(|p| dist2(p, &q)).fold(f32::MAX, f32::min);
            // start from some point: the answer is the nearest, or None when the ball is wide
            let h = (i * 7) % pts.len();
            if let Some(((j, d), other)) = g.nearest_within(&q, (h as u32, dist2(&pts[h], &q)), 3) {
                assert_eq!(d, want);
                assert_eq!(dist2(&pts[j as usize], &q), d);
                // the bound holds for every other point
                let second = (0..pts.len()).filter(|&k| k != j as usize).map(|k| dist2(&pts[k], &q)).fold(f32::MAX, f32::min);
                assert!(other <= second, "bound {other} > second {second}");
                informative += usize::from(other > d);
                answered += 1;
            }
            // from the nearest point itself (slightly inflated), always answerable nearby
            let near = (0..pts.len()).find(|&k| dist2(&pts[k], &q) == want).unwrap();
            let ((_, d), _) = g.nearest_within(&q, (near as u32, want * 1.0001 + 1e-9), 3).unwrap_or(((0, want), 0.0));
            assert_eq!(d, want);
        }
        assert!(answered > 0);
        // the bound usually leaves the nearest point some room (what ICP's reuse needs)
        assert!(informative * 2 > answered, "{informative} of {answered}");
        assert!(DenseGrid::new(&[], 0.01).is_none());
    }
}
