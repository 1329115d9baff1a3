//! Forward dynamics of many states per call: lanes in structure-of-arrays form.
//!
//! Sweeps, sampling planners, MPC rollouts and gait optimisation evaluate many states at
//! once. [`Model::forward_dynamics_batch`] takes `N` states (default [`LANES`] = 8) with
//! one `[f32; N]` per coordinate and returns `q''` the same way, with one `Result` per
//! lane: a lane's error (a NaN input, a singular mass matrix, an overflow) is that lane's
//! alone and leaves the other lanes' results as they are.
//!
//! Each lane is bit for bit what [`Model::forward_dynamics`] returns for that state: the
//! batch runs the same straight-line code (the same operations in the same order; Rust
//! never contracts `a * b + c` into a fused multiply-add on its own), once per lane in a
//! loop over the lanes that LLVM vectorises, so lane `i` of every vector operation is the
//! scalar operation on state `i`. The rare lanes that need more than that loop (a trig
//! argument beyond `2^13` rad, or any lane whose one end-of-computation test fails: a
//! non-finite input, a bad pivot, an overflow) are redone with the scalar routine, which
//! gives the exact error. `no_std`, no allocation.
//!
//! Vector width: on x86-64 the lane loop is compiled twice, for the default target
//! (SSE2, 4 lanes per instruction) and with `#[target_feature(enable = "avx2")]` (8 lanes
//! per instruction), and [`Model::forward_dynamics_batch`] calls the AVX2 one when the
//! processor and the operating system support it (asked once with CPUID and XGETBV, since
//! `std`'s detection is not available here, then cached in an atomic; see
//! [`SimdPath`]). The two are one generic body inlined into each, so they perform the
//! same IEEE operations in the same order: the same bits (FMA is not enabled, and Rust
//! never contracts on its own anyway). [`Model::forward_dynamics_batch_on`] runs a chosen
//! path, for tests and benches. A build that already targets AVX2 (`-C target-cpu=native`
//! on such a machine) needs no detection. Other targets (the Cortex-M4F, one
//! single-precision lane) compile the plain loop only, which runs `N` times.
//!
//! ```
//! use biped_model::batch::{FootForceBatch, StateBatch, TorqueBatch, LANES};
//! use biped_model::{idx, FootForces, JointTorques, Model, Params, State};
//!
//! let model = Model::new(Params::RABBIT)?;
//! let mut states = [State::default(); LANES];
//! for (i, s) in states.iter_mut().enumerate() {
//!     s.q[idx::Y0] = 1.0;
//!     s.q[idx::GAMMA_L] = 0.2 + 0.01 * i as f32;
//!     s.q[idx::GAMMA_R] = 0.2;
//! }
//! states[3].qd[idx::ALPHA] = f32::NAN; // lane 3 only
//! let out = model.forward_dynamics_batch(
//!     &StateBatch::from_states(&states),
//!     &TorqueBatch::splat(&JointTorques::ZERO),
//!     &FootForceBatch::splat(&FootForces::ZERO),
//! );
//! let results = out.results();
//! assert!(results[3].is_err());
//! assert_eq!(results[0], model.forward_dynamics(&states[0], &JointTorques::ZERO, &FootForces::ZERO));
//! # Ok::<(), biped_model::ModelError>(())
//! ```

use crate::error::{sum_of, ModelError};
use crate::params::Model;
use crate::simd::{PathKind, SimdPath};
use crate::trig::{Minimax, SinCos, Trig, TrigTerms};
use crate::types::{idx, Coords, FootForces, JointTorques, State, Vec2, DOF};

/// The default number of lanes: 8, one AVX2 register of f32.
pub const LANES: usize = 8;

/// `N` states, structure of arrays: `q[k][i]` is coordinate `k` (as [`idx`]) of lane `i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateBatch<const N: usize = LANES> {
    /// Generalised positions (m, rad), one array of lanes per coordinate.
    pub q: [[f32; N]; DOF],
    /// Generalised velocities (m/s, rad/s), one array of lanes per coordinate.
    pub qd: [[f32; N]; DOF],
}

/// `N` sets of joint moments (N m), one array of lanes per joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueBatch<const N: usize = LANES> {
    /// Left hip (N m).
    pub hip_left: [f32; N],
    /// Right hip (N m).
    pub hip_right: [f32; N],
    /// Left knee (N m).
    pub knee_left: [f32; N],
    /// Right knee (N m).
    pub knee_right: [f32; N],
}

