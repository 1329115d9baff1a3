//! `ImuSample`, id 0x110, DLC 7, IMU → MCU, every control period (1 ms). Signals and
//! layout: [`field`]; bit 55 is reserved and must be 0.

use super::packet::Code;
use super::ProtocolError;

/// Identifier.
pub const ID: u16 = 0x110;
/// Data length.
pub const DLC: u8 = 7;

signals! {
    /// Field layout and scaling (±32.767 rad/s, ±65.534 m/s²).
    pub mod field {}

    /// A read/write view of an `ImuSample` payload with wire-level (integer code) accessors.
    /// Never panics: on a buffer shorter than [`DLC`] missing bits read as 0 and writes to
    /// them are dropped; [`new_checked`](Self::new_checked) refuses such a buffer.
    packet ImuSamplePacket;

    signals {
        /// Torso angular rate about the out-of-plane axis, counter-clockwise positive
        /// (= -d(alpha)/dt of the model).
        GYRO_Z = signed("gyro_z", 0, 16, 0.001, "rad/s") => gyro_z_raw -> i16, set_gyro_z_raw(i16);
        /// Specific force along the torso forward axis.
        ACCEL_X = signed("accel_x", 16, 16, 0.002, "m/s^2")
            => accel_x_raw -> i16, set_accel_x_raw(i16);
        /// Specific force along the torso upward axis (about +9.81 upright at rest).
        ACCEL_Y = signed("accel_y", 32, 16, 0.002, "m/s^2")
            => accel_y_raw -> i16, set_accel_y_raw(i16);
        /// Sequence counter, +1 per sample modulo 16.
        SEQ = unsigned("seq", 48, 4, "") => seq -> u8, set_seq(u8);
        /// Gyro fault: gyro_z unusable.
        GYRO_FAULT = flag("gyro_fault", 52) => gyro_fault -> bool, set_gyro_fault(bool);
        /// Accelerometer fault: accel_x/accel_y unusable.
        ACCEL_FAULT = flag("accel_fault", 53) => accel_fault -> bool, set_accel_fault(bool);
        /// A reading was clipped (by the sensor or to the wire range).
        SATURATED = flag("saturated", 54) => saturated -> bool, set_saturated(bool);
    }
    reserved {
        /// Reserved bit 55: 0 (a frame with it set is refused). Not a DBC signal.
        RESERVED = flag("reserved", 55) => reserved -> u8, set_reserved(bool);
    }
}

/// Health flags of an [`ImuSample`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ImuFlags {
    /// The gyro reported a fault: do not use `gyro_z`.
    pub gyro_fault: bool,
    /// The accelerometer reported a fault: do not use `accel_x`/`accel_y`.
    pub accel_fault: bool,
    /// At least one reading was clipped (by the sensor, or to the wire range on emit),
    /// so it is a bound, not a measurement.
    pub saturated: bool,
}

impl Fields {
    #[inline(always)]
    fn flags(self) -> ImuFlags {
        ImuFlags {
            gyro_fault: self.gyro_fault(),
            accel_fault: self.accel_fault(),
            saturated: self.saturated(),
        }
    }

    #[inline(always)]
    fn set_flags(&mut self, flags: ImuFlags) {
        self.set_gyro_fault(flags.gyro_fault);
        self.set_accel_fault(flags.accel_fault);
        self.set_saturated(flags.saturated);
    }
}

impl<T: AsRef<[u8]>> ImuSamplePacket<T> {
    /// The flags.
    pub fn flags(&self) -> ImuFlags {
        self.fields().flags()
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> ImuSamplePacket<T> {
    /// Sets the flags.
    pub fn set_flags(&mut self, flags: ImuFlags) {
        let mut fields = self.fields();
        fields.set_flags(flags);
        self.set_fields(fields);
    }
}

/// One IMU sample of the torso, in the torso frame: x forward, y along the torso upward,
/// z out of the plane (counter-clockwise positive).
///
/// Fields are private so that every value is finite: [`new`](Self::new) refuses NaN and
/// infinity. Values outside the wire range are kept as given; on emit they saturate and
/// the `saturated` flag is set.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ImuSample {
    gyro_z_rad_s: f32,
    accel_x_m_s2: f32,
    accel_y_m_s2: f32,
    seq: u8,
    flags: ImuFlags,
}

impl ImuSample {
    /// Identifier.
    pub const ID: u16 = ID;
    /// Data length.
    pub const DLC: u8 = DLC;
    /// Largest angular rate magnitude on the wire (rad/s).
    pub const MAX_GYRO_RAD_S: f32 = field::GYRO_Z.max();
    /// Largest specific force magnitude on the wire (m/s²).
    pub const MAX_ACCEL_M_S2: f32 = field::ACCEL_X.max();

