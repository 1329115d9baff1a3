//! Messages: round trips, range limits, NaN, every parse error, sequence tracking and the
//! bus budget.

use biped_firmware::protocol::budget::{self, Stuffing};
use biped_firmware::protocol::torque_command;
use biped_firmware::protocol::{
    message_spec, CanFrame, FaultCode, Heartbeat, HeartbeatPacket, ImuFlags, ImuSample,
    ImuSamplePacket, Joint, JointFeedback, JointFeedbackPacket, JointFlags, Message, Node,
    NodeState, ProtocolError, SeqEvent, SeqTracker, SeqWidth, Status, StatusPacket, TorqueCommand,
    TorqueCommandPacket, MESSAGES,
};
use embedded_can::{ExtendedId, StandardId};

fn round_trip(message: &Message) -> Message {
    let frame = message.to_frame();
    assert_eq!(frame.standard_id(), Some(message.id()));
    assert_eq!(frame.len(), message.dlc());
    Message::parse(&frame).expect("own frame parses")
}

fn within(a: f32, b: f32, step: f32) -> bool {
    (a - b).abs() <= step * 1.0001
}

#[test]
fn torque_command_round_trip() {
    let torques = [12.345, -0.039, 81.88, -70.0];
    let command = TorqueCommand::new(torques, 7, true).unwrap();
    let Message::TorqueCommand(back) = round_trip(&Message::TorqueCommand(command)) else {
        panic!("wrong kind");
    };
    for joint in Joint::ALL {
        assert!(
            within(back.torque_nm(joint), command.torque_nm(joint), 0.04),
            "{joint:?}: {} vs {}",
            back.torque_nm(joint),
            command.torque_nm(joint)
        );
    }
    assert_eq!(back.torques_nm()[0], back.torque_nm(Joint::HipLeft));
    assert_eq!((back.seq(), back.enable()), (7, true));
    // A decoded command re-encodes to the same bytes and the same values.
    assert_eq!(
        round_trip(&Message::TorqueCommand(back)),
        Message::TorqueCommand(back)
    );
}

#[test]
fn torque_command_layout() {
    // hip_left = +1 code, hip_right = -1 code, knee_left = 2047, knee_right = -2047.
    let command = TorqueCommand::new([0.04, -0.04, 81.88, -81.88], 0xA, true).unwrap();
    let frame = Message::TorqueCommand(command).to_frame();
    assert_eq!(frame.len(), 7);
    let mut bytes = [0u8; 8];
    bytes[..7].copy_from_slice(frame.data());
    let word = u64::from_le_bytes(bytes);
    assert_eq!(word & 0xFFF, 1);
    assert_eq!((word >> 12) & 0xFFF, 0xFFF);
    assert_eq!((word >> 24) & 0xFFF, 0x7FF);
    assert_eq!((word >> 36) & 0xFFF, 0x801);
    assert_eq!((word >> 48) & 0xF, 0xA);
    assert_eq!((word >> 52) & 1, 1);
    assert_eq!(word >> 53, 0);
}

#[test]
fn torque_command_saturates_and_refuses_nan() {
    let command = TorqueCommand::new([1e6, -1e6, 81.91, f32::MAX], 3, true).unwrap();
    let Message::TorqueCommand(back) = round_trip(&Message::TorqueCommand(command)) else {
        panic!()
    };
    let max = TorqueCommand::MAX_TORQUE_NM;
    assert!((max - 81.88).abs() < 1e-4);
    assert_eq!(back.torques_nm(), [max, -max, max, max]);
    // The edges: the firmware's 80 N m saturation is representable, 81.90 (nearest code
    // 2048) saturates to the top code, just inside the top code rounds onto it.
    let edges = TorqueCommand::new([80.0, -80.0, 81.90, -81.87], 0, true).unwrap();
    let frame = Message::TorqueCommand(edges).to_frame();
    let packet = TorqueCommandPacket::new_checked(frame.data()).unwrap();
    assert_eq!(
        Joint::ALL.map(|j| packet.torque_raw(j)),
        [2000, -2000, 2047, -2047]
    );
    let Ok(Message::TorqueCommand(back)) = Message::parse(&frame) else {
        panic!()
    };
    assert!(within(back.torque_nm(Joint::HipLeft), 80.0, 1e-4));
    assert!(within(back.torque_nm(Joint::HipRight), -80.0, 1e-4));
    assert_eq!(back.torque_nm(Joint::KneeLeft), max);
    assert_eq!(back.torque_nm(Joint::KneeRight), -max);
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        assert_eq!(
            TorqueCommand::new([0.0, bad, 0.0, 0.0], 0, false),
            Err(ProtocolError::NotFinite)
        );
    }
    // The counter is taken modulo 16.
    assert_eq!(TorqueCommand::new([0.0; 4], 0x35, true).unwrap().seq(), 5);
    let limp = TorqueCommand::limp(18);
    assert_eq!(
        (limp.seq(), limp.enable(), limp.torques_nm()),
        (2, false, [0.0; 4])
    );
}

