//! Small dense linear algebra: 3x3 covariance, symmetric eigen-decomposition (PCL's `eigen33`
//! approach: analytic roots, eigenvector from row cross products), in f64.

use crate::Point;

/// Axis-aligned bounds `(min, max)` of the finite points, metres; `(+inf, -inf)` when there is
/// none.
#[must_use]
pub fn bounds(points: &[Point]) -> ([f32; 3], [f32; 3]) {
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

/// `floor(x)` as an integer without a libm call (baseline x86-64 has no `roundss`); exact for
/// every finite `x` with `|x| < 2^62` (callers pass finite values).
#[inline]
#[must_use]
pub fn floor_i64(x: f32) -> i64 {
    let t = x as i64;
    if (t as f32) > x { t - 1 } else { t }
}

/// Mean and covariance (divided by n) of the given points, computed in f64.
#[must_use]
pub fn mean_and_covariance<I: IntoIterator<Item = [f32; 3]>>(points: I) -> ([f64; 3], [[f64; 3]; 3], usize) {
    // shifted by the first point for numerical accuracy
    let mut it = points.into_iter();
    let Some(first) = it.next() else { return ([0.0; 3], [[0.0; 3]; 3], 0) };
    let k = [f64::from(first[0]), f64::from(first[1]), f64::from(first[2])];
    let mut s = [0.0f64; 3];
    let mut ss = [0.0f64; 6];
    let mut n = 1usize;
    for p in it {
        let d = [f64::from(p[0]) - k[0], f64::from(p[1]) - k[1], f64::from(p[2]) - k[2]];
        s[0] += d[0];
        s[1] += d[1];
        s[2] += d[2];
        ss[0] += d[0] * d[0];
        ss[1] += d[0] * d[1];
        ss[2] += d[0] * d[2];
        ss[3] += d[1] * d[1];
        ss[4] += d[1] * d[2];
        ss[5] += d[2] * d[2];
        n += 1;
    }
    let (m, cov) = covariance_from_moments(n as f64, s, ss);
    ([m[0] + k[0], m[1] + k[1], m[2] + k[2]], cov, n)
}

/// Mean and covariance (divided by `n`) from the count, the sums `s` of x, y, z and the sums
/// `ss` of xx, xy, xz, yy, yz, zz (coordinates shifted by any fixed point, for accuracy).
#[must_use]
pub fn covariance_from_moments(n: f64, s: [f64; 3], ss: [f64; 6]) -> ([f64; 3], [[f64; 3]; 3]) {
    let m = [s[0] / n, s[1] / n, s[2] / n];
    let c00 = ss[0] / n - m[0] * m[0];
    let c01 = ss[1] / n - m[0] * m[1];
    let c02 = ss[2] / n - m[0] * m[2];
    let c11 = ss[3] / n - m[1] * m[1];
    let c12 = ss[4] / n - m[1] * m[2];
    let c22 = ss[5] / n - m[2] * m[2];
    (m, [[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]])
}

/// Eigenvalues of a symmetric 3x3 matrix, ascending.
#[must_use]
pub fn sym_eigenvalues(a: &[[f64; 3]; 3]) -> [f64; 3] {
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale <= f64::MIN_POSITIVE {
        return [0.0; 3];
    }
    let m: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| a[i][j] / scale));
    let p1 = m[0][1] * m[0][1] + m[0][2] * m[0][2] + m[1][2] * m[1][2];
    let q = (m[0][0] + m[1][1] + m[2][2]) / 3.0;
    let mut ev = if p1 <= 1e-300 {
        [m[0][0], m[1][1], m[2][2]]
    } else {
        let p2 = (m[0][0] - q).powi(2) + (m[1][1] - q).powi(2) + (m[2][2] - q).powi(2) + 2.0 * p1;
        let p = (p2 / 6.0).sqrt();
        let b: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| (m[i][j] - if i == j { q } else { 0.0 }) / p));
        let detb = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1]) - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
            + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
        let r = (detb / 2.0).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        let e0 = q + 2.0 * p * phi.cos();
        let e2 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
        let e1 = 3.0 * q - e0 - e2;
        [e0, e1, e2]
    };
    ev.sort_by(f64::total_cmp);
    [ev[0] * scale, ev[1] * scale, ev[2] * scale]
}

