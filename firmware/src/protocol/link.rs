//! [`CanLink`]: the protocol on top of any [`embedded_can::nb::Can`] bus. It keeps the
//! latest sample of every source with its receive time, tracks sequence gaps, counts
//! every kind of error, and queues outgoing frames; it never blocks and never panics.

use embedded_can::nb::Can;
use embedded_can::{Error as _, ErrorKind, Frame as _};
use heapless::Deque;

use super::frame::CAN_MAX_DLEN;
use super::seq::{SeqEvent, SeqTracker, SeqWidth};
use super::{
    CanFrame, Heartbeat, ImuSample, Joint, JointFeedback, Message, MotionCommand, MotionStatus,
    Node, ProtocolError, Status, TorqueCommand,
};

/// Most frames one [`CanLink::poll`] reads, so that a babbling node or a HAL that keeps
/// returning errors cannot stall the control loop. At 1 Mbit/s at most ~21 frames fit in
/// a millisecond, so a poll per period never hits this on a healthy bus.
pub const MAX_RX_FRAMES_PER_POLL: usize = 64;

/// What [`CanLink::poll`] needs to know of a received frame beyond
/// [`embedded_can::Frame`]: whether it is an error frame. The trait cannot say, and a
/// SocketCAN error frame (`CAN_ERR_FLAG`) carries an error class where a data frame has
/// its identifier: read through `embedded_can::Frame` alone, `can_id = 0x2000_0110` with
/// 7 bytes would pass for an IMU sample. A driver whose receive path only ever yields
/// data and remote frames (bus errors come as `nb::Error::Other`) returns `false`.
pub trait RxFrame: embedded_can::Frame {
    /// A bus status report (SocketCAN error frame), not a message.
    fn is_error_frame(&self) -> bool;
}

impl RxFrame for CanFrame {
    fn is_error_frame(&self) -> bool {
        self.is_error()
    }
}

/// A value and when it was received.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Timestamped<T> {
    /// The value.
    pub value: T,
    /// The `now_us` of the [`CanLink::poll`] that received it (µs, caller's clock).
    pub time_us: u64,
}

impl<T> Timestamped<T> {
    /// Microseconds since it was received (0 if `now_us` is earlier).
    pub const fn age_us(&self, now_us: u64) -> u64 {
        now_us.saturating_sub(self.time_us)
    }
}

/// What a [`CanLink`] has seen and done. Counts wrap at 2^32: compare two readings with
/// `wrapping_sub`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct LinkCounters {
    /// Frames read from the bus.
    pub rx_frames: u32,
    /// Frames decoded into a [`Message`].
    pub rx_messages: u32,
    /// Frames with an identifier that is not ours (unknown standard id, or an extended
    /// frame): ignored.
    pub rx_unknown_id: u32,
    /// Frames with our identifier but unusable content (wrong DLC, remote frame, reserved
    /// bits, invalid state or fault code): ignored, never decoded as data.
    pub rx_malformed: u32,
    /// Errors the bus reported on receive (see [`CanLink::last_bus_error`]).
    pub rx_bus_errors: u32,
    /// Error frames received (SocketCAN `CAN_ERR_FLAG`): bus status reports, counted
    /// and never decoded.
    pub rx_error_frames: u32,
    /// `TorqueCommand` frames received that are not the last one this link sent (an echo
    /// of our own frame is not counted): on the MCU, another controller on the bus.
    pub rx_foreign_commands: u32,
    /// Polls that stopped at [`MAX_RX_FRAMES_PER_POLL`] with frames perhaps still waiting.
    pub rx_poll_limit: u32,
    /// Frames lost according to the sequence counters of the `TorqueCommand`,
    /// `ImuSample` and `JointFeedback` sources, in total.
    pub seq_lost: u32,
    /// Repeated sequence numbers, in total (the repeat is not stored, see [`CanLink::poll`]).
    pub seq_duplicates: u32,
    /// Frames put in the transmit queue.
    pub tx_queued: u32,
    /// Queued frames removed because a newer frame with the same identifier was sent
    /// before they reached the bus.
    pub tx_superseded: u32,
    /// Frames dropped because the transmit queue was full.
    pub tx_dropped: u32,
    /// Frames handed to the bus.
    pub tx_sent: u32,
    /// Frames the bus refused with an error (the frame is dropped).
    pub tx_bus_errors: u32,
    /// Messages the bus's frame type could not represent (its `Frame::new` said no).
    pub tx_rejected: u32,
}

