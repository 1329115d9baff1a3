//! Seeded random campaigns against the firmware's input paths, each input run under
//! `catch_unwind` and counted:
//!
//! - protocol: random 16-byte SocketCAN frames (random identifier, length and flag bits)
//!   into `CanFrame::from_bytes`, `Message::parse`/`parse_frame`/`parse_payload`, every
//!   payload accessor's `parse`, and batches of frames and bus errors into `CanLink::poll`;
//! - robot: `Robot::tick` through a hostile HAL (NaN, infinities, huge values, stale,
//!   future and backward timestamps, clock steps back between and inside ticks, a stopped
//!   clock, failed reads, fault flags, foreign torque commands), and through `CanHal` on a
//!   bus that mixes the sensors' frames with error, remote, extended and malformed frames.
//!
//! Asserted: no panics; no non-finite or above-limit torque and no non-zero disabled
//! torque in any command; no enabled command from a tick that saw bad input (the HAL
//! knows what it injected and judges it by the README's rules). The counts are printed
//! (`--nocapture`). The quick runs are part of `cargo test`; the long ones are ignored:
//!
//!     cargo test -p biped-firmware --test campaign -- --ignored --nocapture

use std::collections::VecDeque;
use std::panic::{catch_unwind, AssertUnwindSafe};

use biped_firmware::can_hal::CanHal;
use biped_firmware::protocol::frame::{CAN_EFF_FLAG, CAN_ERR_FLAG, CAN_RTR_FLAG};
use biped_firmware::protocol::{
    self, CanFrame, CanLink, HeartbeatPacket, ImuFlags, ImuSamplePacket, JointFeedbackPacket,
    JointFlags, Message, StatusPacket, TorqueCommandPacket, MESSAGES,
};
use biped_firmware::{
    ActuatorError, Actuators, Clock, Config, ImuReading, Joint, JointCommand, JointReading, Mode,
    Robot, SafeAction, SensorError, Sensors,
};
use biped_model::{Params, Vec2};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const POSE: [f32; 4] = [0.540, 0.283, 0.625, 0.748];
const PERIOD: u64 = 1000;

/// What a campaign counted.
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    inputs: u64,
    panics: u64,
    /// Bad data that got through: a non-data frame decoded, an enabled command from a
    /// tick with bad input, a non-finite or over-limit torque.
    escapes: u64,
    /// Inputs that were bad (refused frames; ticks with bad input).
    bad: u64,
    /// Accepted inputs (decoded frames; enabled commands).
    accepted: u64,
}

fn report(name: &str, c: &Counts) {
    println!(
        "{name}: {} inputs, {} panics, {} escapes ({} bad inputs, {} accepted)",
        c.inputs, c.panics, c.escapes, c.bad, c.accepted
    );
}

fn assert_clean(name: &str, c: &Counts) {
    report(name, c);
    assert_eq!(c.panics, 0, "{name}: panics");
    assert_eq!(c.escapes, 0, "{name}: escapes");
    assert!(
        c.bad > 0 && c.accepted > 0,
        "{name}: the campaign must exercise both paths"
    );
}

// ---------------------------------------------------------------------------------------
// Protocol decoders.

/// A random SocketCAN `struct can_frame`: identifiers biased to the protocol's, lengths
/// 0..=15 (above 8 is invalid), random flag bits, payloads often a valid message's.
fn random_frame_bytes(rng: &mut impl Rng) -> [u8; 16] {
    let mut bytes = [0u8; 16];
    rng.fill(&mut bytes[..]);
    let id: u32 = match rng.random_range(0..10) {
        0..=5 => u32::from(MESSAGES[rng.random_range(0..MESSAGES.len())].id),
        6 | 7 => rng.random_range(0..0x800),
        _ => rng.random(),
    };
    let mut flags = 0;
    for flag in [CAN_ERR_FLAG, CAN_RTR_FLAG, CAN_EFF_FLAG] {
        if rng.random_bool(0.15) {
            flags |= flag;
        }
    }
    let can_id = if rng.random_bool(0.9) {
        (id & 0x1FFF_FFFF) | flags
    } else {
        id
    };
    bytes[..4].copy_from_slice(&can_id.to_ne_bytes());
    bytes[4] = if rng.random_bool(0.9) {
        rng.random_range(0..=8)
    } else {
        rng.random_range(0..=15)
    };
    if rng.random_bool(0.3) {
        if let Some(spec) = MESSAGES.iter().find(|m| u32::from(m.id) == id & 0x7FF) {
            bytes[4] = spec.dlc;
            // Clear the reserved bits often enough that many payloads decode.
            for b in &mut bytes[8..] {
                *b &= rng.random::<u8>() | 0x0F;
            }
        }
    }
    bytes
}

