//! The hardware behind traits: what the firmware reads (IMU, joint servos, a clock) and
//! what it writes (torque commands). The same control code runs against the CAN HAL on the
//! MCU ([`crate::can_hal`]), the simulation HAL ([`crate::sim`], feature `sim`) and scripted
//! HALs in the tests.
//!
//! Samples carry their receive time: the firmware, which knows its period, decides
//! what is stale; a HAL only reports what it has.

use biped_model::{JointTorques, Vec2};

/// One of the four actuated joints, in the order of [`JointTorques::to_array`] and of
/// `[betaL, betaR, gammaL, gammaR]` in the model's coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum Joint {
    /// Left hip, coordinate `betaL`.
    HipLeft,
    /// Right hip, coordinate `betaR`.
    HipRight,
    /// Left knee, coordinate `gammaL`.
    KneeLeft,
    /// Right knee, coordinate `gammaR`.
    KneeRight,
}

impl Joint {
    /// All joints, in array order.
    pub const ALL: [Joint; 4] = [
        Joint::HipLeft,
        Joint::HipRight,
        Joint::KneeLeft,
        Joint::KneeRight,
    ];

    /// Position in `[hip_left, hip_right, knee_left, knee_right]`.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Whether this is a hip (else a knee).
    pub const fn is_hip(self) -> bool {
        matches!(self, Joint::HipLeft | Joint::HipRight)
    }
}

/// One torso IMU reading. The IMU sits at the torso's mass point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ImuSample {
    /// Rate gyro about the out-of-plane axis, counter-clockwise positive (rad/s): `-alpha'`
    /// plus bias and noise.
    pub gyro_z: f32,
    /// Specific force (acceleration minus gravity) in the torso frame (m/s^2): at rest with
    /// the torso at angle `alpha`, `(-g sin alpha, g cos alpha)`.
    pub accel: Vec2,
    /// The sender's sequence counter.
    pub seq: u8,
    /// The IMU reports an internal fault.
    pub fault: bool,
    /// When the sample was received, on the HAL's [`Clock`] (µs).
    pub timestamp_us: u64,
}

/// Status flags a joint servo reports with each sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointStatus {
    /// The servo has a fault (over-current, over-temperature, encoder): it is not driving.
    pub fault: bool,
    /// The servo has not received a torque command in time and has gone limp.
    pub cmd_timeout: bool,
    /// The servo is clipping the commanded torque to its own limit.
    pub torque_limited: bool,
    /// The servo's output stage is disabled.
    pub disabled: bool,
}

/// One joint servo reading.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointSample {
    /// Joint angle in the model's convention (rad): `beta` for a hip, `gamma` for a knee.
    pub angle: f32,
    /// Joint angular velocity (rad/s).
    pub velocity: f32,
    /// The sender's sequence counter.
    pub seq: u8,
    /// Status flags.
    pub status: JointStatus,
    /// When the sample was received, on the HAL's [`Clock`] (µs).
    pub timestamp_us: u64,
}

/// Torques for the four joint servos.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TorqueCommand {
    /// Joint moments (N m), model sign convention.
    pub torques: JointTorques,
    /// `false` tells every servo to disable its output stage (torques are then zero too).
    pub enable: bool,
}

impl TorqueCommand {
    /// Outputs off, zero torque: what Idle and Safe send.
    pub const DISABLED: TorqueCommand = TorqueCommand {
        torques: JointTorques::ZERO,
        enable: false,
    };
}

/// Why a sensor read gave no sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum SensorError {
    /// Nothing has been received from this sensor yet.
    NoSample,
    /// The bus or peripheral reported an error on this read.
    Bus,
    /// Frames arrived but could not be decoded.
    Malformed,
}

/// Why a torque command could not be sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ActuatorError {
    /// The transmit queue is full: the command was dropped.
    QueueFull,
    /// The bus or peripheral refused the frame.
    Bus,
    /// The command could not be encoded (a value the protocol cannot carry).
    Encode,
}

/// A monotonic microsecond clock.
///
/// The firmware wants 64 bits, which never wrap in practice. MCU timers are usually 32
/// bits wide: a free-running 1 MHz counter wraps after 2^32 µs = 71.6 minutes, and
/// taken as it is the wrap would look like a backward step (a
/// [`FaultReason::ClockBackward`](crate::FaultReason::ClockBackward) fault). A HAL
/// extends it with [`WrappingClock32`] (or [`extend_u32`] on its own state): each
/// reading is taken as the 64-bit time nearest the previous one with those low 32 bits,
/// which is right as long as readings are less than 2^31 µs (35.8 min) apart, and
/// the firmware reads the clock twice every period. A wrap between the start and the end
/// of a tick then gives the right duration, and a real backward step of the counter
/// stays a backward step, which the scheduler reports.
pub trait Clock {
    /// Microseconds since an arbitrary epoch. Should never go backward or stop; the
    /// scheduler detects both (a fault).
    fn now_us(&mut self) -> u64;
}

