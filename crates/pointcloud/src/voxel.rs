//! Voxel-grid downsampling with PCL 1.13 `VoxelGrid` semantics.
//!
//! Each occupied voxel is replaced by the centroid of its points (float32 sums). The voxel of a
//! point is `floor(x * (1.0f / leaf))` evaluated in **float32**, the grid anchored at the origin,
//! exactly as PCL does; on quantized Kinect depths this gives PCL's count (66280 on
//! `milk_cartoon_all_small_clorox.pcd` at 5 mm) where float64 `floor(x / leaf)` gives 66193.
//! Output voxels are ordered by PCL's linear voxel index (x fastest, then y, then z).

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
    let mut lo = [i64::MAX; 3];
    let mut hi = [i64::MIN; 3];
    let mut finite = 0usize;
    let ijk = |p: &Point| [floor_i64(p[0] * inv), floor_i64(p[1] * inv), floor_i64(p[2] * inv)];
    for p in points {
        if crate::is_finite(p) {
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
    let total = (dims[0] as u128) * (dims[1] as u128) * (dims[2] as u128);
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
            let k = (c[0] - lo[0]) as u64 + (c[1] - lo[1]) as u64 * dims[0] as u64 + (c[2] - lo[2]) as u64 * (dims[0] * dims[1]) as u64;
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
}
