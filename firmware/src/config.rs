//! Every tunable of the firmware in one `Copy` struct, with documented defaults.

/// Validity limits on sensor values: a reading outside them is a fault (the sensors'
/// full-scale ranges; a value at full scale means the sensor saturated).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SensorLimits {
    /// Largest believable gyro rate (rad/s). The accelerometer has no such limit: a
    /// reading at full scale is clipped (an impact can do it), which the estimator's gate
    /// ([`EstimatorConfig::accel_gate_m_s2`]) keeps out of the tilt; only a non-finite
    /// one is a fault.
    pub gyro_rad_s: f32,
    /// Largest believable joint angle magnitude (rad).
    pub joint_angle_rad: f32,
    /// Largest believable joint velocity magnitude (rad/s).
    pub joint_velocity_rad_s: f32,
    /// A sample older than this many periods is stale.
    pub stale_periods: u32,
    /// Ride-through window (µs): a stale sample younger than this is not a fault, the
    /// estimator predicts it instead (counted per sensor in
    /// [`crate::sensors::ErrorCounters`]); older than this it is `ImuStale`/`JointStale`.
    /// At most [`MAX_RIDE_THROUGH_US`]; at or below the staleness limit it is off.
    pub ride_through_us: u32,
}

/// Longest ride-through window [`SensorLimits::ride_through_us`] accepts (µs): beyond
/// 20 ms the predicted joints drift too far to balance on.
pub const MAX_RIDE_THROUGH_US: u32 = 20_000;

/// The stopping behaviour ([`crate::SafeAction::Descend`]): the balance controller keeps
/// running with its hip target lowered at a limited rate toward a crouch, then the
/// outputs go limp once the body is down and still, or after a timeout.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DescentConfig {
    /// Rate at which the hip target sinks (m/s).
    pub sink_rate_m_s: f32,
    /// Lowest hip target above the feet (m): the crouch the descent aims for.
    pub crouch_hip_height_m: f32,
    /// The body counts as on the ground once the hip is below this above the feet (m)...
    pub rest_hip_height_m: f32,
    /// ... and every joint turns slower than this (rad/s).
    pub rest_joint_speed_rad_s: f32,
    /// The descent goes limp after this long whatever the pose (µs).
    pub timeout_us: u32,
    /// Joint torque limit while descending (N m), at most the controller's limits.
    pub torque_limit_nm: f32,
    /// Torso angle the descent aims for (rad, counter-clockwise), at most the fall tilt.
    pub torso_pitch_rad: f32,
    /// Hip stiffness while descending (N m/rad): the hips hold the torso.
    pub hip_kp_nm_rad: f32,
    /// Hip damping while descending (N m s/rad).
    pub hip_kd_nm_s_rad: f32,
    /// Joint damping once down (N m s/rad), every joint.
    pub damping_nm_s_rad: f32,
    /// The body counts as down, too, once the torso tilts beyond this (rad).
    pub rest_tilt_rad: f32,
}

/// Complementary-filter and kinematic-odometry settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct EstimatorConfig {
    /// Crossover of the tilt filter (rad/s): below it the accelerometer wins, above it
    /// the gyro. The bias loop is critically damped at this frequency.
    pub tilt_crossover_rad_s: f32,
    /// The accelerometer corrects the tilt only while `| |f| - g |` is below this
    /// (m/s^2): a large difference means the torso is accelerating and atan2 of the
    /// specific force is not the tilt.
    pub accel_gate_m_s2: f32,
    /// Crossover of the tilt filter (rad/s) while both feet are down and the tilt comes
    /// from the line through the feet.
    pub kinematic_tilt_crossover_rad_s: f32,
    /// The feet give the tilt only when at least this far apart horizontally (m).
    pub min_foot_span_m: f32,
    /// A foot within this height (m) of the lower foot is taken to be in contact.
    pub contact_height_m: f32,
    /// Time constant of the low-pass on the kinematic base velocity (s).
    pub velocity_time_constant_s: f32,
    /// Time constant of the low-pass on the torso acceleration taken from the odometry
    /// and removed from the accelerometer reading (s).
    pub accel_time_constant_s: f32,
    /// Gravitational acceleration the accelerometer sees at rest (m/s^2).
    pub gravity_m_s2: f32,
}