impl LinkCounters {
    /// All counts zero.
    pub const ZERO: LinkCounters = LinkCounters {
        rx_frames: 0,
        rx_messages: 0,
        rx_unknown_id: 0,
        rx_malformed: 0,
        rx_bus_errors: 0,
        rx_error_frames: 0,
        rx_foreign_commands: 0,
        rx_poll_limit: 0,
        seq_lost: 0,
        seq_duplicates: 0,
        tx_queued: 0,
        tx_superseded: 0,
        tx_dropped: 0,
        tx_sent: 0,
        tx_bus_errors: 0,
        tx_rejected: 0,
    };
}

/// Why [`CanLink::send`] did not queue a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SendError {
    /// The transmit queue is full; the message was dropped (counted in `tx_dropped`).
    QueueFull,
    /// The bus's frame type refused the frame (counted in `tx_rejected`).
    FrameRejected,
}

/// The protocol over a bus `C` with a transmit queue of `TXQ` frames (`TXQ` > 0).
///
/// Call [`poll`](Self::poll) once per control period before reading the samples, and
/// [`send`](Self::send) then [`flush`](Self::flush) to transmit. `C` is any
/// `embedded_can::nb::Can`, e.g. a MCU's CAN peripheral driver or a host mock; frames go
/// through `C::Frame`'s [`embedded_can::Frame`] methods only.
pub struct CanLink<C: Can, const TXQ: usize> {
    bus: C,
    tx_queue: Deque<C::Frame, TXQ>,
    torque_command: Option<Timestamped<TorqueCommand>>,
    imu_sample: Option<Timestamped<ImuSample>>,
    motion_command: Option<Timestamped<MotionCommand>>,
    motion_status: Option<Timestamped<MotionStatus>>,
    joint_feedback: [Option<Timestamped<JointFeedback>>; Joint::COUNT],
    status: [Option<Timestamped<Status>>; Node::COUNT],
    heartbeat: [Option<Timestamped<Heartbeat>>; Node::COUNT],
    torque_seq: SeqTracker,
    imu_seq: SeqTracker,
    joint_seq: [SeqTracker; Joint::COUNT],
    /// The payloads of the last two `TorqueCommand`s queued, to tell an echo of our own
    /// from a foreign one (compared on the wire: a decoded command holds the quantised
    /// torques). Two, because the echo of one command can arrive after the next was
    /// queued (a busy bus, a mailbox not yet sent).
    sent_command: Option<[u8; CAN_MAX_DLEN]>,
    sent_command_before: Option<[u8; CAN_MAX_DLEN]>,
    counters: LinkCounters,
    last_bus_error: Option<ErrorKind>,
}

impl<C: Can, const TXQ: usize> CanLink<C, TXQ> {
    /// A link over `bus` that has received nothing. `const`, so a link can live in a
    /// `static`.
    pub const fn new(bus: C) -> Self {
        CanLink {
            bus,
            tx_queue: Deque::new(),
            torque_command: None,
            imu_sample: None,
            motion_command: None,
            motion_status: None,
            joint_feedback: [None; Joint::COUNT],
            status: [None; Node::COUNT],
            heartbeat: [None; Node::COUNT],
            torque_seq: SeqTracker::new(SeqWidth::Bits4),
            imu_seq: SeqTracker::new(SeqWidth::Bits4),
            joint_seq: [SeqTracker::new(SeqWidth::Bits4); Joint::COUNT],
            sent_command: None,
            sent_command_before: None,
            counters: LinkCounters::ZERO,
            last_bus_error: None,
        }
    }

