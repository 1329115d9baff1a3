//! Keeps `biped.dbc` and the Rust protocol in agreement. The DBC is generated from
//! `protocol::MESSAGES` by `protocol::dbc::write`; the snapshot test here compares that
//! text with the committed `firmware/biped.dbc`. After a change to the protocol, rewrite
//! the file with
//!
//!     BIPED_REGENERATE_DBC=1 cargo test -p biped-firmware --test protocol_dbc
//!
//! and commit it (Python `cantools` reads it in `tests/python`). The other checks are on
//! the table itself: every signal fits its message's DLC and none overlap, the value
//! tables are the enums', and frames emitted by the Rust code, decoded generically from
//! the table's layout and scaling alone, give the physical values they were built from.
//!
//! Set `BIPED_DUMP_FRAMES=<path>` to also write those frames and their expected values as
//! JSON lines, for a check with Python `cantools`.

use std::collections::BTreeMap;

use biped_firmware::protocol::{
    dbc, ControllerMode, FaultCode, Heartbeat, ImuFlags, ImuSample, Joint, JointFeedback,
    JointFlags, Message, MessageSpec, MotionCommand, MotionMode, MotionStatus, Node, NodeState,
    SignalSpec, Status, TorqueCommand, WalkRefusal, MESSAGES,
};

const DBC_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/biped.dbc");

fn generated_dbc() -> String {
    let mut text = String::new();
    dbc::write(&mut text).expect("a String takes any text");
    text
}

/// The committed `biped.dbc` is exactly what `dbc::write` generates from the table.
/// `BIPED_REGENERATE_DBC=1 cargo test -p biped-firmware --test protocol_dbc` rewrites
/// the file instead of comparing (then commit it).
#[test]
fn dbc_file_is_generated_from_the_table() {
    let generated = generated_dbc();
    if std::env::var_os("BIPED_REGENERATE_DBC").is_some_and(|v| v == "1") {
        std::fs::write(DBC_PATH, &generated).expect("write biped.dbc");
        return;
    }
    let committed = std::fs::read_to_string(DBC_PATH).expect("read biped.dbc");
    if committed != generated {
        let first_difference = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .unwrap_or_else(|| committed.lines().count().min(generated.lines().count()));
        panic!(
            "firmware/biped.dbc is not what protocol::dbc::write generates (first difference \
             at line {}: {:?} vs generated {:?}); regenerate it with \
             `BIPED_REGENERATE_DBC=1 cargo test -p biped-firmware --test protocol_dbc`",
            first_difference + 1,
            committed.lines().nth(first_difference),
            generated.lines().nth(first_difference),
        );
    }
}

/// Every message, node and signal of the table is in the generated text, with the
/// numbers a DBC reader needs, and every line is one of the DBC's statements.
#[test]
fn generated_dbc_describes_every_message() {
    let text = generated_dbc();
    let nodes: Vec<&str> = Node::ALL.iter().map(|n| n.dbc_name()).collect();
    assert!(text.contains(&format!("\nBU_: {}\n", nodes.join(" "))));
    for spec in MESSAGES {
        let sender = spec.sender.dbc_name();
        let header = format!("\nBO_ {} {}: {} {sender}\n", spec.id, spec.name, spec.dlc);
        let block_start = text
            .find(&header)
            .unwrap_or_else(|| panic!("{header:?} missing"));
        let block = &text[block_start + header.len()..];
        let block = &block[..block.find("\n\n").expect("a blank line ends a message")];
        let lines: Vec<&str> = block.lines().collect();
        assert_eq!(
            lines.len(),
            spec.signals.len(),
            "{}: one SG_ per signal",
            spec.name
        );
        let receivers: Vec<&str> = spec.receivers.iter().map(|n| n.dbc_name()).collect();
        for (line, signal) in lines.iter().zip(spec.signals) {
            let sign = if signal.signed { '-' } else { '+' };
            let prefix = format!(
                " SG_ {} : {}|{}@1{sign} (",
                signal.name, signal.start, signal.len
            );
            assert!(line.starts_with(&prefix), "{line:?} vs {prefix:?}");
            assert!(
                line.ends_with(&format!("\"{}\" {}", signal.unit, receivers.join(","))),
                "{line:?}: unit and receivers"
            );
        }
        assert!(text.contains(&format!(
            "BA_ \"GenMsgCycleTime\" BO_ {} {};\n",
            spec.id, spec.cycle_time_ms
        )));
    }
    const STATEMENTS: [&str; 11] = [
        "VERSION ", "NS_ :", "\t", "BS_:", "BU_: ", "BO_ ", " SG_ ", "CM_ ", "BA_DEF", "BA_ ",
        "VAL_ ",
    ];
    for line in text.lines().filter(|l| !l.is_empty()) {
        assert!(
            STATEMENTS.iter().any(|s| line.starts_with(s)),
            "unexpected line {line:?}"
        );
    }
}

