//! [`Message`]: any frame of this protocol, decoded; and [`MESSAGES`], the table of every
//! message as the DBC describes it.

use embedded_can::{Id, StandardId};

use super::frame::{CanFrame, CAN_MAX_DLEN};
use super::heartbeat::{self, Heartbeat, HeartbeatPacket};
use super::imu_sample::{self, ImuSample, ImuSamplePacket};
use super::joint_feedback::{self, JointFeedback, JointFeedbackPacket};
use super::motion_command::{self, MotionCommand, MotionCommandPacket};
use super::motion_status::{self, MotionStatus, MotionStatusPacket};
use super::signal::MessageSpec;
use super::status::{self, Status, StatusPacket};
use super::torque_command::{self, TorqueCommand, TorqueCommandPacket};
use super::{Joint, Node, ProtocolError};

/// A decoded frame of this protocol.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Message {
    /// 0x100, MCU → servos.
    TorqueCommand(TorqueCommand),
    /// 0x110, IMU → MCU.
    ImuSample(ImuSample),
    /// 0x121..=0x124, servo → MCU.
    JointFeedback {
        /// The joint, from the identifier.
        joint: Joint,
        /// The measurement.
        feedback: JointFeedback,
    },
    /// 0x200, host tool → MCU.
    MotionCommand(MotionCommand),
    /// 0x201, MCU → host tool.
    MotionStatus(MotionStatus),
    /// 0x300 + node id, any node.
    Status {
        /// The sender, from the identifier.
        node: Node,
        /// The report.
        status: Status,
    },
    /// 0x700 + node id, any node.
    Heartbeat {
        /// The sender, from the identifier.
        node: Node,
        /// The heartbeat.
        heartbeat: Heartbeat,
    },
}

/// Which message an identifier carries.
#[derive(Clone, Copy)]
enum Kind {
    TorqueCommand,
    ImuSample,
    JointFeedback(Joint),
    MotionCommand,
    MotionStatus,
    Status(Node),
    Heartbeat(Node),
}

impl Kind {
    fn from_id(id: u16) -> Option<Kind> {
        match id {
            torque_command::ID => Some(Kind::TorqueCommand),
            imu_sample::ID => Some(Kind::ImuSample),
            motion_command::ID => Some(Kind::MotionCommand),
            motion_status::ID => Some(Kind::MotionStatus),
            _ => {
                if let Some(joint) = Joint::from_feedback_id(id) {
                    Some(Kind::JointFeedback(joint))
                } else if let Some(node) = node_at(id, status::ID_BASE) {
                    Some(Kind::Status(node))
                } else {
                    node_at(id, heartbeat::ID_BASE).map(Kind::Heartbeat)
                }
            }
        }
    }

    const fn dlc(self) -> u8 {
        match self {
            Kind::TorqueCommand => torque_command::DLC,
            Kind::ImuSample => imu_sample::DLC,
            Kind::JointFeedback(_) => joint_feedback::DLC,
            Kind::MotionCommand => motion_command::DLC,
            Kind::MotionStatus => motion_status::DLC,
            Kind::Status(_) => status::DLC,
            Kind::Heartbeat(_) => heartbeat::DLC,
        }
    }
}

/// The node whose per-node identifier at `base` is `id`.
fn node_at(id: u16, base: u16) -> Option<Node> {
    let offset = id.checked_sub(base)?;
    Node::from_id(u8::try_from(offset).ok()?)
}

impl Message {
    /// The standard identifier as a number.
    pub const fn id(&self) -> u16 {
        match self {
            Message::TorqueCommand(_) => torque_command::ID,
            Message::ImuSample(_) => imu_sample::ID,
            Message::JointFeedback { joint, .. } => joint.feedback_id(),
            Message::MotionCommand(_) => motion_command::ID,
            Message::MotionStatus(_) => motion_status::ID,
            Message::Status { node, .. } => node.status_id(),
            Message::Heartbeat { node, .. } => node.heartbeat_id(),
        }
    }

    /// The standard identifier.
    pub const fn standard_id(&self) -> StandardId {
        match StandardId::new(self.id()) {
            Some(id) => id,
            None => StandardId::ZERO, // unreachable: every id above is at most 0x70B
        }
    }

    /// Data length.
    pub const fn dlc(&self) -> u8 {
        match self {
            Message::TorqueCommand(_) => torque_command::DLC,
            Message::ImuSample(_) => imu_sample::DLC,
            Message::JointFeedback { .. } => joint_feedback::DLC,
            Message::MotionCommand(_) => motion_command::DLC,
            Message::MotionStatus(_) => motion_status::DLC,
            Message::Status { .. } => status::DLC,
            Message::Heartbeat { .. } => heartbeat::DLC,
        }
    }

