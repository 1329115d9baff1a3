//! Trigonometric backends and the shared trigonometric terms of a state.
//!
//! The dynamics need sin and cos of 11 angles; [`TrigTerms::new`] evaluates five of them
//! (`alpha`, `betaL`, `betaR`, `gammaL`, `gammaR`) with the backend and builds the six
//! compound angles with angle-sum identities, which cost a few multiplies each.
//!
//! Backends implement [`Trig`]:
//! - [`Minimax`]: f32-only range reduction plus minimax polynomials, always available,
//!   no dependency. Accurate to a few ulp over the whole f32 range and cheap on an FPU
//!   without f64: the embedded choice.
//! - `Libm` (feature `libm`): the `libm` crate. Accurate, but `sinf` computes in f64,
//!   which a Cortex-M4F does in software.
//! - `Micromath` (feature `micromath`): fast approximations good to about 2e-3.
//!
//! [`DefaultTrig`], what [`crate::Model::new`] uses, is always [`Minimax`]. The features
//! `libm` and `micromath` only add their backends' types: enabling one anywhere in a build
//! changes nothing for code that did not ask for it, so `Model::new` means the same
//! function in every crate and every build. Code that means another backend names it,
//! e.g. `Model::<Libm>::with_trig(params)`.

pub(crate) mod minimax;

pub use minimax::Minimax;

use crate::types::{idx, Coords};

/// A scalar sine-and-cosine routine.
pub trait Trig {
    /// `(sin x, cos x)` for `x` in radians.
    fn sin_cos(x: f32) -> (f32, f32);

    /// `(sin, cos)` of five angles, each bit for bit [`Trig::sin_cos`] of its argument:
    /// the five of [`TrigTerms::new`]. A backend may evaluate them side by side in vector
    /// registers; the default calls [`Trig::sin_cos`] five times.
    #[inline(always)]
    fn sin_cos_5(x: [f32; 5]) -> [(f32, f32); 5] {
        // Five plain calls, not `x.map`: through that the forward dynamics with the
        // micromath backend were 12% slower on x86-64.
        [
            Self::sin_cos(x[0]),
            Self::sin_cos(x[1]),
            Self::sin_cos(x[2]),
            Self::sin_cos(x[3]),
            Self::sin_cos(x[4]),
        ]
    }
}

/// Backend on the `libm` crate.
#[cfg(feature = "libm")]
#[derive(Debug, Clone, Copy, Default)]
pub struct Libm;

#[cfg(feature = "libm")]
impl Trig for Libm {
    #[inline]
    fn sin_cos(x: f32) -> (f32, f32) {
        libm::sincosf(x)
    }
}

/// Backend on the `micromath` crate (good to about 2e-3 only). Arguments with
/// `|x| >= 2^13`, NaN and infinities go to [`Minimax`].
#[cfg(feature = "micromath")]
#[derive(Debug, Clone, Copy, Default)]
pub struct Micromath;

#[cfg(feature = "micromath")]
impl Trig for Micromath {
    #[inline]
    fn sin_cos(x: f32) -> (f32, f32) {
        // micromath reduces through an `as i32` conversion, which saturates: beyond about
        // 1e10 its results leave [-1, 1] and reach infinity, and its error grows long
        // before that. Minimax reduces exactly at any size.
        // Computed unconditionally and replaced in the rare case, as in Minimax: the
        // common case stays one straight line (see `minimax::sin_cos`).
        let mut sc = (micromath::F32Ext::sin(x), micromath::F32Ext::cos(x));
        if x.to_bits() & 0x7fff_ffff >= MICROMATH_LIMIT_BITS {
            sc = micromath_out_of_range(x);
        }
        sc
    }
}

/// `|x|` from this bit pattern on (2^13, and every NaN and infinity) goes to [`Minimax`].
#[cfg(feature = "micromath")]
const MICROMATH_LIMIT_BITS: u32 = 0x4600_0000;

/// [`Micromath`] beyond its range: out of line, so that the common path is one compare.
#[cfg(feature = "micromath")]
#[cold]
#[inline(never)]
fn micromath_out_of_range(x: f32) -> (f32, f32) {
    Minimax::sin_cos(x)
}

/// The backend [`crate::Model::new`] uses: always [`Minimax`], whatever features are on
/// (see the module docs).
pub type DefaultTrig = Minimax;

/// Sine and cosine of one angle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SinCos {
    /// Sine.
    pub sin: f32,
    /// Cosine.
    pub cos: f32,
}

impl SinCos {
    /// `sin`, `cos` of `a + b`.
    #[inline(always)]
    pub fn plus(self, b: SinCos) -> SinCos {
        SinCos {
            sin: self.sin * b.cos + self.cos * b.sin,
            cos: self.cos * b.cos - self.sin * b.sin,
        }
    }

    /// `sin`, `cos` of `a - b`.
    #[inline(always)]
    pub fn minus(self, b: SinCos) -> SinCos {
        SinCos {
            sin: self.sin * b.cos - self.cos * b.sin,
            cos: self.cos * b.cos + self.sin * b.sin,
        }
    }
}

/// Sines and cosines of every angle the dynamics use, for one configuration `q`.
///
/// The absolute segment angles (clockwise from the vertical) are `alpha` for the torso,
/// `alpha - beta` for a thigh and `alpha - beta + gamma` for a shank.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TrigTerms {
    /// `alpha`.
    pub alpha: SinCos,
    /// `betaL`.
    pub beta_l: SinCos,
    /// `betaR`.
    pub beta_r: SinCos,
    /// `gammaL`.
    pub gamma_l: SinCos,
    /// `gammaR`.
    pub gamma_r: SinCos,
    /// `alpha - betaL`: left thigh.
    pub thigh_l: SinCos,
    /// `alpha - betaR`: right thigh.
    pub thigh_r: SinCos,
    /// `alpha - betaL + gammaL`: left shank.
    pub shank_l: SinCos,
    /// `alpha - betaR + gammaR`: right shank.
    pub shank_r: SinCos,
    /// `betaL - gammaL`.
    pub beta_gamma_l: SinCos,
    /// `betaR - gammaR`.
    pub beta_gamma_r: SinCos,
}