    /// Reads received frames until the bus says `WouldBlock` (at most
    /// [`MAX_RX_FRAMES_PER_POLL`]), stamping each with `now_us`, and returns how many
    /// frames it read.
    ///
    /// A decoded message replaces the stored one of its source, except a repeated
    /// sequence number: the repeat is counted and not stored, so a sender stuck
    /// re-sending the same frame shows up as a sample that ages. Error frames,
    /// undecodable frames (remote frames among them) and bus errors are counted and
    /// skipped.
    pub fn poll(&mut self, now_us: u64) -> usize
    where
        C::Frame: RxFrame,
    {
        let mut frames = 0;
        for _ in 0..MAX_RX_FRAMES_PER_POLL {
            match self.bus.receive() {
                Ok(frame) => {
                    frames += 1;
                    self.counters.rx_frames = self.counters.rx_frames.wrapping_add(1);
                    if frame.is_error_frame() {
                        self.counters.rx_error_frames =
                            self.counters.rx_error_frames.wrapping_add(1);
                        continue;
                    }
                    match Message::parse_frame(&frame) {
                        Ok(message) => self.accept(message, now_us),
                        Err(error) => self.count_rx_error(error),
                    }
                }
                Err(nb::Error::WouldBlock) => return frames,
                Err(nb::Error::Other(error)) => {
                    self.counters.rx_bus_errors = self.counters.rx_bus_errors.wrapping_add(1);
                    self.last_bus_error = Some(error.kind());
                }
            }
        }
        self.counters.rx_poll_limit = self.counters.rx_poll_limit.wrapping_add(1);
        frames
    }

    /// Stores a decoded message as [`poll`](Self::poll) does. For a caller that decodes
    /// frames itself (e.g. from an interrupt-driven receive queue).
    pub fn accept(&mut self, message: Message, now_us: u64) {
        self.counters.rx_messages = self.counters.rx_messages.wrapping_add(1);
        match message {
            Message::TorqueCommand(command) => {
                let echo = Some(payload(&message));
                if self.sent_command != echo && self.sent_command_before != echo {
                    self.counters.rx_foreign_commands =
                        self.counters.rx_foreign_commands.wrapping_add(1);
                }
                if Self::record(&mut self.counters, &mut self.torque_seq, command.seq()) {
                    self.torque_command = Some(stamp(command, now_us));
                }
            }
            Message::ImuSample(sample) => {
                if Self::record(&mut self.counters, &mut self.imu_seq, sample.seq()) {
                    self.imu_sample = Some(stamp(sample, now_us));
                }
            }
            Message::JointFeedback { joint, feedback } => {
                let index = joint.index();
                let fresh = match self.joint_seq.get_mut(index) {
                    Some(tracker) => Self::record(&mut self.counters, tracker, feedback.seq()),
                    None => false,
                };
                if let (true, Some(slot)) = (fresh, self.joint_feedback.get_mut(index)) {
                    *slot = Some(stamp(feedback, now_us));
                }
            }
            Message::MotionCommand(command) => {
                self.motion_command = Some(stamp(command, now_us));
            }
            Message::MotionStatus(status) => {
                self.motion_status = Some(stamp(status, now_us));
            }
            Message::Status { node, status } => {
                if let Some(slot) = self.status.get_mut(node.index()) {
                    *slot = Some(stamp(status, now_us));
                }
            }
            Message::Heartbeat { node, heartbeat } => {
                if let Some(slot) = self.heartbeat.get_mut(node.index()) {
                    *slot = Some(stamp(heartbeat, now_us));
                }
            }
        }
    }

