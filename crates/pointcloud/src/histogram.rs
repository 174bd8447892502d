//! Exact k-nearest-neighbour search over histograms (VFH database matching, thesis §4.4).
//!
//! Four distances, as `manualbot.perception.database` defines them (all in f64):
//! - [`HistogramMetric::ChiSquared`] `Σ (a-b)²/(a+b)` over bins with `a+b > 0` (FLANN's VFH metric),
//! - [`HistogramMetric::L1`] `Σ |a-b|`, [`HistogramMetric::L2`] `sqrt(Σ (a-b)²)`,
//! - [`HistogramMetric::Hellinger`] `sqrt(max(0, 1 - Σ sqrt(â b̂)))` of the sum-normalised
//!   histograms `â = a/Σa` (1 against an empty histogram).
//!
//! [`HistogramIndex`] is a kd-tree over the histograms whose nodes keep the tight per-bin bounding
//! box of their histograms. For every metric the distance from a query to *any* histogram in a
//! box is at least the distance to the query clamped into the box, bin by bin (each metric is a
//! sum of per-bin terms that grow with `|a-b|` for fixed `a`: for chi-squared
//! `d/db (a-b)²/(a+b) = (b-a)(3a+b)/(a+b)²`). Hellinger is searched as L2 over `sqrt(â)`
//! (`H² = ½ Σ (sqrt(â)-sqrt(b̂))²`). Subtrees whose bound exceeds the current k-th distance are
//! skipped, so the answer is exactly the brute-force answer ([`knn_brute_force`]): the k
//! smallest `(distance, index)` pairs, nearest first.

use crate::{Error, Result};

/// A histogram distance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HistogramMetric {
    /// `Σ (a-b)²/(a+b)`.
    ChiSquared,
    /// `Σ |a-b|`.
    L1,
    /// `sqrt(Σ (a-b)²)`.
    L2,
    /// `sqrt(1 - Σ sqrt(â b̂))` of the sum-normalised histograms.
    Hellinger,
}

impl std::str::FromStr for HistogramMetric {
    type Err = Error;

    /// Parses `chi_squared`, `l1`, `l2` or `hellinger`.
    fn from_str(name: &str) -> Result<Self> {
        match name {
            "chi_squared" => Ok(Self::ChiSquared),
            "l1" => Ok(Self::L1),
            "l2" => Ok(Self::L2),
            "hellinger" => Ok(Self::Hellinger),
            _ => Err(Error::InvalidParameter(format!("metric must be chi_squared, l1, l2 or hellinger, got {name:?}"))),
        }
    }
}

/// Per-bin term of a metric (Hellinger and L2: squared difference).
#[inline]
fn term(metric: HistogramMetric, a: f64, b: f64) -> f64 {
    match metric {
        HistogramMetric::ChiSquared => {
            let s = a + b;
            if s > 0.0 { (a - b) * (a - b) / s } else { 0.0 }
        }
        HistogramMetric::L1 => (a - b).abs(),
        HistogramMetric::L2 | HistogramMetric::Hellinger => (a - b) * (a - b),
    }
}

/// The distance between two histograms of equal length (see the module doc).
#[must_use]
pub fn distance(metric: HistogramMetric, a: &[f32], b: &[f32]) -> f64 {
    match metric {
        HistogramMetric::Hellinger => {
            let sa: f64 = a.iter().map(|&v| f64::from(v)).sum();
            let sb: f64 = b.iter().map(|&v| f64::from(v)).sum();
            let (sa, sb) = (sa.max(1e-30), sb.max(1e-30));
            let bc: f64 = a.iter().zip(b).map(|(&x, &y)| ((f64::from(x) / sa) * (f64::from(y) / sb)).sqrt()).sum();
            (1.0 - bc).max(0.0).sqrt()
        }
        HistogramMetric::L2 => a.iter().zip(b).map(|(&x, &y)| term(metric, f64::from(x), f64::from(y))).sum::<f64>().sqrt(),
        _ => a.iter().zip(b).map(|(&x, &y)| term(metric, f64::from(x), f64::from(y))).sum(),
    }
}