fn is_data_frame(f: &CanFrame) -> bool {
    !(f.is_error() || f.is_remote() || f.is_extended())
}

/// One frame through every decoder; returns (refused, decoded, escaped).
fn decode_everything(bytes: &[u8; 16], id: u16, len: usize) -> (bool, bool, bool) {
    let mut escaped = false;
    let mut decoded = false;
    let payload = &bytes[8..8 + len.min(8)];
    // Every accessor on an arbitrary buffer, and the payload decoder on any id.
    let _ = ImuSamplePacket::new_checked(payload).map(|p| protocol::ImuSample::parse(&p));
    let _ = JointFeedbackPacket::new_checked(payload).map(|p| protocol::JointFeedback::parse(&p));
    let _ = TorqueCommandPacket::new_checked(payload).map(|p| protocol::TorqueCommand::parse(&p));
    let _ = StatusPacket::new_checked(payload).map(|p| protocol::Status::parse(&p));
    let _ = HeartbeatPacket::new_checked(payload).map(|p| protocol::Heartbeat::parse(&p));
    let _ = Message::parse_payload(id, &bytes[..len]);
    match CanFrame::from_bytes(bytes) {
        Err(_) => return (true, false, false),
        Ok(frame) => {
            let parsed = Message::parse(&frame);
            if let Ok(m) = parsed {
                decoded = true;
                escaped |= !is_data_frame(&frame);
                // Decoded, encoded and decoded again: the same message.
                escaped |= Message::parse(&m.to_frame()) != Ok(m);
            }
            let _ = Message::parse_frame(&frame);
            let _ = CanFrame::from_bytes(&frame.to_bytes());
        }
    }
    (!decoded, decoded, escaped)
}

/// A bus that hands out scripted frames and errors.
#[derive(Default)]
struct ScriptBus {
    rx: VecDeque<Result<CanFrame, embedded_can::ErrorKind>>,
    tx: usize,
}

#[derive(Debug)]
struct BusError(embedded_can::ErrorKind);
impl embedded_can::Error for BusError {
    fn kind(&self) -> embedded_can::ErrorKind {
        self.0
    }
}

impl embedded_can::nb::Can for ScriptBus {
    type Frame = CanFrame;
    type Error = BusError;
    fn transmit(&mut self, _: &CanFrame) -> nb::Result<Option<CanFrame>, BusError> {
        self.tx += 1;
        if self.tx % 7 == 0 {
            Err(nb::Error::WouldBlock)
        } else {
            Ok(None)
        }
    }
    fn receive(&mut self) -> nb::Result<CanFrame, BusError> {
        match self.rx.pop_front() {
            None => Err(nb::Error::WouldBlock),
            Some(Ok(f)) => Ok(f),
            Some(Err(k)) => Err(nb::Error::Other(BusError(k))),
        }
    }
}

