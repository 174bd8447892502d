//! Finite-difference derivatives on non-uniform time stamps.

/// First derivative of each column of `y` (row-major `n × dims`) at the time stamps `t`,
/// second-order accurate on non-uniform grids (three-point Lagrange formulas, one-sided at the
/// ends). Requires `n ≥ 3` and strictly increasing `t` (checked by the caller).
#[must_use]
pub fn gradient(t: &[f64], y: &[f64], dims: usize) -> Vec<f64> {
    let n = t.len();
    let mut out = vec![0.0; n * dims];
    for i in 0..n {
        // Stencil: the three points around i (shifted inwards at the ends).
        let c = i.clamp(1, n - 2);
        let (t0, t1, t2) = (t[c - 1], t[c], t[c + 1]);
        let x = t[i];
        // Derivatives of the Lagrange basis polynomials at x.
        let l0 = ((x - t1) + (x - t2)) / ((t0 - t1) * (t0 - t2));
        let l1 = ((x - t0) + (x - t2)) / ((t1 - t0) * (t1 - t2));
        let l2 = ((x - t0) + (x - t1)) / ((t2 - t0) * (t2 - t1));
        for d in 0..dims {
            out[i * dims + d] =
                l0 * y[(c - 1) * dims + d] + l1 * y[c * dims + d] + l2 * y[(c + 1) * dims + d];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_for_quadratics_on_uneven_grid() {
        let t = [0.0, 0.1, 0.25, 0.3, 0.7, 1.0];
        let y: Vec<f64> = t.iter().map(|&x| 3.0 * x * x - 2.0 * x + 1.0).collect();
        let g = gradient(&t, &y, 1);
        for (i, &x) in t.iter().enumerate() {
            assert!((g[i] - (6.0 * x - 2.0)).abs() < 1e-12);
        }
    }
}
