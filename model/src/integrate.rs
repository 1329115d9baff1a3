//! Fixed-step integrators for the 14-dimensional state, with ground contact.
//!
//! The joint moments are held constant over a step (zero-order hold, as a controller
//! applies them); the foot forces are re-evaluated from the contact model at every stage.

use crate::contact::GroundContact;
use crate::dynamics::{check_inputs, check_state, check_trig};
use crate::error::{all_finite, InputKind, ModelError};
use crate::params::Model;
use crate::trig::{SinCos, Trig, TrigTerms};
use crate::types::{idx, Coords, FootForces, JointTorques, State, Vec2, DOF};

/// A fixed-step integration scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Integrator {
    /// Semi-implicit (symplectic) Euler: `q' += dt q''(q, q')`, then `q += dt q'`. One
    /// dynamics evaluation per step; first order, but its energy error stays bounded.
    SemiImplicitEuler,
    /// Classical fourth-order Runge-Kutta: four evaluations per step.
    Rk4,
    /// RK4 with the feet's friction integrated implicitly, for steps the regularised
    /// friction is too stiff for (see [`GroundContact::DEFAULT`]): at the start of the
    /// step both feet's tangential forces solve the backward-Euler condition
    /// `Ft = -b vx(t + dt)` (`b = mu Fn / v_slip`; a 2x2 system through `J A^-1 J^T`),
    /// clamped to the Coulomb limit, and are held over the step, each stage clamping them
    /// to the Coulomb limit of its own normal force ([`Model::implicit_friction`]). The
    /// normal force stays the explicit spring-damper at every stage. Stable at any step
    /// as far as friction goes; without ground it is [`Integrator::Rk4`].
    Rk4ImplicitFriction,
}

/// The foot forces `[left, right]` of normal forces `normal` (N) and tangential forces
/// `tangential` (N), each tangential one limited to `friction` times its normal force
/// (NaN stays NaN: the callers test the results).
#[inline(always)]
fn coulomb_limited(friction: f32, normal: [f32; 2], tangential: [f32; 2]) -> FootForces {
    let one = |i: usize| {
        Vec2::new(
            clamp_symmetric(tangential[i], friction * normal[i]),
            normal[i],
        )
    };
    FootForces {
        left: one(0),
        right: one(1),
    }
}

/// The result of [`Model::implicit_friction`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ImplicitFriction {
    /// The tangential foot forces `[left, right]` (N), within the Coulomb limits.
    pub tangential: [f32; 2],
    /// `q''` at the state with those forces and the contact law's normal forces.
    pub qdd: Coords,
    /// The foot forces those tangential forces make at the state: what
    /// [`Model::held_friction_forces`] returns for them (the same bits), for a caller
    /// that wants the forces without evaluating the feet a second time (N).
    pub foot_forces: FootForces,
}

/// The outcome of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Step {
    /// The state at the end of the step.
    pub state: State,
    /// The foot forces at the start of the step (N).
    pub foot_forces: FootForces,
}

impl<T: Trig> Model<T> {
    /// `q''` and the foot forces at a state, with contact if `ground` is given. Errors on
    /// a non-finite state or moment, invalid contact parameters, or a result that is not
    /// finite (a contact force that overflows, for one).
    #[inline]
    pub fn accelerations(
        &self,
        ground: Option<&GroundContact>,
        s: &State,
        m: &JointTorques,
    ) -> Result<(Coords, FootForces), ModelError> {
        // x0, y0 and their rates enter q'' only through the contact forces, so the result
        // test alone would let a NaN there pass as "no contact".
        check_state(s)?;
        check_inputs(m, &FootForces::ZERO)?;
        if let Some(g) = ground {
            g.validate()?;
        }
        self.accelerations_unchecked(ground, s, m)
    }

    /// [`Model::accelerations`] for inputs already checked (the integrators check them
    /// once per step): the result is still checked.
    #[inline]
    fn accelerations_unchecked(
        &self,
        ground: Option<&GroundContact>,
        s: &State,
        m: &JointTorques,
    ) -> Result<(Coords, FootForces), ModelError> {
        let t = self.trig_terms(&s.q);
        let f = match ground {
            Some(g) => g.foot_forces(&self.feet(&t, s)),
            None => FootForces::ZERO,
        };
        // A non-finite force makes q'' non-finite, so this test covers f too.
        Ok((self.solve_checked(&t, &s.qd, m, &f)?, f))
    }

