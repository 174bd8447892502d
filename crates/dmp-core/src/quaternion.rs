//! Unit quaternions `(w, x, y, z)` and their log/exp maps, as used by Cartesian DMPs.

/// A quaternion `w + xi + yj + zk`, stored `[w, x, y, z]`.
pub type Quat = [f64; 4];

/// Hamilton product `a ∘ b`.
#[must_use]
#[inline]
pub fn mul(a: &Quat, b: &Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Conjugate (the inverse of a unit quaternion).
#[must_use]
#[inline]
pub fn conj(q: &Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

/// Euclidean norm.
#[must_use]
pub fn norm(q: &Quat) -> f64 {
    (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt()
}

/// Unit quaternion scaled to norm 1.
#[must_use]
pub fn normalize(q: &Quat) -> Quat {
    let n = norm(q);
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// `2 log(q)`: the rotation vector (axis × angle, radians) of a unit quaternion, taking the
/// shorter way round (q and −q are the same rotation).
#[must_use]
pub fn rotation_vector(q: &Quat) -> [f64; 3] {
    let q = if q[0] < 0.0 { [-q[0], -q[1], -q[2], -q[3]] } else { *q };
    let v = (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if v < 1e-15 {
        return [2.0 * q[1], 2.0 * q[2], 2.0 * q[3]];
    }
    let angle = 2.0 * v.atan2(q[0]);
    [angle * q[1] / v, angle * q[2] / v, angle * q[3] / v]
}

/// `exp(r / 2)`: the unit quaternion of rotation vector `r` (radians).
#[must_use]
pub fn from_rotation_vector(r: &[f64; 3]) -> Quat {
    let angle = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    if angle < 1e-15 {
        return normalize(&[1.0, 0.5 * r[0], 0.5 * r[1], 0.5 * r[2]]);
    }
    let (s, c) = (0.5 * angle).sin_cos();
    [c, s * r[0] / angle, s * r[1] / angle, s * r[2] / angle]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_exp_round_trip() {
        let r = [0.3, -1.1, 0.7];
        let back = rotation_vector(&from_rotation_vector(&r));
        for k in 0..3 {
            assert!((back[k] - r[k]).abs() < 1e-12);
        }
    }

    #[test]
    fn product_with_conjugate_is_identity() {
        let q = normalize(&[0.4, 0.1, -0.7, 0.2]);
        let id = mul(&q, &conj(&q));
        assert!((id[0] - 1.0).abs() < 1e-12 && id[1].abs() < 1e-12);
    }
}
