//! `TorqueCommand`, id 0x100, DLC 7, MCU → all four servos, every control period (1 ms).
//!
//! One frame carries all four joints so that every servo applies the same period's
//! command: there is no instant at which some joints run the new command and others the
//! old one.
//!
//! Signals and layout: [`field`]; bits 53..56 are reserved and must be 0.
//!
//! The range covers the firmware's 80 N m saturation (`ControllerConfig::hip_torque_limit_nm`,
//! `knee_torque_limit_nm`) with a little margin; 0.04 N m steps are 0.05 % of it.

use super::packet::Code;
use super::signal::SignalSpec;
use super::{Joint, ProtocolError};

/// Identifier.
pub const ID: u16 = 0x100;
/// Data length.
pub const DLC: u8 = 7;

signals! {
    /// Field layout and scaling (torques ±81.88 N m).
    pub mod field {
        /// Newton metres per code of every torque.
        pub const TORQUE_FACTOR: f32 = 0.04;
    }

    /// A read/write view of a `TorqueCommand` payload with wire-level (integer code) accessors.
    /// Never panics: on a buffer shorter than [`DLC`] missing bits read as 0 and writes to
    /// them are dropped; [`new_checked`](Self::new_checked) refuses such a buffer.
    packet TorqueCommandPacket;

    signals {
        /// Left hip torque, positive drives betaL (thigh vs torso, counter-clockwise) up.
        HIP_LEFT = signed("hip_left", 0, 12, TORQUE_FACTOR, "N.m")
            => hip_left_raw -> i16, set_hip_left_raw(i16);
        /// Right hip torque, positive drives betaR up.
        HIP_RIGHT = signed("hip_right", 12, 12, TORQUE_FACTOR, "N.m")
            => hip_right_raw -> i16, set_hip_right_raw(i16);
        /// Left knee torque, positive drives gammaL (shank vs thigh, clockwise) up.
        KNEE_LEFT = signed("knee_left", 24, 12, TORQUE_FACTOR, "N.m")
            => knee_left_raw -> i16, set_knee_left_raw(i16);
        /// Right knee torque, positive drives gammaR up.
        KNEE_RIGHT = signed("knee_right", 36, 12, TORQUE_FACTOR, "N.m")
            => knee_right_raw -> i16, set_knee_right_raw(i16);
        /// Sequence counter, +1 per command modulo 16.
        SEQ = unsigned("seq", 48, 4, "") => seq -> u8, set_seq(u8);
        /// 1 = apply torque; 0 = servos go limp (safe state).
        ENABLE = flag("enable", 52)
            => enable -> bool, set_enable(bool), values = &[(0, "Limp"), (1, "Apply")];
    }
    reserved {
        /// Reserved bits 53..56: 0 (a frame with any set is refused). Not a DBC signal.
        RESERVED = unsigned("reserved", 53, 3, "") => reserved -> u8, set_reserved(u8);
    }
}

/// The torque field of a joint.
const fn torque_field(joint: Joint) -> &'static SignalSpec {
    match joint {
        Joint::HipLeft => &field::HIP_LEFT,
        Joint::HipRight => &field::HIP_RIGHT,
        Joint::KneeLeft => &field::KNEE_LEFT,
        Joint::KneeRight => &field::KNEE_RIGHT,
    }
}

impl Fields {
    /// A joint's torque code.
    #[inline(always)]
    fn torque_raw(self, joint: Joint) -> i16 {
        match joint {
            Joint::HipLeft => self.hip_left_raw(),
            Joint::HipRight => self.hip_right_raw(),
            Joint::KneeLeft => self.knee_left_raw(),
            Joint::KneeRight => self.knee_right_raw(),
        }
    }

    /// Sets a joint's torque code, saturated to ±2047.
    #[inline(always)]
    fn set_torque_raw(&mut self, joint: Joint, raw: i16) {
        match joint {
            Joint::HipLeft => self.set_hip_left_raw(raw),
            Joint::HipRight => self.set_hip_right_raw(raw),
            Joint::KneeLeft => self.set_knee_left_raw(raw),
            Joint::KneeRight => self.set_knee_right_raw(raw),
        }
    }
}

