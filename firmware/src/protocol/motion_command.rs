//! `MotionCommand`, id 0x200, DLC 4, host tool → MCU, about every 20 ms (50 Hz): the
//! operating mode asked for and the walking speed.
//!
//! Priority: 0x200 is above every 1 kHz control frame (0x100..=0x124), so an operator's
//! command never delays a torque command or a sensor sample within the control period,
//! and below the housekeeping (0x3xx, 0x7xx), which it outranks: a mode change is more
//! urgent than a status report. At 50 Hz it adds 0.4 % bus load.
//!
//! Signals and layout: [`field`]; bits 2..8 are reserved and must be 0, and mode code 3
//! is reserved (both refused as [`ProtocolError::ReservedBitsSet`]).

use super::packet::Code;
use super::ProtocolError;

/// Identifier.
pub const ID: u16 = 0x200;
/// Data length.
pub const DLC: u8 = 4;

/// The mode codes on the wire, for the DBC's value table.
pub const MODE_VALUES: &[(i32, &str)] = &[(0, "Idle"), (1, "Stand"), (2, "Walk")];

signals! {
    /// Field layout and scaling (speed ±327.67 m/s on the wire, 0.01 m/s steps; the MCU
    /// accepts only its command range, 0.3 to 1.2 m/s).
    pub mod field {}

    /// A read/write view of a `MotionCommand` payload. Never panics: on a buffer shorter
    /// than [`DLC`] missing bits read as 0 and writes to them are dropped;
    /// [`new_checked`](Self::new_checked) refuses such a buffer.
    packet MotionCommandPacket;

    signals {
        /// Mode asked for: 0 idle (limp), 1 stand, 2 walk; 3 reserved.
        MODE = unsigned("mode", 0, 2, "")
            => mode -> u8, set_mode(u8), values = MODE_VALUES;
        /// Walking speed asked for, forward positive (used in walk mode).
        SPEED = signed("speed", 8, 16, 0.01, "m/s") => speed_raw -> i16, set_speed_raw(i16);
        /// Sequence counter, +1 per command modulo 256.
        SEQ = unsigned("seq", 24, 8, "") => seq -> u8, set_seq(u8);
    }
    reserved {
        /// Reserved bits 2..8: 0 (a frame with any set is refused). Not a DBC signal.
        RESERVED = unsigned("reserved", 2, 6, "") => reserved -> u8, set_reserved(u8);
    }
}

/// The operating mode a host asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MotionMode {
    /// Outputs off (limp).
    Idle,
    /// Stand (and stop walking at the next touchdown).
    Stand,
    /// Walk at the command's speed (from a settled stand).
    Walk,
}

impl MotionMode {
    /// The wire code.
    pub const fn code(self) -> u8 {
        match self {
            MotionMode::Idle => 0,
            MotionMode::Stand => 1,
            MotionMode::Walk => 2,
        }
    }

    /// The mode of a wire code; 3 (reserved) and above give `None`.
    pub const fn from_code(code: u8) -> Option<MotionMode> {
        match code {
            0 => Some(MotionMode::Idle),
            1 => Some(MotionMode::Stand),
            2 => Some(MotionMode::Walk),
            _ => None,
        }
    }
}

/// A host's motion command.
///
/// Fields are private so that the speed is finite: [`new`](Self::new) refuses NaN and
/// infinity. Speeds beyond the wire range saturate on emit.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MotionCommand {
    mode: MotionMode,
    speed_mps: f32,
    seq: u8,
}

impl MotionCommand {
    /// Identifier.
    pub const ID: u16 = ID;
    /// Data length.
    pub const DLC: u8 = DLC;

    /// A command; fails with [`ProtocolError::NotFinite`] on a NaN or infinite speed.
    pub fn new(mode: MotionMode, speed_mps: f32, seq: u8) -> Result<Self, ProtocolError> {
        if speed_mps.is_finite() {
            Ok(MotionCommand {
                mode,
                speed_mps,
                seq,
            })
        } else {
            Err(ProtocolError::NotFinite)
        }
    }

    /// The mode asked for.
    pub const fn mode(&self) -> MotionMode {
        self.mode
    }

    /// The walking speed asked for (m/s).
    pub const fn speed_mps(&self) -> f32 {
        self.speed_mps
    }

    /// Sequence counter.
    pub const fn seq(&self) -> u8 {
        self.seq
    }

    /// Decodes a payload. Fails with [`ProtocolError::Truncated`] on a short buffer and
    /// [`ProtocolError::ReservedBitsSet`] on reserved bits or the reserved mode code 3.
    pub fn parse<T: AsRef<[u8]>>(packet: &MotionCommandPacket<T>) -> Result<Self, ProtocolError> {
        packet.check_len()?;
        let fields = packet.fields();
        if fields.reserved() != 0 {
            return Err(ProtocolError::ReservedBitsSet);
        }
        let mode = MotionMode::from_code(fields.mode()).ok_or(ProtocolError::ReservedBitsSet)?;
        Ok(MotionCommand {
            mode,
            speed_mps: field::SPEED.decode(fields.speed_raw().into()),
            seq: fields.seq(),
        })
    }

    /// Encodes into a payload of at least [`DLC`] bytes (the speed saturated to the wire
    /// range).
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, packet: &mut MotionCommandPacket<T>) {
        let mut fields = packet.fields();
        fields.set_mode(self.mode.code());
        fields.set_reserved(0);
        fields.set_speed_raw(Code::from_code(field::SPEED.encode(self.speed_mps)));
        fields.set_seq(self.seq);
        packet.set_fields(fields);
    }
}