fn protocol_campaign(seed: u64, frames: u64, polls: u64) -> Counts {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut c = Counts::default();
    for _ in 0..frames {
        let bytes = random_frame_bytes(&mut rng);
        let id = rng.random::<u16>();
        let len = rng.random_range(0..=16);
        c.inputs += 1;
        match catch_unwind(|| decode_everything(&bytes, id, len)) {
            Err(_) => c.panics += 1,
            Ok((refused, decoded, escaped)) => {
                c.bad += u64::from(refused);
                c.accepted += u64::from(decoded);
                c.escapes += u64::from(escaped);
            }
        }
    }
    // Batches into the link: only non-data frames must leave nothing behind.
    let mut link: CanLink<ScriptBus, 4> = CanLink::new(ScriptBus::default());
    for _ in 0..polls {
        let only_non_data = rng.random_bool(0.5);
        let mut expected_non_data = 0u32;
        let n = rng.random_range(0..100);
        for _ in 0..n {
            if rng.random_bool(0.05) {
                link.bus_mut()
                    .rx
                    .push_back(Err(embedded_can::ErrorKind::Overrun));
                continue;
            }
            let Ok(frame) = CanFrame::from_bytes(&random_frame_bytes(&mut rng)) else {
                continue;
            };
            if only_non_data && is_data_frame(&frame) {
                continue;
            }
            expected_non_data += u32::from(!is_data_frame(&frame));
            link.bus_mut().rx.push_back(Ok(frame));
        }
        let now = match rng.random_range(0..10) {
            0 => u64::MAX - rng.random_range(0..3),
            1 => 0,
            _ => rng.random(),
        };
        let before = *link.counters();
        c.inputs += 1;
        let polled = catch_unwind(AssertUnwindSafe(|| {
            while link.poll(now) > 0 {}
            let _ = link.send(&Message::TorqueCommand(
                protocol::TorqueCommand::new([1.0; 4], 0, false).expect("finite"),
            ));
            link.flush();
        }));
        if polled.is_err() {
            c.panics += 1;
            link = CanLink::new(ScriptBus::default());
            continue;
        }
        let after = link.counters();
        let messages = after.rx_messages.wrapping_sub(before.rx_messages);
        let refused = after.rx_error_frames.wrapping_sub(before.rx_error_frames)
            + after.rx_malformed.wrapping_sub(before.rx_malformed)
            + after.rx_unknown_id.wrapping_sub(before.rx_unknown_id);
        if only_non_data {
            c.escapes += u64::from(messages);
            // Every non-data frame was counted as refused (remote frames of an unknown id
            // count as unknown).
            c.escapes += u64::from(refused != expected_non_data);
        }
        c.accepted += u64::from(messages);
        c.bad += u64::from(refused);
    }
    c
}

#[test]
fn protocol_decoders_survive_random_frames() {
    let c = protocol_campaign(0x5EED_0001, 200_000, 2_000);
    assert_clean("protocol campaign (quick)", &c);
}

#[test]
#[ignore = "long campaign: cargo test -p biped-firmware --test campaign -- --ignored --nocapture"]
fn protocol_decoders_survive_random_frames_long() {
    let c = protocol_campaign(0x5EED_1001, 20_000_000, 200_000);
    assert_clean("protocol campaign (long)", &c);
}

// ---------------------------------------------------------------------------------------
// The robot through a hostile HAL.

/// The age beyond which a sample is stale (a fault): the ride-through window, or the
/// staleness limit if that is longer. Younger but older than the limit, it is predicted:
/// not bad input.
fn stale_beyond_us(cfg: &Config) -> u64 {
    (PERIOD * u64::from(cfg.sensors.stale_periods)).max(u64::from(cfg.sensors.ride_through_us))
}

/// Whether a sample is stamped after `now_us`: broken stamping, after which no torque
/// is safe (limp, never a descent).
fn from_future<T>(s: &Result<T, SensorError>, now_us: u64, stamp: impl Fn(&T) -> u64) -> bool {
    s.as_ref().is_ok_and(|s| stamp(s) > now_us)
}

/// The README's rules for a sample, at the tick's time `now_us`.
fn imu_is_bad(s: &Result<ImuReading, SensorError>, now_us: u64, cfg: &Config) -> bool {
    let stale_us = stale_beyond_us(cfg);
    match s {
        Err(_) => true,
        Ok(s) => {
            s.timestamp_us > now_us
                || now_us - s.timestamp_us > stale_us
                || !(s.gyro_z.is_finite() && s.gyro_z.abs() <= cfg.sensors.gyro_rad_s)
                || !s.accel.x.is_finite()
                || !s.accel.y.is_finite()
                || s.fault
        }
    }
}

