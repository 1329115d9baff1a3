//! The host's `MotionCommand` (0x200): its wire format, and the Robot driven by it over
//! the CAN HAL (mode requests, the speed range, the stale-command stop).

use biped_firmware::can_hal::CanHal;
use biped_firmware::hal::Actuators as _;
use biped_firmware::protocol::{
    CanFrame, ControllerMode, Message, MotionCommand, MotionCommandPacket, MotionMode,
    MotionStatus, MotionStatusPacket, ProtocolError, WalkRefusal,
};
use biped_firmware::{Config, HealthReport, Mode, Robot};
use biped_model::Params;

#[path = "common/mock_can.rs"]
mod mock_can;
use mock_can::{feed, FakeClock, MockBus};

type Hal = CanHal<MockBus, FakeClock>;

fn command(mode: MotionMode, speed: f32, seq: u8) -> CanFrame {
    Message::MotionCommand(MotionCommand::new(mode, speed, seq).expect("finite")).to_frame()
}

/// A robot on the CAN HAL, fed sensor frames each tick; `host(tick)` gives the host's
/// frame for that tick, if any. Returns the robot after `ticks`.
fn run(ticks: u32, host: impl Fn(u32) -> Option<CanFrame>) -> (Robot<8>, Vec<Option<f32>>) {
    let (robot, requests, _) = run_sent(ticks, host);
    (robot, requests)
}

/// [`run`], also returning every frame the MCU sent.
fn run_sent(
    ticks: u32,
    host: impl Fn(u32) -> Option<CanFrame>,
) -> (Robot<8>, Vec<Option<f32>>, Vec<CanFrame>) {
    let time = std::rc::Rc::new(std::cell::Cell::new(0u64));
    let mut hal: Hal = CanHal::new(MockBus::default(), FakeClock(time.clone()));
    let mut robot: Robot<8> = Robot::new(Config::DEFAULT, Params::RABBIT).expect("valid");
    let mut enabled = false;
    let mut requests = Vec::new();
    for k in 0..ticks {
        feed(hal.link_mut().bus_mut(), (k % 16) as u8, !enabled);
        if let Some(f) = host(k) {
            hal.link_mut().bus_mut().rx.push_back(f);
        }
        let rec = robot.tick(&mut hal);
        enabled = rec.enable;
        requests.push(robot.walk_request());
        time.set(time.get() + 1000);
    }
    let sent = std::mem::take(&mut hal.link_mut().bus_mut().tx);
    (robot, requests, sent)
}

