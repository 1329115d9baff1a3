//! Ground contact of the whole body, not only the feet.
//!
//! The model's own contact path ([`crate::GroundContact`], [`crate::Integrator`]) puts
//! forces on the feet only, where the equations carry `F`. A robot that falls lands on
//! its knees, hip or torso, which would otherwise pass through the floor. This module
//! applies the same contact law at the other body points ([`BodyPoint`]: the torso mass
//! point, the hip, both knees) as generalised forces `Q = J_p^T F_p` through each point's
//! Jacobian `J_p = d(position)/dq`, added to the right-hand side: `A q'' = b(M, F) + Q`.
//!
//! [`Model::step_with_body_contact`] is [`crate::Integrator::Rk4ImplicitFriction`] with
//! these forces added at every RK4 stage. While no body point touches the ground it
//! performs exactly the same arithmetic as the model's integrator (bit for bit), so a
//! standing robot moves exactly as before; the extra cost is the four points' positions
//! at every stage.
//!
//! The body points' friction is explicit (the feet keep their implicit friction): their
//! effective masses are those of the whole robot lying on them, kilograms rather than the
//! few hundred grams of a foot, so the regularised friction is not stiff for 0.25 ms steps
//! the way it is at a foot.

use crate::contact::GroundContact;
use crate::dynamics::{check_inputs, check_solve_inputs, check_state, check_trig, trig_values};
use crate::error::{all_finite, sum_of, InputKind, ModelError};
use crate::integrate::{rk4, Step};
use crate::kinematics::Point;
use crate::params::Model;
use crate::trig::{Trig, TrigTerms};
use crate::types::{idx, Coords, FootForces, JointTorques, State, Vec2};

/// Number of [`BodyPoint`]s.
pub const BODY_POINTS: usize = 4;

/// A point of the body, other than the feet, that can touch the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BodyPoint {
    /// The torso's point mass at `(x0, y0)`.
    Torso,
    /// The hip, `r0` below the torso mass along the torso.
    Hip,
    /// The left knee, `l1` below the hip along the left thigh.
    KneeLeft,
    /// The right knee.
    KneeRight,
}

impl BodyPoint {
    /// Every body point, in [`index`](Self::index) order.
    pub const ALL: [BodyPoint; BODY_POINTS] = [
        BodyPoint::Torso,
        BodyPoint::Hip,
        BodyPoint::KneeLeft,
        BodyPoint::KneeRight,
    ];

    /// Position in [`BodyPoint::ALL`] and in the arrays of this module.
    pub const fn index(self) -> usize {
        match self {
            BodyPoint::Torso => 0,
            BodyPoint::Hip => 1,
            BodyPoint::KneeLeft => 2,
            BodyPoint::KneeRight => 3,
        }
    }

    /// A short lower-case name (`torso`, `hip`, `knee_left`, `knee_right`).
    pub const fn name(self) -> &'static str {
        match self {
            BodyPoint::Torso => "torso",
            BodyPoint::Hip => "hip",
            BodyPoint::KneeLeft => "knee_left",
            BodyPoint::KneeRight => "knee_right",
        }
    }
}

/// The Jacobian of a point's position with respect to `q`: its velocity is `J q'` and
/// the generalised force of a force `F` acting at it is `J^T F`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PointJacobian {
    /// `d(x)/dq` (m per m or rad).
    pub x: Coords,
    /// `d(y)/dq`.
    pub y: Coords,
}

impl PointJacobian {
    /// The point's velocity `J q'` (m/s).
    pub fn velocity(&self, qd: &Coords) -> Vec2 {
        Vec2::new(dot(&self.x, qd), dot(&self.y, qd))
    }

    /// Adds the generalised force `J^T F` of a force `F` (N) at the point to `out`
    /// (N for the base rows, N m for the angles).
    pub fn add_generalized_force(&self, force: Vec2, out: &mut Coords) {
        for ((o, jx), jy) in out.iter_mut().zip(&self.x).zip(&self.y) {
            *o += jx * force.x + jy * force.y;
        }
    }
}