fn joint_is_bad(s: &Result<JointReading, SensorError>, now_us: u64, cfg: &Config) -> bool {
    let stale_us = stale_beyond_us(cfg);
    let within = |x: f32, limit: f32| x.is_finite() && x.abs() <= limit;
    match s {
        Err(_) => true,
        Ok(s) => {
            s.timestamp_us > now_us
                || now_us - s.timestamp_us > stale_us
                || !within(s.angle, cfg.sensors.joint_angle_rad)
                || !within(s.velocity, cfg.sensors.joint_velocity_rad_s)
                || s.status.fault
                || s.status.cmd_timeout
        }
    }
}

/// The clock as the scheduler judges it: a step back since the previous reading or
/// inside the previous tick, or a start repeated `clock_stall_ticks` times.
#[derive(Default)]
struct ClockJudge {
    reads: u64,
    start_us: u64,
    last_reading_us: u64,
    prev_start_us: Option<u64>,
    stall_run: u32,
    back_in_tick: bool,
    /// This tick's clock is bad.
    bad: bool,
}

impl ClockJudge {
    fn observe(&mut self, reading: u64, cfg: &Config) {
        self.reads += 1;
        if self.reads % 2 == 1 {
            // A tick's start.
            self.stall_run = match self.prev_start_us {
                Some(p) if p == reading => self.stall_run + 1,
                _ => 0,
            };
            self.bad = reading < self.last_reading_us
                || self.back_in_tick
                || self.stall_run >= cfg.clock_stall_ticks;
            self.back_in_tick = false;
            self.prev_start_us = Some(reading);
            self.start_us = reading;
        } else if reading < self.start_us {
            self.back_in_tick = true;
        }
        self.last_reading_us = reading;
    }
}

/// Picks the next clock reading: mostly a steady 1 kHz with jitter, sometimes a step
/// forward or back, a repeat (stopped clock) or values at the ends of the range.
fn next_reading(rng: &mut impl Rng, last: u64, start_of_tick: bool) -> u64 {
    let p: f64 = rng.random();
    if start_of_tick {
        match p {
            p if p < 0.86 => last.saturating_add(PERIOD - 400 + rng.random_range(0..500)),
            p if p < 0.89 => last, // stopped
            p if p < 0.92 => last.saturating_sub(rng.random_range(1..2_000_000)),
            p if p < 0.95 => last.saturating_add(rng.random_range(2_000..5_000_000)),
            p if p < 0.955 => u64::MAX - rng.random_range(0..2_000),
            p if p < 0.96 => rng.random_range(0..1000),
            _ => last.saturating_add(PERIOD - 400),
        }
    } else {
        match p {
            p if p < 0.95 => last.saturating_add(rng.random_range(0..400)),
            p if p < 0.97 => last.saturating_sub(rng.random_range(1..1_000_000)),
            _ => last,
        }
    }
}

/// The saturation of each joint, in `Joint::ALL` order.
fn torque_limits(cfg: &Config) -> [f32; 4] {
    let c = &cfg.controller;
    [
        c.hip_torque_limit_nm,
        c.hip_torque_limit_nm,
        c.knee_torque_limit_nm,
        c.knee_torque_limit_nm,
    ]
}

fn hostile_f32(rng: &mut impl Rng) -> f32 {
    match rng.random_range(0..9) {
        0 => f32::NAN,
        1 => f32::INFINITY,
        2 => f32::NEG_INFINITY,
        3 => f32::MAX,
        4 => -1e30,
        5 => f32::MIN_POSITIVE / 4.0,
        6 => rng.random_range(-100.0..100.0),
        7 => -0.0,
        _ => rng.random_range(-1e6..1e6),
    }
}

/// A HAL that lies: everything the firmware reads can be wrong.
struct HostileHal {
    rng: StdRng,
    cfg: Config,
    clock: ClockJudge,
    last_reading_us: u64,
    imu: Result<ImuReading, SensorError>,
    joints: [Result<JointReading, SensorError>; 4],
    foreign: u32,
    /// `foreign` as the robot read it on the previous tick.
    foreign_reported: u32,
    /// This tick's input was bad (sensors or bus; the clock is judged separately).
    bad_input: bool,
    /// This tick's input makes any torque unsafe: a sample from the future, a foreign
    /// command (the clock is judged separately).
    unsafe_input: bool,
    /// Joints whose sample is bad this tick: a descent must give them no torque.
    bad_joints: [bool; 4],
    counts: Counts,
}