    /// The node that sends this message.
    pub const fn sender(&self) -> Node {
        match self {
            Message::TorqueCommand(_) => Node::Mcu,
            Message::ImuSample(_) => Node::Imu,
            Message::JointFeedback { joint, .. } => joint.node(),
            Message::MotionCommand(_) => Node::Host,
            Message::MotionStatus(_) => Node::Mcu,
            Message::Status { node, .. } | Message::Heartbeat { node, .. } => *node,
        }
    }

    /// Decodes a SocketCAN-layout frame. Errors, in the order checked:
    /// [`ErrorFrame`](ProtocolError::ErrorFrame), [`ExtendedFrame`](ProtocolError::ExtendedFrame),
    /// [`RemoteFrame`](ProtocolError::RemoteFrame), [`UnknownId`](ProtocolError::UnknownId),
    /// [`WrongLength`](ProtocolError::WrongLength), then the message's own
    /// ([`ReservedBitsSet`](ProtocolError::ReservedBitsSet),
    /// [`InvalidNodeState`](ProtocolError::InvalidNodeState),
    /// [`InvalidFaultCode`](ProtocolError::InvalidFaultCode)).
    pub fn parse(frame: &CanFrame) -> Result<Message, ProtocolError> {
        if frame.is_error() {
            return Err(ProtocolError::ErrorFrame);
        }
        Self::parse_frame(frame)
    }

    /// Decodes any [`embedded_can::Frame`] (e.g. a HAL's own frame type); errors as
    /// [`parse`](Self::parse) (the trait cannot express error frames).
    pub fn parse_frame<F: embedded_can::Frame>(frame: &F) -> Result<Message, ProtocolError> {
        let id = match frame.id() {
            Id::Standard(id) => id.as_raw(),
            Id::Extended(_) => return Err(ProtocolError::ExtendedFrame),
        };
        if frame.is_remote_frame() {
            return Err(ProtocolError::RemoteFrame);
        }
        Self::parse_payload(id, frame.data())
    }

    /// Decodes a data frame's payload given its standard identifier. The length must be
    /// exactly the message's DLC ([`ProtocolError::WrongLength`] otherwise).
    pub fn parse_payload(id: u16, data: &[u8]) -> Result<Message, ProtocolError> {
        let kind = Kind::from_id(id).ok_or(ProtocolError::UnknownId(id))?;
        if data.len() != usize::from(kind.dlc()) {
            return Err(ProtocolError::WrongLength {
                id,
                expected: kind.dlc(),
                // A slice longer than 255 bytes cannot come from a CAN frame; report 255.
                actual: u8::try_from(data.len()).unwrap_or(u8::MAX),
            });
        }
        Ok(match kind {
            Kind::TorqueCommand => Message::TorqueCommand(TorqueCommand::parse(
                &TorqueCommandPacket::new_unchecked(data),
            )?),
            Kind::ImuSample => {
                Message::ImuSample(ImuSample::parse(&ImuSamplePacket::new_unchecked(data))?)
            }
            Kind::JointFeedback(joint) => Message::JointFeedback {
                joint,
                feedback: JointFeedback::parse(&JointFeedbackPacket::new_unchecked(data))?,
            },
            Kind::MotionCommand => Message::MotionCommand(MotionCommand::parse(
                &MotionCommandPacket::new_unchecked(data),
            )?),
            Kind::MotionStatus => Message::MotionStatus(MotionStatus::parse(
                &MotionStatusPacket::new_unchecked(data),
            )?),
            Kind::Status(node) => Message::Status {
                node,
                status: Status::parse(&StatusPacket::new_unchecked(data))?,
            },
            Kind::Heartbeat(node) => Message::Heartbeat {
                node,
                heartbeat: Heartbeat::parse(&HeartbeatPacket::new_unchecked(data))?,
            },
        })
    }

