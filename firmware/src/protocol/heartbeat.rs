//! `Heartbeat`, ids 0x700 + node id (as CANopen's NMT heartbeat), DLC 2, every node at
//! 10 Hz: proof of life, independent of the node's application traffic.
//!
//! Signals and layout: [`field`].

use super::{NodeState, ProtocolError};

/// Identifier of node `n` is `ID_BASE + n` (see [`Node`](super::Node)).
pub const ID_BASE: u16 = 0x700;
/// Data length.
pub const DLC: u8 = 2;

signals! {
    /// Field layout.
    pub mod field {}

    /// A read/write view of a `Heartbeat` payload. Never panics: on a buffer shorter than
    /// [`DLC`] missing bits read as 0 and writes to them are dropped;
    /// [`new_checked`](Self::new_checked) refuses such a buffer.
    packet HeartbeatPacket;

    signals {
        /// Node state.
        STATE = unsigned("state", 0, 8, "")
            => state -> u8, set_state(u8), values = NodeState::DBC_VALUES;
        /// +1 per heartbeat modulo 256.
        COUNTER = unsigned("counter", 8, 8, "") => counter -> u8, set_counter(u8);
    }
}

/// A node's proof of life. The sender is given by the frame's identifier (see
/// [`Message::Heartbeat`](super::Message::Heartbeat)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Heartbeat {
    /// Operating state.
    pub state: NodeState,
    /// +1 per heartbeat, wraps at 256.
    pub counter: u8,
}

impl Heartbeat {
    /// Data length.
    pub const DLC: u8 = DLC;

    /// Decodes a payload. Fails with [`ProtocolError::Truncated`] on a short buffer and
    /// [`ProtocolError::InvalidNodeState`] on an unknown state code.
    pub fn parse<T: AsRef<[u8]>>(packet: &HeartbeatPacket<T>) -> Result<Self, ProtocolError> {
        packet.check_len()?;
        let fields = packet.fields();
        Ok(Heartbeat {
            state: NodeState::from_code(fields.state())?,
            counter: fields.counter(),
        })
    }

    /// Encodes into a payload of at least [`DLC`] bytes.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, packet: &mut HeartbeatPacket<T>) {
        let mut fields = packet.fields();
        fields.set_state(self.state.code());
        fields.set_counter(self.counter);
        packet.set_fields(fields);
    }
}
