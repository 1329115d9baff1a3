//! Forward and inverse dynamics.

use crate::error::{all_finite, sum_of, InputKind, ModelError};
use crate::params::Model;
use crate::simd::{PathKind, SimdPath};
use crate::trig::{Trig, TrigTerms};
use crate::types::{idx, Coords, FootForces, JointTorques, State};

/// The result of [`Model::inverse_dynamics`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct InverseDynamics {
    /// The joint moments that produce the wanted joint rows of `A q'' = b` (N m).
    pub torques: JointTorques,
    /// `(A q'' - b)` of the three unactuated rows (x0, y0, alpha) with those moments
    /// (N, N, N m): zero when the wanted `q''` is consistent with the given foot forces.
    /// A controller that chose the foot forces itself can use this to see what the floating
    /// base cannot follow.
    pub base_residual: [f32; 3],
}

pub(crate) fn check_state(s: &State) -> Result<(), ModelError> {
    if !all_finite(&s.q) {
        return Err(ModelError::NonFiniteInput(InputKind::Position));
    }
    if !all_finite(&s.qd) {
        return Err(ModelError::NonFiniteInput(InputKind::Velocity));
    }
    Ok(())
}

/// Every value of precomputed trig terms finite: they come from the positions, so a
/// non-finite one is a [`InputKind::Position`].
pub(crate) fn check_trig(t: &TrigTerms) -> Result<(), ModelError> {
    if sum_of(&trig_values(t)) * 0.0 == 0.0 {
        Ok(())
    } else {
        Err(ModelError::NonFiniteInput(InputKind::Position))
    }
}

/// The 22 values of trig terms.
#[inline(always)]
pub(crate) fn trig_values(t: &TrigTerms) -> [f32; 22] {
    let v = t.to_array();
    let mut out = [0.0; 22];
    for (o, sc) in out.chunks_exact_mut(2).zip(v) {
        o[0] = sc.sin;
        o[1] = sc.cos;
    }
    out
}

/// The inputs of a solve from precomputed trig terms, tested one by one for the exact
/// error: the terms (a non-finite one is a position), the rates, the moments and forces.
pub(crate) fn check_solve_inputs(
    t: &TrigTerms,
    qd: &Coords,
    m: &JointTorques,
    f: &FootForces,
) -> Result<(), ModelError> {
    check_trig(t)?;
    if !all_finite(qd) {
        return Err(ModelError::NonFiniteInput(InputKind::Velocity));
    }
    check_inputs(m, f)
}

pub(crate) fn check_inputs(m: &JointTorques, f: &FootForces) -> Result<(), ModelError> {
    if !all_finite(&m.to_array()) {
        return Err(ModelError::NonFiniteInput(InputKind::JointTorque));
    }
    if !all_finite(&[f.left.x, f.left.y, f.right.x, f.right.y]) {
        return Err(ModelError::NonFiniteInput(InputKind::FootForce));
    }
    Ok(())
}

impl<T: Trig> Model<T> {
    /// Trigonometric terms of the configuration `q` with this model's backend.
    #[inline]
    pub fn trig_terms(&self, q: &Coords) -> TrigTerms {
        TrigTerms::new::<T>(q)
    }

    /// `q''` from the state, the joint moments and the foot forces: solves `A q'' = b` with
    /// the unrolled LDL^T. Errors on any non-finite input, a non-positive pivot, or a
    /// non-finite result; never returns a NaN.
    ///
    /// On x86-64 inlined into its caller, compiled for the build's target (SSE2 on a
    /// default build). [`Model::forward_dynamics_on`] with [`SimdPath::detected`] runs an AVX2
    /// instance instead where the machine has it, which pays only for states at rest in
    /// memory (see there).
    #[inline]
    pub fn forward_dynamics(
        &self,
        s: &State,
        m: &JointTorques,
        f: &FootForces,
    ) -> Result<Coords, ModelError> {
        self.forward_dynamics_inline(s, m, f)
    }

    /// [`Model::forward_dynamics`] on the given instruction-set path: the same bits on
    /// every path (tested). [`SimdPath::PORTABLE`] is `forward_dynamics` itself.
    ///
    /// The AVX2 instance is an out-of-line call (a `#[target_feature]` function cannot be
    /// inlined into code compiled without the feature). On this project's x86-64 machine,
    /// best of 2000 rounds over 64 states: 65 ns against 72 ns when the states are at rest
    /// in memory (an array of stored states, as in a benchmark or a data set), but 85-89
    /// ns against 71 ns when each state was written just before the call (an
    /// integrator's stage state: the call boundary sends it through memory, where the
    /// inlined portable body keeps it in registers). Hence not the default.
    #[inline]
    pub fn forward_dynamics_on(
        &self,
        path: SimdPath,
        s: &State,
        m: &JointTorques,
        f: &FootForces,
    ) -> Result<Coords, ModelError> {
        match path.kind() {
            PathKind::Portable => self.forward_dynamics_inline(s, m, f),
            #[cfg(target_arch = "x86_64")]
            PathKind::Avx2 => self.forward_dynamics_avx2_checked(s, m, f),
        }
    }

