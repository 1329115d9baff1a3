//! Mock devices on the bus, speaking the firmware's CAN protocol: four joint servos and
//! the torso IMU. Every frame they send or accept is encoded and decoded by
//! `biped_firmware::protocol`.
//!
//! One module per device ([`servo`], [`imu`]) and their common housekeeping; the
//! fault windows and the refused-frame counters they share live here.

use biped_firmware::protocol::ProtocolError;
use serde::Serialize;

use crate::time::ns_from_secs;

mod housekeeping;
pub mod imu;
pub mod servo;

pub use imu::{imu_truth, ImuConfig, ImuFaults, ImuStats, ImuTruth, MockImu};
pub use servo::{MockServo, ServoConfig, ServoFaults, ServoStats};

/// A time window `[from_ns, to_ns)` on the simulated timeline (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Window {
    /// Start (ns).
    pub from_ns: u64,
    /// End (ns); `u64::MAX` for a window that never ends.
    pub to_ns: u64,
}

impl Window {
    /// `[from_ns, to_ns)`.
    pub const fn new(from_ns: u64, to_ns: u64) -> Self {
        Window { from_ns, to_ns }
    }

    /// `[from, to)` given in seconds (rounded to the nanosecond; `to` may be
    /// `f64::INFINITY`).
    pub fn from_secs(from: f64, to: f64) -> Self {
        Window::new(ns_from_secs(from), ns_from_secs(to))
    }

    /// Whether `t_ns` lies inside.
    pub fn contains(&self, t_ns: u64) -> bool {
        t_ns >= self.from_ns && t_ns < self.to_ns
    }
}

/// Why a device refused a received frame, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RxErrors {
    /// Frames with an identifier that is not part of the protocol.
    pub unknown_id: u64,
    /// Frames with a protocol identifier and the wrong data length.
    pub wrong_length: u64,
    /// Frames with a protocol identifier and unusable content (reserved bits, codes).
    pub bad_payload: u64,
    /// Remote, extended or error frames.
    pub other: u64,
}

impl RxErrors {
    /// Counts one parse error.
    pub fn count(&mut self, e: ProtocolError) {
        match e {
            ProtocolError::UnknownId(_) => self.unknown_id += 1,
            ProtocolError::WrongLength { .. } | ProtocolError::Truncated => self.wrong_length += 1,
            ProtocolError::ReservedBitsSet
            | ProtocolError::InvalidNodeState(_)
            | ProtocolError::InvalidFaultCode(_)
            | ProtocolError::NotFinite => self.bad_payload += 1,
            ProtocolError::ExtendedFrame
            | ProtocolError::RemoteFrame
            | ProtocolError::ErrorFrame
            | ProtocolError::InvalidId
            | ProtocolError::DataTooLong => self.other += 1,
        }
    }

    /// All refused frames.
    pub fn total(&self) -> u64 {
        self.unknown_id + self.wrong_length + self.bad_payload + self.other
    }

    /// Adds another set of counts.
    pub fn add(&mut self, o: &RxErrors) {
        self.unknown_id += o.unknown_id;
        self.wrong_length += o.wrong_length;
        self.bad_payload += o.bad_payload;
        self.other += o.other;
    }
}