#[test]
fn torque_command_reserved_bits_are_refused() {
    let mut data = [0u8; 7];
    let mut packet = TorqueCommandPacket::new_checked(&mut data[..]).unwrap();
    TorqueCommand::limp(0).emit(&mut packet);
    for bits in 1..8u8 {
        packet.set_reserved(bits);
        assert_eq!(
            TorqueCommand::parse(&packet),
            Err(ProtocolError::ReservedBitsSet)
        );
    }
    packet.set_reserved(0);
    assert!(TorqueCommand::parse(&packet).is_ok());
    data[6] |= 0x20;
    assert_eq!(
        Message::parse(&CanFrame::standard(0x100, &data).unwrap()),
        Err(ProtocolError::ReservedBitsSet)
    );
    // The old 8-byte frame is refused by length.
    assert!(matches!(
        Message::parse(&CanFrame::standard(0x100, &[0u8; 8]).unwrap()),
        Err(ProtocolError::WrongLength {
            id: 0x100,
            expected: 7,
            actual: 8
        })
    ));
}

#[test]
fn torque_packet_accessors() {
    let mut data = [0u8; 8];
    let mut packet = TorqueCommandPacket::new_unchecked(&mut data);
    packet.set_torque_raw(Joint::KneeLeft, -2048);
    packet.set_torque_raw(Joint::HipRight, i16::MAX);
    packet.set_seq(0x1F);
    packet.set_enable(true);
    assert_eq!(
        packet.torque_raw(Joint::KneeLeft),
        -2047,
        "saturated to the symmetric range"
    );
    assert_eq!(packet.torque_raw(Joint::HipRight), 2047);
    assert_eq!(packet.torque_raw(Joint::HipLeft), 0);
    assert_eq!(packet.seq(), 0xF);
    assert!(packet.enable());
    assert_eq!(packet.reserved(), 0);
    // The most negative code (never emitted) reads as the range limit.
    let mut raw = [0u8; 7];
    raw[0] = 0x00;
    raw[1] = 0x08; // bits 0..12 = 0x800 = -2048
    let command = TorqueCommand::parse(&TorqueCommandPacket::new_unchecked(&raw)).unwrap();
    assert_eq!(
        command.torque_nm(Joint::HipLeft),
        -TorqueCommand::MAX_TORQUE_NM
    );
    assert_eq!(
        TorqueCommandPacket::new_checked(&raw[..6]).err(),
        Some(ProtocolError::Truncated)
    );
    assert!(TorqueCommandPacket::new_checked(&[0u8; 12][..]).is_ok());
    assert_eq!(
        TorqueCommandPacket::new_unchecked(&raw[..])
            .into_inner()
            .len(),
        7
    );
}

#[test]
fn imu_sample_round_trip_and_limits() {
    let flags = ImuFlags {
        gyro_fault: true,
        accel_fault: false,
        saturated: false,
    };
    let sample = ImuSample::new(-1.2345, 0.4321, 9.80665, 11, flags).unwrap();
    let Message::ImuSample(back) = round_trip(&Message::ImuSample(sample)) else {
        panic!()
    };
    assert!(within(back.gyro_z_rad_s(), -1.2345, 0.001));
    assert!(within(back.accel_x_m_s2(), 0.4321, 0.002));
    assert!(within(back.accel_y_m_s2(), 9.80665, 0.002));
    assert_eq!((back.seq(), back.flags()), (11, flags));

    // Out of range: saturated, and the flag says so.
    let wild = ImuSample::new(100.0, -70.0, 65.0, 0, ImuFlags::default()).unwrap();
    let Message::ImuSample(back) = round_trip(&Message::ImuSample(wild)) else {
        panic!()
    };
    assert_eq!(back.gyro_z_rad_s(), ImuSample::MAX_GYRO_RAD_S);
    assert_eq!(back.accel_x_m_s2(), -ImuSample::MAX_ACCEL_M_S2);
    assert!(within(back.accel_y_m_s2(), 65.0, 0.002));
    assert!(back.flags().saturated);
    // In range: the flag is left alone.
    let Message::ImuSample(back) = round_trip(&Message::ImuSample(sample)) else {
        panic!()
    };
    assert!(!back.flags().saturated);

    assert_eq!(
        ImuSample::new(f32::NAN, 0.0, 0.0, 0, ImuFlags::default()),
        Err(ProtocolError::NotFinite)
    );
    assert_eq!(
        ImuSample::new(0.0, 0.0, f32::INFINITY, 0, ImuFlags::default()),
        Err(ProtocolError::NotFinite)
    );
}