    /// The AVX2 instance, reached only with a [`PathKind::Avx2`].
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    #[inline]
    fn forward_dynamics_avx2_checked(
        &self,
        s: &State,
        m: &JointTorques,
        f: &FootForces,
    ) -> Result<Coords, ModelError> {
        // SAFETY: calling a `#[target_feature(enable = "avx2")]` function is sound when the
        // processor executes AVX2 and the OS preserves the YMM registers. A
        // `PathKind::Avx2` exists only in a `SimdPath` made by `SimdPath::avx2` (its field
        // is private to `simd`), which makes one only when the build targets AVX2 already
        // or `simd::has_avx2` found both (CPUID AVX, OSXSAVE, AVX2; XCR0 XMM and YMM
        // state).
        unsafe { self.forward_dynamics_avx2(s, m, f) }
    }

    /// [`Model::forward_dynamics`]'s body compiled with AVX2: the same code, inlined here.
    ///
    /// # Safety
    ///
    /// The processor must support AVX2 and the OS the YMM state (see [`crate::simd`]).
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    unsafe fn forward_dynamics_avx2(
        &self,
        s: &State,
        m: &JointTorques,
        f: &FootForces,
    ) -> Result<Coords, ModelError> {
        self.forward_dynamics_inline(s, m, f)
    }

    /// The body of [`Model::forward_dynamics`]. On x86-64 always inlined, into the
    /// portable and the AVX2 instance. Elsewhere only a hint, so that `forward_dynamics`
    /// stays one out-of-line function where the compiler judges it big (always inlined on
    /// the M4F it was copied into every caller: the QEMU `model_bench` image grew from
    /// 115 to 145 KB).
    #[cfg_attr(target_arch = "x86_64", inline(always))]
    #[cfg_attr(not(target_arch = "x86_64"), inline)]
    fn forward_dynamics_inline(
        &self,
        s: &State,
        m: &JointTorques,
        f: &FootForces,
    ) -> Result<Coords, ModelError> {
        // Fast path: no test before the one at the end. The inputs that reach `q''` only
        // through sums and products (rates, moments, forces) make it non-finite if they
        // are; the positions are added to the tested sum, since x0 and y0 do not enter
        // `A` or `b` and the angles pass through the trig backend; the torso rates x0'
        // and y0' do not enter either. So a pass means every input was finite.
        let t = TrigTerms::new_inline::<T>(&s.q);
        let (qdd, nonpos, sum) = self.solve_dynamics(&t, &s.qd, m, f);
        let sum = sum + (sum_of(&s.q) + (s.qd[idx::X0] + s.qd[idx::Y0]));
        if nonpos + sum * 0.0 == 0.0 {
            Ok(qdd)
        } else {
            self.forward_dynamics_slow(s, m, f)
        }
    }

    /// [`Model::forward_dynamics`] with a test at every step: the exact error for a
    /// failed fast path (or the result, if only the fast path's sum overflowed).
    #[cold]
    #[inline(never)]
    fn forward_dynamics_slow(
        &self,
        s: &State,
        m: &JointTorques,
        f: &FootForces,
    ) -> Result<Coords, ModelError> {
        check_state(s)?;
        check_inputs(m, f)?;
        let t = self.trig_terms(&s.q);
        self.forward_dynamics_slow_unchecked(&t, &s.qd, m, f)
    }

    /// [`Model::forward_dynamics`] from precomputed trigonometric terms, for callers that
    /// need them for other terms too (kinematics, contact). "Unchecked" means the inputs
    /// are not tested one by one up front: as in [`Model::forward_dynamics`], one test at
    /// the end covers the inputs and the result, and only a failure is looked at closely.
    /// Errors on a non-finite input (a non-finite trig term is a position), a non-positive
    /// pivot or a non-finite result.
    #[inline]
    pub fn forward_dynamics_unchecked(
        &self,
        t: &TrigTerms,
        qd: &Coords,
        m: &JointTorques,
        f: &FootForces,
    ) -> Result<Coords, ModelError> {
        let (qdd, nonpos, sum) = self.solve_dynamics(t, qd, m, f);
        // Not every trig term enters A and b, and the rates x0', y0' do not: add them to
        // the tested sum, as `forward_dynamics` does with the positions.
        let sum = sum + (sum_of(&trig_values(t)) + (qd[idx::X0] + qd[idx::Y0]));
        if nonpos + sum * 0.0 == 0.0 {
            Ok(qdd)
        } else {
            self.forward_dynamics_unchecked_slow(t, qd, m, f)
        }
    }