    /// The velocity change of an impulse (N s) applied at the torso mass: solves
    /// `A dq' = J^T P`, where `J^T P = (Px, Py, 0, ...)` since the torso mass sits at
    /// `(x0, y0)`. Returns the state just after the impulse.
    pub fn torso_impulse(&self, s: &State, impulse: Vec2) -> Result<State, ModelError> {
        check_state(s)?;
        if !all_finite(&[impulse.x, impulse.y]) {
            return Err(ModelError::NonFiniteInput(InputKind::FootForce));
        }
        let t = self.trig_terms(&s.q);
        let mut p = [0.0; DOF];
        p[crate::idx::X0] = impulse.x;
        p[crate::idx::Y0] = impulse.y;
        let dqd = self.mass_matrix(&t).factor()?.solve(&p);
        let mut out = *s;
        for (v, dv) in out.qd.iter_mut().zip(dqd) {
            *v += dv;
        }
        finite_state(out)
    }
}

impl<T: Trig> Model<T> {
    /// The feet's foot-x Jacobian rows `d(foot x)/dq` and the velocity-product part of
    /// the feet's x acceleration, `[left, right]`: `foot x = x0 - r0 sin(alpha) -
    /// l1 sin(thigh) - l2 sin(shank)`, differentiated.
    fn foot_x_rows(&self, t: &TrigTerms, qd: &Coords) -> [(Coords, f32); 2] {
        let p = &self.p;
        let w0 = qd[idx::ALPHA];
        let leg = |thigh: SinCos, shank: SinCos, bi: usize, gi: usize| {
            let mut j: Coords = [0.0; DOF];
            let c1 = p.l1 * thigh.cos;
            let c2 = p.l2 * shank.cos;
            j[idx::X0] = 1.0;
            j[idx::ALPHA] = -p.r0 * t.alpha.cos - c1 - c2;
            j[bi] = c1 + c2;
            j[gi] = -c2;
            let w1 = w0 - qd[bi];
            let w2 = w1 + qd[gi];
            let conv = p.r0 * t.alpha.sin * w0 * w0
                + p.l1 * thigh.sin * w1 * w1
                + p.l2 * shank.sin * w2 * w2;
            (j, conv)
        };
        [
            leg(t.thigh_l, t.shank_l, idx::BETA_L, idx::GAMMA_L),
            leg(t.thigh_r, t.shank_r, idx::BETA_R, idx::GAMMA_R),
        ]
    }

    /// Foot forces with the contact law's normal force and the given tangential forces,
    /// each limited to the Coulomb bound of its normal force (N). `t` are the trig terms
    /// of `s.q`. Errors on invalid contact parameters, non-finite inputs (a tangential
    /// force is a [`InputKind::FootForce`]) or forces that overflow.
    pub fn held_friction_forces(
        &self,
        ground: &GroundContact,
        t: &TrigTerms,
        s: &State,
        tangential: [f32; 2],
    ) -> Result<FootForces, ModelError> {
        ground.validate()?;
        check_state(s)?;
        check_trig(t)?;
        if !all_finite(&tangential) {
            return Err(ModelError::NonFiniteInput(InputKind::FootForce));
        }
        let f = self.held_friction_forces_unchecked(ground, t, s, tangential);
        if all_finite(&[f.left.x, f.left.y, f.right.x, f.right.y]) {
            Ok(f)
        } else {
            Err(ModelError::NonFiniteResult)
        }
    }

    /// [`Model::held_friction_forces`] without the tests: never panics, and a non-finite
    /// normal force stays non-finite (the stages of a step test their `q''`).
    #[inline]
    pub(crate) fn held_friction_forces_unchecked(
        &self,
        ground: &GroundContact,
        t: &TrigTerms,
        s: &State,
        tangential: [f32; 2],
    ) -> FootForces {
        let feet = self.feet(t, s);
        let normal = [ground.force(&feet[0]).y, ground.force(&feet[1]).y];
        coulomb_limited(ground.friction, normal, tangential)
    }

    /// The feet's backward-Euler friction forces for a step of `h` seconds from `s` under
    /// joint moments `m`, and `q''` at `s` with them: the forces `F` that satisfy
    /// `F = -B vx(t + h)` with `vx(t + h) = vx + h (J q'' + J' q')` and
    /// `q'' = A^-1 (b + J^T F)`, i.e. `(I + h B J A^-1 J^T) F = -B (vx + h (J q''_0 + J' q'))`,
    /// then clamped to `mu Fn`. `B = mu Fn / v_slip` is the friction ramp's slope; `t` are
    /// the trig terms of `s.q`.
    ///
    /// Errors on invalid contact parameters, non-finite inputs, a step `h` that is not
    /// finite and positive, a normal force or a result that is not finite.
    pub fn implicit_friction(
        &self,
        ground: &GroundContact,
        t: &TrigTerms,
        s: &State,
        m: &JointTorques,
        h: f32,
    ) -> Result<ImplicitFriction, ModelError> {
        ground.validate()?;
        check_state(s)?;
        check_trig(t)?;
        check_inputs(m, &FootForces::ZERO)?;
        check_step(h)?;
        self.implicit_friction_checked_inputs(ground, t, s, m, h)
    }

