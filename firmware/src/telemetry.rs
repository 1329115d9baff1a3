//! A fixed-capacity ring of recent tick records, for a debugger, a log dump or the tests.

use biped_model::{JointTorques, Vec2};
use heapless::Deque;

use crate::fault::{FaultReason, Mode, SafeAction};

/// What one tick did, in brief.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TickRecord {
    /// Tick start (µs).
    pub time_us: u64,
    /// Mode after the tick.
    pub mode: Mode,
    /// The latched fault, if any.
    pub fault: Option<FaultReason>,
    /// What Safe is doing, in Safe.
    pub safe_action: Option<SafeAction>,
    /// Estimated torso angle (rad).
    pub torso_angle: f32,
    /// Estimated torso angular rate (rad/s).
    pub torso_rate: f32,
    /// Estimated torso position (m).
    pub base_position: Vec2,
    /// Estimated torso velocity (m/s).
    pub base_velocity: Vec2,
    /// Feet in contact `[left, right]`.
    pub contact: [bool; 2],
    /// The torques sent (N m); zero unless enabled.
    pub torques: JointTorques,
    /// Whether the outputs were enabled.
    pub enable: bool,
    /// Joints whose torque saturated, bits `1 << Joint::index()`.
    pub saturated: u8,
    /// Tick duration measured with the HAL's clock (µs).
    pub duration_us: u32,
}

/// The most recent `N` tick records.
pub struct Telemetry<const N: usize> {
    // A deque rather than `heapless::HistoryBuf`: its `write` indexes with a bounds check
    // the optimiser cannot remove, which the image's link-time panic audit would find.
    ring: Deque<TickRecord, N>,
}

impl<const N: usize> Telemetry<N> {
    /// An empty ring.
    pub const fn new() -> Self {
        Telemetry { ring: Deque::new() }
    }

    /// Appends a record, dropping the oldest when full.
    pub fn push(&mut self, r: TickRecord) {
        if self.ring.is_full() {
            self.ring.pop_front();
        }
        // Cannot fail: there is room now (for N = 0 the record is dropped).
        let _ = self.ring.push_back(r);
    }

    /// The newest record.
    pub fn latest(&self) -> Option<&TickRecord> {
        self.ring.back()
    }

    /// Records held.
    pub fn len(&self) -> usize {
        self.ring.len()
    }

    /// Whether no record is held.
    pub fn is_empty(&self) -> bool {
        self.ring.is_empty()
    }

    /// Records from the oldest to the newest.
    pub fn iter(&self) -> impl Iterator<Item = &TickRecord> {
        self.ring.iter()
    }
}

impl<const N: usize> Default for Telemetry<N> {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(time_us: u64) -> TickRecord {
        TickRecord {
            time_us,
            mode: Mode::Idle,
            fault: None,
            safe_action: None,
            torso_angle: 0.0,
            torso_rate: 0.0,
            base_position: Vec2::ZERO,
            base_velocity: Vec2::ZERO,
            contact: [true, true],
            torques: JointTorques::ZERO,
            enable: false,
            saturated: 0,
            duration_us: 0,
        }
    }

    #[test]
    fn keeps_the_newest_n_in_order() {
        let mut t: Telemetry<4> = Telemetry::new();
        assert!(t.is_empty() && t.latest().is_none());
        for k in 0..7 {
            t.push(record(k));
        }
        assert_eq!(t.len(), 4);
        assert_eq!(t.latest().map(|r| r.time_us), Some(6));
        let times: heapless::Vec<u64, 4> = t.iter().map(|r| r.time_us).collect();
        assert_eq!(times.as_slice(), &[3, 4, 5, 6]);
    }
}