fn check(data: &[f32], dim: usize, query: &[f32]) -> Result<usize> {
    if dim == 0 || !data.len().is_multiple_of(dim) {
        return Err(Error::InvalidInput(format!("{} values are not rows of {dim} bins", data.len())));
    }
    if query.len() != dim {
        return Err(Error::InvalidInput(format!("the query has {} bins, the histograms {dim}", query.len())));
    }
    check_bins("the query histogram", query)?;
    Ok(data.len() / dim)
}

/// Fails unless every bin of `values` is finite and >= 0 (a NaN or negative bin would make
/// distances meaningless: chi-squared and Hellinger would call a garbage histogram a match).
pub fn check_bins(name: &str, values: &[f32]) -> Result<()> {
    match values.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
        None => Ok(()),
        Some(i) => Err(Error::InvalidInput(format!("{name} has bin {i} = {}: bins must be finite and >= 0", values[i]))),
    }
}

/// The `k` nearest of the histograms `data` (rows of `dim` bins) to `query` by scanning them
/// all: `(index, distance)`, nearest first, ties by index.
pub fn knn_brute_force(metric: HistogramMetric, data: &[f32], dim: usize, query: &[f32], k: usize) -> Result<Vec<(usize, f64)>> {
    let n = check(data, dim, query)?;
    check_bins("the histograms", data)?;
    let mut all: Vec<(usize, f64)> = (0..n).map(|i| (i, distance(metric, query, &data[i * dim..(i + 1) * dim]))).collect();
    let k = k.min(n);
    let cmp = |a: &(usize, f64), b: &(usize, f64)| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0));
    if k < n && k > 0 {
        all.select_nth_unstable_by(k - 1, cmp);
        all.truncate(k);
    }
    all.truncate(k);
    all.sort_by(cmp);
    Ok(all)
}

const LEAF: usize = 16;

#[derive(Debug, Clone)]
struct Node {
    /// Rows `start..end` of the reordered data.
    start: u32,
    end: u32,
    /// Children (None for a leaf).
    children: Option<(u32, u32)>,
    /// Offset of this node's box (`lo` then `hi`, `dim` values each) in `boxes`.
    bbox: u32,
}

/// An exact kNN index over histograms for one metric (see the module doc).
#[derive(Debug, Clone)]
pub struct HistogramIndex {
    metric: HistogramMetric,
    dim: usize,
    /// The histograms as given, in tree order (distances are computed on these; the boxes bound
    /// them, or `sqrt(â)` for Hellinger).
    raw: Vec<f32>,
    /// Original row of each tree-ordered row.
    order: Vec<u32>,
    nodes: Vec<Node>,
    boxes: Vec<f64>,
}

impl HistogramIndex {
    /// Builds the index over `data` (rows of `dim` bins, finite). O(n log n · dim).
    pub fn new(metric: HistogramMetric, data: &[f32], dim: usize) -> Result<Self> {
        if dim == 0 || !data.len().is_multiple_of(dim) {
            return Err(Error::InvalidInput(format!("{} values are not rows of {dim} bins", data.len())));
        }
        check_bins("the histograms", data)?;
        let n = data.len() / dim;
        let key_of = |row: &[f32]| -> Vec<f64> {
            match metric {
                HistogramMetric::Hellinger => {
                    let s: f64 = row.iter().map(|&v| f64::from(v)).sum::<f64>().max(1e-30);
                    row.iter().map(|&v| (f64::from(v) / s).max(0.0).sqrt()).collect()
                }
                _ => row.iter().map(|&v| f64::from(v)).collect(),
            }
        };
        let keys0: Vec<f64> = (0..n).flat_map(|i| key_of(&data[i * dim..(i + 1) * dim])).collect();
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut nodes = Vec::new();
        let mut boxes = Vec::new();
        if n > 0 {
            build(&keys0, dim, &mut order, 0, n, &mut nodes, &mut boxes);
        }
        let mut raw = Vec::with_capacity(data.len());
        for &o in &order {
            raw.extend_from_slice(&data[o as usize * dim..(o as usize + 1) * dim]);
        }
        Ok(Self { metric, dim, raw, order, nodes, boxes })
    }

