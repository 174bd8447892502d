//! Voxel-grid downsampling with PCL 1.13 `VoxelGrid` semantics.
//!
//! Each occupied voxel is replaced by the centroid of its points (float32 sums). The voxel of a
//! point is `floor(x * (1.0f / leaf))` evaluated in **float32**, the grid anchored at the origin,
//! exactly as PCL does; on quantized Kinect depths this gives PCL's count (66280 on
//! `milk_cartoon_all_small_clorox.pcd` at 5 mm) where float64 `floor(x / leaf)` gives 66193.
//! Output voxels are ordered by PCL's linear voxel index (x fastest, then y, then z).
//!
//! PCL sorts every point by voxel index. Here the runs of consecutive points in one z slab (long
//! in an organised frame) are counting-sorted by slab, and each slab is summed into a dense x-y
//! grid whose bitmap of touched cells yields the voxels in order (2.2x faster than the radix sort
//! of all points it replaces, which remains the path for clouds too wide for the grid). Both sum
//! each voxel's points in input order: the same floats.

use crate::math::floor_i64;
use crate::{Point, Result, check_positive};

/// Result of [`voxel_down_sample_with_map`].
#[derive(Debug, Clone, Default)]
pub struct VoxelResult {
    /// Centroid of each occupied voxel, metres.
    pub points: Vec<Point>,
    /// For every input point, the index of its voxel in `points` (`u32::MAX` for non-finite).
    pub point_to_voxel: Vec<u32>,
}

/// Downsamples `points` to one centroid per occupied voxel of edge `leaf` metres.
pub fn voxel_down_sample(points: &[Point], leaf: f64) -> Result<Vec<Point>> {
    Ok(voxelize(points, leaf, false)?.points)
}

/// Like [`voxel_down_sample`], also returning the voxel of every input point.
pub fn voxel_down_sample_with_map(points: &[Point], leaf: f64) -> Result<VoxelResult> {
    voxelize(points, leaf, true)
}

fn voxelize(points: &[Point], leaf: f64, want_map: bool) -> Result<VoxelResult> {
    check_positive("voxel_size", leaf)?;
    let inv = 1.0f32 / (leaf as f32);
    if !inv.is_finite() || inv <= 0.0 {
        return Err(crate::Error::InvalidParameter(format!("voxel_size {leaf} is outside float32 range")));
    }
    match VoxelBounds::of(points, inv) {
        None => Ok(VoxelResult { points: Vec::new(), point_to_voxel: if want_map { vec![u32::MAX; points.len()] } else { Vec::new() } }),
        Some(Ok(b)) if b.slab_cells() <= MAX_SLAB_CELLS && b.dims[2] <= MAX_SLABS => Ok(voxelize_by_slabs(points, inv, &b, want_map)),
        Some(_) => voxelize_sorted(points, inv, leaf, want_map),
    }
}

/// Largest `x * y` extent, in voxels, of one slab's dense grid (64 MiB of slots at most; only the
/// touched part is ever read).
const MAX_SLAB_CELLS: usize = 1 << 24;
/// Most z slabs of the slab path (a far outlier would otherwise size its slab tables).
const MAX_SLABS: usize = 1 << 22;
/// Largest |voxel coordinate| of the slab path (the sorting path works in 64 bits).
const COORD_LIMIT: f32 = (1u32 << 30) as f32;

/// `floor(x * inv)` per axis in float32, PCL's indexing.
#[inline(always)]
fn voxel_of(p: &Point, inv: f32) -> [f32; 3] {
    [(p[0] * inv).floor(), (p[1] * inv).floor(), (p[2] * inv).floor()]
}

/// Bounds, in voxels, of the finite points of a cloud.
struct VoxelBounds {
    lo: [i32; 3],
    dims: [usize; 3],
}

