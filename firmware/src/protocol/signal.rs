//! The layout and scaling of every signal, as data: the single source of the packet
//! accessors, the `SIGNALS` tables and the generated `biped.dbc` (see [`dbc`](super::dbc)).

use super::bits;
use super::node::Node;

/// One signal: where it sits in the payload and how its integer code maps to a physical
/// value, `physical = raw * factor + offset`, exactly as a DBC `SG_` line says.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SignalSpec {
    /// Name, as in the DBC.
    pub name: &'static str,
    /// Position of the least significant bit (DBC start bit, Intel `@1` numbering).
    pub start: u8,
    /// Width in bits, 1..=32.
    pub len: u8,
    /// Two's complement (DBC `-`) rather than unsigned (DBC `+`).
    pub signed: bool,
    /// Physical units per code step.
    pub factor: f32,
    /// Physical value of code 0.
    pub offset: f32,
    /// Smallest code ever emitted. Signed measurements exclude the most negative code so
    /// that their range is symmetric (e.g. ±8191 for 14 bits).
    pub raw_min: i32,
    /// Largest code ever emitted.
    pub raw_max: i32,
    /// Unit as written in the DBC (ASCII: `N.m`, `rad`, `rad/s`, `m/s^2`, `degC`, or empty).
    pub unit: &'static str,
}

/// What the DBC says about a signal besides its layout. Kept apart from [`SignalSpec`]
/// so that the firmware, which reads and writes signals through their specs, carries
/// none of this text in its image: only [`dbc::write`](super::dbc::write) reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SignalDoc {
    /// What the signal means, one line of ASCII: the DBC's `CM_ SG_` comment and the
    /// first paragraph of its `field` constant's documentation.
    pub comment: &'static str,
    /// Names of particular codes, the DBC's `VAL_` table (empty if none).
    pub values: &'static [(i32, &'static str)],
}

impl SignalSpec {
    /// A signed measurement with the symmetric range ±(2^(len-1) - 1) codes.
    pub const fn signed(
        name: &'static str,
        start: u8,
        len: u8,
        factor: f32,
        unit: &'static str,
    ) -> Self {
        let half = (1i64 << (len.saturating_sub(1) % 32)) - 1;
        SignalSpec {
            name,
            start,
            len,
            signed: true,
            factor,
            offset: 0.0,
            raw_min: -(half as i32),
            raw_max: half as i32,
            unit,
        }
    }

    /// An unsigned integer field using all 2^len codes, factor 1.
    pub const fn unsigned(name: &'static str, start: u8, len: u8, unit: &'static str) -> Self {
        SignalSpec {
            name,
            start,
            len,
            signed: false,
            factor: 1.0,
            offset: 0.0,
            raw_min: 0,
            // Codes above i32::MAX cannot be held; no field here is wider than 16 bits.
            raw_max: if len >= 31 {
                i32::MAX
            } else {
                (1i32 << len) - 1
            },
            unit,
        }
    }

    /// A one-bit flag (0 or 1).
    pub const fn flag(name: &'static str, bit: u8) -> Self {
        Self::unsigned(name, bit, 1, "")
    }

    /// The same signal with the smallest code `raw_min` (e.g. to admit a signed field's
    /// most negative code as a marker).
    pub const fn with_raw_min(self, raw_min: i32) -> Self {
        SignalSpec { raw_min, ..self }
    }

    /// Physical value of [`raw_min`](Self::raw_min).
    pub const fn min(&self) -> f32 {
        self.raw_min as f32 * self.factor + self.offset
    }

    /// Physical value of [`raw_max`](Self::raw_max).
    pub const fn max(&self) -> f32 {
        self.raw_max as f32 * self.factor + self.offset
    }

    /// The code in `data`, sign-extended if signed, not range-limited. Bits past the end
    /// of `data` read as zero.
    #[inline]
    pub fn read_raw(&self, data: &[u8]) -> i32 {
        self.word_raw(bits::load_word(data))
    }

    /// Writes `raw`, saturated to `raw_min..=raw_max`, into `data`; other bits unchanged.
    #[inline]
    pub fn write_raw(&self, data: &mut [u8], raw: i32) {
        bits::store_word(data, self.with_raw(bits::load_word(data), raw));
    }

    /// Writes a code as a packet setter does: an unsigned code (a counter, a flag, a
    /// reserved field) modulo 2^len, the way the field wraps on the wire; a signed code
    /// saturated to `raw_min..=raw_max` as [`write_raw`](Self::write_raw) does.
    #[inline]
    pub fn write_code(&self, data: &mut [u8], raw: i32) {
        bits::store_word(data, self.with_code(bits::load_word(data), raw));
    }

    /// [`read_raw`](Self::read_raw) of a payload already loaded as its little-endian
    /// word (`bits::load_word`): a message's `parse` loads the payload once and takes
    /// every signal from the word.
    #[inline(always)]
    pub(crate) const fn word_raw(&self, word: u64) -> i32 {
        let start = self.start as u32;
        let len = if self.len > 32 { 32 } else { self.len as u32 };
        if self.signed {
            bits::field_signed(word, start, len) as i32
        } else {
            // A 32-bit unsigned code above i32::MAX does not occur in this protocol
            // (the widest unsigned field is 16 bits); saturate rather than wrap.
            let raw = bits::field_unsigned(word, start, len);
            if raw > i32::MAX as u64 {
                i32::MAX
            } else {
                raw as i32
            }
        }
    }