    /// Number of histograms.
    #[must_use]
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// True without histograms.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// The metric the index answers.
    #[must_use]
    pub fn metric(&self) -> HistogramMetric {
        self.metric
    }

    /// The `k` nearest histograms to `query`: `(index, distance)`, nearest first, ties by index
    /// — the same as [`knn_brute_force`].
    pub fn knn(&self, query: &[f32], k: usize) -> Result<Vec<(usize, f64)>> {
        check(&self.raw, self.dim, query)?;
        let k = k.min(self.len());
        if k == 0 {
            return Ok(Vec::new());
        }
        let qkey: Vec<f64> = match self.metric {
            HistogramMetric::Hellinger => {
                let s: f64 = query.iter().map(|&v| f64::from(v)).sum::<f64>().max(1e-30);
                query.iter().map(|&v| (f64::from(v) / s).max(0.0).sqrt()).collect()
            }
            _ => query.iter().map(|&v| f64::from(v)).collect(),
        };
        // `best` holds up to k (distance, original index), sorted ascending
        let mut best: Vec<(f64, u32)> = Vec::with_capacity(k + 1);
        self.search(0, query, &qkey, k, &mut best);
        Ok(best.into_iter().map(|(d, i)| (i as usize, d)).collect())
    }

    /// Lower bound of the *reported* distance from the query to anything in a node's box.
    fn bound(&self, node: &Node, qkey: &[f64]) -> f64 {
        let lo = &self.boxes[node.bbox as usize..node.bbox as usize + self.dim];
        let hi = &self.boxes[node.bbox as usize + self.dim..node.bbox as usize + 2 * self.dim];
        let mut s = 0.0;
        for ((&q, &l), &h) in qkey.iter().zip(lo).zip(hi) {
            let c = q.clamp(l, h);
            if c != q {
                s += term(if self.metric == HistogramMetric::Hellinger { HistogramMetric::L2 } else { self.metric }, q, c);
            }
        }
        match self.metric {
            HistogramMetric::L2 => s.sqrt(),
            HistogramMetric::Hellinger => (0.5 * s).sqrt(),
            _ => s,
        }
    }

    fn search(&self, ni: usize, query: &[f32], qkey: &[f64], k: usize, best: &mut Vec<(f64, u32)>) {
        let node = &self.nodes[ni];
        match node.children {
            None => {
                for r in node.start as usize..node.end as usize {
                    let d = distance(self.metric, query, &self.raw[r * self.dim..(r + 1) * self.dim]);
                    let e = (d, self.order[r]);
                    if best.len() < k || lt(e, best[best.len() - 1]) {
                        let pos = best.partition_point(|&b| lt(b, e));
                        best.insert(pos, e);
                        best.truncate(k);
                    }
                }
            }
            Some((a, b)) => {
                let (ba, bb) = (self.bound(&self.nodes[a as usize], qkey), self.bound(&self.nodes[b as usize], qkey));
                let kids = if ba <= bb { [(a, ba), (b, bb)] } else { [(b, bb), (a, ba)] };
                for (c, bd) in kids {
                    // a little slack keeps rounding in the bound from ever pruning a true neighbour
                    if best.len() < k || bd <= best[best.len() - 1].0 * (1.0 + 1e-9) + 1e-12 {
                        self.search(c as usize, query, qkey, k, best);
                    }
                }
            }
        }
    }
}