    /// [`Model::forward_dynamics_unchecked`] when its one test failed: the exact error.
    #[cold]
    #[inline(never)]
    fn forward_dynamics_unchecked_slow(
        &self,
        t: &TrigTerms,
        qd: &Coords,
        m: &JointTorques,
        f: &FootForces,
    ) -> Result<Coords, ModelError> {
        check_solve_inputs(t, qd, m, f)?;
        self.forward_dynamics_slow_unchecked(t, qd, m, f)
    }

    /// The solve of [`Model::forward_dynamics_unchecked`] with only the result tested, for
    /// the integrators' stages, whose inputs come from a checked step: a non-finite one
    /// that enters `q''` makes it non-finite, and the step tests its end state.
    #[inline]
    pub(crate) fn solve_checked(
        &self,
        t: &TrigTerms,
        qd: &Coords,
        m: &JointTorques,
        f: &FootForces,
    ) -> Result<Coords, ModelError> {
        let (qdd, nonpos, sum) = self.solve_dynamics(t, qd, m, f);
        if nonpos + sum * 0.0 == 0.0 {
            Ok(qdd)
        } else {
            self.forward_dynamics_slow_unchecked(t, qd, m, f)
        }
    }

    /// [`Model::forward_dynamics_unchecked`] with the pivots tested one by one.
    #[cold]
    #[inline(never)]
    fn forward_dynamics_slow_unchecked(
        &self,
        t: &TrigTerms,
        qd: &Coords,
        m: &JointTorques,
        f: &FootForces,
    ) -> Result<Coords, ModelError> {
        let b = self.rhs(t, qd, m, f);
        let qdd = self.mass_matrix(t).factor()?.solve(&b);
        if all_finite(&qdd) {
            Ok(qdd)
        } else {
            Err(ModelError::NonFiniteResult)
        }
    }

    /// Builds `A` and `b`, factorises and solves in one straight-line body with no test:
    /// everything is inlined, so the 21 matrix entries and the factor stay in registers
    /// (or are spilled where the allocator must), and the pivot and result tests are one.
    ///
    /// Returns `q''`, `nonpos = sum (D_k - |D_k|)` over the pivots, which is 0 exactly
    /// when none is negative, NaN or infinite (the terms are 0 or negative, so cannot
    /// cancel), and the sum of `q''`, finite only if every entry is. A zero pivot, or one
    /// whose inverse overflows, makes its `q''` entry non-finite (that entry contains
    /// `z_k / D_k`).
    /// So `nonpos + sum * 0 == 0` means the checked path would give `Ok` with this same
    /// `q''`; else (also when only the sum overflowed) the callers take that path.
    #[inline(always)]
    pub(crate) fn solve_dynamics(
        &self,
        t: &TrigTerms,
        qd: &Coords,
        m: &JointTorques,
        f: &FootForces,
    ) -> (Coords, f32, f32) {
        let b = self.rhs_inline(t, qd, m, f);
        let (ldl, d) = self.mass_matrix_inline(t).factor_raw();
        let qdd = ldl.solve_inline(&b);
        // d[2] is d[0].
        let nonpos = [d[0], d[1], d[3], d[4], d[5], d[6]]
            .iter()
            .fold(-0.0, |acc, &d| acc + (d - d.abs()));
        (qdd, nonpos, sum_of(&qdd))
    }

    /// The four joint moments that produce the wanted accelerations `qdd` of the joint
    /// coordinates (rows betaL, betaR, gammaL, gammaR of `A q'' = b`) given the foot
    /// forces `f`, and the residual of the base rows. The joint rows of `b` are linear in
    /// `M` with unit coefficients, so `M = (A qdd)_joint - b_joint(M = 0)`.
    pub fn inverse_dynamics(
        &self,
        s: &State,
        qdd: &Coords,
        f: &FootForces,
    ) -> Result<InverseDynamics, ModelError> {
        let t = self.trig_terms(&s.q);
        self.inverse_dynamics_with(&t, s, qdd, f)
    }

