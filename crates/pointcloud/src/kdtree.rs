//! A small static kd-tree (leaves of up to 16 points) for nearest and k-nearest neighbour
//! queries: ICP's correspondences (searched many times against one target) and k-NN normals. (The fixed-radius stages
//! use the hash grid of [`crate::grid`], which is faster for their dense, bounded queries.)

use crate::Point;

/// Points per leaf: one AVX-512 register of float32 lanes, so a leaf is scanned in one step.
const LEAF: usize = 16;
/// Marks a leaf in [`Node::dim`].
const LEAF_NODE: u8 = u8::MAX;

/// A split (`dim` < 3: children `self + 1` and `right`) or a leaf (`right` = leaf number).
#[derive(Debug, Clone, Copy)]
struct Node {
    value: f32,
    right: u32,
    dim: u8,
}

/// A kd-tree over the finite points of a slice (indices refer to that slice). Leaves hold up to
/// [`LEAF`] points in structure-of-arrays blocks padded with points at infinity, so that the
/// distances of a whole leaf are one vectorised computation.
#[derive(Debug, Clone)]
pub struct KdTree {
    xs: Vec<[f32; LEAF]>,
    ys: Vec<[f32; LEAF]>,
    zs: Vec<[f32; LEAF]>,
    idx: Vec<[u32; LEAF]>,
    nodes: Vec<Node>,
    /// Per leaf, its kd cell (the region its splits give it: `[lo, hi]`, infinite at the edges).
    cells: Vec<[[f32; 3]; 2]>,
    /// Leaf of each input point (`u32::MAX` for non-finite points).
    leaf_of: Vec<u32>,
}

impl KdTree {
    /// Builds the tree (O(n log n)).
    #[must_use]
    pub fn new(points: &[Point]) -> Self {
        let mut items: Vec<(Point, u32)> = points.iter().enumerate().filter(|(_, p)| crate::is_finite(p)).map(|(i, p)| (*p, i as u32)).collect();
        let mut tree = Self {
            xs: Vec::new(),
            ys: Vec::new(),
            zs: Vec::new(),
            idx: Vec::new(),
            nodes: Vec::new(),
            cells: Vec::new(),
            leaf_of: vec![u32::MAX; points.len()],
        };
        if !items.is_empty() {
            tree.nodes.reserve(2 * items.len() / (LEAF / 2) + 1);
            tree.build(&mut items, [[f32::NEG_INFINITY; 3], [f32::INFINITY; 3]]);
        }
        tree
    }