    /// Encodes `message` and queues it for [`flush`](Self::flush). A frame with the same
    /// identifier still in the queue is removed first (counted in `tx_superseded`): only
    /// the newest state of a source is worth sending, and this keeps a stale torque
    /// command from reaching the servos after a newer one was computed.
    pub fn send(&mut self, message: &Message) -> Result<(), SendError> {
        // Encoded once: the frame's payload is also the echo to recognise.
        let mut sent = [0u8; CAN_MAX_DLEN];
        let len = message.emit_payload(&mut sent);
        let frame = sent
            .get(..usize::from(len))
            .and_then(|data| C::Frame::new(message.standard_id(), data));
        let Some(frame) = frame else {
            self.counters.tx_rejected = self.counters.tx_rejected.wrapping_add(1);
            return Err(SendError::FrameRejected);
        };
        let id = frame.id();
        // One turn of the queue, dropping frames of this id: `pop_front`/`push_back` keep
        // the order and, unlike `Deque::retain`, carry no bounds checks the optimiser
        // cannot remove (the image's link-time panic audit relies on that).
        let before = self.tx_queue.len();
        for _ in 0..before {
            if let Some(queued) = self.tx_queue.pop_front() {
                if queued.id() != id {
                    // Cannot fail: one frame was just taken out.
                    let _ = self.tx_queue.push_back(queued);
                }
            }
        }
        let removed = before.saturating_sub(self.tx_queue.len());
        self.counters.tx_superseded = self
            .counters
            .tx_superseded
            .wrapping_add(u32::try_from(removed).unwrap_or(u32::MAX));
        match self.tx_queue.push_back(frame) {
            Ok(()) => {
                self.counters.tx_queued = self.counters.tx_queued.wrapping_add(1);
                // Only a command that is on its way can come back as an echo.
                if let Message::TorqueCommand(_) = message {
                    self.sent_command_before = self.sent_command;
                    self.sent_command = Some(sent);
                }
                Ok(())
            }
            Err(_) => {
                self.counters.tx_dropped = self.counters.tx_dropped.wrapping_add(1);
                Err(SendError::QueueFull)
            }
        }
    }

    /// Hands queued frames to the bus, oldest first, until the queue is empty or the bus
    /// says `WouldBlock`; returns how many it handed over. A frame the bus swaps out of
    /// its mailboxes for a higher-priority one goes back to the front of the queue. On a
    /// bus error the frame is dropped (counted) and flushing stops until the next call.
    pub fn flush(&mut self) -> usize {
        let mut sent = 0;
        // Bounded: a HAL that keeps swapping frames back cannot keep us here.
        for _ in 0..TXQ.saturating_mul(2).saturating_add(1) {
            let Some(frame) = self.tx_queue.pop_front() else {
                break;
            };
            match self.bus.transmit(&frame) {
                Ok(replaced) => {
                    sent += 1;
                    self.counters.tx_sent = self.counters.tx_sent.wrapping_add(1);
                    if let Some(replaced) = replaced {
                        self.requeue_front(replaced);
                    }
                }
                Err(nb::Error::WouldBlock) => {
                    self.requeue_front(frame);
                    break;
                }
                Err(nb::Error::Other(error)) => {
                    self.counters.tx_bus_errors = self.counters.tx_bus_errors.wrapping_add(1);
                    self.last_bus_error = Some(error.kind());
                    break;
                }
            }
        }
        sent
    }

    /// The latest `TorqueCommand` (what a servo acts on; the MCU sees it only on a bus
    /// that echoes its own frames, or in a simulator).
    pub const fn torque_command(&self) -> Option<&Timestamped<TorqueCommand>> {
        self.torque_command.as_ref()
    }

    /// The latest `ImuSample`.
    pub const fn imu_sample(&self) -> Option<&Timestamped<ImuSample>> {
        self.imu_sample.as_ref()
    }

    /// The latest `MotionCommand` from a host tool.
    pub const fn motion_command(&self) -> Option<&Timestamped<MotionCommand>> {
        self.motion_command.as_ref()
    }

    /// The latest `MotionStatus` from the MCU (for a host tool built on this link).
    pub const fn motion_status(&self) -> Option<&Timestamped<MotionStatus>> {
        self.motion_status.as_ref()
    }

    /// The latest `JointFeedback` of a joint.
    pub fn joint_feedback(&self, joint: Joint) -> Option<&Timestamped<JointFeedback>> {
        self.joint_feedback.get(joint.index())?.as_ref()
    }

    /// The latest `Status` of a node.
    pub fn status(&self, node: Node) -> Option<&Timestamped<Status>> {
        self.status.get(node.index())?.as_ref()
    }

    /// The latest `Heartbeat` of a node.
    pub fn heartbeat(&self, node: Node) -> Option<&Timestamped<Heartbeat>> {
        self.heartbeat.get(node.index())?.as_ref()
    }

