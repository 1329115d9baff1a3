//! The CAN HAL end to end over a mock `embedded_can::nb::Can` bus: frames in, a tick,
//! a torque command frame out.

use biped_firmware::can_hal::CanHal;
use biped_firmware::protocol::frame::{CAN_ERR_FLAG, CAN_RTR_FLAG};
use biped_firmware::protocol::{
    self, CanFrame, CanLink, ControllerMode, FaultCode, ImuFlags, ImuSample, Joint, JointFeedback,
    JointFlags, Message, Node, NodeState,
};
use biped_firmware::{Config, FaultReason, Mode, Robot};
use biped_model::Params;

#[path = "common/mock_can.rs"]
mod mock_can;
use mock_can::{feed, BusError, FakeClock, MockBus, POSE};

type Hal = CanHal<MockBus, FakeClock>;

/// A robot asked to stand, on a HAL over an empty mock bus, with the clock at 0.
fn standing_robot() -> (std::rc::Rc<std::cell::Cell<u64>>, Hal, Robot<8>) {
    let time = std::rc::Rc::new(std::cell::Cell::new(0u64));
    let hal: Hal = CanHal::new(MockBus::default(), FakeClock(time.clone()));
    let mut robot: Robot<8> = Robot::new(Config::DEFAULT, Params::RABBIT).expect("valid");
    robot.request_stand();
    (time, hal, robot)
}

#[test]
fn frames_in_torque_command_out() {
    let (time, mut hal, mut robot) = standing_robot();
    let mut enabled = false;
    for k in 0..20u8 {
        // The servos report `disabled` until they have seen an enabled command.
        feed(hal.link_mut().bus_mut(), k, !enabled);
        let rec = robot.tick(&mut hal);
        enabled = rec.enable;
        time.set(time.get() + 1000);
    }
    assert_eq!(robot.mode(), Mode::Stand, "{:?}", robot.fault());
    let tx = &hal.link().bus().tx;
    // 20 torque commands, plus the MCU's Status, Heartbeat and MotionStatus of the first
    // tick.
    assert_eq!(tx.len(), 23);
    let last = Message::parse(tx.last().expect("sent")).expect("valid frame");
    match last {
        Message::TorqueCommand(c) => {
            assert!(c.enable());
            assert!(c
                .torques_nm()
                .iter()
                .all(|t| t.is_finite() && t.abs() <= 80.0));
        }
        other => panic!("unexpected {other:?}"),
    }
    assert_eq!(hal.link().counters().rx_messages, 100);
}

#[test]
fn health_is_published_at_10_hz_and_carries_the_fault() {
    let (time, mut hal, mut robot) = standing_robot();
    let mut enabled = false;
    for k in 0..300u32 {
        // Sensors go silent after 150 ms: the firmware must go safe and say why.
        if k < 150 {
            feed(hal.link_mut().bus_mut(), (k % 16) as u8, !enabled);
        }
        let rec = robot.tick(&mut hal);
        enabled = rec.enable;
        time.set(time.get() + 1000);
    }
    assert_eq!(robot.mode(), Mode::Safe);
    let mut statuses = Vec::new();
    let mut heartbeats = Vec::new();
    let mut motion = Vec::new();
    for f in &hal.link().bus().tx {
        match Message::parse(f).expect("every frame sent is valid") {
            Message::Status { node, status } => {
                assert_eq!(node, Node::Mcu);
                statuses.push(status);
            }
            Message::Heartbeat { node, heartbeat } => {
                assert_eq!(node, Node::Mcu);
                heartbeats.push(heartbeat);
            }
            Message::MotionStatus(m) => motion.push(m.mode()),
            Message::TorqueCommand(_) => {}
            other => panic!("unexpected {other:?}"),
        }
    }
    // Ticks 0, 100 and 200; MotionStatus names the controller's mode, Status the node's.
    assert_eq!(
        motion,
        [
            ControllerMode::Stand,
            ControllerMode::Stand,
            ControllerMode::Safe
        ]
    );
    assert_eq!(statuses.len(), 3);
    assert_eq!(heartbeats.len(), 3);
    assert_eq!(
        heartbeats.iter().map(|h| h.counter).collect::<Vec<_>>(),
        [0, 1, 2]
    );
    assert_eq!(
        statuses.iter().map(|s| s.seq).collect::<Vec<_>>(),
        [0, 1, 2]
    );
    assert_eq!(statuses[1].state, NodeState::Operational);
    assert_eq!(statuses[1].fault, FaultCode::None);
    assert_eq!(statuses[2].state, NodeState::Safe);
    assert_eq!(statuses[2].fault, FaultCode::SensorStale);
    assert!(statuses[2].error_count > 0);
    assert_eq!(heartbeats[2].state, NodeState::Safe);
}