#[test]
fn imu_sample_layout_and_reserved_bit() {
    let sample = ImuSample::new(
        0.001,
        -0.002,
        65.534,
        9,
        ImuFlags {
            gyro_fault: false,
            accel_fault: true,
            saturated: true,
        },
    )
    .unwrap();
    let frame = Message::ImuSample(sample).to_frame();
    assert_eq!(frame.data(), &[0x01, 0x00, 0xFF, 0xFF, 0xFF, 0x7F, 0x69]);
    let mut data = [0u8; 7];
    data.copy_from_slice(frame.data());
    let mut packet = ImuSamplePacket::new_checked(&mut data).unwrap();
    assert_eq!(packet.gyro_z_raw(), 1);
    assert_eq!(packet.accel_x_raw(), -1);
    assert_eq!(packet.accel_y_raw(), 32767);
    packet.set_reserved(true);
    assert_eq!(packet.reserved(), 1);
    assert_eq!(
        ImuSample::parse(&packet),
        Err(ProtocolError::ReservedBitsSet)
    );
    packet.set_gyro_z_raw(i16::MIN);
    packet.set_accel_x_raw(5);
    packet.set_accel_y_raw(-5);
    packet.set_seq(3);
    packet.set_flags(ImuFlags::default());
    packet.set_reserved(false);
    let back = ImuSample::parse(&packet).unwrap();
    assert_eq!(back.gyro_z_rad_s(), -ImuSample::MAX_GYRO_RAD_S);
    assert_eq!((back.seq(), back.flags()), (3, ImuFlags::default()));
    assert_eq!(
        ImuSamplePacket::new_checked(&[0u8; 6]).err(),
        Some(ProtocolError::Truncated)
    );
}

#[test]
fn joint_feedback_round_trip_every_joint() {
    for (i, joint) in Joint::ALL.into_iter().enumerate() {
        let flags = JointFlags {
            fault: i == 0,
            cmd_timeout: i == 1,
            torque_limited: i == 2,
            disabled: i == 3,
        };
        let feedback =
            JointFeedback::new(-3.1 + i as f32, 20.0 - 15.0 * i as f32, i as u8 + 12, flags)
                .unwrap();
        let message = Message::JointFeedback { joint, feedback };
        assert_eq!(message.id(), 0x121 + i as u16);
        assert_eq!(message.sender(), joint.node());
        let Message::JointFeedback {
            joint: back_joint,
            feedback: back,
        } = round_trip(&message)
        else {
            panic!()
        };
        assert_eq!(back_joint, joint);
        assert!(within(back.angle_rad(), feedback.angle_rad(), 0.0001));
        assert!(within(
            back.velocity_rad_s(),
            feedback.velocity_rad_s(),
            0.002
        ));
        assert_eq!((back.seq(), back.flags()), (feedback.seq(), flags));
    }
}

#[test]
fn joint_feedback_limits() {
    let feedback = JointFeedback::new(-4.0, 100.0, 0, JointFlags::default()).unwrap();
    let Message::JointFeedback { feedback: back, .. } = round_trip(&Message::JointFeedback {
        joint: Joint::KneeRight,
        feedback,
    }) else {
        panic!()
    };
    assert_eq!(back.angle_rad(), -JointFeedback::MAX_ANGLE_RAD);
    assert_eq!(back.velocity_rad_s(), JointFeedback::MAX_VELOCITY_RAD_S);
    const { assert!(JointFeedback::MAX_ANGLE_RAD > core::f32::consts::PI) };
    assert_eq!(
        JointFeedback::new(0.0, f32::NAN, 0, JointFlags::default()),
        Err(ProtocolError::NotFinite)
    );
    let mut data = [0u8; 5];
    let mut packet = JointFeedbackPacket::new_checked(&mut data).unwrap();
    packet.set_angle_raw(-12345);
    packet.set_velocity_raw(321);
    packet.set_seq(17);
    packet.set_flags(JointFlags {
        fault: true,
        cmd_timeout: false,
        torque_limited: true,
        disabled: false,
    });
    assert_eq!(
        (packet.angle_raw(), packet.velocity_raw(), packet.seq()),
        (-12345, 321, 1)
    );
    assert_eq!(data[4], 0x51);
}

