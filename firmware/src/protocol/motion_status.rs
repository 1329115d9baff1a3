//! `MotionStatus`, id 0x201, DLC 8, MCU → host tool, with the MCU's `Status` every 100 ms:
//! what the controller is doing (its mode, not only the node state `Status` gives), the
//! steps walked, the walking speed it follows and the last step's measured speed, and why
//! a walk asked for was refused. The answer to [`MotionCommand`](super::MotionCommand),
//! so a tool can close its own loop.
//!
//! Priority: just below `MotionCommand` (0x200), above all housekeeping.
//!
//! Signals and layout: [`field`]; bits 4..8 are reserved and must be 0 (refused as
//! [`ProtocolError::ReservedBitsSet`]).

use super::packet::Code;
use super::ProtocolError;

/// Identifier.
pub const ID: u16 = 0x201;
/// Data length.
pub const DLC: u8 = 8;

/// The controller mode codes on the wire, for the DBC's value table.
pub const MODE_VALUES: &[(i32, &str)] = &[(0, "Idle"), (1, "Stand"), (2, "Walk"), (3, "Safe")];

/// The walk refusal codes on the wire, for the DBC's value table.
pub const WALK_REFUSAL_VALUES: &[(i32, &str)] = &[(0, "None"), (1, "LaunchUnsettled")];

/// Why the controller refused a walk asked for, as `MotionStatus` carries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum WalkRefusal {
    /// The stand before the walk did not settle (its launch trim did not bring the torso
    /// upright and the centre of mass over the feet in time): a load beyond what the
    /// trim takes out. The robot keeps standing; a stand (or idle) command clears it, and
    /// a walk command after that tries again.
    LaunchUnsettled,
}

impl WalkRefusal {
    /// The wire code (0 is no refusal).
    pub const fn code(self) -> u8 {
        match self {
            WalkRefusal::LaunchUnsettled => 1,
        }
    }

    /// The refusal of a non-zero wire code (`None` for 0 and for a code without one).
    pub const fn from_code(code: u8) -> Option<WalkRefusal> {
        match code {
            1 => Some(WalkRefusal::LaunchUnsettled),
            _ => None,
        }
    }
}

signals! {
    /// Field layout and scaling (speeds ±327.67 m/s on the wire, 0.01 m/s steps).
    pub mod field {}

    /// A read/write view of a `MotionStatus` payload. Never panics: on a buffer shorter
    /// than [`DLC`] missing bits read as 0 and writes to them are dropped;
    /// [`new_checked`](Self::new_checked) refuses such a buffer.
    packet MotionStatusPacket;

    signals {
        /// The controller's mode: 0 idle, 1 stand, 2 walk, 3 safe.
        MODE = unsigned("mode", 0, 2, "")
            => mode -> u8, set_mode(u8), values = MODE_VALUES;
        /// Why the last walk asked for was refused: 0 not refused, 1 the stand before it
        /// did not settle (a load beyond the launch trim); held until a stand or idle
        /// command. Codes 2 and 3 are refused as reserved.
        WALK_REFUSED = unsigned("walk_refused", 2, 2, "")
            => walk_refused -> u8, set_walk_refused(u8), values = WALK_REFUSAL_VALUES;
        /// Steps walked since the walk began (touchdowns), saturating; 0 when not walking.
        STEPS = unsigned("steps", 8, 16, "") => steps -> u16, set_steps(u16);
        /// The walking speed being followed, forward positive; 0 when not walking.
        SPEED_COMMAND = signed("speed_command", 24, 16, 0.01, "m/s")
            => speed_command_raw -> i16, set_speed_command_raw(i16);
        /// The last step's speed (its length over its time) as the MCU estimated it; 0
        /// before the first step.
        STEP_SPEED = signed("step_speed", 40, 16, 0.01, "m/s")
            => step_speed_raw -> i16, set_step_speed_raw(i16);
        /// Sequence counter, +1 per frame modulo 256.
        SEQ = unsigned("seq", 56, 8, "") => seq -> u8, set_seq(u8);
    }
    reserved {
        /// Reserved bits 4..8: 0 (a frame with any set is refused). Not a DBC signal.
        RESERVED = unsigned("reserved", 4, 4, "") => reserved -> u8, set_reserved(u8);
    }
}

/// The controller mode as `MotionStatus` carries it (the firmware's
/// [`Mode`](crate::Mode), which the protocol does not depend on).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ControllerMode {
    /// Outputs off.
    Idle,
    /// Standing.
    Stand,
    /// Walking.
    Walk,
    /// A fault latched.
    Safe,
}

