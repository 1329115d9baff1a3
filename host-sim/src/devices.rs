//! Mock devices on the bus, speaking the firmware's CAN protocol: four joint servos and
//! the torso IMU. Every frame they send or accept is encoded and decoded by
//! `biped_firmware::protocol`.

use std::collections::VecDeque;
use std::f64::consts::TAU;

use biped_firmware::protocol::{
    CanFrame, FaultCode, Heartbeat, ImuFlags, ImuSample, Joint, JointFeedback, JointFlags, Message,
    Node, NodeState, ProtocolError, SeqEvent, SeqTracker, SeqWidth, Status, TorqueCommand,
    HOUSEKEEPING_PERIOD_MS,
};
use biped_model::{idx, State, Vec2};
use serde::Serialize;

use crate::noise::Gaussian;
use crate::time::{ns_from_secs, secs_from_ns};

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

/// Housekeeping (`Status` and `Heartbeat`) schedule of a node: every
/// [`HOUSEKEEPING_PERIOD_MS`], at a phase of its own so that nodes do not all send in the
/// same millisecond.
#[derive(Debug, Clone, Copy)]
struct Housekeeping {
    phase_ms: u64,
    status_seq: u8,
    heartbeat_counter: u8,
    last_state: Option<(NodeState, FaultCode)>,
}

/// Milliseconds between the housekeeping phases of consecutive node ids: prime to the
/// 100 ms housekeeping period, so that the nodes' `Status` and `Heartbeat` frames fall in
/// different milliseconds (node 1 at 17 ms, node 2 at 34 ms, ...).
const HOUSEKEEPING_PHASE_STEP_MS: u64 = 17;

impl Housekeeping {
    fn new(node: Node) -> Self {
        Housekeeping {
            phase_ms: (u64::from(node.id()) * HOUSEKEEPING_PHASE_STEP_MS)
                % u64::from(HOUSEKEEPING_PERIOD_MS),
            status_seq: 0,
            heartbeat_counter: 0,
            last_state: None,
        }
    }

    /// Appends this period's `Status` (periodic or on a change) and `Heartbeat` frames.
    #[allow(clippy::too_many_arguments)]
    fn emit(
        &mut self,
        node: Node,
        tick: u64,
        state: NodeState,
        fault: FaultCode,
        error_count: u64,
        detail: u64,
        out: &mut Vec<CanFrame>,
    ) {
        let due = tick % u64::from(HOUSEKEEPING_PERIOD_MS) == self.phase_ms;
        let changed = self.last_state != Some((state, fault));
        if due || changed {
            self.last_state = Some((state, fault));
            let status = Status {
                state,
                fault,
                error_count: error_count.min(u64::from(u16::MAX)) as u16,
                detail: detail.min(u64::from(u16::MAX)) as u16,
                temperature_c: Some(35),
                seq: self.status_seq,
            };
            self.status_seq = self.status_seq.wrapping_add(1);
            out.push(Message::Status { node, status }.to_frame());
        }
        if due {
            let heartbeat = Heartbeat {
                state,
                counter: self.heartbeat_counter,
            };
            self.heartbeat_counter = self.heartbeat_counter.wrapping_add(1);
            out.push(Message::Heartbeat { node, heartbeat }.to_frame());
        }
    }
}

/// Parameters of a mock servo.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ServoConfig {
    /// Time constant of the first-order lag from commanded to applied moment (s).
    pub time_constant: f64,
    /// The servo's own torque limit (N m): commands beyond it are clipped and flagged.
    pub torque_limit: f32,
    /// The servo's control cycle (ns); it samples and applies commands on this grid.
    pub period_ns: u64,
    /// Cycles from the one in which a command frame arrives to the one that applies it:
    /// 1 = one frame of latency (received during `[t_k, t_k+1)`, applied from `t_k+1`).
    pub latency_cycles: u32,
    /// No valid command for longer than this makes the servo go limp with
    /// `cmd_timeout` (ns).
    pub timeout_ns: u64,
    /// Encoder resolution (bits per turn).
    pub encoder_bits: u32,
    /// Time constant of the low-pass on the differenced encoder velocity (s).
    pub velocity_filter: f64,
}

impl Default for ServoConfig {
    fn default() -> Self {
        ServoConfig {
            time_constant: 1e-3,
            torque_limit: 100.0,
            period_ns: crate::time::NS_PER_MS,
            latency_cycles: 1,
            timeout_ns: 10 * crate::time::NS_PER_MS,
            encoder_bits: 14,
            velocity_filter: 2e-3,
        }
    }
}

