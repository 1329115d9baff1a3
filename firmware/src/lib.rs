//! Biped main-MCU firmware: reads the IMU and four joint servos over CAN, estimates the
//! state, computes four joint torques and sends them, every period.
//!
//! Data flow, one module per stage:
//! [`hal`] (traits) -> [`sensors`] (read, validate) -> [`estimator`] -> [`controller`]
//! -> actuators (the HAL again), driven by [`scheduler`] from [`robot::Robot::tick`],
//! with [`telemetry`] of recent ticks. [`can_hal`] implements the HAL over any
//! `embedded_can::nb::Can` bus; `sim` (feature `sim`) over a simulated plant.
//!
//! # Module dependencies
//!
//! Each module imports only modules listed before it (`a -> b`: `a` uses `b`), so there
//! is no cycle; `tests/vocabulary.rs` checks it on the source.
//!
//! | module | uses |
//! |---|---|
//! | [`math`], [`scheduler`] | nothing in the crate |
//! | [`protocol`] | nothing outside itself |
//! | [`config`] | `protocol` (wire ranges) |
//! | [`fault`] | `protocol` (`Joint`): the status vocabulary |
//! | [`hal`] | `fault`, `protocol` |
//! | [`sensors`] | `hal`, `fault`, `config`, `math` |
//! | [`estimator`] | `sensors` (`Measurements`), `config`, `math` |
//! | [`controller`] | `estimator`, `hal`, `fault`, `config`, `math` |
//! | [`telemetry`] | `fault` |
//! | [`walk`] | `estimator`, `config`, `math` |
//! | [`robot`] | all the stages above, `walk` |
//! | [`can_hal`] | `hal`, `fault`, `protocol` |
//! | `sim` (feature `sim`) | `hal`, `controller` (leg IK), `math`, `protocol` |
//!
//! Along the data the stages run hal -> sensors -> estimator -> controller -> robot, each
//! importing only earlier ones, with the vocabulary ([`fault`], the protocol's [`Joint`])
//! below them all, the HAL included.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
// The tick path must not panic: no unwrap, no fallible indexing, no bare `panic!`.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
#![cfg_attr(not(test), deny(clippy::indexing_slicing))]
// `!(x <= limit)` is deliberate throughout: unlike `x > limit` it is true for NaN, so a
// NaN fails every range check instead of passing it.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used))]

pub mod can_hal;
pub mod config;
pub mod controller;
pub mod estimator;
pub mod fault;
pub mod hal;
pub mod math;
pub mod protocol;
pub mod robot;
pub mod scheduler;
pub mod sensors;
#[cfg(feature = "sim")]
pub mod sim;
pub mod slcan;
pub mod telemetry;
pub mod walk;

pub use config::{Config, ConfigError};
pub use fault::{Fault, FaultReason, HealthReport, Mode, SafeAction, SensorError};

/// Serialises a value by its `Display` text (for types of crates without a `serde`
/// feature).
#[cfg(feature = "serde")]
fn serialize_display<T: core::fmt::Display, S: serde::Serializer>(
    value: &T,
    serializer: S,
) -> Result<S::Ok, S::Error> {
    serializer.collect_str(value)
}
pub use hal::{
    extend_u32, ActuatorError, Actuators, Clock, Counter32, Hal, ImuReading, Joint, JointCommand,
    JointFlags, JointReading, MotionRequest, Sensors, WrappingClock32,
};
pub use robot::{
    FirmwareModel, Probe, Robot, RobotError, Stage, WalkCommandError, WALK_SPEED_TOLERANCE_MPS,
};
pub use telemetry::{Telemetry, TickRecord};
