//! The controller: the fall checks and the model-based standing controller.
//!
//! Standing, each tick:
//! 1. Hip target: upright torso, `hip_height` above the feet, shifted so that the centre
//!    of mass moves over the feet midpoint, against the CoM velocity (a capture-point-like
//!    term).
//! 2. Posture reference: 2-link inverse kinematics ([`Model::leg_ik_nearest`]) from the
//!    hip target to the *measured* feet, torso upright, so the reference is one the robot
//!    reaches without moving its feet. With both feet planted the legs and the ground form a closed chain: holding the
//!    four joints at that reference holds the hip and the torso angle, so the joint
//!    feedback is the balance feedback.
//! 3. Feed-forward: the model's inverse dynamics at the measured posture with `q'' = 0`
//!    and the weight split between the feet by the lever rule on the CoM's x (vertical
//!    forces only, so no foot is asked to rely on friction): gravity and contact
//!    compensation, so the feedback only has to correct errors.
//! 4. Feedback: joint PD (torque gains) to the reference; then soft joint limits and
//!    saturation.

use biped_model::{idx, FootForces, JointTorques, Model, ModelError, State, Trig, TrigTerms, Vec2};

use crate::config::ControllerConfig;
use crate::estimator::Estimate;
use crate::fault::FaultReason;
use crate::hal::Joint;
use crate::math::{clamp, clamp_abs};

/// The standing controller's output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StandOutput {
    /// Saturated joint moments (N m).
    pub torques: JointTorques,
    /// Joints whose moment was clipped, as bits `1 << Joint::index()`.
    pub saturated: u8,
    /// Joints whose moment came out NaN or infinite *before* saturation, as bits
    /// `1 << Joint::index()`. Saturation turns NaN into `-limit`, so the caller must
    /// check this, not the saturated torques: non-zero means do not send.
    pub non_finite: u8,
    /// The hip position aimed for (m, world frame).
    pub hip_target: Vec2,
}

impl ControllerConfig {
    fn torque_limit(&self, j: Joint) -> f32 {
        if j.is_hip() {
            self.hip_torque_limit_nm
        } else {
            self.knee_torque_limit_nm
        }
    }

    fn gains(&self, j: Joint) -> (f32, f32) {
        if j.is_hip() {
            (self.hip_kp_nm_rad, self.hip_kd_nm_s_rad)
        } else {
            (self.knee_kp_nm_rad, self.knee_kd_nm_s_rad)
        }
    }

    fn range(&self, j: Joint) -> (f32, f32) {
        if j.is_hip() {
            self.hip_range_rad
        } else {
            self.knee_range_rad
        }
    }
}

/// The fall checks on an estimate: `Some` reason if the robot is falling.
pub fn fall_check(cfg: &ControllerConfig, est: &Estimate) -> Option<FaultReason> {
    fall_check_with_tilt(cfg, est, est.state.q[idx::ALPHA])
}

/// [`fall_check`] with the torso tilt `tilt_rad` from elsewhere (the walking controller's
/// own: the estimator's tilt jolts by up to 0.3 rad around touchdowns while walking).
pub fn fall_check_with_tilt(
    cfg: &ControllerConfig,
    est: &Estimate,
    tilt_rad: f32,
) -> Option<FaultReason> {
    let k = &est.kinematics;
    let ground = 0.5 * (k.left.foot.pos.y + k.right.foot.pos.y);
    if !(tilt_rad.abs() <= cfg.fall_tilt_rad) {
        Some(FaultReason::FallTilt)
    } else if !(k.hip.pos.y - ground >= cfg.fall_hip_height_m) {
        Some(FaultReason::FallHipLow)
    } else {
        None
    }
}

/// One tick of the standing controller.
pub fn stand<T: Trig>(
    model: &Model<T>,
    cfg: &ControllerConfig,
    est: &Estimate,
) -> Result<StandOutput, ModelError> {
    stand_with(model, cfg, est, &model.trig_terms(&est.state.q))
}

/// [`stand`] with the trigonometric terms `t` of `est.state.q` at hand (the estimator's,
/// [`crate::estimator::Estimator::trig_terms`]): the same result, without evaluating them
/// again.
pub fn stand_with<T: Trig>(
    model: &Model<T>,
    cfg: &ControllerConfig,
    est: &Estimate,
    t: &TrigTerms,
) -> Result<StandOutput, ModelError> {
    stand_shifted(model, cfg, est, t, 0.0)
}