impl HostileHal {
    fn new(seed: u64) -> Self {
        HostileHal {
            rng: StdRng::seed_from_u64(seed),
            cfg: Config::DEFAULT,
            clock: ClockJudge::default(),
            last_reading_us: 1_000_000,
            imu: Err(SensorError::NoSample),
            joints: [Err(SensorError::NoSample); 4],
            foreign: 0,
            foreign_reported: 0,
            bad_input: false,
            unsafe_input: false,
            bad_joints: [false; 4],
            counts: Counts::default(),
        }
    }

    fn healthy(&mut self, now_us: u64) {
        let n = |rng: &mut StdRng, a: f32| rng.random_range(-a..a);
        self.imu = Ok(ImuReading {
            gyro_z: n(&mut self.rng, 0.01),
            accel: Vec2::new(n(&mut self.rng, 0.05), 9.81 + n(&mut self.rng, 0.05)),
            seq: 0,
            fault: false,
            timestamp_us: now_us,
        });
        for (slot, a) in self.joints.iter_mut().zip(POSE) {
            *slot = Ok(JointReading {
                angle: a + self.rng.random_range(-1e-3..1e-3),
                velocity: self.rng.random_range(-0.01..0.01),
                seq: 0,
                status: JointFlags::default(),
                timestamp_us: now_us,
            });
        }
    }

    /// One random corruption of this tick's input.
    fn corrupt(&mut self, now_us: u64) {
        // `NoSample` is the one sensor error; the draw that used to pick among three is
        // kept so that each seed still gives the same run (and the same figures).
        let _ = self.rng.random_range(0..3);
        let error = SensorError::NoSample;
        let j = self.rng.random_range(0..4);
        let stamp = match self.rng.random_range(0..4) {
            0 => now_us.saturating_sub(self.rng.random_range(0..10 * PERIOD)),
            1 => now_us.saturating_add(self.rng.random_range(1..10 * PERIOD)),
            2 => u64::MAX,
            _ => 0,
        };
        let x = hostile_f32(&mut self.rng);
        let what = self.rng.random_range(0..14);
        if let (Ok(imu), true) = (&mut self.imu, what < 5) {
            match what {
                0 => imu.gyro_z = x,
                1 => imu.accel.x = x,
                2 => imu.accel.y = x,
                3 => imu.timestamp_us = stamp,
                _ => imu.fault = true,
            }
        } else if let (Ok(s), true) = (&mut self.joints[j], (5..11).contains(&what)) {
            match what {
                5 => s.angle = x,
                6 => s.velocity = x,
                7 => s.timestamp_us = stamp,
                8 => s.status.fault = true,
                9 => s.status.cmd_timeout = true,
                _ => {
                    s.status.disabled = true;
                    s.status.torque_limited = true;
                }
            }
        } else if what == 11 {
            self.imu = Err(error);
        } else if what == 12 {
            self.joints[j] = Err(error);
        } else {
            self.foreign = self.foreign.wrapping_add(self.rng.random_range(1..3));
        }
    }
}

impl Clock for HostileHal {
    fn now_us(&mut self) -> u64 {
        let start = self.clock.reads % 2 == 0;
        let reading = next_reading(&mut self.rng, self.last_reading_us, start);
        self.last_reading_us = reading;
        self.clock.observe(reading, &self.cfg);
        reading
    }
}