impl VoxelBounds {
    /// Bounds of every finite coordinate (also those of partly non-finite points, so they may
    /// be a little loose, which is harmless). `None` for a cloud without a finite coordinate;
    /// `Some(Err(()))` when some coordinate is beyond [`COORD_LIMIT`] voxels. Extremes are
    /// found first and floored after (`floor(min(x) * inv) = min(floor(x * inv))`, both being
    /// monotone for inv > 0), lane by lane over the flat coordinates so that the loop vectorises.
    fn of(points: &[Point], inv: f32) -> Option<std::result::Result<Self, ()>> {
        const LANES: usize = 48; // 16 points
        let (mut lo_l, mut hi_l) = ([f32::INFINITY; LANES], [f32::NEG_INFINITY; LANES]);
        let flat = points.as_flattened();
        let mut chunks = flat.chunks_exact(LANES);
        for c in &mut chunks {
            for l in 0..LANES {
                // plain compares (not f32::min/max, whose NaN rules block vectorisation)
                let (v, ok) = (c[l], c[l].abs() < f32::INFINITY);
                lo_l[l] = if ok & (v < lo_l[l]) { v } else { lo_l[l] };
                hi_l[l] = if ok & (v > hi_l[l]) { v } else { hi_l[l] };
            }
        }
        for (l, &v) in chunks.remainder().iter().enumerate() {
            if v.is_finite() {
                lo_l[l] = lo_l[l].min(v);
                hi_l[l] = hi_l[l].max(v);
            }
        }
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for l in 0..LANES {
            lo[l % 3] = lo[l % 3].min(lo_l[l]);
            hi[l % 3] = hi[l % 3].max(hi_l[l]);
        }
        if (0..3).any(|d| lo[d] > hi[d]) {
            return None;
        }
        let (lo, hi) = (voxel_of(&lo, inv), voxel_of(&hi, inv));
        if (0..3).any(|d| !(lo[d].abs() < COORD_LIMIT && hi[d].abs() < COORD_LIMIT)) {
            return Some(Err(()));
        }
        let lo_i = lo.map(|v| v as i32);
        let dims = std::array::from_fn(|d| (hi[d] as i32 - lo_i[d]) as usize + 1);
        Some(Ok(Self { lo: lo_i, dims }))
    }

    fn slab_cells(&self) -> usize {
        self.dims[0].saturating_mul(self.dims[1])
    }

    /// Per point its slab `k` ([`NO_SLAB`] if not finite) and its cell `j * dims_x + i` in
    /// the slab, in a branch-free loop that vectorises.
    fn locate_all(&self, points: &[Point], inv: f32) -> (Vec<u32>, Vec<u32>) {
        // written in full below: no zero-filling first (2 x 4 bytes per point)
        let mut slabs: Vec<u32> = Vec::with_capacity(points.len());
        let mut cells: Vec<u32> = Vec::with_capacity(points.len());
        let lo_f = self.lo.map(|v| v as f32);
        for ((p, z), cell) in points.iter().zip(&mut slabs.spare_capacity_mut()[..points.len()]).zip(&mut cells.spare_capacity_mut()[..points.len()]) {
            let ok = (p[0].abs() < f32::INFINITY) & (p[1].abs() < f32::INFINITY) & (p[2].abs() < f32::INFINITY);
            let v = voxel_of(p, inv);
            // SAFETY: each coordinate of a finite point lies within the bounds that `of` found
            // and checked to be below COORD_LIMIT = 2^30 < i32::MAX; others are replaced by lo.
            let c: [i32; 3] = std::array::from_fn(|d| unsafe { (if ok { v[d] } else { lo_f[d] }).to_int_unchecked::<i32>() } - self.lo[d]);
            z.write(if ok { c[2] as u32 } else { NO_SLAB });
            cell.write((c[1] as usize * self.dims[0] + c[0] as usize) as u32);
        }
        // SAFETY: the loop wrote all points.len() entries of both
        unsafe {
            slabs.set_len(points.len());
            cells.set_len(points.len());
        }
        (slabs, cells)
    }
}

/// Slab of a non-finite point.
const NO_SLAB: u32 = u32::MAX;

