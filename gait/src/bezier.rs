//! Bezier polynomials on `s in [0, 1]` and their first two derivatives.

use crate::real::Real;

/// The polynomials' degree: degree 5, as FROST's RABBIT example (6 coefficients).
pub const DEGREE: usize = 5;
/// Coefficients per polynomial.
pub const COEFFS: usize = DEGREE + 1;

const BINOMIAL: [[f64; COEFFS]; COEFFS] = [
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [1.0, 2.0, 1.0, 0.0, 0.0, 0.0],
    [1.0, 3.0, 3.0, 1.0, 0.0, 0.0],
    [1.0, 4.0, 6.0, 4.0, 1.0, 0.0],
    [1.0, 5.0, 10.0, 10.0, 5.0, 1.0],
];

/// `sum_k C(n, k) s^k (1 - s)^(n - k) c_k` for the first `n + 1` entries of `c`.
fn bernstein<R: Real>(c: &[R], n: usize, s: R) -> R {
    let t = R::ONE - s;
    let mut out = R::ZERO;
    for (k, ck) in c.iter().enumerate().take(n + 1) {
        let mut w = R::of(BINOMIAL[n][k]);
        for _ in 0..k {
            w *= s;
        }
        for _ in 0..n - k {
            w *= t;
        }
        out += w * *ck;
    }
    out
}

/// The value, first and second derivative with respect to `s` of the Bezier polynomial
/// with coefficients `c`.
pub fn eval<R: Real>(c: &[R; COEFFS], s: R) -> [R; 3] {
    let n = R::of(DEGREE as f64);
    let d1: [R; DEGREE] = core::array::from_fn(|k| n * (c[k + 1] - c[k]));
    let d2: [R; DEGREE - 1] = core::array::from_fn(|k| (n - R::ONE) * (d1[k + 1] - d1[k]));
    [
        bernstein(c, DEGREE, s),
        bernstein(&d1, DEGREE - 1, s),
        bernstein(&d2, DEGREE - 2, s),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        let c = [0.3, -1.2, 0.8, 2.0, -0.5, 0.1];
        for i in 0..=20 {
            let s = i as f64 / 20.0;
            let h = 1e-5;
            let [_, d1, d2] = eval(&c, s);
            let [vp, d1p, _] = eval(&c, s + h);
            let [vm, d1m, _] = eval(&c, s - h);
            assert!(((vp - vm) / (2.0 * h) - d1).abs() < 1e-7, "d1 at {s}");
            assert!(((d1p - d1m) / (2.0 * h) - d2).abs() < 1e-6, "d2 at {s}");
        }
        // Ends: the first and last coefficients, and the end slopes 5 (c1 - c0), 5 (c5 - c4).
        let [v0, d0, _] = eval(&c, 0.0);
        let [v1, d1, _] = eval(&c, 1.0);
        assert!((v0 - c[0]).abs() < 1e-15 && (v1 - c[5]).abs() < 1e-15);
        assert!((d0 - 5.0 * (c[1] - c[0])).abs() < 1e-12);
        assert!((d1 - 5.0 * (c[5] - c[4])).abs() < 1e-12);
    }
}
