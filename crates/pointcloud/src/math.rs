//! Small dense linear algebra: 3x3 covariance, symmetric eigen-decomposition (PCL's `eigen33`
//! approach: analytic roots, eigenvector from row cross products), in f64.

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
        // plane z = 0.1 x: normal ~ (-0.1, 0, 1)
        let pts: Vec<[f32; 3]> = (0..100).map(|i| { let x = (i % 10) as f32 * 0.01; let y = (i / 10) as f32 * 0.01; [x, y, 0.1 * x] }).collect();
        let (_, c, _) = mean_and_covariance(pts.iter().copied());
        let e = sym_eigenvalues(&c);
        let n = sym_eigenvector(&c, e[0]);
        let expect = [-0.1 / 1.01f64.sqrt(), 0.0, 1.0 / 1.01f64.sqrt()];
        assert!(dot(n, expect).abs() > 1.0 - 1e-9, "{n:?}");
    }
}