/// `N` pairs of foot forces (N), one array of lanes per component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootForceBatch<const N: usize = LANES> {
    /// Horizontal force on the left foot (N).
    pub left_x: [f32; N],
    /// Vertical force on the left foot, up positive (N).
    pub left_y: [f32; N],
    /// Horizontal force on the right foot (N).
    pub right_x: [f32; N],
    /// Vertical force on the right foot, up positive (N).
    pub right_y: [f32; N],
}

/// The result of [`Model::forward_dynamics_batch`]: `q''` per lane and each lane's outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelBatch<const N: usize = LANES> {
    /// `q''` (m/s^2, rad/s^2), `qdd[k][i]` coordinate `k` of lane `i`; zero in a lane whose
    /// status is an error (never NaN).
    pub qdd: [[f32; N]; DOF],
    /// `Ok` where the lane's `qdd` is valid, else that lane's error, the one
    /// [`Model::forward_dynamics`] gives for its state.
    pub status: [Result<(), ModelError>; N],
}

impl<const N: usize> StateBatch<N> {
    /// The states transposed into lanes: lane `i` is `states[i]`.
    pub fn from_states(states: &[State; N]) -> Self {
        StateBatch {
            q: core::array::from_fn(|k| states.map(|s| s.q[k])),
            qd: core::array::from_fn(|k| states.map(|s| s.qd[k])),
        }
    }

    /// Lane `i` as a [`State`]; `None` if `i >= N`.
    pub fn lane(&self, i: usize) -> Option<State> {
        Some(State {
            q: lane_of(&self.q, i)?,
            qd: lane_of(&self.qd, i)?,
        })
    }
}

impl<const N: usize> TorqueBatch<N> {
    /// Lane `i` is `torques[i]`.
    pub fn from_torques(torques: &[JointTorques; N]) -> Self {
        TorqueBatch {
            hip_left: torques.map(|m| m.hip_left),
            hip_right: torques.map(|m| m.hip_right),
            knee_left: torques.map(|m| m.knee_left),
            knee_right: torques.map(|m| m.knee_right),
        }
    }

    /// The same moments in every lane.
    pub fn splat(m: &JointTorques) -> Self {
        Self::from_torques(&[*m; N])
    }

    /// Lane `i`; `None` if `i >= N`.
    pub fn lane(&self, i: usize) -> Option<JointTorques> {
        Some(JointTorques {
            hip_left: *self.hip_left.get(i)?,
            hip_right: *self.hip_right.get(i)?,
            knee_left: *self.knee_left.get(i)?,
            knee_right: *self.knee_right.get(i)?,
        })
    }
}

impl<const N: usize> FootForceBatch<N> {
    /// Lane `i` is `forces[i]`.
    pub fn from_forces(forces: &[FootForces; N]) -> Self {
        FootForceBatch {
            left_x: forces.map(|f| f.left.x),
            left_y: forces.map(|f| f.left.y),
            right_x: forces.map(|f| f.right.x),
            right_y: forces.map(|f| f.right.y),
        }
    }

    /// The same forces in every lane.
    pub fn splat(f: &FootForces) -> Self {
        Self::from_forces(&[*f; N])
    }

    /// Lane `i`; `None` if `i >= N`.
    pub fn lane(&self, i: usize) -> Option<FootForces> {
        Some(FootForces {
            left: Vec2::new(*self.left_x.get(i)?, *self.left_y.get(i)?),
            right: Vec2::new(*self.right_x.get(i)?, *self.right_y.get(i)?),
        })
    }
}

impl<const N: usize> AccelBatch<N> {
    /// Lane `i` as [`Model::forward_dynamics`] returns it; `None` if `i >= N`.
    pub fn lane(&self, i: usize) -> Option<Result<Coords, ModelError>> {
        let qdd = lane_of(&self.qdd, i)?;
        Some(self.status.get(i)?.map(|()| qdd))
    }

    /// Every lane as [`Model::forward_dynamics`] returns it.
    pub fn results(&self) -> [Result<Coords, ModelError>; N] {
        core::array::from_fn(|i| self.status[i].map(|()| core::array::from_fn(|k| self.qdd[k][i])))
    }
}