impl Sensors for HostileHal {
    fn poll(&mut self, now_us: u64) {
        let p: f64 = self.rng.random();
        if p < 0.80 {
            self.healthy(now_us);
        } else if p < 0.95 {
            self.healthy(now_us);
            for _ in 0..self.rng.random_range(1..3) {
                self.corrupt(now_us);
            }
        }
        // Else: a dead bus, every sample keeps its old stamp and ages.
        let foreign_moved = self.foreign != self.foreign_reported;
        self.foreign_reported = self.foreign;
        self.bad_joints = self
            .joints
            .each_ref()
            .map(|s| joint_is_bad(s, now_us, &self.cfg));
        self.bad_input = imu_is_bad(&self.imu, now_us, &self.cfg)
            || self.bad_joints.iter().any(|&b| b)
            || foreign_moved;
        self.unsafe_input = foreign_moved
            || from_future(&self.imu, now_us, |s| s.timestamp_us)
            || self
                .joints
                .iter()
                .any(|s| from_future(s, now_us, |s| s.timestamp_us));
    }
    fn imu(&mut self) -> Result<ImuReading, SensorError> {
        self.imu
    }
    fn joint(&mut self, joint: Joint) -> Result<JointReading, SensorError> {
        self.joints[joint.index()]
    }
    fn foreign_commands(&self) -> u32 {
        self.foreign
    }
}

impl Actuators for HostileHal {
    fn command(&mut self, cmd: &JointCommand) -> Result<(), ActuatorError> {
        let limits = torque_limits(&self.cfg);
        let torques = cmd.torques.to_array();
        let bad_torque = torques
            .iter()
            .zip(limits)
            .any(|(t, l)| !(t.is_finite() && t.abs() <= l))
            || (!cmd.enable && torques.iter().any(|&t| t != 0.0));
        let bad_tick = self.bad_input || self.clock.bad;
        self.counts.bad += u64::from(bad_tick);
        self.counts.accepted += u64::from(cmd.enable);
        // On bad input the outputs may stay on only for a descent: never when torque is
        // unsafe, and never with torque on a joint whose sample is bad.
        let torque_on_bad_joint = self
            .bad_joints
            .iter()
            .zip(torques)
            .any(|(&bad, t)| bad && t != 0.0);
        let unsafe_tick = self.unsafe_input || self.clock.bad;
        self.counts.escapes += u64::from(
            bad_torque || (cmd.enable && (unsafe_tick || (bad_tick && torque_on_bad_joint))),
        );
        match self.rng.random_range(0..50) {
            0 => Err(ActuatorError::QueueFull),
            1 => Err(ActuatorError::FrameRejected),
            _ => Ok(()),
        }
    }
}

/// Outputs on only while standing or descending, and a descent only on a fault that
/// leaves torque safe.
fn outputs_allowed<const N: usize>(robot: &Robot<N>, enable: bool) -> bool {
    let descending = robot.safe_action() == Some(SafeAction::Descend)
        && robot.fault().is_some_and(|f| !f.reason.torque_is_unsafe());
    !enable || robot.mode() == Mode::Stand || descending
}

fn robot_campaign(seed: u64, ticks: u64) -> Counts {
    let new_robot = || Robot::<8>::new(Config::DEFAULT, Params::RABBIT).expect("valid");
    let mut hal = HostileHal::new(seed);
    let mut manager = StdRng::seed_from_u64(seed ^ 0xA5A5);
    let mut robot = new_robot();
    robot.request_stand();
    let mut stood = 0u64;
    for _ in 0..ticks {
        hal.counts.inputs += 1;
        match catch_unwind(AssertUnwindSafe(|| robot.tick(&mut hal))) {
            Err(_) => {
                hal.counts.panics += 1;
                robot = new_robot();
                hal.clock = ClockJudge::default();
                hal.last_reading_us = 0;
                hal.foreign_reported = hal.foreign;
            }
            Ok(rec) => {
                hal.counts.escapes += u64::from(!outputs_allowed(&robot, rec.enable));
                // Bad input ends standing within the tick that sees it.
                hal.counts.escapes += u64::from(hal.bad_input && robot.mode() == Mode::Stand);
                stood += u64::from(robot.mode() == Mode::Stand);
            }
        }
        match robot.mode() {
            Mode::Safe if manager.random_bool(0.2) => {
                robot.reset();
                robot.request_stand();
            }
            Mode::Stand if manager.random_bool(0.001) => robot.request_idle(),
            Mode::Idle if manager.random_bool(0.1) => robot.request_stand(),
            _ => {}
        }
    }
    println!(
        "robot campaign: {stood} ticks in Stand, faults {:?}",
        robot.counters()
    );
    hal.counts
}

