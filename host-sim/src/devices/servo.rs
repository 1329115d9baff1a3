//! The mock joint servo: `TorqueCommand` in, `JointFeedback` and housekeeping out, with
//! a first-order torque lag, a command latency, a torque limit, a command timeout and
//! encoder quantisation.

use std::collections::VecDeque;
use std::f64::consts::TAU;

use biped_firmware::protocol::{
    CanFrame, FaultCode, Joint, JointFeedback, JointFlags, Message, NodeState, ProtocolError,
    SeqEvent, SeqTracker, SeqWidth, TorqueCommand,
};
use biped_model::{idx, State};
use serde::Serialize;

use super::housekeeping::Housekeeping;
use super::{RxErrors, Window};
use crate::time::{secs_from_ns, NS_PER_MS};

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
            period_ns: NS_PER_MS,
            latency_cycles: 1,
            timeout_ns: 10 * NS_PER_MS,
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
    /// The velocity filter's gain per feedback period, `1 - exp(-period / filter)` (1
    /// without a filter): constant for a servo, computed once.
    velocity_gain: f64,
}

impl MockServo {
    /// The servo of `joint`.
    pub fn new(joint: Joint, cfg: ServoConfig, faults: ServoFaults) -> Self {
        let period = secs_from_ns(cfg.period_ns);
        let velocity_gain = if cfg.velocity_filter > 0.0 {
            1.0 - (-period / cfg.velocity_filter).exp()
        } else {
            1.0
        };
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
            velocity_gain,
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
    /// (the world's `World::reset`): the jump of the joint is not a velocity.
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
            self.velocity += self.velocity_gain * (raw - self.velocity);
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
}