    /// `word` with [`write_raw`](Self::write_raw)'s code: `raw` saturated to the range.
    #[inline(always)]
    pub(crate) fn with_raw(&self, word: u64, raw: i32) -> u64 {
        self.with_bits(word, self.limit(raw))
    }

    /// `word` with [`write_code`](Self::write_code)'s code: unsigned modulo 2^len,
    /// signed saturated to the range.
    #[inline(always)]
    pub(crate) fn with_code(&self, word: u64, raw: i32) -> u64 {
        let code = if self.signed { self.limit(raw) } else { raw };
        self.with_bits(word, code)
    }

    /// `word` with the low `len` bits of `code` in the field: an unsigned code modulo
    /// 2^len.
    #[inline(always)]
    fn with_bits(&self, word: u64, code: i32) -> u64 {
        bits::with_field(
            word,
            u32::from(self.start),
            u32::from(self.len).min(32),
            code as i64 as u64,
        )
    }

    /// The code for a physical value: rounded to the nearest step, saturated to the range.
    /// NaN gives the code nearest 0; the message types refuse NaN before it gets here.
    #[inline]
    pub fn encode(&self, physical: f32) -> i32 {
        let steps = (physical - self.offset) / self.factor;
        // Round half away from zero; `as` saturates (and maps NaN to 0), which `core`
        // provides without `f32::round` (a `std`-only method).
        let rounded = if steps >= 0.0 {
            steps + 0.5
        } else {
            steps - 0.5
        };
        self.limit(rounded as i32)
    }

    /// The physical value of a code; codes outside the range read as the nearest limit,
    /// so every received frame decodes to a value that would be emitted unchanged.
    #[inline]
    pub fn decode(&self, raw: i32) -> f32 {
        self.limit(raw) as f32 * self.factor + self.offset
    }

    /// Whether `physical` lies outside the signal's range and so would be clipped.
    #[inline]
    pub fn clips(&self, physical: f32) -> bool {
        physical < self.min() || physical > self.max()
    }

    /// `raw` saturated to the range. Not `Ord::clamp`: that panics on `min > max`, and a
    /// hand-built spec could have that.
    #[inline]
    fn limit(&self, raw: i32) -> i32 {
        raw.max(self.raw_min).min(self.raw_max)
    }
}

/// One message as the DBC describes it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MessageSpec {
    /// Name, as in the DBC (unique per identifier).
    pub name: &'static str,
    /// Standard 11-bit identifier.
    pub id: u16,
    /// Data length in bytes.
    pub dlc: u8,
    /// The node that sends it.
    pub sender: Node,
    /// The nodes that act on it.
    pub receivers: &'static [Node],
    /// Nominal period in milliseconds (DBC `GenMsgCycleTime`).
    pub cycle_time_ms: u16,
    /// Its signals, in bit order.
    pub signals: &'static [SignalSpec],
    /// What the DBC says about each of [`signals`](Self::signals), in the same order.
    pub signal_docs: &'static [SignalDoc],
    /// What the message is, one line of ASCII: the DBC's `CM_ BO_` comment. For a message
    /// that each of several nodes sends, `{node}` stands for the sender (`node 1
    /// (SERVO_HIP_LEFT)`) and `{joint}` for the number of the joint it drives.
    pub comment: &'static str,
}

impl MessageSpec {
    /// Frames per second at the nominal period (0 for an event-only message).
    pub const fn frames_per_second(&self) -> u32 {
        if self.cycle_time_ms == 0 {
            0
        } else {
            1000 / self.cycle_time_ms as u32
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetric_signed_range() {
        let s = SignalSpec::signed("x", 0, 14, 0.02, "");
        assert_eq!((s.raw_min, s.raw_max), (-8191, 8191));
        assert_eq!(s.encode(1e9), 8191);
        assert_eq!(s.encode(f32::NEG_INFINITY), -8191);
        assert_eq!(s.encode(f32::NAN), 0);
        assert_eq!(s.encode(-0.03), -2);
        assert_eq!(s.encode(0.0099), 0);
        assert_eq!(s.decode(-8192), s.min());
        let mut d = [0u8; 2];
        s.write_raw(&mut d, -9000);
        assert_eq!(s.read_raw(&d), -8191);
    }

    #[test]
    fn unsigned_range() {
        let s = SignalSpec::unsigned("seq", 4, 4, "");
        assert_eq!((s.raw_min, s.raw_max), (0, 15));
        let mut d = [0u8; 1];
        s.write_raw(&mut d, 99);
        assert_eq!(d, [0xF0]);
        assert_eq!(s.read_raw(&d), 15);
        s.write_code(&mut d, 17);
        assert_eq!(s.read_raw(&d), 1, "a setter's unsigned code wraps");
        s.write_code(&mut d, -1);
        assert_eq!(s.read_raw(&d), 15);
        let signed = SignalSpec::signed("x", 0, 8, 1.0, "");
        signed.write_code(&mut d, -200);
        assert_eq!(
            signed.read_raw(&d),
            -127,
            "a setter's signed code saturates"
        );
    }

    #[test]
    fn inverted_limits_do_not_panic() {
        let s = SignalSpec {
            raw_min: 5,
            raw_max: -5,
            ..SignalSpec::signed("x", 0, 8, 1.0, "")
        };
        let _ = s.encode(3.0);
        let _ = s.decode(3);
    }
}
