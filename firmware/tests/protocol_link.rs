//! `CanLink` over a mock `embedded_can::nb::Can` bus with its own frame type.

use std::cell::Cell;
use std::collections::VecDeque;

use biped_firmware::protocol::link::MAX_RX_FRAMES_PER_POLL;
use biped_firmware::protocol::{
    CanLink, FaultCode, Heartbeat, ImuFlags, ImuSample, Joint, JointFeedback, JointFlags,
    LinkCounters, Message, Node, NodeState, RxFrame, SendError, Status, TorqueCommand,
};
use embedded_can::{ErrorKind, ExtendedId, Frame, Id, StandardId};

thread_local! {
    /// An identifier `MockFrame::new` refuses, as a HAL with a restricted frame type might.
    static REFUSED_ID: Cell<Option<u16>> = const { Cell::new(None) };
}

/// A HAL's frame type, deliberately not `CanFrame`.
#[derive(Debug, Clone, PartialEq)]
struct MockFrame {
    id: Id,
    remote: bool,
    dlc: usize,
    data: Vec<u8>,
}

/// A frame type with no error frames: bus errors come as `nb::Error::Other`.
impl RxFrame for MockFrame {
    fn is_error_frame(&self) -> bool {
        false
    }
}

impl Frame for MockFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        let id = id.into();
        let refused = REFUSED_ID.with(Cell::get);
        if data.len() > 8 || matches!(id, Id::Standard(s) if Some(s.as_raw()) == refused) {
            return None;
        }
        Some(MockFrame {
            id,
            remote: false,
            dlc: data.len(),
            data: data.to_vec(),
        })
    }
    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        (dlc <= 8).then(|| MockFrame {
            id: id.into(),
            remote: true,
            dlc,
            data: Vec::new(),
        })
    }
    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }
    fn is_remote_frame(&self) -> bool {
        self.remote
    }
    fn id(&self) -> Id {
        self.id
    }
    fn dlc(&self) -> usize {
        self.dlc
    }
    fn data(&self) -> &[u8] {
        &self.data
    }
}

#[derive(Default)]
struct MockBus {
    /// What `receive` returns next; empty means `WouldBlock`.
    rx: VecDeque<Result<MockFrame, ErrorKind>>,
    /// Frames in the hardware mailboxes.
    mailboxes: Vec<MockFrame>,
    mailbox_count: usize,
    /// What `transmit` returns next instead of the normal behaviour.
    tx_script: VecDeque<Result<Option<MockFrame>, ErrorKind>>,
    /// Frames that went out, in order.
    wire: Vec<MockFrame>,
}

impl MockBus {
    fn new(mailbox_count: usize) -> Self {
        MockBus {
            mailbox_count,
            ..Default::default()
        }
    }
    fn push(&mut self, message: &Message) {
        self.rx.push_back(Ok(message.to_embedded_frame().unwrap()));
    }
    fn push_raw(&mut self, id: u16, data: &[u8]) {
        self.rx.push_back(Ok(
            MockFrame::new(StandardId::new(id).unwrap(), data).unwrap()
        ));
    }
    /// The bus sends everything in the mailboxes.
    fn drain(&mut self) {
        self.wire.append(&mut self.mailboxes);
    }
}

impl embedded_can::nb::Can for MockBus {
    type Frame = MockFrame;
    type Error = ErrorKind;

