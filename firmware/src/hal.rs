//! The hardware behind traits: what the firmware reads (IMU, joint servos, a clock) and
//! what it writes (torque commands). The same control code runs against the CAN HAL on the
//! MCU ([`crate::can_hal`]), the simulation HAL (`sim`, feature `sim`) and scripted
//! HALs in the tests.
//!
//! Samples carry their receive time: the firmware, which knows its period, decides
//! what is stale; a HAL only reports what it has.

use biped_model::{JointTorques, Vec2};

use crate::protocol::{MotionMode, SendError};

pub use crate::fault::{HealthReport, SensorError};
// The joints and a servo's status flags are the protocol's own types: a reading carries
// what the servo sent, with no second copy to keep in step.
pub use crate::protocol::{Joint, JointFlags};

/// One torso IMU reading (on CAN, from an `ImuSample` frame). The IMU sits at the torso's
/// mass point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ImuReading {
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

/// One joint servo reading (from a `JointFeedback` frame on CAN).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointReading {
    /// Joint angle in the model's convention (rad): `beta` for a hip, `gamma` for a knee.
    pub angle: f32,
    /// Joint angular velocity (rad/s).
    pub velocity: f32,
    /// The sender's sequence counter.
    pub seq: u8,
    /// Status flags.
    pub status: JointFlags,
    /// When the sample was received, on the HAL's [`Clock`] (µs).
    pub timestamp_us: u64,
}

/// Torques for the four joint servos (sent as one `TorqueCommand` frame on CAN).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointCommand {
    /// Joint moments (N m), model sign convention.
    pub torques: JointTorques,
    /// `false` tells every servo to disable its output stage (torques are then zero too).
    pub enable: bool,
}

impl JointCommand {
    /// Outputs off, zero torque: what Idle and Safe send.
    pub const DISABLED: JointCommand = JointCommand {
        torques: JointTorques::ZERO,
        enable: false,
    };
}

/// Why a torque command could not be sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ActuatorError {
    /// The transmit queue is full: the command was dropped.
    QueueFull,
    /// The bus driver's frame type cannot carry the message (its `Frame::new` refused
    /// the identifier or the length): the command was dropped.
    FrameRejected,
    /// The command could not be encoded (a value the protocol cannot carry).
    Encode,
}

impl From<SendError> for ActuatorError {
    fn from(e: SendError) -> Self {
        match e {
            SendError::QueueFull => ActuatorError::QueueFull,
            SendError::FrameRejected => ActuatorError::FrameRejected,
        }
    }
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
    /// scheduler detects both (a fault). A stopped clock is detected on the timer
    /// interrupt path ([`crate::Robot::tick`]); with [`crate::Robot::poll`] no tick ever
    /// falls due on it, so the robot sends nothing and the servos' own command timeouts
    /// take them limp.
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

/// A host tool's latest motion command, as received.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MotionRequest {
    /// The mode asked for.
    pub mode: MotionMode,
    /// The walking speed asked for (m/s), not yet range-checked.
    pub speed_mps: f32,
    /// The command's sequence counter.
    pub seq: u8,
    /// When it was received (µs, the HAL's clock).
    pub timestamp_us: u64,
}

/// The robot's sensors: the torso IMU and the four joint servos.
pub trait Sensors {
    /// Takes in whatever arrived since the last call (e.g. drains a CAN receive FIFO).
    /// Called once at the start of every tick, before any read.
    fn poll(&mut self, now_us: u64) {
        let _ = now_us;
    }

    /// The latest IMU sample.
    fn imu(&mut self) -> Result<ImuReading, SensorError>;

    /// The latest sample of one joint servo.
    fn joint(&mut self, joint: Joint) -> Result<JointReading, SensorError>;

    /// `TorqueCommand` frames received that this MCU did not send, since boot (wrapping):
    /// a second controller on the bus. The firmware goes safe when the count moves. The
    /// default, 0, is for a HAL that cannot see other senders.
    fn foreign_commands(&self) -> u32 {
        0
    }

    /// The latest motion command from a host tool, if any arrived since boot. The
    /// default, none, is for a HAL without a command channel (the robot is then driven
    /// by [`crate::Robot::request_walk`] and friends).
    fn motion_command(&mut self) -> Option<MotionRequest> {
        None
    }
}

/// The joint servos' torque inputs, and the firmware's health output.
pub trait Actuators {
    /// Sends one torque command to all four servos.
    fn command(&mut self, cmd: &JointCommand) -> Result<(), ActuatorError>;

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
