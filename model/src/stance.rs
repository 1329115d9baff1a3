//! Two-link inverse kinematics of a leg and the standing posture built from it: the one
//! definition the firmware's controller, its simulation HAL and the host's plant share.

use crate::contact::GroundContact;
use crate::error::{all_finite, InputKind, ModelError};
use crate::math::{atan2, sqrt};
use crate::params::Model;
use crate::trig::Trig;
use crate::types::{idx, State, Vec2, DOF};

/// Hip and knee angles of one leg, as in [`State::q`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LegAngles {
    /// Hip angle `beta` (rad).
    pub beta: f32,
    /// Knee angle `gamma` (rad), not negative (the knee bends one way).
    pub gamma: f32,
}

/// A standing posture: the feet on the ground at `x = +-half_stance` (left forward), the
/// hip `hip_height` above the feet and placed so that the centre of mass is over the
/// feet's midpoint `x = 0`, the torso at `alpha`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Stance {
    /// Height of the hip above the feet (m).
    pub hip_height: f32,
    /// Half the distance between the feet (m).
    pub half_stance: f32,
    /// Torso angle from the vertical, clockwise (rad).
    pub alpha: f32,
}

/// Rounds of the fixed-point iteration that puts the centre of mass over the feet: its
/// offset from the hip depends on the pose; the error shrinks by about 10x a round.
const COM_ROUNDS: usize = 6;

impl<T: Trig> Model<T> {
    /// The hip and knee angles that put the foot at `hip_to_foot` (m, world frame) from
    /// the hip with the torso at `alpha` (rad), knee bent forward. Out-of-reach targets
    /// (farther than `l1 + l2`, nearer than `|l1 - l2|`) give the nearest pose, the leg
    /// straight (or folded) along the line to the target: what a controller aiming at a
    /// point it cannot quite reach wants. A plain building block: NaN in gives NaN out
    /// (in `beta`), never a panic; [`leg_ik`](Self::leg_ik) validates.
    #[inline]
    pub fn leg_ik_nearest(&self, hip_to_foot: Vec2, alpha: f32) -> LegAngles {
        let (l1, l2) = (self.p.l1, self.p.l2);
        let c = knee_cosine(l1, l2, hip_to_foot);
        // Not `f32::clamp`: a NaN must not pass as a valid cosine to `atan2` below.
        let c = if c >= -1.0 {
            if c <= 1.0 {
                c
            } else {
                1.0
            }
        } else {
            -1.0
        };
        self.leg_angles(hip_to_foot, alpha, c)
    }

    /// The hip and knee angles that put the foot at `hip_to_foot` (m, world frame) from
    /// the hip with the torso at `alpha` (rad), knee bent forward. Errors on a non-finite
    /// input and with [`ModelError::OutOfReach`] if no pose of the leg reaches the target.
    pub fn leg_ik(&self, hip_to_foot: Vec2, alpha: f32) -> Result<LegAngles, ModelError> {
        if !all_finite(&[hip_to_foot.x, hip_to_foot.y, alpha]) {
            return Err(ModelError::NonFiniteInput(InputKind::Position));
        }
        let c = knee_cosine(self.p.l1, self.p.l2, hip_to_foot);
        // Also refuses the NaN of an overflowed `|d|^2`.
        if !(-1.0..=1.0).contains(&c) {
            return Err(ModelError::OutOfReach);
        }
        let a = self.leg_angles(hip_to_foot, alpha, c);
        if all_finite(&[a.beta, a.gamma]) {
            Ok(a)
        } else {
            Err(ModelError::NonFiniteResult)
        }
    }

    /// The angles for the knee cosine `c` in `[-1, 1]` (NaN passes through).
    #[inline(always)]
    fn leg_angles(&self, d: Vec2, alpha: f32, c: f32) -> LegAngles {
        let (l1, l2) = (self.p.l1, self.p.l2);
        let gamma = atan2(sqrt(1.0 - c * c), c);
        let (sg, cg) = T::sin_cos(gamma);
        // The foot is at -(l1 u(th1) + l2 u(th1 + gamma)) from the hip, u(th) = (sin, cos):
        // the direction of -d is th1 plus the angle the shank adds.
        let phi = atan2(-d.x, -d.y);
        let thigh = phi - atan2(l2 * sg, l1 + l2 * cg);
        LegAngles {
            beta: alpha - thigh,
            gamma,
        }
    }

    /// The state of `stance` at rest on `ground`: both feet sunk to the contact springs'
    /// static depth with half the weight on each (`m g / (2 k)` below
    /// [`GroundContact::ground_height`]), zero velocity. Errors on invalid contact
    /// parameters, a non-finite stance, or [`ModelError::OutOfReach`] if the legs cannot
    /// reach the feet.
    pub fn standing_state(
        &self,
        stance: &Stance,
        ground: &GroundContact,
    ) -> Result<State, ModelError> {
        ground.validate()?;
        if !all_finite(&[stance.hip_height, stance.half_stance, stance.alpha]) {
            return Err(ModelError::NonFiniteInput(InputKind::Position));
        }
        let p = &self.p;
        let sink = 0.5 * p.total_mass() * p.g / ground.stiffness;
        let foot_y = ground.ground_height - sink;
        let mut hip = Vec2::new(0.0, foot_y + stance.hip_height);
        let (sa, ca) = T::sin_cos(stance.alpha);
        let mut s = State {
            q: [0.0; DOF],
            qd: [0.0; DOF],
        };
        for _ in 0..COM_ROUNDS {
            let left = self.leg_ik(Vec2::new(stance.half_stance, foot_y) - hip, stance.alpha)?;
            let right = self.leg_ik(Vec2::new(-stance.half_stance, foot_y) - hip, stance.alpha)?;
            s.q[idx::X0] = hip.x + p.r0 * sa;
            s.q[idx::Y0] = hip.y + p.r0 * ca;
            s.q[idx::ALPHA] = stance.alpha;
            s.q[idx::BETA_L] = left.beta;
            s.q[idx::BETA_R] = right.beta;
            s.q[idx::GAMMA_L] = left.gamma;
            s.q[idx::GAMMA_R] = right.gamma;
            hip.x -= self.kinematics(&s)?.com.pos.x;
        }
        Ok(s)
    }
}

