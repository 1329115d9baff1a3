//! Scenarios: what happens to the robot during a run.

use serde::Serialize;

use crate::devices::Window;
use crate::time::ns_from_secs;
use crate::world::{BusBursts, BusFault, Push, WorldConfig};

/// A named scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// Stand still.
    Stand,
    /// Stand, and take a forward push at the torso.
    Push,
    /// Sensor trouble: a 2 ms IMU dropout (to be ridden through), a second of 2 % frame
    /// loss on the bus (to be ridden through), then a 100 ms IMU dropout (to be
    /// detected). Undetected corruption (`--bus-corruption`) is left out: real CAN's CRC
    /// turns a corrupted frame into a lost one.
    SensorFault,
    /// Servo trouble: a 2 ms silence of the right hip servo (to be ridden through), then
    /// the right knee servo faults and goes limp (to be detected). The firmware should
    /// then sit down softly: the summary prints every body point's peak impact speed.
    ServoFault,
    /// Stand through bursts of total frame loss on the bus (EMI): every frame lost for
    /// `--burst-length-ms` every `--burst-period-ms`, from `--fault-time` on. (Uniform
    /// random loss is `--bus-loss`, with any scenario.)
    BusBurst,
}

/// Scenario parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScenarioParams {
    /// Push impulse magnitude (N s), forward.
    pub push_ns: f32,
    /// Push time (s).
    pub push_time: f64,
    /// When the faults of the fault scenarios start (s).
    pub fault_time: f64,
    /// Length of each burst of scenario `bus-burst` (s).
    pub burst_length: f64,
    /// Period of the bursts of scenario `bus-burst` (s).
    pub burst_period: f64,
}

impl Default for ScenarioParams {
    fn default() -> Self {
        ScenarioParams {
            push_ns: 5.0,
            push_time: 2.0,
            fault_time: 2.0,
            burst_length: 0.010,
            burst_period: 0.5,
        }
    }
}

impl Scenario {
    /// The scenario's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Stand => "stand",
            Scenario::Push => "push",
            Scenario::SensorFault => "sensor-fault",
            Scenario::ServoFault => "servo-fault",
            Scenario::BusBurst => "bus-burst",
        }
    }

    /// Adds the scenario's events to a world configuration.
    pub fn apply(self, p: &ScenarioParams, cfg: &mut WorldConfig) {
        let t = p.fault_time;
        match self {
            Scenario::Stand => {}
            Scenario::Push => cfg.pushes.push(Push {
                time_ns: ns_from_secs(p.push_time),
                impulse: [p.push_ns, 0.0],
            }),
            Scenario::SensorFault => {
                cfg.faults.imu.dropout.push(Window::from_secs(t, t + 0.002));
                cfg.faults.bus.push(BusFault {
                    window: Window::from_secs(t + 1.0, t + 2.0),
                    loss: 0.02,
                    corruption: 0.0,
                });
                cfg.faults
                    .imu
                    .dropout
                    .push(Window::from_secs(t + 4.0, t + 4.1));
            }
            Scenario::ServoFault => {
                cfg.faults.servos[1]
                    .silent
                    .push(Window::from_secs(t, t + 0.002));
                cfg.faults.servos[3]
                    .fault
                    .push(Window::from_secs(t + 2.0, f64::INFINITY));
            }
            Scenario::BusBurst => {
                cfg.faults.bus_bursts = Some(BusBursts {
                    from_ns: ns_from_secs(t),
                    length_ns: ns_from_secs(p.burst_length),
                    period_ns: ns_from_secs(p.burst_period),
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use biped_model::{State, Vec2};

    use super::*;
    use crate::devices::{ImuConfig, MockImu};
    use crate::time::NS_PER_MS as MS;

    /// A fault window given in seconds holds exactly the periods inside it: the
    /// `sensor-fault` scenario's 2 ms IMU dropout at `--fault-time 8.3` drops the samples
    /// of 8.300 and 8.301 s, not the one of 8.302 s too (in floating seconds,
    /// `8.3 + 0.002` is above `8302 * 1e-3`, and that sample fell inside).
    #[test]
    fn a_fault_window_holds_exactly_its_periods() {
        let params = ScenarioParams {
            fault_time: 8.3,
            ..Default::default()
        };
        let mut cfg = WorldConfig::default();
        Scenario::SensorFault.apply(&params, &mut cfg);
        let mut imu = MockImu::new(ImuConfig::default(), cfg.faults.imu.clone(), 1);
        let mut out = Vec::new();
        let mut dropped = Vec::new();
        for tick in 8_290..8_320u64 {
            let before = imu.stats().dropped;
            imu.sample(&State::default(), Vec2::ZERO, tick * MS, tick, &mut out);
            if imu.stats().dropped > before {
                dropped.push(tick);
            }
        }
        assert_eq!(dropped, [8_300, 8_301]);
    }
}