#[test]
fn status_and_heartbeat_round_trip() {
    for node in Node::ALL {
        for (state, fault) in NodeState::ALL.into_iter().zip(FaultCode::ALL) {
            let status = Status {
                state,
                fault,
                error_count: 0xBEEF,
                detail: u16::from(node.id()) * 1000,
                temperature_c: Some(-40),
                seq: 200,
            };
            let message = Message::Status { node, status };
            assert_eq!(message.id(), 0x300 + u16::from(node.id()));
            assert_eq!(round_trip(&message), message);
            let heartbeat = Message::Heartbeat {
                node,
                heartbeat: Heartbeat {
                    state,
                    counter: 255,
                },
            };
            assert_eq!(heartbeat.id(), 0x700 + u16::from(node.id()));
            assert_eq!(round_trip(&heartbeat), heartbeat);
        }
    }
    let status = |temperature_c| Status {
        state: NodeState::Operational,
        fault: FaultCode::None,
        error_count: 0,
        detail: 0,
        temperature_c,
        seq: 0,
    };
    let back = |s| match round_trip(&Message::Status {
        node: Node::Imu,
        status: s,
    }) {
        Message::Status { status, .. } => status.temperature_c,
        _ => panic!(),
    };
    assert_eq!(back(status(None)), None);
    assert_eq!(back(status(Some(127))), Some(127));
    assert_eq!(
        back(status(Some(-128))),
        Some(-127),
        "-128 is the 'not measured' code"
    );
    let frame = Message::Status {
        node: Node::Mcu,
        status: Status {
            error_count: 0x0102,
            detail: 0x0304,
            seq: 0x77,
            ..status(Some(-2))
        },
    }
    .to_frame();
    assert_eq!(frame.data(), &[1, 0, 0x02, 0x01, 0x04, 0x03, 0xFE, 0x77]);
    assert_eq!(frame.standard_id(), Some(0x30A));
}

#[test]
fn status_invalid_codes_are_refused() {
    let mut data = [0u8; 8];
    let mut packet = StatusPacket::new_checked(&mut data).unwrap();
    packet.set_state(5);
    assert_eq!(
        Status::parse(&packet),
        Err(ProtocolError::InvalidNodeState(5))
    );
    packet.set_state(4);
    packet.set_fault(11);
    assert_eq!(
        Status::parse(&packet),
        Err(ProtocolError::InvalidFaultCode(11))
    );
    packet.set_fault(10);
    packet.set_temperature(-128);
    assert_eq!(Status::parse(&packet).unwrap().temperature_c, None);
    assert_eq!(
        Message::parse(&CanFrame::standard(0x705, &[9, 0]).unwrap()),
        Err(ProtocolError::InvalidNodeState(9))
    );
    let mut hb = [0u8; 2];
    let mut packet = HeartbeatPacket::new_checked(&mut hb).unwrap();
    packet.set_state(3);
    packet.set_counter(42);
    assert_eq!(
        Heartbeat::parse(&packet),
        Ok(Heartbeat {
            state: NodeState::Fault,
            counter: 42
        })
    );
    assert_eq!(
        HeartbeatPacket::new_checked(&[0u8; 1]).err(),
        Some(ProtocolError::Truncated)
    );
    assert_eq!(
        StatusPacket::new_checked(&[0u8; 7]).err(),
        Some(ProtocolError::Truncated)
    );
}

