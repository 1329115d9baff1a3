//! State estimation: torso angle and rate from the IMU (complementary filter with gyro
//! bias), joints from the servos, base position and velocity from stance-leg kinematics.
//!
//! The base odometry uses the model's own kinematics: with `x0 = y0 = 0` and zero base
//! velocity, [`biped_model::Model::kinematics_with`] gives each foot relative to the torso
//! mass; a stance foot is anchored to the ground where it landed, so the torso is at the
//! anchor minus that offset and moves at minus the foot's relative velocity.

use biped_model::{idx, Kinematics, Model, Point, State, Trig, TrigTerms, Vec2};

use crate::config::EstimatorConfig;
use crate::math::{atan2, clamp};
use crate::sensors::Measurements;

/// Which feet are on the ground, `[left, right]`.
pub type Contact = [bool; 2];

/// The estimated state and what was derived from it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Estimate {
    /// Estimated generalised positions and velocities (world frame, ground at `y = 0`).
    pub state: State,
    /// Every point of the robot for [`Estimate::state`].
    pub kinematics: Kinematics,
    /// Feet taken to be on the ground.
    pub contact: Contact,
    /// Estimated gyro bias (rad/s, counter-clockwise).
    pub gyro_bias: f32,
    /// Low-passed torso acceleration from the odometry (m/s^2, world frame).
    pub base_accel: Vec2,
    /// Tilt measured by the accelerometer (rad), after removing the torso's acceleration.
    pub accel_tilt: f32,
}

/// The estimator.
#[derive(Debug, Clone, Copy)]
pub struct Estimator {
    cfg: EstimatorConfig,
    est: Estimate,
    /// Ground point of each foot while it is in contact.
    anchors: [Vec2; 2],
    /// Low-passed derivative of the base velocity (m/s^2).
    base_accel: Vec2,
    initialised: bool,
    /// The trigonometric terms of `est.state.q` (the last update's, with its model's
    /// backend), while `est.state.q` has not changed since: the controllers and the next
    /// update's torso rotation use them instead of evaluating them again.
    trig: Option<TrigTerms>,
}

/// Evaluates the terms of `q` into `slot`: one copy of the evaluation for the update and
/// for [`Estimator::estimate_with_trig`]'s fallback (inlined into both it was 1.4 KB of
/// flash twice).
#[inline(never)]
fn evaluate_trig<'a, T: Trig>(
    model: &Model<T>,
    q: &[f32; biped_model::DOF],
    slot: &'a mut Option<TrigTerms>,
) -> &'a TrigTerms {
    slot.insert(model.trig_terms(q))
}

/// `a` wrapped into `[-pi, pi]` (for differences of angles already in that range).
fn wrap(a: f32) -> f32 {
    use core::f32::consts::{PI, TAU};
    if a > PI {
        a - TAU
    } else if a < -PI {
        a + TAU
    } else {
        a
    }
}

impl Estimator {
    /// A fresh estimator; the first [`Estimator::update`] initialises it.
    pub fn new(cfg: EstimatorConfig) -> Self {
        Estimator {
            cfg,
            est: Estimate::default(),
            anchors: [Vec2::ZERO; 2],
            base_accel: Vec2::ZERO,
            initialised: false,
            trig: None,
        }
    }

    /// The latest estimate.
    pub fn estimate(&self) -> &Estimate {
        &self.est
    }

    /// The trigonometric terms of [`Estimate::state`]'s positions as the last update
    /// evaluated them with its model's backend; `None` before the first update and after
    /// [`Estimator::set_tilt`] (the torso angle changed).
    pub fn trig_terms(&self) -> Option<&TrigTerms> {
        self.trig.as_ref()
    }

    /// The latest estimate with the trigonometric terms of its positions: the last
    /// update's when they are still current ([`Estimator::trig_terms`]), else evaluated
    /// here with `model`'s backend and kept (before the first update, or after
    /// [`Estimator::set_tilt`]). The one place the controllers' terms come from, so every
    /// controller has a single path.
    #[inline]
    pub fn estimate_with_trig<T: Trig>(&mut self, model: &Model<T>) -> (&Estimate, &TrigTerms) {
        let q = &self.est.state.q;
        let trig = match &mut self.trig {
            Some(t) => &*t,
            slot => evaluate_trig(model, q, slot),
        };
        (&self.est, trig)
    }

    /// Whether at least one update has run.
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// Takes over a torso tilt (rad) and gyro bias (rad/s, `rate = bias - gyro`) from
    /// elsewhere: the walking controller's, at the hand-over to the stand (the
    /// accelerometer correction leaves this tilt several hundredths of a radian off after
    /// a walk). The next update goes on from them.
    pub fn set_tilt(&mut self, tilt_rad: f32, gyro_bias_rad_s: f32) {
        if tilt_rad.is_finite() && gyro_bias_rad_s.is_finite() {
            self.est.state.q[idx::ALPHA] = tilt_rad;
            self.est.gyro_bias = gyro_bias_rad_s;
            self.trig = None;
        }
    }

