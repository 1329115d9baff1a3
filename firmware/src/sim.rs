//! A simulation HAL (feature `sim`): a small biped-model plant behind the HAL traits, with
//! sensors synthesised from the true state the way the real ones would report it.
//!
//! Each [`SimHal::step`] advances one control period in fixed sub-steps (default 32 of
//! 31.25 µs, semi-implicit Euler, [`GroundContact::DEFAULT`]: explicit friction wants
//! steps under 50 µs). The torque path has a one-period delay: a
//! command sent during the tick at `t_k` acts over `[t_{k+1}, t_{k+2}]`, as a command
//! frame sent at the end of one period reaches the servos in the next. Sensors:
//! - joints: a 14-bit-per-turn encoder; the velocity is the quantised angle differenced
//!   over a short window and low-passed (as a servo would); both then quantised to the
//!   `JointFeedback` LSBs ([`ANGLE_LSB_RAD`], [`VELOCITY_LSB_RAD_S`]);
//! - IMU at the torso mass: gyro `-alpha'` plus a constant bias and white noise; specific
//!   force from the true torso acceleration (the mean of the sub-steps' `q''` from the
//!   model's forward dynamics over the period, as an anti-aliasing filter would give: the
//!   instantaneous value rings at the stiff contact's frequency) minus gravity, rotated
//!   into the torso frame, plus white noise; clipped to full scale and quantised to the
//!   `ImuSample` LSBs ([`GYRO_LSB_RAD_S`], [`ACCEL_LSB_M_S2`]).
//!
//! Noise comes from a xorshift PRNG (no `std`), Gaussian by the sum of four uniforms.
//! [`SimHal::push`] applies an impulse at the torso via [`Model::torso_impulse`].

use biped_model::trig::Minimax;
use biped_model::{
    idx, GroundContact, Integrator, JointTorques, Model, ModelError, Params, State, Trig, Vec2,
};

use crate::hal::{
    ActuatorError, Actuators, Clock, ImuReading, Joint, JointCommand, JointFlags, JointReading,
    SensorError, Sensors,
};
use crate::protocol::{imu_sample, joint_feedback, torque_command};
use crate::robot::Robot;

/// `JointFeedback` angle LSB (rad), as the protocol encodes it.
pub const ANGLE_LSB_RAD: f32 = joint_feedback::field::ANGLE.factor;
/// `JointFeedback` velocity LSB (rad/s).
pub const VELOCITY_LSB_RAD_S: f32 = joint_feedback::field::VELOCITY.factor;
/// `ImuSample` gyro LSB (rad/s).
pub const GYRO_LSB_RAD_S: f32 = imu_sample::field::GYRO_Z.factor;
/// `ImuSample` accelerometer LSB (m/s^2).
pub const ACCEL_LSB_M_S2: f32 = imu_sample::field::ACCEL_X.factor;
/// `ImuSample` accelerometer full scale (m/s^2): its largest code.
pub const ACCEL_FULL_SCALE_M_S2: f32 = imu_sample::field::ACCEL_X.max();
/// Samples the servo's velocity differencing spans.
const VELOCITY_WINDOW: usize = 5;

/// Plant and sensor settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SimConfig {
    /// Control period (µs).
    pub period_us: u32,
    /// Integration sub-steps per period.
    pub substeps: u32,
    /// Integration scheme.
    pub integrator: Integrator,
    /// Ground contact.
    pub ground: GroundContact,
    /// PRNG seed (any value; 0 is replaced).
    pub seed: u64,
    /// Add noise and bias (quantisation is always on).
    pub noise: bool,
    /// Gyro white-noise standard deviation (rad/s).
    pub gyro_noise_rad_s: f32,
    /// Gyro bias (rad/s).
    pub gyro_bias_rad_s: f32,
    /// Accelerometer white-noise standard deviation (m/s^2).
    pub accel_noise_m_s2: f32,
    /// Encoder resolution (bits per turn).
    pub encoder_bits: u32,
    /// Joint torque limit the servos clip to (N m); they report `torque_limited` then.
    pub servo_torque_limit_nm: f32,
}