/// [`stand_with`] with the hip target moved forward by `hip_offset_m` (m) beyond where the
/// centre-of-mass terms put it: the integral that a stand before a walk adds so that the
/// model's centre of mass reaches the feet midpoint under a load the model does not know
/// (see `Robot`'s launch trim). `stand_with` is this with 0.
pub fn stand_shifted<T: Trig>(
    model: &Model<T>,
    cfg: &ControllerConfig,
    est: &Estimate,
    t: &TrigTerms,
    hip_offset_m: f32,
) -> Result<StandOutput, ModelError> {
    let p = model.params();
    let s = &est.state;
    let k = &est.kinematics;
    let feet = [k.left.foot, k.right.foot];
    let [left, right] = feet;
    let weight = p.total_mass() * p.g;

    // 1. Hip target.
    let mid_x = 0.5 * (left.pos.x + right.pos.x);
    let ground = 0.5 * (left.pos.y + right.pos.y);
    let com = k.com;
    let shift = cfg.com_gain * (mid_x - com.pos.x) - cfg.com_velocity_gain_s * com.vel.x;
    let hip_target = Vec2::new(
        k.hip.pos.x + shift + hip_offset_m,
        ground + cfg.hip_height_m,
    );

    // 2. Posture reference to the measured feet, torso upright.
    // The nearest pose if a foot is out of reach: aim as far as the leg goes.
    let leg_l = model.leg_ik_nearest(left.pos - hip_target, cfg.torso_pitch_rad);
    let leg_r = model.leg_ik_nearest(right.pos - hip_target, cfg.torso_pitch_rad);
    let reference = [leg_l.beta, leg_r.beta, leg_l.gamma, leg_r.gamma];

    // 3. Feed-forward: hold the measured posture against gravity with the weight on the
    //    feet by the lever rule. Velocities are left out: they are the noisiest input
    //    and the damping below handles them.
    let share_left = match est.contact {
        [true, true] => {
            let span = right.pos.x - left.pos.x;
            if span.abs() > 1e-3 {
                clamp((right.pos.x - com.pos.x) / span, 0.0, 1.0)
            } else {
                0.5
            }
        }
        [true, false] => 1.0,
        [false, true] => 0.0,
        [false, false] => 0.0,
    };
    let vertical = if est.contact.iter().any(|&c| c) {
        weight
    } else {
        0.0
    };
    let forces = FootForces {
        left: Vec2::new(0.0, vertical * share_left),
        right: Vec2::new(0.0, vertical * (1.0 - share_left)),
    };
    let still = State {
        q: s.q,
        qd: [0.0; biped_model::DOF],
    };
    let id = model.inverse_dynamics_with(t, &still, &[0.0; biped_model::DOF], &forces)?;

    // 4. Joint PD to the reference.
    let joint_q = [
        s.q[idx::BETA_L],
        s.q[idx::BETA_R],
        s.q[idx::GAMMA_L],
        s.q[idx::GAMMA_R],
    ];
    let joint_qd = [
        s.qd[idx::BETA_L],
        s.qd[idx::BETA_R],
        s.qd[idx::GAMMA_L],
        s.qd[idx::GAMMA_R],
    ];
    let mut torques = id.torques.to_array();
    let mut saturated = 0u8;
    let mut non_finite = 0u8;
    for ((t, j), ((&q, &qd), r)) in torques
        .iter_mut()
        .zip(Joint::ALL)
        .zip(joint_q.iter().zip(&joint_qd).zip(reference))
    {
        let (lo, hi) = cfg.range(j);
        let (kp, kd) = cfg.gains(j);
        *t += kp * (clamp(r, lo, hi) - q) - kd * qd;
        if q < lo {
            *t += cfg.limit_stiffness_nm_rad * (lo - q);
        } else if q > hi {
            *t += cfg.limit_stiffness_nm_rad * (hi - q);
        }
        if !t.is_finite() {
            non_finite |= 1 << j.index();
        }
        let limit = cfg.torque_limit(j);
        if !(t.abs() <= limit) {
            saturated |= 1 << j.index();
        }
        *t = clamp_abs(*t, limit);
    }
    Ok(StandOutput {
        torques: JointTorques::from_array(torques),
        saturated,
        non_finite,
        hip_target,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::estimator::Estimator;
    use crate::sensors::Measurements;
    use biped_model::Params;

    #[test]
    fn stand_with_the_estimators_terms_is_stand() {
        let model = Model::new(Params::RABBIT).expect("valid");
        let cfg = Config::DEFAULT;
        let mut e = Estimator::new(cfg.estimator);
        for i in 0..20 {
            let mut m = Measurements::default();
            m.imu.accel = Vec2::new(-0.5, 9.8);
            m.imu.gyro_z = 0.01 * i as f32;
            for (j, a) in m.joints.iter_mut().zip([0.3, -0.2, 0.5, 0.4]) {
                j.angle = a + 0.01 * i as f32;
                j.velocity = 0.1;
            }
            let est = *e.update(&model, &m, 0, 1e-3, 2e-3);
            let t = *e.trig_terms().expect("updated");
            let a = stand(&model, &cfg.controller, &est).expect("stands");
            let b = stand_with(&model, &cfg.controller, &est, &t).expect("stands");
            assert_eq!(
                a.torques.to_array().map(f32::to_bits),
                b.torques.to_array().map(f32::to_bits)
            );
            assert_eq!(a, b);
        }
    }
}