#[test]
fn robot_survives_a_hostile_hal() {
    let c = robot_campaign(0x5EED_0002, 200_000);
    assert_clean("robot campaign, hostile HAL (quick)", &c);
}

#[test]
#[ignore = "long campaign: cargo test -p biped-firmware --test campaign -- --ignored --nocapture"]
fn robot_survives_a_hostile_hal_long() {
    let c = robot_campaign(0x5EED_1002, 20_000_000);
    assert_clean("robot campaign, hostile HAL (long)", &c);
}

// ---------------------------------------------------------------------------------------
// The robot through `CanHal` on a bus full of junk.

/// The sensors' frames, each source sometimes missing, mixed with frames that must never
/// count as a sample: error frames and remote frames carrying the sensors' identifiers,
/// extended frames, wrong lengths, unknown identifiers; rarely a foreign torque command.
/// It knows, as the firmware should, when each source last sent a genuine sample.
struct JunkBus {
    rng: StdRng,
    rx: VecDeque<CanFrame>,
    /// Per source (IMU, then the joints): time of the latest genuine sample, its
    /// sequence number, and whether it carried a fault flag.
    latest: [(Option<u64>, u8, bool); 5],
    /// Per source: ticks of silence left (an outage).
    silent: [u32; 5],
    foreign_this_tick: bool,
    bad_tick: bool,
    /// Joints whose input is bad this tick.
    bad_joints: [bool; 4],
    counts: Counts,
}

impl JunkBus {
    fn fill(&mut self, now_us: u64) {
        let stale_us = stale_beyond_us(&Config::DEFAULT);
        let mut frames = Vec::new();
        for (source, (latest, silent)) in self.latest.iter_mut().zip(&mut self.silent).enumerate() {
            if *silent == 0 && self.rng.random_bool(0.01) {
                *silent = self.rng.random_range(1..8);
            }
            if *silent > 0 || self.rng.random_bool(0.05) {
                *silent = silent.saturating_sub(1);
                continue;
            }
            let seq = latest.1.wrapping_add(1) & 0x0F;
            let fault = self.rng.random_bool(0.002);
            let message = if source == 0 {
                let flags = ImuFlags {
                    gyro_fault: fault,
                    ..ImuFlags::default()
                };
                let s = protocol::ImuSample::new(0.0, 0.0, 9.81, seq, flags).expect("finite");
                Message::ImuSample(s)
            } else {
                let flags = JointFlags {
                    fault,
                    ..JointFlags::default()
                };
                let a = POSE[source - 1];
                let f = protocol::JointFeedback::new(a, 0.0, seq, flags).expect("finite");
                let joint = protocol::Joint::ALL[source - 1];
                Message::JointFeedback { joint, feedback: f }
            };
            *latest = (Some(now_us), seq, fault);
            frames.push(message.to_frame());
        }
        self.foreign_this_tick = self.rng.random_bool(0.01);
        if self.foreign_this_tick {
            let c =
                protocol::TorqueCommand::new([5.0; 4], self.rng.random(), true).expect("finite");
            frames.push(Message::TorqueCommand(c).to_frame());
        }
        for _ in 0..self.rng.random_range(0..12) {
            let bytes = random_frame_bytes(&mut self.rng);
            let Ok(f) = CanFrame::from_bytes(&bytes) else {
                continue;
            };
            // Only frames the firmware must refuse: a decodable data frame here would
            // be a genuine sample the truth above does not know of.
            if is_data_frame(&f) && Message::parse(&f).is_ok() {
                continue;
            }
            frames.push(f);
        }
        // Any order: the bus's arbitration is not the point here.
        for i in (1..frames.len()).rev() {
            frames.swap(i, self.rng.random_range(0..=i));
        }
        self.rx.extend(frames);
        let bad = self
            .latest
            .map(|(t, _, fault)| fault || t.is_none_or(|t| now_us.saturating_sub(t) > stale_us));
        self.bad_joints = [bad[1], bad[2], bad[3], bad[4]];
        self.bad_tick = self.foreign_this_tick || bad.iter().any(|&b| b);
    }
}