/// Standing controller settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ControllerConfig {
    /// Hip height above the feet the posture aims for (m).
    pub hip_height_m: f32,
    /// Torso angle the posture aims for (rad, counter-clockwise; 0 upright).
    pub torso_pitch_rad: f32,
    /// Hip PD stiffness (N m/rad) toward the posture reference.
    pub hip_kp_nm_rad: f32,
    /// Hip PD damping (N m s/rad).
    pub hip_kd_nm_s_rad: f32,
    /// Knee PD stiffness (N m/rad).
    pub knee_kp_nm_rad: f32,
    /// Knee PD damping (N m s/rad).
    pub knee_kd_nm_s_rad: f32,
    /// Gain on the CoM's offset from the feet midpoint when placing the hip target.
    pub com_gain: f32,
    /// CoM-velocity feedback (s): the hip target moves against the CoM velocity by this
    /// times the velocity, a capture-point-like term (`1/omega0` is the capture point).
    pub com_velocity_gain_s: f32,
    /// Torque saturation at each hip (N m).
    pub hip_torque_limit_nm: f32,
    /// Torque saturation at each knee (N m).
    pub knee_torque_limit_nm: f32,
    /// Soft range of the hips `beta` (rad): references are clamped into it and a
    /// restoring torque acts beyond it.
    pub hip_range_rad: (f32, f32),
    /// Soft range of the knees `gamma` (rad); the lower bound keeps the knee off the
    /// straight-leg singularity.
    pub knee_range_rad: (f32, f32),
    /// Stiffness of the soft-limit restoring torque (N m/rad).
    pub limit_stiffness_nm_rad: f32,
    /// Fall: torso tilt beyond this (rad).
    pub fall_tilt_rad: f32,
    /// Fall: hip lower than this above the feet (m).
    pub fall_hip_height_m: f32,
}

/// The firmware's configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Config {
    /// Control period (µs); 1000 for 1 kHz.
    pub period_us: u32,
    /// This many overruns in a row are a fault (a single overrun is only counted).
    pub max_consecutive_overruns: u32,
    /// This many tick starts in a row that read the same clock time as the tick before
    /// are a fault ([`crate::FaultReason::ClockStalled`]): a stopped clock would keep
    /// every sample fresh forever. At least 1.
    pub clock_stall_ticks: u32,
    /// The firmware publishes its health ([`crate::fault::HealthReport`]) every this many
    /// ticks; 100 is 10 Hz at 1 kHz, as the bus budget assumes.
    pub health_period_ticks: u32,
    /// Walking starts only after this many ticks of standing, so that the stand has
    /// settled and the estimator's gyro bias has converged (2 s at 1 kHz): the walking
    /// controller integrates the gyro with the bias it finds at the start, and 0.5 s left
    /// it off by enough to drift the tilt by 0.01 rad in 5 s.
    pub walk_settle_ticks: u32,
    /// A host's `MotionCommand` asking to walk is kept this long (ms) after the last one
    /// arrived; then the robot stops walking (stands) until a new one comes.
    pub motion_command_timeout_ms: u32,
    /// Sensor validity limits.
    pub sensors: SensorLimits,
    /// Estimator.
    pub estimator: EstimatorConfig,
    /// Controller.
    pub controller: ControllerConfig,
    /// The stopping behaviour.
    pub descent: DescentConfig,
}