/// Runs of equal values in `v` as `(value, start)`, closed by `(NO_SLAB, len)`. Neighbouring
/// pixels of an organised cloud mostly share a slab, so the counting sort works run by run.
fn runs(v: &[u32]) -> Vec<(u32, u32)> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F (checked above)
        return unsafe { runs_avx512(v) };
    }
    runs_scalar(v)
}

/// [`runs`] in plain code.
fn runs_scalar(v: &[u32]) -> Vec<(u32, u32)> {
    // branch-free (run lengths are irregular): every element is written to the next free
    // entry, which only a change of value keeps
    let mut out: Vec<(u32, u32)> = Vec::with_capacity(v.len() + 1);
    let spare = out.spare_capacity_mut();
    let (mut n, mut last) = (0usize, NO_SLAB);
    for (i, &z) in v.iter().enumerate() {
        spare[n].write((z, i as u32));
        n += usize::from(z != last);
        last = z;
    }
    // SAFETY: entries 0..n were written above (n <= v.len() < capacity)
    unsafe { out.set_len(n) };
    out.push((NO_SLAB, v.len() as u32));
    out
}

/// [`runs`] with AVX-512: 16 values compared with their predecessors at once, the starts and
/// values of the runs beginning among them compress-stored.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn runs_avx512(v: &[u32]) -> Vec<(u32, u32)> {
    use std::arch::x86_64::{_mm512_add_epi32, _mm512_cmpneq_epu32_mask, _mm512_loadu_si512, _mm512_mask_compressstoreu_epi32, _mm512_set1_epi32, _mm512_setr_epi32};
    let n = v.len();
    let mut starts: Vec<u32> = Vec::with_capacity(n + 16);
    let mut values: Vec<u32> = Vec::with_capacity(n + 16);
    let mut k = 0usize;
    if n > 0 {
        // the first element always starts a run (its predecessor counts as NO_SLAB)
        starts.spare_capacity_mut()[0].write(0);
        values.spare_capacity_mut()[0].write(v[0]);
        k = usize::from(v[0] != NO_SLAB);
    }
    let lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    let mut i = 1usize;
    while i + 16 <= n {
        // SAFETY: v[i - 1 .. i + 16] is in bounds; each store writes at most 16 entries at k,
        // and k + 16 <= i + 16 <= n + 16 = capacity
        unsafe {
            let cur = _mm512_loadu_si512(v.as_ptr().add(i).cast());
            let prev = _mm512_loadu_si512(v.as_ptr().add(i - 1).cast());
            let m = _mm512_cmpneq_epu32_mask(cur, prev);
            let idx = _mm512_add_epi32(lane, _mm512_set1_epi32(i as i32));
            _mm512_mask_compressstoreu_epi32(starts.as_mut_ptr().add(k).cast(), m, idx);
            _mm512_mask_compressstoreu_epi32(values.as_mut_ptr().add(k).cast(), m, cur);
            k += m.count_ones() as usize;
        }
        i += 16;
    }
    while i < n {
        if v[i] != v[i - 1] {
            starts.spare_capacity_mut()[k].write(i as u32);
            values.spare_capacity_mut()[k].write(v[i]);
            k += 1;
        }
        i += 1;
    }
    // SAFETY: entries 0..k of both were written above
    unsafe {
        starts.set_len(k);
        values.set_len(k);
    }
    let mut out: Vec<(u32, u32)> = values.into_iter().zip(starts).collect();
    out.push((NO_SLAB, n as u32));
    out
}

/// Running sum of one voxel's points; the count is an integer (a float count would stop at
/// 2^24 points).
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(16))]
struct Acc {
    sum: [f32; 3],
    n: u32,
}