    /// Encodes the payload into `buffer` and returns its length ([`dlc`](Self::dlc)).
    pub fn emit_payload(&self, buffer: &mut [u8; CAN_MAX_DLEN]) -> u8 {
        *buffer = [0; CAN_MAX_DLEN];
        let data = &mut buffer[..];
        match self {
            Message::TorqueCommand(m) => m.emit(&mut TorqueCommandPacket::new_unchecked(data)),
            Message::ImuSample(m) => m.emit(&mut ImuSamplePacket::new_unchecked(data)),
            Message::JointFeedback { feedback, .. } => {
                feedback.emit(&mut JointFeedbackPacket::new_unchecked(data))
            }
            Message::MotionCommand(m) => m.emit(&mut MotionCommandPacket::new_unchecked(data)),
            Message::MotionStatus(m) => m.emit(&mut MotionStatusPacket::new_unchecked(data)),
            Message::Status { status, .. } => status.emit(&mut StatusPacket::new_unchecked(data)),
            Message::Heartbeat { heartbeat, .. } => {
                heartbeat.emit(&mut HeartbeatPacket::new_unchecked(data))
            }
        }
        self.dlc()
    }

    /// The frame for this message.
    pub fn to_frame(&self) -> CanFrame {
        let mut buffer = [0u8; CAN_MAX_DLEN];
        let len = self.emit_payload(&mut buffer);
        CanFrame::from_payload(self.standard_id(), len, buffer)
    }

    /// The frame for this message as any [`embedded_can::Frame`] type, e.g. a HAL's;
    /// `None` if that type's `new` refuses it.
    pub fn to_embedded_frame<F: embedded_can::Frame>(&self) -> Option<F> {
        let mut buffer = [0u8; CAN_MAX_DLEN];
        let len = self.emit_payload(&mut buffer);
        F::new(self.standard_id(), buffer.get(..usize::from(len))?)
    }
}

const SERVOS: &[Node] = &[
    Node::HipLeftServo,
    Node::HipRightServo,
    Node::KneeLeftServo,
    Node::KneeRightServo,
];
const MCU_PEERS: &[Node] = &[
    Node::HipLeftServo,
    Node::HipRightServo,
    Node::KneeLeftServo,
    Node::KneeRightServo,
    Node::Imu,
];
const MCU_ONLY: &[Node] = &[Node::Mcu];
const HOST_ONLY: &[Node] = &[Node::Host];

/// Control period: TorqueCommand, ImuSample and JointFeedback are sent every 1 ms.
pub const CONTROL_PERIOD_MS: u16 = 1;
/// MotionCommand period, 20 ms (50 Hz): a host tool's command rate.
pub const MOTION_COMMAND_PERIOD_MS: u16 = 20;
/// Status and Heartbeat period, 100 ms (10 Hz).
pub const HOUSEKEEPING_PERIOD_MS: u16 = 100;

const fn joint_feedback_spec(joint: Joint) -> MessageSpec {
    MessageSpec {
        name: match joint {
            Joint::HipLeft => "JointFeedback_HipLeft",
            Joint::HipRight => "JointFeedback_HipRight",
            Joint::KneeLeft => "JointFeedback_KneeLeft",
            Joint::KneeRight => "JointFeedback_KneeRight",
        },
        id: joint.feedback_id(),
        dlc: joint_feedback::DLC,
        sender: joint.node(),
        receivers: MCU_ONLY,
        cycle_time_ms: CONTROL_PERIOD_MS,
        signals: joint_feedback::SIGNALS,
        signal_docs: joint_feedback::SIGNAL_DOCS,
        comment: "Joint {joint} feedback from its servo, every 1 ms.",
    }
}

const fn peers(node: Node) -> &'static [Node] {
    match node {
        Node::Mcu => MCU_PEERS,
        _ => MCU_ONLY,
    }
}

const fn status_spec(node: Node) -> MessageSpec {
    MessageSpec {
        name: match node {
            Node::HipLeftServo => "Status_ServoHipLeft",
            Node::HipRightServo => "Status_ServoHipRight",
            Node::KneeLeftServo => "Status_ServoKneeLeft",
            Node::KneeRightServo => "Status_ServoKneeRight",
            Node::Imu => "Status_Imu",
            Node::Mcu => "Status_Mcu",
            Node::Host => "Status_Host",
        },
        id: node.status_id(),
        dlc: status::DLC,
        sender: node,
        receivers: peers(node),
        cycle_time_ms: HOUSEKEEPING_PERIOD_MS,
        signals: status::SIGNALS,
        signal_docs: status::SIGNAL_DOCS,
        comment: "Status of {node}, every 100 ms and at once on a change of state or fault.",
    }
}