impl ControllerMode {
    /// The wire code.
    pub const fn code(self) -> u8 {
        match self {
            ControllerMode::Idle => 0,
            ControllerMode::Stand => 1,
            ControllerMode::Walk => 2,
            ControllerMode::Safe => 3,
        }
    }

    /// The mode of a 2-bit wire code (every code is one; `None` above 3).
    pub const fn from_code(code: u8) -> Option<ControllerMode> {
        match code {
            0 => Some(ControllerMode::Idle),
            1 => Some(ControllerMode::Stand),
            2 => Some(ControllerMode::Walk),
            3 => Some(ControllerMode::Safe),
            _ => None,
        }
    }
}

/// The MCU's motion report.
///
/// Fields are private so that the speeds are finite: [`new`](Self::new) refuses NaN and
/// infinity. Speeds beyond the wire range saturate on emit.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MotionStatus {
    mode: ControllerMode,
    steps: u16,
    speed_command_mps: f32,
    step_speed_mps: f32,
    seq: u8,
    walk_refused: Option<WalkRefusal>,
}

impl MotionStatus {
    /// Identifier.
    pub const ID: u16 = ID;
    /// Data length.
    pub const DLC: u8 = DLC;

    /// A report (no walk refused: [`with_walk_refused`](Self::with_walk_refused)); fails
    /// with [`ProtocolError::NotFinite`] on a NaN or infinite speed.
    pub fn new(
        mode: ControllerMode,
        steps: u16,
        speed_command_mps: f32,
        step_speed_mps: f32,
        seq: u8,
    ) -> Result<Self, ProtocolError> {
        if speed_command_mps.is_finite() && step_speed_mps.is_finite() {
            Ok(MotionStatus {
                mode,
                steps,
                speed_command_mps,
                step_speed_mps,
                seq,
                walk_refused: None,
            })
        } else {
            Err(ProtocolError::NotFinite)
        }
    }

    /// This report with why a walk was refused.
    pub const fn with_walk_refused(mut self, refused: Option<WalkRefusal>) -> Self {
        self.walk_refused = refused;
        self
    }

    /// Why the last walk asked for was refused, if it was.
    pub const fn walk_refused(&self) -> Option<WalkRefusal> {
        self.walk_refused
    }

    /// The controller's mode.
    pub const fn mode(&self) -> ControllerMode {
        self.mode
    }

    /// Steps walked since the walk began.
    pub const fn steps(&self) -> u16 {
        self.steps
    }

    /// The walking speed followed (m/s).
    pub const fn speed_command_mps(&self) -> f32 {
        self.speed_command_mps
    }

    /// The last step's speed (m/s).
    pub const fn step_speed_mps(&self) -> f32 {
        self.step_speed_mps
    }

    /// Sequence counter.
    pub const fn seq(&self) -> u8 {
        self.seq
    }

    /// Decodes a payload. Fails with [`ProtocolError::Truncated`] on a short buffer and
    /// [`ProtocolError::ReservedBitsSet`] on reserved bits or a refusal code without a
    /// meaning.
    pub fn parse<T: AsRef<[u8]>>(packet: &MotionStatusPacket<T>) -> Result<Self, ProtocolError> {
        packet.check_len()?;
        let fields = packet.fields();
        if fields.reserved() != 0 {
            return Err(ProtocolError::ReservedBitsSet);
        }
        // Two bits: every code is a mode.
        let mode =
            ControllerMode::from_code(fields.mode()).ok_or(ProtocolError::ReservedBitsSet)?;
        let walk_refused = match fields.walk_refused() {
            0 => None,
            c => Some(WalkRefusal::from_code(c).ok_or(ProtocolError::ReservedBitsSet)?),
        };
        Ok(MotionStatus {
            mode,
            steps: fields.steps(),
            speed_command_mps: field::SPEED_COMMAND.decode(fields.speed_command_raw().into()),
            step_speed_mps: field::STEP_SPEED.decode(fields.step_speed_raw().into()),
            seq: fields.seq(),
            walk_refused,
        })
    }

    /// Encodes into a payload of at least [`DLC`] bytes (the speeds saturated to the wire
    /// range).
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, packet: &mut MotionStatusPacket<T>) {
        let mut fields = packet.fields();
        fields.set_mode(self.mode.code());
        fields.set_walk_refused(self.walk_refused.map_or(0, WalkRefusal::code));
        fields.set_reserved(0);
        fields.set_steps(self.steps);
        fields.set_speed_command_raw(Code::from_code(
            field::SPEED_COMMAND.encode(self.speed_command_mps),
        ));
        fields.set_step_speed_raw(Code::from_code(
            field::STEP_SPEED.encode(self.step_speed_mps),
        ));
        fields.set_seq(self.seq);
        packet.set_fields(fields);
    }
}
