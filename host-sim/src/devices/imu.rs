//! The mock torso IMU: `ImuSample` every period and housekeeping, with noise, bias,
//! dropouts and faults; [`imu_truth`] is what an ideal one would read.

use biped_firmware::protocol::{
    CanFrame, FaultCode, ImuFlags, ImuSample, Message, Node, NodeState, ProtocolError,
};
use biped_model::{idx, State, Vec2};
use serde::Serialize;

use super::housekeeping::Housekeeping;
use super::{RxErrors, Window};
use crate::noise::Gaussian;

/// Parameters of the mock IMU.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ImuConfig {
    /// White noise on the gyro (rad/s, 1 sigma per sample).
    pub gyro_noise: f64,
    /// Constant gyro bias (rad/s).
    pub gyro_bias: f64,
    /// White noise on each accelerometer axis (m/s^2, 1 sigma per sample).
    pub accel_noise: f64,
    /// Constant accelerometer bias on each axis (m/s^2), `[x, y]`.
    pub accel_bias: [f64; 2],
    /// Gravity (m/s^2), pointing down.
    pub gravity: f64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        ImuConfig {
            gyro_noise: 0.005,
            gyro_bias: 0.01,
            accel_noise: 0.05,
            accel_bias: [0.05, -0.03],
            gravity: 9.81,
        }
    }
}

/// Injected IMU faults.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ImuFaults {
    /// No samples sent during these windows.
    pub dropout: Vec<Window>,
    /// `gyro_fault` and `accel_fault` set (and the readings frozen) during these windows.
    pub fault: Vec<Window>,
}

/// Counters of the IMU.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ImuStats {
    /// Samples sent.
    pub samples_sent: u64,
    /// Samples not sent because of dropout injection.
    pub dropped: u64,
    /// Samples sent with the `saturated` flag.
    pub saturated: u64,
    /// Frames refused.
    pub rx_errors: RxErrors,
}

/// What the IMU would measure exactly: specific force and rate in the torso frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ImuTruth {
    /// `-alpha'` (rad/s, counter-clockwise).
    pub gyro_z: f64,
    /// Specific force along the torso's x (forward) axis (m/s^2).
    pub accel_x: f64,
    /// Specific force along the torso's y (up) axis (m/s^2).
    pub accel_y: f64,
}

/// The exact IMU reading for a state and the torso acceleration (world frame): the
/// specific force `f = a - g_vec`, `g_vec = (0, -g)`, in the torso frame with x along
/// `(cos alpha, -sin alpha)` and y along `(sin alpha, cos alpha)`.
pub fn imu_truth(state: &State, torso_accel: Vec2, gravity: f64) -> ImuTruth {
    let alpha = f64::from(state.q[idx::ALPHA]);
    let (s, c) = alpha.sin_cos();
    let fx = f64::from(torso_accel.x);
    let fy = f64::from(torso_accel.y) + gravity;
    ImuTruth {
        gyro_z: -f64::from(state.qd[idx::ALPHA]),
        accel_x: fx * c - fy * s,
        accel_y: fx * s + fy * c,
    }
}

/// The torso IMU: `ImuSample` every period, housekeeping at 10 Hz.
#[derive(Debug, Clone)]
pub struct MockImu {
    cfg: ImuConfig,
    faults: ImuFaults,
    noise: Gaussian,
    seq: u8,
    frozen: Option<ImuTruth>,
    plant_held: bool,
    housekeeping: Housekeeping,
    stats: ImuStats,
}

impl MockImu {
    /// An IMU whose noise comes from `seed`.
    pub fn new(cfg: ImuConfig, faults: ImuFaults, seed: u64) -> Self {
        MockImu {
            cfg,
            faults,
            noise: Gaussian::new(seed),
            seq: 0,
            frozen: None,
            plant_held: false,
            housekeeping: Housekeeping::new(Node::Imu),
            stats: ImuStats::default(),
        }
    }

    /// Counters.
    pub fn stats(&self) -> &ImuStats {
        &self.stats
    }

    /// The configuration.
    pub fn config(&self) -> &ImuConfig {
        &self.cfg
    }

    /// Whether the plant it measures is held after an error (it could not be integrated
    /// over the last period). While it is, the IMU reports a fault as it does in a fault
    /// window: readings frozen, `gyro_fault` and `accel_fault` set, and its `Status` says
    /// `Fault` / `SensorFault` (sent at once on the change). That is how a simulator
    /// error shows on the bus without a message of its own.
    pub fn set_plant_held(&mut self, held: bool) {
        self.plant_held = held;
    }