impl TrigTerms {
    /// The number of angles, [`TrigTerms::to_array`]'s length.
    pub const LEN: usize = 11;

    /// Every term, in the fields' order (`alpha`, `beta_l`, `beta_r`, `gamma_l`,
    /// `gamma_r`, `thigh_l`, `thigh_r`, `shank_l`, `shank_r`, `beta_gamma_l`,
    /// `beta_gamma_r`): the one list of them, for checks, comparisons and logs.
    #[inline(always)]
    pub fn to_array(&self) -> [SinCos; Self::LEN] {
        let t = self;
        [
            t.alpha,
            t.beta_l,
            t.beta_r,
            t.gamma_l,
            t.gamma_r,
            t.thigh_l,
            t.thigh_r,
            t.shank_l,
            t.shank_r,
            t.beta_gamma_l,
            t.beta_gamma_r,
        ]
    }

    /// Every term by mutable reference, in [`TrigTerms::to_array`]'s order.
    pub fn each_mut(&mut self) -> [&mut SinCos; Self::LEN] {
        let t = self;
        [
            &mut t.alpha,
            &mut t.beta_l,
            &mut t.beta_r,
            &mut t.gamma_l,
            &mut t.gamma_r,
            &mut t.thigh_l,
            &mut t.thigh_r,
            &mut t.shank_l,
            &mut t.shank_r,
            &mut t.beta_gamma_l,
            &mut t.beta_gamma_r,
        ]
    }

    /// Five backend evaluations and six angle sums.
    #[inline]
    pub fn new<T: Trig>(q: &Coords) -> TrigTerms {
        Self::new_scalar::<T>(q)
    }

    /// [`TrigTerms::new`]'s body, always inlined into it (as the integrators' callers have
    /// it inlined into them).
    #[inline(always)]
    fn new_scalar<T: Trig>(q: &Coords) -> TrigTerms {
        let sc = |x: f32| {
            let (sin, cos) = T::sin_cos(x);
            SinCos { sin, cos }
        };
        Self::from_joint_angles(
            sc(q[idx::ALPHA]),
            sc(q[idx::BETA_L]),
            sc(q[idx::BETA_R]),
            sc(q[idx::GAMMA_L]),
            sc(q[idx::GAMMA_R]),
        )
    }

    /// [`TrigTerms::new`] (the same bits) with the five evaluations through
    /// [`Trig::sin_cos_5`], always inlined into [`crate::Model::forward_dynamics`]: the terms
    /// stay in registers, and the ones the dynamics do not use are never computed.
    ///
    /// Only there: `sin_cos_5` of `Minimax` on x86-64 loads the four joint angles as one
    /// vector, which is quicker where the state has been in memory a while, but stalls on
    /// a state whose coordinates were stored one by one just before (a store cannot be
    /// forwarded to a wider load), as the integrators' stage states are: the simulator's
    /// plant (`step_with_body_contact`, through `TrigTerms::new`) was 3% slower with it.
    #[inline(always)]
    pub(crate) fn new_inline<T: Trig>(q: &Coords) -> TrigTerms {
        // Elsewhere the five scalar calls as they were: through the arrays of `sin_cos_5`
        // the M4F's forward dynamics took 32 more instructions (804 against 771).
        if cfg!(not(target_arch = "x86_64")) {
            return Self::new_scalar::<T>(q);
        }
        let [a, bl, br, gl, gr] = T::sin_cos_5([
            q[idx::ALPHA],
            q[idx::BETA_L],
            q[idx::BETA_R],
            q[idx::GAMMA_L],
            q[idx::GAMMA_R],
        ]);
        let sc = |(sin, cos): (f32, f32)| SinCos { sin, cos };
        Self::from_joint_angles(sc(a), sc(bl), sc(br), sc(gl), sc(gr))
    }

    /// The terms of the same joint angles with the torso at the angle whose sine and
    /// cosine are `alpha`: the joints' own terms are kept and the sums made again, so the
    /// result is bit for bit [`TrigTerms::new`] of `q` with that torso angle when `alpha`
    /// comes from the same backend (one backend evaluation instead of five).
    #[inline]
    pub fn with_alpha(&self, alpha: SinCos) -> TrigTerms {
        Self::from_joint_angles(alpha, self.beta_l, self.beta_r, self.gamma_l, self.gamma_r)
    }

    /// The terms from the sines and cosines of the five angles of `q` (alpha, betaL,
    /// betaR, gammaL, gammaR): the six angle sums. Shared with the batch dynamics, which
    /// evaluate the five lane by lane.
    #[inline(always)]
    pub(crate) fn from_joint_angles(
        alpha: SinCos,
        beta_l: SinCos,
        beta_r: SinCos,
        gamma_l: SinCos,
        gamma_r: SinCos,
    ) -> TrigTerms {
        let thigh_l = alpha.minus(beta_l);
        let thigh_r = alpha.minus(beta_r);
        TrigTerms {
            alpha,
            beta_l,
            beta_r,
            gamma_l,
            gamma_r,
            thigh_l,
            thigh_r,
            shank_l: thigh_l.plus(gamma_l),
            shank_r: thigh_r.plus(gamma_r),
            beta_gamma_l: beta_l.minus(gamma_l),
            beta_gamma_r: beta_r.minus(gamma_r),
        }
    }
}