impl Config {
    /// The defaults: 1 kHz, 3-period staleness, 80 N m at every joint.
    pub const DEFAULT: Config = Config {
        period_us: 1000,
        max_consecutive_overruns: 5,
        clock_stall_ticks: 3,
        health_period_ticks: 100,
        walk_settle_ticks: 2000,
        motion_command_timeout_ms: 200,
        sensors: SensorLimits {
            // The wire range of `ImuSample`: a rate at full scale is clipped, not believed.
            gyro_rad_s: crate::protocol::ImuSample::MAX_GYRO_RAD_S,
            joint_angle_rad: 3.2,
            joint_velocity_rad_s: 40.0,
            stale_periods: 3,
            ride_through_us: MAX_RIDE_THROUGH_US,
        },
        estimator: EstimatorConfig {
            tilt_crossover_rad_s: 2.0,
            accel_gate_m_s2: 2.0,
            kinematic_tilt_crossover_rad_s: 5.0,
            min_foot_span_m: 0.05,
            contact_height_m: 0.015,
            velocity_time_constant_s: 0.01,
            accel_time_constant_s: 0.1,
            gravity_m_s2: 9.81,
        },
        controller: ControllerConfig {
            hip_height_m: 0.74,
            torso_pitch_rad: 0.0,
            // The feed-forward carries the load; these only correct errors. Higher
            // stiffness (>= 200 N m/rad) goes unstable against the one-period torque
            // delay and the quantised joint velocities.
            hip_kp_nm_rad: 150.0,
            hip_kd_nm_s_rad: 8.0,
            knee_kp_nm_rad: 150.0,
            knee_kd_nm_s_rad: 2.0,
            com_gain: 1.0,
            com_velocity_gain_s: 0.3,
            hip_torque_limit_nm: 80.0,
            knee_torque_limit_nm: 80.0,
            hip_range_rad: (-1.5, 1.5),
            knee_range_rad: (0.05, 2.3),
            limit_stiffness_nm_rad: 300.0,
            fall_tilt_rad: 0.6,
            fall_hip_height_m: 0.45,
        },
        descent: DescentConfig {
            // Tuned on the servo-fault scenario (a knee going limp while standing, seeds
            // 1-4): slower sinking, a forward lean held by stiffer hips and strong
            // damping once down keep the torso's touchdown below 1 m/s.
            sink_rate_m_s: 0.2,
            crouch_hip_height_m: 0.30,
            rest_hip_height_m: 0.36,
            rest_joint_speed_rad_s: 0.5,
            timeout_us: 3_000_000,
            torque_limit_nm: 80.0,
            torso_pitch_rad: 0.3,
            hip_kp_nm_rad: 300.0,
            hip_kd_nm_s_rad: 20.0,
            damping_nm_s_rad: 20.0,
            rest_tilt_rad: 1.5,
        },
    };

    /// The period in seconds.
    pub fn period_s(&self) -> f32 {
        self.period_us as f32 * 1e-6
    }

    /// Checks every field: counts at least 1, physical values finite and positive where
    /// the code divides by them or compares against them, ranges ordered, torque limits
    /// within what a `TorqueCommand` can carry. The first bad field is named (its path in
    /// this struct), so a NaN gain is refused here instead of becoming a torque.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_count(self.period_us, "period_us")?;
        check_count(self.max_consecutive_overruns, "max_consecutive_overruns")?;
        check_count(self.clock_stall_ticks, "clock_stall_ticks")?;
        check_count(self.health_period_ticks, "health_period_ticks")?;
        check_count(self.motion_command_timeout_ms, "motion_command_timeout_ms")?;

        let s = &self.sensors;
        positive(s.gyro_rad_s, "sensors.gyro_rad_s")?;
        positive(s.joint_angle_rad, "sensors.joint_angle_rad")?;
        positive(s.joint_velocity_rad_s, "sensors.joint_velocity_rad_s")?;
        check_count(s.stale_periods, "sensors.stale_periods")?;
        if s.ride_through_us > MAX_RIDE_THROUGH_US {
            return Err(ConfigError::InvalidField("sensors.ride_through_us"));
        }

        let e = &self.estimator;
        positive(e.tilt_crossover_rad_s, "estimator.tilt_crossover_rad_s")?;
        positive(e.accel_gate_m_s2, "estimator.accel_gate_m_s2")?;
        positive(
            e.kinematic_tilt_crossover_rad_s,
            "estimator.kinematic_tilt_crossover_rad_s",
        )?;
        positive(e.min_foot_span_m, "estimator.min_foot_span_m")?;
        positive(e.contact_height_m, "estimator.contact_height_m")?;
        positive(
            e.velocity_time_constant_s,
            "estimator.velocity_time_constant_s",
        )?;
        positive(e.accel_time_constant_s, "estimator.accel_time_constant_s")?;
        positive(e.gravity_m_s2, "estimator.gravity_m_s2")?;

