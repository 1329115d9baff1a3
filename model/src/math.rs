//! Scalar f32 functions that `core` lacks on a `no_std` target: `atan2` and `sqrt`, for
//! the leg inverse kinematics ([`crate::stance`]) and for the firmware, which uses these
//! same ones. Total functions: every input, NaN included, gives an answer.

use core::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// `atan(z)` for `|z| <= 1`: Abramowitz & Stegun 4.4.49, polynomial error 2e-8 rad, so the
/// f32 result is good to a few 1e-8 rad (rounding dominates).
#[inline]
fn atan_unit(z: f32) -> f32 {
    // The published coefficients, kept as printed.
    #[allow(clippy::excessive_precision)]
    const A: [f32; 8] = [
        -0.333_331_452_8,
        0.199_935_508_5,
        -0.142_088_994_4,
        0.106_562_639_3,
        -0.075_289_640_0,
        0.042_909_613_8,
        -0.016_165_736_7,
        0.002_866_225_7,
    ];
    let z2 = z * z;
    // Horner from the highest coefficient down.
    let mut p = 0.0f32;
    for &a in A.iter().rev() {
        p = p * z2 + a;
    }
    z + z * z2 * p
}

/// Four-quadrant arctangent of `y / x` (rad), in `[-pi, pi]`, good to about 1e-7 rad
/// (see the tests: the bound is 1e-5). `atan2(0, 0) = 0`; NaN in gives NaN out.
#[inline]
pub fn atan2(y: f32, x: f32) -> f32 {
    if y.is_nan() || x.is_nan() {
        return f32::NAN;
    }
    let (ax, ay) = (x.abs(), y.abs());
    if ax == 0.0 && ay == 0.0 {
        return 0.0;
    }
    // Fold into the first octant: the angle of (max, min) is atan(min/max) in [0, pi/4].
    let base = if ax >= ay {
        if ax.is_infinite() {
            // ay is finite or infinite too; inf/inf gives pi/4.
            if ay.is_infinite() {
                FRAC_PI_4
            } else {
                0.0
            }
        } else {
            atan_unit(ay / ax)
        }
    } else if ay.is_infinite() {
        FRAC_PI_2
    } else {
        FRAC_PI_2 - atan_unit(ax / ay)
    };
    let quadrant = if x < 0.0 { PI - base } else { base };
    if y < 0.0 || (y == 0.0 && y.is_sign_negative()) {
        -quadrant
    } else {
        quadrant
    }
}

/// Square root for `x >= 0`, to about one ulp: an exponent-halving bit guess and three
/// Newton steps. Negative inputs and NaN give NaN; `+inf` gives `+inf`.
#[inline]
pub fn sqrt(x: f32) -> f32 {
    if x.is_nan() || x < 0.0 {
        return f32::NAN;
    }
    if x == 0.0 || x.is_infinite() {
        return x;
    }
    // Subnormals: scale up by 2^24 (exact), root, scale back by 2^12.
    if x < f32::MIN_POSITIVE {
        return sqrt(x * 16_777_216.0) * (1.0 / 4096.0);
    }
    // Halving the biased exponent gives a guess within 6% of the root.
    let mut r = f32::from_bits((x.to_bits() >> 1).wrapping_add(0x1fbd_1df5));
    for _ in 0..3 {
        r = 0.5 * (r + x / r);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atan2_accuracy_on_a_dense_circle_and_radii() {
        let mut worst = 0.0f64;
        for i in 0..200_000u32 {
            let t = -core::f64::consts::PI + (i as f64) * (2.0 * core::f64::consts::PI / 200_000.0);
            for r in [1e-6f64, 1e-2, 1.0, 9.81, 1e4] {
                let (y, x) = ((r * t.sin()) as f32, (r * t.cos()) as f32);
                let exact = (y as f64).atan2(x as f64);
                let err = (atan2(y, x) as f64 - exact).abs();
                worst = worst.max(err);
            }
        }
        assert!(worst < 1e-5, "atan2 worst error {worst:e}");
        assert!(worst < 5e-7, "atan2 worst error {worst:e}");
    }

    #[test]
    fn atan2_special_values() {
        assert_eq!(atan2(0.0, 0.0), 0.0);
        assert!(atan2(f32::NAN, 1.0).is_nan());
        assert!(atan2(1.0, f32::NAN).is_nan());
        assert!((atan2(1.0, 0.0) - FRAC_PI_2).abs() < 1e-7);
        assert!((atan2(-1.0, 0.0) + FRAC_PI_2).abs() < 1e-7);
        assert!((atan2(0.0, -1.0) - PI).abs() < 1e-7);
        assert!((atan2(-0.0, -1.0) + PI).abs() < 1e-7);
        assert!((atan2(f32::INFINITY, f32::INFINITY) - FRAC_PI_4).abs() < 1e-7);
        assert!((atan2(1.0, f32::NEG_INFINITY) - PI).abs() < 1e-7);
        assert!((atan2(f32::NEG_INFINITY, 3.0) + FRAC_PI_2).abs() < 1e-7);
    }

    #[test]
    fn sqrt_accuracy() {
        let mut x = 1e-44f32;
        while x < 1e38 {
            let e = (x as f64).sqrt();
            let rel = ((sqrt(x) as f64) - e).abs() / e;
            assert!(rel < 3e-7, "sqrt({x}) rel err {rel:e}");
            x *= 1.37;
        }
        assert!(sqrt(-1.0).is_nan());
        assert!(sqrt(f32::NAN).is_nan());
        assert_eq!(sqrt(0.0), 0.0);
        assert_eq!(sqrt(f32::INFINITY), f32::INFINITY);
    }
}