/// Injected servo faults.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ServoFaults {
    /// The servo sends nothing (feedback, status, heartbeat) during these windows; it
    /// still listens and drives.
    pub silent: Vec<Window>,
    /// The servo reports a hardware fault and goes limp during these windows.
    pub fault: Vec<Window>,
}

/// What a servo is doing with its output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Drive {
    /// Never commanded since boot.
    Boot,
    /// Applying torque.
    Enabled,
    /// Commanded `enable` 0.
    Disabled,
    /// A command frame it could not parse: limp until the next valid one.
    Refused,
}

/// Counters of one servo.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ServoStats {
    /// Valid torque commands received.
    pub commands: u64,
    /// Commands missed according to their sequence counter.
    pub seq_lost: u64,
    /// Frames refused.
    pub rx_errors: RxErrors,
    /// Periods spent limp because commands timed out.
    pub timeout_periods: u64,
    /// Periods in which the command was clipped to the torque limit.
    pub limited_periods: u64,
    /// Feedback frames sent.
    pub feedback_sent: u64,
}

/// A joint servo: `TorqueCommand` in, `JointFeedback` (and housekeeping) out.
#[derive(Debug, Clone)]
pub struct MockServo {
    joint: Joint,
    cfg: ServoConfig,
    faults: ServoFaults,
    /// Commands waiting to take effect: (time at which they apply (ns), command).
    pending: VecDeque<(u64, Result<TorqueCommand, ProtocolError>)>,
    drive: Drive,
    target: f32,
    limited: bool,
    applied: f32,
    /// When the last valid command took effect (ns), if one ever did.
    last_valid_ns: Option<u64>,
    seq_tracker: SeqTracker,
    seq: u8,
    prev_counts: Option<i64>,
    velocity: f64,
    housekeeping: Housekeeping,
    stats: ServoStats,
    /// `(h, exp(-h / tau), mean factor)` of the last sub-step length.
    lag: (f64, f64, f64),
}

impl MockServo {
    /// The servo of `joint`.
    pub fn new(joint: Joint, cfg: ServoConfig, faults: ServoFaults) -> Self {
        MockServo {
            joint,
            cfg,
            faults,
            pending: VecDeque::new(),
            drive: Drive::Boot,
            target: 0.0,
            limited: false,
            applied: 0.0,
            last_valid_ns: None,
            seq_tracker: SeqTracker::new(SeqWidth::Bits4),
            seq: 0,
            prev_counts: None,
            velocity: 0.0,
            housekeeping: Housekeeping::new(joint.node()),
            stats: ServoStats::default(),
            lag: (f64::NAN, 0.0, 0.0),
        }
    }

    /// Its joint.
    pub fn joint(&self) -> Joint {
        self.joint
    }

    /// Counters.
    pub fn stats(&self) -> &ServoStats {
        &self.stats
    }

    /// The moment it applies now (N m).
    pub fn applied(&self) -> f32 {
        self.applied
    }

    /// Forgets the encoder history, after the robot was put back in its initial pose
    /// ([`crate::world::World::reset`]): the jump of the joint is not a velocity.
    pub fn reset_measurement(&mut self) {
        self.prev_counts = None;
        self.velocity = 0.0;
    }

    fn faulted(&self, t_ns: u64) -> bool {
        self.faults.fault.iter().any(|w| w.contains(t_ns))
    }

    fn silent(&self, t_ns: u64) -> bool {
        self.faults.silent.iter().any(|w| w.contains(t_ns))
    }

    fn timed_out(&self, t_ns: u64) -> bool {
        // A servo that was only ever refused commands (or disabled) has no valid one:
        // it times out as soon as it leaves `Boot`.
        self.drive != Drive::Boot
            && self
                .last_valid_ns
                .is_none_or(|last| t_ns.saturating_sub(last) > self.cfg.timeout_ns)
    }

    /// A frame from the bus, whose transmission ended at `t_ns`. Only `TorqueCommand`
    /// (0x100) concerns a servo; frames with other protocol identifiers are ignored,
    /// frames the protocol refuses are counted.
    pub fn receive(&mut self, frame: &CanFrame, t_ns: u64) {
        self.receive_parsed(frame, &Message::parse(frame), t_ns);
    }

