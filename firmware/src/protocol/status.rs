//! `Status`, ids 0x300 + node id, DLC 8, every node at 10 Hz and at once on a change of
//! `state` or `fault`.
//!
//! Signals and layout: [`field`].

use super::{FaultCode, NodeState, ProtocolError};

/// Identifier of node `n` is `ID_BASE + n` (see [`Node`](super::Node)).
pub const ID_BASE: u16 = 0x300;
/// Data length.
pub const DLC: u8 = 8;

/// The `temperature` code meaning "not measured".
pub const TEMPERATURE_NOT_MEASURED: i8 = i8::MIN;

signals! {
    /// Field layout.
    pub mod field {}

    /// A read/write view of a `Status` payload with wire-level accessors. Never panics: on a
    /// buffer shorter than [`DLC`] missing bits read as 0 and writes to them are dropped;
    /// [`new_checked`](Self::new_checked) refuses such a buffer.
    packet StatusPacket;

    signals {
        /// Node state.
        STATE = unsigned("state", 0, 8, "")
            => state -> u8, set_state(u8), values = NodeState::DBC_VALUES;
        /// Most important active fault.
        FAULT = unsigned("fault", 8, 8, "")
            => fault -> u8, set_fault(u8), values = FaultCode::DBC_VALUES;
        /// Errors detected since boot, saturating.
        ERROR_COUNT = unsigned("error_count", 16, 16, "")
            => error_count -> u16, set_error_count(u16);
        /// Node-specific, saturating: MCU control-loop overruns; servo TorqueCommand frames
        /// missed (sequence gaps); IMU samples sent saturated.
        DETAIL = unsigned("detail", 32, 16, "") => detail -> u16, set_detail(u16);
        /// Board temperature; -128 = not measured.
        TEMPERATURE = signed("temperature", 48, 8, 1.0, "degC")
            .with_raw_min(TEMPERATURE_NOT_MEASURED as i32)
            => temperature -> i8, set_temperature(i8),
            values = &[(TEMPERATURE_NOT_MEASURED as i32, "NotMeasured")];
        /// Sequence counter, +1 per Status frame modulo 256.
        SEQ = unsigned("seq", 56, 8, "") => seq -> u8, set_seq(u8);
    }
}

/// A node's health report. The sender is given by the frame's identifier (see
/// [`Message::Status`](super::Message::Status)). Every field value is valid on the wire,
/// so the fields are public and emit cannot fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Status {
    /// Operating state.
    pub state: NodeState,
    /// The most important active fault ([`FaultCode::None`] if none).
    pub fault: FaultCode,
    /// Faults and errors the node has detected since boot, any kind, saturating at 65535.
    pub error_count: u16,
    /// Node-specific, saturating at 65535:
    /// - MCU: control-loop overruns since boot;
    /// - servo: `TorqueCommand` frames missed (sequence gaps) since boot;
    /// - IMU: samples sent with `saturated` set since boot.
    pub detail: u16,
    /// Board temperature (°C), `None` if the node does not measure it. On the wire -128
    /// means `None`, so `Some(-128)` is sent as -127.
    pub temperature_c: Option<i8>,
    /// Sequence counter, +1 per `Status` frame, wraps at 256.
    pub seq: u8,
}

impl Status {
    /// Data length.
    pub const DLC: u8 = DLC;

    /// Decodes a payload. Fails with [`ProtocolError::Truncated`] on a short buffer and
    /// [`ProtocolError::InvalidNodeState`] / [`ProtocolError::InvalidFaultCode`] on an
    /// unknown code.
    pub fn parse<T: AsRef<[u8]>>(packet: &StatusPacket<T>) -> Result<Self, ProtocolError> {
        packet.check_len()?;
        let fields = packet.fields();
        let temperature = fields.temperature();
        Ok(Status {
            state: NodeState::from_code(fields.state())?,
            fault: FaultCode::from_code(fields.fault())?,
            error_count: fields.error_count(),
            detail: fields.detail(),
            temperature_c: if temperature == TEMPERATURE_NOT_MEASURED {
                None
            } else {
                Some(temperature)
            },
            seq: fields.seq(),
        })
    }

    /// Encodes into a payload of at least [`DLC`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, packet: &mut StatusPacket<T>) {
        let mut fields = packet.fields();
        fields.set_state(self.state.code());
        fields.set_fault(self.fault.code());
        fields.set_error_count(self.error_count);
        fields.set_detail(self.detail);
        fields.set_temperature(match self.temperature_c {
            None => TEMPERATURE_NOT_MEASURED,
            Some(celsius) => celsius.max(TEMPERATURE_NOT_MEASURED + 1),
        });
        fields.set_seq(self.seq);
        packet.set_fields(fields);
    }
}