const fn heartbeat_spec(node: Node) -> MessageSpec {
    MessageSpec {
        name: match node {
            Node::HipLeftServo => "Heartbeat_ServoHipLeft",
            Node::HipRightServo => "Heartbeat_ServoHipRight",
            Node::KneeLeftServo => "Heartbeat_ServoKneeLeft",
            Node::KneeRightServo => "Heartbeat_ServoKneeRight",
            Node::Imu => "Heartbeat_Imu",
            Node::Mcu => "Heartbeat_Mcu",
            Node::Host => "Heartbeat_Host",
        },
        id: node.heartbeat_id(),
        dlc: heartbeat::DLC,
        sender: node,
        receivers: peers(node),
        cycle_time_ms: HOUSEKEEPING_PERIOD_MS,
        signals: heartbeat::SIGNALS,
        signal_docs: heartbeat::SIGNAL_DOCS,
        comment: "Heartbeat of {node}, every 100 ms (CANopen style).",
    }
}

/// Every message of the protocol (22 identifiers), in identifier order: the table that
/// `biped.dbc` is generated from (by [`dbc::write`](super::dbc::write)).
pub const MESSAGES: &[MessageSpec] = &[
    MessageSpec {
        name: "TorqueCommand",
        id: torque_command::ID,
        dlc: torque_command::DLC,
        sender: Node::Mcu,
        receivers: SERVOS,
        cycle_time_ms: CONTROL_PERIOD_MS,
        signals: torque_command::SIGNALS,
        signal_docs: torque_command::SIGNAL_DOCS,
        comment: "Joint torques for one 1 ms control period, all four joints in one frame so \
                  every servo applies the same period's command. Torques 12-bit, 0.04 N m, \
                  range +-81.88 N m (the firmware saturates at 80 N m). Bits 53..55 reserved, \
                  0: a servo refuses a frame with any set (and times out to limp).",
    },
    MessageSpec {
        name: "ImuSample",
        id: imu_sample::ID,
        dlc: imu_sample::DLC,
        sender: Node::Imu,
        receivers: MCU_ONLY,
        cycle_time_ms: CONTROL_PERIOD_MS,
        signals: imu_sample::SIGNALS,
        signal_docs: imu_sample::SIGNAL_DOCS,
        comment: "Torso IMU sample, torso frame: x forward, y along the torso upward, z out \
                  of plane. Bit 55 reserved, 0.",
    },
    joint_feedback_spec(Joint::HipLeft),
    joint_feedback_spec(Joint::HipRight),
    joint_feedback_spec(Joint::KneeLeft),
    joint_feedback_spec(Joint::KneeRight),
    MessageSpec {
        name: "MotionCommand",
        id: motion_command::ID,
        dlc: motion_command::DLC,
        sender: Node::Host,
        receivers: MCU_ONLY,
        cycle_time_ms: MOTION_COMMAND_PERIOD_MS,
        signals: motion_command::SIGNALS,
        signal_docs: motion_command::SIGNAL_DOCS,
        comment: "Mode (idle, stand, walk) and walking speed asked of the MCU by a host tool, \
                  about every 20 ms. Speed 0.01 m/s; the MCU refuses (and counts) a speed \
                  outside its gait library, and stops walking when commands stop. Bits 2..7 \
                  reserved, 0; mode 3 reserved.",
    },
    MessageSpec {
        name: "MotionStatus",
        id: motion_status::ID,
        dlc: motion_status::DLC,
        sender: Node::Mcu,
        receivers: HOST_ONLY,
        cycle_time_ms: HOUSEKEEPING_PERIOD_MS,
        signals: motion_status::SIGNALS,
        signal_docs: motion_status::SIGNAL_DOCS,
        comment: "The MCU's controller mode (idle, stand, walk, safe), why a walk asked \
                  for was refused, steps walked, the walking speed it follows and its last \
                  step's measured speed, with its Status every 100 ms. Speeds 0.01 m/s. \
                  Bits 4..7 reserved, 0.",
    },
    status_spec(Node::HipLeftServo),
    status_spec(Node::HipRightServo),
    status_spec(Node::KneeLeftServo),
    status_spec(Node::KneeRightServo),
    status_spec(Node::Imu),
    status_spec(Node::Mcu),
    status_spec(Node::Host),
    heartbeat_spec(Node::HipLeftServo),
    heartbeat_spec(Node::HipRightServo),
    heartbeat_spec(Node::KneeLeftServo),
    heartbeat_spec(Node::KneeRightServo),
    heartbeat_spec(Node::Imu),
    heartbeat_spec(Node::Mcu),
    heartbeat_spec(Node::Host),
];

/// The [`MessageSpec`] of an identifier.
pub fn message_spec(id: u16) -> Option<&'static MessageSpec> {
    MESSAGES.iter().find(|spec| spec.id == id)
}