    /// [`receive`](Self::receive) with the frame already decoded by `Message::parse`.
    pub fn receive_parsed(
        &mut self,
        frame: &CanFrame,
        parsed: &Result<Message, ProtocolError>,
        t_ns: u64,
    ) {
        if frame.is_error() {
            return;
        }
        if frame.standard_id() != Some(TorqueCommand::ID) {
            if let Err(e) = parsed {
                self.stats.rx_errors.count(*e);
            }
            return;
        }
        let parsed = match parsed {
            Ok(Message::TorqueCommand(c)) => Ok(*c),
            Ok(_) => return,
            Err(e) => {
                self.stats.rx_errors.count(*e);
                Err(*e)
            }
        };
        // The cycle the frame arrived in, and the one `latency_cycles` later that applies
        // it. A zero period (invalid) applies at once rather than dividing by zero.
        let period = self.cfg.period_ns.max(1);
        let cycle = t_ns / period;
        let at = cycle
            .saturating_add(u64::from(self.cfg.latency_cycles))
            .saturating_mul(period);
        self.pending.push_back((at, parsed));
    }

    /// Applies every received command whose time has come, at `t_ns`.
    fn update_commands(&mut self, t_ns: u64) {
        while let Some(&(at, cmd)) = self.pending.front() {
            if at > t_ns {
                break;
            }
            self.pending.pop_front();
            match cmd {
                Ok(c) => {
                    self.stats.commands += 1;
                    if let SeqEvent::Gap { lost } = self.seq_tracker.observe(c.seq()) {
                        self.stats.seq_lost += u64::from(lost);
                    }
                    self.last_valid_ns = Some(at);
                    if c.enable() {
                        let raw = c.torque_nm(self.joint);
                        let lim = self.cfg.torque_limit;
                        self.limited = raw.abs() > lim;
                        self.target = raw.clamp(-lim, lim);
                        self.drive = Drive::Enabled;
                    } else {
                        self.target = 0.0;
                        self.limited = false;
                        self.drive = Drive::Disabled;
                    }
                }
                Err(_) => {
                    self.target = 0.0;
                    self.limited = false;
                    self.drive = Drive::Refused;
                }
            }
        }
    }

    fn driving(&self, t_ns: u64) -> bool {
        self.drive == Drive::Enabled && !self.timed_out(t_ns) && !self.faulted(t_ns)
    }

    /// Advances the output over `[t_ns, t_ns + h)`, `h` in seconds: takes in due
    /// commands, then the first-order lag. Returns the mean applied moment over the
    /// interval (exact for the held target), which is what the plant integrates with.
    pub fn advance(&mut self, t_ns: u64, h: f64) -> f32 {
        self.update_commands(t_ns);
        let target = if self.driving(t_ns) {
            f64::from(self.target)
        } else {
            0.0
        };
        let tau = self.cfg.time_constant;
        let a0 = f64::from(self.applied);
        let (end, mean) = if tau <= 0.0 {
            (target, target)
        } else {
            if self.lag.0 != h {
                let decay = (-h / tau).exp();
                self.lag = (h, decay, (tau / h) * (1.0 - decay));
            }
            let (_, decay, avg) = self.lag;
            (target + (a0 - target) * decay, target + (a0 - target) * avg)
        };
        self.applied = end as f32;
        mean as f32
    }

