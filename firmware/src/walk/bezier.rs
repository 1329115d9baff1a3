//! Degree-5 Bezier polynomials on `s in [0, 1]`: value and first two derivatives in `s`,
//! evaluated with constant indices only (no bounds check can fail).

/// Coefficients of one degree-5 polynomial.
pub type Coeffs = [f32; 6];

/// `[h(s), dh/ds, d^2h/ds^2]` of the Bezier polynomial with coefficients `c`. `s` is not
/// clamped here: the caller clamps the phase.
pub fn eval(c: &Coeffs, s: f32) -> [f32; 3] {
    let [c0, c1, c2, c3, c4, c5] = *c;
    let t = 1.0 - s;
    // Bernstein bases of degrees 5, 4 and 3.
    let (s2, t2) = (s * s, t * t);
    let (s3, t3) = (s2 * s, t2 * t);
    let (s4, t4) = (s3 * s, t3 * t);
    let value = t4 * t * c0
        + 5.0 * t4 * s * c1
        + 10.0 * t3 * s2 * c2
        + 10.0 * t2 * s3 * c3
        + 5.0 * t * s4 * c4
        + s4 * s * c5;
    // First differences, times the degree.
    let [d0, d1, d2, d3, d4] = [c1 - c0, c2 - c1, c3 - c2, c4 - c3, c5 - c4];
    let first =
        5.0 * (t4 * d0 + 4.0 * t3 * s * d1 + 6.0 * t2 * s2 * d2 + 4.0 * t * s3 * d3 + s4 * d4);
    let [e0, e1, e2, e3] = [d1 - d0, d2 - d1, d3 - d2, d4 - d3];
    let second = 20.0 * (t3 * e0 + 3.0 * t2 * s * e1 + 3.0 * t * s2 * e2 + s3 * e3);
    [value, first, second]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_are_the_end_coefficients_and_slopes() {
        let c = [0.3, -1.2, 0.8, 2.0, -0.5, 0.1];
        let [v0, d0, _] = eval(&c, 0.0);
        let [v1, d1, _] = eval(&c, 1.0);
        assert!((v0 - 0.3).abs() < 1e-6 && (v1 - 0.1).abs() < 1e-6);
        assert!((d0 - 5.0 * (-1.5)).abs() < 1e-5);
        assert!((d1 - 5.0 * 0.6).abs() < 1e-5);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let c = [0.3, -1.2, 0.8, 2.0, -0.5, 0.1];
        for i in 1..20 {
            let s = i as f32 / 20.0;
            let h = 1e-3;
            let [_, d1, d2] = eval(&c, s);
            let [vp, d1p, _] = eval(&c, s + h);
            let [vm, d1m, _] = eval(&c, s - h);
            assert!(((vp - vm) / (2.0 * h) - d1).abs() < 2e-3, "d1 at {s}");
            assert!(((d1p - d1m) / (2.0 * h) - d2).abs() < 2e-2, "d2 at {s}");
        }
    }
}
