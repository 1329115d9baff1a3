//! Dynamics of a planar seven-degree-of-freedom biped, for microcontrollers.
//!
//! `A(q) q'' = b(q, q', M, F)` for `q = [x0, y0, alpha, betaL, betaR, gammaL, gammaR]`
//! with point masses `m0` (torso), `m1` (thighs) and `m2` (shanks): the mass matrix and
//! right-hand side, a hand-unrolled LDL^T solve, forward and inverse dynamics,
//! kinematics, leg inverse kinematics and standing postures, energy, ground contact and
//! fixed-step integrators. `#![no_std]`, no allocation, f32, no panics on any input. Every function that returns a `Result`
//! validates what it takes and returns finite values or a [`ModelError`]. The building
//! blocks that return plain values (`rhs`, `mass_matrix`, `feet`, the contact law, the
//! trig backends, ...) leave validation to those, but never panic either, and a NaN that
//! reaches their result stays NaN (a NaN foot height is never "no contact").
//!
//! ```
//! use biped_model::{FootForces, JointTorques, Model, Params, State};
//!
//! let model = Model::new(Params::RABBIT)?;
//! let mut s = State::default();
//! s.q[biped_model::idx::Y0] = 1.0;
//! // Knees slightly bent: with every segment vertical all the point masses lie on one
//! // line and A is singular (the point-mass torso has no rotational inertia).
//! s.q[biped_model::idx::GAMMA_L] = 0.2;
//! s.q[biped_model::idx::GAMMA_R] = 0.2;
//! let qdd = model.forward_dynamics(&s, &JointTorques::ZERO, &FootForces::ZERO)?;
//! assert!((qdd[biped_model::idx::Y0] + 9.81).abs() < 1e-4); // free fall
//! # Ok::<(), biped_model::ModelError>(())
//! ```
//!
//! Conventions (see the README's figure): x forward, y up; angles clockwise positive;
//! `alpha` is the torso's angle from the upward vertical; `beta` a thigh's angle from the
//! torso's downward extension, counter-clockwise; `gamma` a shank's angle from its thigh's
//! extension, clockwise. The absolute (clockwise from vertical) angle of a thigh is
//! `alpha - beta`, of a shank `alpha - beta + gamma`.
#![no_std]
#![deny(missing_docs)]
// `deny`, not `forbid`: on x86-64 the CPUID / XGETBV test (`simd`) and the AVX2 instances
// with their calls (`dynamics`, `batch`) allow it, each with its safety argument. Nothing
// else.
#![deny(unsafe_code)]

pub mod batch;
pub mod body_contact;
pub mod contact;
pub mod dynamics;
pub mod error;
pub mod integrate;
pub mod kinematics;
pub mod ldl;
pub mod mass_matrix;
pub mod math;
pub mod params;
pub mod rhs;
pub mod simd;
pub mod stance;
pub mod trig;
pub mod types;

pub use batch::{AccelBatch, FootForceBatch, LaneTrig, StateBatch, TorqueBatch, LANES};
pub use body_contact::{BodyContact, BodyPoint, PointJacobian, BODY_POINTS};
pub use contact::GroundContact;
pub use dynamics::InverseDynamics;
pub use error::{InputKind, ModelError, ParamName};
pub use integrate::{ImplicitFriction, Integrator, Step};
pub use kinematics::{Energy, Kinematics, LegPoints, Point};
pub use ldl::Ldl;
pub use mass_matrix::MassMatrix;
pub use params::{Model, Params};
pub use simd::SimdPath;
pub use stance::{LegAngles, Stance};
pub use trig::{SinCos, Trig, TrigTerms};
pub use types::{idx, Coords, FootForces, JointTorques, State, Vec2, DOF};