impl SimConfig {
    /// 1 kHz, 32 semi-implicit Euler sub-steps, noise as the issue specifies, 14-bit
    /// encoders.
    pub const DEFAULT: SimConfig = SimConfig {
        period_us: 1000,
        substeps: 32,
        integrator: Integrator::SemiImplicitEuler,
        ground: GroundContact::DEFAULT,
        seed: 0x5eed_1234_abcd_0001,
        noise: true,
        gyro_noise_rad_s: 0.005,
        gyro_bias_rad_s: 0.01,
        accel_noise_m_s2: 0.05,
        encoder_bits: 14,
        servo_torque_limit_nm: 100.0,
    };
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig::DEFAULT
    }
}

/// xorshift64*: small, fast, good enough for sensor noise.
#[derive(Debug, Clone, Copy)]
struct XorShift(u64);

impl XorShift {
    fn new(seed: u64) -> Self {
        XorShift(if seed == 0 {
            0x9e37_79b9_7f4a_7c15
        } else {
            seed
        })
    }

    fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// Uniform in `[-0.5, 0.5)`.
    fn uniform(&mut self) -> f32 {
        // 24 random bits, exact in f32.
        ((self.next_u64() >> 40) as f32) * (1.0 / 16_777_216.0) - 0.5
    }

    /// Approximately standard normal: the sum of four uniforms has variance 1/3.
    fn gaussian(&mut self) -> f32 {
        let s = self.uniform() + self.uniform() + self.uniform() + self.uniform();
        s * 1.732_050_8
    }
}

/// `x` rounded to a multiple of `lsb` (half away from zero; `as` saturates).
fn quantise(x: f32, lsb: f32) -> f32 {
    let steps = x / lsb;
    let rounded = if steps >= 0.0 {
        steps + 0.5
    } else {
        steps - 0.5
    };
    (rounded as i32) as f32 * lsb
}

/// What one servo's firmware keeps between samples.
#[derive(Debug, Clone, Copy, Default)]
struct ServoModel {
    /// Quantised angles of the last `VELOCITY_WINDOW + 1` samples, oldest at `head`.
    history: [f32; VELOCITY_WINDOW + 1],
    head: usize,
    velocity: f32,
}

impl ServoModel {
    fn primed(angle: f32) -> Self {
        ServoModel {
            history: [angle; VELOCITY_WINDOW + 1],
            head: 0,
            velocity: 0.0,
        }
    }

    /// Takes a new quantised angle; returns the filtered velocity.
    fn update(&mut self, angle: f32, dt: f32) -> f32 {
        let oldest = self.history.get(self.head).copied().unwrap_or(angle);
        if let Some(slot) = self.history.get_mut(self.head) {
            *slot = angle;
        }
        self.head = (self.head + 1) % (VELOCITY_WINDOW + 1);
        let raw = (angle - oldest) / (VELOCITY_WINDOW as f32 * dt);
        self.velocity += 0.5 * (raw - self.velocity);
        self.velocity
    }
}

/// The simulation HAL.
pub struct SimHal {
    model: Model<Minimax>,
    cfg: SimConfig,
    state: State,
    time_us: u64,
    rng: XorShift,
    /// Command acting during the current period.
    applied: JointCommand,
    /// Command received during the current tick, acting from the next period.
    pending: JointCommand,
    impulse: Option<Vec2>,
    servos: [ServoModel; 4],
    imu: ImuReading,
    joints: [JointReading; 4],
    seq: u8,
    plant_error: Option<ModelError>,
    /// Mean torso acceleration over the last period (m/s^2).
    mean_accel: Vec2,
}