/// The DBC's numbers are exact decimals, not f32 noise: `[-81.88|81.88]`, not
/// `81.880005`; and a writer that fails stops the output with its error.
#[test]
fn dbc_numbers_are_exact_and_write_errors_propagate() {
    let text = generated_dbc();
    assert!(text.contains(" SG_ hip_left : 0|12@1- (0.04,0) [-81.88|81.88] \"N.m\" "));
    assert!(text.contains(" SG_ angle : 0|16@1- (0.0001,0) [-3.2767|3.2767] \"rad\" MCU\n"));
    assert!(text.contains(" SG_ temperature : 48|8@1- (1,0) [-128|127] \"degC\" MCU\n"));
    assert!(text.contains("VAL_ 769 temperature -128 \"NotMeasured\" ;\n"));

    struct FailAfter(usize);
    impl core::fmt::Write for FailAfter {
        fn write_str(&mut self, s: &str) -> core::fmt::Result {
            self.0 = self.0.checked_sub(s.len()).ok_or(core::fmt::Error)?;
            Ok(())
        }
    }
    for budget in [0, 1, 100, text.len() / 2, text.len() - 1] {
        assert!(
            dbc::write(&mut FailAfter(budget)).is_err(),
            "budget {budget}"
        );
    }
    assert!(dbc::write(&mut FailAfter(text.len())).is_ok());
}

fn spans(signal: &SignalSpec) -> u64 {
    ((1u64 << signal.len) - 1) << signal.start
}

#[test]
fn every_signal_fits_its_message_and_none_overlap() {
    for spec in MESSAGES {
        let mut used = 0u64;
        for s in spec.signals {
            let what = format!("{}.{}", spec.name, s.name);
            assert!((1..=32).contains(&s.len), "{what}: length");
            assert!(
                u32::from(s.start) + u32::from(s.len) <= 8 * u32::from(spec.dlc),
                "{what}: fits in the DLC"
            );
            assert_eq!(used & spans(s), 0, "{what} overlaps");
            used |= spans(s);
            assert!(s.raw_min <= s.raw_max, "{what}: range");
        }
        assert_eq!(
            spec.signal_docs.len(),
            spec.signals.len(),
            "{}: one doc per signal",
            spec.name
        );
        assert!(
            spec.signal_docs.iter().all(|d| !d.comment.is_empty()),
            "{}: every signal has a comment",
            spec.name
        );
        let names: std::collections::BTreeSet<&str> = spec.signals.iter().map(|s| s.name).collect();
        assert_eq!(
            names.len(),
            spec.signals.len(),
            "{}: unique names",
            spec.name
        );
        assert!(!spec.comment.is_empty(), "{}: comment", spec.name);
    }
}