/// Centroids slab by slab. A stable counting sort orders the runs of consecutive points of one
/// z slab by slab (the points stay where they are); per slab the points of its runs are summed
/// straight into a dense `x * y` grid of cells (no slot lookup, no branch: consecutive points
/// mostly share a voxel, which makes a branch on "new voxel" unpredictable), a bitmap marks
/// the touched cells, and a scan of the bitmap emits the voxels in PCL's linear order (by `k`,
/// then `j`, then `i`) without sorting and clears their cells. Within a voxel the points are
/// summed in input order, as the sorting path does: the same floats.
fn voxelize_by_slabs(points: &[Point], inv: f32, b: &VoxelBounds, want_map: bool) -> VoxelResult {
    let dz = b.dims[2];
    let (slabs, cells_of) = b.locate_all(points, inv);
    let runs = runs(&slabs);
    // a stable counting sort of the runs (not the points) by slab
    let mut run_start = vec![0u32; dz + 1];
    for &(z, _) in &runs[..runs.len() - 1] {
        if z != NO_SLAB {
            run_start[z as usize + 1] += 1;
        }
    }
    for z in 0..dz {
        run_start[z + 1] += run_start[z];
    }
    let mut next = run_start.clone();
    // each run's point range, grouped by slab
    let mut slab_runs = vec![(0u32, 0u32); run_start[dz] as usize];
    for w in runs.windows(2) {
        let (z, start) = w[0];
        if z != NO_SLAB {
            slab_runs[next[z as usize] as usize] = (start, w[1].1);
            next[z as usize] += 1;
        }
    }
    let cells = b.slab_cells();
    let mut grid = vec![Acc::default(); cells];
    let mut touched = vec![0u64; cells.div_ceil(64)];
    // with the map: the voxel of each touched cell of the current slab
    let mut voxel_of_cell = if want_map { vec![0u32; cells] } else { Vec::new() };
    let mut point_to_voxel = if want_map { vec![u32::MAX; points.len()] } else { Vec::new() };
    // a few points per voxel in a camera frame: usually no regrowth
    let mut voxels: Vec<Acc> = Vec::with_capacity(points.len() / 4);
    for z in 0..dz {
        let slab = &slab_runs[run_start[z] as usize..run_start[z + 1] as usize];
        if slab.is_empty() {
            continue;
        }
        let (mut first, mut last) = (u32::MAX, 0u32);
        for &(start, end) in slab {
            let rr = start as usize..end as usize;
            for (p, &cell) in points[rr.clone()].iter().zip(&cells_of[rr]) {
                let a = &mut grid[cell as usize];
                a.sum[0] += p[0];
                a.sum[1] += p[1];
                a.sum[2] += p[2];
                a.n += 1;
                touched[(cell >> 6) as usize] |= 1 << (cell & 63);
                first = first.min(cell);
                last = last.max(cell);
            }
        }
        for w in (first >> 6) as usize..=(last >> 6) as usize {
            let mut bits = std::mem::take(&mut touched[w]);
            while bits != 0 {
                let cell = w * 64 + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                if want_map {
                    voxel_of_cell[cell] = voxels.len() as u32;
                }
                voxels.push(std::mem::take(&mut grid[cell]));
            }
        }
        if want_map {
            for &(start, end) in slab {
                let rr = start as usize..end as usize;
                for (v, &cell) in point_to_voxel[rr.clone()].iter_mut().zip(&cells_of[rr]) {
                    *v = voxel_of_cell[cell as usize];
                }
            }
        }
    }
    // the divisions in one pass over the voxels (vectorises)
    let out = voxels
        .iter()
        .map(|a| {
            let n = a.n as f32;
            [a.sum[0] / n, a.sum[1] / n, a.sum[2] / n]
        })
        .collect();
    VoxelResult { points: out, point_to_voxel }
}