impl SimHal {
    /// A plant starting at `initial` with sensors sampled there.
    pub fn new(cfg: SimConfig, params: Params, initial: State) -> Result<Self, ModelError> {
        let model = Model::with_trig(params)?;
        model.kinematics(&initial)?;
        let encoder = encoder_lsb(cfg.encoder_bits);
        let mut servos = [ServoModel::default(); 4];
        for (s, &qi) in servos.iter_mut().zip(&JOINT_IDX) {
            *s = ServoModel::primed(quantise(initial.q.get(qi).copied().unwrap_or(0.0), encoder));
        }
        let mut sim = SimHal {
            model,
            cfg,
            state: initial,
            time_us: 0,
            rng: XorShift::new(cfg.seed),
            applied: JointCommand::DISABLED,
            pending: JointCommand::DISABLED,
            impulse: None,
            servos,
            imu: ImuReading::default(),
            joints: [JointReading::default(); 4],
            seq: 0,
            plant_error: None,
            mean_accel: Vec2::ZERO,
        };
        // Before any step, the IMU reads the instantaneous q'' (with the servos off).
        if let Ok((qdd, _)) =
            sim.model
                .accelerations(Some(&cfg.ground), &initial, &JointTorques::ZERO)
        {
            sim.mean_accel = Vec2::new(qdd[idx::X0], qdd[idx::Y0]);
        }
        sim.sample();
        Ok(sim)
    }

    /// The true state.
    pub fn truth(&self) -> &State {
        &self.state
    }

    /// Simulated time (µs).
    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    /// The model the plant uses.
    pub fn model(&self) -> &Model<Minimax> {
        &self.model
    }

    /// The command acting on the plant now.
    pub fn applied(&self) -> &JointCommand {
        &self.applied
    }

    /// The first error of the plant's integration, if any (the state then stops).
    pub fn plant_error(&self) -> Option<ModelError> {
        self.plant_error
    }

    /// Applies an impulse (N s) at the torso mass at the start of the next step.
    pub fn push(&mut self, impulse: Vec2) {
        self.impulse = Some(impulse);
    }

    /// Starts `robot` standing as if it had been held there: a freshly built plant with
    /// its servos disabled would fold at once, so the first Stand tick's command acts
    /// immediately (without the one-period delay), the sensors are resampled as if at
    /// rest, and the robot is reset and asked to stand again so that its estimator starts
    /// from those samples. Afterwards, tick the robot and [`step`](Self::step) the plant.
    pub fn start_held<const N: usize>(&mut self, robot: &mut Robot<N>) {
        robot.request_stand();
        robot.tick(self);
        self.applied = self.pending;
        self.mean_accel = Vec2::ZERO;
        self.sample();
        robot.reset();
        robot.request_stand();
    }

    /// Advances one control period, then samples the sensors at the new time.
    pub fn step(&mut self) {
        if let Some(p) = self.impulse.take() {
            match self.model.torso_impulse(&self.state, p) {
                Ok(s) => self.state = s,
                Err(e) => self.fail(e),
            }
        }
        let torques = self.plant_torques();
        let qd_start = self.state.qd;
        let n = self.cfg.substeps.max(1);
        let dt = self.cfg.period_us as f32 * 1e-6 / n as f32;
        for _ in 0..n {
            if self.plant_error.is_some() {
                break;
            }
            match self.cfg.integrator.step(
                &self.model,
                Some(&self.cfg.ground),
                &self.state,
                &torques,
                dt,
            ) {
                Ok(step) => self.state = step.state,
                Err(e) => self.fail(e),
            }
        }
        self.time_us = self.time_us.saturating_add(u64::from(self.cfg.period_us));
        // The IMU's anti-aliasing filter: the mean of the sub-steps' q'' over the period,
        // which is the velocity change over it (exactly, for semi-implicit Euler). The
        // instantaneous q'' at the sample instant rings with the stiff contact.
        let t = self.cfg.period_us as f32 * 1e-6;
        if t > 0.0 {
            self.mean_accel = Vec2::new(
                (self.state.qd[idx::X0] - qd_start[idx::X0]) / t,
                (self.state.qd[idx::Y0] - qd_start[idx::Y0]) / t,
            );
        }
        self.applied = self.pending;
        self.sample();
    }

    fn fail(&mut self, e: ModelError) {
        if self.plant_error.is_none() {
            self.plant_error = Some(e);
        }
    }

    /// The moments the servos apply: zero when disabled, clipped to their limit.
    fn plant_torques(&self) -> JointTorques {
        if !self.applied.enable {
            return JointTorques::ZERO;
        }
        let lim = self.cfg.servo_torque_limit_nm;
        let mut t = self.applied.torques.to_array();
        for v in &mut t {
            *v = crate::math::clamp_abs(*v, lim);
        }
        JointTorques::from_array(t)
    }