    fn transmit(&mut self, frame: &MockFrame) -> nb::Result<Option<MockFrame>, ErrorKind> {
        if let Some(scripted) = self.tx_script.pop_front() {
            return match scripted {
                Ok(replaced) => {
                    self.mailboxes.push(frame.clone());
                    Ok(replaced)
                }
                Err(e) => Err(nb::Error::Other(e)),
            };
        }
        if self.mailboxes.len() >= self.mailbox_count {
            return Err(nb::Error::WouldBlock);
        }
        self.mailboxes.push(frame.clone());
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<MockFrame, ErrorKind> {
        match self.rx.pop_front() {
            Some(Ok(frame)) => Ok(frame),
            Some(Err(e)) => Err(nb::Error::Other(e)),
            None => Err(nb::Error::WouldBlock),
        }
    }
}

fn feedback(joint: Joint, angle: f32, seq: u8) -> Message {
    Message::JointFeedback {
        joint,
        feedback: JointFeedback::new(angle, -angle, seq, JointFlags::default()).unwrap(),
    }
}

fn imu(seq: u8) -> Message {
    Message::ImuSample(ImuSample::new(0.5, 0.0, 9.81, seq, ImuFlags::default()).unwrap())
}

fn decoded(frame: &MockFrame) -> Message {
    Message::parse_frame(frame).unwrap()
}

#[test]
fn poll_stores_latest_samples_with_timestamps() {
    let mut bus = MockBus::new(3);
    for (i, joint) in Joint::ALL.into_iter().enumerate() {
        bus.push(&feedback(joint, 0.1 * i as f32, 0));
    }
    bus.push(&imu(0));
    bus.push(&Message::Status {
        node: Node::Imu,
        status: Status {
            state: NodeState::Operational,
            fault: FaultCode::None,
            error_count: 0,
            detail: 0,
            temperature_c: Some(31),
            seq: 0,
        },
    });
    bus.push(&Message::Heartbeat {
        node: Node::KneeLeftServo,
        heartbeat: Heartbeat {
            state: NodeState::Degraded,
            counter: 9,
        },
    });
    let mut link: CanLink<MockBus, 8> = CanLink::new(bus);
    assert!(link.imu_sample().is_none());
    assert_eq!(link.poll(1_000), 7);
    for (i, joint) in Joint::ALL.into_iter().enumerate() {
        let sample = link.joint_feedback(joint).unwrap();
        assert_eq!(sample.time_us, 1_000);
        assert!((sample.value.angle_rad() - 0.1 * i as f32).abs() < 1e-4);
    }
    assert_eq!(link.imu_sample().unwrap().age_us(1_750), 750);
    assert_eq!(link.imu_sample().unwrap().age_us(0), 0);
    assert_eq!(
        link.status(Node::Imu).unwrap().value.temperature_c,
        Some(31)
    );
    assert!(link.status(Node::Mcu).is_none());
    assert_eq!(
        link.heartbeat(Node::KneeLeftServo).unwrap().value.counter,
        9
    );
    assert!(link.torque_command().is_none());

    // The next period replaces only what arrived.
    link.bus_mut().push(&feedback(Joint::KneeRight, -1.0, 1));
    assert_eq!(link.poll(2_000), 1);
    assert_eq!(
        link.joint_feedback(Joint::KneeRight).unwrap().time_us,
        2_000
    );
    assert_eq!(link.joint_feedback(Joint::HipLeft).unwrap().time_us, 1_000);
    assert_eq!(link.counters().rx_frames, 8);
    assert_eq!(link.counters().rx_messages, 8);
    assert_eq!(link.poll(3_000), 0, "nothing waiting");
}

#[test]
fn sequence_gaps_and_duplicates() {
    let mut link: CanLink<MockBus, 4> = CanLink::new(MockBus::new(3));
    for seq in [14u8, 15, 0, 3] {
        link.bus_mut().push(&imu(seq));
    }
    link.poll(10);
    assert_eq!(link.imu_seq().lost(), 2, "1 and 2 lost, across the wrap");
    // A repeat is counted and not stored: the stored sample keeps ageing.
    link.bus_mut().push(&imu(3));
    link.poll(20);
    assert_eq!(link.imu_seq().duplicates(), 1);
    assert_eq!(link.imu_sample().unwrap().time_us, 10);
    for seq in [5u8, 9] {
        link.bus_mut().push(&feedback(Joint::HipRight, 0.0, seq));
    }
    link.bus_mut()
        .push(&Message::TorqueCommand(TorqueCommand::limp(0)));
    link.bus_mut()
        .push(&Message::TorqueCommand(TorqueCommand::limp(15)));
    link.poll(30);
    assert_eq!(link.joint_seq(Joint::HipRight).unwrap().lost(), 3);
    assert_eq!(link.joint_seq(Joint::HipLeft).unwrap().received(), 0);
    assert_eq!(link.torque_seq().lost(), 14);
    assert_eq!(link.torque_command().unwrap().value.seq(), 15);
    let c = link.counters();
    assert_eq!((c.seq_lost, c.seq_duplicates), (2 + 3 + 14, 1));
    // After a restart nothing old counts as fresh.
    link.forget_samples();
    assert!(link.imu_sample().is_none() && link.joint_feedback(Joint::HipRight).is_none());
    link.bus_mut().push(&imu(3));
    link.poll(40);
    assert_eq!(
        link.imu_sample().unwrap().time_us,
        40,
        "first after resync is stored"
    );
    assert_eq!(link.imu_seq().duplicates(), 1);
}

#[test]
fn bad_frames_are_counted_and_skipped() {
    let mut bus = MockBus::new(3);
    bus.push_raw(0x121, &[0; 4]); // wrong DLC
    bus.push_raw(0x100, &[0, 0, 0, 0, 0, 0, 0x80]); // reserved bit
    bus.push_raw(0x305, &[7, 0, 0, 0, 0, 0, 0, 0]); // invalid state
    bus.push_raw(0x305, &[1, 99, 0, 0, 0, 0, 0, 0]); // invalid fault code
    bus.rx.push_back(Ok(MockFrame::new_remote(
        StandardId::new(0x110).unwrap(),
        7,
    )
    .unwrap()));
    bus.push_raw(0x555, &[1, 2]); // not ours
    bus.rx.push_back(Ok(
        MockFrame::new(ExtendedId::new(0x121).unwrap(), &[0; 5]).unwrap()
    ));
    bus.rx.push_back(Err(ErrorKind::Crc));
    bus.rx.push_back(Err(ErrorKind::Overrun));
    bus.push(&feedback(Joint::HipLeft, 0.25, 4)); // still read after all that
    let mut link: CanLink<MockBus, 2> = CanLink::new(bus);
    assert_eq!(link.poll(5), 8);
    let c = *link.counters();
    assert_eq!(
        c,
        LinkCounters {
            rx_frames: 8,
            rx_messages: 1,
            rx_unknown_id: 2,
            rx_malformed: 5,
            rx_bus_errors: 2,
            ..LinkCounters::default()
        }
    );
    assert_eq!(link.last_bus_error(), Some(ErrorKind::Overrun));
    assert!(link.joint_feedback(Joint::HipLeft).is_some());
    assert!(link.status(Node::Imu).is_none());
}

#[test]
fn poll_is_bounded() {
    let mut bus = MockBus::new(3);
    for i in 0..100u8 {
        bus.push(&imu(i));
    }
    let mut link: CanLink<MockBus, 2> = CanLink::new(bus);
    assert_eq!(link.poll(1), MAX_RX_FRAMES_PER_POLL);
    assert_eq!(link.counters().rx_poll_limit, 1);
    assert_eq!(link.poll(2), 100 - MAX_RX_FRAMES_PER_POLL);
    assert_eq!(link.counters().rx_poll_limit, 1);
    // A HAL stuck returning errors cannot hold the loop either.
    for _ in 0..1000 {
        link.bus_mut().rx.push_back(Err(ErrorKind::Bit));
    }
    assert_eq!(link.poll(3), 0);
    assert_eq!(link.counters().rx_bus_errors, MAX_RX_FRAMES_PER_POLL as u32);
}

#[test]
fn send_and_flush() {
    let mut link: CanLink<MockBus, 4> = CanLink::new(MockBus::new(2));
    let messages: Vec<Message> = Joint::ALL
        .into_iter()
        .map(|j| feedback(j, 1.0, 0))
        .chain([imu(1)])
        .collect();
    for m in &messages[..4] {
        link.send(m).unwrap();
    }
    assert_eq!(link.send(&messages[4]), Err(SendError::QueueFull));
    assert_eq!(link.tx_pending(), 4);
    assert_eq!(link.flush(), 2, "two mailboxes");
    assert_eq!(link.tx_pending(), 2);
    assert_eq!(link.flush(), 0, "mailboxes still full");
    link.bus_mut().drain();
    assert_eq!(link.flush(), 2);
    link.bus_mut().drain();
    let wire: Vec<Message> = link.bus().wire.iter().map(decoded).collect();
    assert_eq!(
        wire,
        messages[..4].to_vec(),
        "FIFO, nothing lost or reordered"
    );
    let c = link.counters();
    assert_eq!((c.tx_queued, c.tx_sent, c.tx_dropped), (4, 4, 1));
}

#[test]
fn newer_frame_supersedes_queued_one() {
    let mut link: CanLink<MockBus, 4> = CanLink::new(MockBus::new(1));
    let old = Message::TorqueCommand(TorqueCommand::new([1.0; 4], 1, true).unwrap());
    let new = Message::TorqueCommand(TorqueCommand::new([2.0; 4], 2, true).unwrap());
    link.send(&imu(0)).unwrap();
    link.send(&old).unwrap();
    link.send(&new).unwrap();
    assert_eq!(link.tx_pending(), 2);
    assert_eq!(link.counters().tx_superseded, 1);
    link.flush();
    link.bus_mut().drain();
    link.flush();
    link.bus_mut().drain();
    let wire: Vec<Message> = link.bus().wire.iter().map(decoded).collect();
    assert_eq!(wire, vec![imu(0), new]);
}

#[test]
fn replaced_and_failed_transmissions() {
    let mut link: CanLink<MockBus, 4> = CanLink::new(MockBus::new(3));
    let low = Message::Heartbeat {
        node: Node::Mcu,
        heartbeat: Heartbeat {
            state: NodeState::Operational,
            counter: 1,
        },
    };
    let high = Message::TorqueCommand(TorqueCommand::limp(3));
    // The HAL swaps a pending low-priority frame out for ours: it is sent later.
    let swapped: MockFrame = low.to_embedded_frame().unwrap();
    link.bus_mut().tx_script.push_back(Ok(Some(swapped)));
    link.send(&high).unwrap();
    assert_eq!(link.flush(), 2, "ours, then the swapped-out frame");
    link.bus_mut().drain();
    let wire: Vec<Message> = link.bus().wire.iter().map(decoded).collect();
    assert_eq!(wire, vec![high, low]);

    // A bus error drops the frame, is counted, and stops this flush.
    link.bus_mut()
        .tx_script
        .push_back(Err(ErrorKind::Acknowledge));
    link.send(&imu(0)).unwrap();
    link.send(&high).unwrap();
    assert_eq!(link.flush(), 0);
    assert_eq!(link.tx_pending(), 1);
    assert_eq!(link.counters().tx_bus_errors, 1);
    assert_eq!(link.last_bus_error(), Some(ErrorKind::Acknowledge));
    assert_eq!(link.flush(), 1);
    link.clear_tx();
    assert_eq!(link.tx_pending(), 0);
}

#[test]
fn frames_the_hal_cannot_carry_are_rejected() {
    let mut link: CanLink<MockBus, 4> = CanLink::new(MockBus::new(3));
    let heartbeat = Message::Heartbeat {
        node: Node::Mcu,
        heartbeat: Heartbeat {
            state: NodeState::Safe,
            counter: 0,
        },
    };
    REFUSED_ID.with(|r| r.set(Some(Node::Mcu.heartbeat_id())));
    assert_eq!(link.send(&heartbeat), Err(SendError::FrameRejected));
    assert_eq!(link.counters().tx_rejected, 1);
    assert_eq!(link.tx_pending(), 0);
    REFUSED_ID.with(|r| r.set(None));
    assert!(link.send(&heartbeat).is_ok());
    assert_eq!(link.flush(), 1);
    let bus = link.release();
    assert_eq!(bus.mailboxes.len(), 1);
}
