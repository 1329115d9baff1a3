//! The firmware in the loop: `biped_firmware::Robot`, unchanged, ticking on the
//! firmware's own CAN HAL (`biped_firmware::can_hal::CanHal`) over a [`SimCan`], the
//! simulated bus endpoint implementing `embedded_can::nb::Can`, with a [`SimClock`] that
//! reads simulated time.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use biped_firmware::can_hal::CanHal;
use biped_firmware::hal::Clock;
use biped_firmware::protocol::LinkCounters;
use biped_firmware::{Config, Mode, Robot, RobotError, SafeAction};
use biped_model::State;

use crate::bus::SimCan;
use crate::controller::{Controller, ControllerStatus, LatchedFault};
use crate::error::SimError;
use crate::world::{World, WorldConfig};

/// The firmware's clock: the simulated time of the current tick (µs), set by the loop.
#[derive(Debug, Clone, Default)]
pub struct SimClock(Arc<AtomicU64>);

impl SimClock {
    /// Sets the time (µs).
    pub fn set(&self, us: u64) {
        self.0.store(us, Ordering::Release);
    }
}

impl Clock for SimClock {
    fn now_us(&mut self) -> u64 {
        self.0.load(Ordering::Acquire)
    }
}

/// Frames the firmware's CAN link queues for transmission while the controller's
/// mailboxes are busy: `CanHal`'s own default.
pub const FIRMWARE_TX_QUEUE_LEN: usize = 8;

/// The firmware's own CAN HAL on the simulated CAN controller.
pub type SimCanHal = CanHal<SimCan, SimClock, FIRMWARE_TX_QUEUE_LEN>;

/// The firmware's `Robot` on its own CAN HAL over the simulated bus ([`SimCanHal`]).
pub struct FirmwareController {
    robot: Robot,
    hal: SimCanHal,
    params: biped_model::Params,
    can: SimCan,
    clock: SimClock,
    last_fault: Option<LatchedFault>,
    /// The first tick (s) at which a descent had ended limp.
    limp_at: Option<f64>,
}

impl FirmwareController {
    /// The firmware with its default configuration, asked to stand.
    pub fn new(world: &WorldConfig) -> Result<Self, SimError> {
        Self::with_config(world, Config::DEFAULT)
    }

    /// The firmware with the configuration `cfg`, asked to stand (for comparisons, e.g.
    /// a firmware without the descent).
    /// Its model takes [`WorldConfig::firmware_params`] where set, else the plant's.
    pub fn with_config(world: &WorldConfig, cfg: Config) -> Result<Self, SimError> {
        let can = SimCan::firmware();
        let clock = SimClock::default();
        let params = world.firmware_params.unwrap_or(world.plant.params);
        Ok(FirmwareController {
            hal: CanHal::new(can.clone(), clock.clone()),
            robot: Self::boot(cfg, params)?,
            params,
            can,
            clock,
            last_fault: None,
            limp_at: None,
        })
    }

    /// A freshly started `Robot`, asked to stand.
    fn boot(cfg: Config, params: biped_model::Params) -> Result<Robot, RobotError> {
        let mut robot = Robot::new(cfg, params)?;
        robot.request_stand();
        Ok(robot)
    }

    /// The firmware.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The counters of the firmware's CAN link (frames received, lost by sequence
    /// number, dropped for a full transmit queue, ...).
    pub fn link_counters(&self) -> LinkCounters {
        *self.hal.link().counters()
    }
}

impl Controller for FirmwareController {
    fn attach(&mut self, world: &mut World) {
        world.attach_firmware(self.can.clone());
    }

    fn tick(&mut self, now_us: u64) {
        self.clock.set(now_us);
        self.robot.tick(&mut self.hal);
        if self.last_fault.is_none() {
            if let Some(f) = self.robot.fault() {
                self.last_fault = Some(LatchedFault {
                    reason: f.reason,
                    time: f.time_us as f64 * 1e-6,
                });
            }
        }
        if self.limp_at.is_none() && self.robot.safe_action() == Some(SafeAction::Limp) {
            self.limp_at = Some(now_us as f64 * 1e-6);
        }
    }

    fn estimate(&self) -> Option<State> {
        Some(self.robot.estimate().state)
    }

    fn status(&self) -> ControllerStatus {
        let s = self.robot.scheduler();
        ControllerStatus {
            mode: self.robot.mode(),
            fault: self.last_fault,
            overruns: u64::from(s.overruns),
            missed_periods: u64::from(s.missed_periods),
            ticks: u64::from(s.ticks),
            safe_action: self.robot.safe_action(),
            limp_at: self.limp_at,
            predicted_samples: u64::from(self.robot.counters().predicted()),
        }
    }

    fn mode(&self) -> Mode {
        self.robot.mode()
    }

    fn link_counters(&self) -> Vec<(&'static str, u64)> {
        let c = self.hal.link().counters();
        vec![
            ("rx_frames", u64::from(c.rx_frames)),
            ("seq_lost", u64::from(c.seq_lost)),
            ("tx_dropped", u64::from(c.tx_dropped)),
            ("tx_sent", u64::from(c.tx_sent)),
        ]
    }

    fn walk_progress(&self) -> Option<(u32, Option<[f32; 3]>)> {
        self.robot.walker().map(|w| {
            (
                w.steps(),
                w.last_step().map(|s| [s.length_m, s.time_s, s.speed_mps]),
            )
        })
    }

    fn walk_tracking_error(&self, truth: &State) -> Option<[f32; 4]> {
        use biped_firmware::walk::{phase_variable, Leg};
        use biped_model::idx;
        let w = self.robot.walker()?;
        // The walker's outputs, in its order: stance and swing hip, stance and swing knee.
        let joints = match w.stance() {
            Leg::Left => [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R],
            Leg::Right => [idx::BETA_R, idx::BETA_L, idx::GAMMA_R, idx::GAMMA_L],
        };
        let d = w.gait().desired(phase_variable(&truth.q, w.stance()));
        Some([0, 1, 2, 3].map(|k| truth.q[joints[k]] - d.h[k]))
    }

    fn motion_commands_refused(&self) -> Option<u32> {
        Some(self.robot.motion_commands_refused())
    }

    fn reset(&mut self) {
        // The same configuration and parameters were valid at construction: booting again cannot fail,
        // but if it did the running firmware would go on, which is the safe choice.
        if let Ok(robot) = Self::boot(*self.robot.config(), self.params) {
            self.robot = robot;
            self.hal = CanHal::new(self.can.clone(), self.clock.clone());
            self.last_fault = None;
            self.limp_at = None;
        }
    }

    fn counters(&self) -> serde_json::Value {
        serde_json::json!({
            "link": self.hal.link().counters(),
            "robot": self.robot.counters(),
            "scheduler": self.robot.scheduler(),
        })
    }
}

#[cfg(test)]
mod tests {
    use biped_model::{ModelError, ParamName};

    use super::*;

    /// Parameters the model refuses reach the caller as a typed error that names the
    /// parameter, not as a string.
    #[test]
    fn invalid_parameters_are_a_typed_error() {
        let mut cfg = WorldConfig::default();
        cfg.plant.params.m0 = -1.0;
        let Err(e) = FirmwareController::new(&cfg) else {
            panic!("a negative torso mass was accepted");
        };
        assert!(
            matches!(
                e,
                SimError::Firmware(RobotError::Model(ModelError::InvalidParameter(
                    ParamName::M0
                )))
            ),
            "{e:?}"
        );
        assert!(
            e.to_string()
                .starts_with("firmware: invalid model parameters"),
            "{e}"
        );
    }
}