#[inline(always)]
fn dot(a: &Coords, b: &Coords) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The body points' contact at one state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BodyContact {
    /// The ground's force on each point, [`BodyPoint::ALL`] order (N).
    pub forces: [Vec2; BODY_POINTS],
    /// Their generalised force `sum J_p^T F_p` (N, N m).
    pub generalized: Coords,
    /// Whether any point is below the ground (otherwise every force is zero).
    pub touching: bool,
}

impl<T: Trig> Model<T> {
    /// The Jacobian of a body point's position, from precomputed trig terms.
    pub fn body_point_jacobian(&self, t: &TrigTerms, point: BodyPoint) -> PointJacobian {
        let p = &self.p;
        let mut j = PointJacobian::default();
        j.x[idx::X0] = 1.0;
        j.y[idx::Y0] = 1.0;
        if point == BodyPoint::Torso {
            return j;
        }
        // hip = (x0, y0) - r0 (sin alpha, cos alpha)
        j.x[idx::ALPHA] = -p.r0 * t.alpha.cos;
        j.y[idx::ALPHA] = p.r0 * t.alpha.sin;
        let (thigh, beta) = match point {
            BodyPoint::KneeLeft => (t.thigh_l, idx::BETA_L),
            BodyPoint::KneeRight => (t.thigh_r, idx::BETA_R),
            BodyPoint::Torso | BodyPoint::Hip => return j,
        };
        // knee = hip - l1 (sin th, cos th) with th = alpha - beta
        let cx = p.l1 * thigh.cos;
        let sy = p.l1 * thigh.sin;
        j.x[idx::ALPHA] -= cx;
        j.y[idx::ALPHA] += sy;
        j.x[beta] = cx;
        j.y[beta] = -sy;
        j
    }

    /// Position and velocity of a body point, from precomputed trig terms.
    pub fn body_point(&self, t: &TrigTerms, s: &State, point: BodyPoint) -> Point {
        let p = &self.p;
        let (x0, y0) = (s.q[idx::X0], s.q[idx::Y0]);
        let (hx, hy) = (x0 - p.r0 * t.alpha.sin, y0 - p.r0 * t.alpha.cos);
        let pos = match point {
            BodyPoint::Torso => Vec2::new(x0, y0),
            BodyPoint::Hip => Vec2::new(hx, hy),
            BodyPoint::KneeLeft => Vec2::new(hx - p.l1 * t.thigh_l.sin, hy - p.l1 * t.thigh_l.cos),
            BodyPoint::KneeRight => Vec2::new(hx - p.l1 * t.thigh_r.sin, hy - p.l1 * t.thigh_r.cos),
        };
        let vel = self.body_point_jacobian(t, point).velocity(&s.qd);
        Point { pos, vel }
    }

    /// The ground's forces on the body points (the law of [`GroundContact::force`] at
    /// each) and their generalised force, from precomputed trig terms.
    #[inline]
    pub fn body_contact(&self, ground: &GroundContact, t: &TrigTerms, s: &State) -> BodyContact {
        // Cheap test first, inlined: a standing robot has every body point well above the
        // ground, and then nothing else is computed.
        let heights = self.body_point_heights(t, s);
        if heights.iter().all(|&y| y >= ground.ground_height) {
            return BodyContact::default();
        }
        self.body_contact_touching(ground, t, s, &heights)
    }

    /// The heights of the body points (m), [`BodyPoint::ALL`] order.
    #[inline(always)]
    fn body_point_heights(&self, t: &TrigTerms, s: &State) -> [f32; BODY_POINTS] {
        let p = &self.p;
        let y0 = s.q[idx::Y0];
        let hy = y0 - p.r0 * t.alpha.cos;
        [y0, hy, hy - p.l1 * t.thigh_l.cos, hy - p.l1 * t.thigh_r.cos]
    }

