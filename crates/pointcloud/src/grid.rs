//! Spatial hash grid for exact fixed-radius and k-nearest-neighbour queries.
//!
//! The search structure of the fixed-radius stages (clustering, radius normals on sparse
//! clouds, the convexity split, recognition's coverage check); nearest-neighbour queries use
//! the kd-tree of [`crate::kdtree`], and dense clouds the [`crate::dense_grid`]. Cells of edge
//! `cell` metres are hashed into an open-addressing table, points sorted by cell so each cell is
//! a contiguous slice. For a radius `r <= cell` a query visits the 27 cells around the query. Radius semantics follow
//! FLANN (used by PCL): a neighbour has float32 squared distance `((dx² + dy²) + dz²) < r²`.

use crate::Point;

const EMPTY: u64 = u64::MAX;

/// A hash grid over a point slice (indices refer to that slice).
#[derive(Debug, Clone)]
pub struct Grid {
    cell: f32,
    inv: f32,
    keys: Vec<u64>,
    starts: Vec<u32>,
    order: Vec<u32>,
    sorted: Vec<Point>,
    cell_start: Vec<u32>,
    mask: usize,
    lo: [i32; 3],
    hi: [i32; 3],
}

#[inline]
fn pack(i: i32, j: i32, k: i32) -> u64 {
    let o = 1i64 << 20;
    (((i as i64 + o) as u64 & 0x1f_ffff) << 42) | (((j as i64 + o) as u64 & 0x1f_ffff) << 21) | ((k as i64 + o) as u64 & 0x1f_ffff)
}

#[inline]
fn hash(key: u64) -> usize {
    (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 20) as usize
}

/// Float32 squared distance in FLANN's summation order.
#[inline]
#[must_use]
pub fn dist2(a: &Point, b: &Point) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