fn feed_imu(bus: &mut MockBus, seq: u8) {
    let imu = ImuSample::new(0.0, 0.0, 9.81, seq, ImuFlags::default()).expect("finite");
    bus.rx.push_back(Message::ImuSample(imu).to_frame());
}

fn feed_joints(bus: &mut MockBus, seq: u8) {
    for (j, a) in Joint::ALL.iter().zip(POSE) {
        let fb = JointFeedback::new(a, 0.0, seq, JointFlags::default()).expect("finite");
        bus.rx.push_back(
            Message::JointFeedback {
                joint: *j,
                feedback: fb,
            }
            .to_frame(),
        );
    }
}

/// A frame as SocketCAN's `read(2)` gives it, with `flags` or-ed into `can_id`.
fn raw_frame(flags: u32, message: &Message) -> CanFrame {
    let mut bytes = message.to_frame().to_bytes();
    let id = u32::from_ne_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]) | flags;
    bytes[..4].copy_from_slice(&id.to_ne_bytes());
    CanFrame::from_bytes(&bytes).expect("valid struct can_frame")
}

/// A robot standing on a healthy bus for 20 ticks.
fn stood_up() -> (std::rc::Rc<std::cell::Cell<u64>>, Hal, Robot<8>) {
    let (time, mut hal, mut robot) = standing_robot();
    let mut enabled = false;
    for k in 0..20u8 {
        feed(hal.link_mut().bus_mut(), k % 16, !enabled);
        enabled = robot.tick(&mut hal).enable;
        time.set(time.get() + 1000);
    }
    assert_eq!(robot.mode(), Mode::Stand, "{:?}", robot.fault());
    (time, hal, robot)
}

#[test]
fn error_and_remote_frames_are_never_decoded() {
    let imu =
        Message::ImuSample(ImuSample::new(0.5, 0.0, 9.81, 3, ImuFlags::default()).expect("finite"));
    let mut bus = MockBus::default();
    // `can_id = 0x2000_0110`, 7 bytes: an error frame whose class bits read as 0x110.
    let error = raw_frame(CAN_ERR_FLAG, &imu);
    assert_eq!(error.can_id(), 0x2000_0110);
    assert_eq!(error.len(), 7);
    bus.rx.push_back(error);
    bus.rx
        .push_back(raw_frame(CAN_ERR_FLAG | CAN_RTR_FLAG, &imu));
    bus.rx.push_back(raw_frame(CAN_RTR_FLAG, &imu));
    let mut link: CanLink<MockBus, 4> = CanLink::new(bus);
    assert_eq!(link.poll(1000), 3);
    assert!(link.imu_sample().is_none(), "decoded a non-data frame");
    let c = link.counters();
    assert_eq!(
        (c.rx_error_frames, c.rx_malformed, c.rx_messages),
        (2, 1, 0)
    );
    link.bus_mut().rx.push_back(imu.to_frame());
    link.poll(2000);
    assert!(link.imu_sample().is_some_and(|s| s.time_us == 2000));
}