    /// [`Model::body_contact`] once a point is below the ground (or a height is NaN).
    #[inline(never)]
    fn body_contact_touching(
        &self,
        ground: &GroundContact,
        t: &TrigTerms,
        s: &State,
        heights: &[f32; BODY_POINTS],
    ) -> BodyContact {
        let mut out = BodyContact::default();
        for (point, &y) in BodyPoint::ALL.iter().zip(heights) {
            if y >= ground.ground_height {
                continue;
            }
            let pt = self.body_point(t, s, *point);
            let f = ground.force(&pt);
            if let Some(slot) = out.forces.get_mut(point.index()) {
                *slot = f;
            }
            self.body_point_jacobian(t, *point)
                .add_generalized_force(f, &mut out.generalized);
            out.touching = true;
        }
        out
    }

    /// `q''` with an extra generalised force `extra` (N, N m) on the right-hand side:
    /// solves `A q'' = b(q', M, F) + extra`. Every input is tested (a non-finite trig term
    /// is a position), and the result too.
    pub fn forward_dynamics_generalized(
        &self,
        t: &TrigTerms,
        qd: &Coords,
        m: &JointTorques,
        f: &FootForces,
        extra: &Coords,
    ) -> Result<Coords, ModelError> {
        check_solve_inputs(t, qd, m, f)?;
        if !all_finite(extra) {
            return Err(ModelError::NonFiniteInput(InputKind::GeneralizedForce));
        }
        let mut b = self.rhs(t, qd, m, f);
        for (bi, e) in b.iter_mut().zip(extra) {
            *bi += e;
        }
        let qdd = self.mass_matrix(t).factor()?.solve(&b);
        if all_finite(&qdd) {
            Ok(qdd)
        } else {
            Err(ModelError::NonFiniteResult)
        }
    }

    /// [`Model::held_friction_forces`] inside [`step_with_body_contact`](Self::step_with_body_contact),
    /// whose `ground` is validated and whose `tangential` came finite from
    /// [`Model::implicit_friction`]: one finiteness test of the state, the trig terms and
    /// the forces together instead of one per input, and on a failure the checked
    /// function for its exact error (the same `Result` bit for bit).
    #[inline]
    fn step_held_friction_forces(
        &self,
        ground: &GroundContact,
        t: &TrigTerms,
        st: &State,
        tangential: [f32; 2],
    ) -> Result<FootForces, ModelError> {
        let f = self.held_friction_forces_unchecked(ground, t, st, tangential);
        let sum = sum_of(&st.q)
            + sum_of(&st.qd)
            + sum_of(&trig_values(t))
            + sum_of(&[f.left.x, f.left.y, f.right.x, f.right.y]);
        if sum * 0.0 == 0.0 {
            Ok(f)
        } else {
            self.held_friction_forces_cold(ground, t, st, tangential)
        }
    }

    /// The checked [`Model::held_friction_forces`] off the hot path.
    #[cold]
    #[inline(never)]
    fn held_friction_forces_cold(
        &self,
        ground: &GroundContact,
        t: &TrigTerms,
        st: &State,
        tangential: [f32; 2],
    ) -> Result<FootForces, ModelError> {
        self.held_friction_forces(ground, t, st, tangential)
    }

    /// `q''` at a stage of [`step_with_body_contact`](Self::step_with_body_contact): the
    /// feet with their held friction, the body points with the contact law.
    fn stage_accelerations(
        &self,
        ground: &GroundContact,
        st: &State,
        m: &JointTorques,
        tangential: [f32; 2],
    ) -> Result<Coords, ModelError> {
        let t = self.trig_terms(&st.q);
        let forces = self.step_held_friction_forces(ground, &t, st, tangential)?;
        let body = self.body_contact(ground, &t, st);
        if body.touching {
            self.forward_dynamics_generalized(&t, &st.qd, m, &forces, &body.generalized)
        } else {
            self.forward_dynamics_unchecked(&t, &st.qd, m, &forces)
        }
    }