        let c = &self.controller;
        positive(c.hip_height_m, "controller.hip_height_m")?;
        if !(c.torso_pitch_rad.abs() <= c.fall_tilt_rad) {
            return Err(ConfigError::InvalidField("controller.torso_pitch_rad"));
        }
        not_negative(c.hip_kp_nm_rad, "controller.hip_kp_nm_rad")?;
        not_negative(c.hip_kd_nm_s_rad, "controller.hip_kd_nm_s_rad")?;
        not_negative(c.knee_kp_nm_rad, "controller.knee_kp_nm_rad")?;
        not_negative(c.knee_kd_nm_s_rad, "controller.knee_kd_nm_s_rad")?;
        not_negative(c.com_gain, "controller.com_gain")?;
        not_negative(c.com_velocity_gain_s, "controller.com_velocity_gain_s")?;
        torque_limit(c.hip_torque_limit_nm, "controller.hip_torque_limit_nm")?;
        torque_limit(c.knee_torque_limit_nm, "controller.knee_torque_limit_nm")?;
        ordered(c.hip_range_rad, "controller.hip_range_rad")?;
        ordered(c.knee_range_rad, "controller.knee_range_rad")?;
        not_negative(
            c.limit_stiffness_nm_rad,
            "controller.limit_stiffness_nm_rad",
        )?;
        positive(c.fall_tilt_rad, "controller.fall_tilt_rad")?;
        positive(c.fall_hip_height_m, "controller.fall_hip_height_m")?;
        // Standing at the target height must not itself count as a fall.
        if !(c.fall_hip_height_m < c.hip_height_m) {
            return Err(ConfigError::InvalidField("controller.fall_hip_height_m"));
        }
        let d = &self.descent;
        positive(d.sink_rate_m_s, "descent.sink_rate_m_s")?;
        positive(d.crouch_hip_height_m, "descent.crouch_hip_height_m")?;
        positive(d.rest_hip_height_m, "descent.rest_hip_height_m")?;
        positive(d.rest_joint_speed_rad_s, "descent.rest_joint_speed_rad_s")?;
        check_count(d.timeout_us, "descent.timeout_us")?;
        positive(d.torque_limit_nm, "descent.torque_limit_nm")?;
        if !(d.torso_pitch_rad.abs() <= c.fall_tilt_rad) {
            return Err(ConfigError::InvalidField("descent.torso_pitch_rad"));
        }
        not_negative(d.hip_kp_nm_rad, "descent.hip_kp_nm_rad")?;
        not_negative(d.hip_kd_nm_s_rad, "descent.hip_kd_nm_s_rad")?;
        not_negative(d.damping_nm_s_rad, "descent.damping_nm_s_rad")?;
        positive(d.rest_tilt_rad, "descent.rest_tilt_rad")?;
        if !(d.torque_limit_nm <= c.hip_torque_limit_nm.min(c.knee_torque_limit_nm)) {
            return Err(ConfigError::InvalidField("descent.torque_limit_nm"));
        }
        // The crouch must be below standing, and reaching it must count as resting.
        if !(d.crouch_hip_height_m < c.hip_height_m) {
            return Err(ConfigError::InvalidField("descent.crouch_hip_height_m"));
        }
        if !(d.crouch_hip_height_m < d.rest_hip_height_m) {
            return Err(ConfigError::InvalidField("descent.rest_hip_height_m"));
        }
        Ok(())
    }
}

/// Why [`Config::validate`] refused a configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ConfigError {
    /// This field (its path in [`Config`], e.g. `"controller.hip_kp_nm_rad"`) is NaN,
    /// infinite, out of range, or out of order with a related field.
    InvalidField(&'static str),
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::InvalidField(name) => write!(f, "invalid configuration field {name}"),
        }
    }
}

impl core::error::Error for ConfigError {}

fn check_count(value: u32, name: &'static str) -> Result<(), ConfigError> {
    if value >= 1 {
        Ok(())
    } else {
        Err(ConfigError::InvalidField(name))
    }
}

/// Finite and `> 0` (the `!(.. > ..)` form refuses NaN too).
fn positive(value: f32, name: &'static str) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::InvalidField(name))
    }
}

/// Finite and `>= 0`.
fn not_negative(value: f32, name: &'static str) -> Result<(), ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::InvalidField(name))
    }
}

/// Positive and at most what a `TorqueCommand` can encode, so that every saturated
/// torque is sendable.
fn torque_limit(value: f32, name: &'static str) -> Result<(), ConfigError> {
    positive(value, name)?;
    if value <= crate::protocol::TorqueCommand::MAX_TORQUE_NM {
        Ok(())
    } else {
        Err(ConfigError::InvalidField(name))
    }
}

/// Both ends finite, `lo < hi`.
fn ordered((lo, hi): (f32, f32), name: &'static str) -> Result<(), ConfigError> {
    if lo.is_finite() && hi.is_finite() && lo < hi {
        Ok(())
    } else {
        Err(ConfigError::InvalidField(name))
    }
}

impl Default for Config {
    fn default() -> Self {
        Config::DEFAULT
    }
}