/// The IMU goes silent and only error frames that look like IMU samples arrive: the
/// sample ages, is predicted through the ride-through window, and then the firmware goes
/// safe as for any dead IMU.
#[test]
fn error_frames_do_not_keep_a_dead_imu_alive() {
    let (time, mut hal, mut robot) = stood_up();
    let imu =
        Message::ImuSample(ImuSample::new(0.0, 0.0, 9.81, 5, ImuFlags::default()).expect("finite"));
    let window_ticks = Config::DEFAULT.sensors.ride_through_us / 1000;
    let ticks = window_ticks as u8 + 5;
    for k in 0..ticks {
        let bus = hal.link_mut().bus_mut();
        bus.rx.push_back(raw_frame(CAN_ERR_FLAG, &imu));
        feed_joints(bus, (k + 20) % 16);
        robot.tick(&mut hal);
        time.set(time.get() + 1000);
    }
    assert_eq!(robot.mode(), Mode::Safe);
    assert_eq!(robot.fault().map(|f| f.reason), Some(FaultReason::ImuStale));
    assert!(robot.counters().imu_predicted > 0);
    assert_eq!(hal.link().counters().rx_error_frames, u32::from(ticks));
}

/// A replay of recorded torque commands on the live bus: foreign `TorqueCommand`s with
/// sequence numbers of their own, interleaved with the live feedback, and then, as on a
/// 1 Mbit/s bus where 0x100 wins every arbitration, the joints' feedback crowded out
/// while the IMU (0x110, next in priority) still gets through. The reason must name the
/// foreign sender, not the starved joint (`JointStale(HipLeft)`, the first joint checked).
#[test]
fn foreign_torque_commands_are_the_reason_not_the_starved_joints() {
    let (time, mut hal, mut robot) = stood_up();
    let mut safe_after = None;
    for k in 0..20u8 {
        let seq = (k + 20) % 16;
        let recorded = protocol::TorqueCommand::new([3.0, -3.0, 10.0, 10.0], seq ^ 0x9, true)
            .expect("encodable");
        let bus = hal.link_mut().bus_mut();
        bus.rx
            .push_back(Message::TorqueCommand(recorded).to_frame());
        feed_imu(bus, seq);
        if k < 2 {
            feed_joints(bus, seq);
        }
        bus.rx
            .push_back(Message::TorqueCommand(recorded).to_frame());
        let rec = robot.tick(&mut hal);
        if robot.mode() == Mode::Safe && safe_after.is_none() {
            safe_after = Some(k);
            assert!(!rec.enable);
        }
        time.set(time.get() + 1000);
    }
    assert_eq!(safe_after, Some(0), "safe in the first tick that saw one");
    assert_eq!(
        robot.fault().map(|f| f.reason),
        Some(FaultReason::ForeignCommand)
    );
    let c = hal.link().counters();
    assert_eq!(c.rx_foreign_commands, 40);
    assert_eq!(robot.counters().foreign_commands, 20);
    // The live feedback of the first two ticks was taken in, not dropped.
    assert_eq!(
        c.seq_duplicates, 20,
        "only the second copy of each foreign command"
    );
    let hip = hal.link().joint_feedback(protocol::Joint::HipLeft);
    assert_eq!(hip.map(|s| s.time_us), Some(21_000));
}

/// Our own command coming back (a bus that echoes, or loopback) is not foreign.
#[test]
fn an_echo_of_our_own_command_is_not_foreign() {
    let (time, mut hal, mut robot) = stood_up();
    for k in 0..10u8 {
        let echo = *hal
            .link()
            .bus()
            .tx
            .iter()
            .rev()
            .find(|f| f.standard_id() == Some(0x100))
            .expect("a command was sent");
        let bus = hal.link_mut().bus_mut();
        bus.rx.push_back(echo);
        feed(bus, (k + 20) % 16, false);
        robot.tick(&mut hal);
        time.set(time.get() + 1000);
    }
    assert_eq!(robot.mode(), Mode::Stand, "{:?}", robot.fault());
    assert_eq!(hal.link().counters().rx_foreign_commands, 0);
}