/// A handle to the bus shared by the HAL and the campaign.
#[derive(Clone)]
struct SharedBus(std::rc::Rc<std::cell::RefCell<JunkBus>>);

impl embedded_can::nb::Can for SharedBus {
    type Frame = CanFrame;
    type Error = BusError;
    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, BusError> {
        let mut bus = self.0.borrow_mut();
        if let Ok(Message::TorqueCommand(c)) = Message::parse(frame) {
            let t = c.torques_nm();
            let bad_torque = t
                .iter()
                .zip(torque_limits(&Config::DEFAULT))
                .any(|(t, l)| !(t.is_finite() && t.abs() <= l))
                || (!c.enable() && t.iter().any(|&t| t != 0.0));
            // On bad input the outputs may stay on only for a descent: never with a
            // foreign sender on the bus, never with torque on a joint with bad input.
            let torque_on_bad_joint = bus.bad_joints.iter().zip(t).any(|(&b, t)| b && t != 0.0);
            let escaped = bad_torque
                || (c.enable() && (bus.foreign_this_tick || (bus.bad_tick && torque_on_bad_joint)));
            bus.counts.escapes += u64::from(escaped);
            bus.counts.accepted += u64::from(c.enable());
            bus.counts.bad += u64::from(bus.bad_tick);
        }
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<CanFrame, BusError> {
        self.0
            .borrow_mut()
            .rx
            .pop_front()
            .ok_or(nb::Error::WouldBlock)
    }
}

struct StepClock(std::rc::Rc<std::cell::Cell<u64>>);
impl Clock for StepClock {
    fn now_us(&mut self) -> u64 {
        self.0.get()
    }
}

fn can_campaign(seed: u64, ticks: u64) -> Counts {
    let bus = SharedBus(std::rc::Rc::new(std::cell::RefCell::new(JunkBus {
        rng: StdRng::seed_from_u64(seed),
        rx: VecDeque::new(),
        latest: [(None, 0, false); 5],
        silent: [0; 5],
        foreign_this_tick: false,
        bad_tick: false,
        bad_joints: [false; 4],
        counts: Counts::default(),
    })));
    let time = std::rc::Rc::new(std::cell::Cell::new(0u64));
    let mut hal: CanHal<SharedBus, StepClock> = CanHal::new(bus.clone(), StepClock(time.clone()));
    let mut robot = Robot::<8>::new(Config::DEFAULT, Params::RABBIT).expect("valid");
    let mut manager = StdRng::seed_from_u64(seed ^ 0x5A5A);
    robot.request_stand();
    let mut panics = 0;
    for k in 0..ticks {
        let now = 1_000_000 + k * PERIOD;
        time.set(now);
        bus.0.borrow_mut().fill(now);
        match catch_unwind(AssertUnwindSafe(|| robot.tick(&mut hal))) {
            Err(_) => panics += 1,
            Ok(rec) => {
                let mut b = bus.0.borrow_mut();
                b.counts.escapes += u64::from(!outputs_allowed(&robot, rec.enable));
                b.counts.escapes += u64::from(b.bad_tick && robot.mode() == Mode::Stand);
            }
        }
        if robot.mode() == Mode::Safe && manager.random_bool(0.2) {
            robot.reset();
            robot.request_stand();
        }
    }
    let link = *hal.link().counters();
    println!("CAN campaign: link counters {link:?}");
    let mut c = bus.0.borrow().counts;
    c.inputs = ticks;
    c.panics = panics;
    c
}

#[test]
fn robot_survives_a_junk_bus() {
    let c = can_campaign(0x5EED_0003, 50_000);
    assert_clean("robot campaign, CanHal on a junk bus (quick)", &c);
}

#[test]
#[ignore = "long campaign: cargo test -p biped-firmware --test campaign -- --ignored --nocapture"]
fn robot_survives_a_junk_bus_long() {
    let c = can_campaign(0x5EED_1003, 5_000_000);
    assert_clean("robot campaign, CanHal on a junk bus (long)", &c);
}