/// Reference path for clouds too wide for the slab grid: sort all point indices by linear key.
fn voxelize_sorted(points: &[Point], inv: f32, leaf: f64, want_map: bool) -> Result<VoxelResult> {
    let mut lo = [i64::MAX; 3];
    let mut hi = [i64::MIN; 3];
    let mut finite = 0usize;
    let ijk = |p: &Point| [floor_i64(p[0] * inv), floor_i64(p[1] * inv), floor_i64(p[2] * inv)];
    for p in points {
        if crate::is_finite(p) {
            // beyond 2^61 voxels the i64 index saturates and far points would share a voxel
            if let Some(&v) = p.iter().find(|&&v| !(f64::from(v * inv).abs() < crate::limits::MAX_CELL_COORDINATE)) {
                return Err(crate::Error::InvalidParameter(format!(
                    "voxel_size {leaf} is too small for a cloud with coordinate {v:e} (beyond 2^61 voxels from the origin)"
                )));
            }
            let c = ijk(p);
            for d in 0..3 {
                lo[d] = lo[d].min(c[d]);
                hi[d] = hi[d].max(c[d]);
            }
            finite += 1;
        }
    }
    let mut point_to_voxel = if want_map { vec![u32::MAX; points.len()] } else { Vec::new() };
    if finite == 0 {
        return Ok(VoxelResult { points: Vec::new(), point_to_voxel });
    }
    let dims = [hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1];
    let total = (dims[0] as u128).checked_mul(dims[1] as u128).and_then(|t| t.checked_mul(dims[2] as u128)).unwrap_or(u128::MAX);
    if total > u128::from(u64::MAX) {
        return Err(crate::Error::InvalidParameter(format!(
            "voxel_size {leaf} is too small for a cloud of this extent ({total} voxels)"
        )));
    }
    let bits = 128 - (total.max(2) - 1).leading_zeros();
    // keys of finite points, then a stable LSD radix sort of their indices by key
    let mut keys: Vec<u64> = Vec::with_capacity(finite);
    let mut idx: Vec<u32> = Vec::with_capacity(finite);
    for (i, p) in points.iter().enumerate() {
        if crate::is_finite(p) {
            let c = ijk(p);
            // total <= u64::MAX: none of these products overflows
            let k = (c[0] - lo[0]) as u64 + (c[1] - lo[1]) as u64 * dims[0] as u64 + (c[2] - lo[2]) as u64 * (dims[0] as u64 * dims[1] as u64);
            keys.push(k);
            idx.push(i as u32);
        }
    }
    radix_sort_by_key(&mut keys, &mut idx, bits);
    let mut out: Vec<Point> = Vec::new();
    let mut s = 0usize;
    while s < keys.len() {
        let mut e = s + 1;
        while e < keys.len() && keys[e] == keys[s] {
            e += 1;
        }
        let mut acc = [0.0f32; 3];
        let v = out.len() as u32;
        for &i in &idx[s..e] {
            let p = points[i as usize];
            acc[0] += p[0];
            acc[1] += p[1];
            acc[2] += p[2];
        }
        if want_map {
            for &i in &idx[s..e] {
                point_to_voxel[i as usize] = v;
            }
        }
        let n = (e - s) as f32;
        out.push([acc[0] / n, acc[1] / n, acc[2] / n]);
        s = e;
    }
    Ok(VoxelResult { points: out, point_to_voxel })
}

