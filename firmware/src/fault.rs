//! The firmware's status vocabulary: the operating [`Mode`], why it went safe
//! ([`FaultReason`], latched as a [`Fault`]), why a sensor gave nothing
//! ([`SensorError`]) and what it publishes about itself ([`HealthReport`]).
//!
//! Kept apart from the code that detects faults (as moteus keeps its `errc` and status
//! structs apart from the control loop), so that every stage, the HAL among them, can
//! name a fault without importing the stage that raises it. Depends only on the
//! protocol's [`Joint`] and the model's [`ModelError`].

use biped_model::ModelError;

use crate::protocol::Joint;

/// Operating mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum Mode {
    /// Outputs disabled, waiting for a stand request and healthy sensors.
    #[default]
    Idle,
    /// Standing: the model-based balance controller drives the joints.
    Stand,
    /// Walking: the gait library's virtual constraints drive the joints
    /// ([`crate::walk`]); entered from Stand, left for Stand at a touchdown.
    Walk,
    /// A fault latched, until [`crate::Robot::reset`]: the stopping behaviour
    /// ([`SafeAction`]) runs.
    Safe,
}

/// What [`Mode::Safe`] does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum SafeAction {
    /// A controlled descent: the balance controller keeps the servos enabled and lowers
    /// the hip toward a crouch ([`crate::config::DescentConfig`]); joints whose servo or
    /// sensor failed are released (zero torque) while the others carry the descent.
    Descend,
    /// Outputs disabled, zero torque: the rest once the body is down, and the immediate
    /// answer to a fault that makes any torque unsafe ([`FaultReason::torque_is_unsafe`]).
    Limp,
}

impl FaultReason {
    /// Whether this fault makes every torque unsafe, so that the answer is zero torque
    /// and disabled outputs at once rather than a descent: a broken clock or sample
    /// stamping (staleness, and so the estimate, cannot be trusted), another sender on the
    /// bus, too many overruns, the model refusing the state, non-finite torques.
    pub fn torque_is_unsafe(self) -> bool {
        matches!(
            self,
            FaultReason::ClockBackward
                | FaultReason::ClockStalled
                | FaultReason::ImuFromFuture
                | FaultReason::JointFromFuture(_)
                | FaultReason::ForeignCommand
                | FaultReason::Overruns
                | FaultReason::Model(_)
                | FaultReason::NonFiniteTorque
        )
    }
}

/// Why a sensor read gave no sample.
///
/// The CAN HAL keeps the latest decoded sample of each source; a bus error or a malformed
/// frame cannot be told apart per sensor (the link counts them, see
/// [`LinkCounters`](crate::protocol::LinkCounters)), and shows up as the sensor's sample
/// going stale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum SensorError {
    /// Nothing has been received from this sensor yet.
    NoSample,
}

/// Why the robot went to [`Mode::Safe`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum FaultReason {
    /// The IMU read failed.
    ImuUnavailable(SensorError),
    /// The latest IMU sample is older than the staleness limit.
    ImuStale,
    /// The IMU sample holds NaN, infinity or an out-of-range value.
    ImuInvalid,
    /// The IMU reports an internal fault.
    ImuFault,
    /// A joint read failed.
    JointUnavailable(Joint, SensorError),
    /// A joint's latest sample is older than the staleness limit.
    JointStale(Joint),
    /// A joint sample holds NaN, infinity or an out-of-range value.
    JointInvalid(Joint),
    /// A servo reports a fault.
    ServoFault(Joint),
    /// A servo reports that its torque commands timed out.
    ServoCommandTimeout(Joint),
    /// A servo reports its output disabled while standing or walking.
    ServoDisabled(Joint),
    /// The torso tilted beyond the fall threshold.
    FallTilt,
    /// The hip dropped below the fall height.
    FallHipLow,
    /// The monotonic clock went backward (between ticks or inside one): staleness checks
    /// cannot be trusted.
    ClockBackward,
    /// The clock did not advance for [`crate::Config::clock_stall_ticks`] ticks in a row:
    /// every sample would look fresh forever.
    ClockStalled,
    /// The IMU sample is stamped later than the tick's time: the clock or the HAL's
    /// stamping is broken, and its age cannot be known.
    ImuFromFuture,
    /// A joint sample is stamped later than the tick's time.
    JointFromFuture(Joint),
    /// A `TorqueCommand` this MCU did not send was on the bus: another controller (or a
    /// replayed recording) is driving the servos, and its frames, which win arbitration,
    /// crowd out the sensors' frames.
    ForeignCommand,
    /// Too many overruns in a row.
    Overruns,
    /// The model refused the estimated state (see the error).
    Model(
        // `ModelError` belongs to the model crate, which has no `serde` feature: its
        // message names it.
        #[cfg_attr(feature = "serde", serde(serialize_with = "crate::serialize_display"))]
        ModelError,
    ),
    /// A computed torque was not finite (a guard: it should not happen).
    NonFiniteTorque,
}

/// A latched fault: why and when.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Fault {
    /// Why.
    pub reason: FaultReason,
    /// Tick start time at which it was detected (µs).
    pub time_us: u64,
}

/// The main MCU's own health, published every housekeeping period
/// ([`crate::Config::health_period_ticks`]) so that the servos, tools and a supervisor
/// see the mode and the latched fault.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct HealthReport {
    /// The operating mode.
    pub mode: Mode,
    /// The latched fault, if any.
    pub fault: Option<FaultReason>,
    /// What Safe is doing (descending or limp), in Safe.
    pub safe_action: Option<SafeAction>,
    /// Samples predicted (ridden through) since boot, every sensor (saturating).
    pub predicted: u32,
    /// Errors of every kind counted since boot (saturating).
    pub error_count: u32,
    /// Control-loop overruns since boot.
    pub overruns: u32,
    /// Steps walked since the walk began (touchdowns); 0 when not walking.
    pub steps: u32,
    /// The walking speed asked for (m/s), while walking.
    pub walk_command_mps: Option<f32>,
    /// The last step's speed as the firmware estimated it (m/s), while walking after the
    /// first step.
    pub step_speed_mps: Option<f32>,
    /// Why the last walk asked for was refused, until a stand or idle request.
    pub walk_refused: Option<crate::protocol::WalkRefusal>,
}