impl<T: AsRef<[u8]>> TorqueCommandPacket<T> {
    /// A joint's torque code (0.04 N m steps, -2048..=2047 on the wire).
    pub fn torque_raw(&self, joint: Joint) -> i16 {
        self.fields().torque_raw(joint)
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> TorqueCommandPacket<T> {
    /// Sets a joint's torque code, saturated to ±2047.
    pub fn set_torque_raw(&mut self, joint: Joint, raw: i16) {
        let mut fields = self.fields();
        fields.set_torque_raw(joint, raw);
        self.set_fields(fields);
    }
}

/// The MCU's torque command for one control period.
///
/// Fields are private so that every value is finite: [`new`](Self::new) refuses NaN and
/// infinity. Torques outside ±81.88 N m are kept as given and saturate on emit.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TorqueCommand {
    torques_nm: [f32; Joint::COUNT],
    seq: u8,
    enable: bool,
}

impl TorqueCommand {
    /// Identifier.
    pub const ID: u16 = ID;
    /// Data length.
    pub const DLC: u8 = DLC;
    /// Largest torque magnitude on the wire (N m): 2047 × 0.04 = 81.88,
    /// above the firmware's 80 N m saturation.
    pub const MAX_TORQUE_NM: f32 = field::HIP_LEFT.max();

    /// A command: `torques_nm` in [`Joint::ALL`] order `[hip_left, hip_right, knee_left,
    /// knee_right]` (N m, the model's sign conventions); `seq` is taken modulo 16 (so a
    /// caller may just increment a `u8`); `enable` false makes the servos go limp.
    /// Fails with [`ProtocolError::NotFinite`] if any torque is NaN or infinite, even with
    /// `enable` false: a NaN means the controller is broken, and the caller must decide
    /// (typically: send [`limp`](Self::limp)).
    pub fn new(
        torques_nm: [f32; Joint::COUNT],
        seq: u8,
        enable: bool,
    ) -> Result<Self, ProtocolError> {
        if torques_nm.iter().all(|t| t.is_finite()) {
            Ok(TorqueCommand {
                torques_nm,
                seq: seq & 0x0F,
                enable,
            })
        } else {
            Err(ProtocolError::NotFinite)
        }
    }

    /// The safe command: zero torque, `enable` 0 (servos limp).
    pub const fn limp(seq: u8) -> Self {
        TorqueCommand {
            torques_nm: [0.0; Joint::COUNT],
            seq: seq & 0x0F,
            enable: false,
        }
    }

    /// Torques (N m) in [`Joint::ALL`] order.
    pub const fn torques_nm(&self) -> [f32; Joint::COUNT] {
        self.torques_nm
    }

    /// One joint's torque (N m).
    pub const fn torque_nm(&self, joint: Joint) -> f32 {
        let [hip_left, hip_right, knee_left, knee_right] = self.torques_nm;
        match joint {
            Joint::HipLeft => hip_left,
            Joint::HipRight => hip_right,
            Joint::KneeLeft => knee_left,
            Joint::KneeRight => knee_right,
        }
    }

    /// Sequence counter, 0..=15.
    pub const fn seq(&self) -> u8 {
        self.seq
    }

    /// Whether the servos apply the torques (false: limp).
    pub const fn enable(&self) -> bool {
        self.enable
    }

    /// Decodes a payload. Fails with [`ProtocolError::Truncated`] on a short buffer and
    /// [`ProtocolError::ReservedBitsSet`] if bits 53..56 are not 0.
    pub fn parse<T: AsRef<[u8]>>(packet: &TorqueCommandPacket<T>) -> Result<Self, ProtocolError> {
        packet.check_len()?;
        let fields = packet.fields();
        if fields.reserved() != 0 {
            return Err(ProtocolError::ReservedBitsSet);
        }
        Ok(TorqueCommand {
            torques_nm: Joint::ALL
                .map(|joint| torque_field(joint).decode(fields.torque_raw(joint).into())),
            seq: fields.seq(),
            enable: fields.enable(),
        })
    }

    /// Encodes into a payload of at least [`DLC`] bytes, torques rounded to 0.04 N m and
    /// saturated to ±81.88 N m; reserved bits 0.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, packet: &mut TorqueCommandPacket<T>) {
        let mut fields = packet.fields();
        for joint in Joint::ALL {
            let raw = torque_field(joint).encode(self.torque_nm(joint));
            fields.set_torque_raw(joint, Code::from_code(raw));
        }
        fields.set_seq(self.seq);
        fields.set_enable(self.enable);
        fields.set_reserved(0);
        packet.set_fields(fields);
    }
}
