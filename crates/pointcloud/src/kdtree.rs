//! A small static kd-tree (leaves of up to 8 points) for nearest-neighbour queries, used by ICP
//! where correspondences are searched many times against one target. (The fixed-radius stages
//! use the hash grid of [`crate::grid`], which is faster for their dense, bounded queries.)

use crate::Point;
use crate::grid::dist2;

const LEAF: usize = 8;

#[derive(Debug, Clone, Copy)]
enum Node {
    Leaf { start: u32, end: u32 },
    Split { dim: u8, value: f32, right: u32 },
}

/// A kd-tree over the finite points of a slice (indices refer to that slice).
#[derive(Debug, Clone)]
pub struct KdTree {
    pts: Vec<Point>,
    idx: Vec<u32>,
    nodes: Vec<Node>,
}

impl KdTree {
    /// Builds the tree (O(n log n)).
    #[must_use]
    pub fn new(points: &[Point]) -> Self {
        let mut items: Vec<(Point, u32)> = points.iter().enumerate().filter(|(_, p)| crate::is_finite(p)).map(|(i, p)| (*p, i as u32)).collect();
        let mut nodes = Vec::with_capacity(2 * items.len() / LEAF + 1);
        if !items.is_empty() {
            let n = items.len();
            build(&mut items, 0, n, &mut nodes);
        }
        let (pts, idx) = items.into_iter().unzip();
        Self { pts, idx, nodes }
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
        self.search(0, q, &mut best, [0.0; 3], 0.0);
        (best.0 != u32::MAX).then_some(best)
    }

    /// `off[d]` is the query's offset from the current region along `d` (0 inside), `rd` the
    /// squared distance to the region (incremental bound, as nanoflann): a subtree is visited
    /// only if its region is closer than the best point so far.
    fn search(&self, node: usize, q: &Point, best: &mut (u32, f32), mut off: [f32; 3], rd: f32) {
        match self.nodes[node] {
            Node::Leaf { start, end } => {
                for s in start as usize..end as usize {
                    let d = dist2(&self.pts[s], q);
                    if d < best.1 {
                        *best = (self.idx[s], d);
                    }
                }
            }
            Node::Split { dim, value, right } => {
                let d = dim as usize;
                let diff = q[d] - value;
                let (near, far) = if diff < 0.0 { (node + 1, right as usize) } else { (right as usize, node + 1) };
                self.search(near, q, best, off, rd);
                let far_rd = rd - off[d] * off[d] + diff * diff;
                if far_rd < best.1 {
                    off[d] = diff;
                    self.search(far, q, best, off, far_rd);
                }
            }
        }
    }
}

fn build(items: &mut [(Point, u32)], a: usize, b: usize, nodes: &mut Vec<Node>) {
    if b - a <= LEAF {
        nodes.push(Node::Leaf { start: a as u32, end: b as u32 });
        return;
    }
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for (p, _) in &items[a..b] {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let dim = (0..3).max_by(|&i, &j| (hi[i] - lo[i]).total_cmp(&(hi[j] - lo[j]))).unwrap_or(0);
    let mid = (a + b) / 2;
    items[a..b].select_nth_unstable_by(mid - a, |x, y| x.0[dim].total_cmp(&y.0[dim]));
    let value = items[mid].0[dim];
    let me = nodes.len();
    nodes.push(Node::Split { dim: dim as u8, value, right: 0 });
    build(items, a, mid, nodes);
    let right = nodes.len() as u32;
    if let Node::Split { right: r, .. } = &mut nodes[me] {
        *r = right;
    }
    build(items, mid, b, nodes);
}

#[cfg(test)]
mod tests {
    use super::*;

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
        }
        assert!(KdTree::new(&[]).nearest(&[0.0; 3], 1.0).is_none());
    }
}
