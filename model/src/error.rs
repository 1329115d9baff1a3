//! The one error type of the crate.

/// A physical parameter, as named in [`crate::Params`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[allow(missing_docs)] // the variants are the field names of `Params`
pub enum ParamName {
    M0,
    M1,
    M2,
    R0,
    R1,
    R2,
    L1,
    L2,
    G,
}

/// Which kind of input carried a NaN or an infinity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum InputKind {
    /// Generalised positions `q`.
    Position,
    /// Generalised velocities `q'`.
    Velocity,
    /// Generalised accelerations `q''` (inverse dynamics).
    Acceleration,
    /// Joint moments `M`.
    JointTorque,
    /// Foot forces `F`.
    FootForce,
    /// An extra generalised force added to the right-hand side (N, N m).
    GeneralizedForce,
    /// The integrator's step `dt`, or contact parameters.
    Step,
}

/// Everything that can go wrong in the model. No function of this crate panics;
/// each returns one of these instead, and never a NaN.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ModelError {
    /// A physical parameter is non-finite, non-positive or above
    /// [`crate::Params::MAX_VALUE`], or a centre of mass lies beyond the end of its segment
    /// (`r1 > l1`, `r2 > l2`).
    InvalidParameter(ParamName),
    /// A NaN or an infinity in an input.
    NonFiniteInput(InputKind),
    /// A pivot of the LDL^T factorisation was not positive: the mass matrix is not
    /// positive definite at this state (index of the pivot, in elimination order).
    NotPositiveDefinite(u8),
    /// The computation overflowed: the result would not be finite.
    NonFiniteResult,
    /// No pose of the leg puts its foot at the target (inverse kinematics, or a stance
    /// taller than the leg).
    OutOfReach,
}

impl core::fmt::Display for ModelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ModelError::InvalidParameter(p) => write!(
                f,
                "invalid parameter {p:?}: must be finite and positive, with r1 <= l1 and r2 <= l2"
            ),
            ModelError::NonFiniteInput(k) => write!(f, "non-finite input ({k:?})"),
            ModelError::NotPositiveDefinite(i) => {
                write!(f, "mass matrix not positive definite (pivot {i})")
            }
            ModelError::NonFiniteResult => write!(f, "result is not finite"),
            ModelError::OutOfReach => write!(f, "target out of the leg's reach"),
        }
    }
}

impl core::error::Error for ModelError {}

/// `true` when every value is finite. Branch-free: `v * 0` is `0` for finite `v` and NaN
/// for NaN or +-inf, so the sum is NaN exactly when one input is not finite.
#[inline(always)]
pub(crate) fn all_finite(values: &[f32]) -> bool {
    let mut acc = 0.0f32;
    for &v in values {
        acc += v * 0.0;
    }
    acc == 0.0
}

/// The sum of the values: NaN and infinities propagate through it, so it is finite only
/// if every value is (a non-finite sum of finite values, from overflow, is possible).
#[inline(always)]
pub(crate) fn sum_of(values: &[f32]) -> f32 {
    // From -0.0, the identity of +, so that no add is spent on it.
    values.iter().fold(-0.0, |acc, &v| acc + v)
}