    /// [`Model::inverse_dynamics`] with the trigonometric terms `t` of `s.q` already at
    /// hand (a caller that has them saves the five backend evaluations). `t` is not
    /// checked against `s.q`: terms of another configuration give that configuration's
    /// mass matrix; non-finite terms give [`ModelError::NonFiniteResult`].
    pub fn inverse_dynamics_with(
        &self,
        t: &TrigTerms,
        s: &State,
        qdd: &Coords,
        f: &FootForces,
    ) -> Result<InverseDynamics, ModelError> {
        check_state(s)?;
        check_inputs(&JointTorques::ZERO, f)?;
        if !all_finite(qdd) {
            return Err(ModelError::NonFiniteInput(InputKind::Acceleration));
        }
        let aq = self.mass_matrix(t).mul_vec(qdd);
        let b0 = self.rhs(t, &s.qd, &JointTorques::ZERO, f);
        let torques = JointTorques {
            hip_left: aq[idx::BETA_L] - b0[idx::BETA_L],
            hip_right: aq[idx::BETA_R] - b0[idx::BETA_R],
            knee_left: aq[idx::GAMMA_L] - b0[idx::GAMMA_L],
            knee_right: aq[idx::GAMMA_R] - b0[idx::GAMMA_R],
        };
        let base_residual = [
            aq[idx::X0] - b0[idx::X0],
            aq[idx::Y0] - b0[idx::Y0],
            aq[idx::ALPHA] - b0[idx::ALPHA],
        ];
        if all_finite(&torques.to_array()) && all_finite(&base_residual) {
            Ok(InverseDynamics {
                torques,
                base_residual,
            })
        } else {
            Err(ModelError::NonFiniteResult)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trig::Minimax;
    use crate::types::Vec2;
    use crate::Params;

    /// Values for the fields: ordinary, huge, zero, non-finite.
    const VALUES: [f32; 12] = [
        0.3,
        -1.7,
        2.9,
        0.0,
        -0.0,
        1e20,
        -3e38,
        f32::MAX,
        1e-40,
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
    ];

    /// xorshift32: deterministic, no dependency.
    fn next(seed: &mut u32) -> u32 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 17;
        *seed ^= *seed << 5;
        *seed
    }

    fn same(a: &Result<Coords, ModelError>, b: &Result<Coords, ModelError>) -> bool {
        match (a, b) {
            (Ok(a), Ok(b)) => a.iter().zip(b).all(|(a, b)| a.to_bits() == b.to_bits()),
            (a, b) => a == b,
        }
    }

    /// The fast path gives what the step-by-step checked path gives (bit for bit, or the
    /// same error), also when some fields are huge, zero or not finite, and with
    /// parameters whose mass matrix is (nearly) singular.
    #[test]
    fn fast_path_matches_checked_path() {
        let tiny = Params {
            m2: 1e-30,
            r2: 1e-20,
            ..Params::RABBIT
        };
        let models = [Params::RABBIT, tiny].map(|p| Model::<Minimax>::with_trig(p).unwrap());
        let mut seed = 0x1234_5678;
        let mut errors = 0;
        for n in 0..200_000 {
            let mut v = [0.0f32; 22];
            for x in v.iter_mut() {
                let r = next(&mut seed);
                *x = (r as f32 / u32::MAX as f32 - 0.5) * 8.0;
            }
            // A few fields from VALUES, more often in the later samples.
            for _ in 0..(n % 4) {
                let i = next(&mut seed) as usize % v.len();
                v[i] = VALUES[next(&mut seed) as usize % VALUES.len()];
            }
            let s = State {
                q: v[0..7].try_into().unwrap(),
                qd: v[7..14].try_into().unwrap(),
            };
            let m = JointTorques::from_array(v[14..18].try_into().unwrap());
            let f = FootForces {
                left: Vec2::new(v[18], v[19]),
                right: Vec2::new(v[20], v[21]),
            };
            let model = &models[n % 2];
            let fast = model.forward_dynamics(&s, &m, &f);
            let slow = model.forward_dynamics_slow(&s, &m, &f);
            assert!(
                same(&fast, &slow),
                "{s:?} {m:?} {f:?}: {fast:?} vs {slow:?}"
            );
            let t = model.trig_terms(&s.q);
            let fast = model.forward_dynamics_unchecked(&t, &s.qd, &m, &f);
            let slow = model.forward_dynamics_unchecked_slow(&t, &s.qd, &m, &f);
            assert!(
                same(&fast, &slow),
                "{s:?} {m:?} {f:?}: {fast:?} vs {slow:?}"
            );
            let fast = model.solve_checked(&t, &s.qd, &m, &f);
            let slow = model.forward_dynamics_slow_unchecked(&t, &s.qd, &m, &f);
            assert!(
                same(&fast, &slow),
                "{s:?} {m:?} {f:?}: {fast:?} vs {slow:?}"
            );
            errors += usize::from(fast.is_err());
        }
        // Both outcomes were exercised.
        assert!(errors > 10_000 && errors < 150_000, "{errors}");
    }
}