/// Smallest eigenvalue of a symmetric positive semi-definite 3x3 matrix (a covariance).
///
/// Newton's method on the characteristic polynomial from 0: for a PSD matrix the polynomial is
/// increasing and concave left of its smallest root, so the iterates rise monotonically onto it,
/// in 2-4 steps when the smallest eigenvalue is well separated (surface points). Near-equal
/// smallest eigenvalues converge slowly; those fall back to the trigonometric solution of
/// [`sym_eigenvalues`].
#[must_use]
pub fn sym_smallest_eigenvalue(a: &[[f64; 3]; 3]) -> f64 {
    let c2 = a[0][0] + a[1][1] + a[2][2];
    let c1 = a[0][0] * a[1][1] - a[0][1] * a[0][1] + a[0][0] * a[2][2] - a[0][2] * a[0][2] + a[1][1] * a[2][2] - a[1][2] * a[1][2];
    let c0 = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[1][2]) - a[0][1] * (a[0][1] * a[2][2] - a[1][2] * a[0][2])
        + a[0][2] * (a[0][1] * a[1][2] - a[1][1] * a[0][2]);
    // p(λ) = λ³ - c2 λ² + c1 λ - c0
    let tol = 1e-13 * c2.abs();
    let mut l = 0.0f64;
    for _ in 0..12 {
        let p = ((l - c2) * l + c1) * l - c0;
        let dp = (3.0 * l - 2.0 * c2) * l + c1;
        if dp.is_nan() || dp <= 0.0 {
            break;
        }
        let step = p / dp;
        l -= step;
        if step.abs() <= tol {
            return l;
        }
    }
    sym_eigenvalues(a)[0]
}

/// Lanes of [`smallest_eigenpairs`].
pub const EIGEN_LANES: usize = 8;
/// Newton steps every lane of [`smallest_eigenpairs`] takes (surface covariances settle in 2-4).
const BATCH_NEWTON_STEPS: usize = 6;

/// The smallest eigenvalue and its unit eigenvector of each of [`EIGEN_LANES`] symmetric 3x3
/// matrices `[xx, xy, xz, yy, yz, zz]`, lane-parallel so that it vectorises: a fixed number of
/// the Newton steps of [`sym_smallest_eigenvalue`], then the cross-product eigenvector of
/// [`sym_eigenvector`]. A lane whose last step is not below that function's tolerance, or whose
/// rows are degenerate, is redone by the scalar functions, so the answers are theirs.
#[must_use]
pub fn smallest_eigenpairs(m: &[[f64; 6]; EIGEN_LANES]) -> [(f64, [f64; 3]); EIGEN_LANES] {
    const L: usize = EIGEN_LANES;
    let col = |k: usize| -> [f64; L] { std::array::from_fn(|l| m[l][k]) };
    let (a00, a01, a02, a11, a12, a22) = (col(0), col(1), col(2), col(3), col(4), col(5));
    let (mut c2, mut c1, mut c0) = ([0.0f64; L], [0.0f64; L], [0.0f64; L]);
    for l in 0..L {
        c2[l] = a00[l] + a11[l] + a22[l];
        c1[l] = a00[l] * a11[l] - a01[l] * a01[l] + a00[l] * a22[l] - a02[l] * a02[l] + a11[l] * a22[l] - a12[l] * a12[l];
        c0[l] = a00[l] * (a11[l] * a22[l] - a12[l] * a12[l]) - a01[l] * (a01[l] * a22[l] - a12[l] * a02[l])
            + a02[l] * (a01[l] * a12[l] - a11[l] * a02[l]);
    }
    let mut lam = [0.0f64; L];
    let mut settled = [true; L];
    let mut last = [0.0f64; L];
    for _ in 0..BATCH_NEWTON_STEPS {
        for l in 0..L {
            let x = lam[l];
            let p = ((x - c2[l]) * x + c1[l]) * x - c0[l];
            let dp = (3.0 * x - 2.0 * c2[l]) * x + c1[l];
            // dp <= 0 (or NaN) leaves Newton's monotone regime: that lane is redone
            let good = dp > 0.0;
            let step = p / dp;
            let step = if good { step } else { 0.0 };
            settled[l] &= good;
            lam[l] -= step;
            last[l] = step;
        }
    }
    let mut vec = [[0.0f64; 3]; L];
    for l in 0..L {
        let x = lam[l];
        let r0 = [a00[l] - x, a01[l], a02[l]];
        let r1 = [a01[l], a11[l] - x, a12[l]];
        let r2 = [a02[l], a12[l], a22[l] - x];
        let (v0, v1, v2) = (cross(r0, r1), cross(r0, r2), cross(r1, r2));
        let (n0, n1, n2) = (dot(v0, v0), dot(v1, v1), dot(v2, v2));
        // the largest cross product, by selects
        let (v, n) = if n0 >= n1 && n0 >= n2 { (v0, n0) } else if n1 >= n2 { (v1, n1) } else { (v2, n2) };
        let s = n.sqrt();
        vec[l] = [v[0] / s, v[1] / s, v[2] / s];
        settled[l] &= n > 0.0 && last[l].abs() <= 1e-13 * c2[l].abs();
    }
    std::array::from_fn(|l| {
        if settled[l] {
            (lam[l], vec[l])
        } else {
            let a = [[a00[l], a01[l], a02[l]], [a01[l], a11[l], a12[l]], [a02[l], a12[l], a22[l]]];
            let x = sym_smallest_eigenvalue(&a);
            (x, sym_eigenvector(&a, x))
        }
    })
}