#[test]
fn layout_round_trip_and_refusals() {
    let c = MotionCommand::new(MotionMode::Walk, 0.83, 7).unwrap();
    let frame = Message::MotionCommand(c).to_frame();
    assert_eq!(frame.can_id(), 0x200);
    assert_eq!(frame.data(), &[2, 83, 0, 7]);
    match Message::parse(&frame).unwrap() {
        Message::MotionCommand(d) => {
            assert_eq!(d.mode(), MotionMode::Walk);
            assert!((d.speed_mps() - 0.83).abs() < 1e-6);
            assert_eq!(d.seq(), 7);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        MotionCommand::new(MotionMode::Walk, f32::NAN, 0),
        Err(ProtocolError::NotFinite)
    );
    // Mode 3 and the reserved bits are refused.
    for bytes in [[3u8, 0, 0, 0], [0x06, 0, 0, 0], [0x80, 0, 0, 0]] {
        assert_eq!(
            MotionCommand::parse(&MotionCommandPacket::new_unchecked(&bytes[..])),
            Err(ProtocolError::ReservedBitsSet),
            "{bytes:?}"
        );
    }
    // Priority: it never outranks the control traffic.
    const {
        assert!(MotionCommand::ID > biped_firmware::protocol::TorqueCommand::ID);
        assert!(MotionCommand::ID > 0x124);
    };
}

#[test]
fn walk_request_over_can_and_the_speed_range() {
    // A walk at 5 m/s (outside the library) is refused and counted; 0.8 m/s is taken.
    let (robot, requests) = run(50, |k| match k {
        0 => Some(command(MotionMode::Stand, 0.0, 0)),
        10 => Some(command(MotionMode::Walk, 5.0, 1)),
        20 => Some(command(MotionMode::Walk, 0.8, 2)),
        _ => None,
    });
    assert_eq!(robot.mode(), Mode::Stand, "{:?}", robot.fault());
    assert_eq!(robot.motion_commands_refused(), 1);
    assert_eq!(requests[15], None, "refused speed changed the request");
    assert!((requests[25].unwrap() - 0.8).abs() < 1e-6);
}

#[test]
fn stale_walk_command_stops_walking_and_idle_goes_limp() {
    let timeout_ms = Config::DEFAULT.motion_command_timeout_ms;
    let (robot, requests) = run(timeout_ms + 100, |k| match k {
        0 => Some(command(MotionMode::Walk, 0.5, 0)),
        _ => None,
    });
    // Kept for the timeout, then walking stops; the robot keeps standing.
    assert!(requests[(timeout_ms - 10) as usize].is_some());
    assert_eq!(requests.last().copied().flatten(), None);
    assert_eq!(robot.mode(), Mode::Stand, "{:?}", robot.fault());

    let (robot, _) = run(30, |k| match k {
        0 => Some(command(MotionMode::Stand, 0.0, 0)),
        20 => Some(command(MotionMode::Idle, 0.0, 1)),
        _ => None,
    });
    assert_eq!(robot.mode(), Mode::Idle);
}

#[test]
fn the_library_ends_sent_over_the_wire_are_taken() {
    // 0.30 m/s is raw 30, which decodes to 0.29999998: below the slowest gait by rounding
    // only. Each end of the library and the ends' LSB neighbours outside are tried.
    let lo = biped_firmware::walk::min_speed_mps();
    let hi = biped_firmware::walk::max_speed_mps();
    let (robot, requests) = run(60, |k| match k {
        0 => Some(command(MotionMode::Stand, 0.0, 0)),
        10 => Some(command(MotionMode::Walk, lo, 1)),
        20 => Some(command(MotionMode::Walk, hi, 2)),
        30 => Some(command(MotionMode::Walk, lo - 0.01, 3)),
        40 => Some(command(MotionMode::Walk, hi + 0.01, 4)),
        _ => None,
    });
    let near =
        |r: Option<f32>, v: f32| r.is_some_and(|r| (r - v).abs() < 1e-6 && r >= lo && r <= hi);
    assert!(
        near(requests[15], lo),
        "the slowest gait over the wire: {:?}",
        requests[15]
    );
    assert!(
        near(requests[25], hi),
        "the fastest gait over the wire: {:?}",
        requests[25]
    );
    assert!(
        near(requests[55], hi),
        "a step outside changed the request: {:?}",
        requests[55]
    );
    assert_eq!(robot.motion_commands_refused(), 2);
    const { assert!(biped_firmware::WALK_SPEED_TOLERANCE_MPS < 0.01) };
}

/// The MCU answers with `MotionStatus` (0x201) beside its `Status`: the controller's mode,
/// which `Status` (node state Operational for Idle, Stand and Walk alike) does not carry.
#[test]
fn the_mcu_reports_its_controller_mode_in_motion_status() {
    let (robot, _, sent) = run_sent(350, |k| match k {
        0 => Some(command(MotionMode::Stand, 0.0, 0)),
        250 => Some(command(MotionMode::Idle, 0.0, 1)),
        _ => None,
    });
    assert_eq!(robot.mode(), Mode::Idle);
    let reports: Vec<MotionStatus> = sent
        .iter()
        .filter_map(|f| match Message::parse(f) {
            Ok(Message::MotionStatus(m)) => Some(m),
            _ => None,
        })
        .collect();
    // One per housekeeping period (100 ms), from the first tick.
    assert_eq!(reports.len(), 4, "{reports:?}");
    let modes: Vec<_> = reports.iter().map(|m| m.mode()).collect();
    assert_eq!(
        modes,
        [
            ControllerMode::Stand,
            ControllerMode::Stand,
            ControllerMode::Stand,
            ControllerMode::Idle
        ]
    );
    assert!(reports
        .iter()
        .all(|m| m.steps() == 0 && m.speed_command_mps() == 0.0));
    let seqs: Vec<_> = reports.iter().map(|m| m.seq()).collect();
    assert_eq!(seqs, [0, 1, 2, 3]);
}

#[test]
fn motion_status_layout_and_refusals() {
    let m = MotionStatus::new(ControllerMode::Walk, 513, 0.8, -0.25, 9).unwrap();
    let frame = Message::MotionStatus(m).to_frame();
    assert_eq!(frame.can_id(), 0x201);
    assert_eq!(frame.data(), &[2, 0x01, 0x02, 80, 0, 0xE7, 0xFF, 9]);
    match Message::parse(&frame) {
        Ok(Message::MotionStatus(d)) => {
            assert_eq!(
                (d.mode(), d.steps(), d.seq()),
                (ControllerMode::Walk, 513, 9)
            );
            assert!((d.speed_command_mps() - 0.8).abs() < 1e-6);
            assert!((d.step_speed_mps() + 0.25).abs() < 1e-6);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        MotionStatus::new(ControllerMode::Safe, 0, f32::NAN, 0.0, 0),
        Err(ProtocolError::NotFinite)
    );
    // Bits 2..4 say why a walk was refused (code 1: the stand did not settle); codes 2
    // and 3 and the reserved bits 4..8 are refused.
    let refused = m.with_walk_refused(Some(WalkRefusal::LaunchUnsettled));
    let rframe = Message::MotionStatus(refused).to_frame();
    assert_eq!(rframe.data(), &[2 | 0x04, 0x01, 0x02, 80, 0, 0xE7, 0xFF, 9]);
    match Message::parse(&rframe) {
        Ok(Message::MotionStatus(d)) => {
            assert_eq!(d.walk_refused(), Some(WalkRefusal::LaunchUnsettled));
            assert_eq!(
                (d.mode(), d.steps(), d.seq()),
                (ControllerMode::Walk, 513, 9)
            );
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(m.walk_refused(), None);
    for bit in [0x08u8, 0x0C, 0x10, 0x80] {
        let mut bytes = *frame.data().first_chunk::<8>().unwrap();
        bytes[0] |= bit;
        assert_eq!(
            MotionStatus::parse(&MotionStatusPacket::new_unchecked(&bytes[..])),
            Err(ProtocolError::ReservedBitsSet),
            "{bit:#x}"
        );
    }
    const { assert!(MotionStatus::ID > MotionCommand::ID && MotionStatus::ID < 0x300) };
}

/// A refused walk reaches the host: the `HealthReport`'s refusal goes out in
/// `MotionStatus` (that the Robot's report carries its refusal is tested in
/// `walk_closed_loop.rs`, `a_stand_that_does_not_settle_refuses_the_walk`).
#[test]
fn the_mcu_reports_a_refused_walk_in_motion_status() {
    let time = std::rc::Rc::new(std::cell::Cell::new(0u64));
    let mut hal: Hal = CanHal::new(MockBus::default(), FakeClock(time));
    let mut sent = Vec::new();
    for refused in [None, Some(WalkRefusal::LaunchUnsettled)] {
        let health = HealthReport {
            mode: Mode::Stand,
            fault: None,
            safe_action: None,
            predicted: 0,
            error_count: 0,
            overruns: 0,
            steps: 0,
            walk_command_mps: None,
            step_speed_mps: None,
            walk_refused: refused,
        };
        hal.report(&health).expect("sent");
        let frames = std::mem::take(&mut hal.link_mut().bus_mut().tx);
        sent.extend(frames.iter().filter_map(|f| match Message::parse(f) {
            Ok(Message::MotionStatus(m)) => Some((m.mode(), m.walk_refused())),
            _ => None,
        }));
    }
    assert_eq!(
        sent,
        [
            (ControllerMode::Stand, None),
            (ControllerMode::Stand, Some(WalkRefusal::LaunchUnsettled))
        ]
    );
}