/// The echo of a command can come back after the next command was queued (a busy bus, a
/// mailbox that had not sent yet): still our own, not a foreign controller's.
#[test]
fn a_late_echo_of_our_previous_command_is_not_foreign() {
    let (time, mut hal, mut robot) = stood_up();
    let mut previous: Option<CanFrame> = None;
    for k in 0..10u8 {
        let latest = *hal
            .link()
            .bus()
            .tx
            .iter()
            .rev()
            .find(|f| f.standard_id() == Some(0x100))
            .expect("a command was sent");
        let bus = hal.link_mut().bus_mut();
        // The echo of the command before the latest one, one tick late.
        if let Some(late) = previous {
            bus.rx.push_back(late);
        }
        previous = Some(latest);
        feed(bus, (k + 20) % 16, false);
        robot.tick(&mut hal);
        time.set(time.get() + 1000);
    }
    assert_eq!(robot.mode(), Mode::Stand, "{:?}", robot.fault());
    assert_eq!(hal.link().counters().rx_foreign_commands, 0);
}

/// A driver's frame type that carries at most 4 data bytes (as some CAN peripherals'
/// filter-matched FIFOs are configured): `Frame::new` refuses a longer payload.
#[derive(Debug, Clone, Copy)]
struct ShortFrame(CanFrame);

impl embedded_can::Frame for ShortFrame {
    fn new(id: impl Into<embedded_can::Id>, data: &[u8]) -> Option<Self> {
        if data.len() <= 4 {
            CanFrame::new(id, data).map(ShortFrame)
        } else {
            None
        }
    }
    fn new_remote(id: impl Into<embedded_can::Id>, dlc: usize) -> Option<Self> {
        CanFrame::new_remote(id, dlc).map(ShortFrame)
    }
    fn is_extended(&self) -> bool {
        self.0.is_extended()
    }
    fn is_remote_frame(&self) -> bool {
        self.0.is_remote_frame()
    }
    fn id(&self) -> embedded_can::Id {
        self.0.id()
    }
    fn dlc(&self) -> usize {
        self.0.dlc()
    }
    fn data(&self) -> &[u8] {
        self.0.data()
    }
}

impl protocol::RxFrame for ShortFrame {
    fn is_error_frame(&self) -> bool {
        false
    }
}

#[derive(Default)]
struct ShortFrameBus {
    tx: Vec<ShortFrame>,
}

impl embedded_can::nb::Can for ShortFrameBus {
    type Frame = ShortFrame;
    type Error = BusError;
    fn transmit(&mut self, frame: &ShortFrame) -> nb::Result<Option<ShortFrame>, BusError> {
        self.tx.push(*frame);
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<ShortFrame, BusError> {
        Err(nb::Error::WouldBlock)
    }
}

/// A message the bus's frame type cannot carry is `FrameRejected`, named as such (not a
/// bus error), from both the command and the health report; what fits still goes out.
#[test]
fn a_frame_the_bus_cannot_carry_is_frame_rejected() {
    use biped_firmware::hal::{Actuators, HealthReport, JointCommand};
    use biped_firmware::ActuatorError;

    let time = std::rc::Rc::new(std::cell::Cell::new(0u64));
    let mut hal: CanHal<ShortFrameBus, FakeClock> =
        CanHal::new(ShortFrameBus::default(), FakeClock(time));
    // A TorqueCommand is 7 bytes.
    assert_eq!(
        hal.command(&JointCommand::DISABLED),
        Err(ActuatorError::FrameRejected)
    );
    // A Status is 8 bytes; the 2-byte Heartbeat fits and is sent.
    let health = HealthReport {
        mode: Mode::Idle,
        fault: None,
        safe_action: None,
        predicted: 0,
        error_count: 0,
        overruns: 0,
        steps: 0,
        walk_command_mps: None,
        step_speed_mps: None,
        walk_refused: None,
    };
    // Status and MotionStatus are 8 bytes: both refused.
    assert_eq!(hal.report(&health), Err(ActuatorError::FrameRejected));
    assert_eq!(hal.link().counters().tx_rejected, 3);
    let sent: Vec<_> = hal
        .link()
        .bus()
        .tx
        .iter()
        .map(|f| f.0.standard_id())
        .collect();
    assert_eq!(sent, [Some(Node::Mcu.heartbeat_id())]);

    // The robot counts each refusal as a command error and carries on.
    let mut robot: Robot<8> = Robot::new(Config::DEFAULT, Params::RABBIT).expect("valid");
    robot.tick(&mut hal);
    assert_eq!(robot.counters().command_errors, 2, "command and report");
}
