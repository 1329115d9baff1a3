//! `JointFeedback`, ids 0x121..=0x124 (0x120 + joint number), DLC 5, servo → MCU, every
//! control period (1 ms).
//!
//! Signals and layout: [`field`].

use super::packet::Code;
use super::ProtocolError;

/// Identifier of joint `n` is `ID_BASE + n` (n = 1..=4, see [`Joint`](super::Joint)).
pub const ID_BASE: u16 = 0x120;
/// Data length.
pub const DLC: u8 = 5;

signals! {
    /// Field layout and scaling (±3.2767 rad, ±65.534 rad/s).
    pub mod field {}

    /// A read/write view of a `JointFeedback` payload with wire-level (integer code)
    /// accessors. Never panics: on a buffer shorter than [`DLC`] missing bits read as 0 and
    /// writes to them are dropped; [`new_checked`](Self::new_checked) refuses such a buffer.
    packet JointFeedbackPacket;

    signals {
        /// Joint angle in the model convention (hip: beta, counter-clockwise; knee: gamma,
        /// clockwise).
        ANGLE = signed("angle", 0, 16, 0.0001, "rad") => angle_raw -> i16, set_angle_raw(i16);
        /// Joint angular velocity, same sign as the angle.
        VELOCITY = signed("velocity", 16, 16, 0.002, "rad/s")
            => velocity_raw -> i16, set_velocity_raw(i16);
        /// Sequence counter, +1 per frame modulo 16.
        SEQ = unsigned("seq", 32, 4, "") => seq -> u8, set_seq(u8);
        /// Hardware fault: over-current, over-temperature or encoder (Status says which).
        FAULT = flag("fault", 36) => fault -> bool, set_fault(bool);
        /// No valid TorqueCommand recently: the servo went limp.
        CMD_TIMEOUT = flag("cmd_timeout", 37) => cmd_timeout -> bool, set_cmd_timeout(bool);
        /// The command was saturated to the servo torque limit.
        TORQUE_LIMITED = flag("torque_limited", 38)
            => torque_limited -> bool, set_torque_limited(bool);
        /// Output stage off (limp).
        DISABLED = flag("disabled", 39) => disabled -> bool, set_disabled(bool);
    }
}

/// Health flags of a [`JointFeedback`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointFlags {
    /// Hardware fault: over-current, over-temperature or encoder (the `Status` says which).
    pub fault: bool,
    /// No valid command recently: the servo went limp.
    pub cmd_timeout: bool,
    /// The command was saturated to the servo's torque limit.
    pub torque_limited: bool,
    /// Output stage off (limp).
    pub disabled: bool,
}

impl Fields {
    #[inline(always)]
    fn flags(self) -> JointFlags {
        JointFlags {
            fault: self.fault(),
            cmd_timeout: self.cmd_timeout(),
            torque_limited: self.torque_limited(),
            disabled: self.disabled(),
        }
    }

    #[inline(always)]
    fn set_flags(&mut self, flags: JointFlags) {
        self.set_fault(flags.fault);
        self.set_cmd_timeout(flags.cmd_timeout);
        self.set_torque_limited(flags.torque_limited);
        self.set_disabled(flags.disabled);
    }
}

impl<T: AsRef<[u8]>> JointFeedbackPacket<T> {
    /// The flags.
    pub fn flags(&self) -> JointFlags {
        self.fields().flags()
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> JointFeedbackPacket<T> {
    /// Sets the flags.
    pub fn set_flags(&mut self, flags: JointFlags) {
        let mut fields = self.fields();
        fields.set_flags(flags);
        self.set_fields(fields);
    }
}

/// One servo's measurement of its joint. Which joint is given by the frame's identifier
/// (see [`Message::JointFeedback`](super::Message::JointFeedback)).
///
/// Fields are private so that every value is finite: [`new`](Self::new) refuses NaN and
/// infinity. Values outside the wire range are kept as given and saturate on emit.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointFeedback {
    angle_rad: f32,
    velocity_rad_s: f32,
    seq: u8,
    flags: JointFlags,
}

impl JointFeedback {
    /// Data length.
    pub const DLC: u8 = DLC;
    /// Largest angle magnitude on the wire (rad); covers ±π.
    pub const MAX_ANGLE_RAD: f32 = field::ANGLE.max();
    /// Largest velocity magnitude on the wire (rad/s).
    pub const MAX_VELOCITY_RAD_S: f32 = field::VELOCITY.max();

    /// A measurement: joint angle (rad) and velocity (rad/s) in the model's convention for
    /// the joint; `seq` is taken modulo 16. Fails with [`ProtocolError::NotFinite`] on NaN
    /// or infinity.
    pub fn new(
        angle_rad: f32,
        velocity_rad_s: f32,
        seq: u8,
        flags: JointFlags,
    ) -> Result<Self, ProtocolError> {
        if angle_rad.is_finite() && velocity_rad_s.is_finite() {
            Ok(JointFeedback {
                angle_rad,
                velocity_rad_s,
                seq: seq & 0x0F,
                flags,
            })
        } else {
            Err(ProtocolError::NotFinite)
        }
    }

    /// Joint angle (rad).
    pub const fn angle_rad(&self) -> f32 {
        self.angle_rad
    }

    /// Joint angular velocity (rad/s).
    pub const fn velocity_rad_s(&self) -> f32 {
        self.velocity_rad_s
    }

    /// Sequence counter, 0..=15.
    pub const fn seq(&self) -> u8 {
        self.seq
    }

    /// Health flags.
    pub const fn flags(&self) -> JointFlags {
        self.flags
    }

    /// Decodes a payload. Fails with [`ProtocolError::Truncated`] on a short buffer.
    pub fn parse<T: AsRef<[u8]>>(packet: &JointFeedbackPacket<T>) -> Result<Self, ProtocolError> {
        packet.check_len()?;
        let fields = packet.fields();
        Ok(JointFeedback {
            angle_rad: field::ANGLE.decode(fields.angle_raw().into()),
            velocity_rad_s: field::VELOCITY.decode(fields.velocity_raw().into()),
            seq: fields.seq(),
            flags: fields.flags(),
        })
    }

    /// Encodes into a payload of at least [`DLC`] bytes, values rounded to their step and
    /// saturated to the wire range.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, packet: &mut JointFeedbackPacket<T>) {
        let mut fields = packet.fields();
        fields.set_angle_raw(Code::from_code(field::ANGLE.encode(self.angle_rad)));
        fields.set_velocity_raw(Code::from_code(field::VELOCITY.encode(self.velocity_rad_s)));
        fields.set_seq(self.seq);
        fields.set_flags(self.flags);
        packet.set_fields(fields);
    }
}
