//! The CAN protocol between the main MCU, the joint servos and the IMU.
//!
//! Classical CAN, 1 Mbit/s, standard 11-bit identifiers only, no remote frames. Signals
//! are little-endian bit fields numbered as in a DBC `@1` signal (bit `n` is bit `n % 8`
//! of byte `n / 8`; a signal's start bit is its least significant bit), scaled integers,
//! `physical = code × factor`.
//!
//! Each signal is written once, as one line of its message's `signals!` list (e.g.
//! [`imu_sample`]): the line gives the [`SignalSpec`] in the message's `field` module,
//! its entry in the message's `SIGNALS` and the packet's code getter and setter, while
//! the message's `parse`/`emit` (physical values, validation) stay hand-written. The
//! getters and setters are also generated on the message's (crate-private) `Fields`, the
//! payload loaded as one little-endian word: `parse` loads the payload once and takes
//! every signal from the word, `emit` puts every signal in and stores it once (a
//! packet's own accessor loads, and stores, the word per call).
//! [`MESSAGES`] collects every message, and `firmware/biped.dbc` is generated from it by
//! [`dbc::write`]; `tests/protocol_dbc.rs` fails when the committed file differs, and
//!
//! ```text
//! BIPED_REGENERATE_DBC=1 cargo test -p biped-firmware --test protocol_dbc
//! ```
//!
//! rewrites it.
//!
//! Layered as smoltcp's `wire` module: a `*Packet<T: AsRef<[u8]>>` is a thin accessor of
//! integer codes over payload bytes; the message type (the "repr") holds physical values
//! in SI units and validates, with `parse(&packet)` and `emit(&mut packet)`. [`Message`]
//! ties identifiers to messages, [`CanFrame`] is a SocketCAN-compatible frame, and
//! [`CanLink`] runs all of it over any `embedded_can::nb::Can` bus. Nothing here
//! allocates or panics on any input.
//!
//! # Messages
//!
//! | id | message | DLC | sender → receivers | period |
//! |---|---|---|---|---|
//! | 0x100 | [`TorqueCommand`] | 7 | MCU → all servos | 1 ms |
//! | 0x110 | [`ImuSample`] | 7 | IMU → MCU | 1 ms |
//! | 0x121..=0x124 | [`JointFeedback`] (0x120 + [`Joint`] number) | 5 | servo → MCU | 1 ms |
//! | 0x200 | [`MotionCommand`] | 4 | host tool → MCU | 20 ms |
//! | 0x300 + node | [`Status`] | 8 | every node | 100 ms and on a change |
//! | 0x700 + node | [`Heartbeat`] | 2 | every node | 100 ms |
//!
//! Lower identifiers win arbitration, so the control traffic (0x1xx) always goes before
//! the housekeeping (0x3xx, 0x7xx), and the command before the sensors.
//!
//! Nodes ([`Node`]): servos 1..=4 (= joint numbers: 1 hip left, 2 hip right, 3 knee left,
//! 4 knee right), IMU 5, main MCU 0x0A, host tool 0x0B; 6..=9 are free for more sensors.
//!
//! Safety: a servo applies torque only while it receives valid `TorqueCommand`s with
//! `enable` 1; on `enable` 0, on a command it cannot parse (any reserved bit set, wrong
//! DLC) or when commands stop, it goes limp (`JointFeedback` `cmd_timeout`/`disabled`).
//! Physical values saturate to their range when emitted, and NaN or infinity is refused
//! with [`ProtocolError::NotFinite`] when a message is built, so nothing undefined is
//! ever put on the bus.
//!
//! # Bus budget
//!
//! Frame lengths from [`budget::frame_bits`]: a standard data frame is 47 + 8·DLC bits,
//! plus at most ⌊(34 + 8·DLC − 1) / 4⌋ stuff bits. Per second, at the nominal periods:
//!
//! | message | DLC | frames/s | bits/frame nominal | worst case | bit/s nominal | worst case |
//! |---|---|---|---|---|---|---|
//! | TorqueCommand | 7 | 1000 | 103 | 125 | 103 000 | 125 000 |
//! | ImuSample | 7 | 1000 | 103 | 125 | 103 000 | 125 000 |
//! | JointFeedback ×4 | 5 | 4000 | 87 | 105 | 348 000 | 420 000 |
//! | MotionCommand | 4 | 50 | 79 | 95 | 3 950 | 4 750 |
//! | MotionStatus | 8 | 10 | 111 | 135 | 1 110 | 1 350 |
//! | Status ×7 nodes | 8 | 70 | 111 | 135 | 7 770 | 9 450 |
//! | Heartbeat ×7 nodes | 2 | 70 | 63 | 75 | 4 410 | 5 250 |
//! | **total** | | 6 200 | | | **571 240 (57.1 %)** | **690 800 (69.1 %)** |
//!
//! So at 1 Mbit/s each 1 ms control period spends 571 µs (nominal) to 691 µs (worst-case
//! stuffing) on the bus, of which the five sensor frames of a period take 451–545 µs and
//! the command 103–125 µs. This is why the signals are packed (all four torques in one
//! frame, 12-bit torques, 4-bit counters): there is about 31 % left in the worst case
//! for `Status` frames sent on a change, error frames and retransmissions, and no room
//! for more 1 kHz traffic. [`budget::NOMINAL_LOAD_PPM`] and
//! [`budget::WORST_CASE_LOAD_PPM`] compute the totals from [`MESSAGES`].

mod bits;
#[macro_use]
mod packet;
pub mod budget;
pub mod dbc;
mod error;
pub mod frame;
pub mod heartbeat;
pub mod imu_sample;
pub mod joint_feedback;
pub mod link;
mod message;
pub mod motion_command;
pub mod motion_status;
mod node;
pub mod seq;
mod signal;
pub mod status;
pub mod torque_command;

pub use error::ProtocolError;
pub use frame::CanFrame;
pub use heartbeat::{Heartbeat, HeartbeatPacket};
pub use imu_sample::{ImuFlags, ImuSample, ImuSamplePacket};
pub use joint_feedback::{JointFeedback, JointFeedbackPacket, JointFlags};
pub use link::{CanLink, LinkCounters, RxFrame, SendError, Timestamped};
pub use message::{message_spec, Message, CONTROL_PERIOD_MS, HOUSEKEEPING_PERIOD_MS, MESSAGES};
pub use motion_command::{MotionCommand, MotionCommandPacket, MotionMode};
pub use motion_status::{ControllerMode, MotionStatus, MotionStatusPacket, WalkRefusal};
pub use node::{FaultCode, Joint, Node, NodeState};
pub use seq::{SeqEvent, SeqTracker, SeqWidth};
pub use signal::{MessageSpec, SignalDoc, SignalSpec};
pub use status::{Status, StatusPacket};
pub use torque_command::{TorqueCommand, TorqueCommandPacket};
