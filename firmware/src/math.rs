//! Scalar f32 helpers that `core` lacks on a `no_std` target: `atan2`, `sqrt` (the
//! model's, which its leg inverse kinematics uses too) and a NaN-safe clamp. Total
//! functions: every input, NaN included, gives an answer.

pub use biped_model::math::{atan2, sqrt};

/// `x` limited to `[lo, hi]`. Unlike `f32::clamp` it never panics (on `lo > hi` it returns
/// `hi` or `lo`), and a NaN `x` gives `lo`, so a NaN never passes a limiter.
#[inline]
pub fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    if x >= lo {
        if x <= hi {
            x
        } else {
            hi
        }
    } else {
        lo
    }
}

/// `x` limited to `[-limit, limit]` (NaN gives `-limit`, see [`clamp`]).
#[inline]
pub fn clamp_abs(x: f32, limit: f32) -> f32 {
    clamp(x, -limit, limit)
}

/// `true` if `x` is finite and `|x| <= limit`.
#[inline]
pub fn within(x: f32, limit: f32) -> bool {
    x.is_finite() && x.abs() <= limit
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_never_passes_nan() {
        assert_eq!(clamp(f32::NAN, -1.0, 1.0), -1.0);
        assert_eq!(clamp(2.0, -1.0, 1.0), 1.0);
        assert_eq!(clamp(0.5, 1.0, -1.0), 1.0);
        assert!(!within(f32::INFINITY, 1e9));
    }
}