    /// A frame from the bus: the IMU acts on none, it counts what the protocol refuses.
    pub fn receive(&mut self, frame: &CanFrame) {
        self.receive_parsed(frame, &Message::parse(frame));
    }

    /// [`receive`](Self::receive) with the frame already decoded by `Message::parse`.
    pub fn receive_parsed(&mut self, frame: &CanFrame, parsed: &Result<Message, ProtocolError>) {
        if frame.is_error() {
            return;
        }
        if let Err(e) = parsed {
            self.stats.rx_errors.count(*e);
        }
    }

    /// Samples at `t_ns` (start of period `tick`) and appends the frames it sends.
    pub fn sample(
        &mut self,
        state: &State,
        torso_accel: Vec2,
        t_ns: u64,
        tick: u64,
        out: &mut Vec<CanFrame>,
    ) {
        let truth = imu_truth(state, torso_accel, self.cfg.gravity);
        let fault = self.plant_held || self.faults.fault.iter().any(|w| w.contains(t_ns));
        let reading = if fault {
            *self.frozen.get_or_insert(truth)
        } else {
            self.frozen = None;
            ImuTruth {
                gyro_z: truth.gyro_z + self.cfg.gyro_bias + self.noise.sample(self.cfg.gyro_noise),
                accel_x: truth.accel_x
                    + self.cfg.accel_bias[0]
                    + self.noise.sample(self.cfg.accel_noise),
                accel_y: truth.accel_y
                    + self.cfg.accel_bias[1]
                    + self.noise.sample(self.cfg.accel_noise),
            }
        };
        if self.faults.dropout.iter().any(|w| w.contains(t_ns)) {
            self.stats.dropped += 1;
        } else {
            let flags = ImuFlags {
                gyro_fault: fault,
                accel_fault: fault,
                saturated: false,
            };
            if let Ok(sample) = ImuSample::new(
                reading.gyro_z as f32,
                reading.accel_x as f32,
                reading.accel_y as f32,
                self.seq,
                flags,
            ) {
                let frame = Message::ImuSample(sample).to_frame();
                if let Ok(Message::ImuSample(s)) = Message::parse(&frame) {
                    if s.flags().saturated {
                        self.stats.saturated += 1;
                    }
                }
                out.push(frame);
                self.seq = (self.seq + 1) & 0x0F;
                self.stats.samples_sent += 1;
            }
            let (state, code) = if fault {
                (NodeState::Fault, FaultCode::SensorFault)
            } else {
                (NodeState::Operational, FaultCode::None)
            };
            self.housekeeping.emit(
                Node::Imu,
                tick,
                state,
                code,
                self.stats.rx_errors.total(),
                self.stats.saturated,
                out,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn imu_sees_gravity_in_the_torso_frame() {
        let mut st = State::default();
        let t = imu_truth(&st, Vec2::ZERO, 9.81);
        assert!((t.accel_y - 9.81).abs() < 1e-9 && t.accel_x.abs() < 1e-9);
        // Tilted forward (clockwise) by 0.3 rad: gravity shows as -g sin on x.
        st.q[idx::ALPHA] = 0.3;
        st.qd[idx::ALPHA] = 0.5;
        let t = imu_truth(&st, Vec2::ZERO, 9.81);
        assert!((t.accel_x + 9.81 * 0.3f64.sin()).abs() < 1e-5);
        assert!((t.accel_y - 9.81 * 0.3f64.cos()).abs() < 1e-5);
        assert!((t.gyro_z + 0.5).abs() < 1e-9);
        // Free fall: no specific force.
        let t = imu_truth(&st, Vec2::new(0.0, -9.81), 9.81);
        assert!(t.accel_x.abs() < 1e-5 && t.accel_y.abs() < 1e-5);
        let mut imu = MockImu::new(ImuConfig::default(), ImuFaults::default(), 1);
        let mut out = Vec::new();
        imu.sample(&State::default(), Vec2::ZERO, 0, 0, &mut out);
        let s = out
            .iter()
            .find_map(|f| match Message::parse(f) {
                Ok(Message::ImuSample(s)) => Some(s),
                _ => None,
            })
            .unwrap();
        assert!((s.accel_y_m_s2() - 9.81).abs() < 0.2);
    }
}