    /// The `TorqueCommand` sequence tracker.
    pub const fn torque_seq(&self) -> &SeqTracker {
        &self.torque_seq
    }

    /// The `ImuSample` sequence tracker.
    pub const fn imu_seq(&self) -> &SeqTracker {
        &self.imu_seq
    }

    /// A joint's `JointFeedback` sequence tracker.
    pub fn joint_seq(&self, joint: Joint) -> Option<&SeqTracker> {
        self.joint_seq.get(joint.index())
    }

    /// The counters.
    pub const fn counters(&self) -> &LinkCounters {
        &self.counters
    }

    /// The kind of the most recent error the bus reported (receive or transmit).
    pub const fn last_bus_error(&self) -> Option<ErrorKind> {
        self.last_bus_error
    }

    /// Frames waiting in the transmit queue.
    pub fn tx_pending(&self) -> usize {
        self.tx_queue.len()
    }

    /// Empties the transmit queue (e.g. entering the safe state, before sending a limp
    /// command).
    pub fn clear_tx(&mut self) {
        self.tx_queue.clear();
    }

    /// Forgets every stored sample and sequence number (counts are kept): after a
    /// restart of the bus, nothing old is mistaken for fresh.
    pub fn forget_samples(&mut self) {
        self.torque_command = None;
        self.imu_sample = None;
        self.motion_command = None;
        self.motion_status = None;
        self.joint_feedback = [None; Joint::COUNT];
        self.status = [None; Node::COUNT];
        self.heartbeat = [None; Node::COUNT];
        self.torque_seq.resync();
        self.imu_seq.resync();
        for tracker in &mut self.joint_seq {
            tracker.resync();
        }
    }

    /// The bus.
    pub const fn bus(&self) -> &C {
        &self.bus
    }

    /// The bus, e.g. to configure its filters.
    pub fn bus_mut(&mut self) -> &mut C {
        &mut self.bus
    }

    /// Gives the bus back.
    pub fn release(self) -> C {
        self.bus
    }

    /// Records a sequence number; whether the message is new (not a repeat).
    fn record(counters: &mut LinkCounters, tracker: &mut SeqTracker, seq: u8) -> bool {
        match tracker.observe(seq) {
            SeqEvent::First | SeqEvent::InOrder => true,
            SeqEvent::Gap { lost } => {
                counters.seq_lost = counters.seq_lost.wrapping_add(u32::from(lost));
                true
            }
            SeqEvent::Duplicate => {
                counters.seq_duplicates = counters.seq_duplicates.wrapping_add(1);
                false
            }
        }
    }

    fn count_rx_error(&mut self, error: ProtocolError) {
        let counter = match error {
            ProtocolError::UnknownId(_) | ProtocolError::ExtendedFrame => {
                &mut self.counters.rx_unknown_id
            }
            ProtocolError::ErrorFrame => &mut self.counters.rx_error_frames,
            ProtocolError::Truncated
            | ProtocolError::DataTooLong
            | ProtocolError::InvalidId
            | ProtocolError::RemoteFrame
            | ProtocolError::WrongLength { .. }
            | ProtocolError::InvalidNodeState(_)
            | ProtocolError::InvalidFaultCode(_)
            | ProtocolError::ReservedBitsSet
            | ProtocolError::NotFinite => &mut self.counters.rx_malformed,
        };
        *counter = counter.wrapping_add(1);
    }

    /// Puts a frame back at the front of the queue; counted as dropped if there is no room
    /// (there always is: it replaces the frame just taken).
    fn requeue_front(&mut self, frame: C::Frame) {
        if self.tx_queue.push_front(frame).is_err() {
            self.counters.tx_dropped = self.counters.tx_dropped.wrapping_add(1);
        }
    }
}

/// A message's payload, zero-padded to 8 bytes.
fn payload(message: &Message) -> [u8; CAN_MAX_DLEN] {
    let mut buffer = [0u8; CAN_MAX_DLEN];
    message.emit_payload(&mut buffer);
    buffer
}

const fn stamp<T: Copy>(value: T, time_us: u64) -> Timestamped<T> {
    Timestamped { value, time_us }
}