impl Grid {
    /// Builds the grid over the finite points of `points` (non-finite points are left out).
    #[must_use]
    pub fn new(points: &[Point], cell: f32) -> Self {
        let inv = 1.0 / cell;
        let mut entries: Vec<(u64, u32)> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| crate::is_finite(p))
            .map(|(i, p)| (Self::key_of(inv, p), i as u32))
            .collect();
        entries.sort_unstable();
        let mut keys = Vec::new();
        let mut starts = Vec::new();
        for (n, (k, _)) in entries.iter().enumerate() {
            if keys.last() != Some(k) {
                keys.push(*k);
                starts.push(n as u32);
            }
        }
        starts.push(entries.len() as u32);
        let cap = (keys.len() * 2).next_power_of_two().max(16);
        let mut table_keys = vec![EMPTY; cap];
        let mut cell_start = vec![0u32; cap];
        let mask = cap - 1;
        for (c, &k) in keys.iter().enumerate() {
            let mut h = hash(k) & mask;
            while table_keys[h] != EMPTY {
                h = (h + 1) & mask;
            }
            table_keys[h] = k;
            cell_start[h] = c as u32;
        }
        let order: Vec<u32> = entries.iter().map(|e| e.1).collect();
        let sorted: Vec<Point> = order.iter().map(|&i| points[i as usize]).collect();
        let mut lo = [i32::MAX; 3];
        let mut hi = [i32::MIN; 3];
        for p in &sorted {
            let c = Self::coord(inv, p);
            for d in 0..3 {
                lo[d] = lo[d].min(c[d]);
                hi[d] = hi[d].max(c[d]);
            }
        }
        Self { cell, inv, keys: table_keys, starts, order, sorted, cell_start, mask, lo, hi }
    }

    #[inline]
    fn coord(inv: f32, p: &Point) -> [i32; 3] {
        [crate::math::floor_i64(p[0] * inv).clamp(-(1 << 30), 1 << 30) as i32, crate::math::floor_i64(p[1] * inv).clamp(-(1 << 30), 1 << 30) as i32, crate::math::floor_i64(p[2] * inv).clamp(-(1 << 30), 1 << 30) as i32]
    }

    #[inline]
    fn key_of(inv: f32, p: &Point) -> u64 {
        let c = Self::coord(inv, p);
        pack(c[0], c[1], c[2])
    }

    /// Range `[a, b)` into the sorted arrays of the cell with `key`.
    #[inline]
    fn cell_range(&self, key: u64) -> Option<(usize, usize)> {
        let mut h = hash(key) & self.mask;
        loop {
            let k = self.keys[h];
            if k == key {
                let c = self.cell_start[h] as usize;
                return Some((self.starts[c] as usize, self.starts[c + 1] as usize));
            }
            if k == EMPTY {
                return None;
            }
            h = (h + 1) & self.mask;
        }
    }

    /// Edge length of a cell, metres.
    #[must_use]
    pub fn cell(&self) -> f32 {
        self.cell
    }

    /// Calls `f(index, squared_distance)` for every point with squared distance `< r2` from `q`
    /// (`r2` must be `<= cell²`).
    #[inline]
    pub fn for_each_within(&self, q: &Point, r2: f32, mut f: impl FnMut(u32, f32)) {
        let c = Self::coord(self.inv, q);
        for di in -1..=1 {
            for dj in -1..=1 {
                for dk in -1..=1 {
                    if let Some((a, b)) = self.cell_range(pack(c[0] + di, c[1] + dj, c[2] + dk)) {
                        for s in a..b {
                            let d = dist2(&self.sorted[s], q);
                            if d < r2 {
                                f(self.order[s], d);
                            }
                        }
                    }
                }
            }
        }
    }

    /// Nearest neighbour of `q` with squared distance `< max_d2` (`max_d2 <= cell²`).
    #[must_use]
    pub fn nearest_within(&self, q: &Point, max_d2: f32) -> Option<(u32, f32)> {
        let mut best: Option<(u32, f32)> = None;
        let mut bd = max_d2;
        self.for_each_within(q, max_d2, |i, d| {
            if d < bd || (d == bd && best.is_some_and(|b| i < b.0)) {
                bd = d;
                best = Some((i, d));
            }
        });
        best
    }

    /// Nearest neighbour of `q` with squared distance `< max_d2`, for any `max_d2` (searches
    /// cell shells outwards and stops as soon as no closer point can exist).
    #[must_use]
    pub fn nearest_bounded(&self, q: &Point, max_d2: f32) -> Option<(u32, f32)> {
        if self.order.is_empty() {
            return None;
        }
        let c = Self::coord(self.inv, q);
        let mut best: Option<(u32, f32)> = None;
        let mut bd = max_d2;
        let smax = (max_d2.sqrt() / self.cell).ceil() as i32 + 1;
        for s in 0..=smax {
            for di in -s..=s {
                for dj in -s..=s {
                    let face = di.abs() == s || dj.abs() == s;
                    let mut dk = -s;
                    while dk <= s {
                        if let Some((a, b)) = self.cell_range(pack(c[0] + di, c[1] + dj, c[2] + dk)) {
                            for t in a..b {
                                let d = dist2(&self.sorted[t], q);
                                if d < bd {
                                    bd = d;
                                    best = Some((self.order[t], d));
                                }
                            }
                        }
                        dk += if face || s == 0 { 1 } else { 2 * s };
                    }
                }
            }
            let reach = s as f32 * self.cell;
            if bd <= reach * reach {
                break;
            }
            let covered = (0..3).all(|d| c[d] - s <= self.lo[d] && c[d] + s >= self.hi[d]);
            if covered {
                break;
            }
        }
        best
    }

    /// The occupied cells: `(first, end)` ranges into [`Grid::sorted_points`] / [`Grid::sorted_index`].
    #[must_use]
    pub fn cells(&self) -> Vec<(usize, usize)> {
        (0..self.starts.len() - 1).map(|c| (self.starts[c] as usize, self.starts[c + 1] as usize)).collect()
    }

    /// Points sorted by cell.
    #[must_use]
    pub fn sorted_points(&self) -> &[Point] {
        &self.sorted
    }

    /// Input index of each sorted point.
    #[must_use]
    pub fn sorted_index(&self) -> &[u32] {
        &self.order
    }

    /// Calls `f(first, end)` for every occupied cell within `reach` cells (Chebyshev) of the
    /// cell containing `q`.
    pub fn for_each_cell_near(&self, q: &Point, reach: i32, mut f: impl FnMut(usize, usize)) {
        let c = Self::coord(self.inv, q);
        for di in -reach..=reach {
            for dj in -reach..=reach {
                for dk in -reach..=reach {
                    if let Some((a, b)) = self.cell_range(pack(c[0] + di, c[1] + dj, c[2] + dk)) {
                        f(a, b);
                    }
                }
            }
        }
    }

    /// Number of indexed (finite) points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// True when no point is indexed.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radius_and_nearest_match_brute_force() {
        let mut s = 12345u64;
        let mut rnd = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; (s % 10000) as f32 / 10000.0 };
        let pts: Vec<Point> = (0..2000).map(|_| [rnd() * 0.3, rnd() * 0.3, rnd() * 0.3]).collect();
        let g = Grid::new(&pts, 0.03);
        for q in pts.iter().take(50) {
            let mut got = Vec::new();
            g.for_each_within(q, 0.03 * 0.03, |i, _| got.push(i));
            got.sort_unstable();
            let want: Vec<u32> = (0..pts.len() as u32).filter(|&i| dist2(&pts[i as usize], q) < 0.03 * 0.03).collect();
            assert_eq!(got, want);
            let fine = Grid::new(&pts, 0.004);
            let (_, d1) = fine.nearest_bounded(&[q[0] + 0.001, q[1], q[2]], 0.01).unwrap();
            let want = pts.iter().map(|p| dist2(p, &[q[0] + 0.001, q[1], q[2]])).fold(f32::MAX, f32::min);
            assert_eq!(d1, want);
        }
    }
}
