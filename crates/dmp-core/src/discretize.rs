//! Exact discretisation of the linear transformation system.
//!
//! Written in the error `e = x − g` and the scaled velocity `v = τ ẋ`, both DMP forms are the
//! linear system `τ ė = v`, `τ v̇ = −K e − D v + u(t)` driven by a forcing input `u(t)`. Between two
//! samples `u` is taken as linear (first-order hold), and the system is integrated exactly by a
//! matrix exponential. There is then no step-size error in the dynamics themselves, only the
//! interpolation of `u`, which is what lets a reproduction match the demonstration to microns
//! (explicit Runge–Kutta with a forcing term sampled at the wrong time loses two orders).

/// One exact step of length `h`: `z⁺ = Φ z + γ₀ u₀ + γ₁ u₁`, with `z = (e, v)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// State transition `Φ = exp(A h)` (row-major 2 × 2).
    pub phi: [[f64; 2]; 2],
    /// Input weight of `u` at the step start.
    pub gamma0: [f64; 2],
    /// Input weight of `u` at the step end.
    pub gamma1: [f64; 2],
}

impl Step {
    /// Discretises for stiffness `k`, damping `d`, duration `tau` (s) and step `h` (s).
    #[must_use]
    pub fn new(k: f64, d: f64, tau: f64, h: f64) -> Self {
        // Augmented generator of (e, v, u, u̇): exp(M h) holds Φ and both hold integrals.
        let mut m = [[0.0; 4]; 4];
        m[0][1] = h / tau;
        m[1][0] = -k * h / tau;
        m[1][1] = -d * h / tau;
        m[1][2] = h / tau;
        m[2][3] = 1.0;
        let e = expm4(&m);
        // With w = (u₁ − u₀) as the scaled slope: z⁺ = Φ z + E[·][2] u₀ + E[·][3] (u₁ − u₀).
        Self {
            phi: [[e[0][0], e[0][1]], [e[1][0], e[1][1]]],
            gamma0: [e[0][2] - e[0][3], e[1][2] - e[1][3]],
            gamma1: [e[0][3], e[1][3]],
        }
    }

    /// Advances `(e, v)` by one step with input `u0` at its start and `u1` at its end.
    #[inline]
    #[must_use]
    pub fn advance(&self, e: f64, v: f64, u0: f64, u1: f64) -> (f64, f64) {
        (
            self.phi[0][0] * e + self.phi[0][1] * v + self.gamma0[0] * u0 + self.gamma1[0] * u1,
            self.phi[1][0] * e + self.phi[1][1] * v + self.gamma0[1] * u0 + self.gamma1[1] * u1,
        )
    }
}

fn matmul4(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut c = [[0.0; 4]; 4];
    for i in 0..4 {
        for k in 0..4 {
            for j in 0..4 {
                c[i][j] += a[i][k] * b[k][j];
            }
        }
    }
    c
}

/// Matrix exponential of a 4 × 4 matrix by scaling and squaring with a Taylor series.
fn expm4(m: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let norm = m.iter().map(|row| row.iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max);
    // Scale so ‖M / 2^s‖ ≤ 1/2; 18 Taylor terms are then exact to rounding.
    let squarings = if norm > 0.5 { (norm / 0.5).log2().ceil() as i32 } else { 0 };
    let scale = 0.5_f64.powi(squarings);
    let mut a = *m;
    for row in &mut a {
        for x in row.iter_mut() {
            *x *= scale;
        }
    }
    let mut result = [[0.0; 4]; 4];
    let mut term = [[0.0; 4]; 4];
    for i in 0..4 {
        result[i][i] = 1.0;
        term[i][i] = 1.0;
    }
    for n in 1..=18 {
        term = matmul4(&term, &a);
        let inv = 1.0 / n as f64;
        for i in 0..4 {
            for j in 0..4 {
                term[i][j] *= inv;
                result[i][j] += term[i][j];
            }
        }
    }
    for _ in 0..squarings {
        result = matmul4(&result, &result);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference by tiny explicit RK4 steps of the continuous system with linear u.
    fn reference(k: f64, d: f64, tau: f64, h: f64, z: (f64, f64), u0: f64, u1: f64) -> (f64, f64) {
        let f = |t: f64, e: f64, v: f64| {
            let u = u0 + (u1 - u0) * t / h;
            (v / tau, (-k * e - d * v + u) / tau)
        };
        let (mut e, mut v) = z;
        let n = 20_000;
        let dt = h / n as f64;
        for i in 0..n {
            let t = i as f64 * dt;
            let k1 = f(t, e, v);
            let k2 = f(t + dt / 2.0, e + dt / 2.0 * k1.0, v + dt / 2.0 * k1.1);
            let k3 = f(t + dt / 2.0, e + dt / 2.0 * k2.0, v + dt / 2.0 * k2.1);
            let k4 = f(t + dt, e + dt * k3.0, v + dt * k3.1);
            e += dt / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            v += dt / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        }
        (e, v)
    }

    #[test]
    fn matches_fine_integration() {
        for &(k, tau, h) in &[(100.0, 10.0, 0.01), (100.0, 1.0, 0.05), (400.0, 0.5, 0.2)] {
            let d = 2.0 * f64::sqrt(k);
            let step = Step::new(k, d, tau, h);
            let got = step.advance(0.3, -1.2, 5.0, 7.5);
            let want = reference(k, d, tau, h, (0.3, -1.2), 5.0, 7.5);
            assert!((got.0 - want.0).abs() < 1e-10, "{got:?} vs {want:?}");
            assert!((got.1 - want.1).abs() < 1e-10, "{got:?} vs {want:?}");
        }
    }
}