    /// [`crate::Integrator::Rk4ImplicitFriction`] on `ground` with contact at every body
    /// point too: one RK4 step of `dt` seconds under the joint moments `m` (held). The
    /// feet's friction is solved implicitly at the start of the step and held, as there
    /// (without the body points' forces in its velocity prediction: they enter every
    /// stage's `q''`, not the feet's friction solve); the body points' forces follow the
    /// contact law at every stage. Errors as [`crate::Integrator::step`] does; the input
    /// state is left as it was.
    #[inline]
    pub fn step_with_body_contact(
        &self,
        ground: &GroundContact,
        s: &State,
        m: &JointTorques,
        dt: f32,
    ) -> Result<Step, ModelError> {
        self.step_with_body_contact_trig(ground, &self.trig_terms(&s.q), s, m, dt)
    }

    /// [`Model::step_with_body_contact`] with the trigonometric terms `t` of `s.q` already
    /// at hand (a caller that keeps them for its state saves one evaluation a step): the
    /// same result bit for bit when `t` is [`Model::trig_terms`] of `s.q`, which it must
    /// be. `t` is tested for finiteness only (a non-finite term is
    /// [`ModelError::NonFiniteInput`] of [`InputKind::Position`]), not against `s.q`:
    /// with other terms the first stage and the returned foot forces use them while the
    /// later stages evaluate their own, so the result is no robot's step (still checked
    /// finite, never a panic).
    pub fn step_with_body_contact_trig(
        &self,
        ground: &GroundContact,
        t: &TrigTerms,
        s: &State,
        m: &JointTorques,
        dt: f32,
    ) -> Result<Step, ModelError> {
        check_state(s)?;
        check_inputs(m, &FootForces::ZERO)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ModelError::NonFiniteInput(InputKind::Step));
        }
        ground.validate()?;
        // The state, moments, step and ground are tested above: only the trig terms are
        // left of `implicit_friction`'s input tests.
        check_trig(t)?;
        let held = self.implicit_friction_checked_inputs(ground, t, s, m, dt)?;
        let tangential = held.tangential;
        let mut a1 = held.qdd;
        let body = self.body_contact(ground, t, s);
        if body.touching {
            // q'' is linear in the right-hand side: add A^-1 Q.
            let dq = self.mass_matrix(t).factor()?.solve(&body.generalized);
            for (a, d) in a1.iter_mut().zip(dq) {
                *a += d;
            }
        }
        let next = rk4(s, dt, &a1, |st| {
            self.stage_accelerations(ground, st, m, tangential)
        })?;
        // The held forces at `s`, as `step_held_friction_forces` would give them: its
        // tests passed in `implicit_friction` already (the state, the terms, finite normal
        // and tangential forces).
        if all_finite(&next.q) && all_finite(&next.qd) {
            Ok(Step {
                state: next,
                foot_forces: held.foot_forces,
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
    use crate::types::DOF;
    use crate::{Integrator, Params};

    fn model() -> Model<Minimax> {
        Model::with_trig(Params::RABBIT).unwrap()
    }

    fn state(seed: u32) -> State {
        let mut x = seed.wrapping_mul(2_654_435_761).max(1);
        let mut r = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            (x as f32 / u32::MAX as f32 - 0.5) * 4.0
        };
        let mut s = State::default();
        for v in s.q.iter_mut().chain(s.qd.iter_mut()) {
            *v = r();
        }
        s
    }

    #[test]
    fn body_points_match_the_model_kinematics() {
        let m = model();
        for n in 0..200 {
            let s = state(n + 1);
            let t = m.trig_terms(&s.q);
            let k = m.kinematics_with(&t, &s);
            let want = [k.torso, k.hip, k.left.knee, k.right.knee];
            for (bp, w) in BodyPoint::ALL.iter().zip(want) {
                let p = m.body_point(&t, &s, *bp);
                for (a, b) in [
                    (p.pos.x, w.pos.x),
                    (p.pos.y, w.pos.y),
                    (p.vel.x, w.vel.x),
                    (p.vel.y, w.vel.y),
                ] {
                    assert!((a - b).abs() < 1e-5 * (1.0 + b.abs()), "{bp:?}: {a} vs {b}");
                }
            }
        }
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let m = model();
        let s = state(7);
        let t = m.trig_terms(&s.q);
        let h = 1e-3f32;
        for bp in BodyPoint::ALL {
            let j = m.body_point_jacobian(&t, bp);
            for i in 0..DOF {
                let mut up = s;
                let mut dn = s;
                up.q[i] += h;
                dn.q[i] -= h;
                let pu = m.body_point(&m.trig_terms(&up.q), &up, bp).pos;
                let pd = m.body_point(&m.trig_terms(&dn.q), &dn, bp).pos;
                let (dx, dy) = ((pu.x - pd.x) / (2.0 * h), (pu.y - pd.y) / (2.0 * h));
                assert!(
                    (dx - j.x[i]).abs() < 2e-3,
                    "{bp:?} x/q{i}: {dx} vs {}",
                    j.x[i]
                );
                assert!(
                    (dy - j.y[i]).abs() < 2e-3,
                    "{bp:?} y/q{i}: {dy} vs {}",
                    j.y[i]
                );
            }
        }
    }

    #[test]
    fn a_torso_force_enters_the_base_rows_only() {
        let m = model();
        let s = state(3);
        let t = m.trig_terms(&s.q);
        let mut q = [0.0; DOF];
        m.body_point_jacobian(&t, BodyPoint::Torso)
            .add_generalized_force(Vec2::new(2.0, -3.0), &mut q);
        assert_eq!(q, [2.0, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn without_body_contact_the_step_is_the_models_bit_for_bit() {
        let m = model();
        let g = GroundContact::DEFAULT;
        // Feet 2 cm above the floor, falling: they land and carry the robot for a while.
        let mut s = State::default();
        s.q[idx::BETA_L] = 0.3;
        s.q[idx::BETA_R] = -0.2;
        s.q[idx::GAMMA_L] = 0.4;
        s.q[idx::GAMMA_R] = 0.5;
        let t = m.trig_terms(&s.q);
        let lowest = m
            .feet(&t, &s)
            .iter()
            .map(|f| f.pos.y)
            .fold(f32::MAX, f32::min);
        s.q[idx::Y0] = 0.02 - lowest;
        s.qd[idx::Y0] = -0.5;
        // Knees held a little (they fold slowly rather than at once).
        let torques = JointTorques::from_array([0.0, 0.0, -20.0, -20.0]);
        let (mut a, mut b) = (s, s);
        let mut foot_contact_steps = 0;
        for _ in 0..800 {
            let sa = Integrator::Rk4ImplicitFriction
                .step(&m, Some(&g), &a, &torques, 0.25e-3)
                .unwrap();
            let sb = m.step_with_body_contact(&g, &b, &torques, 0.25e-3).unwrap();
            assert_eq!(sa, sb);
            (a, b) = (sa.state, sb.state);
            let t = m.trig_terms(&b.q);
            assert!(!m.body_contact(&g, &t, &b).touching);
            let feet = m.feet(&t, &b);
            if feet.iter().any(|f| f.pos.y < g.ground_height) {
                foot_contact_steps += 1;
            }
        }
        assert!(foot_contact_steps > 150, "{foot_contact_steps}");
    }

    #[test]
    fn a_body_point_below_the_ground_is_pushed_up() {
        let m = model();
        let g = GroundContact::DEFAULT;
        // Lying flat on the back, 1 cm into the floor, legs along the ground.
        let mut s = State::default();
        s.q[idx::ALPHA] = -core::f32::consts::FRAC_PI_2;
        s.q[idx::Y0] = -0.01;
        s.q[idx::GAMMA_L] = 0.1;
        s.q[idx::GAMMA_R] = 0.1;
        let t = m.trig_terms(&s.q);
        let c = m.body_contact(&g, &t, &s);
        assert!(c.touching);
        for bp in BodyPoint::ALL {
            let f = c.forces[bp.index()];
            assert!(f.y > 0.0, "{bp:?} {f:?}");
        }
        assert!(c.generalized[idx::Y0] > 0.0);
    }
}