#[test]
fn value_tables_are_the_enums() {
    let states: Vec<(i32, &str)> = NodeState::ALL
        .iter()
        .map(|s| (i32::from(s.code()), s.dbc_name()))
        .collect();
    let faults: Vec<(i32, &str)> = FaultCode::ALL
        .iter()
        .map(|f| (i32::from(f.code()), f.dbc_name()))
        .collect();
    let table = |spec: &MessageSpec, name: &str| -> Vec<(i32, &'static str)> {
        let at = spec
            .signals
            .iter()
            .position(|s| s.name == name)
            .expect("signal");
        spec.signal_docs[at].values.to_vec()
    };
    for node in Node::ALL {
        for id in [node.status_id(), node.heartbeat_id()] {
            let spec = MESSAGES.iter().find(|m| m.id == id).expect("message");
            assert_eq!(table(spec, "state"), states, "state table of {id:#x}");
        }
        let status = MESSAGES.iter().find(|m| m.id == node.status_id()).unwrap();
        assert_eq!(table(status, "fault"), faults);
    }
    for code in 0..=255u8 {
        assert_eq!(
            NodeState::from_code(code).is_ok(),
            states.iter().any(|(c, _)| *c == i32::from(code))
        );
        assert_eq!(
            FaultCode::from_code(code).is_ok(),
            faults.iter().any(|(c, _)| *c == i32::from(code))
        );
    }
}

/// Decodes a payload from the table's layout and scaling alone (not the packet
/// accessors): name -> physical value.
fn table_decode(message: &MessageSpec, data: &[u8]) -> BTreeMap<String, f64> {
    assert_eq!(
        data.len(),
        usize::from(message.dlc),
        "{}: DLC",
        message.name
    );
    let mut word = [0u8; 8];
    word[..data.len()].copy_from_slice(data);
    let word = u64::from_le_bytes(word);
    message
        .signals
        .iter()
        .map(|s| {
            let raw = (word >> s.start) & ((1u64 << s.len) - 1);
            let raw = if s.signed && raw >> (s.len - 1) != 0 {
                raw as i64 - (1i64 << s.len)
            } else {
                raw as i64
            };
            let value = raw as f64 * f64::from(s.factor) + f64::from(s.offset);
            (s.name.to_string(), value)
        })
        .collect()
}