    /// [`Model::implicit_friction`] for a caller that has already made its input tests
    /// (`ground` valid, `s`, `t` and `m` finite, `h` finite and positive): the same
    /// computation and the same result tests, without testing the inputs twice.
    #[inline]
    pub(crate) fn implicit_friction_checked_inputs(
        &self,
        ground: &GroundContact,
        t: &TrigTerms,
        s: &State,
        m: &JointTorques,
        h: f32,
    ) -> Result<ImplicitFriction, ModelError> {
        let g = ground;
        let feet = self.feet(t, s);
        let normal = [g.force(&feet[0]).y, g.force(&feet[1]).y];
        // An overflowing spring (a foot far below the ground) makes the Coulomb limit
        // `mu Fn` infinite, or NaN for `mu = 0`.
        if !all_finite(&normal) {
            return Err(ModelError::NonFiniteResult);
        }
        let b = [
            g.friction * normal[0] / g.slip_velocity,
            g.friction * normal[1] / g.slip_velocity,
        ];
        let f0 = FootForces {
            left: Vec2::new(0.0, normal[0]),
            right: Vec2::new(0.0, normal[1]),
        };
        // `held_friction_forces_unchecked` at `s` for the final tangential forces, from
        // the normal forces at hand (the same feet and contact law: the same bits).
        let held = |tangential: [f32; 2]| coulomb_limited(g.friction, normal, tangential);
        let ldl = self.mass_matrix(t).factor()?;
        let qdd0 = ldl.solve(&self.rhs(t, &s.qd, m, &f0));
        if b[0] <= 0.0 && b[1] <= 0.0 {
            // No friction to solve for, but q'' itself can still overflow.
            return if all_finite(&qdd0) {
                Ok(ImplicitFriction {
                    tangential: [0.0, 0.0],
                    qdd: qdd0,
                    foot_forces: held([0.0, 0.0]),
                })
            } else {
                Err(ModelError::NonFiniteResult)
            };
        }
        let [(jl, cl), (jr, cr)] = self.foot_x_rows(t, &s.qd);
        let dot = |a: &Coords, b: &Coords| a.iter().zip(b).map(|(x, y)| x * y).sum::<f32>();
        let ul = ldl.solve(&jl);
        let ur = ldl.solve(&jr);
        // Foot x velocities at the end of the step without friction...
        let v = [
            feet[0].vel.x + h * (dot(&jl, &qdd0) + cl),
            feet[1].vel.x + h * (dot(&jr, &qdd0) + cr),
        ];
        // ...and their response to the friction forces: G = J A^-1 J^T.
        let gm = [
            [dot(&jl, &ul), dot(&jl, &ur)],
            [dot(&jr, &ul), dot(&jr, &ur)],
        ];
        // (I + h B G) F = -B v.
        let a11 = 1.0 + h * b[0] * gm[0][0];
        let a12 = h * b[0] * gm[0][1];
        let a21 = h * b[1] * gm[1][0];
        let a22 = 1.0 + h * b[1] * gm[1][1];
        let r1 = -b[0] * v[0];
        let r2 = -b[1] * v[1];
        let det = a11 * a22 - a12 * a21;
        let (f1, f2) = if det.abs() > 1e-12 && det.is_finite() {
            ((r1 * a22 - a12 * r2) / det, (a11 * r2 - a21 * r1) / det)
        } else {
            (r1, r2)
        };
        let lim = [g.friction * normal[0], g.friction * normal[1]];
        let tangential = [clamp_symmetric(f1, lim[0]), clamp_symmetric(f2, lim[1])];
        // q'' is linear in the foot forces: add the friction's share.
        let mut qdd = qdd0;
        for ((a, l), r) in qdd.iter_mut().zip(&ul).zip(&ur) {
            *a += l * tangential[0] + r * tangential[1];
        }
        if all_finite(&tangential) && all_finite(&qdd) {
            Ok(ImplicitFriction {
                tangential,
                qdd,
                foot_forces: held(tangential),
            })
        } else {
            Err(ModelError::NonFiniteResult)
        }
    }
}