#[test]
fn message_parse_errors_are_distinct() {
    let ok = Message::TorqueCommand(TorqueCommand::limp(0)).to_frame();
    assert!(Message::parse(&ok).is_ok());
    let id = StandardId::new(0x100).unwrap();
    assert_eq!(
        Message::parse(&CanFrame::remote_frame(id, 7).unwrap()),
        Err(ProtocolError::RemoteFrame)
    );
    assert_eq!(
        Message::parse(&CanFrame::data_frame(ExtendedId::new(0x100).unwrap(), ok.data()).unwrap()),
        Err(ProtocolError::ExtendedFrame)
    );
    assert_eq!(
        Message::parse(&CanFrame::error_frame(0x40, [0; 8]).unwrap()),
        Err(ProtocolError::ErrorFrame)
    );
    assert_eq!(
        Message::parse(&CanFrame::standard(0x101, ok.data()).unwrap()),
        Err(ProtocolError::UnknownId(0x101))
    );
    assert_eq!(
        Message::parse(&CanFrame::standard(0x100, &[0; 6]).unwrap()),
        Err(ProtocolError::WrongLength {
            id: 0x100,
            expected: 7,
            actual: 6
        })
    );
    for unknown in [
        0x000, 0x120, 0x125, 0x1FF, 0x202, 0x300, 0x306, 0x309, 0x30C, 0x700, 0x7FF,
    ] {
        assert_eq!(
            Message::parse_payload(unknown, &[0; 8]),
            Err(ProtocolError::UnknownId(unknown)),
            "{unknown:#x}"
        );
    }
    assert_eq!(
        Message::parse_payload(0x110, &[0; 300]),
        Err(ProtocolError::WrongLength {
            id: 0x110,
            expected: 7,
            actual: 255
        })
    );
    // Distinct, displayable.
    let text = ProtocolError::WrongLength {
        id: 0x121,
        expected: 5,
        actual: 3,
    }
    .to_string();
    assert_eq!(text, "id 0x121: DLC 3, expected 5");
}

#[test]
fn every_id_in_the_table_parses_and_nothing_else_does() {
    for id in 0..=0x7FFu16 {
        let spec = message_spec(id);
        let data = [0u8; 8];
        let len = spec.map_or(8, |s| usize::from(s.dlc));
        match Message::parse_payload(id, &data[..len]) {
            Ok(message) => {
                let spec = spec.expect("parsed id has a spec");
                assert_eq!(message.id(), id);
                assert_eq!(message.dlc(), spec.dlc);
                assert_eq!(message.sender(), spec.sender);
            }
            // All-zero bytes are a valid payload of every message.
            Err(e) => {
                assert_eq!(e, ProtocolError::UnknownId(id));
                assert!(spec.is_none());
            }
        }
    }
    assert_eq!(MESSAGES.len(), 22);
    assert!(MESSAGES.windows(2).all(|w| w[0].id < w[1].id));
}

#[test]
fn embedded_frame_conversion() {
    let message = Message::JointFeedback {
        joint: Joint::HipRight,
        feedback: JointFeedback::new(1.0, -1.0, 3, JointFlags::default()).unwrap(),
    };
    let frame: CanFrame = message.to_embedded_frame().unwrap();
    assert_eq!(frame, message.to_frame());
    assert_eq!(Message::parse_frame(&frame).unwrap(), round_trip(&message));
}

#[test]
fn node_and_joint_numbering() {
    for (i, joint) in Joint::ALL.into_iter().enumerate() {
        assert_eq!(joint.index(), i);
        assert_eq!(usize::from(joint.number()), i + 1);
        assert_eq!(Joint::from_index(i), Some(joint));
        assert_eq!(Joint::from_number(joint.number()), Some(joint));
        assert_eq!(Joint::from_feedback_id(joint.feedback_id()), Some(joint));
        assert_eq!(joint.node().id(), joint.number());
        assert_eq!(joint.node().joint(), Some(joint));
    }
    assert_eq!(Joint::from_index(4), None);
    assert_eq!(Joint::from_number(0), None);
    assert_eq!(Joint::from_feedback_id(0x120), None);
    assert_eq!(Joint::from_feedback_id(0x125), None);
    for (i, node) in Node::ALL.into_iter().enumerate() {
        assert_eq!(node.index(), i);
        assert_eq!(Node::from_id(node.id()), Some(node));
    }
    assert_eq!(Node::Mcu.id(), 0x0A);
    assert_eq!(Node::Imu.id(), 5);
    assert_eq!(Node::Imu.joint(), None);
    assert_eq!(Node::from_id(0), None);
    assert_eq!(Node::from_id(6), None);
}