    fn build(&mut self, items: &mut [(Point, u32)], cell: [[f32; 3]; 2]) {
        if items.len() <= LEAF {
            let leaf = self.cells.len() as u32;
            self.nodes.push(Node { value: 0.0, right: leaf, dim: LEAF_NODE });
            self.cells.push(cell);
            let (mut xs, mut ys, mut zs, mut idx) = ([f32::INFINITY; LEAF], [f32::INFINITY; LEAF], [f32::INFINITY; LEAF], [u32::MAX; LEAF]);
            for (l, (p, i)) in items.iter().enumerate() {
                (xs[l], ys[l], zs[l], idx[l]) = (p[0], p[1], p[2], *i);
                self.leaf_of[*i as usize] = leaf;
            }
            self.xs.push(xs);
            self.ys.push(ys);
            self.zs.push(zs);
            self.idx.push(idx);
            return;
        }
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for (p, _) in items.iter() {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        let dim = (0..3).max_by(|&i, &j| (hi[i] - lo[i]).total_cmp(&(hi[j] - lo[j]))).unwrap_or(0);
        let mid = items.len() / 2;
        items.select_nth_unstable_by(mid, |x, y| x.0[dim].total_cmp(&y.0[dim]));
        let value = items[mid].0[dim];
        let me = self.nodes.len();
        self.nodes.push(Node { value, right: 0, dim: dim as u8 });
        let (left, right) = items.split_at_mut(mid);
        let (mut left_cell, mut right_cell) = (cell, cell);
        left_cell[1][dim] = value;
        right_cell[0][dim] = value;
        self.build(left, left_cell);
        self.nodes[me].right = self.nodes.len() as u32;
        self.build(right, right_cell);
    }

    /// Median over the leaves of their points' largest extent, metres: about four point
    /// spacings on a surface (a leaf holds up to 16 points), 0 for an empty tree.
    #[must_use]
    pub fn median_leaf_extent(&self) -> f32 {
        let mut ext: Vec<f32> = (0..self.cells.len())
            .map(|l| {
                let n = self.idx[l].iter().take_while(|&&i| i != u32::MAX).count();
                [&self.xs[l], &self.ys[l], &self.zs[l]]
                    .iter()
                    .map(|v| {
                        let v = &v[..n];
                        v.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b)) - v.iter().fold(f32::INFINITY, |a, &b| a.min(b))
                    })
                    .fold(0.0f32, f32::max)
            })
            .collect();
        if ext.is_empty() {
            return 0.0;
        }
        let mid = ext.len() / 2;
        *ext.select_nth_unstable_by(mid, f32::total_cmp).1
    }

    /// Nearest point with squared distance `< max_d2`: `(index, squared distance)`.
    #[must_use]
    pub fn nearest(&self, q: &Point, max_d2: f32) -> Option<(u32, f32)> {
        self.nearest_from(q, max_d2, None)
    }

    /// Like [`KdTree::nearest`], starting from a known candidate `(index, squared distance)`
    /// (e.g. the previous ICP correspondence): the search only looks for strictly closer points,
    /// so a good hint prunes most of the tree. The answer is still the exact nearest neighbour.
    #[must_use]
    pub fn nearest_from(&self, q: &Point, max_d2: f32, hint: Option<(u32, f32)>) -> Option<(u32, f32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = match hint {
            Some((i, d)) if d < max_d2 => (i, d),
            _ => (u32::MAX, max_d2),
        };
        // a ball around the query (radius: the hint's distance) inside the hint's kd cell can
        // only hold points of that leaf: scan it alone (margin for float32 rounding)
        if let Some(&leaf) = self.leaf_of.get(best.0 as usize) {
            let [lo, hi] = self.cells[leaf as usize];
            let r2 = best.1 * (1.0 + 1e-4);
            let inside = (0..3).all(|d| q[d] > lo[d] && q[d] < hi[d] && (q[d] - lo[d]).powi(2) > r2 && (hi[d] - q[d]).powi(2) > r2);
            if inside {
                best.scan(self, leaf as usize, q);
                return Some(best);
            }
        }
        self.search(0, q, &mut best, [0.0; 3], 0.0);
        (best.0 != u32::MAX).then_some(best)
    }

    /// Visits the leaves that may hold a point beating `best`'s bound, nearer side first.
    /// `off[d]` is the query's offset from the current region along `d` (0 inside), `rd` the
    /// squared distance to the region (incremental bound, as nanoflann): a subtree is visited
    /// only if its region is closer than the bound.
    fn search(&self, node: usize, q: &Point, best: &mut impl Best, mut off: [f32; 3], rd: f32) {
        let n = self.nodes[node];
        if n.dim == LEAF_NODE {
            best.scan(self, n.right as usize, q);
            return;
        }
        let d = n.dim as usize;
        let diff = q[d] - n.value;
        let (near, far) = if diff < 0.0 { (node + 1, n.right as usize) } else { (n.right as usize, node + 1) };
        self.search(near, q, best, off, rd);
        let far_rd = rd - off[d] * off[d] + diff * diff;
        if far_rd < best.bound() {
            off[d] = diff;
            self.search(far, q, best, off, far_rd);
        }
    }

    /// The `k` nearest points (closest first): `(index, squared distance)`.
    #[must_use]
    pub fn knn(&self, q: &Point, k: usize) -> Vec<(u32, f32)> {
        let mut best = Knn { items: Vec::with_capacity(k + 1), k };
        if k > 0 && !self.nodes.is_empty() {
            self.search(0, q, &mut best, [0.0; 3], 0.0);
        }
        best.items
    }

    /// Squared distances of the query to the points of a leaf (padding lanes at infinity).
    #[inline(always)]
    fn leaf_distances(&self, leaf: usize, q: &Point) -> [f32; LEAF] {
        let (xs, ys, zs) = (&self.xs[leaf], &self.ys[leaf], &self.zs[leaf]);
        let mut d = [0.0f32; LEAF];
        for l in 0..LEAF {
            let (dx, dy, dz) = (xs[l] - q[0], ys[l] - q[1], zs[l] - q[2]);
            d[l] = dx * dx + dy * dy + dz * dz;
        }
        d
    }
}

/// What a search keeps: the best so far, the bound a subtree must beat to be visited, and how
/// a leaf updates it.
trait Best {
    fn bound(&self) -> f32;
    fn scan(&mut self, tree: &KdTree, leaf: usize, q: &Point);
}

/// The nearest point: `(index, squared distance)`.
impl Best for (u32, f32) {
    fn bound(&self) -> f32 {
        self.1
    }

