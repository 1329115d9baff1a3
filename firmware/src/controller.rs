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

use biped_model::{
    idx, FootForces, JointTorques, Kinematics, LegPoints, Model, ModelError, State, Trig,
    TrigTerms, Vec2,
};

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
    /// The saturated moments less the feed-forward (N m), in [`JointTorques::to_array`]
    /// order: what the model's gravity and contact terms left to the feedback, for
    /// [`unmodelled_weight_n`].
    pub feedback: [f32; 4],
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
    let feed_forward = id.torques.to_array();
    let mut torques = feed_forward;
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
    let mut feedback = [0.0; 4];
    for ((f, t), ff) in feedback.iter_mut().zip(torques).zip(feed_forward) {
        *f = t - ff;
    }
    Ok(StandOutput {
        torques: JointTorques::from_array(torques),
        saturated,
        non_finite,
        hip_target,
        feedback,
    })
}

/// The vertical ground force (N, up) that the feet carry beyond what the stand's
/// feed-forward assumed, from its joint `feedback` ([`StandOutput::feedback`]) at the
/// points `k`: a load the model does not know (a payload). At rest a joint's moment is its
/// gravity term less the foot force's virtual work (`tau_j = G_j - (dp_foot/dq_j) . F`),
/// so the feedback that holds the pose is `-(dp_foot/dq_j) . dF`, two equations per leg
/// for the foot force's error `dF`; the torso's own point moves with no joint, so a
/// payload on it shows only through `dF`. Quasi-static: accelerations read as load. 0
/// for a leg stretched straight (the two equations then coincide).
pub fn unmodelled_weight_n(k: &Kinematics, feedback: &[f32; 4]) -> f32 {
    leg_force_error(k.hip.pos, &k.left, feedback[0], feedback[2]).y
        + leg_force_error(k.hip.pos, &k.right, feedback[1], feedback[3]).y
}

/// The foot force error (N) of one leg from its hip and knee feedback (N m).
fn leg_force_error(hip: Vec2, leg: &LegPoints, hip_nm: f32, knee_nm: f32) -> Vec2 {
    // The thigh's absolute angle is alpha - beta and the shank's that plus gamma, each
    // point `below` its joint along -(sin, cos): dp_foot/dbeta = (-d.y, d.x) with d the
    // foot from the hip, dp_foot/dgamma = (e.y, -e.x) with e the foot from the knee.
    let d = leg.foot.pos - hip;
    let e = leg.foot.pos - leg.knee.pos;
    let det = d.y * e.x - d.x * e.y;
    // `det` is |d| |e| sin(knee): near a straight knee the feedback's force is amplified
    // without bound, so below a knee of about 0.1 rad the leg reads no error at all.
    let (dd, ee) = (d.x * d.x + d.y * d.y, e.x * e.x + e.y * e.y);
    if !(det * det > 0.01 * dd * ee) {
        return Vec2::new(0.0, 0.0);
    }
    let inv = 1.0 / det;
    Vec2::new(
        (hip_nm * e.x + d.x * knee_nm) * inv,
        (d.y * knee_nm + hip_nm * e.y) * inv,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::estimator::Estimator;
    use crate::sensors::Measurements;
    use biped_model::Params;

    #[test]
    fn the_feedback_that_holds_a_heavier_load_gives_its_weight_back() {
        let model = Model::new(Params::RABBIT).expect("valid");
        let mut s = State::default();
        s.q[idx::Y0] = 1.0;
        for (i, (a, b, c, d, e)) in [
            (0.0, 0.3, -0.2, 0.5, 0.4),
            (0.1, 0.6, 0.1, 0.7, 0.9),
            (-0.2, 0.2, 0.5, 0.3, 1.1),
        ]
        .into_iter()
        .enumerate()
        {
            s.q[idx::ALPHA] = a;
            s.q[idx::BETA_L] = b;
            s.q[idx::BETA_R] = c;
            s.q[idx::GAMMA_L] = d;
            s.q[idx::GAMMA_R] = e;
            let k = model.kinematics(&s).expect("finite");
            let assumed = FootForces {
                left: Vec2::new(0.0, 150.0),
                right: Vec2::new(0.0, 160.0),
            };
            let extra = [
                Vec2::new(3.0 + i as f32, 40.0),
                Vec2::new(-5.0, 58.0 - i as f32),
            ];
            let truth = FootForces {
                left: assumed.left + extra[0],
                right: assumed.right + extra[1],
            };
            let zero = [0.0; biped_model::DOF];
            let ff = model.inverse_dynamics(&s, &zero, &assumed).expect("id");
            let needed = model.inverse_dynamics(&s, &zero, &truth).expect("id");
            let mut feedback = [0.0; 4];
            for ((f, n), a) in feedback
                .iter_mut()
                .zip(needed.torques.to_array())
                .zip(ff.torques.to_array())
            {
                *f = n - a;
            }
            let left = leg_force_error(k.hip.pos, &k.left, feedback[0], feedback[2]);
            let right = leg_force_error(k.hip.pos, &k.right, feedback[1], feedback[3]);
            for (got, want) in [left, right].into_iter().zip(extra) {
                let err = got - want;
                assert!(
                    err.x.abs() < 1e-2 && err.y.abs() < 1e-2,
                    "pose {i}: {got:?} vs {want:?}"
                );
            }
            let w = unmodelled_weight_n(&k, &feedback);
            assert!(
                (w - (extra[0].y + extra[1].y)).abs() < 2e-2,
                "pose {i}: {w}"
            );
        }
        // A straight leg: the equations coincide, no estimate.
        s.q[idx::GAMMA_L] = 0.0;
        let k = model.kinematics(&s).expect("finite");
        assert_eq!(
            leg_force_error(k.hip.pos, &k.left, 5.0, 3.0),
            Vec2::new(0.0, 0.0)
        );
    }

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