#[inline]
fn lt(a: (f64, u32), b: (f64, u32)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

fn build(keys: &[f64], dim: usize, order: &mut [u32], a: usize, b: usize, nodes: &mut Vec<Node>, boxes: &mut Vec<f64>) -> u32 {
    let mut lo = vec![f64::INFINITY; dim];
    let mut hi = vec![f64::NEG_INFINITY; dim];
    for &o in &order[a..b] {
        let row = &keys[o as usize * dim..(o as usize + 1) * dim];
        for d in 0..dim {
            lo[d] = lo[d].min(row[d]);
            hi[d] = hi[d].max(row[d]);
        }
    }
    let me = nodes.len();
    let bbox = boxes.len() as u32;
    boxes.extend_from_slice(&lo);
    boxes.extend_from_slice(&hi);
    nodes.push(Node { start: a as u32, end: b as u32, children: None, bbox });
    let spread = |d: usize| hi[d] - lo[d];
    let dim_split = (0..dim).max_by(|&i, &j| spread(i).total_cmp(&spread(j))).unwrap_or(0);
    if b - a <= LEAF || spread(dim_split) <= 0.0 {
        return me as u32;
    }
    let mid = (a + b) / 2;
    order[a..b].select_nth_unstable_by(mid - a, |&x, &y| keys[x as usize * dim + dim_split].total_cmp(&keys[y as usize * dim + dim_split]));
    // rows must stay contiguous per node: the recursion reorders within [a, mid) and [mid, b)
    let left = build(keys, dim, order, a, mid, nodes, boxes);
    let right = build(keys, dim, order, mid, b, nodes, boxes);
    nodes[me].children = Some((left, right));
    me as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize, dim: usize, seed: u64) -> Vec<f32> {
        let mut s = seed;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % 10_000) as f32 / 10_000.0
        };
        // clustered, sparse, VFH-like: a few families of peaked histograms, many zero bins
        let centres: Vec<Vec<f32>> = (0..8).map(|_| (0..dim).map(|_| if rnd() < 0.4 { 0.0 } else { 100.0 * rnd() }).collect()).collect();
        (0..n)
            .flat_map(|i| {
                let c = &centres[i % centres.len()];
                c.iter().map(|&v| if v == 0.0 && rnd() < 0.9 { 0.0 } else { (v * (0.7 + 0.6 * rnd()) + 5.0 * rnd()).max(0.0) }).collect::<Vec<f32>>()
            })
            .collect()
    }

    #[test]
    fn index_equals_brute_force_for_every_metric() {
        let dim = 64;
        let db = data(700, dim, 11);
        let queries = data(40, dim, 99);
        for metric in [HistogramMetric::ChiSquared, HistogramMetric::L1, HistogramMetric::L2, HistogramMetric::Hellinger] {
            let idx = HistogramIndex::new(metric, &db, dim).unwrap();
            for q in queries.chunks(dim).chain(db.chunks(dim).take(5)) {
                for k in [1, 5, 33] {
                    let a = idx.knn(q, k).unwrap();
                    let b = knn_brute_force(metric, &db, dim, q, k).unwrap();
                    assert_eq!(a, b, "{metric:?} k={k}");
                }
            }
        }
    }

    #[test]
    fn duplicates_empty_and_bad_input() {
        let dim = 4;
        let db = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 1.0];
        let idx = HistogramIndex::new(HistogramMetric::Hellinger, &db, dim).unwrap();
        let got = idx.knn(&[2.0, 0.0, 0.0, 0.0], 4).unwrap();
        assert_eq!(got[0].0, 0);
        assert_eq!(got[1].0, 1);
        assert!(got[0].1 < 1e-7);
        assert_eq!(got, knn_brute_force(HistogramMetric::Hellinger, &db, dim, &[2.0, 0.0, 0.0, 0.0], 4).unwrap());
        assert!((distance(HistogramMetric::Hellinger, &[0.0; 4], &[1.0, 0.0, 0.0, 0.0]) - 1.0).abs() < 1e-12);
        assert!(idx.knn(&[1.0, 0.0], 1).is_err());
        assert!(idx.knn(&[f32::NAN, 0.0, 0.0, 0.0], 1).is_err());
        assert!(HistogramIndex::new(HistogramMetric::L1, &db[..5], dim).is_err());
        let empty = HistogramIndex::new(HistogramMetric::L2, &[], dim).unwrap();
        assert!(empty.knn(&[0.0; 4], 3).unwrap().is_empty());
        assert!("cosine".parse::<HistogramMetric>().is_err());
    }
}