/// Stable LSD radix sort of `(keys, vals)` by key, using the low `bits` bits.
pub(crate) fn radix_sort_by_key(keys: &mut Vec<u64>, vals: &mut Vec<u32>, bits: u32) {
    // digits of at most 14 bits (a 64 KiB histogram stays in cache), as few passes as possible
    let passes = bits.div_ceil(14).max(1);
    let d_bits = bits.div_ceil(passes);
    let n = keys.len();
    let mut k2 = vec![0u64; n];
    let mut v2 = vec![0u32; n];
    let mut shift = 0;
    let mask = (1u64 << d_bits) - 1;
    let mut count = vec![0u32; 1 << d_bits];
    while shift < bits {
        count.iter_mut().for_each(|c| *c = 0);
        for &k in keys.iter() {
            count[((k >> shift) & mask) as usize] += 1;
        }
        let mut sum = 0;
        for c in count.iter_mut() {
            let t = *c;
            *c = sum;
            sum += t;
        }
        for i in 0..n {
            let b = ((keys[i] >> shift) & mask) as usize;
            let d = count[b] as usize;
            count[b] += 1;
            k2[d] = keys[i];
            v2[d] = vals[i];
        }
        std::mem::swap(keys, &mut k2);
        std::mem::swap(vals, &mut v2);
        shift += d_bits;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centroids_and_map() {
        let pts = vec![[0.001, 0.001, 0.001], [0.003, 0.003, 0.003], [0.006, 0.0, 0.0], [f32::NAN, 0.0, 0.0], [-0.001, 0.0, 0.0]];
        let r = voxel_down_sample_with_map(&pts, 0.005).unwrap();
        assert_eq!(r.points.len(), 3);
        assert_eq!(r.point_to_voxel[3], u32::MAX);
        assert_eq!(r.point_to_voxel[0], r.point_to_voxel[1]);
        let c = r.points[r.point_to_voxel[0] as usize];
        assert!((c[0] - 0.002).abs() < 1e-7);
        assert!(voxel_down_sample(&pts, 0.0).is_err());
        assert!(voxel_down_sample(&pts, -1.0).is_err());
        assert!(voxel_down_sample(&[], 0.01).unwrap().is_empty());
    }

    #[test]
    fn runs_are_the_same_on_every_path() {
        let mut x = 7u64;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for len in [0usize, 1, 2, 15, 16, 17, 33, 1000] {
            // runs of random lengths, some of them non-finite (NO_SLAB), one leading
            let mut v = Vec::new();
            while v.len() < len {
                let z = if v.is_empty() || rnd() % 5 == 0 { NO_SLAB } else { (rnd() % 4) as u32 };
                v.extend(std::iter::repeat_n(z, 1 + (rnd() % 7) as usize));
            }
            v.truncate(len);
            assert_eq!(runs(&v), runs_scalar(&v), "len {len}");
        }
    }

    #[test]
    fn slab_path_equals_sorted_path() {
        // a pseudo-random cloud with repeated voxels, negative coordinates and NaN holes
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        };
        let pts: Vec<Point> = (0..20_000).map(|i| if i % 97 == 0 { [f32::NAN; 3] } else { [rnd(), rnd() * 0.3, rnd() + 1.0] }).collect();
        let inv = 1.0f32 / 0.01;
        let Some(Ok(bounds)) = VoxelBounds::of(&pts, inv) else { panic!("bounds") };
        let a = voxelize_by_slabs(&pts, inv, &bounds, true);
        let b = voxelize_sorted(&pts, inv, 0.01, true).unwrap();
        assert_eq!(a.points, b.points);
        assert_eq!(a.point_to_voxel, b.point_to_voxel);
        // a cloud too wide for the slab grid falls back to the sorting path
        let wide = [[-1.0e4, 0.0, 0.0], [1.0e4, 1.0e4, 0.0], [0.0; 3]];
        let Some(Ok(wide_bounds)) = VoxelBounds::of(&wide, inv) else { panic!("bounds") };
        assert!(wide_bounds.slab_cells() > MAX_SLAB_CELLS);
        assert_eq!(voxel_down_sample(&wide, 0.01).unwrap().len(), 3);
        // so does one that is too deep
        let deep = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0e5]];
        assert_eq!(voxel_down_sample(&deep, 0.01).unwrap(), deep.to_vec());
    }

    #[test]
    fn far_points_never_share_a_voxel() {
        // from issue 16: 1e30 apart, one voxel (the i64 voxel index saturated)
        let pts: Vec<Point> = vec![[1e30, 0.0, 0.0], [2e30, 0.0, 0.0]];
        assert!(voxel_down_sample(&pts, 0.01).is_err());
        // within the exact range distinct voxels stay distinct
        let pts: Vec<Point> = vec![[1e15, 0.0, 0.0], [2e15, 0.0, 0.0], [0.0, 0.0, 0.0]];
        assert_eq!(voxel_down_sample(&pts, 0.01).unwrap().len(), 3);
    }
}