/// The 64-bit time for a raw reading `raw` of a free-running 32-bit microsecond counter,
/// given the previous 64-bit time `last_us`: the value nearest `last_us` whose low 32
/// bits are `raw` (a step of up to 2^31 - 1 µs forward, or 2^31 µs back). A step back
/// past the epoch gives 0.
pub fn extend_u32(last_us: u64, raw: u32) -> u64 {
    // Wrapping difference of the low halves, read as signed: the wrap drops out.
    let step = raw.wrapping_sub(last_us as u32) as i32;
    last_us.checked_add_signed(i64::from(step)).unwrap_or(0)
}

/// A free-running 32-bit microsecond counter (e.g. a timer peripheral at 1 MHz).
pub trait Counter32 {
    /// The counter's current value (µs, wraps at 2^32).
    fn read_us(&mut self) -> u32;
}

impl<F: FnMut() -> u32> Counter32 for F {
    fn read_us(&mut self) -> u32 {
        self()
    }
}

/// A [`Clock`] from a 32-bit counter, extended to 64 bits across its wraps with
/// [`extend_u32`]: the first reading is taken as it is, every later one relative to the
/// previous.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WrappingClock32<T> {
    counter: T,
    last_us: Option<u64>,
}

impl<T: Counter32> WrappingClock32<T> {
    /// A clock on `counter`, not read yet.
    pub const fn new(counter: T) -> Self {
        WrappingClock32 {
            counter,
            last_us: None,
        }
    }

    /// The counter.
    pub fn counter_mut(&mut self) -> &mut T {
        &mut self.counter
    }
}

impl<T: Counter32> Clock for WrappingClock32<T> {
    fn now_us(&mut self) -> u64 {
        let raw = self.counter.read_us();
        let now = match self.last_us {
            None => u64::from(raw),
            Some(last) => extend_u32(last, raw),
        };
        self.last_us = Some(now);
        now
    }
}

/// The robot's sensors: the torso IMU and the four joint servos.
pub trait Sensors {
    /// Takes in whatever arrived since the last call (e.g. drains a CAN receive FIFO).
    /// Called once at the start of every tick, before any read.
    fn poll(&mut self, now_us: u64) {
        let _ = now_us;
    }

    /// The latest IMU sample.
    fn imu(&mut self) -> Result<ImuSample, SensorError>;

    /// The latest sample of one joint servo.
    fn joint(&mut self, joint: Joint) -> Result<JointSample, SensorError>;

    /// `TorqueCommand` frames received that this MCU did not send, since boot (wrapping):
    /// a second controller on the bus. The firmware goes safe when the count moves. The
    /// default, 0, is for a HAL that cannot see other senders.
    fn foreign_commands(&self) -> u32 {
        0
    }
}

/// The main MCU's own health, published every housekeeping period
/// ([`crate::Config::health_period_ticks`]) so that the servos, tools and a supervisor
/// see the mode and the latched fault.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct HealthReport {
    /// The operating mode.
    pub mode: crate::controller::Mode,
    /// The latched fault, if any.
    pub fault: Option<crate::controller::FaultReason>,
    /// What Safe is doing (descending or limp), in Safe.
    pub safe_action: Option<crate::controller::SafeAction>,
    /// Samples predicted (ridden through) since boot, every sensor (saturating).
    pub predicted: u32,
    /// Errors of every kind counted since boot (saturating).
    pub error_count: u32,
    /// Control-loop overruns since boot.
    pub overruns: u32,
}

/// The joint servos' torque inputs, and the firmware's health output.
pub trait Actuators {
    /// Sends one torque command to all four servos.
    fn command(&mut self, cmd: &TorqueCommand) -> Result<(), ActuatorError>;

    /// Publishes the firmware's health (on CAN: a `Status` and a `Heartbeat` frame). The
    /// default does nothing, for a HAL with nowhere to report to.
    fn report(&mut self, health: &HealthReport) -> Result<(), ActuatorError> {
        let _ = health;
        Ok(())
    }
}

/// Everything the firmware needs from the hardware.
pub trait Hal: Clock + Sensors + Actuators {}

impl<T: Clock + Sensors + Actuators> Hal for T {}