#[test]
fn seq_tracker_4_bit() {
    let mut t = SeqTracker::new(SeqWidth::Bits4);
    assert_eq!(t.observe(14), SeqEvent::First);
    assert_eq!(t.observe(15), SeqEvent::InOrder);
    assert_eq!(t.observe(0), SeqEvent::InOrder, "wraps 15 -> 0");
    assert_eq!(t.observe(3), SeqEvent::Gap { lost: 2 });
    assert_eq!(t.observe(3), SeqEvent::Duplicate);
    assert_eq!(
        t.observe(1),
        SeqEvent::Gap { lost: 13 },
        "3 -> 1 skips 4..=15, 0"
    );
    assert_eq!(t.observe(0x12), SeqEvent::InOrder, "reduced modulo 16");
    assert_eq!((t.received(), t.lost(), t.duplicates()), (7, 15, 1));
    assert_eq!(t.last(), Some(2));
    t.resync();
    assert_eq!(t.observe(9), SeqEvent::First);
    assert_eq!(t.lost(), 15);
    assert_eq!(t.width(), SeqWidth::Bits4);
}

#[test]
fn seq_tracker_8_bit() {
    let mut t = SeqTracker::new(SeqWidth::Bits8);
    assert_eq!(t.observe(250), SeqEvent::First);
    assert_eq!(t.observe(255), SeqEvent::Gap { lost: 4 });
    assert_eq!(t.observe(0), SeqEvent::InOrder);
    assert_eq!(t.observe(254), SeqEvent::Gap { lost: 253 });
    assert_eq!(t.observe(254), SeqEvent::Duplicate);
    assert_eq!((t.lost(), t.duplicates()), (257, 1));
}

#[test]
fn bus_budget() {
    assert_eq!(budget::frame_bits(8, Stuffing::Nominal), 111);
    assert_eq!(budget::frame_bits(8, Stuffing::WorstCase), 135);
    assert_eq!(budget::frame_bits(7, Stuffing::Nominal), 103);
    assert_eq!(budget::frame_bits(7, Stuffing::WorstCase), 125);
    assert_eq!(budget::frame_bits(5, Stuffing::Nominal), 87);
    assert_eq!(budget::frame_bits(5, Stuffing::WorstCase), 105);
    assert_eq!(budget::frame_bits(2, Stuffing::Nominal), 63);
    assert_eq!(budget::frame_bits(2, Stuffing::WorstCase), 75);
    assert_eq!(budget::frame_bits(0, Stuffing::WorstCase), 47 + 8);
    assert_eq!(
        budget::frame_bits(15, Stuffing::Nominal),
        111,
        "DLC > 8 carries 8 bytes"
    );
    assert_eq!(
        budget::frame_time_ns(8, 1_000_000, Stuffing::Nominal),
        111_000
    );
    assert_eq!(
        budget::frame_time_ns(8, 500_000, Stuffing::WorstCase),
        270_000
    );
    assert_eq!(
        budget::frame_time_ns(8, 3, Stuffing::Nominal),
        u32::MAX,
        "saturates"
    );
    assert_eq!(budget::frame_time_ns(8, 0, Stuffing::Nominal), u32::MAX);
    assert_eq!(
        budget::bus_load_ppm(MESSAGES, 0, Stuffing::Nominal),
        u32::MAX
    );

    assert_eq!(
        budget::bits_per_second(MESSAGES, Stuffing::Nominal),
        103_000 + 103_000 + 4 * 87_000 + 50 * 79 + 10 * 111 + 7 * 10 * 111 + 7 * 10 * 63
    );
    assert_eq!(budget::NOMINAL_LOAD_PPM, 571_240);
    assert_eq!(budget::WORST_CASE_LOAD_PPM, 690_800);
    // Checked when the test compiles: a protocol change that breaks the budget fails the build
    // of this test.
    const {
        assert!(
            budget::NOMINAL_LOAD_PPM < 600_000,
            "nominal bus load must stay under 60 %"
        );
        assert!(budget::WORST_CASE_LOAD_PPM < 1_000_000);
    };
    // The control traffic of one period fits in the period even with worst-case stuffing.
    let period_ns: u32 = [
        (torque_command::DLC, 1),
        (ImuSample::DLC, 1),
        (JointFeedback::DLC, 4),
    ]
    .iter()
    .map(|&(dlc, n)| n * budget::frame_time_ns(dlc, budget::BITRATE_BPS, Stuffing::WorstCase))
    .sum();
    assert_eq!(period_ns, 670_000);
}