/// The physical value of every signal a message was built from, and the tolerance: half
/// a step for scaled values (they are rounded), exact for integers.
fn expected(message: &Message) -> Vec<(&'static str, f64, f64)> {
    let flag = |b: bool| f64::from(u8::from(b));
    let clamp = |v: f32, max: f32| f64::from(v.clamp(-max, max));
    match message {
        Message::TorqueCommand(c) => {
            let t = |j| clamp(c.torque_nm(j), TorqueCommand::MAX_TORQUE_NM);
            vec![
                ("hip_left", t(Joint::HipLeft), 0.02),
                ("hip_right", t(Joint::HipRight), 0.02),
                ("knee_left", t(Joint::KneeLeft), 0.02),
                ("knee_right", t(Joint::KneeRight), 0.02),
                ("seq", f64::from(c.seq()), 0.0),
                ("enable", flag(c.enable()), 0.0),
            ]
        }
        Message::ImuSample(s) => {
            let clipped = s.gyro_z_rad_s().abs() > ImuSample::MAX_GYRO_RAD_S
                || s.accel_x_m_s2().abs() > ImuSample::MAX_ACCEL_M_S2
                || s.accel_y_m_s2().abs() > ImuSample::MAX_ACCEL_M_S2;
            vec![
                (
                    "gyro_z",
                    clamp(s.gyro_z_rad_s(), ImuSample::MAX_GYRO_RAD_S),
                    0.0005,
                ),
                (
                    "accel_x",
                    clamp(s.accel_x_m_s2(), ImuSample::MAX_ACCEL_M_S2),
                    0.001,
                ),
                (
                    "accel_y",
                    clamp(s.accel_y_m_s2(), ImuSample::MAX_ACCEL_M_S2),
                    0.001,
                ),
                ("seq", f64::from(s.seq()), 0.0),
                ("gyro_fault", flag(s.flags().gyro_fault), 0.0),
                ("accel_fault", flag(s.flags().accel_fault), 0.0),
                ("saturated", flag(s.flags().saturated || clipped), 0.0),
            ]
        }
        Message::JointFeedback { feedback: f, .. } => vec![
            (
                "angle",
                clamp(f.angle_rad(), JointFeedback::MAX_ANGLE_RAD),
                0.00005,
            ),
            (
                "velocity",
                clamp(f.velocity_rad_s(), JointFeedback::MAX_VELOCITY_RAD_S),
                0.001,
            ),
            ("seq", f64::from(f.seq()), 0.0),
            ("fault", flag(f.flags().fault), 0.0),
            ("cmd_timeout", flag(f.flags().cmd_timeout), 0.0),
            ("torque_limited", flag(f.flags().torque_limited), 0.0),
            ("disabled", flag(f.flags().disabled), 0.0),
        ],
        Message::Status { status: s, .. } => vec![
            ("state", f64::from(s.state.code()), 0.0),
            ("fault", f64::from(s.fault.code()), 0.0),
            ("error_count", f64::from(s.error_count), 0.0),
            ("detail", f64::from(s.detail), 0.0),
            (
                "temperature",
                f64::from(s.temperature_c.map_or(-128, |t| t.max(-127))),
                0.0,
            ),
            ("seq", f64::from(s.seq), 0.0),
        ],
        Message::Heartbeat { heartbeat: h, .. } => vec![
            ("state", f64::from(h.state.code()), 0.0),
            ("counter", f64::from(h.counter), 0.0),
        ],
        Message::MotionCommand(c) => vec![
            ("mode", f64::from(c.mode().code()), 0.0),
            ("speed", clamp(c.speed_mps(), 327.67), 0.005),
            ("seq", f64::from(c.seq()), 0.0),
        ],
        Message::MotionStatus(m) => vec![
            ("mode", f64::from(m.mode().code()), 0.0),
            (
                "walk_refused",
                f64::from(m.walk_refused().map_or(0, |r| r.code())),
                0.0,
            ),
            ("steps", f64::from(m.steps()), 0.0),
            ("speed_command", clamp(m.speed_command_mps(), 327.67), 0.005),
            ("step_speed", clamp(m.step_speed_mps(), 327.67), 0.005),
            ("seq", f64::from(m.seq()), 0.0),
        ],
    }
}