    /// Samples the joint at `t_ns` (the start of period `tick`, one servo cycle long)
    /// and appends the frames it sends: `JointFeedback` every period, housekeeping at
    /// 10 Hz.
    pub fn sample(&mut self, state: &State, t_ns: u64, tick: u64, out: &mut Vec<CanFrame>) {
        let period = secs_from_ns(self.cfg.period_ns);
        self.update_commands(t_ns);
        let coord = match self.joint {
            Joint::HipLeft => idx::BETA_L,
            Joint::HipRight => idx::BETA_R,
            Joint::KneeLeft => idx::GAMMA_L,
            Joint::KneeRight => idx::GAMMA_R,
        };
        let lsb = TAU / f64::from(1u32 << self.cfg.encoder_bits.min(30));
        let counts = (f64::from(state.q[coord]) / lsb).round() as i64;
        let angle = counts as f64 * lsb;
        if let Some(prev) = self.prev_counts {
            let raw = (counts - prev) as f64 * lsb / period;
            let k = if self.cfg.velocity_filter > 0.0 {
                1.0 - (-period / self.cfg.velocity_filter).exp()
            } else {
                1.0
            };
            self.velocity += k * (raw - self.velocity);
        }
        self.prev_counts = Some(counts);

        let fault = self.faulted(t_ns);
        let timed_out = self.timed_out(t_ns);
        if timed_out {
            self.stats.timeout_periods += 1;
        }
        let driving = self.driving(t_ns);
        if driving && self.limited {
            self.stats.limited_periods += 1;
        }
        let flags = JointFlags {
            fault,
            cmd_timeout: timed_out,
            torque_limited: driving && self.limited,
            disabled: !driving,
        };
        if self.silent(t_ns) {
            return;
        }
        if let Ok(feedback) =
            JointFeedback::new(angle as f32, self.velocity as f32, self.seq, flags)
        {
            out.push(
                Message::JointFeedback {
                    joint: self.joint,
                    feedback,
                }
                .to_frame(),
            );
            self.seq = (self.seq + 1) & 0x0F;
            self.stats.feedback_sent += 1;
        }
        let (state, code) = if fault {
            (NodeState::Fault, FaultCode::EncoderError)
        } else if timed_out {
            (NodeState::Safe, FaultCode::CommandTimeout)
        } else if driving && self.limited {
            (NodeState::Degraded, FaultCode::None)
        } else if driving {
            (NodeState::Operational, FaultCode::None)
        } else {
            (NodeState::Safe, FaultCode::None)
        };
        let errors = self.stats.rx_errors.total() + self.stats.seq_lost;
        self.housekeeping.emit(
            self.joint.node(),
            tick,
            state,
            code,
            errors,
            self.stats.seq_lost,
            out,
        );
    }
}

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
    use crate::time::{NS_PER_MS as MS, NS_PER_US as US};

    fn cmd(t: [f32; 4], seq: u8, enable: bool) -> CanFrame {
        Message::TorqueCommand(TorqueCommand::new(t, seq, enable).unwrap()).to_frame()
    }

    fn feedback(out: &[CanFrame]) -> JointFeedback {
        out.iter()
            .find_map(|f| match Message::parse(f) {
                Ok(Message::JointFeedback { feedback, .. }) => Some(feedback),
                _ => None,
            })
            .unwrap()
    }

    #[test]
    fn servo_lag_latency_limit_and_timeout() {
        // A servo limit below the wire's ±81.88 N m, so that a command can exceed it.
        let cfg = ServoConfig {
            torque_limit: 60.0,
            ..ServoConfig::default()
        };
        let mut s = MockServo::new(Joint::KneeLeft, cfg, Default::default());
        let st = State::default();
        let mut out = Vec::new();
        s.sample(&st, 0, 0, &mut out);
        let fb = feedback(&out);
        assert!(fb.flags().disabled && !fb.flags().cmd_timeout);
        // Command arrives at 0.7 ms, applies from the next cycle, 1 ms.
        s.receive(&cmd([0.0, 0.0, 75.0, 0.0], 0, true), 700 * US);
        assert_eq!(s.advance(750 * US, 0.25e-3), 0.0);
        let m = s.advance(MS, 0.25e-3);
        assert!(m > 0.0 && m < 60.0 * 0.25, "{m}");
        for k in 0..40 {
            s.advance(1_250 * US + k * 250 * US, 0.25e-3);
        }
        assert!(
            (s.applied() - 60.0).abs() < 0.1,
            "limited to 60: {}",
            s.applied()
        );
        out.clear();
        s.sample(&st, 5 * MS, 5, &mut out);
        assert!(feedback(&out).flags().torque_limited);
        // No command for more than 10 ms: limp and flagged.
        out.clear();
        s.sample(&st, 12 * MS, 12, &mut out);
        let f = feedback(&out).flags();
        assert!(f.cmd_timeout && f.disabled, "{f:?}");
        let before = s.applied();
        let m = s.advance(12 * MS, 0.25e-3);
        assert!(
            m < before && s.applied() < m,
            "decaying to zero: {before} {m}"
        );
        // A malformed command (reserved bits) makes it limp as well, and is counted.
        let mut bad = [0u8; 7];
        bad.copy_from_slice(cmd([1.0; 4], 1, true).data());
        bad[6] |= 0x80;
        s.receive(&CanFrame::standard(0x100, &bad).unwrap(), 13 * MS);
        s.receive(&CanFrame::standard(0x100, &bad[..3]).unwrap(), 13 * MS);
        s.receive(&CanFrame::standard(0x555, &bad[..3]).unwrap(), 13 * MS);
        let e = s.stats().rx_errors;
        assert_eq!((e.bad_payload, e.wrong_length, e.unknown_id), (1, 1, 1));
    }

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