/// The bits of a payload (up to 8 bytes) as one little-endian word.
fn payload_word(data: &[u8]) -> u64 {
    let mut bytes = [0u8; 8];
    bytes[..data.len()].copy_from_slice(data);
    u64::from_le_bytes(bytes)
}

/// The bits a signal occupies.
fn span(signal: &biped_firmware::protocol::SignalSpec) -> u64 {
    ((1u64 << signal.len) - 1) << signal.start
}

#[test]
fn signal_lists_give_the_field_constants_and_tables() {
    use biped_firmware::protocol::{heartbeat, imu_sample, joint_feedback, status};
    let tables = [
        (torque_command::SIGNALS, torque_command::DLC),
        (imu_sample::SIGNALS, imu_sample::DLC),
        (joint_feedback::SIGNALS, joint_feedback::DLC),
        (status::SIGNALS, status::DLC),
        (heartbeat::SIGNALS, heartbeat::DLC),
    ];
    let docs = [
        torque_command::SIGNAL_DOCS,
        imu_sample::SIGNAL_DOCS,
        joint_feedback::SIGNAL_DOCS,
        status::SIGNAL_DOCS,
        heartbeat::SIGNAL_DOCS,
    ];
    for ((signals, dlc), docs) in tables.into_iter().zip(docs) {
        // In bit order, as the list is written; one doc per signal.
        assert!(signals.windows(2).all(|w| w[0].start < w[1].start));
        assert_eq!(docs.len(), signals.len());
        assert!(docs.iter().all(|d| !d.comment.is_empty()));
        assert!(signals
            .iter()
            .all(|s| u32::from(s.start) + u32::from(s.len) <= 8 * u32::from(dlc)));
    }
    assert_eq!(imu_sample::SIGNALS[4], imu_sample::field::GYRO_FAULT);
    assert_eq!(
        imu_sample::SIGNAL_DOCS[0].comment,
        "Torso angular rate about the out-of-plane axis, counter-clockwise positive \
         (= -d(alpha)/dt of the model)."
    );
    assert_eq!(status::field::TEMPERATURE.raw_min, -128);
    assert_eq!(status::SIGNAL_DOCS[0].values, NodeState::DBC_VALUES);
    assert_eq!(status::SIGNAL_DOCS[4].values, [(-128, "NotMeasured")]);
    assert_eq!(
        torque_command::SIGNAL_DOCS[5].values,
        [(0, "Limp"), (1, "Apply")]
    );
    assert!(imu_sample::SIGNAL_DOCS[1].values.is_empty());
    // Reserved bits are fields but not DBC signals.
    assert!(!torque_command::SIGNALS.contains(&torque_command::field::RESERVED));
    assert!(!imu_sample::SIGNALS.contains(&imu_sample::field::RESERVED));
}

#[test]
fn generated_accessors_write_only_their_own_bits() {
    use biped_firmware::protocol::{imu_sample, joint_feedback};
    // Each flag setter sets exactly its field's bit and its getter reads it back.
    let mut data = [0u8; 7];
    let mut imu = ImuSamplePacket::new_unchecked(&mut data[..]);
    imu.set_accel_fault(true);
    assert!(imu.accel_fault() && !imu.gyro_fault() && !imu.saturated());
    assert_eq!(
        payload_word(imu.into_inner()),
        span(&imu_sample::field::ACCEL_FAULT)
    );

    let mut data = [0u8; 5];
    let mut joint = JointFeedbackPacket::new_unchecked(&mut data[..]);
    joint.set_torque_limited(true);
    joint.set_velocity_raw(-1);
    assert!(joint.torque_limited() && !joint.fault() && !joint.cmd_timeout());
    assert_eq!(joint.velocity_raw(), -1);
    assert_eq!(
        payload_word(joint.into_inner()),
        span(&joint_feedback::field::TORQUE_LIMITED) | span(&joint_feedback::field::VELOCITY)
    );

    let mut data = [0u8; 7];
    let mut command = TorqueCommandPacket::new_unchecked(&mut data[..]);
    command.set_knee_right_raw(i16::MIN);
    assert_eq!(command.knee_right_raw(), -2047, "signed codes saturate");
    assert_eq!(command.torque_raw(Joint::KneeRight), -2047);
    command.set_seq(0x13);
    assert_eq!(command.seq(), 3, "unsigned codes wrap, as a counter does");
    command.set_reserved(0xFF);
    assert_eq!(command.reserved(), 7);
    assert_eq!(command.hip_left_raw(), 0);
    assert!(!command.enable());
}
