//! Scenarios: what happens to the robot during a run.

use serde::Serialize;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::devices::Window;
use crate::host::MotionPlan;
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
    /// Walk: stand, then (after the firmware's settle time, at [`WALK_START_S`]) a host
    /// tool on the bus sends `MotionCommand` walk at `--speed-mps` every 20 ms.
    Walk,
    /// Walk through the speed profile [`SPEED_PROFILE`] (0.5, 0.8, 1.2, 0.3 m/s), each
    /// speed held `--speed-hold-s` from [`WALK_START_S`] on.
    WalkSpeeds,
    /// Walk at `--speed-mps` and take `--push-count` torso pushes of `--push-ns`
    /// (sign seeded at random), the first at `--push-time`, then every
    /// `--push-every-s`, each delayed by a seeded random fraction of half that interval
    /// so that they land at random phases of the gait.
    WalkPush,
}

/// When the host tool switches from stand to walk (s): the firmware's settle time in
/// Stand ([`biped_firmware::Config::walk_settle_ticks`] periods of 1 ms) plus 0.5 s.
pub const WALK_START_S: f64 = biped_firmware::Config::DEFAULT.walk_settle_ticks as f64 * 1e-3 + 0.5;

/// The speeds of scenario `walk-speeds` (m/s), in order, each held `--speed-hold-s`.
pub const SPEED_PROFILE: [f32; 4] = [0.5, 0.8, 1.2, 0.3];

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
    /// Walking speed of scenarios `walk` and `walk-push` (m/s).
    pub speed_mps: f32,
    /// How long each speed of `walk-speeds` is held (s).
    pub speed_hold: f64,
    /// Interval between the pushes of `walk-push` (s).
    pub push_every: f64,
    /// Number of pushes of `walk-push`.
    pub push_count: u32,
    /// Steps after a speed change (or the start) left out of the speed-tracking error.
    pub settle_steps: u32,
    /// Walking scenarios: measure the stride map's dominant eigenvalue (re-simulates
    /// the run to its Poincare section once per state coordinate).
    pub stride_map: bool,
}

impl Default for ScenarioParams {
    fn default() -> Self {
        ScenarioParams {
            push_ns: 5.0,
            push_time: 2.0,
            fault_time: 2.0,
            burst_length: 0.010,
            burst_period: 0.5,
            speed_mps: 0.8,
            speed_hold: 8.0,
            push_every: 4.0,
            push_count: 5,
            settle_steps: 5,
            stride_map: true,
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
            Scenario::Walk => "walk",
            Scenario::WalkSpeeds => "walk-speeds",
            Scenario::WalkPush => "walk-push",
        }
    }

    /// Whether the scenario walks (a host tool commands it; gait metrics are measured).
    pub fn walks(self) -> bool {
        matches!(
            self,
            Scenario::Walk | Scenario::WalkSpeeds | Scenario::WalkPush
        )
    }

    /// The host tool's plan of a walking scenario: stand, then walk from
    /// [`WALK_START_S`] on.
    pub fn motion_plan(self, p: &ScenarioParams) -> Option<MotionPlan> {
        let start = ns_from_secs(WALK_START_S);
        match self {
            Scenario::Walk | Scenario::WalkPush => {
                Some(MotionPlan::stand_then_walk(start, &[(start, p.speed_mps)]))
            }
            Scenario::WalkSpeeds => {
                let speeds: Vec<(u64, f32)> = SPEED_PROFILE
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| (ns_from_secs(WALK_START_S + i as f64 * p.speed_hold), v))
                    .collect();
                Some(MotionPlan::stand_then_walk(start, &speeds))
            }
            _ => None,
        }
    }

    /// The pushes of `walk-push` for `seed`: times and signs drawn from the seed.
    pub fn walk_pushes(p: &ScenarioParams, seed: u64) -> Vec<Push> {
        let mut rng = StdRng::seed_from_u64(seed ^ 0x9C5_4A11);
        (0..p.push_count)
            .map(|i| {
                let jitter: f64 = rng.random::<f64>() * 0.5 * p.push_every;
                let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                Push {
                    time_ns: ns_from_secs(p.push_time + f64::from(i) * p.push_every + jitter),
                    impulse: [sign * p.push_ns.abs(), 0.0],
                }
            })
            .collect()
    }

    /// When the last scheduled event of the scenario can happen at the latest (s), for
    /// the check that the run lasts long enough.
    pub fn last_event(self, p: &ScenarioParams) -> Option<f64> {
        match self {
            Scenario::Walk => Some(WALK_START_S),
            Scenario::WalkSpeeds => {
                Some(WALK_START_S + (SPEED_PROFILE.len() - 1) as f64 * p.speed_hold)
            }
            Scenario::WalkPush => Some(
                p.push_time
                    + f64::from(p.push_count.saturating_sub(1)) * p.push_every
                    + 0.5 * p.push_every,
            ),
            _ => None,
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
            Scenario::Walk | Scenario::WalkSpeeds => cfg.host = self.motion_plan(p),
            Scenario::WalkPush => {
                cfg.host = self.motion_plan(p);
                cfg.pushes.extend(Self::walk_pushes(p, cfg.seed));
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