    /// A sample: angular rate (rad/s, counter-clockwise positive), specific force along
    /// the torso's x (forward) and y (upward) axes (m/s²); `seq` is taken modulo 16.
    /// Fails with [`ProtocolError::NotFinite`] on NaN or infinity.
    pub fn new(
        gyro_z_rad_s: f32,
        accel_x_m_s2: f32,
        accel_y_m_s2: f32,
        seq: u8,
        flags: ImuFlags,
    ) -> Result<Self, ProtocolError> {
        if gyro_z_rad_s.is_finite() && accel_x_m_s2.is_finite() && accel_y_m_s2.is_finite() {
            Ok(ImuSample {
                gyro_z_rad_s,
                accel_x_m_s2,
                accel_y_m_s2,
                seq: seq & 0x0F,
                flags,
            })
        } else {
            Err(ProtocolError::NotFinite)
        }
    }

    /// Torso angular rate about the out-of-plane axis (rad/s), counter-clockwise positive.
    pub const fn gyro_z_rad_s(&self) -> f32 {
        self.gyro_z_rad_s
    }

    /// Specific force along the torso's forward axis (m/s²).
    pub const fn accel_x_m_s2(&self) -> f32 {
        self.accel_x_m_s2
    }

    /// Specific force along the torso's upward axis (m/s²).
    pub const fn accel_y_m_s2(&self) -> f32 {
        self.accel_y_m_s2
    }

    /// Sequence counter, 0..=15.
    pub const fn seq(&self) -> u8 {
        self.seq
    }

    /// Health flags.
    pub const fn flags(&self) -> ImuFlags {
        self.flags
    }

    /// Decodes a payload. Fails with [`ProtocolError::Truncated`] on a short buffer and
    /// [`ProtocolError::ReservedBitsSet`] if bit 55 is set.
    pub fn parse<T: AsRef<[u8]>>(packet: &ImuSamplePacket<T>) -> Result<Self, ProtocolError> {
        packet.check_len()?;
        let fields = packet.fields();
        if fields.reserved() != 0 {
            return Err(ProtocolError::ReservedBitsSet);
        }
        Ok(ImuSample {
            gyro_z_rad_s: field::GYRO_Z.decode(fields.gyro_z_raw().into()),
            accel_x_m_s2: field::ACCEL_X.decode(fields.accel_x_raw().into()),
            accel_y_m_s2: field::ACCEL_Y.decode(fields.accel_y_raw().into()),
            seq: fields.seq(),
            flags: fields.flags(),
        })
    }

    /// Encodes into a payload of at least [`DLC`] bytes, values rounded to their step and
    /// saturated to the wire range; a saturated value sets the `saturated` flag, so the
    /// receiver knows it is reading a bound. Reserved bit 0.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, packet: &mut ImuSamplePacket<T>) {
        let mut fields = packet.fields();
        fields.set_gyro_z_raw(Code::from_code(field::GYRO_Z.encode(self.gyro_z_rad_s)));
        fields.set_accel_x_raw(Code::from_code(field::ACCEL_X.encode(self.accel_x_m_s2)));
        fields.set_accel_y_raw(Code::from_code(field::ACCEL_Y.encode(self.accel_y_m_s2)));
        let clipped = field::GYRO_Z.clips(self.gyro_z_rad_s)
            || field::ACCEL_X.clips(self.accel_x_m_s2)
            || field::ACCEL_Y.clips(self.accel_y_m_s2);
        fields.set_seq(self.seq);
        fields.set_flags(ImuFlags {
            saturated: self.flags.saturated || clipped,
            ..self.flags
        });
        fields.set_reserved(false);
        packet.set_fields(fields);
    }
}