    /// Forgets everything: the next update initialises from scratch.
    pub fn reset(&mut self) {
        self.initialised = false;
    }

    /// Folds in one tick's measurements, `dt` seconds after the previous ones (clamped to
    /// `[0, max_dt]`, so a clock jump cannot wind the integrators up).
    ///
    /// The sensors in `predict` ([`crate::sensors::IMU_BIT`], joint bits
    /// `1 << Joint::index()`) are not read: a joint moves on at its estimated velocity
    /// (angle += velocity dt, velocity held), the torso turns on at its estimated rate
    /// with no accelerometer correction. Nothing can be predicted before the first
    /// update: with any sensor to predict an uninitialised estimator stays as it is.
    pub fn update<T: Trig>(
        &mut self,
        model: &Model<T>,
        m: &Measurements,
        predict: u8,
        dt: f32,
        max_dt: f32,
    ) -> &Estimate {
        let dt = clamp(dt, 0.0, max_dt);
        let first = !self.initialised;
        if first && predict != 0 {
            return &self.est;
        }
        let imu_predicted = predict & crate::sensors::IMU_BIT != 0;
        // The reading is copied only to fill in predicted samples (the common tick reads
        // it where it lies).
        let predicted;
        let m = if predict == 0 {
            m
        } else {
            let mut p = *m;
            if imu_predicted {
                // The gyro reading that gives the estimated rate back: `rate = bias - gyro`.
                p.imu.gyro_z = self.est.gyro_bias - self.est.state.qd[idx::ALPHA];
            }
            let joint_idx = [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R];
            for ((sample, j), &k) in p
                .joints
                .iter_mut()
                .zip(crate::hal::Joint::ALL)
                .zip(&joint_idx)
            {
                if predict & (1 << j.index()) != 0 {
                    let (q, qd) = (
                        self.est.state.q.get(k).copied().unwrap_or(0.0),
                        self.est.state.qd.get(k).copied().unwrap_or(0.0),
                    );
                    sample.angle = q + qd * dt;
                    sample.velocity = qd;
                }
            }
            predicted = p;
            &predicted
        };
        let cfg = &self.cfg;

        // Torso: gyro integration corrected toward the accelerometer's tilt. The
        // accelerometer measures `R(alpha) (a + g)`: the torso's own acceleration `a`
        // (from the odometry, previous tick) is removed first, or a robot that accelerates
        // would read it as tilt and lean into it.
        // (The last update evaluated these for its trigonometric terms.)
        let (sa, ca) = match &self.trig {
            Some(t) if !first => (t.alpha.sin, t.alpha.cos),
            _ => T::sin_cos(self.est.state.q[idx::ALPHA]),
        };
        let a = if first { Vec2::ZERO } else { self.base_accel };
        let a_body = Vec2::new(a.x * ca - a.y * sa, a.x * sa + a.y * ca);
        let f = m.imu.accel - a_body;
        let accel_tilt = atan2(-f.x, f.y);
        let g = cfg.gravity_m_s2;
        let norm2 = f.x * f.x + f.y * f.y;
        let lo = (g - cfg.accel_gate_m_s2).max(0.0);
        let hi = g + cfg.accel_gate_m_s2;
        let accel_ok = !imu_predicted && norm2 >= lo * lo && norm2 <= hi * hi;
        let accel_tilt = if imu_predicted {
            self.est.accel_tilt
        } else {
            accel_tilt
        };
        // In double support the feet give the tilt directly: both rest on the level
        // ground, so the line through them is horizontal. With the previous estimate's
        // feet (world frame, at the previous alpha) tilted by `phi`, the torso is off by
        // `phi`. Unlike the accelerometer this does not read the torso's own acceleration
        // as tilt, so its crossover can be higher.
        let kinematic_tilt = if first {
            None
        } else {
            let prev = &self.est;
            let d = prev.kinematics.right.foot.pos - prev.kinematics.left.foot.pos;
            if prev.contact == [true, true] && d.x.abs() >= cfg.min_foot_span_m {
                let phi = atan2(if d.x > 0.0 { d.y } else { -d.y }, d.x.abs());
                Some(prev.state.q[idx::ALPHA] + phi)
            } else {
                None
            }
        };
        let (alpha, bias) = if first {
            // Start from the accelerometer if it is believable, else from upright.
            (if accel_ok { accel_tilt } else { 0.0 }, 0.0)
        } else {
            let prev = &self.est;
            let rate = prev.gyro_bias - m.imu.gyro_z;
            let predicted = prev.state.q[idx::ALPHA] + rate * dt;
            let correction = match kinematic_tilt {
                Some(t) => Some((t, cfg.kinematic_tilt_crossover_rad_s)),
                None if accel_ok => Some((accel_tilt, cfg.tilt_crossover_rad_s)),
                None => None,
            };
            match correction {
                Some((measured, w)) => {
                    // Second-order complementary filter: s^2 + 2 zeta w s + w^2, zeta = 1;
                    // the integral term is the gyro bias.
                    let e = wrap(measured - predicted);
                    (
                        wrap(predicted + 2.0 * w * dt * e),
                        prev.gyro_bias + w * w * dt * e,
                    )
                }
                None => (wrap(predicted), prev.gyro_bias),
            }
        };
        let alpha_rate = bias - m.imu.gyro_z;

        // Joints, and the robot relative to its torso mass.
        let mut s = State::default();
        s.q[idx::ALPHA] = alpha;
        s.qd[idx::ALPHA] = alpha_rate;
        let [hl, hr, kl, kr] = m.joints;
        s.q[idx::BETA_L] = hl.angle;
        s.q[idx::BETA_R] = hr.angle;
        s.q[idx::GAMMA_L] = kl.angle;
        s.q[idx::GAMMA_R] = kr.angle;
        s.qd[idx::BETA_L] = hl.velocity;
        s.qd[idx::BETA_R] = hr.velocity;
        s.qd[idx::GAMMA_L] = kl.velocity;
        s.qd[idx::GAMMA_R] = kr.velocity;
        // Kept for the controllers (written in place: the kinematics read them from
        // memory anyway).
        let trig = evaluate_trig(model, &s.q, &mut self.trig);
        let rel = model.kinematics_with(trig, &s);
        let feet = [rel.left.foot, rel.right.foot];

        // Contact: the lower foot, and the other if it is nearly as low.
        let lowest = feet[0].pos.y.min(feet[1].pos.y);
        let prev_contact = if first { [false; 2] } else { self.est.contact };
        let mut contact = [false; 2];
        for (c, foot) in contact.iter_mut().zip(&feet) {
            *c = foot.pos.y - lowest <= cfg.contact_height_m;
        }

        // Base: each stance foot's anchor minus its offset; velocity from its motion.
        let base_prev = if first {
            // Start above the ground with the lower foot on it, x = 0.
            Vec2::new(0.0, -lowest)
        } else {
            Vec2::new(self.est.state.q[idx::X0], self.est.state.q[idx::Y0])
        };
        let (mut pos_sum, mut vel_sum, mut n) = (Vec2::ZERO, Vec2::ZERO, 0.0f32);
        for ((anchor, (&now, &before)), foot) in self
            .anchors
            .iter_mut()
            .zip(contact.iter().zip(&prev_contact))
            .zip(&feet)
        {
            if now && !before {
                // Touch-down: the foot rests where it is, on the ground.
                *anchor = Vec2::new(base_prev.x + foot.pos.x, 0.0);
            }
            if now {
                pos_sum = pos_sum + (*anchor - foot.pos);
                vel_sum = vel_sum - foot.vel;
                n += 1.0;
            }
        }
        let (base, base_vel_raw) = if n > 0.0 {
            (pos_sum * (1.0 / n), vel_sum * (1.0 / n))
        } else {
            // No contact (cannot happen with the lower-foot rule; kept total).
            (base_prev, Vec2::ZERO)
        };
        let base_vel = if first {
            self.base_accel = Vec2::ZERO;
            base_vel_raw
        } else {
            let k = dt / (cfg.velocity_time_constant_s.max(0.0) + dt).max(1e-9);
            let prev = Vec2::new(self.est.state.qd[idx::X0], self.est.state.qd[idx::Y0]);
            let v = prev + (base_vel_raw - prev) * k;
            if dt > 0.0 {
                let ka = dt / (cfg.accel_time_constant_s.max(0.0) + dt).max(1e-9);
                let raw = (v - prev) * (1.0 / dt);
                self.base_accel = self.base_accel + (raw - self.base_accel) * ka;
            }
            v
        };
        s.q[idx::X0] = base.x;
        s.q[idx::Y0] = base.y;
        s.qd[idx::X0] = base_vel.x;
        s.qd[idx::Y0] = base_vel.y;

        self.est = Estimate {
            state: s,
            kinematics: translate(&rel, base, base_vel),
            contact,
            gyro_bias: bias,
            base_accel: self.base_accel,
            accel_tilt,
        };
        self.initialised = true;
        &self.est
    }
}