/// Lane `i` of one array of lanes per coordinate.
#[inline(always)]
fn lane_of<const N: usize>(c: &[[f32; N]; DOF], i: usize) -> Option<Coords> {
    if i < N {
        Some(c.map(|lanes| lanes[i]))
    } else {
        None
    }
}

/// A [`Trig`] backend that evaluates many arguments at once for the batch dynamics, with
/// the same bits as its scalar [`Trig::sin_cos`] in every lane.
pub trait LaneTrig: Trig {
    /// `(sin, cos)` of every lane. The default calls [`Trig::sin_cos`] lane by lane.
    #[inline]
    fn sin_cos_lanes<const N: usize>(x: &[f32; N]) -> ([f32; N], [f32; N]) {
        let mut sin = [0.0; N];
        let mut cos = [0.0; N];
        for ((&x, sin), cos) in x.iter().zip(&mut sin).zip(&mut cos) {
            (*sin, *cos) = Self::sin_cos(x);
        }
        (sin, cos)
    }
}

/// Vectorised: the fast reduction and polynomials in one branch-free loop over the lanes.
impl LaneTrig for Minimax {
    #[inline(always)]
    fn sin_cos_lanes<const N: usize>(x: &[f32; N]) -> ([f32; N], [f32; N]) {
        crate::trig::minimax::sin_cos_lanes(x)
    }
}

#[cfg(feature = "libm")]
impl LaneTrig for crate::trig::Libm {}

#[cfg(feature = "micromath")]
impl LaneTrig for crate::trig::Micromath {}

impl<T: LaneTrig> Model<T> {
    /// `q''` of `N` states at once (see the [module docs](self)): lane `i` is exactly
    /// `self.forward_dynamics(lane i of s, lane i of m, lane i of f)`, its result or its
    /// error, whatever the other lanes hold. Runs the widest vector path this machine
    /// supports ([`SimdPath::detected`]).
    #[inline]
    pub fn forward_dynamics_batch<const N: usize>(
        &self,
        s: &StateBatch<N>,
        m: &TorqueBatch<N>,
        f: &FootForceBatch<N>,
    ) -> AccelBatch<N> {
        self.forward_dynamics_batch_on(SimdPath::detected(), s, m, f)
    }

    /// [`Model::forward_dynamics_batch`] on the given vector path: the same bits on every
    /// path (the tests run each one the machine has against the scalar routine).
    #[inline]
    pub fn forward_dynamics_batch_on<const N: usize>(
        &self,
        path: SimdPath,
        s: &StateBatch<N>,
        m: &TorqueBatch<N>,
        f: &FootForceBatch<N>,
    ) -> AccelBatch<N> {
        match path.kind() {
            PathKind::Portable => self.batch_portable(s, m, f),
            #[cfg(target_arch = "x86_64")]
            PathKind::Avx2 => self.batch_avx2_checked(s, m, f),
        }
    }

    /// The lane code for the build's own target features.
    ///
    /// Out of line (as is the AVX2 one): its code (and whether LLVM vectorises it) then
    /// does not depend on the caller, and one call is amortised over `N` states.
    #[inline(never)]
    fn batch_portable<const N: usize>(
        &self,
        s: &StateBatch<N>,
        m: &TorqueBatch<N>,
        f: &FootForceBatch<N>,
    ) -> AccelBatch<N> {
        self.batch_lanes(s, m, f)
    }

    /// The AVX2 lane code, reached only with a [`PathKind::Avx2`].
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    #[inline]
    fn batch_avx2_checked<const N: usize>(
        &self,
        s: &StateBatch<N>,
        m: &TorqueBatch<N>,
        f: &FootForceBatch<N>,
    ) -> AccelBatch<N> {
        // SAFETY: calling a `#[target_feature(enable = "avx2")]` function is sound when the
        // processor executes AVX2 and the OS preserves the YMM registers. A `PathKind::Avx2`
        // exists only in a `SimdPath` made by `SimdPath::avx2` (its field is private to
        // `simd`), which makes one only when the build targets AVX2 already or
        // `simd::has_avx2` found both (CPUID AVX, OSXSAVE, AVX2; XCR0 XMM and YMM state).
        unsafe { self.batch_avx2(s, m, f) }
    }