    /// FLANN's `(dx² + dy²) + dz²`; a pairwise minimum over the lanes (vectorises), then the
    /// lane, only when the leaf has a closer point.
    #[inline(always)]
    fn scan(&mut self, tree: &KdTree, leaf: usize, q: &Point) {
        let d = tree.leaf_distances(leaf, q);
        let mut m = d;
        let mut w = LEAF / 2;
        while w > 0 {
            for l in 0..w {
                m[l] = if m[l + w] < m[l] { m[l + w] } else { m[l] };
            }
            w /= 2;
        }
        if m[0] < self.1 {
            let at = d.iter().position(|&v| v == m[0]).unwrap_or(0);
            *self = (tree.idx[leaf][at], m[0]);
        }
    }
}

impl Best for Knn {
    fn bound(&self) -> f32 {
        self.worst()
    }

    fn scan(&mut self, tree: &KdTree, leaf: usize, q: &Point) {
        let d = tree.leaf_distances(leaf, q);
        // the lanes that beat the current k-th, as a bit mask (vectorises); usually few
        let w = self.worst();
        let mut mask = 0u32;
        for (l, &dl) in d.iter().enumerate() {
            mask |= u32::from(dl < w) << l;
        }
        while mask != 0 {
            let l = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            if d[l] < self.worst() {
                self.insert(tree.idx[leaf][l], d[l]);
            }
        }
    }
}

/// The k best candidates so far, ascending by squared distance.
struct Knn {
    items: Vec<(u32, f32)>,
    k: usize,
}

impl Knn {
    /// Squared distance a candidate must beat (infinite until there are k).
    fn worst(&self) -> f32 {
        if self.items.len() < self.k { f32::INFINITY } else { self.items[self.k - 1].1 }
    }

    fn insert(&mut self, i: u32, d: f32) {
        // padding lanes are at infinity and never enter
        if i == u32::MAX {
            return;
        }
        // the new entry replaces the k-th (or is appended): larger entries move up one by one
        // and it lands after equal distances (k is small; entry-sized moves, no memmove)
        if self.items.len() < self.k {
            self.items.push((i, d));
        }
        let mut j = self.items.len() - 1;
        while j > 0 && self.items[j - 1].1 > d {
            self.items[j] = self.items[j - 1];
            j -= 1;
        }
        self.items[j] = (i, d);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::dist2;

    #[test]
    fn nearest_matches_brute_force() {
        let mut s = 7u64;
        let mut rnd = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; (s % 10000) as f32 / 10000.0 };
        let pts: Vec<Point> = (0..3000).map(|_| [rnd(), rnd() * 0.5, rnd() * 0.1]).collect();
        let t = KdTree::new(&pts);
        for _ in 0..200 {
            let q = [rnd(), rnd() * 0.5, rnd() * 0.1];
            let (i, d) = t.nearest(&q, f32::MAX).unwrap();
            let want = pts.iter().map(|p| dist2(p, &q)).fold(f32::MAX, f32::min);
            assert_eq!(d, want);
            assert_eq!(dist2(&pts[i as usize], &q), d);
            assert!(t.nearest(&q, want * 0.5).is_none() || want == 0.0);
            // from a hint (a near point, as in ICP): still the exact nearest
            let h = (i + 1) % pts.len() as u32;
            let near = [pts[h as usize][0] + 1e-3, pts[h as usize][1], pts[h as usize][2]];
            let hd = dist2(&pts[h as usize], &near);
            let (_, d2) = t.nearest_from(&near, f32::MAX, Some((h, hd))).unwrap();
            assert_eq!(d2, pts.iter().map(|p| dist2(p, &near)).fold(f32::MAX, f32::min));
        }
        assert!(KdTree::new(&[]).nearest(&[0.0; 3], 1.0).is_none());
        // k nearest: the brute-force distances, ascending
        for _ in 0..100 {
            let q = [rnd(), rnd() * 0.5, rnd() * 0.1];
            let mut want: Vec<f32> = pts.iter().map(|p| dist2(p, &q)).collect();
            want.sort_by(f32::total_cmp);
            for k in [1, 7, 20] {
                let got: Vec<f32> = t.knn(&q, k).iter().map(|e| e.1).collect();
                assert_eq!(got, want[..k]);
            }
        }
        assert_eq!(t.knn(&[0.0; 3], 5000).len(), pts.len());
        assert!(KdTree::new(&[]).knn(&[0.0; 3], 3).is_empty());
    }
}
