//! What runs the robot in a closed loop: the in-process firmware (through its CAN HAL on
//! a simulated CAN endpoint), or nothing (external controllers over socketcand).

use biped_firmware::{FaultReason, Mode, SafeAction};
use biped_model::State;
use serde::Serialize;

use crate::world::World;

/// A fault the controller latched, and when.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatchedFault {
    /// Why.
    pub reason: FaultReason,
    /// When, on the controller's clock (s).
    pub time: f64,
}

/// The controller's own view, for the trace and the summary.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ControllerStatus {
    /// Operating mode.
    pub mode: Mode,
    /// The first fault latched since the start (or the last reset), if any.
    pub fault: Option<LatchedFault>,
    /// Control-loop overruns the controller counted.
    pub overruns: u64,
    /// Periods the controller's scheduler saw missed.
    pub missed_periods: u64,
    /// Ticks run.
    pub ticks: u64,
    /// In Safe: descending or limp.
    pub safe_action: Option<SafeAction>,
    /// When Safe first went limp (s, controller clock): the end of a descent, or at once.
    pub limp_at: Option<f64>,
    /// Samples the controller predicted instead of reading (lost frames ridden through).
    pub predicted_samples: u64,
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

    /// Its operating mode now (cheaper than [`status`](Self::status), asked every
    /// period).
    fn mode(&self) -> Mode;

    /// Its counters, by name, for the summary (`null` by default).
    fn counters(&self) -> serde_json::Value {
        serde_json::Value::Null
    }

    /// Counters of the controller's own CAN link, `(name, value)`, for `< stats >`.
    fn link_counters(&self) -> Vec<(&'static str, u64)> {
        Vec::new()
    }

    /// While walking: the steps the controller's walker counted and its last step
    /// report (length m, time s, speed m/s). `None` by default and when not walking.
    fn walk_progress(&self) -> Option<(u32, Option<[f32; 3]>)> {
        None
    }

    /// While walking: the outputs' errors `[beta_st, beta_sw, gamma_st, gamma_sw]` (rad)
    /// of the state `truth` against the walking controller's own virtual constraints at
    /// the phase of `truth`. `None` by default and when not walking.
    fn walk_tracking_error(&self, truth: &State) -> Option<[f32; 4]> {
        let _ = truth;
        None
    }

    /// Host `MotionCommand`s the controller refused (e.g. a speed outside its gait
    /// library), if it counts them. `None` by default.
    fn motion_commands_refused(&self) -> Option<u32> {
        None
    }

    /// Starts over, as after a power cycle, when the robot was put back in its initial
    /// state ([`World::reset`]). Nothing by default.
    fn reset(&mut self) {}
}