/// A spread of messages: every identifier, signs, zero, the range limits, beyond them.
fn sample_messages() -> Vec<Message> {
    let mut out = Vec::new();
    let torques = [
        [0.0, 0.0, 0.0, 0.0],
        [1.23, -4.56, 78.9, -80.0],
        [81.88, -81.88, 0.01, -0.01],
        [500.0, -500.0, 81.91, -1e30],
    ];
    for (i, t) in torques.iter().enumerate() {
        out.push(Message::TorqueCommand(
            TorqueCommand::new(*t, i as u8 * 5, i % 2 == 0).unwrap(),
        ));
    }
    out.push(Message::TorqueCommand(TorqueCommand::limp(15)));
    let imu = [
        (0.0, 0.0, 9.81, ImuFlags::default()),
        (
            -1.234,
            0.5,
            -9.81,
            ImuFlags {
                gyro_fault: true,
                ..Default::default()
            },
        ),
        (
            32.767,
            -65.534,
            65.534,
            ImuFlags {
                accel_fault: true,
                saturated: true,
                ..Default::default()
            },
        ),
        (40.0, 0.0, -100.0, ImuFlags::default()),
    ];
    for (i, (g, ax, ay, flags)) in imu.into_iter().enumerate() {
        out.push(Message::ImuSample(
            ImuSample::new(g, ax, ay, (i * 7) as u8, flags).unwrap(),
        ));
    }
    for (i, joint) in Joint::ALL.into_iter().enumerate() {
        let angle = [0.1234, -core::f32::consts::PI, 3.2767, -9.0][i];
        let velocity = [-0.002, 65.534, -12.3456, 70.0][i];
        let flags = JointFlags {
            fault: i == 0,
            cmd_timeout: i == 1,
            torque_limited: i == 2,
            disabled: i != 3,
        };
        out.push(Message::JointFeedback {
            joint,
            feedback: JointFeedback::new(angle, velocity, 15 - i as u8, flags).unwrap(),
        });
    }
    for (i, (mode, speed)) in [
        (MotionMode::Idle, 0.0),
        (MotionMode::Stand, -0.01),
        (MotionMode::Walk, 0.8),
        (MotionMode::Walk, 327.67),
        (MotionMode::Walk, -1000.0),
    ]
    .into_iter()
    .enumerate()
    {
        out.push(Message::MotionCommand(
            MotionCommand::new(mode, speed, (i * 51) as u8).unwrap(),
        ));
    }
    for (i, (mode, steps, command, step)) in [
        (ControllerMode::Idle, 0, 0.0, 0.0),
        (ControllerMode::Stand, 1, 0.3, -0.01),
        (ControllerMode::Walk, 65535, 1.2, 0.83),
        (ControllerMode::Safe, 300, 327.67, -1000.0),
    ]
    .into_iter()
    .enumerate()
    {
        let refused = (i == 1).then_some(WalkRefusal::LaunchUnsettled);
        out.push(Message::MotionStatus(
            MotionStatus::new(mode, steps, command, step, (i * 77) as u8)
                .unwrap()
                .with_walk_refused(refused),
        ));
    }
    for (i, node) in Node::ALL.into_iter().enumerate() {
        out.push(Message::Status {
            node,
            status: Status {
                state: NodeState::ALL[i % NodeState::ALL.len()],
                fault: FaultCode::ALL[(i * 2) % FaultCode::ALL.len()],
                error_count: [0, 1, 65535, 300, 7, 12345, 2][i],
                detail: [65535, 0, 42, 9, 1000, 3, 5][i],
                temperature_c: [
                    Some(25),
                    None,
                    Some(-40),
                    Some(127),
                    Some(-128),
                    Some(0),
                    Some(1),
                ][i],
                seq: [0, 255, 17, 128, 1, 99, 3][i],
            },
        });
        out.push(Message::Heartbeat {
            node,
            heartbeat: Heartbeat {
                state: NodeState::ALL[(i + 1) % NodeState::ALL.len()],
                counter: [0, 1, 254, 255, 100, 7, 9][i],
            },
        });
    }
    out
}

#[test]
fn dbc_decoder_reads_what_the_code_emits() {
    let mut dump = String::new();
    for message in sample_messages() {
        let frame = message.to_frame();
        let spec = MESSAGES
            .iter()
            .find(|m| m.id == message.id())
            .expect("message in the table");
        let decoded = table_decode(spec, frame.data());
        let expected = expected(&message);
        assert_eq!(decoded.len(), expected.len(), "{}", spec.name);
        let mut json_values = Vec::new();
        for (name, value, tolerance) in &expected {
            let got = decoded[*name];
            assert!(
                // Half a step of rounding, plus f32 representation error of the input.
                (got - value).abs() <= tolerance + 2e-6 * value.abs().max(1.0),
                "{}.{name}: the table decodes {got}, built from {value}",
                spec.name
            );
            json_values.push(format!("\"{name}\": {value}"));
        }
        let hex: String = frame.data().iter().map(|b| format!("{b:02x}")).collect();
        dump.push_str(&format!(
            "{{\"id\": {}, \"data\": \"{hex}\", \"expected\": {{{}}}}}\n",
            message.id(),
            json_values.join(", ")
        ));
    }
    if let Ok(path) = std::env::var("BIPED_DUMP_FRAMES") {
        std::fs::write(path, dump).expect("write the frame dump");
    }
}

#[test]
fn every_dbc_message_has_a_sample() {
    let ids: std::collections::BTreeSet<u16> = sample_messages().iter().map(|m| m.id()).collect();
    assert_eq!(ids.len(), MESSAGES.len());
}