/// `cos(gamma)` by the law of cosines, `|d|^2 = l1^2 + l2^2 + 2 l1 l2 cos(gamma)`.
#[inline(always)]
fn knee_cosine(l1: f32, l2: f32, d: Vec2) -> f32 {
    let r2 = d.x * d.x + d.y * d.y;
    (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;

    fn model() -> Model {
        Model::new(Params::RABBIT).expect("valid")
    }

    #[test]
    fn ik_round_trips_through_the_model_kinematics() {
        let m = model();
        for (alpha, beta, gamma) in [(0.0, 0.3, 0.6), (0.1, -0.4, 1.2), (-0.2, 0.9, 0.2)] {
            let mut s = State::default();
            s.q[idx::ALPHA] = alpha;
            s.q[idx::BETA_L] = beta;
            s.q[idx::GAMMA_L] = gamma;
            let k = m.kinematics(&s).expect("finite");
            let target = k.left.foot.pos - k.hip.pos;
            for a in [
                m.leg_ik(target, alpha).expect("reachable"),
                m.leg_ik_nearest(target, alpha),
            ] {
                assert!((a.beta - beta).abs() < 1e-4, "{a:?} vs {beta}");
                assert!((a.gamma - gamma).abs() < 1e-3, "{a:?} vs {gamma}");
                // Forward kinematics of the answer hits the target.
                s.q[idx::BETA_L] = a.beta;
                s.q[idx::GAMMA_L] = a.gamma;
                let k2 = m.kinematics(&s).expect("finite");
                let miss = k2.left.foot.pos - k2.hip.pos - target;
                assert!(miss.x.abs() < 1e-4 && miss.y.abs() < 1e-4, "{miss:?}");
            }
        }
    }

    #[test]
    fn unreachable_targets_are_errors_and_the_nearest_pose_is_straight() {
        let m = model();
        let far = Vec2::new(0.0, -2.0);
        assert_eq!(m.leg_ik(far, 0.0), Err(ModelError::OutOfReach));
        let straight = m.leg_ik_nearest(far, 0.0);
        assert!(straight.gamma.abs() < 1e-3 && straight.beta.abs() < 1e-3);
        // Nearer than |l1 - l2| (0 for RABBIT) is impossible there; the hip itself is not.
        assert_eq!(
            m.leg_ik(Vec2::new(1e30, 1e30), 0.0),
            Err(ModelError::OutOfReach)
        );
        let folded = m.leg_ik_nearest(Vec2::ZERO, 0.0);
        assert!(folded.beta.is_finite() && folded.gamma.is_finite());
        for bad in [f32::NAN, f32::INFINITY] {
            assert_eq!(
                m.leg_ik(Vec2::new(bad, -0.5), 0.0),
                Err(ModelError::NonFiniteInput(InputKind::Position))
            );
            assert_eq!(
                m.leg_ik(Vec2::new(0.0, -0.5), bad),
                Err(ModelError::NonFiniteInput(InputKind::Position))
            );
        }
        assert!(m
            .leg_ik_nearest(Vec2::new(f32::NAN, -0.5), 0.0)
            .beta
            .is_nan());
    }

    #[test]
    fn the_standing_state_has_its_feet_at_the_static_sink_and_is_at_rest() {
        let m = model();
        let ground = GroundContact {
            ground_height: 0.3,
            ..GroundContact::DEFAULT
        };
        let stance = Stance {
            hip_height: 0.72,
            half_stance: 0.12,
            alpha: 0.05,
        };
        let s = m.standing_state(&stance, &ground).expect("reachable");
        let sink = 0.5 * m.params().total_mass() * m.params().g / ground.stiffness;
        let k = m.kinematics(&s).expect("finite");
        for foot in [k.left.foot.pos, k.right.foot.pos] {
            assert!((foot.y - (0.3 - sink)).abs() < 1e-5, "{foot:?}");
        }
        assert!((k.left.foot.pos.x - 0.12).abs() < 1e-4);
        assert!((k.right.foot.pos.x + 0.12).abs() < 1e-4);
        assert!((k.hip.pos.y - k.left.foot.pos.y - 0.72).abs() < 1e-5);
        assert!(k.com.pos.x.abs() < 1e-4, "{:?}", k.com);
        assert_eq!(s.q[idx::ALPHA], 0.05);
        assert_eq!(s.qd, [0.0; DOF]);
    }

    #[test]
    fn a_stance_out_of_reach_or_on_a_bad_ground_is_refused() {
        let m = model();
        let ok = Stance {
            hip_height: 0.74,
            half_stance: 0.1,
            alpha: 0.0,
        };
        let tall = Stance {
            hip_height: 0.9,
            ..ok
        };
        assert_eq!(
            m.standing_state(&tall, &GroundContact::DEFAULT),
            Err(ModelError::OutOfReach)
        );
        let soft = GroundContact {
            stiffness: 0.0,
            ..GroundContact::DEFAULT
        };
        assert!(m.standing_state(&ok, &soft).is_err());
        let nan = Stance {
            alpha: f32::NAN,
            ..ok
        };
        assert_eq!(
            m.standing_state(&nan, &GroundContact::DEFAULT),
            Err(ModelError::NonFiniteInput(InputKind::Position))
        );
    }
}