    /// [`Model::batch_portable`]'s body compiled with AVX2 (and AVX): the same generic
    /// lane code, inlined here, so the same operations on 8 lanes per instruction.
    ///
    /// # Safety
    ///
    /// The processor must support AVX2 and the OS the YMM state (see `simd`).
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    unsafe fn batch_avx2<const N: usize>(
        &self,
        s: &StateBatch<N>,
        m: &TorqueBatch<N>,
        f: &FootForceBatch<N>,
    ) -> AccelBatch<N> {
        self.batch_lanes(s, m, f)
    }

    /// The one body of every path: inlined into each, so each is compiled with its own
    /// target features.
    #[inline(always)]
    fn batch_lanes<const N: usize>(
        &self,
        s: &StateBatch<N>,
        m: &TorqueBatch<N>,
        f: &FootForceBatch<N>,
    ) -> AccelBatch<N> {
        let (sin_a, cos_a) = T::sin_cos_lanes(&s.q[idx::ALPHA]);
        let (sin_bl, cos_bl) = T::sin_cos_lanes(&s.q[idx::BETA_L]);
        let (sin_br, cos_br) = T::sin_cos_lanes(&s.q[idx::BETA_R]);
        let (sin_gl, cos_gl) = T::sin_cos_lanes(&s.q[idx::GAMMA_L]);
        let (sin_gr, cos_gr) = T::sin_cos_lanes(&s.q[idx::GAMMA_R]);
        let sc = |sin: &[f32; N], cos: &[f32; N], i: usize| SinCos {
            sin: sin[i],
            cos: cos[i],
        };

        let mut qdd = [[0.0; N]; DOF];
        let mut passed = [false; N];
        // One iteration per lane, the body of `Model::forward_dynamics`'s fast path with
        // the lane's values: straight-line code with no call and no branch, which the
        // loop vectoriser turns into one pass of vector operations over the lanes.
        for i in 0..N {
            let t = TrigTerms::from_joint_angles(
                sc(&sin_a, &cos_a, i),
                sc(&sin_bl, &cos_bl, i),
                sc(&sin_br, &cos_br, i),
                sc(&sin_gl, &cos_gl, i),
                sc(&sin_gr, &cos_gr, i),
            );
            let q: Coords = core::array::from_fn(|k| s.q[k][i]);
            let qd: Coords = core::array::from_fn(|k| s.qd[k][i]);
            let mi = JointTorques {
                hip_left: m.hip_left[i],
                hip_right: m.hip_right[i],
                knee_left: m.knee_left[i],
                knee_right: m.knee_right[i],
            };
            let fi = FootForces {
                left: Vec2::new(f.left_x[i], f.left_y[i]),
                right: Vec2::new(f.right_x[i], f.right_y[i]),
            };
            let (x, nonpos, sum) = self.solve_dynamics(&t, &qd, &mi, &fi);
            // The same one test as `forward_dynamics` (see there for why it covers every
            // input).
            let sum = sum + (sum_of(&q) + (qd[idx::X0] + qd[idx::Y0]));
            passed[i] = nonpos + sum * 0.0 == 0.0;
            for (out, x) in qdd.iter_mut().zip(x) {
                out[i] = x;
            }
        }

        let mut status = [Ok(()); N];
        if passed.iter().any(|&p| !p) {
            self.redo_failed_lanes(s, m, f, &passed, &mut qdd, &mut status);
        }
        AccelBatch { qdd, status }
    }

    /// The lanes whose one test failed, with the scalar [`Model::forward_dynamics`]: its
    /// exact error (zeros in `qdd`), or its result where only the test's sum overflowed.
    #[cold]
    #[inline(never)]
    fn redo_failed_lanes<const N: usize>(
        &self,
        s: &StateBatch<N>,
        m: &TorqueBatch<N>,
        f: &FootForceBatch<N>,
        passed: &[bool; N],
        qdd: &mut [[f32; N]; DOF],
        status: &mut [Result<(), ModelError>; N],
    ) {
        for (i, (&passed, status)) in passed.iter().zip(status.iter_mut()).enumerate() {
            if passed {
                continue;
            }
            let (Some(si), Some(mi), Some(fi)) = (s.lane(i), m.lane(i), f.lane(i)) else {
                continue; // i < N: unreachable
            };
            let result = self.forward_dynamics(&si, &mi, &fi);
            let x = result.unwrap_or([0.0; DOF]);
            for (out, x) in qdd.iter_mut().zip(x) {
                out[i] = x;
            }
            *status = result.map(|_| ());
        }
    }
}