/// `x` limited to `[-lim, lim]` for `lim >= 0`. Unlike `f32::clamp` it has no panic path
/// (a NaN or negative `lim` leaves `x` as it is; callers test their results), and a NaN
/// `x` stays NaN.
#[inline(always)]
fn clamp_symmetric(x: f32, lim: f32) -> f32 {
    if x > lim {
        lim
    } else if x < -lim {
        -lim
    } else {
        x
    }
}

/// A step must be finite and positive.
fn check_step(dt: f32) -> Result<(), ModelError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(ModelError::NonFiniteInput(InputKind::Step))
    }
}

fn finite_state(s: State) -> Result<State, ModelError> {
    if all_finite(&s.q) && all_finite(&s.qd) {
        Ok(s)
    } else {
        Err(ModelError::NonFiniteResult)
    }
}

/// `x + h k`, elementwise.
#[inline(always)]
fn axpy(x: &Coords, h: f32, k: &Coords) -> Coords {
    let mut out = *x;
    for (o, k) in out.iter_mut().zip(k) {
        *o += h * k;
    }
    out
}

/// One classical RK4 step from `s` with first-stage accelerations `a1` and `accel` for
/// the other three stages (also the whole-body contact step's, so that the two agree bit
/// for bit while no body point touches).
#[inline(always)]
pub(crate) fn rk4(
    s: &State,
    dt: f32,
    a1: &Coords,
    mut accel: impl FnMut(&State) -> Result<Coords, ModelError>,
) -> Result<State, ModelError> {
    let h2 = 0.5 * dt;
    let s2 = State {
        q: axpy(&s.q, h2, &s.qd),
        qd: axpy(&s.qd, h2, a1),
    };
    let a2 = accel(&s2)?;
    let s3 = State {
        q: axpy(&s.q, h2, &s2.qd),
        qd: axpy(&s.qd, h2, &a2),
    };
    let a3 = accel(&s3)?;
    let s4 = State {
        q: axpy(&s.q, dt, &s3.qd),
        qd: axpy(&s.qd, dt, &a3),
    };
    let a4 = accel(&s4)?;
    let h6 = dt / 6.0;
    let mut q = s.q;
    let mut qd = s.qd;
    for i in 0..DOF {
        q[i] += h6 * (s.qd[i] + 2.0 * (s2.qd[i] + s3.qd[i]) + s4.qd[i]);
        qd[i] += h6 * (a1[i] + 2.0 * (a2[i] + a3[i]) + a4[i]);
    }
    Ok(State { q, qd })
}

impl Integrator {
    /// Advances `s` by `dt` seconds under joint moments `m`, with ground contact if
    /// `ground` is given (free flight otherwise). Errors on non-finite inputs, a
    /// non-positive or non-finite `dt`, invalid contact parameters, or a result that would
    /// not be finite; the input state is left as it was.
    pub fn step<T: Trig>(
        self,
        model: &Model<T>,
        ground: Option<&GroundContact>,
        s: &State,
        m: &JointTorques,
        dt: f32,
    ) -> Result<Step, ModelError> {
        check_state(s)?;
        check_inputs(m, &FootForces::ZERO)?;
        check_step(dt)?;
        if let Some(g) = ground {
            g.validate()?;
        }
        let (state, foot_forces) = match (self, ground) {
            (Integrator::SemiImplicitEuler, _) => {
                let (a1, f) = model.accelerations_unchecked(ground, s, m)?;
                let qd = axpy(&s.qd, dt, &a1);
                let q = axpy(&s.q, dt, &qd);
                (State { q, qd }, f)
            }
            (Integrator::Rk4, _) | (Integrator::Rk4ImplicitFriction, None) => {
                let (a1, f) = model.accelerations_unchecked(ground, s, m)?;
                let next = rk4(s, dt, &a1, |st| {
                    Ok(model.accelerations_unchecked(ground, st, m)?.0)
                })?;
                (next, f)
            }
            (Integrator::Rk4ImplicitFriction, Some(g)) => {
                let t = model.trig_terms(&s.q);
                let held = model.implicit_friction(g, &t, s, m, dt)?;
                let tangential = held.tangential;
                let next = rk4(s, dt, &held.qdd, |st| {
                    let t = model.trig_terms(&st.q);
                    let forces = model.held_friction_forces_unchecked(g, &t, st, tangential);
                    model.solve_checked(&t, &st.qd, m, &forces)
                })?;
                (next, held.foot_forces)
            }
        };
        let f = &foot_forces;
        if !all_finite(&[f.left.x, f.left.y, f.right.x, f.right.y]) {
            return Err(ModelError::NonFiniteResult);
        }
        Ok(Step {
            state: finite_state(state)?,
            foot_forces,
        })
    }
}