/// The kinematics of the robot moved by `pos` and moving at `vel` in addition: every
/// point's position and velocity are affine in the base's.
fn translate(k: &Kinematics, pos: Vec2, vel: Vec2) -> Kinematics {
    let t = |p: Point| Point {
        pos: p.pos + pos,
        vel: p.vel + vel,
    };
    let leg = |l: biped_model::LegPoints| biped_model::LegPoints {
        thigh: t(l.thigh),
        knee: t(l.knee),
        shank: t(l.shank),
        foot: t(l.foot),
    };
    Kinematics {
        torso: t(k.torso),
        hip: t(k.hip),
        left: leg(k.left),
        right: leg(k.right),
        com: t(k.com),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use biped_model::{Params, Vec2};

    fn level_measurements(alpha: f32, gyro_z: f32) -> Measurements {
        let g = 9.81;
        let mut m = Measurements::default();
        m.imu.gyro_z = gyro_z;
        m.imu.accel = Vec2::new(-g * alpha.sin(), g * alpha.cos());
        for (j, a) in m.joints.iter_mut().zip([0.2, -0.3, 0.4, 0.5]) {
            j.angle = a;
        }
        m
    }

    #[test]
    fn tilt_converges_and_bias_is_learned() {
        let model = Model::new(Params::RABBIT).expect("valid");
        let mut e = Estimator::new(Config::DEFAULT.estimator);
        let m = level_measurements(0.1, 0.02);
        for _ in 0..30_000 {
            e.update(&model, &m, 0, 1e-3, 2e-3);
        }
        let est = e.estimate();
        assert!((est.state.q[idx::ALPHA] - 0.1).abs() < 1e-4);
        assert!((est.gyro_bias - 0.02).abs() < 1e-4);
        assert!(est.state.qd[idx::ALPHA].abs() < 1e-4);
    }

    #[test]
    fn the_terms_kept_are_those_of_the_estimate() {
        let model = Model::new(Params::RABBIT).expect("valid");
        let mut e = Estimator::new(Config::DEFAULT.estimator);
        assert!(e.trig_terms().is_none());
        let bits = |t: &TrigTerms| t.to_array().map(|sc| (sc.sin.to_bits(), sc.cos.to_bits()));
        for i in 0..50 {
            let m = level_measurements(0.1 + 0.01 * i as f32, 0.3);
            let est = *e.update(&model, &m, 0, 1e-3, 2e-3);
            let want = model.trig_terms(&est.state.q);
            assert_eq!(e.trig_terms().map(bits), Some(bits(&want)));
        }
        e.set_tilt(0.2, 0.0);
        assert!(e.trig_terms().is_none());
        // The controllers' path evaluates them again, for the new tilt.
        let (est, t) = e.estimate_with_trig(&model);
        let (q, got) = (est.state.q, bits(t));
        assert_eq!(q[idx::ALPHA], 0.2);
        assert_eq!(got, bits(&model.trig_terms(&q)));
        assert_eq!(e.trig_terms().map(bits), Some(got));
        let est = *e.update(&model, &level_measurements(0.2, 0.0), 0, 1e-3, 2e-3);
        assert_eq!(
            e.trig_terms().map(bits),
            Some(bits(&model.trig_terms(&est.state.q)))
        );
        let (_, t) = e.estimate_with_trig(&model);
        assert_eq!(bits(t), bits(&model.trig_terms(&est.state.q)));
    }

    #[test]
    fn the_terms_before_the_first_update_are_those_of_the_default_estimate() {
        let model = Model::new(Params::RABBIT).expect("valid");
        let mut e = Estimator::new(Config::DEFAULT.estimator);
        let (est, t) = e.estimate_with_trig(&model);
        assert_eq!(*t, model.trig_terms(&est.state.q));
    }

    #[test]
    fn stance_foot_anchors_the_base() {
        let model = Model::new(Params::RABBIT).expect("valid");
        let mut e = Estimator::new(Config::DEFAULT.estimator);
        let m = level_measurements(0.0, 0.0);
        let est = *e.update(&model, &m, 0, 1e-3, 2e-3);
        // The lower foot sits on the ground at y = 0.
        let low = est
            .kinematics
            .left
            .foot
            .pos
            .y
            .min(est.kinematics.right.foot.pos.y);
        assert!(low.abs() < 1e-5);
        assert!(est.contact.iter().any(|&c| c));
        // Same joints again: the base has not moved.
        let est2 = *e.update(&model, &m, 0, 1e-3, 2e-3);
        assert!((est2.state.q[idx::X0] - est.state.q[idx::X0]).abs() < 1e-6);
        assert!(est2.state.qd[idx::X0].abs() < 1e-6);
    }
}