    /// Synthesises every sensor from the true state at the current time.
    fn sample(&mut self) {
        let s = self.state;
        let now = self.time_us;
        let dt = self.cfg.period_us as f32 * 1e-6;
        self.seq = (self.seq + 1) & 0x0F;
        let noise = self.cfg.noise;

        // IMU.
        let g = self.model.params().g;
        let world = Vec2::new(self.mean_accel.x, self.mean_accel.y + g);
        let (sa, ca) = Minimax::sin_cos(s.q[idx::ALPHA]);
        let body = Vec2::new(world.x * ca - world.y * sa, world.x * sa + world.y * ca);
        let (mut gyro, mut accel) = (-s.qd[idx::ALPHA], body);
        if noise {
            gyro += self.cfg.gyro_bias_rad_s + self.cfg.gyro_noise_rad_s * self.rng.gaussian();
            accel.x += self.cfg.accel_noise_m_s2 * self.rng.gaussian();
            accel.y += self.cfg.accel_noise_m_s2 * self.rng.gaussian();
        }
        self.imu = ImuReading {
            gyro_z: quantise(gyro, GYRO_LSB_RAD_S),
            // The sensor clips at the wire's full scale.
            accel: Vec2::new(
                quantise(
                    crate::math::clamp_abs(accel.x, ACCEL_FULL_SCALE_M_S2),
                    ACCEL_LSB_M_S2,
                ),
                quantise(
                    crate::math::clamp_abs(accel.y, ACCEL_FULL_SCALE_M_S2),
                    ACCEL_LSB_M_S2,
                ),
            ),
            seq: self.seq,
            fault: false,
            timestamp_us: now,
        };

        // Joints.
        let encoder = encoder_lsb(self.cfg.encoder_bits);
        let status = JointFlags {
            fault: false,
            cmd_timeout: false,
            torque_limited: self.applied.enable
                && self
                    .applied
                    .torques
                    .to_array()
                    .iter()
                    .any(|t| !(t.abs() <= self.cfg.servo_torque_limit_nm)),
            disabled: !self.applied.enable,
        };
        for ((out, servo), &qi) in self.joints.iter_mut().zip(&mut self.servos).zip(&JOINT_IDX) {
            let angle = quantise(s.q.get(qi).copied().unwrap_or(0.0), encoder);
            let velocity = servo.update(angle, dt);
            *out = JointReading {
                angle: quantise(angle, ANGLE_LSB_RAD),
                velocity: quantise(velocity, VELOCITY_LSB_RAD_S),
                seq: self.seq,
                status,
                timestamp_us: now,
            };
        }
    }
}

/// Model coordinates of the joints in [`Joint::ALL`] order.
const JOINT_IDX: [usize; 4] = [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R];

fn encoder_lsb(bits: u32) -> f32 {
    core::f32::consts::TAU / (1u64 << bits.min(32)) as f32
}

impl Clock for SimHal {
    fn now_us(&mut self) -> u64 {
        self.time_us
    }
}

impl Sensors for SimHal {
    fn imu(&mut self) -> Result<ImuReading, SensorError> {
        Ok(self.imu)
    }

    fn joint(&mut self, joint: Joint) -> Result<JointReading, SensorError> {
        self.joints
            .get(joint.index())
            .copied()
            .ok_or(SensorError::NoSample)
    }
}

impl Actuators for SimHal {
    fn command(&mut self, cmd: &JointCommand) -> Result<(), ActuatorError> {
        // The wire carries the protocol's torque steps and refuses NaN: do the same.
        let t = cmd.torques.to_array();
        if !t.iter().all(|v| v.is_finite()) {
            return Err(ActuatorError::Encode);
        }
        let mut q = [0.0f32; 4];
        for (o, v) in q.iter_mut().zip(t) {
            *o = quantise(v, torque_command::field::TORQUE_FACTOR);
        }
        self.pending = JointCommand {
            torques: JointTorques::from_array(q),
            enable: cmd.enable,
        };
        Ok(())
    }
}
