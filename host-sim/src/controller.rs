//! What runs the robot in a closed loop: the in-process firmware (through its CAN HAL on
//! a [`SimCan`](crate::bus::SimCan)), or nothing (external controllers over socketcand).

use biped_model::State;
use serde::Serialize;

use crate::world::World;

/// The controller's own view, for the trace and the summary.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ControllerStatus {
    /// Operating mode, as the controller names it.
    pub mode: String,
    /// A latched fault, if any, and when (s).
    pub fault: Option<(String, f64)>,
    /// Control-loop overruns the controller counted.
    pub overruns: u64,
    /// Periods the controller's scheduler saw missed.
    pub missed_periods: u64,
    /// Ticks run.
    pub ticks: u64,
}

/// A controller on the simulated bus.
pub trait Controller {
    /// Connects to the world (e.g. attaches its CAN controller to the bus).
    fn attach(&mut self, world: &mut World);

    /// Runs one control tick at `now_us` (the world's controller time, µs).
    fn tick(&mut self, now_us: u64);

    /// The state estimate after the last tick, if it has one.
    fn estimate(&self) -> Option<State>;

    /// Its mode, faults and counters.
    fn status(&self) -> ControllerStatus;

    /// A numeric mode code for the trace.
    fn mode_code(&self) -> u8;

    /// Human-readable counters (for the summary).
    fn counters(&self) -> serde_json::Value {
        serde_json::Value::Null
    }

    /// Counters of the controller's own CAN link, `(name, value)`, for `< stats >`.
    fn link_counters(&self) -> Vec<(&'static str, u64)> {
        Vec::new()
    }

    /// Starts over, as after a power cycle, when the robot was put back in its initial
    /// state ([`World::reset`]). Nothing by default.
    fn reset(&mut self) {}
}