/// Unit eigenvector of symmetric `a` for eigenvalue `lambda` (largest cross product of the rows
/// of `a - lambda I`).
#[must_use]
pub fn sym_eigenvector(a: &[[f64; 3]; 3], lambda: f64) -> [f64; 3] {
    let r0 = [a[0][0] - lambda, a[0][1], a[0][2]];
    let r1 = [a[1][0], a[1][1] - lambda, a[1][2]];
    let r2 = [a[2][0], a[2][1], a[2][2] - lambda];
    let c = [cross(r0, r1), cross(r0, r2), cross(r1, r2)];
    let n = c.map(|v| dot(v, v));
    let best = if n[0] >= n[1] && n[0] >= n[2] { 0 } else if n[1] >= n[2] { 1 } else { 2 };
    if n[best] > 0.0 {
        let s = n[best].sqrt();
        return [c[best][0] / s, c[best][1] / s, c[best][2] / s];
    }
    // rank <= 1: any vector orthogonal to the largest row
    let rows = [r0, r1, r2];
    let rn = rows.map(|v| dot(v, v));
    let bi = if rn[0] >= rn[1] && rn[0] >= rn[2] { 0 } else if rn[1] >= rn[2] { 1 } else { 2 };
    if rn[bi] == 0.0 {
        return [0.0, 0.0, 1.0];
    }
    let r = rows[bi];
    let other = if r[0].abs() < 0.9 * rn[bi].sqrt() { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let v = cross(r, other);
    let s = dot(v, v).sqrt();
    [v[0] / s, v[1] / s, v[2] / s]
}

/// Cross product.
#[inline]
#[must_use]
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Dot product.
#[inline]
#[must_use]
pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigen_of_diagonal_and_rotated() {
        let a = [[3.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]];
        let e = sym_eigenvalues(&a);
        assert!((e[0] - 1.0).abs() < 1e-12 && (e[2] - 3.0).abs() < 1e-12);
        let v = sym_eigenvector(&a, e[0]);
        assert!((v[1].abs() - 1.0).abs() < 1e-12);
        assert!((sym_smallest_eigenvalue(&a) - 1.0).abs() < 1e-12);
        // random covariances, flat to isotropic: Newton agrees with the trigonometric roots
        let mut s = 42u64;
        let mut rnd = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; (s % 20001) as f64 / 10000.0 - 1.0 };
        for flat in [1e-4, 1e-2, 0.3, 1.0] {
            for _ in 0..200 {
                let pts: Vec<[f32; 3]> = (0..30).map(|_| [rnd() as f32, rnd() as f32, (flat * rnd()) as f32]).collect();
                let (_, c, _) = mean_and_covariance(pts.iter().copied());
                let (fast, exact) = (sym_smallest_eigenvalue(&c), sym_eigenvalues(&c)[0]);
                assert!((fast - exact).abs() <= 1e-10 * (c[0][0] + c[1][1] + c[2][2]), "{fast} vs {exact}");
            }
        }
        // the lane-parallel batch gives the scalar answers (flat to isotropic, and degenerate)
        let mut batch = [[0.0f64; 6]; EIGEN_LANES];
        for (k, flat) in [1e-4, 1e-2, 0.3, 1.0, 1e-4, 1e-2, 0.0, 1.0].into_iter().enumerate() {
            let pts: Vec<[f32; 3]> = (0..30).map(|_| [rnd() as f32, rnd() as f32, (flat * rnd()) as f32]).collect();
            let (_, c, _) = mean_and_covariance(pts.iter().copied());
            batch[k] = [c[0][0], c[0][1], c[0][2], c[1][1], c[1][2], c[2][2]];
        }
        batch[5] = [0.0; 6];
        for (k, (l, v)) in smallest_eigenpairs(&batch).into_iter().enumerate() {
            let b = batch[k];
            let a = [[b[0], b[1], b[2]], [b[1], b[3], b[4]], [b[2], b[4], b[5]]];
            let (want, wv) = (sym_smallest_eigenvalue(&a), sym_eigenvector(&a, sym_smallest_eigenvalue(&a)));
            assert!((l - want).abs() <= 1e-12 * (b[0] + b[3] + b[5]).max(1e-300), "lane {k}: {l} vs {want}");
            assert!(dot(v, wv).abs() > 1.0 - 1e-9, "lane {k}: {v:?} vs {wv:?}");
        }
        // plane z = 0.1 x: normal ~ (-0.1, 0, 1)
        let pts: Vec<[f32; 3]> = (0..100).map(|i| { let x = (i % 10) as f32 * 0.01; let y = (i / 10) as f32 * 0.01; [x, y, 0.1 * x] }).collect();
        let (_, c, _) = mean_and_covariance(pts.iter().copied());
        let e = sym_eigenvalues(&c);
        let n = sym_eigenvector(&c, e[0]);
        let expect = [-0.1 / 1.01f64.sqrt(), 0.0, 1.0 / 1.01f64.sqrt()];
        assert!(dot(n, expect).abs() > 1.0 - 1e-9, "{n:?}");
    }
}
